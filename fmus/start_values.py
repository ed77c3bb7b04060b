"""Dataclasses → FMU parameter values (the harness side of :mod:`fmus.parameters`).

:func:`start_values` gives, for a :class:`~pmarm_models.reference.ClosedLoop`, every
start value of the instances "trajectory", "controller" and "plant" under which the
co-simulation of the three FMUs equals ``pmarm_models.reference.simulate(loop)``.
"""
from __future__ import annotations

from dataclasses import fields

from pmarm_models.actuation import ActuatorParameters, NominalPressures
from pmarm_models.arm import ArmParameters
from pmarm_models.equilibrium import THETA_EQ
from pmarm_models.errors import ParameterError
from pmarm_models.muscle import MuscleCoefficients
from pmarm_models.paths import PATH_KINDS, DesiredPath, OffsetPath, SampledPath, joint_reference, make_path
from pmarm_models.plant import MAX_INTERNAL_STEP, PlantModel, State
from pmarm_models.reference import ClosedLoop
from pmarm_models.signals import PLANT_STATE_OUTPUTS
from pmarm_models.sliding_mode import ControllerModel, SlidingModeParameters

from .parameters import (
    _COEFF_NUMBERS, _SMC_RENAME, CONTROLLER_PARAMETERS, DEFAULT_EXPERIMENT, JOINTS, PLANT_PARAMETERS, SAMPLED,
    SAMPLED_PATH_FILE, TRAJECTORY_PARAMETERS, Parameter, Value, _set_name, check_value,
)

__all__ = [
    "arm_values", "actuator_values", "nominal_values", "plant_values", "controller_values", "trajectory_values",
    "start_values", "check_start_values",
]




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


def trajectory_values(path: DesiredPath, arm: ArmParameters, sampled_path_file: str | None = None,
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
    s0 = loop.initial_state
    if s0 is None:
        _, ref0 = joint_reference(loop.path, loop.experiment.time(0), loop.plant.arm)
        s0 = (ref0.theta[0], ref0.theta[1], 0.0, 0.0)
    return _values(loop, s0, sampled_path_file)


def _values(loop: ClosedLoop, s0: State, sampled_path_file: str | None = None) -> dict[str, dict[str, Value]]:
    return {
        "trajectory": trajectory_values(loop.path, loop.plant.arm, sampled_path_file),
        "controller": controller_values(loop.controller, loop.model),
        "plant": plant_values(loop.plant, s0, loop.experiment.substeps),
    }


_TABLES = {"trajectory": TRAJECTORY_PARAMETERS, "controller": CONTROLLER_PARAMETERS, "plant": PLANT_PARAMETERS}


def check_start_values(loop: ClosedLoop) -> None:
    """ParameterError naming the first ``instance.parameter`` of :func:`start_values` that the
    unit would refuse: not of its FMI type (an Integer is 32-bit), not a choice, outside
    [min, max]. The plant's initial state, free Reals, is not computed here (where the
    path starts out of reach, the run says so itself)."""
    values = _values(loop, loop.initial_state or (0.0, 0.0, 0.0, 0.0))
    for instance, given in values.items():
        for name, value in given.items():
            try:
                check_value(_TABLES[instance][name], value)
            except ParameterError as exc:
                raise ParameterError(f"{instance}.{name}: {exc}") from None


def _ordered(values: dict[str, Value], table: dict[str, Parameter]) -> dict[str, Value]:
    extra = set(values) - set(table)
    missing = set(table) - set(values)
    if extra or missing:
        raise RuntimeError(f"parameter values do not match the table: extra {sorted(extra)}, missing {sorted(missing)}")
    return {n: values[n] for n in table}
