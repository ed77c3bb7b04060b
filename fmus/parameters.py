"""FMU parameters ⇄ pmarm_models dataclasses: the one mapping, generated from the fields.

Names and defaults come from the frozen dataclasses (``dataclasses.fields`` and a
default instance), never retyped; this module only adds what a dataclass cannot say
(unit, description, range) in one metadata table per dataclass, and checks at import
that every field has its entry and no entry is stale.

Parameter names (each unit is its own FMU, so there are no instance prefixes):

* arm (``ArmParameters``): ``l1 l2 lc1 lc2 m1 m2 g``;
* actuator (``ActuatorParameters``): ``n_s n_e`` (Integer), ``r_s r_e``; the muscle
  groups as ``shoulder_set`` / ``elbow_set`` (String: ideal|set1|set2|set3|custom) and
  number by number ``shoulder_F0 … shoulder_B1d``, ``elbow_F0 … elbow_B1d``
  (``MuscleCoefficients``; used when the set is "custom"), and one ``length_unit``
  ("m"|"cm") for both groups;
* nominal pressures (``NominalPressures``): ``P0bs P0ts P0be P0te`` (defaults: Section IV,
  computed with pmarm_models.equilibrium for the default arm and ideal muscles),
  ``theta1_eq theta2_eq`` and ``nominal_from_equilibrium`` (Boolean: compute P0ts from
  P0bs (4.3) and P0be from P0te (4.8) at initialization, with the unit's own model);
* plant only: ``theta1_0 theta2_0 dtheta1_0 dtheta2_0`` (initial state, default: at
  rest at the equilibrium pose), ``substeps`` (``Experiment.substeps``: RK4 steps per
  communication step), ``max_internal_step`` [s] (``plant.MAX_INTERNAL_STEP``: the longest
  RK4 step, see ``plant.rk4_substeps``) and ``clamp_pressures`` (``PlantModel.clamp``);
* controller only: the ``SlidingModeParameters`` fields, ``k1``/``k2`` renamed
  ``k1_fixed``/``k2_fixed`` (the outputs k1, k2 of signals.py keep their names);
* trajectory: ``path`` (spline|line|circle|sampled), ``path_file`` (a ``t,x,y`` CSV
  relative to the FMU's resources folder), ``time_offset`` [s] and ``l1 l2``.

:func:`start_values` gives, for a :class:`~pmarm_models.reference.ClosedLoop`, every
start value of the instances "trajectory", "controller" and "plant" under which the
co-simulation of the three FMUs equals ``pmarm_models.reference.simulate(loop)``.
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, fields
from typing import Union

from pmarm_models.actuation import ActuatorParameters, NominalPressures
from pmarm_models.arm import ArmParameters
from pmarm_models.equilibrium import THETA_EQ, nominal_pressures
from pmarm_models.errors import ParameterError
from pmarm_models.muscle import (
    COEFFICIENT_SETS,
    LENGTH_UNITS,
    MuscleCoefficients,
    coefficient_set,
)
from pmarm_models.paths import PATH_KINDS, OffsetPath, Path, SampledPath, joint_reference, make_path
from pmarm_models.plant import MAX_INTERNAL_STEP, PlantModel, State
from pmarm_models.reference import ClosedLoop, Experiment
from pmarm_models.signals import PLANT_STATE_OUTPUTS
from pmarm_models.sliding_mode import GAIN_MODES, ControllerModel, SlidingModeParameters

__all__ = [
    "Value",
    "Parameter",
    "CUSTOM_SET",
    "SAMPLED",
    "SAMPLED_PATH_FILE",
    "DEFAULT_NOMINAL",
    "PLANT_PARAMETERS",
    "CONTROLLER_PARAMETERS",
    "LAW_PARAMETER_NAMES",
    "TRAJECTORY_PARAMETERS",
    "defaults",
    "check_values",
    "arm_from",
    "coefficients_from",
    "actuator_from",
    "nominal_from",
    "plant_from",
    "controller_from",
    "trajectory_from",
    "arm_values",
    "actuator_values",
    "nominal_values",
    "plant_values",
    "controller_values",
    "trajectory_values",
    "start_values",
    "read_path_csv",
    "write_path_csv",
    "resource_file",
]

Value = Union[float, int, bool, str]

CUSTOM_SET = "custom"  # coefficient set given number by number
SAMPLED = "sampled"  # path kind of a CSV path
SAMPLED_PATH_FILE = "path.csv"  # where build_fmus(path_csv=...) puts the CSV, relative to resources
JOINTS = ("shoulder", "elbow")  # order of ActuatorParameters' muscle groups and of coefficient_set()


@dataclass(frozen=True)
class Parameter:
    """One FMU parameter: name, FMI type, default (start) value, unit, description, range.

    ``min``/``max`` are inclusive bounds (the dataclasses check strict ones);
    ``choices`` are the allowed values of a String parameter.
    """

    name: str
    type: str  # "Real" | "Integer" | "Boolean" | "String"
    default: Value
    description: str
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None


def _fmi_type(value: Value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    if isinstance(value, str):
        return "String"
    raise TypeError(f"no FMI type for {value!r}")


# ---------------------------------------------------------------------------------------
# What the dataclasses cannot say: field -> (unit, description, min, max[, choices])
# ---------------------------------------------------------------------------------------

_ARM_META = {
    "l1": ("m", "upper-arm length l1 (shoulder to elbow)", 0.0, None),
    "l2": ("m", "forearm length l2 (elbow to end effector)", 0.0, None),
    "lc1": ("m", "distance shoulder to the upper arm's centre of mass lc1", 0.0, None),
    "lc2": ("m", "distance elbow to the forearm's centre of mass lc2", 0.0, None),
    "m1": ("kg", "upper-arm mass m1", 0.0, None),
    "m2": ("kg", "forearm mass m2", 0.0, None),
    "g": ("m/s2", "gravitational acceleration g", 0.0, None),
}
_ACT_META = {
    "n_s": (None, "antagonist muscle pairs at the shoulder n_s", 1, None),
    "n_e": (None, "antagonist muscle pairs at the elbow n_e", 1, None),
    "r_s": ("m", "shoulder pulley radius r_s", 0.0, None),
    "r_e": ("m", "elbow pulley radius r_e", 0.0, None),
}
# units of K and B per metre: with length_unit = "cm" the numbers are per centimetre
_COEFF_META = {
    "F0": ("N", "F0 of F(P) = F0 + F1 P (2.4)", None, None),
    "F1": ("N/kPa", "F1 of F(P) = F0 + F1 P (2.4)", None, None),
    "K0": ("N/m", "K0 of K(P) = K0 + K1 P (2.2), per length_unit", None, None),
    "K1": ("N/(m.kPa)", "K1 of K(P) = K0 + K1 P (2.2), per length_unit", None, None),
    "B0i": ("N.s/m", "B0 of B(P) = B0 + B1 P while inflating (2.3a), per length_unit", None, None),
    "B1i": ("N.s/(m.kPa)", "B1 of B(P) while inflating (2.3a), per length_unit", None, None),
    "B0d": ("N.s/m", "B0 of B(P) while deflating (2.3b), per length_unit", None, None),
    "B1d": ("N.s/(m.kPa)", "B1 of B(P) while deflating (2.3b), per length_unit", None, None),
    "length_unit": (None, "length unit L of the K and B coefficients of both muscle groups (N/L): m or cm",
                    None, None, tuple(LENGTH_UNITS)),
}
# No min/max where pmarm_models accepts any value (nominal pressures, poses): the FMUs
# accept exactly what the reference simulator accepts.
_NOMINAL_META = {
    "P0bs": ("kPa", "nominal shoulder bicep pressure P0bs (3.4)", None, None),
    "P0ts": ("kPa", "nominal shoulder tricep pressure P0ts (3.4); ignored when nominal_from_equilibrium",
             None, None),
    "P0be": ("kPa", "nominal elbow bicep pressure P0be (3.5); ignored when nominal_from_equilibrium",
             None, None),
    "P0te": ("kPa", "nominal elbow tricep pressure P0te (3.5)", None, None),
}
_SMC_META = {
    "mu1": ("1/s", "sliding-surface slope mu1 (5.3)", 0.0, None),
    "mu2": ("1/s", "sliding-surface slope mu2 (5.3)", 0.0, None),
    "Gamma1": ("rad/s", "boundary-layer width Gamma1 (5.11)", 0.0, None),
    "Gamma2": ("rad/s", "boundary-layer width Gamma2 (5.11)", 0.0, None),
    "gain_mode": (None, "switching gains: fixed (k1_fixed, k2_fixed) or bound ((5.9) from A, delta, eta)",
                  None, None, GAIN_MODES),
    "k1": ("rad/s2", "shoulder switching gain k1 when gain_mode = fixed", 0.0, None),
    "k2": ("rad/s2", "elbow switching gain k2 when gain_mode = fixed", 0.0, None),
    "A1": ("rad/s2", "bound A1 of the model error for gain_mode = bound (5.9)", 0.0, None),
    "A2": ("rad/s2", "bound A2 of the model error for gain_mode = bound (5.9)", 0.0, None),
    "delta11": ("1", "input-gain error bound delta11 for gain_mode = bound (5.9)", 0.0, None),
    "delta12": ("1", "input-gain error bound delta12 for gain_mode = bound (5.9)", 0.0, None),
    "delta21": ("1", "input-gain error bound delta21 for gain_mode = bound (5.9)", 0.0, None),
    "delta22": ("1", "input-gain error bound delta22 for gain_mode = bound (5.9)", 0.0, None),
    "eta1": ("rad/s2", "reaching margin eta1 for gain_mode = bound (5.9)", 0.0, None),
    "eta2": ("rad/s2", "reaching margin eta2 for gain_mode = bound (5.9)", 0.0, None),
}
_SMC_RENAME = {"k1": "k1_fixed", "k2": "k2_fixed"}  # outputs k1, k2 keep the signals.py names


def _check_meta(cls, meta: dict, skip: tuple[str, ...] = ()) -> None:
    names = {f.name for f in fields(cls)} - set(skip)
    if names != set(meta):
        raise RuntimeError(
            f"fmus.parameters is out of date with {cls.__name__}: fields {sorted(names)}, "
            f"metadata for {sorted(meta)}"
        )


def _param(name: str, default: Value, meta: tuple) -> Parameter:
    unit, description, lo, hi, *rest = meta
    return Parameter(
        name=name,
        type=_fmi_type(default),
        default=default,
        description=description,
        unit=unit if _fmi_type(default) == "Real" else None,
        min=lo,
        max=hi,
        choices=rest[0] if rest else None,
    )


def _from_fields(cls, instance, meta: dict, rename: dict | None = None, prefix: str = "",
                 skip: tuple[str, ...] = ()) -> list[Parameter]:
    """One Parameter per dataclass field: name (renamed/prefixed), default from ``instance``."""
    _check_meta(cls, meta, skip)
    rename = rename or {}
    return [
        _param(prefix + rename.get(f.name, f.name), getattr(instance, f.name), meta[f.name])
        for f in fields(cls)
        if f.name not in skip
    ]


DEFAULT_ARM = ArmParameters()
DEFAULT_ACT = ActuatorParameters()
DEFAULT_NOMINAL = nominal_pressures(DEFAULT_ARM, DEFAULT_ACT, THETA_EQ)  # Section IV, ideal muscles
DEFAULT_EXPERIMENT = Experiment()
DEFAULT_CONTROLLER = SlidingModeParameters()
_PLANT_FIELDS = {f.name: f for f in fields(PlantModel)}

_COEFF_NUMBERS = tuple(f.name for f in fields(MuscleCoefficients) if f.name != "length_unit")


def _set_name(c: MuscleCoefficients, joint: str) -> str:
    """The named set whose ``joint`` group equals ``c``, else "custom"."""
    i = JOINTS.index(joint)
    for name in COEFFICIENT_SETS:
        if coefficient_set(name, c.length_unit)[i] == c:
            return name
    return CUSTOM_SET


def _arm_parameters(names: tuple[str, ...] | None = None) -> list[Parameter]:
    ps = _from_fields(ArmParameters, DEFAULT_ARM, _ARM_META)
    return [p for p in ps if names is None or p.name in names]


def _actuator_parameters() -> list[Parameter]:
    ps = _from_fields(ActuatorParameters, DEFAULT_ACT, _ACT_META, skip=JOINTS)
    _check_meta(MuscleCoefficients, _COEFF_META)
    ps.append(_param("length_unit", DEFAULT_ACT.shoulder.length_unit, _COEFF_META["length_unit"]))
    for joint in JOINTS:
        c: MuscleCoefficients = getattr(DEFAULT_ACT, joint)
        ps.append(Parameter(
            name=f"{joint}_set",
            type="String",
            default=_set_name(c, joint),
            description=f"{joint} muscle coefficients: a Table I set (ideal, set1, set2, set3) or "
                        f"{CUSTOM_SET} ({joint}_F0 ... {joint}_B1d)",
            choices=COEFFICIENT_SETS + (CUSTOM_SET,),
        ))
        for name in _COEFF_NUMBERS:
            unit, description, lo, hi = _COEFF_META[name]
            ps.append(_param(f"{joint}_{name}", getattr(c, name),
                             (unit, f"{joint} {description}; used when {joint}_set = {CUSTOM_SET}", lo, hi)))
    return ps


def _nominal_parameters() -> list[Parameter]:
    ps = _from_fields(NominalPressures, DEFAULT_NOMINAL, _NOMINAL_META)
    ps += [
        Parameter("theta1_eq", "Real", THETA_EQ[0],
                  "shoulder angle of the equilibrium pose for nominal_from_equilibrium (Section IV)", "rad"),
        Parameter("theta2_eq", "Real", THETA_EQ[1],
                  "elbow angle of the equilibrium pose for nominal_from_equilibrium (Section IV)", "rad"),
        Parameter("nominal_from_equilibrium", "Boolean", False,
                  "compute P0ts from P0bs (4.3) and P0be from P0te (4.8) for equilibrium at "
                  "(theta1_eq, theta2_eq) with this unit's arm and muscles, at initialization"),
    ]
    return ps


def _initial_state_parameters() -> list[Parameter]:
    start = (THETA_EQ[0], THETA_EQ[1], 0.0, 0.0)  # at rest at the equilibrium pose
    return [
        Parameter(f"{name}_0", "Real", float(v), f"initial {description}", unit)
        for (name, (unit, description)), v in zip(PLANT_STATE_OUTPUTS.items(), start)
    ]


def _as_dict(ps: list[Parameter]) -> dict[str, Parameter]:
    out: dict[str, Parameter] = {}
    for p in ps:
        if p.name in out:
            raise RuntimeError(f"duplicate FMU parameter {p.name}")
        out[p.name] = p
    return out


PLANT_PARAMETERS: dict[str, Parameter] = _as_dict(
    _arm_parameters()
    + _actuator_parameters()
    + _nominal_parameters()
    + _initial_state_parameters()
    + [
        Parameter("substeps", "Integer", DEFAULT_EXPERIMENT.substeps,
                  "classical RK4 steps per communication step (at least: see max_internal_step)", None, 1, None),
        Parameter("max_internal_step", "Real", MAX_INTERNAL_STEP,
                  "longest internal RK4 step: a communication step h takes max(substeps, "
                  "ceil(h / max_internal_step)) RK4 steps, so any h is integrated accurately", "s", 1e-6, None),
        Parameter("clamp_pressures", "Boolean", _PLANT_FIELDS["clamp"].default,
                  "limit the applied pressures to the valid band [206.844, 620.532] kPa, as a real valve "
                  "would (false: the paper's model; excursions are only flagged)"),
    ]
)

_LAW_PARAMETERS = _from_fields(SlidingModeParameters, DEFAULT_CONTROLLER, _SMC_META, rename=_SMC_RENAME)
LAW_PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in _LAW_PARAMETERS)  # SlidingModeParameters' fields

CONTROLLER_PARAMETERS: dict[str, Parameter] = _as_dict(
    _LAW_PARAMETERS
    + [
        Parameter(p.name, p.type, p.default, f"controller model: {p.description}", p.unit, p.min, p.max, p.choices)
        for p in _arm_parameters() + _actuator_parameters() + _nominal_parameters()
    ]
)

TRAJECTORY_PARAMETERS: dict[str, Parameter] = _as_dict(
    [
        Parameter("path", "String", PATH_KINDS[0],
                  "desired end-effector path: spline (6.2), line (6.4), circle (6.5) or sampled (path_file)",
                  choices=PATH_KINDS + (SAMPLED,)),
        Parameter("path_file", "String", SAMPLED_PATH_FILE,
                  "CSV file t,x,y [s, m, m] of the sampled path, relative to the FMU's resources folder"),
        Parameter("time_offset", "Real", 0.0, "path time minus simulation time: the outputs at t are the "
                  "path at t + time_offset", "s"),
    ]
    + [
        Parameter(p.name, p.type, p.default, f"{p.description}, for the inverse kinematics", p.unit, p.min, p.max)
        for p in _arm_parameters(("l1", "l2"))
    ]
)


def defaults(table: dict[str, Parameter]) -> dict[str, Value]:
    """name -> default value of every parameter of ``table``."""
    return {p.name: p.default for p in table.values()}


# ---------------------------------------------------------------------------------------
# values -> dataclasses (the adapters, at initialization)
# ---------------------------------------------------------------------------------------


def check_values(values: dict[str, Value], table: dict[str, Parameter]) -> None:
    """Raise ParameterError naming the first parameter of the wrong type or out of range."""
    missing = [n for n in table if n not in values]
    if missing:
        raise ParameterError(f"missing parameter(s) {', '.join(missing)}")
    for p in table.values():
        v = values[p.name]
        if p.type == "Real":
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            what = "a finite number"
        elif p.type == "Integer":
            ok, what = isinstance(v, int) and not isinstance(v, bool), "a whole number"
        elif p.type == "Boolean":
            ok, what = isinstance(v, bool), "true or false"
        else:
            ok, what = isinstance(v, str), "a string"
        if not ok:
            raise ParameterError(f"parameter {p.name} must be {what}, got {v!r}")
        if p.choices is not None and v not in p.choices:
            raise ParameterError(f"parameter {p.name} must be one of {', '.join(p.choices)}, got {v!r}")
        if p.min is not None and v < p.min or p.max is not None and v > p.max:
            lo = "-inf" if p.min is None else f"{p.min:.6g}"
            hi = "inf" if p.max is None else f"{p.max:.6g}"
            unit = f" {p.unit}" if p.unit else ""
            raise ParameterError(f"parameter {p.name} must lie in [{lo}, {hi}]{unit}, got {v!r}")


def arm_from(values: dict[str, Value]) -> ArmParameters:
    return ArmParameters(**{f.name: values[f.name] for f in fields(ArmParameters)})


def coefficients_from(values: dict[str, Value], joint: str) -> MuscleCoefficients:
    """The ``joint`` ("shoulder"/"elbow") group: a named set, or the numbers when "custom"."""
    name, unit = values[f"{joint}_set"], values["length_unit"]
    if name == CUSTOM_SET:
        return MuscleCoefficients(**{n: values[f"{joint}_{n}"] for n in _COEFF_NUMBERS}, length_unit=unit)
    return coefficient_set(name, unit)[JOINTS.index(joint)]


def actuator_from(values: dict[str, Value]) -> ActuatorParameters:
    scalars = {f.name: values[f.name] for f in fields(ActuatorParameters) if f.name not in JOINTS}
    groups = {joint: coefficients_from(values, joint) for joint in JOINTS}
    return ActuatorParameters(**scalars, **groups)


def nominal_from(values: dict[str, Value], arm: ArmParameters, act: ActuatorParameters) -> NominalPressures:
    if values["nominal_from_equilibrium"]:
        theta_eq = (values["theta1_eq"], values["theta2_eq"])
        return nominal_pressures(arm, act, theta_eq, P0bs=values["P0bs"], P0te=values["P0te"])
    return NominalPressures(**{f.name: values[f.name] for f in fields(NominalPressures)})


def plant_from(values: dict[str, Value]) -> tuple[PlantModel, State, int]:
    """(PlantModel, initial state, RK4 substeps) from the plant's parameter values."""
    check_values(values, PLANT_PARAMETERS)
    arm, act = arm_from(values), actuator_from(values)
    plant = PlantModel(arm, act, nominal_from(values, arm, act), clamp=values["clamp_pressures"])
    s0 = tuple(float(values[f"{n}_0"]) for n in PLANT_STATE_OUTPUTS)
    return plant, s0, values["substeps"]  # type: ignore[return-value]


