"""The batch kernels (harness.batch) equal the scalar pmarm_models functions, one by one.

Each test draws a batch of n random samples (plants with coefficients nominal·(1 + s·u),
|u| < 1, s ≤ 0.9, length unit m or cm; masses 2–40 kg; states in the joint ranges, rates
up to ±8 rad/s; commands ±300 kPa; random inflation directions), evaluates the batch
kernel once on the arrays and the scalar function once per sample, and requires
|batch − scalar| ≤ 1e-12 · max(1, |scalar|): relative for the large quantities (forces in
N, torques in N m, pressures in kPa), absolute below 1.
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.batch import kernels as K
from harness.batch.control import Model, control_law
from harness.batch.plant import Plant
from pmarm_models import actuation as A
from pmarm_models import arm as R
from pmarm_models.actuation import ActuatorParameters, NominalPressures
from pmarm_models.arm import ArmParameters
from pmarm_models.muscle import IDEAL, MuscleCoefficients, muscle_force
from pmarm_models.plant import PlantModel
from pmarm_models.sliding_mode import ControllerModel, JointReference, SlidingModeParameters
from pmarm_models.sliding_mode import control_law as scalar_control_law

NAMES = K.COEFFICIENT_NAMES
TOL = 1e-12


def assert_equal_to_1e12(batch, scalar) -> None:
    b, s = np.asarray(batch, dtype=float), np.asarray(scalar, dtype=float)
    b = np.broadcast_to(b, s.shape)
    err = np.abs(b - s) / np.maximum(1.0, np.abs(s))
    assert np.all(err <= TOL), f"largest relative difference {err.max():.3g} at {np.argmax(err)}"


class Case:
    """n random samples: plants, states, commands and directions (numpy arrays)."""

    def __init__(self, seed: int, n: int, spread: float, unit: str):
        rng = np.random.default_rng(seed)
        nominal = np.array([IDEAL.numbers()[k] for k in NAMES] * 2)
        self.n, self.unit, self.scale = n, unit, {"m": 1.0, "cm": 100.0}[unit]
        self.coefficients = nominal * (1 + spread * rng.uniform(-1, 1, (n, 16)))
        self.masses = rng.uniform(2.0, 40.0, n)
        self.theta = (rng.uniform(-1.5, 1.5, n), rng.uniform(0.05, 3.09, n))
        self.dtheta = (rng.uniform(-8, 8, n), rng.uniform(-8, 8, n))
        self.dp = (rng.uniform(-300, 300, n), rng.uniform(-300, 300, n))
        self.prev = (rng.uniform(-300, 300, n), rng.uniform(-300, 300, n))
        self.prev[0][: n // 3] = self.dp[0][: n // 3]  # some commands unchanged: the status is kept
        self.direction = tuple(rng.choice(np.array([-1, 1], dtype=np.int8), n) for _ in range(2))
        self.P = tuple(rng.uniform(150, 700, n) for _ in range(4))
        self.nominal = NominalPressures(*rng.uniform(250, 450, 4))
        self.act_params = dict(n_s=int(rng.integers(1, 9)), n_e=int(rng.integers(1, 9)),
                               r_s=float(rng.uniform(0.02, 0.1)), r_e=float(rng.uniform(0.02, 0.1)))

    # the batch objects
    def muscles(self, joint: int) -> K.Muscles:
        return K.Muscles.from_columns(self.coefficients[:, 8 * joint: 8 * joint + 8], self.scale)

    def act(self) -> K.Actuator:
        p = self.act_params
        return K.Actuator(p["n_s"], p["n_e"], p["r_s"], p["r_e"], self.muscles(0), self.muscles(1))

    def arm(self) -> K.Arm:
        return K.Arm.of(ArmParameters(), self.masses, self.masses)

    # sample i as pmarm_models objects and tuples
    def coefficients_of(self, i: int, joint: int) -> MuscleCoefficients:
        row = self.coefficients[i, 8 * joint: 8 * joint + 8]
        return MuscleCoefficients(**dict(zip(NAMES, map(float, row))), length_unit=self.unit)

    def act_of(self, i: int) -> ActuatorParameters:
        return ActuatorParameters(**self.act_params, shoulder=self.coefficients_of(i, 0), elbow=self.coefficients_of(i, 1))

    def arm_of(self, i: int) -> ArmParameters:
        return ArmParameters(m1=float(self.masses[i]), m2=float(self.masses[i]))

    def at(self, i: int, pair):
        return tuple(float(v[i]) if np.ndim(v) else float(v) for v in pair)

    def dir_of(self, i: int):
        return (int(self.direction[0][i]), int(self.direction[1][i]))


@st.composite
def cases(draw) -> Case:
    return Case(draw(st.integers(0, 2**32 - 1)), draw(st.integers(1, 12)), draw(st.floats(0.0, 0.9)),
                draw(st.sampled_from(["m", "cm"])))


def per_sample(case: Case, f):
    """[f(i) for each sample], as an array (n, ...)."""
    return np.array([f(i) for i in range(case.n)], dtype=float)


@settings(max_examples=60, deadline=None)
@given(case=cases(), joint=st.integers(0, 1))
def test_muscle_force(case, joint):
    x, dx, P = case.theta[1] * 0.1, case.dtheta[0] * 0.1, case.P[0]
    inflating = case.direction[0] > 0
    batch = K.muscle_force(case.muscles(joint), P, x, dx, inflating)
    scalar = per_sample(case, lambda i: muscle_force(
        case.coefficients_of(i, joint), float(P[i]), float(x[i]), float(dx[i]), bool(inflating[i])))
    assert_equal_to_1e12(batch, scalar)


@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_contractions_pressures_and_directions(case):
    act = case.act()
    x, dx = K.contractions(case.theta, case.dtheta, act)
    scalar = per_sample(case, lambda i: sum(A.contractions(case.at(i, case.theta), case.at(i, case.dtheta), case.act_of(i)), ()))
    assert_equal_to_1e12(np.array(x + dx).T, scalar)
    P = K.pressures(case.nominal, case.dp)
    assert_equal_to_1e12(np.array(P).T, per_sample(case, lambda i: A.pressures(case.nominal, case.at(i, case.dp))))
    assert_equal_to_1e12(np.array(K.clamp_pressures(case.P)).T,
                         per_sample(case, lambda i: A.clamp_pressures(case.at(i, case.P))))
    d = K.update_direction(case.prev, case.dp, case.direction)
    expected = per_sample(case, lambda i: A.update_direction(case.at(i, case.prev), case.at(i, case.dp), case.dir_of(i)))
    assert np.array_equal(np.array(d).T, expected)


@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_joint_torques(case):
    batch = K.joint_torques(case.theta, case.dtheta, case.P, case.direction, case.act())
    scalar = per_sample(case, lambda i: A.joint_torques(
        case.at(i, case.theta), case.at(i, case.dtheta), case.at(i, case.P), case.dir_of(i), case.act_of(i)))
    assert_equal_to_1e12(np.array(batch).T, scalar)


@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_affine_torques_tau0_tau1(case):
    tau0, tau1 = K.affine_torques(case.theta, case.dtheta, case.nominal, case.direction, case.act())
    scalar = per_sample(case, lambda i: sum(A.affine_torques(
        case.at(i, case.theta), case.at(i, case.dtheta), case.nominal, case.dir_of(i), case.act_of(i)), ()))
    assert_equal_to_1e12(np.array(tau0 + tau1).T, scalar)


@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_arm_inertia_coriolis_gravity(case):
    arm = case.arm()
    d11, d12, d22 = K.inertia(case.theta, arm)
    D = per_sample(case, lambda i: np.ravel(R.inertia(case.at(i, case.theta), case.arm_of(i))))
    assert_equal_to_1e12(np.array([d11, d12, d12, np.broadcast_to(d22, d11.shape)]).T, D)
    C00, C01, C10 = K.coriolis(case.theta, case.dtheta, arm)
    C = per_sample(case, lambda i: np.ravel(R.coriolis(case.at(i, case.theta), case.at(i, case.dtheta), case.arm_of(i))))
    assert_equal_to_1e12(np.array([C00, C01, C10, np.zeros(case.n)]).T, C)
    f = K.gravity(case.theta, arm)
    assert_equal_to_1e12(np.array(f).T, per_sample(case, lambda i: R.gravity(case.at(i, case.theta), case.arm_of(i))))


@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_forward_dynamics(case):
    tau = (case.dp[0] * 2, case.dp[1])  # torques of ±600 and ±300 N m
    batch = K.forward_dynamics(case.theta, case.dtheta, tau, case.arm())
    scalar = per_sample(case, lambda i: R.forward_dynamics(
        case.at(i, case.theta), case.at(i, case.dtheta), case.at(i, tau), case.arm_of(i)))
    assert_equal_to_1e12(np.array(batch).T, scalar)


@settings(max_examples=60, deadline=None)
@given(case=cases())
def test_drift_and_gain(case):
    a, G = K.drift_and_gain(case.theta, case.dtheta, case.arm(), case.act(), case.nominal, case.direction)
    batch = np.array([a[0], a[1], G[0][0], G[0][1], G[1][0], G[1][1]]).T

    def scalar(i):
        a_s, G_s = A.drift_and_gain(case.at(i, case.theta), case.at(i, case.dtheta), case.arm_of(i), case.act_of(i),
                                    case.nominal, case.dir_of(i))
        return [*a_s, *np.ravel(G_s)]

    assert_equal_to_1e12(batch, per_sample(case, scalar))


@settings(max_examples=60, deadline=None)
@given(case=cases(), mode=st.sampled_from(["fixed", "bound"]), offset=st.floats(-0.5, 0.5))
def test_control_law(case, mode, offset):
    """The controller's own (scalar, ideal) model, every sample its own state and status."""
    p = SlidingModeParameters(gain_mode=mode, delta12=0.1 if mode == "bound" else 0.0)
    arm, act = ArmParameters(), ActuatorParameters(**case.act_params)
    model = ControllerModel(arm, act, case.nominal)
    ref = JointReference((0.1 + offset, 1.2 - offset), (0.3, -0.4 + offset), (2.0 * offset, -1.0))
    u = control_law(case.theta, case.dtheta, ref, p, Model.of(model), case.direction)
    batch = np.array([*u.dp, *u.sigma, *np.broadcast_arrays(*u.k, u.dp[0])[:2], *u.error]).T

    def scalar(i):
        v = scalar_control_law(case.at(i, case.theta), case.at(i, case.dtheta), ref, p, model, case.dir_of(i))
        return [*v.dp, *v.sigma, *v.k, *v.error]

    assert_equal_to_1e12(batch, per_sample(case, scalar))


