"""Robustness maps (harness.sweep.maps, map_plots) against direct computations.

Wilson intervals against scipy.stats.binomtest(...).proportion_ci("wilson"); cell
fractions recounted here from the rows; quantiles against the standard library's
statistics.quantiles (method "inclusive", the same linear interpolation as numpy's
default, written independently).
"""
from __future__ import annotations

import statistics

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest

from harness.sweep.map_plots import grid, save_map_figures
from harness.sweep.maps import Z95, empirical_rank, largest_spread_keeping, map_cells, wilson_interval


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 5000), data=st.data())
def test_wilson_interval_is_scipys(n, data):
    k = data.draw(st.integers(0, n))
    lo, hi = wilson_interval(k, n)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)
    assert 0 <= lo <= k / n <= hi <= 1


def test_wilson_interval_by_hand():
    # 5 of 10: centre 1/2, half-width z/(1 + z²/10) · √(1/40 + z²/400)
    z = Z95
    half = z / (1 + z * z / 10) * (0.025 + z * z / 400) ** 0.5
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-15)
    assert wilson_interval(0, 0) is None
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(3, 2)


def _rows(seed: int = 1) -> list[dict]:
    """Synthetic sweep rows: 2 paths × 2 masses × 3 spreads, some failed, some lost."""
    rng = np.random.default_rng(seed)
    rows = []
    for path in ("spline", "circle"):
        for mass in (10.0, 20.0):
            for spread in (0.1, 0.5, 0.9):
                for i in range(int(rng.integers(15, 40))):
                    status = rng.choice(["ok", "ok", "ok", "ok", "failed", "lost"])
                    r = {"sample_id": i, "path": path, "mass": mass, "spread": spread, "status": str(status)}
                    if status == "ok":
                        e = rng.lognormal(np.log(0.1 * (1 + spread)), 0.6, 2)
                        r.update(late_error_shoulder_rad=e[0], late_error_elbow_rad=e[1],
                                 within_bound=int(e.max() <= 0.2), elbow_error_exceeds_shoulder=int(e[1] > e[0]),
                                 pressures_in_band=int(rng.random() < 0.7))
                    rows.append(r)
    return rows


def test_map_cells_count_and_quantiles_as_a_direct_computation():
    import json

    rows = _rows()
    cells = map_cells(rows)
    assert len(cells) == 12
    assert json.loads(json.dumps(cells)) == cells  # summary.json's "map" as it is
    assert [(c["path"], c["mass_kg"], c["spread"]) for c in cells] == sorted((c["path"], c["mass_kg"], c["spread"]) for c in cells)
    for c in cells:
        mine = [r for r in rows if (r["path"], r["mass"], r["spread"]) == (c["path"], c["mass_kg"], c["spread"])]
        final = [r for r in mine if r["status"] != "lost"]
        ok = [r for r in final if r["status"] == "ok"]
        assert (c["n"], c["n_ok"], c["n_failed"]) == (len(final), len(ok), len(final) - len(ok))
        for key, denominator in (("within_bound", final), ("pressures_in_band", final), ("elbow_error_exceeds_shoulder", ok)):
            k = sum(1 for r in ok if r[key] == 1)
            f = c[key]
            assert (f["k"], f["n"]) == (k, len(denominator))
            assert f["value"] == pytest.approx(k / len(denominator))
            ci = binomtest(k, len(denominator)).proportion_ci(method="wilson")
            assert f["ci95"] == pytest.approx([ci.low, ci.high], abs=1e-12)
        for joint in ("shoulder", "elbow"):
            q = statistics.quantiles([r[f"late_error_{joint}_rad"] for r in ok], n=100, method="inclusive")
            got = c["late_error_quantiles_rad"][joint]
            assert [got["50"], got["95"], got["99"]] == pytest.approx([q[49], q[94], q[98]], rel=1e-12)


