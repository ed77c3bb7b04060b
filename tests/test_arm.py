"""The two-link arm (A1)–(A6) (pmarm_models.arm).

D, C and f are checked against an independent Euler–Lagrange derivation written here
from the kinetic and potential energy of the links (differentiated numerically), and by
the structural properties D = Dᵀ > 0 and Ḋ − 2C skew-symmetric; the kinematics against
finite differences and round trips.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pmarm_models.arm import (
    THETA1_RANGE,
    THETA2_RANGE,
    ArmParameters,
    coriolis,
    forward_dynamics,
    forward_kinematics,
    gravity,
    inertia,
    inverse_kinematics,
    jacobian,
    jacobian_dot,
)
from pmarm_models.errors import ParameterError, WorkspaceError

HALF_PI = math.pi / 2


@st.composite
def arms(draw):
    """Random positive links: lengths 0.1–1 m, centres of mass inside the links, 0.5–50 kg."""
    l1 = draw(st.floats(0.1, 1.0))
    l2 = draw(st.floats(0.1, 1.0))
    lc1 = l1 * draw(st.floats(0.05, 1.0))
    lc2 = l2 * draw(st.floats(0.05, 1.0))
    m1 = draw(st.floats(0.5, 50.0))
    m2 = draw(st.floats(0.5, 50.0))
    g = draw(st.sampled_from([0.0, 9.81, 1.62, 24.79]))
    return ArmParameters(l1=l1, l2=l2, lc1=lc1, lc2=lc2, m1=m1, m2=m2, g=g)


# open joint ranges, kept a little away from the ends
theta1s = st.floats(-HALF_PI + 1e-3, HALF_PI - 1e-3)
theta2s = st.floats(1e-3, math.pi - 1e-3)
rates = st.floats(-5.0, 5.0)
accels = st.floats(-20.0, 20.0)


def as_np(M):
    return np.array(M, dtype=float)


# ---------------------------------------------------------------------------
# Independent Lagrangian of the two-link arm (link inertia about the centre of mass
# I_i = m_i lc_i², as PHYSICS.md fixes), y up, θ1 from the horizontal, θ2 relative.
# ---------------------------------------------------------------------------


def kinetic(p: ArmParameters, q, qd) -> float:
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    w1, w12 = qd[0], qd[0] + qd[1]
    # velocities of the centres of mass, by differentiating their positions by hand
    v1 = (-p.lc1 * s1 * w1, p.lc1 * c1 * w1)
    v2 = (-p.l1 * s1 * w1 - p.lc2 * s12 * w12, p.l1 * c1 * w1 + p.lc2 * c12 * w12)
    I1, I2 = p.m1 * p.lc1**2, p.m2 * p.lc2**2
    return 0.5 * (
        p.m1 * (v1[0] ** 2 + v1[1] ** 2)
        + p.m2 * (v2[0] ** 2 + v2[1] ** 2)
        + I1 * w1**2
        + I2 * w12**2
    )


def potential(p: ArmParameters, q) -> float:
    y1 = p.lc1 * math.sin(q[0])
    y2 = p.l1 * math.sin(q[0]) + p.lc2 * math.sin(q[0] + q[1])
    return p.g * (p.m1 * y1 + p.m2 * y2)


def d1(fun, x, h):
    """4th-order central difference of a scalar function of a scalar."""
    return (-fun(x + 2 * h) + 8 * fun(x + h) - 8 * fun(x - h) + fun(x - 2 * h)) / (12 * h)


def momentum(p, q, qd):
    """∂T/∂q̇ (T is quadratic in q̇: a central difference is exact up to rounding)."""
    out = []
    for j in range(2):
        e = [0.0, 0.0]
        e[j] = 1.0
        tp = kinetic(p, q, (qd[0] + e[0], qd[1] + e[1]))
        tm = kinetic(p, q, (qd[0] - e[0], qd[1] - e[1]))
        out.append((tp - tm) / 2.0)
    return out


def euler_lagrange_torque(p, q, qd, qdd):
    """τ = d/dt ∂T/∂q̇ − ∂T/∂q + ∂V/∂q along q(t) = q + q̇ t + q̈ t²/2."""

    def mom(t, j):
        qt = (q[0] + qd[0] * t + 0.5 * qdd[0] * t * t, q[1] + qd[1] * t + 0.5 * qdd[1] * t * t)
        qdt = (qd[0] + qdd[0] * t, qd[1] + qdd[1] * t)
        return momentum(p, qt, qdt)[j]

    tau = []
    for j in range(2):
        dpdt = d1(lambda t: mom(t, j), 0.0, 1e-3)

        def shifted(s, j=j):
            qs = list(q)
            qs[j] += s
            return qs

        dTdq = d1(lambda s: kinetic(p, shifted(s), qd), 0.0, 1e-3)
        dVdq = d1(lambda s: potential(p, shifted(s)), 0.0, 1e-3)
        tau.append(dpdt - dTdq + dVdq)
    return np.array(tau)


def model_torque(p, q, qd, qdd):
    return as_np(inertia(q, p)) @ np.array(qdd) + as_np(coriolis(q, qd, p)) @ np.array(qd) + np.array(gravity(q, p))


def torque_scale(p, qd, qdd):
    """A magnitude for tolerances: inertia × (acceleration + rate²) + weight × length."""
    J = p.m1 * p.lc1**2 + p.m2 * (p.l1 + p.lc2) ** 2
    return J * (abs(qdd[0]) + abs(qdd[1]) + (abs(qd[0]) + abs(qd[1])) ** 2) + (p.m1 + p.m2) * p.g * (p.l1 + p.l2) + 1.0


# ---------------------------------------------------------------------------
# D, C, f
# ---------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s)
def test_inertia_symmetric_positive_definite(p, t1, t2):
    D = as_np(inertia((t1, t2), p))
    assert D[0, 1] == D[1, 0]
    eig = np.linalg.eigvalsh(D)
    assert eig.min() > 0
    np.linalg.cholesky(D)  # raises LinAlgError if not positive definite
    # independent: D is the Hessian of T in q̇ (T = ½ q̇ᵀ D q̇)
    H = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i], np.eye(2)[j]
            f = lambda a, b: kinetic(p, (t1, t2), tuple(a * ei + b * ej))  # noqa: E731
            H[i, j] = (f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / 4.0
    np.testing.assert_allclose(D, H, rtol=1e-10, atol=1e-12 * np.abs(D).max())


def test_inertia_hand_values_section_vi():
    # l1 = l2 = 0.46, lc = 0.23, m = 10, I = m lc² = 0.529; θ2 = π/2 so cos θ2 = 0:
    # d11 = 0.529 + 10(0.2116 + 0.0529) + 0.529 + 0.529 = 4.232, d12 = 0.529 + 0.529, d22 = 1.058
    D = inertia((0.3, HALF_PI), ArmParameters())
    assert D[0][0] == pytest.approx(4.232, abs=1e-12)
    assert D[0][1] == pytest.approx(1.058, abs=1e-12)
    assert D[1][1] == pytest.approx(1.058, abs=1e-12)
    # d12 contains I2 (the printed (A3b) drops it; PHYSICS.md restores it)
    assert D[0][1] != pytest.approx(10 * 0.23**2)


@settings(max_examples=100, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s, w1=rates, w2=rates)
def test_Ddot_minus_2C_is_skew_symmetric(p, t1, t2, w1, w2):
    # Ḋ = d/ds D(θ + s θ̇) at s = 0, 4th-order central difference
    Ddot = d1(lambda s: as_np(inertia((t1 + s * w1, t2 + s * w2), p)), 0.0, 1e-3)
    N = Ddot - 2 * as_np(coriolis((t1, t2), (w1, w2), p))
    D = as_np(inertia((t1, t2), p))
    tol = 1e-11 * np.abs(D).max() + 1e-11 * p.m2 * p.l1 * p.lc2 * (1 + abs(w2)) ** 5
    np.testing.assert_allclose(N + N.T, 0.0, atol=tol)
    # and the property is not vacuous: Ḋ itself is not zero when the elbow moves
    if abs(w2 * math.sin(t2)) > 0.1:
        assert abs(Ddot[0, 0]) > 1e-3 * p.m2 * p.l1 * p.lc2


@settings(max_examples=100, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s, w1=rates, w2=rates, a1=accels, a2=accels)
def test_equation_of_motion_equals_euler_lagrange(p, t1, t2, w1, w2, a1, a2):
    q, qd, qdd = (t1, t2), (w1, w2), (a1, a2)
    expected = euler_lagrange_torque(p, q, qd, qdd)
    got = model_torque(p, q, qd, qdd)
    np.testing.assert_allclose(got, expected, atol=1e-8 * torque_scale(p, qd, qdd))


@settings(max_examples=60, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s, w1=rates, w2=rates)
def test_coriolis_alone_equals_euler_lagrange_without_gravity(p, t1, t2, w1, w2):
    p0 = ArmParameters(l1=p.l1, l2=p.l2, lc1=p.lc1, lc2=p.lc2, m1=p.m1, m2=p.m2, g=0.0)
    expected = euler_lagrange_torque(p0, (t1, t2), (w1, w2), (0.0, 0.0))
    got = as_np(coriolis((t1, t2), (w1, w2), p0)) @ np.array([w1, w2])
    np.testing.assert_allclose(got, expected, atol=1e-8 * torque_scale(p0, (w1, w2), (0, 0)))
    assert gravity((t1, t2), p0) == (0.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s)
def test_gravity_is_gradient_of_potential(p, t1, t2):
    grad = [
        d1(lambda s: potential(p, (t1 + s, t2)), 0.0, 1e-3),
        d1(lambda s: potential(p, (t1, t2 + s)), 0.0, 1e-3),
    ]
    np.testing.assert_allclose(gravity((t1, t2), p), grad, atol=1e-9 * (p.m1 + p.m2) * max(p.g, 1.0))


def test_gravity_hand_values():
    p = ArmParameters()
    # horizontal arm: f1 = (10*0.23 + 10*0.46 + 10*0.23) g, f2 = 10*0.23 g
    f = gravity((0.0, 0.0), p)
    assert f == pytest.approx((9.2 * 9.81, 2.3 * 9.81), abs=1e-12)
    # upper arm down (θ1 = -π/2) and forearm horizontal (θ1 + θ2 = 0): only the forearm term
    f = gravity((-HALF_PI, HALF_PI), p)
    assert f == pytest.approx((2.3 * 9.81, 2.3 * 9.81), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s, w1=rates, w2=rates, tau1=st.floats(-200, 200), tau2=st.floats(-200, 200))
def test_forward_dynamics_solves_A1(p, t1, t2, w1, w2, tau1, tau2):
    q, qd = (t1, t2), (w1, w2)
    qdd = forward_dynamics(q, qd, (tau1, tau2), p)
    D, C, f = as_np(inertia(q, p)), as_np(coriolis(q, qd, p)), np.array(gravity(q, p))
    expected = np.linalg.solve(D, np.array([tau1, tau2]) - C @ np.array(qd) - f)
    np.testing.assert_allclose(qdd, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(model_torque(p, q, qd, qdd), [tau1, tau2], atol=1e-9 * torque_scale(p, qd, qdd))


def test_arm_parameters_reject_nonpositive():
    with pytest.raises(ParameterError, match="m1"):
        ArmParameters(m1=0.0)
    with pytest.raises(ParameterError, match="lc2"):
        ArmParameters(lc2=-0.1)
    with pytest.raises(ParameterError, match="l1"):
        ArmParameters(l1=math.nan)
    with pytest.raises(ParameterError, match="g"):
        ArmParameters(g=-9.81)


def test_section_vi_defaults():
    p = ArmParameters()
    assert (p.l1, p.l2, p.lc1, p.lc2, p.m1, p.m2, p.g) == (0.46, 0.46, 0.23, 0.23, 10.0, 10.0, 9.81)
    assert p.I1 == pytest.approx(10 * 0.23**2) and p.I2 == pytest.approx(10 * 0.23**2)


# ---------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------


def test_forward_kinematics_hand_values():
    p = ArmParameters()
    assert forward_kinematics((0.0, HALF_PI), p) == pytest.approx((0.46, 0.46), abs=1e-15)
    assert forward_kinematics((0.0, 0.0), p) == pytest.approx((0.92, 0.0), abs=1e-15)
    assert forward_kinematics((-HALF_PI, HALF_PI), p) == pytest.approx((0.46, -0.46), abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(p=arms(), t1=theta1s, t2=theta2s, w1=rates, w2=rates)
def test_jacobian_and_its_derivative_match_finite_differences(p, t1, t2, w1, w2):
    h = 1e-6
    J = as_np(jacobian((t1, t2), p))
    for j in range(2):
        e = [0.0, 0.0]
        e[j] = h
        fp = np.array(forward_kinematics((t1 + e[0], t2 + e[1]), p))
        fm = np.array(forward_kinematics((t1 - e[0], t2 - e[1]), p))
        np.testing.assert_allclose(J[:, j], (fp - fm) / (2 * h), atol=1e-8)
    Jp = as_np(jacobian((t1 + h * w1, t2 + h * w2), p))
    Jm = as_np(jacobian((t1 - h * w1, t2 - h * w2), p))
    np.testing.assert_allclose(as_np(jacobian_dot((t1, t2), (w1, w2), p)), (Jp - Jm) / (2 * h), atol=1e-7)


# IK∘FK away from the boundaries of the joint ranges (margin 0.01 rad: acos loses
# precision next to θ2 = 0, π).
in_range_t1 = st.floats(THETA1_RANGE[0] + 0.01, THETA1_RANGE[1] - 0.01)
in_range_t2 = st.floats(THETA2_RANGE[0] + 0.01, THETA2_RANGE[1] - 0.01)


@settings(max_examples=200, deadline=None)
@given(t1=in_range_t1, t2=in_range_t2)
def test_ik_of_fk_is_identity_section_vi_arm(t1, t2):
    p = ArmParameters()
    x, y = forward_kinematics((t1, t2), p)
    assert inverse_kinematics(x, y, p) == pytest.approx((t1, t2), abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(p=arms(), t1=in_range_t1, t2=in_range_t2)
def test_ik_of_fk_is_identity_any_links(p, t1, t2):
    """BUG (arm.inverse_kinematics, l2 > l1): θ1 = atan2(y, x) − atan2(l2 s2, l1 + l2 c2)
    is not wrapped into (−π, π]. When l2 > l1 the second angle can exceed π/2, and
    θ1 + that angle > π makes atan2(y, x) wrap by −2π, so a reachable point with in-range
    angles is rejected (e.g. l1 = 0.2, l2 = 0.6, θ = (1.0, 2.8): "needs shoulder angle
    -5.28319 rad"). Fix: wrap before the range check,
    ``theta1 = math.remainder(theta1, 2 * math.pi)``, or compute θ1 with one atan2 of the
    rotated vector: ``k1, k2 = l1 + l2 c2, l2 s2;
    theta1 = atan2(k1 y − k2 x, k1 x + k2 y)``.
    """
    x, y = forward_kinematics((t1, t2), p)
    assert inverse_kinematics(x, y, p) == pytest.approx((t1, t2), abs=1e-8)


def test_ik_wrap_bug_example():
    """BUG (see test_ik_of_fk_is_identity_any_links): the minimal failing case."""
    p = ArmParameters(l1=0.2, l2=0.6)
    x, y = forward_kinematics((1.0, 2.8), p)
    assert inverse_kinematics(x, y, p) == pytest.approx((1.0, 2.8), abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(x=st.floats(-1.0, 1.0), y=st.floats(-1.0, 1.0))
def test_fk_of_ik_is_identity_or_the_point_is_outside(x, y):
    p = ArmParameters()
    # independent decision with numpy: reach and the elbow solution's shoulder angle
    r2 = x * x + y * y
    c2 = (r2 - p.l1**2 - p.l2**2) / (2 * p.l1 * p.l2)
    assume(abs(abs(c2) - 1) > 1e-9)
    reachable = -1 < c2 < 1
    if reachable:
        t2 = float(np.arccos(c2))
        k1, k2 = p.l1 + p.l2 * np.cos(t2), p.l2 * np.sin(t2)
        t1 = float(np.arctan2(k1 * y - k2 * x, k1 * x + k2 * y))
        assume(abs(abs(t1) - HALF_PI) > 1e-9)
        reachable = abs(t1) < HALF_PI
    if reachable:
        th = inverse_kinematics(x, y, p)
        assert THETA1_RANGE[0] < th[0] < THETA1_RANGE[1]
        assert THETA2_RANGE[0] < th[1] < THETA2_RANGE[1]
        assert forward_kinematics(th, p) == pytest.approx((x, y), abs=1e-12)
    else:
        with pytest.raises(WorkspaceError):
            inverse_kinematics(x, y, p)


def test_out_of_reach_names_time_and_point():
    p = ArmParameters()
    with pytest.raises(WorkspaceError, match=re.escape("(1, 0.5)")) as info:
        inverse_kinematics(1.0, 0.5, p, t=1.25)
    msg = str(info.value)
    assert "t = 1.25 s" in msg and "out of reach" in msg
    # the origin is out of reach of an arm with equal links (needs θ2 = π)
    with pytest.raises(WorkspaceError, match="out of reach.*"):
        inverse_kinematics(0.0, 0.0, p, t=0.0)
    # without a time the message does not invent one
    with pytest.raises(WorkspaceError) as info:
        inverse_kinematics(1.0, 0.5, p)
    assert "t =" not in str(info.value)


def test_outside_joint_range_names_time_and_point():
    p = ArmParameters()
    x, y = forward_kinematics((-HALF_PI - 0.3, 1.0), p)  # shoulder below its range
    with pytest.raises(WorkspaceError, match=r"t = 3\.5 s") as info:
        inverse_kinematics(x, y, p, t=3.5)
    msg = str(info.value)
    assert f"({x:.6g}, {y:.6g})" in msg
    assert "joint range" in msg
    x, y = forward_kinematics((HALF_PI + 0.2, 0.5), p)  # shoulder above its range
    with pytest.raises(WorkspaceError, match="joint range"):
        inverse_kinematics(x, y, p, t=0.1)


def test_non_finite_point_is_rejected():
    with pytest.raises(WorkspaceError, match=r"t = 2 s"):
        inverse_kinematics(math.nan, 0.3, ArmParameters(), t=2.0)
