"""Muscle model (2.2)–(2.5) and the coefficient sets of Table I (pmarm_models.muscle).

Expectations are written from the paper's printed numbers, not read back from the code.
"""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmarm_models.errors import ParameterError
from pmarm_models.muscle import (
    COEFFICIENT_SETS,
    IDEAL,
    P_MAX_KPA,
    P_MIN_KPA,
    TABLE_I,
    MuscleCoefficients,
    coefficient_set,
    muscle_force,
)

NAMES = ("F0", "F1", "K0", "K1", "B0i", "B1i", "B0d", "B1d")

# Table I as printed (rows F0 x1e2, F1, K0, K1 x1e-2, B0i, B1i x1e-3, B0d x1e-1, B1d x1e-4).
PRINTED_TABLE_I = {
    "S1": (1.53, 0.763, 7.17, 4.28, 0.794, 5.19, 8.60, -5.07),
    "E1": (2.58, 1.67, 7.70, 2.18, 0.965, 4.02, 8.11, -8.53),
    "S2": (0.984, 1.49, 6.86, 4.49, 1.26, 8.57, 5.59, -9.11),
    "E2": (2.3, 0.812, 8.25, 4.35, 1.11, 5.21, 8.24, -8.14),
    "S3": (1.69, 1.99, 5.52, 2.82, 1.36, 7.08, 4.22, -9.41),
    "E3": (2.40, 0.722, 6.75, 2.70, 1.35, 6.93, 7.26, -7.46),
}
PRINTED_SCALE = (1e2, 1.0, 1.0, 1e-2, 1.0, 1e-3, 1e-1, 1e-4)

pressure = st.floats(P_MIN_KPA, P_MAX_KPA)
set_names = st.sampled_from(COEFFICIENT_SETS)


def test_validity_band_is_30_to_90_psi():
    # the paper converts with 6.8948 kPa/psi (exact: 6.894757)
    assert P_MIN_KPA == pytest.approx(30 * 6.8948, abs=1e-9)
    assert P_MAX_KPA == pytest.approx(90 * 6.8948, abs=1e-9)
    assert P_MIN_KPA == pytest.approx(30 * 6.894757, abs=0.01)


@pytest.mark.parametrize("name", sorted(PRINTED_TABLE_I))
def test_table_i_columns_with_printed_scale_factors(name):
    c = TABLE_I[name]
    for field, printed, scale in zip(NAMES, PRINTED_TABLE_I[name], PRINTED_SCALE):
        assert getattr(c, field) == pytest.approx(printed * scale, rel=1e-12), (name, field)
    assert c.length_unit == "m"


def test_table_i_scale_factors_spot_values():
    S1 = TABLE_I["S1"]
    assert S1.F0 == pytest.approx(153.0, rel=1e-12)
    assert S1.K1 == pytest.approx(0.0428, rel=1e-12)
    assert S1.B1i == pytest.approx(5.19e-3, rel=1e-12)
    assert S1.B0d == pytest.approx(0.86, rel=1e-12)
    assert S1.B1d == pytest.approx(-5.07e-4, rel=1e-12)
    assert TABLE_I["E2"].F0 == pytest.approx(230.0, rel=1e-12)
    assert TABLE_I["S2"].F0 == pytest.approx(98.4, rel=1e-12)


def test_ideal_coefficients_are_section_ii():
    # (2.2) K = 5.71 + 0.0307 P, (2.3a) B = 1.01 + 0.00691 P, (2.3b) B = 0.6 - 0.000803 P,
    # (2.4) F = 179.2 + 1.39 P
    assert IDEAL.numbers() == {
        "F0": 179.2, "F1": 1.39, "K0": 5.71, "K1": 0.0307,
        "B0i": 1.01, "B1i": 0.00691, "B0d": 0.6, "B1d": -0.000803,
    }
    assert IDEAL.length_unit == "m"


@settings(max_examples=50, deadline=None)
@given(P=pressure)
def test_ideal_polynomials_match_section_ii(P):
    assert IDEAL.K(P) == pytest.approx(5.71 + 0.0307 * P, rel=1e-13)
    assert IDEAL.B(P, inflating=True) == pytest.approx(1.01 + 0.00691 * P, rel=1e-13)
    assert IDEAL.B(P, inflating=False) == pytest.approx(0.6 - 0.000803 * P, rel=1e-12)
    assert IDEAL.F(P) == pytest.approx(179.2 + 1.39 * P, rel=1e-13)