def test_map_cells_with_one_spread_for_all_rows_and_no_completed_rows():
    rows = [{"path": "line", "mass": 15, "status": "failed"} for _ in range(4)]
    (c,) = map_cells(rows, spread=0.3)
    assert (c["spread"], c["n"], c["n_ok"]) == (0.3, 4, 0)
    assert c["within_bound"]["value"] == 0.0 and c["elbow_error_exceeds_shoulder"]["value"] is None
    assert c["late_error_quantiles_rad"] == {"shoulder": None, "elbow": None}
    with pytest.raises(ValueError, match="no spread"):
        map_cells(rows)


def _cell(path, mass, spread, k, n):
    return {"path": path, "mass_kg": mass, "spread": spread, "n": n,
            "within_bound": {"k": k, "n": n, "value": k / n, "ci95": list(wilson_interval(k, n))}}


def test_largest_spread_keeping_the_bound():
    cells = [
        _cell("spline", 10.0, 0.1, 2000, 2000), _cell("spline", 10.0, 0.2, 1950, 2000),
        _cell("spline", 10.0, 0.3, 1880, 2000), _cell("spline", 10.0, 0.4, 1990, 2000),  # a dip at 0.3 ends it
        _cell("spline", 20.0, 0.1, 1800, 2000),
        _cell("line", 10.0, 0.1, 1902, 2000),  # 95.1 %: the estimate keeps it, the lower end does not
    ]
    assert largest_spread_keeping(cells) == {("line", 10.0): 0.1, ("spline", 10.0): 0.2, ("spline", 20.0): None}
    lower = largest_spread_keeping(cells, use="lower")
    assert lower[("line", 10.0)] is None and lower[("spline", 10.0)] == 0.2
    with pytest.raises(ValueError, match="use"):
        largest_spread_keeping(cells, use="upper")


def test_empirical_rank():
    assert empirical_rank([0.1, 0.2, 0.3, 0.4], 0.25) == 0.5
    assert empirical_rank([0.1, 0.2], 0.05) == 0.0 and empirical_rank([0.1, 0.2], 0.2) == 1.0
    with pytest.raises(ValueError):
        empirical_rank([], 1.0)


def test_map_figures_and_grid(tmp_path):
    cells = map_cells(_rows(2))
    cells = [c for c in cells if not (c["path"] == "circle" and c["mass_kg"] == 20.0 and c["spread"] == 0.9)]
    spreads, masses, Z = grid(cells, "circle")
    assert list(spreads) == [0.1, 0.5, 0.9] and list(masses) == [10.0, 20.0]
    assert np.isnan(Z[1, 2]) and Z[0, 0] == next(
        c["within_bound"]["value"] for c in cells if (c["path"], c["mass_kg"], c["spread"]) == ("circle", 10.0, 0.1))
    files = save_map_figures(cells, tmp_path)
    assert sorted(f.name for f in files) == ["map_circle.png", "map_spline.png", "quantiles_circle.png", "quantiles_spline.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000


def test_a_map_of_batch_rows():
    """Batch chunks of 24 plants at spreads 0.1 and 0.9, 10 kg: every plant of ±10 %
    keeps the bound, not every plant of ±90 %."""
    from harness.batch import run_chunk
    from harness.scenario import scenario_from_dict
    from harness.sweep.plan import draw_plant
    from harness.sweep.store import COEFFICIENT_COLUMNS, outcome_rows

    sc = scenario_from_dict({})
    rows = []
    for spread in (0.1, 0.9):
        plants = [draw_plant(4, i, spread) for i in range(24)]
        C = np.array([[d[c] for c in COEFFICIENT_COLUMNS] for d in plants])
        for r in outcome_rows(run_chunk(sc, C, np.full(24, 10.0))):
            rows.append({**r, "path": "spline", "mass": 10.0, "spread": spread})
    low, high = map_cells(rows)
    assert low["within_bound"]["value"] == 1.0 and low["n"] == 24
    assert high["within_bound"]["value"] < 1.0
    assert high["late_error_quantiles_rad"]["elbow"]["99"] > low["late_error_quantiles_rad"]["elbow"]["99"]
