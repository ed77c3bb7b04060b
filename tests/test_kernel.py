"""The fused kernels (pmarm_models.kernel) against the generic functions they replace in the loop.

Each fast path must return exactly (==, not approximately) what the generic composition
returns: MuscleCoefficients.law against F, B, K; kernel.torques and
kernel.accelerations against actuation.joint_torques and arm.forward_dynamics;
ControllerModel.drift_and_gain against actuation.drift_and_gain; joint_reference
against inverse_kinematics, jacobian, jacobian_dot and solve2; PlantModel.step against
a classical RK4 over PlantModel.derivatives written here. The run-constant caches must
not leak into equality, ``replace`` or pickling.
"""
from __future__ import annotations

import math
import pickle
from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st

from pmarm_models import kernel
from pmarm_models.actuation import ActuatorParameters, NominalPressures, drift_and_gain, joint_torques
from pmarm_models.arm import ArmParameters, forward_dynamics, inverse_kinematics, jacobian, jacobian_dot
from pmarm_models.linalg2 import solve2
from pmarm_models.muscle import COEFFICIENT_SETS, MuscleCoefficients, coefficient_set
from pmarm_models.paths import CirclePath, LinePath, SplinePath, joint_reference
from pmarm_models.plant import PlantModel
from pmarm_models.reference import paper_loop, simulate
from pmarm_models.sliding_mode import ControllerModel

HALF_PI = math.pi / 2

theta1s = st.floats(-HALF_PI + 1e-3, HALF_PI - 1e-3)
theta2s = st.floats(1e-3, math.pi - 1e-3)
rates = st.floats(-5.0, 5.0)
kpa = st.floats(150.0, 700.0)
signs = st.sampled_from([1, -1])
units = st.sampled_from(["m", "cm"])
coefficient = st.floats(-10.0, 200.0)


@st.composite
def muscles(draw, printed_only=False):
    """A Table I set, or arbitrary coefficients (not only the printed ones)."""
    if printed_only or draw(st.booleans()):
        return coefficient_set(draw(st.sampled_from(COEFFICIENT_SETS)), draw(units))[draw(st.integers(0, 1))]
    names = ("F0", "F1", "K0", "K1", "B0i", "B1i", "B0d", "B1d")
    return MuscleCoefficients(**{n: draw(coefficient) for n in names}, length_unit=draw(units))


@st.composite
def actuators(draw, printed_only=False):
    return ActuatorParameters(
        n_s=draw(st.integers(1, 8)), n_e=draw(st.integers(1, 8)),
        r_s=draw(st.floats(0.02, 0.1)), r_e=draw(st.floats(0.02, 0.1)),
        shoulder=draw(muscles(printed_only)), elbow=draw(muscles(printed_only)),
    )


@st.composite
def arms(draw):
    length, mass = st.floats(0.1, 1.0), st.floats(0.5, 30.0)
    return ArmParameters(
        l1=draw(length), l2=draw(length), lc1=draw(length), lc2=draw(length),
        m1=draw(mass), m2=draw(mass), g=draw(st.floats(0.0, 20.0)),
    )


states = st.tuples(theta1s, theta2s, rates, rates)
directions = st.tuples(signs, signs)
pressure_sets = st.tuples(kpa, kpa, kpa, kpa)


@settings(max_examples=200, deadline=None)
@given(c=muscles(), P=kpa, inflating=st.booleans())
def test_law_is_F_B_K(c, P, inflating):
    assert c.law(P, inflating) == (c.F(P), c.B(P, inflating), c.K(P))


@settings(max_examples=300, deadline=None)
@given(arm=arms(), act=actuators(), s=states, P=pressure_sets, direction=directions)
def test_accelerations_are_joint_torques_and_forward_dynamics(arm, act, s, P, direction):
    theta, dtheta = s[:2], s[2:]
    m = kernel.held_muscles(act, P, direction)
    tau = joint_torques(theta, dtheta, P, direction, act)
    assert kernel.torques(*s, kernel.pulleys(act), m) == tau
    got = kernel.accelerations(*s, arm.constants, kernel.pulleys(act), m)
    assert got[:2] == tau
    assert got[2:] == forward_dynamics(theta, dtheta, tau, arm)