def test_muscle_force_hand_computed():
    # φ = F − B ẋ − K x at P = 400 kPa, x = 0.05 m, ẋ = 0.1 m/s (ideal, SI):
    # F = 179.2 + 556 = 735.2; K x = 17.99 * 0.05 = 0.8995;
    # inflating B ẋ = 3.774 * 0.1 = 0.3774; deflating B ẋ = 0.2788 * 0.1 = 0.02788.
    assert muscle_force(IDEAL, 400.0, 0.05, 0.1, inflating=True) == pytest.approx(733.9231, abs=1e-9)
    assert muscle_force(IDEAL, 400.0, 0.05, 0.1, inflating=False) == pytest.approx(734.27262, abs=1e-9)
    # with "cm" K and B are per cm: K x = 1799 * 0.05, B ẋ = 377.4 * 0.1
    cm = IDEAL.with_length_unit("cm")
    assert muscle_force(cm, 400.0, 0.05, 0.1, inflating=True) == pytest.approx(735.2 - 89.95 - 37.74, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    name=set_names,
    joint=st.integers(0, 1),
    P=pressure,
    x=st.floats(0.0, 0.3),
    dx=st.floats(-1.0, 1.0),
    inflating=st.booleans(),
)
def test_cm_multiplies_K_and_B_by_100_and_leaves_F(name, joint, P, x, dx, inflating):
    m = coefficient_set(name, "m")[joint]
    cm = coefficient_set(name, "cm")[joint]
    assert cm.length_unit == "cm" and m.length_unit == "m"
    assert cm.numbers() == m.numbers()  # the printed numbers are the same, only their unit differs
    assert cm.scale == 100.0 and m.scale == 1.0
    assert cm.F(P) == m.F(P)
    assert cm.K(P) == pytest.approx(100 * m.K(P), rel=1e-13)
    assert cm.B(P, inflating) == pytest.approx(100 * m.B(P, inflating), rel=1e-12, abs=1e-12)
    assert cm.K1_si() == pytest.approx(100 * m.K1, rel=1e-13)
    assert cm.B1_si(inflating) == pytest.approx(100 * (m.B1i if inflating else m.B1d), rel=1e-13)
    # φ − F scales by 100, F itself does not
    F = m.F(P)
    assert muscle_force(cm, P, x, dx, inflating) - F == pytest.approx(
        100 * (muscle_force(m, P, x, dx, inflating) - F), rel=1e-9, abs=1e-9
    )


def test_inflation_and_deflation_damping_differ():
    P = 400.0
    assert IDEAL.B(P, inflating=True) != IDEAL.B(P, inflating=False)
    assert IDEAL.B1_si(True) == 0.00691 and IDEAL.B1_si(False) == -0.000803


def test_coefficient_set_names():
    assert COEFFICIENT_SETS == ("ideal", "set1", "set2", "set3")
    assert coefficient_set("ideal") == (IDEAL, IDEAL)
    for i in "123":
        s, e = coefficient_set("set" + i)
        assert s == TABLE_I["S" + i] and e == TABLE_I["E" + i]
        assert s != e


@pytest.mark.parametrize("bad", ["mm", "M", "", "inch"])
def test_invalid_length_unit_is_named(bad):
    with pytest.raises(ParameterError, match=repr(bad)):
        MuscleCoefficients(length_unit=bad)
    with pytest.raises(ParameterError, match=repr(bad)):
        coefficient_set("set1", bad)
    with pytest.raises(ParameterError, match=repr(bad)):
        IDEAL.with_length_unit(bad)


@pytest.mark.parametrize("bad", ["set4", "Ideal", "S1", ""])
def test_unknown_set_name_is_named(bad):
    with pytest.raises(ParameterError, match=f"got {bad!r}"):
        coefficient_set(bad)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "1.39"])
def test_non_finite_coefficient_is_rejected(value):
    with pytest.raises(ParameterError, match="F1"):
        MuscleCoefficients(F1=value)


def test_coefficients_are_frozen():
    with pytest.raises(AttributeError):
        IDEAL.F1 = 2.0  # type: ignore[misc]