def controller_from(values: dict[str, Value]) -> tuple[SlidingModeParameters, ControllerModel]:
    """(SlidingModeParameters, ControllerModel) from the controller's parameter values."""
    check_values(values, CONTROLLER_PARAMETERS)
    smc = SlidingModeParameters(
        **{f.name: values[_SMC_RENAME.get(f.name, f.name)] for f in fields(SlidingModeParameters)}
    )
    arm, act = arm_from(values), actuator_from(values)
    return smc, ControllerModel(arm, act, nominal_from(values, arm, act))


def trajectory_from(values: dict[str, Value], resources: str | None) -> tuple[Path, ArmParameters, float]:
    """(path, arm for the inverse kinematics, time offset [s]); a sampled path is read from
    ``path_file`` in the folder ``resources``."""
    check_values(values, TRAJECTORY_PARAMETERS)
    if values["path"] == SAMPLED:
        path: Path = read_path_csv(resource_file(resources, values["path_file"]))
    else:
        path = make_path(values["path"])
    arm = ArmParameters(l1=values["l1"], l2=values["l2"])
    return path, arm, float(values["time_offset"])


# ---------------------------------------------------------------------------------------
# dataclasses -> values (the harness)
# ---------------------------------------------------------------------------------------


def arm_values(arm: ArmParameters) -> dict[str, Value]:
    return {f.name: float(getattr(arm, f.name)) for f in fields(ArmParameters)}


