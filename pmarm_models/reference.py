"""The monolithic closed loop (the oracle for FMU exchange); its metrics are :mod:`pmarm_models.metrics`.

Semantics, identical to the co-simulation of the three FMUs (harness.cosim.execution):
at each communication point t_k = t0 + k h the trajectory gives the reference at t_k,
the plant its state at t_k, and the controller computes Δp_k from them with the
inflation status of its own earlier commands (c_{-1} = 0); the command is held over
[t_k, t_{k+1}] while the plant integrates with RK4.

coupling = "gauss-seidel" (the default): the plant receives Δp_k at t_k, no delay.
coupling = "jacobi": every unit steps from t_k with the inputs transferred at the end of
the previous step, so the plant receives the controller's output as it was read after
the controller's previous step: d_{k+1} = law(inputs of t_k, the controller's
inflation status after committing c_k); d_0 = c_0 from the initialization. A one-step
delay.

Rows of the time series are the values delivered at t_k (k = 0..N): the state, the
reference, the command applied over [t_k, t_{k+1}] and the pressures and torques under
it. At t_N the command is what the controller would apply next.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import isfinite

from .actuation import INITIAL_DIRECTION, ActuatorParameters, update_direction
from .arm import ArmParameters
from .equilibrium import THETA_EQ, nominal_pressures
from .errors import ModelError, NonFiniteStateError, ParameterError
from . import signals
from .muscle import coefficient_set
from .paths import DesiredPath, joint_reference, make_path
from .plant import PlantModel, State, rk4_substeps
from .sliding_mode import ControllerModel, SlidingModeParameters, control_values
from .timegrid import grid_steps

__all__ = ["COUPLINGS", "COLUMNS", "Experiment", "ClosedLoop", "paper_loop", "simulate", "simulate_until_stop"]

COUPLINGS = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class Experiment:
    """Time grid and evaluation window.

    stop_time [s], step: communication step h [s], substeps: RK4 steps per h (at least:
    none is longer than plant.MAX_INTERNAL_STEP, see plant.rk4_substeps),
    transient [s]: errors count from t ≥ transient, coupling: see the module docstring.
    """

    start_time: float = 0.0
    stop_time: float = 5.0
    step: float = 0.01
    substeps: int = 1
    transient: float = 1.0
    coupling: str = "gauss-seidel"

    def __post_init__(self) -> None:
        grid_steps(self.start_time, self.stop_time, self.step)
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ParameterError(f"substeps must be a whole number >= 1, got {self.substeps!r}")
        if self.coupling not in COUPLINGS:
            raise ParameterError(f"coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")

    @property
    def n_steps(self) -> int:
        return grid_steps(self.start_time, self.stop_time, self.step)

    def time(self, k: int) -> float:
        """t_k = t0 + k h (integer step counting, no drift)."""
        return self.start_time + k * self.step

    @property
    def rk4_steps(self) -> int:
        """The RK4 steps the plant takes per communication step: ``substeps``, or more so
        that none is longer than plant.MAX_INTERNAL_STEP (plant.rk4_substeps)."""
        return rk4_substeps(self.step, self.substeps)


@dataclass(frozen=True)
class ClosedLoop:
    """One closed-loop experiment: the actual plant, the controller and the path."""

    plant: PlantModel
    controller: SlidingModeParameters
    model: ControllerModel
    path: DesiredPath
    experiment: Experiment = field(default_factory=Experiment)
    initial_state: State | None = None  # None: at rest on the path's first point


def paper_loop(
    path: str | DesiredPath = "spline",
    coefficients: str = "set1",
    mass: float = 10.0,
    length_unit: str = "m",
    controller_mass: float = 10.0,
    experiment: Experiment | None = None,
    controller: SlidingModeParameters | None = None,
) -> ClosedLoop:
    """A Section VI experiment: plant with Table I ``coefficients`` and link masses
    ``mass``; the controller's model has ideal coefficients and ``controller_mass``;
    nominal pressures from Section IV with the controller's model."""
    s, e = coefficient_set(coefficients, length_unit)
    si, ei = coefficient_set("ideal", length_unit)
    model_arm = ArmParameters(m1=controller_mass, m2=controller_mass)
    model_act = ActuatorParameters(shoulder=si, elbow=ei)
    nominal = nominal_pressures(model_arm, model_act, THETA_EQ)
    plant = PlantModel(ArmParameters(m1=mass, m2=mass), ActuatorParameters(shoulder=s, elbow=e), nominal)
    return ClosedLoop(
        plant=plant,
        controller=controller or SlidingModeParameters(),
        model=ControllerModel(model_arm, model_act, nominal),
        path=make_path(path) if isinstance(path, str) else path,
        experiment=experiment or Experiment(),
    )


