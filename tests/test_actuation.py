"""Muscle groups on the pulleys (3.1)–(3.10) (pmarm_models.actuation).

τ0 + τ1 Δp is compared with (3.1) evaluated directly, both through the module's own
joint_torques and through an independent evaluation written here from (2.5) and
(3.2)–(3.5) with each muscle's status decided from its own pressure change; a and G
of (3.9)–(3.10) with numpy.linalg.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmarm_models.actuation import (
    INITIAL_DIRECTION,
    ActuatorParameters,
    NominalPressures,
    affine_torques,
    clamp_pressures,
    contractions,
    drift_and_gain,
    joint_torques,
    pressures,
    update_direction,
)
from pmarm_models.arm import ArmParameters, coriolis, forward_dynamics, gravity, inertia
from pmarm_models.errors import ParameterError
from pmarm_models.muscle import COEFFICIENT_SETS, IDEAL, P_MAX_KPA, P_MIN_KPA, MuscleCoefficients, coefficient_set

HALF_PI = math.pi / 2

theta1s = st.floats(-HALF_PI + 1e-3, HALF_PI - 1e-3)
theta2s = st.floats(1e-3, math.pi - 1e-3)
rates = st.floats(-5.0, 5.0)
dps = st.floats(-200.0, 200.0)
nominal_kpa = st.floats(250.0, 450.0)
signs = st.sampled_from([1, -1])
units = st.sampled_from(["m", "cm"])
set_names = st.sampled_from(COEFFICIENT_SETS)


@st.composite
def actuators(draw):
    s, e = coefficient_set(draw(set_names), draw(units))
    return ActuatorParameters(
        n_s=draw(st.integers(1, 8)),
        n_e=draw(st.integers(1, 8)),
        r_s=draw(st.floats(0.02, 0.1)),
        r_e=draw(st.floats(0.02, 0.1)),
        shoulder=s,
        elbow=e,
    )


@st.composite
def nominals(draw):
    return NominalPressures(draw(nominal_kpa), draw(nominal_kpa), draw(nominal_kpa), draw(nominal_kpa))


def torque_tol(act, dtheta):
    """Absolute tolerance ~ 1e-12 of the largest term of (3.1)."""
    c = max(act.shoulder.F(700) + act.shoulder.K(700) + act.shoulder.B(700, True) * 5, 1.0)
    return 1e-11 * c * 10 * (1 + abs(dtheta[0]) + abs(dtheta[1]))


# ---------------------------------------------------------------------------
# Independent (3.1) from (2.5) and (3.2)–(3.5)
# ---------------------------------------------------------------------------


def phi(c: MuscleCoefficients, P, x, dx, inflating):
    """(2.5) with (2.2)–(2.4), K and B converted to SI here."""
    unit = {"m": 1.0, "cm": 100.0}[c.length_unit]
    K = (c.K0 + c.K1 * P) * unit
    B = ((c.B0i + c.B1i * P) if inflating else (c.B0d + c.B1d * P)) * unit
    return c.F0 + c.F1 * P - B * dx - K * x


def torques_31(theta, dtheta, nom, dp_prev, dp, act):
    """(τ_s, τ_e) of (3.1); a muscle inflates iff its own pressure rises from dp_prev to dp
    (PHYSICS.md); dp_prev must differ from dp in both joints."""
    r_s, r_e = act.r_s, act.r_e
    x_ts, x_bs = r_s * (theta[0] + HALF_PI), r_s * (HALF_PI - theta[0])  # (3.2)
    x_te, x_be = r_e * (math.pi - theta[1]), r_e * theta[1]  # (3.3)
    dx_ts, dx_bs, dx_te, dx_be = r_s * dtheta[0], -r_s * dtheta[0], -r_e * dtheta[1], r_e * dtheta[1]

    def P(dpv):  # (3.4), (3.5)
        return {
            "bs": nom.P0bs + dpv[0], "ts": nom.P0ts - dpv[0],
            "be": nom.P0be + dpv[1], "te": nom.P0te - dpv[1],
        }

    old, new = P(dp_prev), P(dp)
    up = {k: new[k] > old[k] for k in new}
    S, E = act.shoulder, act.elbow
    f_ts = phi(S, new["ts"], x_ts, dx_ts, up["ts"])
    f_bs = phi(S, new["bs"], x_bs, dx_bs, up["bs"])
    f_be = phi(E, new["be"], x_be, dx_be, up["be"])
    f_te = phi(E, new["te"], x_te, dx_te, up["te"])
    # (3.1): τ_s = n_s(φ_ts − φ_bs) r_s, τ_e = n_e(φ_be − φ_te) r_e
    return (act.n_s * (f_ts - f_bs) * r_s, act.n_e * (f_be - f_te) * r_e)


# ---------------------------------------------------------------------------


def test_contractions_hand_values():
    act = ActuatorParameters()
    x, dx = contractions((0.0, HALF_PI), (1.0, -2.0), act)
    r_s, r_e = 0.0762, 0.0508
    assert x == pytest.approx((r_s * HALF_PI, r_s * HALF_PI, r_e * HALF_PI, r_e * HALF_PI), abs=1e-15)
    assert dx == pytest.approx((r_s, -r_s, 2 * r_e, -2 * r_e), abs=1e-15)
    # ends of the ranges: the tricep of the shoulder is fully lengthened at θ1 = −π/2 (x = 0)
    x, _ = contractions((-HALF_PI, math.pi), (0.0, 0.0), act)
    assert x[0] == 0.0 and x[1] == pytest.approx(r_s * math.pi) and x[2] == 0.0 and x[3] == pytest.approx(r_e * math.pi)


@settings(max_examples=50, deadline=None)
@given(t1=theta1s, t2=theta2s, w1=rates, w2=rates)
def test_contraction_rates_are_time_derivatives(t1, t2, w1, w2):
    act = ActuatorParameters()
    h = 1e-6
    xp, _ = contractions((t1 + h * w1, t2 + h * w2), (0, 0), act)
    xm, _ = contractions((t1 - h * w1, t2 - h * w2), (0, 0), act)
    _, dx = contractions((t1, t2), (w1, w2), act)
    np.testing.assert_allclose(dx, (np.array(xp) - np.array(xm)) / (2 * h), atol=1e-8)


def test_pressures_are_34_35():
    nom = NominalPressures(P0bs=300.0, P0ts=450.0, P0be=310.0, P0te=320.0)
    assert pressures(nom, (10.0, -20.0)) == (310.0, 440.0, 290.0, 340.0)
    assert nom.as_tuple() == (300.0, 450.0, 310.0, 320.0)


@settings(max_examples=200, deadline=None)
@given(
    act=actuators(), nom=nominals(), t1=theta1s, t2=theta2s, w1=rates, w2=rates,
    dp_s=dps, dp_e=dps, ds=signs, de=signs,
)
def test_affine_form_equals_31_evaluated_directly(act, nom, t1, t2, w1, w2, dp_s, dp_e, ds, de):
    theta, dtheta, direction = (t1, t2), (w1, w2), (ds, de)
    tau0, tau1 = affine_torques(theta, dtheta, nom, direction, act)
    direct = joint_torques(theta, dtheta, pressures(nom, (dp_s, dp_e)), direction, act)
    tol = torque_tol(act, dtheta) * (1 + abs(dp_s) + abs(dp_e))
    assert tau0[0] + tau1[0] * dp_s == pytest.approx(direct[0], abs=tol)
    assert tau0[1] + tau1[1] * dp_e == pytest.approx(direct[1], abs=tol)


@settings(max_examples=200, deadline=None)
@given(
    act=actuators(), nom=nominals(), t1=theta1s, t2=theta2s, w1=rates, w2=rates,
    dp_s=dps, dp_e=dps, step_s=st.floats(0.5, 50.0), step_e=st.floats(0.5, 50.0), ds=signs, de=signs,
)
def test_affine_form_equals_independent_31(act, nom, t1, t2, w1, w2, dp_s, dp_e, step_s, step_e, ds, de):
    """Statuses from the pressure change: the previous command is dp − ds·step."""
    theta, dtheta = (t1, t2), (w1, w2)
    dp = (dp_s, dp_e)
    dp_prev = (dp_s - ds * step_s, dp_e - de * step_e)
    direction = update_direction(dp_prev, dp, (-ds, -de))  # the old direction must not matter
    assert direction == (ds, de)
    expected = torques_31(theta, dtheta, nom, dp_prev, dp, act)
    tau0, tau1 = affine_torques(theta, dtheta, nom, direction, act)
    tol = torque_tol(act, dtheta) * (1 + abs(dp_s) + abs(dp_e))
    assert tau0[0] + tau1[0] * dp_s == pytest.approx(expected[0], abs=tol)
    assert tau0[1] + tau1[1] * dp_e == pytest.approx(expected[1], abs=tol)
    assert joint_torques(theta, dtheta, pressures(nom, dp), direction, act) == pytest.approx(expected, abs=tol)


@settings(max_examples=100, deadline=None)
@given(act=actuators(), nom=nominals(), t1=theta1s, t2=theta2s, w1=rates, w2=rates, ds=signs, de=signs)
def test_tau1_is_the_corrected_37b_37d(act, nom, t1, t2, w1, w2, ds, de):
    """τ1 of PHYSICS.md, written out here with each B1 chosen for its muscle's status."""
    r_s, r_e, n_s, n_e = act.r_s, act.r_e, act.n_s, act.n_e
    S, E = act.shoulder, act.elbow
    u = {"m": 1.0, "cm": 100.0}
    us, ue = u[S.length_unit], u[E.length_unit]
    x_ts, x_bs = r_s * (t1 + HALF_PI), r_s * (HALF_PI - t1)
    x_te, x_be = r_e * (math.pi - t2), r_e * t2
    dx_ts, dx_bs, dx_te, dx_be = r_s * w1, -r_s * w1, -r_e * w2, r_e * w2
    # Δp_s rising: bicep inflating, tricep deflating
    B1bs = (S.B1i if ds > 0 else S.B1d) * us
    B1ts = (S.B1d if ds > 0 else S.B1i) * us
    B1be = (E.B1i if de > 0 else E.B1d) * ue
    B1te = (E.B1d if de > 0 else E.B1i) * ue
    tau1s = -n_s * r_s * (2 * S.F1 - S.K1 * us * (x_ts + x_bs) - B1ts * dx_ts - B1bs * dx_bs)
    tau1e = n_e * r_e * (2 * E.F1 - E.K1 * ue * (x_be + x_te) - B1be * dx_be - B1te * dx_te)
    _, tau1 = affine_torques((t1, t2), (w1, w2), nom, (ds, de), act)
    assert tau1 == pytest.approx((tau1s, tau1e), rel=1e-12, abs=1e-12)
    # and τ1 is ∂τ/∂Δp of (3.1) (τ is affine in Δp: a central difference is exact)
    h = 10.0
    tp = joint_torques((t1, t2), (w1, w2), pressures(nom, (h, h)), (ds, de), act)
    tm = joint_torques((t1, t2), (w1, w2), pressures(nom, (-h, -h)), (ds, de), act)
    fd = ((tp[0] - tm[0]) / (2 * h), (tp[1] - tm[1]) / (2 * h))
    assert tau1 == pytest.approx(fd, rel=1e-9, abs=1e-9)