def actuator_values(act: ActuatorParameters) -> dict[str, Value]:
    """Scalars, length_unit, and each group as its set name and its numbers."""
    units = {getattr(act, joint).length_unit for joint in JOINTS}
    if len(units) != 1:
        raise ParameterError(
            f"the FMUs have one length_unit for both muscle groups, got shoulder "
            f"{act.shoulder.length_unit!r} and elbow {act.elbow.length_unit!r}"
        )
    out: dict[str, Value] = {f.name: getattr(act, f.name) for f in fields(ActuatorParameters) if f.name not in JOINTS}
    for name in ("r_s", "r_e"):
        out[name] = float(out[name])
    out["length_unit"] = units.pop()
    for joint in JOINTS:
        c: MuscleCoefficients = getattr(act, joint)
        out[f"{joint}_set"] = _set_name(c, joint)
        out.update({f"{joint}_{n}": float(getattr(c, n)) for n in _COEFF_NUMBERS})
    return out


def nominal_values(nominal: NominalPressures) -> dict[str, Value]:
    """The four pressures, explicit (nominal_from_equilibrium false, theta_eq at default)."""
    out: dict[str, Value] = {f.name: float(getattr(nominal, f.name)) for f in fields(NominalPressures)}
    out.update(theta1_eq=THETA_EQ[0], theta2_eq=THETA_EQ[1], nominal_from_equilibrium=False)
    return out