# the columns of simulate(), in order: time, every output of the three units, the errors θ − θ*
COLUMNS = ("time", *signals.TRAJECTORY_OUTPUTS, *signals.PLANT_OUTPUTS, *signals.CONTROLLER_OUTPUTS, "e1", "e2")


def simulate(loop: ClosedLoop) -> dict[str, list[float]]:
    """Run the closed loop; columns: :data:`COLUMNS`. Raises WorkspaceError /
    NonFiniteStateError with the time (:func:`simulate_until_stop` keeps the rows before it)."""
    columns, error = simulate_until_stop(loop)
    if error is not None:
        raise error
    return columns


def simulate_until_stop(loop: ClosedLoop, stops: tuple[type[BaseException], ...] = (ModelError,)
                        ) -> tuple[dict[str, list[float]], BaseException | None]:
    """The columns of the rows computed (:data:`COLUMNS`) and the exception of ``stops``
    (default: a ModelError; a caller may add KeyboardInterrupt) that stopped the run before
    its end (None when it completed)."""
    rows: list[tuple[float, ...]] = []  # one per t_k, in the order of COLUMNS
    try:
        _simulate(loop, rows.append)
    except stops as exc:
        return _columns(rows), exc
    return _columns(rows), None


def _columns(rows: list[tuple[float, ...]]) -> dict[str, list[float]]:
    if not rows:
        return {name: [] for name in COLUMNS}
    return {name: list(column) for name, column in zip(COLUMNS, zip(*rows))}


def _simulate(loop: ClosedLoop, record) -> None:
    exp, plant, ctrl, model = loop.experiment, loop.plant, loop.controller, loop.model
    arm_ref = plant.arm  # the reference uses the true link lengths (known exactly)
    n, h = exp.n_steps, exp.step
    substeps = exp.rk4_steps

    t0 = exp.time(0)
    p0, ref0 = joint_reference(loop.path, t0, arm_ref)
    s: State = loop.initial_state or (ref0.theta[0], ref0.theta[1], 0.0, 0.0)
    c_dir = INITIAL_DIRECTION  # controller's own status, from its own commands
    c_prev = (0.0, 0.0)
    p_dir = INITIAL_DIRECTION  # plant's status, from the commands it receives
    p_prev = (0.0, 0.0)
    delivered = None  # jacobi: what the plant receives next
    jacobi = exp.coupling == "jacobi"

    for k in range(n + 1):
        t = exp.time(k)
        p, ref = (p0, ref0) if k == 0 else joint_reference(loop.path, t, arm_ref)
        theta, dtheta = (s[0], s[1]), (s[2], s[3])
        dp, sigma, gain, e = control_values(theta, dtheta, ref, ctrl, model, c_dir)
        if not (isfinite(dp[0]) and isfinite(dp[1])):
            raise NonFiniteStateError(f"the controller command became non-finite at t = {t:.6g} s: {dp}")
        if jacobi:
            applied = dp if delivered is None else delivered
        else:
            applied = dp
        # the controller commits c_k; its status follows its own commands
        c_dir = update_direction(c_prev, dp, c_dir)
        c_prev = dp
        if jacobi:
            delivered = control_values(theta, dtheta, ref, ctrl, model, c_dir)[0]
        p_dir = update_direction(p_prev, applied, p_dir)
        p_prev = applied
        held = plant.hold(applied, p_dir)
        x, y, P, tau, _ = plant.output_values(s, applied, p_dir, held)
        th, dth, ddth = ref.theta, ref.dtheta, ref.ddtheta
        record((
            t, th[0], th[1], dth[0], dth[1], ddth[0], ddth[1], p.x, p.y,
            s[0], s[1], s[2], s[3], x, y, P[0], P[1], P[2], P[3], tau[0], tau[1],
            applied[0], applied[1], sigma[0], sigma[1], gain[0], gain[1], e[0], e[1],
        ))
        if k == n:
            break
        try:
            s = plant.step(s, applied, p_dir, h, substeps, held)
        except NonFiniteStateError as exc:
            raise NonFiniteStateError(f"{exc} during the step from t = {t:.6g} s") from None