@settings(max_examples=40, deadline=None)
@given(case=cases(), substeps=st.integers(1, 3), h=st.sampled_from([0.01, 0.005, 0.02]), clamp=st.booleans())
def test_plant_rk4_step(case, substeps, h, clamp):
    """PlantModel.step: RK4 under Δp held, with substeps, the valve clamp and each status."""
    plant = Plant(case.arm(), case.act(), case.nominal, clamp)
    s = (*case.theta, *case.dtheta)
    batch = plant.step(s, plant.held(case.dp, case.direction), h, substeps)

    def scalar(i):
        p = PlantModel(case.arm_of(i), case.act_of(i), case.nominal, clamp)
        return p.step(case.at(i, s), case.at(i, case.dp), case.dir_of(i), h, substeps)

    assert_equal_to_1e12(np.array(batch).T, per_sample(case, scalar))


def test_a_scalar_plant_through_the_batch_code_is_the_scalar_plant():
    """Plant.of / Arm.of / Muscles.of: one pmarm_models plant as a batch of one."""
    from pmarm_models.reference import paper_loop

    loop = paper_loop("circle", "set2", 12.0, length_unit="cm")
    s, dp, d = (-0.3, 1.4, 0.5, -0.7), (40.0, -25.0), (1, -1)
    plant = Plant.of(loop.plant)
    one = tuple(np.array([v]) for v in s)
    batch = plant.step(one, plant.held(tuple(np.array([v]) for v in dp), tuple(np.array([v]) for v in d)), 0.01)
    assert_equal_to_1e12(np.ravel(batch), loop.plant.step(s, dp, d, 0.01))


def test_muscles_columns_are_the_coefficients_in_field_order():
    block = np.arange(16.0).reshape(2, 8) + 1
    m = K.Muscles.from_columns(block, 100.0)
    assert [getattr(m, k)[1] for k in NAMES] == list(block[1])
    assert m.scale == 100.0 and tuple(NAMES) == tuple(IDEAL.numbers())
    assert math.isclose(m.K1_si()[0], 400.0)