def plant_values(plant: PlantModel, initial_state: State, substeps: int = DEFAULT_EXPERIMENT.substeps) -> dict[str, Value]:
    out = {**arm_values(plant.arm), **actuator_values(plant.act), **nominal_values(plant.nominal)}
    out.update({f"{n}_0": float(v) for n, v in zip(PLANT_STATE_OUTPUTS, initial_state)})
    out.update(substeps=substeps, max_internal_step=MAX_INTERNAL_STEP, clamp_pressures=bool(plant.clamp))
    return _ordered(out, PLANT_PARAMETERS)


def controller_values(params: SlidingModeParameters, model: ControllerModel) -> dict[str, Value]:
    out: dict[str, Value] = {}
    for f in fields(SlidingModeParameters):
        v = getattr(params, f.name)
        out[_SMC_RENAME.get(f.name, f.name)] = v if isinstance(v, str) else float(v)
    out.update({**arm_values(model.arm), **actuator_values(model.act), **nominal_values(model.nominal)})
    return _ordered(out, CONTROLLER_PARAMETERS)


def trajectory_values(path: Path, arm: ArmParameters, sampled_path_file: str | None = None,
                      time_offset: float = 0.0) -> dict[str, Value]:
    """The trajectory's parameters for ``path``; a SampledPath needs the name of its CSV
    in the FMU's resources (default :data:`SAMPLED_PATH_FILE`), written with
    :func:`write_path_csv` and embedded with ``build_fmus(path_csv=...)``. An
    OffsetPath becomes its inner path and ``time_offset``."""
    if isinstance(path, OffsetPath):
        path, time_offset = path.inner, time_offset + path.offset
    if isinstance(path, SampledPath):
        kind, file = SAMPLED, sampled_path_file or SAMPLED_PATH_FILE
    elif path.kind in PATH_KINDS and type(make_path(path.kind)) is type(path):
        kind, file = path.kind, sampled_path_file or SAMPLED_PATH_FILE
    else:
        raise ParameterError(f"path {path!r} cannot be given to the TrajectorySource: expected one of "
                             f"{', '.join(PATH_KINDS)} or a SampledPath")
    out = {"path": kind, "path_file": file, "time_offset": float(time_offset),
           "l1": float(arm.l1), "l2": float(arm.l2)}
    return _ordered(out, TRAJECTORY_PARAMETERS)