def test_tau1_sign_at_rest_with_ideal_muscles():
    # at rest the muscles act as force sources: τ1s = −n_s r_s(2F1 − K1 r_s π) < 0,
    # τ1e = n_e r_e(2F1 − K1 r_e π) > 0
    act = ActuatorParameters()
    _, tau1 = affine_torques((0.2, 1.0), (0.0, 0.0), NominalPressures(300, 300, 300, 300), (1, 1), act)
    assert tau1[0] == pytest.approx(-6 * 0.0762 * (2 * 1.39 - 0.0307 * 0.0762 * math.pi), rel=1e-12)
    assert tau1[1] == pytest.approx(3 * 0.0508 * (2 * 1.39 - 0.0307 * 0.0508 * math.pi), rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(act=actuators(), nom=nominals(), t1=theta1s, t2=theta2s, w1=rates, w2=rates, dp_s=dps, dp_e=dps,
       ds=signs, de=signs, F0s=st.floats(0, 500), F0e=st.floats(0, 500))
def test_F0_cancels_for_matched_pairs(act, nom, t1, t2, w1, w2, dp_s, dp_e, ds, de, F0s, F0e):
    from dataclasses import replace

    other = replace(act, shoulder=replace(act.shoulder, F0=F0s), elbow=replace(act.elbow, F0=F0e))
    P = pressures(nom, (dp_s, dp_e))
    a = joint_torques((t1, t2), (w1, w2), P, (ds, de), act)
    b = joint_torques((t1, t2), (w1, w2), P, (ds, de), other)
    assert a == pytest.approx(b, abs=1e-9 * (1 + F0s + F0e + act.shoulder.F0 + act.elbow.F0))


@settings(max_examples=100, deadline=None)
@given(act=actuators(), nom=nominals(), t1=theta1s, t2=theta2s, w1=rates, w2=rates, dp_s=dps, dp_e=dps,
       ds=signs, de=signs)
def test_joint_power_equals_muscle_power(act, nom, t1, t2, w1, w2, dp_s, dp_e, ds, de):
    """τ·θ̇ = Σ n φ ẋ: the signs of (3.1) agree with the contractions (3.2)–(3.3)."""
    P_bs, P_ts, P_be, P_te = pressures(nom, (dp_s, dp_e))
    (x_ts, x_bs, x_te, x_be), (dx_ts, dx_bs, dx_te, dx_be) = contractions((t1, t2), (w1, w2), act)
    S, E = act.shoulder, act.elbow
    power = act.n_s * (
        phi(S, P_ts, x_ts, dx_ts, ds < 0) * dx_ts + phi(S, P_bs, x_bs, dx_bs, ds > 0) * dx_bs
    ) + act.n_e * (phi(E, P_be, x_be, dx_be, de > 0) * dx_be + phi(E, P_te, x_te, dx_te, de < 0) * dx_te)
    tau = joint_torques((t1, t2), (w1, w2), (P_bs, P_ts, P_be, P_te), (ds, de), act)
    assert tau[0] * w1 + tau[1] * w2 == pytest.approx(power, abs=torque_tol(act, (w1, w2)) * 10)


@st.composite
def arms(draw):
    l1, l2 = draw(st.floats(0.2, 0.8)), draw(st.floats(0.2, 0.8))
    return ArmParameters(
        l1=l1, l2=l2, lc1=l1 * draw(st.floats(0.2, 0.8)), lc2=l2 * draw(st.floats(0.2, 0.8)),
        m1=draw(st.floats(1.0, 30.0)), m2=draw(st.floats(1.0, 30.0)),
    )


@settings(max_examples=150, deadline=None)
@given(arm=arms(), act=actuators(), nom=nominals(), t1=theta1s, t2=theta2s, w1=rates, w2=rates,
       dp_s=dps, dp_e=dps, ds=signs, de=signs)
def test_drift_and_gain_against_numpy(arm, act, nom, t1, t2, w1, w2, dp_s, dp_e, ds, de):
    theta, dtheta, direction = (t1, t2), (w1, w2), (ds, de)
    a, G = drift_and_gain(theta, dtheta, arm, act, nom, direction)
    tau0, tau1 = affine_torques(theta, dtheta, nom, direction, act)
    D = np.array(inertia(theta, arm))
    C = np.array(coriolis(theta, dtheta, arm))
    f = np.array(gravity(theta, arm))
    G_np = np.linalg.inv(D) @ np.diag(tau1)
    a_np = np.linalg.solve(D, -C @ np.array(dtheta) - f + np.array(tau0))
    scale_a = np.abs(np.linalg.inv(D)).max() * (np.abs(tau0).max() + np.abs(f).max() + np.abs(C).max() * 5)
    np.testing.assert_allclose(np.array(G), G_np, rtol=1e-10, atol=1e-13 * np.abs(G_np).max())
    np.testing.assert_allclose(a, a_np, rtol=1e-10, atol=1e-12 * scale_a)
    # (3.8): θ̈ = a + G Δp is (A1) driven by τ = τ0 + τ1 Δp
    dp = np.array([dp_s, dp_e])
    tau = (tau0[0] + tau1[0] * dp_s, tau0[1] + tau1[1] * dp_e)
    ddtheta = forward_dynamics(theta, dtheta, tau, arm)
    np.testing.assert_allclose(ddtheta, np.array(a) + np.array(G) @ dp,
                               atol=1e-11 * (scale_a + np.abs(G_np).max() * 200))


@settings(max_examples=100, deadline=None)
@given(prev_s=dps, prev_e=dps, new_s=dps, new_e=dps, ds=signs, de=signs)
def test_update_direction(prev_s, prev_e, new_s, new_e, ds, de):
    d = update_direction((prev_s, prev_e), (new_s, new_e), (ds, de))
    expect_s = 1 if new_s > prev_s else -1 if new_s < prev_s else ds
    expect_e = 1 if new_e > prev_e else -1 if new_e < prev_e else de
    assert d == (expect_s, expect_e)


def test_update_direction_cases():
    assert update_direction((0.0, 0.0), (1.0, -1.0), (-1, 1)) == (1, -1)  # rising, falling
    assert update_direction((5.0, 5.0), (5.0, 5.0), (-1, 1)) == (-1, 1)  # unchanged keeps the last
    assert update_direction((5.0, 5.0), (5.0, 5.0), (1, -1)) == (1, -1)
    assert update_direction((5.0, 2.0), (4.0, 2.0), (1, 1)) == (-1, 1)  # joints independent
    # before the first command: unchanged from Δp = 0, so the first command decides
    assert update_direction((0.0, 0.0), (-3.0, 2.0), INITIAL_DIRECTION) == (-1, 1)


def test_inflation_status_changes_the_damping_term():
    """Moving the shoulder, the torque depends on who inflates, by n_s r_s (ΔB_ts ẋ_ts + ΔB_bs ẋ_bs)."""
    act = ActuatorParameters()
    nom = NominalPressures(310.0, 410.0, 380.0, 310.0)
    P = pressures(nom, (0.0, 0.0))
    up = joint_torques((0.0, 1.0), (1.0, 0.0), P, (1, 1), act)
    down = joint_torques((0.0, 1.0), (1.0, 0.0), P, (-1, 1), act)
    r = 0.0762
    # up: tricep deflating (B_d at 410), bicep inflating (B_i at 310); down: the opposite
    B = IDEAL.B
    dx_ts, dx_bs = r, -r
    tau_up = 6 * r * (-B(410.0, False) * dx_ts + B(310.0, True) * dx_bs)
    tau_down = 6 * r * (-B(410.0, True) * dx_ts + B(310.0, False) * dx_bs)
    assert up[0] - down[0] == pytest.approx(tau_up - tau_down, rel=1e-9)
    assert up[1] == down[1]


def test_clamp_pressures():
    P = clamp_pressures((100.0, 300.0, 700.0, P_MIN_KPA))
    assert P == (P_MIN_KPA, 300.0, P_MAX_KPA, P_MIN_KPA)


def test_actuator_parameters_defaults_and_validation():
    act = ActuatorParameters()
    assert (act.n_s, act.n_e, act.r_s, act.r_e) == (6, 3, 0.0762, 0.0508)
    assert act.shoulder == IDEAL and act.elbow == IDEAL
    with pytest.raises(ParameterError, match="n_s"):
        ActuatorParameters(n_s=0)
    with pytest.raises(ParameterError, match="n_e"):
        ActuatorParameters(n_e=2.5)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="r_e"):
        ActuatorParameters(r_e=-0.05)
    with pytest.raises(ParameterError, match="r_s"):
        ActuatorParameters(r_s=math.inf)
