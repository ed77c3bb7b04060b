"""Section IV nominal pressures (4.3)–(4.10) (pmarm_models.equilibrium).

The formulas must hold the arm at rest at the equilibrium pose with Δp = 0; they are
cross-checked against the static torque balance solved by numpy from forces written
here, and the paper's printed P0ts, P0be are compared with what the formulas give.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmarm_models.actuation import ActuatorParameters, NominalPressures, drift_and_gain
from pmarm_models.arm import ArmParameters
from pmarm_models.equilibrium import P0BS_PAPER, P0TE_PAPER, PAPER_PRINTED, THETA_EQ, nominal_pressures
from pmarm_models.errors import ParameterError
from pmarm_models.muscle import COEFFICIENT_SETS, MuscleCoefficients, coefficient_set
from pmarm_models.plant import PlantModel

HALF_PI = math.pi / 2


def test_section_iv_constants():
    assert THETA_EQ == (-math.pi / 4, math.pi / 2)
    assert P0BS_PAPER == 310.3 and P0TE_PAPER == 310.3
    assert PAPER_PRINTED == {"P0ts": 449.6, "P0be": 310.5}


def model(coefficients, unit, mass):
    s, e = coefficient_set(coefficients, unit)
    return ArmParameters(m1=mass, m2=mass), ActuatorParameters(shoulder=s, elbow=e)


@pytest.mark.parametrize("unit", ["m", "cm"])
@pytest.mark.parametrize("coefficients", COEFFICIENT_SETS)
@pytest.mark.parametrize("mass", [1.0, 5.0, 10.0, 20.0, 35.0])
def test_equilibrium_pose_has_zero_acceleration(unit, coefficients, mass):
    arm, act = model(coefficients, unit, mass)
    nom = nominal_pressures(arm, act)
    for direction in [(1, 1), (-1, -1), (1, -1), (-1, 1)]:
        a, _ = drift_and_gain(THETA_EQ, (0.0, 0.0), arm, act, nom, direction)
        assert a == pytest.approx((0.0, 0.0), abs=1e-9)
        s = PlantModel(arm, act, nom).derivatives((*THETA_EQ, 0.0, 0.0), (0.0, 0.0), direction)
        assert s == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-9)
    # not vacuous: the same arm with both nominal pressures of a joint equal accelerates
    flat = NominalPressures(nom.P0bs, nom.P0bs, nom.P0te, nom.P0te)
    a, _ = drift_and_gain(THETA_EQ, (0.0, 0.0), arm, act, flat, (1, 1))
    assert max(abs(a[0]), abs(a[1])) > 1e-3


# random models, poses and chosen pressures for the Section IV formulas
EQUILIBRIUM_CASES = given(
    coefficients=st.sampled_from(COEFFICIENT_SETS),
    unit=st.sampled_from(["m", "cm"]),
    mass=st.floats(1.0, 40.0),
    th1=st.floats(-1.4, 1.4),
    th2=st.floats(0.2, math.pi - 0.2),
    P0bs=st.floats(220.0, 600.0),
    P0te=st.floats(220.0, 600.0),
)


@settings(max_examples=100, deadline=None)
@EQUILIBRIUM_CASES
def test_any_pose_is_held_with_dp_zero(coefficients, unit, mass, th1, th2, P0bs, P0te):
    arm, act = model(coefficients, unit, mass)
    nom = nominal_pressures(arm, act, (th1, th2), P0bs=P0bs, P0te=P0te)
    assert nom.P0bs == P0bs and nom.P0te == P0te
    a, _ = drift_and_gain((th1, th2), (0.0, 0.0), arm, act, nom, (1, 1))
    assert a == pytest.approx((0.0, 0.0), abs=1e-9)


# ---------------------------------------------------------------------------
# Independent static torque balance
# ---------------------------------------------------------------------------


def static_balance(arm: ArmParameters, act: ActuatorParameters, theta_eq, P0bs, P0te):
    """(P0ts, P0be) with τ(Δp = 0, ẋ = 0) = f(θeq), by numpy.linalg.solve.

    At rest φ = F0 + F1 P − (K0 + K1 P) x is affine in P; the torques (3.1) are then affine
    in the unknowns (P0ts, P0be): τ(u) = τ(0) + M u, with M from unit perturbations.
    """
    th1, th2 = theta_eq
    g = arm.g
    # gravity torques written here: τ12 (4.2) and τ2 (4.7)
    tau12 = (arm.m1 * arm.lc1 + arm.m2 * arm.l1) * g * math.cos(th1) + arm.m2 * arm.lc2 * g * math.cos(th1 + th2)
    tau2 = arm.m2 * arm.lc2 * g * math.cos(th1 + th2)
    unit = {"m": 1.0, "cm": 100.0}

    def phi(c: MuscleCoefficients, P, x):
        return c.F0 + c.F1 * P - (c.K0 + c.K1 * P) * unit[c.length_unit] * x

    x_ts, x_bs = act.r_s * (th1 + HALF_PI), act.r_s * (HALF_PI - th1)
    x_te, x_be = act.r_e * (math.pi - th2), act.r_e * th2

    def tau(u):
        P0ts, P0be = u
        S, E = act.shoulder, act.elbow
        return np.array([
            act.n_s * (phi(S, P0ts, x_ts) - phi(S, P0bs, x_bs)) * act.r_s,
            act.n_e * (phi(E, P0be, x_be) - phi(E, P0te, x_te)) * act.r_e,
        ])

    t0 = tau((0.0, 0.0))
    M = np.column_stack([tau((1.0, 0.0)) - t0, tau((0.0, 1.0)) - t0])
    return np.linalg.solve(M, np.array([tau12, tau2]) - t0)


@settings(max_examples=100, deadline=None)
@EQUILIBRIUM_CASES
def test_formulas_43_48_equal_static_torque_balance(coefficients, unit, mass, th1, th2, P0bs, P0te):
    arm, act = model(coefficients, unit, mass)
    nom = nominal_pressures(arm, act, (th1, th2), P0bs=P0bs, P0te=P0te)
    expected = static_balance(arm, act, (th1, th2), P0bs, P0te)
    assert (nom.P0ts, nom.P0be) == pytest.approx(tuple(expected), rel=1e-9, abs=1e-7)


# ---------------------------------------------------------------------------
# The paper's numbers
# ---------------------------------------------------------------------------


def paper_numbers_by_hand(scale):
    """(4.3)–(4.10) written out for the Section VI arm, ideal muscles, P0bs = P0te = 310.3."""
    F1, K0, K1 = 1.39, 5.71 * scale, 0.0307 * scale
    r_s, r_e, n_s, n_e = 0.0762, 0.0508, 6, 3
    th1, th2 = -math.pi / 4, math.pi / 2
    g = 9.81
    tau12 = (10 * 0.23 + 10 * 0.46) * g * math.cos(th1) + 10 * 0.23 * g * math.cos(th1 + th2)
    tau2 = 10 * 0.23 * g * math.cos(th1 + th2)
    Ds = F1 - K1 * r_s * (th1 + HALF_PI)
    ms = (F1 - K1 * r_s * (HALF_PI - th1)) / Ds
    cs = (2 * K0 * r_s * th1 + tau12 / (n_s * r_s)) / Ds
    De = F1 - K1 * r_e * th2
    me = (F1 - K1 * r_e * (math.pi - th2)) / De
    ce = (K0 * r_e * (2 * th2 - math.pi) + tau2 / (n_e * r_e)) / De
    return ms * 310.3 + cs, me * 310.3 + ce


def test_paper_numbers_are_not_reproduced_by_the_formulas_si():
    """Finding: under the SI reading the formulas give P0ts = 409.5 kPa, P0be = 385.7 kPa,
    not the printed 449.6 / 310.5 kPa (ideal coefficients, 10 kg links)."""
    P0ts, P0be = paper_numbers_by_hand(1.0)
    assert P0ts == pytest.approx(409.54, abs=0.1)
    assert P0be == pytest.approx(385.75, abs=0.1)
    # the same through the static balance solved by numpy
    arm, act = model("ideal", "m", 10.0)
    assert tuple(static_balance(arm, act, THETA_EQ, 310.3, 310.3)) == pytest.approx((409.54, 385.75), abs=0.1)
    nom = nominal_pressures(arm, act)
    assert nom.P0ts == pytest.approx(409.54, abs=0.1)
    assert nom.P0be == pytest.approx(385.75, abs=0.1)
    assert abs(nom.P0ts - PAPER_PRINTED["P0ts"]) > 1.0
    assert abs(nom.P0be - PAPER_PRINTED["P0be"]) > 1.0


def test_paper_numbers_under_the_cm_reading():
    """With K, B per cm the formulas give P0ts = 274.8 kPa, P0be = 401.7 kPa: no closer."""
    P0ts, P0be = paper_numbers_by_hand(100.0)
    assert P0ts == pytest.approx(274.83, abs=0.1)
    assert P0be == pytest.approx(401.73, abs=0.1)
    arm, act = model("ideal", "cm", 10.0)
    nom = nominal_pressures(arm, act)
    assert (nom.P0ts, nom.P0be) == pytest.approx((274.83, 401.73), abs=0.1)
    assert abs(nom.P0ts - PAPER_PRINTED["P0ts"]) > 1.0
    assert abs(nom.P0be - PAPER_PRINTED["P0be"]) > 1.0


def test_zero_denominator_is_a_parameter_error():
    # Δ_s = F1 − K1 r_s (θ1eq + π/2) = 0 exactly
    K1 = 1.0
    F1 = K1 * 0.0762 * (THETA_EQ[0] + math.pi / 2)
    s = MuscleCoefficients(F1=F1, K1=K1)
    with pytest.raises(ParameterError, match="Delta_s"):
        nominal_pressures(ArmParameters(), ActuatorParameters(shoulder=s))