def start_values(loop: ClosedLoop, sampled_path_file: str | None = None) -> dict[str, dict[str, Value]]:
    """Every start value of the instances "trajectory", "controller", "plant" under which
    the Gauss–Seidel co-simulation of the three FMUs equals ``reference.simulate(loop)``.

    The trajectory uses the plant's true link lengths (as the reference does); the plant
    starts at ``loop.initial_state`` or at rest on the path's first point; its RK4
    substeps are the experiment's. For a SampledPath, ``sampled_path_file`` names its
    CSV inside the TrajectorySource's resources.
    """
    exp = loop.experiment
    s0 = loop.initial_state
    if s0 is None:
        _, ref0 = joint_reference(loop.path, exp.time(0), loop.plant.arm)
        s0 = (ref0.theta[0], ref0.theta[1], 0.0, 0.0)
    return {
        "trajectory": trajectory_values(loop.path, loop.plant.arm, sampled_path_file),
        "controller": controller_values(loop.controller, loop.model),
        "plant": plant_values(loop.plant, s0, exp.substeps),
    }


def _ordered(values: dict[str, Value], table: dict[str, Parameter]) -> dict[str, Value]:
    extra = set(values) - set(table)
    missing = set(table) - set(values)
    if extra or missing:
        raise RuntimeError(f"parameter values do not match the table: extra {sorted(extra)}, missing {sorted(missing)}")
    return {n: values[n] for n in table}


