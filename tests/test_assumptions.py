"""Section V's assumptions measured along runs (pmarm_models.assumptions)."""
from __future__ import annotations

import pytest

from pmarm_models.assumptions import SERIES, measure_assumptions
from pmarm_models.reference import paper_loop, simulate


def _measure(loop):
    out = simulate(loop)
    return out, measure_assumptions(loop, {n: out[n] for n in SERIES})


def test_a_perfect_model_meets_every_assumption():
    loop = paper_loop("circle", "ideal")
    _, a = _measure(loop)
    for w in ("all", "late"):
        assert a[w]["max_drift_error"] == pytest.approx([0.0, 0.0], abs=1e-9)
        assert max(max(row) for row in a[w]["max_Delta"]) == pytest.approx(0.0, abs=1e-9)
        assert a[w]["min_gain_fraction"] == pytest.approx([1.0, 1.0], abs=1e-9)
        assert a[w]["drift_bound_holds"] == [True, True] and a[w]["gain_bound_holds"]
    assert a["late"]["fraction_outside_boundary_layer"] == [0.0, 0.0]


def test_sigma_is_the_controllers_sliding_variable():
    out, a = _measure(paper_loop("line", "set2"))
    assert a["all"]["max_abs_sigma"][0] == pytest.approx(max(abs(v) for v in out["sigma1"]), abs=1e-12)
    assert a["all"]["max_abs_sigma"][1] == pytest.approx(max(abs(v) for v in out["sigma2"]), abs=1e-12)


def test_doubled_mass_with_set1_leaves_the_boundary_layer():
    """VI.D with set 1: the shoulder's sigma stays outside the layer after the transient."""
    _, a = _measure(paper_loop("spline", "set1", mass=20.0))
    assert a["late"]["fraction_outside_boundary_layer"][0] > 0.5
    assert a["late"]["max_abs_sigma"][0] > 1.0
    assert not a["late"]["drift_bound_holds"][0]