@settings(max_examples=300, deadline=None)
@given(arm=arms(), act=actuators(), s=states, P0=pressure_sets, direction=directions)
def test_model_drift_and_gain_is_the_generic_one(arm, act, s, P0, direction):
    nominal = NominalPressures(*P0)
    model = ControllerModel(arm, act, nominal)
    expected = drift_and_gain(s[:2], s[2:], arm, act, nominal, direction)
    assert model.drift_and_gain(s[:2], s[2:], direction) == expected
    # the cached constants of one direction do not leak into another
    other = (-direction[0], direction[1])
    assert model.drift_and_gain(s[:2], s[2:], other) == drift_and_gain(s[:2], s[2:], arm, act, nominal, other)


def generic_step(plant: PlantModel, s, dp, direction, h, n):
    """Classical RK4 over PlantModel.derivatives, in the operation order of the kernel's step."""
    dt = h / n
    for _ in range(n):
        k1 = plant.derivatives(s, dp, direction)
        k2 = plant.derivatives(tuple(si + 0.5 * dt * ki for si, ki in zip(s, k1)), dp, direction)
        k3 = plant.derivatives(tuple(si + 0.5 * dt * ki for si, ki in zip(s, k2)), dp, direction)
        k4 = plant.derivatives(tuple(si + dt * ki for si, ki in zip(s, k3)), dp, direction)
        s = tuple(si + dt / 6.0 * (a + 2 * b + 2 * c + d) for si, a, b, c, d in zip(s, k1, k2, k3, k4))
    return s


@settings(max_examples=100, deadline=None)
@given(arm=arms(), act=actuators(printed_only=True), s=states, P0=pressure_sets, direction=directions,
       dp=st.tuples(st.floats(-200, 200), st.floats(-200, 200)), clamp=st.booleans(), n=st.integers(1, 4))
def test_step_is_rk4_over_the_derivatives(arm, act, s, P0, direction, dp, clamp, n):
    plant = PlantModel(arm, act, NominalPressures(*P0), clamp)
    expected = generic_step(plant, s, dp, direction, 0.01, n)
    assert plant.step(s, dp, direction, 0.01, n) == expected
    assert plant.step(s, dp, direction, 0.01, n, plant.hold(dp, direction)) == expected
    y = plant.outputs(s, dp, direction)
    assert y == plant.outputs(s, dp, direction, plant.hold(dp, direction))
    assert y.tau == joint_torques(s[:2], s[2:], plant.applied_pressures(dp), direction, act)


def generic_joint_reference(path, t, arm):
    p = path.point(t)
    theta = inverse_kinematics(p.x, p.y, arm, t)
    J = jacobian(theta, arm)
    dtheta = solve2(J, (p.dx, p.dy))
    Jd = jacobian_dot(theta, dtheta, arm)
    rhs = (p.ddx - Jd[0][0] * dtheta[0] - Jd[0][1] * dtheta[1], p.ddy - Jd[1][0] * dtheta[0] - Jd[1][1] * dtheta[1])
    return p, (theta, dtheta, solve2(J, rhs))


@settings(max_examples=200, deadline=None)
@given(path=st.sampled_from([SplinePath(), LinePath(), CirclePath()]), t=st.floats(0.0, 5.0))
def test_joint_reference_is_the_generic_composition(path, t):
    arm = ArmParameters()
    p, ref = joint_reference(path, t, arm)
    q, expected = generic_joint_reference(path, t, arm)
    assert p == q
    assert (ref.theta, ref.dtheta, ref.ddtheta) == expected


def test_cached_constants_stay_out_of_equality_replace_and_pickle():
    arm = ArmParameters()
    c = arm.constants
    assert arm == ArmParameters() and hash(arm) == hash(ArmParameters())
    heavier = replace(arm, m2=20.0)
    assert heavier.constants != c and heavier.constants == ArmParameters(m2=20.0).constants
    loop = paper_loop("circle", "set2")
    before = simulate(loop)  # fills every cache
    again = pickle.loads(pickle.dumps(loop))
    assert (again.plant, again.model, again.controller) == (loop.plant, loop.model, loop.controller)
    assert simulate(again) == before