# ---------------------------------------------------------------------------------------
# sampled paths in the FMU's resources
# ---------------------------------------------------------------------------------------


def resource_file(resources: str | None, name: str) -> str:
    """The file ``name`` inside the folder ``resources``; relative names only, no way out."""
    if not name:
        raise ParameterError("path_file is empty: expected a CSV file name relative to the FMU's resources")
    parts = name.replace("\\", "/").split("/")
    if name.startswith(("/", "\\")) or os.path.isabs(name) or ":" in parts[0] or ".." in parts:
        raise ParameterError(f"path_file must be relative to the FMU's resources folder, got {name!r}")
    if not resources:
        raise ParameterError(f"the FMU's resources folder is unknown, cannot read path_file {name!r}")
    return os.path.join(resources, *parts)


def read_path_csv(file: str | os.PathLike) -> SampledPath:
    """A SampledPath from a CSV with header ``t,x,y`` [s, m, m]; '#' lines are comments."""
    rows: list[tuple[float, float, float]] = []
    try:
        with open(file, newline="", encoding="utf-8") as fh:
            lines = [(i, line) for i, line in enumerate(fh, 1) if line.strip() and not line.lstrip().startswith("#")]
    except OSError as exc:
        raise ParameterError(f"cannot read the sampled path {os.fspath(file)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"sampled path {os.fspath(file)!r} is not a text file (a t,x,y CSV was expected)") from None
    if not lines:
        raise ParameterError(f"sampled path {os.fspath(file)!r} is empty: expected a header t,x,y and samples")
    header = [h.strip().lower() for h in next(csv.reader([lines[0][1]]))]
    if header != ["t", "x", "y"]:
        raise ParameterError(f"sampled path {os.fspath(file)!r}: expected the header t,x,y, got {','.join(header)}")
    for lineno, row in zip((i for i, _ in lines[1:]), csv.reader([line for _, line in lines[1:]])):
        try:
            t, x, y = (float(v) for v in row)
        except ValueError:
            raise ParameterError(
                f"sampled path {os.fspath(file)!r} line {lineno}: expected three numbers t,x,y, got {','.join(row)!r}"
            ) from None
        rows.append((t, x, y))
    return SampledPath([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows])


def write_path_csv(path: SampledPath, file: str | os.PathLike) -> None:
    """Write ``path``'s samples as ``t,x,y`` with round-trip exact numbers (repr)."""
    with open(file, "w", newline="", encoding="utf-8") as fh:
        fh.write("t,x,y\n")
        for t, x, y in zip(path.t, path.x, path.y):
            fh.write(f"{t!r},{x!r},{y!r}\n")
