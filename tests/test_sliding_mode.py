"""Section V sliding-mode law (5.3)–(5.11) (pmarm_models.sliding_mode)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pmarm_models.actuation import ActuatorParameters, NominalPressures, drift_and_gain
from pmarm_models.arm import ArmParameters
from pmarm_models.equilibrium import nominal_pressures
from pmarm_models.errors import ModelError, ParameterError
from pmarm_models.muscle import COEFFICIENT_SETS, MuscleCoefficients, coefficient_set
from pmarm_models.plant import PlantModel
from pmarm_models.sliding_mode import (
    ControllerModel,
    JointReference,
    SlidingModeParameters,
    bound_gains,
    control_law,
    sat,
    sliding_variables,
)

HALF_PI = math.pi / 2

# ---------------------------------------------------------------------------
# sat (5.11)
# ---------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(y=st.floats(-1.0, 1.0))
def test_sat_is_identity_inside(y):
    assert sat(y) == y


@settings(max_examples=200, deadline=None)
@given(y=st.floats(1.0, 1e300, exclude_min=True))
def test_sat_is_sign_outside(y):
    assert sat(y) == 1.0
    assert sat(-y) == -1.0


@settings(max_examples=100, deadline=None)
@given(y=st.floats(-10, 10), z=st.floats(-10, 10))
def test_sat_is_odd_monotone_and_1_lipschitz(y, z):
    assert sat(-y) == -sat(y)
    if y <= z:
        assert sat(y) <= sat(z)
    assert abs(sat(y) - sat(z)) <= abs(y - z)
    assert abs(sat(y)) <= 1.0


def test_sat_is_continuous_at_plus_minus_one():
    for edge in (1.0, -1.0):
        assert sat(edge) == edge
        for eps in (1e-3, 1e-9, 1e-15):
            assert abs(sat(edge + eps) - edge) <= 1.01 * eps
            assert abs(sat(edge - eps) - edge) <= 1.01 * eps
        assert sat(math.nextafter(edge, math.inf)) == pytest.approx(edge, abs=1e-15)
        assert sat(math.nextafter(edge, -math.inf)) == pytest.approx(edge, abs=1e-15)
    assert sat(0.0) == 0.0 and sat(0.5) == 0.5 and sat(-3.0) == -1.0 and sat(7.0) == 1.0


# ---------------------------------------------------------------------------
# bound gains (5.8)–(5.9)
# ---------------------------------------------------------------------------


def spectral_radius(d):
    return float(np.max(np.abs(np.linalg.eigvals(np.array(d, dtype=float)))))


@st.composite
def deltas(draw, below_one=True):
    d = ((draw(st.floats(0, 0.99)), draw(st.floats(0, 2))), (draw(st.floats(0, 2)), draw(st.floats(0, 0.99))))
    rho = spectral_radius(d)
    if below_one:
        assume(rho < 1 - 1e-3)
    else:
        assume(rho > 1 + 1e-9)
    return d


def params_with(d, A=(12.5, 15.0), eta=(0.1, 0.1)):
    return SlidingModeParameters(
        gain_mode="bound", A1=A[0], A2=A[1], eta1=eta[0], eta2=eta[1],
        delta11=d[0][0], delta12=d[0][1], delta21=d[1][0], delta22=d[1][1],
    )


def test_bound_gains_hand_values_paper_delta():
    # δ = diag(0.5, 0.5): k_i = (A_i + 0.5 |θ̈_ri − â_i| + η_i) / 0.5
    p = SlidingModeParameters(gain_mode="bound")
    k = bound_gains((1.0, 2.0), (-2.0, 6.0), p)  # |θ̈_r − â| = (3, 4)
    assert k == pytest.approx((2 * (12.5 + 1.5 + 0.1), 2 * (15.0 + 2.0 + 0.1)), abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    d=deltas(),
    A1=st.floats(0, 50), A2=st.floats(0, 50),
    eta1=st.floats(0.01, 5), eta2=st.floats(0.01, 5),
    r1=st.floats(-100, 100), r2=st.floats(-100, 100), a1=st.floats(-100, 100), a2=st.floats(-100, 100),
)
def test_bound_gains_solve_59_and_satisfy_58(d, A1, A2, eta1, eta2, r1, r2, a1, a2):
    p = params_with(d, (A1, A2), (eta1, eta2))
    k = np.array(bound_gains((r1, r2), (a1, a2), p))
    delta = np.array(d)
    u = np.abs(np.array([r1 - a1, r2 - a2]))
    A, eta = np.array([A1, A2]), np.array([eta1, eta2])
    # (5.9), Slotine's form of sliding_mode's docstring: (I − δ) k = A + δ u + η
    expected = np.linalg.solve(np.eye(2) - delta, A + delta @ u + eta)
    np.testing.assert_allclose(k, expected, rtol=1e-9, atol=1e-9)
    assert (k >= -1e-12).all()
    # (5.8) with equality + η: (1 − δ_ii) k_i − Σ_{j≠i} δ_ij k_j − A_i − Σ_j δ_ij u_j = η_i
    for i in range(2):
        j = 1 - i
        lhs = (1 - d[i][i]) * k[i] - d[i][j] * k[j]
        rhs = A[i] + d[i][0] * u[0] + d[i][1] * u[1]
        assert lhs - rhs == pytest.approx(eta[i], abs=1e-8 * (1 + abs(k).max()))
        assert lhs > rhs  # the sliding condition's inequality (η > 0)


@settings(max_examples=100, deadline=None)
@given(d=deltas(below_one=False))
def test_spectral_radius_at_least_one_is_rejected(d):
    with pytest.raises(ParameterError, match="delta"):
        params_with(d)


@pytest.mark.parametrize(
    "d",
    [
        ((1.0, 0.0), (0.0, 0.5)),  # diagonal entry 1
        ((0.5, 0.5), (0.5, 0.5)),  # ρ = 1 exactly
        ((0.5, 0.6), (0.6, 0.5)),  # ρ = 1.1
        ((0.0, 2.0), (0.6, 0.0)),  # ρ = √1.2
    ],
)
def test_spectral_radius_examples_are_rejected(d):
    assert spectral_radius(d) >= 1 - 1e-15
    with pytest.raises(ParameterError, match="delta"):
        params_with(d)


def test_spectral_radius_below_one_is_accepted():
    d = ((0.5, 0.45), (0.45, 0.5))  # ρ = 0.95
    assert spectral_radius(d) < 1
    p = params_with(d)
    assert p.delta == d


def test_paper_design_values():
    p = SlidingModeParameters()
    assert p.mu == (5.0, 5.0) and p.Gamma == (1.0, 1.0)
    assert (p.gain_mode, p.k1, p.k2) == ("fixed", 50.0, 50.0)
    assert (p.A1, p.A2) == (12.5, 15.0)
    assert p.delta == ((0.5, 0.0), (0.0, 0.5))
    assert p.error_bound == pytest.approx((0.2, 0.2))


@pytest.mark.parametrize(
    "kwargs, name",
    [({"mu1": 0.0}, "mu1"), ({"Gamma2": -1.0}, "Gamma2"), ({"k1": -5.0}, "k1"),
     ({"gain_mode": "adaptive"}, "adaptive"), ({"eta2": math.nan}, "eta2")],
)
def test_invalid_design_parameters(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        SlidingModeParameters(**kwargs)


# ---------------------------------------------------------------------------
# The law (5.10) with a perfect model: σ̇ = −k sat(σ/Γ)
# ---------------------------------------------------------------------------


@st.composite
def scenarios(draw):
    unit = draw(st.sampled_from(["m", "cm"]))
    s, e = coefficient_set(draw(st.sampled_from(COEFFICIENT_SETS)), unit)
    mass = draw(st.floats(2.0, 30.0))
    arm = ArmParameters(m1=mass, m2=mass)
    act = ActuatorParameters(shoulder=s, elbow=e)
    nom = nominal_pressures(arm, act)
    theta_ref = (draw(st.floats(-1.2, 1.2)), draw(st.floats(0.3, 2.8)))
    ref = JointReference(
        theta_ref,
        (draw(st.floats(-2, 2)), draw(st.floats(-2, 2))),
        (draw(st.floats(-5, 5)), draw(st.floats(-5, 5))),
    )
    theta = (theta_ref[0] + draw(st.floats(-0.3, 0.3)), theta_ref[1] + draw(st.floats(-0.3, 0.3)))
    dtheta = (ref.dtheta[0] + draw(st.floats(-1, 1)), ref.dtheta[1] + draw(st.floats(-1, 1)))
    mode = draw(st.sampled_from(["fixed", "bound"]))
    p = SlidingModeParameters(
        mu1=draw(st.floats(1, 10)), mu2=draw(st.floats(1, 10)),
        Gamma1=draw(st.floats(0.1, 2)), Gamma2=draw(st.floats(0.1, 2)),
        gain_mode=mode, k1=draw(st.floats(0, 80)), k2=draw(st.floats(0, 80)),
    )
    direction = (draw(st.sampled_from([1, -1])), draw(st.sampled_from([1, -1])))
    return arm, act, nom, ref, theta, dtheta, p, direction


@settings(max_examples=200, deadline=None)
@given(sc=scenarios())
def test_perfect_model_gives_sigma_dot_minus_k_sat(sc):
    arm, act, nom, ref, theta, dtheta, p, direction = sc
    u = control_law(theta, dtheta, ref, p, ControllerModel(arm, act, nom), direction)
    # what the test computes itself
    e = (theta[0] - ref.theta[0], theta[1] - ref.theta[1])
    de = (dtheta[0] - ref.dtheta[0], dtheta[1] - ref.dtheta[1])
    sigma = (de[0] + p.mu1 * e[0], de[1] + p.mu2 * e[1])
    ddtheta_r = (ref.ddtheta[0] - p.mu1 * de[0], ref.ddtheta[1] - p.mu2 * de[1])
    assert u.error == pytest.approx(e, abs=1e-15)
    assert u.sigma == pytest.approx(sigma, abs=1e-14)
    a, G = drift_and_gain(theta, dtheta, arm, act, nom, direction)
    k = bound_gains(ddtheta_r, a, p) if p.gain_mode == "bound" else (p.k1, p.k2)
    assert u.k == pytest.approx(k, rel=1e-12)
    # the plant is the controller's model: θ̈ = a + G Δp, here through the plant's (A1)
    s_dot = PlantModel(arm, act, nom).derivatives((*theta, *dtheta), u.dp, direction)
    sigma_dot = (s_dot[2] - ddtheta_r[0], s_dot[3] - ddtheta_r[1])
    expected = (-k[0] * sat(sigma[0] / p.Gamma1), -k[1] * sat(sigma[1] / p.Gamma2))
    assert sigma_dot == pytest.approx(expected, abs=1e-9)
    # and through (3.8) with numpy
    np.testing.assert_allclose(np.array(a) + np.array(G) @ np.array(u.dp) - np.array(ddtheta_r), expected, atol=1e-9)


def test_on_the_reference_the_law_only_cancels_the_drift():
    """θ = θ*, θ̇ = θ̇*: σ = 0, so Δp = Ĝ⁻¹(θ̈* − â)."""
    arm, act = ArmParameters(), ActuatorParameters()
    nom = nominal_pressures(arm, act)
    ref = JointReference((-0.5, 1.2), (0.3, -0.4), (1.0, 2.0))
    u = control_law(ref.theta, ref.dtheta, ref, SlidingModeParameters(), ControllerModel(arm, act, nom), (1, 1))
    assert u.sigma == (0.0, 0.0) and u.error == (0.0, 0.0)
    a, G = drift_and_gain(ref.theta, ref.dtheta, arm, act, nom, (1, 1))
    np.testing.assert_allclose(np.linalg.solve(np.array(G), np.array(ref.ddtheta) - np.array(a)), u.dp, rtol=1e-10)


def test_at_equilibrium_at_rest_the_command_is_zero():
    arm, act = ArmParameters(), ActuatorParameters()
    nom = nominal_pressures(arm, act)
    ref = JointReference((-math.pi / 4, HALF_PI), (0.0, 0.0), (0.0, 0.0))
    u = control_law(ref.theta, (0.0, 0.0), ref, SlidingModeParameters(), ControllerModel(arm, act, nom), (1, 1))
    assert u.dp == pytest.approx((0.0, 0.0), abs=1e-9)


def test_sliding_variables():
    ref = JointReference((1.0, 2.0), (0.5, -0.5), (0.0, 0.0))
    e, de, sigma = sliding_variables((1.1, 1.8), (0.7, -0.1), ref, (5.0, 2.0))
    assert e == pytest.approx((0.1, -0.2))
    assert de == pytest.approx((0.2, 0.4))
    assert sigma == pytest.approx((0.2 + 0.5, 0.4 - 0.4), abs=1e-15)


def test_singular_gain_is_a_model_error():
    # τ1s = −n_s r_s (2F1 − K1 (x_ts + x_bs)) = 0 at rest with F1 = K1 r_s π/2 (SI)
    x = 0.0762 * (0.0 + math.pi / 2)
    s = MuscleCoefficients(F1=1.0 * x, K1=1.0)
    arm, act = ArmParameters(), ActuatorParameters(shoulder=s)
    nom = NominalPressures(300.0, 300.0, 300.0, 300.0)
    ref = JointReference((0.0, 1.0), (0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ModelError, match="singular"):
        control_law((0.0, 1.0), (0.0, 0.0), ref, SlidingModeParameters(), ControllerModel(arm, act, nom), (1, 1))
