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

Units, descriptions and ranges are the dataclass fields' metadata (``pmarm_models.fields``).
The other direction, dataclasses → start values (the harness), is :mod:`fmus.start_values`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Union

from pmarm_models.actuation import ActuatorParameters, NominalPressures
from pmarm_models.arm import ArmParameters
from pmarm_models.equilibrium import THETA_EQ, nominal_pressures
from pmarm_models.errors import ParameterError
from pmarm_models.fields import meta
from pmarm_models.muscle import (
    COEFFICIENT_SETS,
    P_MAX_KPA,
    P_MIN_KPA,
    MuscleCoefficients,
    coefficient_set,
)
from pmarm_models.paths import PATH_KINDS, DesiredPath, make_path
from pmarm_models.plant import MAX_INTERNAL_STEP, PlantModel, State
from pmarm_models.reference import Experiment
from pmarm_models.signals import PLANT_STATE_OUTPUTS

from .path_csv import read_path_csv, resource_file
from pmarm_models.sliding_mode import ControllerModel, SlidingModeParameters
from pmarm_models.actuation import JOINTS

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
    "check_value",
    "FMI_INTEGER_RANGE",
    "arm_from",
    "coefficients_from",
    "actuator_from",
    "nominal_from",
    "plant_from",
    "controller_from",
    "trajectory_from",
]

Value = Union[float, int, bool, str]

CUSTOM_SET = "custom"  # coefficient set given number by number
SAMPLED = "sampled"  # path kind of a CSV path
SAMPLED_PATH_FILE = "path.csv"  # where build_fmus(path_csv=...) puts the CSV, relative to resources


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


_SMC_RENAME = {"k1": "k1_fixed", "k2": "k2_fixed"}  # outputs k1, k2 keep the signals.py names


def _param(name: str, default: Value, info: dict, description: str | None = None) -> Parameter:
    """The FMU parameter of a dataclass field (its ``pmarm_models.fields.param`` metadata)."""
    kind = _fmi_type(default)
    return Parameter(
        name=name,
        type=kind,
        default=default,
        description=description or info["description"],
        unit=info["unit"] if kind == "Real" else None,
        min=info["min"],
        max=info["max"],
        choices=info["choices"],
    )


def _from_fields(cls, instance, rename: dict | None = None, skip: tuple[str, ...] = ()) -> list[Parameter]:
    """One Parameter per dataclass field: name (renamed), default from ``instance``."""
    rename = rename or {}
    return [
        _param(rename.get(f.name, f.name), getattr(instance, f.name), meta(f))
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
    ps = _from_fields(ArmParameters, DEFAULT_ARM)
    return [p for p in ps if names is None or p.name in names]


def _actuator_parameters() -> list[Parameter]:
    ps = _from_fields(ActuatorParameters, DEFAULT_ACT, skip=JOINTS)
    coefficient = {f.name: meta(f) for f in fields(MuscleCoefficients)}
    ps.append(_param("length_unit", DEFAULT_ACT.shoulder.length_unit, coefficient["length_unit"]))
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
            info = coefficient[name]
            ps.append(_param(f"{joint}_{name}", getattr(c, name), info,
                             f"{joint} {info['description']}; used when {joint}_set = {CUSTOM_SET}"))
    return ps


def _nominal_parameters() -> list[Parameter]:
    ps = _from_fields(NominalPressures, DEFAULT_NOMINAL)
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
                  f"limit the applied pressures to the valid band [{P_MIN_KPA}, {P_MAX_KPA}] kPa, as a real valve "
                  "would (false: the paper's model; excursions are only flagged)"),
    ]
)

_LAW_PARAMETERS = _from_fields(SlidingModeParameters, DEFAULT_CONTROLLER, rename=_SMC_RENAME)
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


FMI_INTEGER_RANGE = (-2**31, 2**31 - 1)  # fmi2Integer is a 32-bit int


def check_values(values: dict[str, Value], table: dict[str, Parameter]) -> None:
    """Raise ParameterError naming the first parameter of the wrong type or out of range."""
    missing = [n for n in table if n not in values]
    if missing:
        raise ParameterError(f"missing parameter(s) {', '.join(missing)}")
    for p in table.values():
        check_value(p, values[p.name])


def check_value(p: Parameter, v: Value) -> None:
    """Raise ParameterError if ``v`` is not a value of ``p``: its FMI type (an Integer is
    32-bit), its choices, its declared [min, max]."""
    if p.type == "Real":
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        what = "a finite number"
    elif p.type == "Integer":
        ok = isinstance(v, int) and not isinstance(v, bool) and FMI_INTEGER_RANGE[0] <= v <= FMI_INTEGER_RANGE[1]
        what = f"a whole number in [{FMI_INTEGER_RANGE[0]}, {FMI_INTEGER_RANGE[1]}] (FMI Integer, 32 bits)"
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


def trajectory_from(values: dict[str, Value], resources: str | None) -> tuple[DesiredPath, ArmParameters, float]:
    """(path, arm for the inverse kinematics, time offset [s]); a sampled path is read from
    ``path_file`` in the folder ``resources``."""
    check_values(values, TRAJECTORY_PARAMETERS)
    if values["path"] == SAMPLED:
        path: DesiredPath = read_path_csv(resource_file(resources, values["path_file"]))
    else:
        path = make_path(values["path"])
    arm = ArmParameters(l1=values["l1"], l2=values["l2"])
    return path, arm, float(values["time_offset"])
