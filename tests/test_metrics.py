"""pmarm_models.metrics: one definition of the Section VI metrics, row by row or on arrays."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pmarm_models.errors import ParameterError
from pmarm_models.metrics import METRIC_NAMES, TRANSIENT_EPS, StepMetrics, claims, late, metrics

P_OK = (300.0, 310.0, 400.0, 250.0)


def test_rows_reduce_to_hand_computed_metrics():
    m = StepMetrics(transient=1.0, bound=(0.2, 0.3))
    for t, e1, e2 in ((0.0, 0.5, -0.9), (1.0 - TRANSIENT_EPS / 2, -0.1, 0.25), (2.0, 0.15, -0.05)):
        m.add(t, e1, e2, P_OK)
    s = m.summary()
    assert list(s) == list(METRIC_NAMES)
    assert s["max_error_rad"] == [0.5, 0.9]
    assert s["max_error_after_transient_rad"] == [0.15, 0.25]  # the row a rounding below 1 s counts
    assert (s["pressure_min_kPa"], s["pressure_max_kPa"]) == (250.0, 400.0)
    assert s["within_bound"] is True and s["elbow_error_exceeds_shoulder"] is True and s["pressures_in_band"] is True


def test_a_non_finite_value_is_never_skipped():
    m = StepMetrics(0.0, (1.0, 1.0))
    for e1 in (0.1, math.nan, 0.3):
        m.add(0.0, e1, 0.0, P_OK)
    assert math.isnan(m.summary()["max_error_rad"][0])  # not 0.3: a diverged run has no finite peak
    assert m.summary()["within_bound"] is False


def test_without_late_rows_the_late_metrics_are_none_and_metrics_refuses():
    m = StepMetrics(2.0, (0.2, 0.2))
    m.add(0.0, 0.1, 0.1, P_OK)
    s = m.summary()
    assert s["max_error_after_transient_rad"] == [None, None] and s["within_bound"] is None
    assert s["max_error_rad"] == [0.1, 0.1]
    assert StepMetrics(1.0, (0.2, 0.2)).summary()["pressure_min_kPa"] is None
    with pytest.raises(ParameterError, match=r"transient 2.0 s leaves no samples \(run ends at 0.0 s\)"):
        metrics([0.0], [0.1], [0.1], [[300.0]], 2.0, (0.2, 0.2))


def test_claims_and_the_window_are_the_same_on_arrays_as_on_floats():
    late1, late2 = np.array([0.1, 0.3, 0.1]), np.array([0.2, 0.1, 0.05])
    pmin, pmax = np.array([210.0, 210.0, 100.0]), np.array([600.0, 600.0, 600.0])
    on_arrays = claims(late1, late2, pmin, pmax, (0.2, 0.2))
    for i in range(3):
        on_floats = claims(float(late1[i]), float(late2[i]), float(pmin[i]), float(pmax[i]), (0.2, 0.2))
        assert {k: bool(v[i]) for k, v in on_arrays.items()} == on_floats
    assert list(late(np.array([0.999, 1.0 - TRANSIENT_EPS, 1.5]), 1.0)) == [False, True, True]
