"""The step: batch and reference take the same RK4 steps at any communication step; the
step study of ``pmarm reproduce --refine`` (harness.reproduce.refine) measures RK4's
order 4 and the zero-order hold's order 1; the committed report is what the command writes.

Observed orders are checked against sequences of known order first (any step ratio),
then on two experiments of Section VI: the integration order at two communication steps
(1, 4, 16 substeps), the sampling order over three steps (an order needs three).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.batch import BatchLoop, simulate_batch
from harness.cli import cli
from harness.reproduce.refine import (
    LATE, ORDERS, TRAJECTORY, observed_order, order_of_differences, refine, richardson,
)
from harness.reproduce.report import markdown
from harness.reproduce.step_map import main as step_map_main, path_mass_changes
from harness.sweep.plan import draw_plant
from harness.sweep.store import COEFFICIENT_COLUMNS
from pmarm_models.plant import MAX_INTERNAL_STEP
from pmarm_models.metrics import metrics
from pmarm_models.reference import Experiment, paper_loop, simulate

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs" / "reproduction"


def _late_and_peak(loop) -> list[float]:
    out = simulate(loop)
    m = metrics(out["time"], out["e1"], out["e2"], [out[k] for k in ("P_bs", "P_ts", "P_be", "P_te")],
                loop.experiment.transient, loop.controller.error_bound)
    return [*m["max_error_after_transient_rad"], *m["max_error_rad"], m["pressure_min_kPa"], m["pressure_max_kPa"]]


@pytest.mark.parametrize("step, substeps", [(0.02, 1), (0.03, 2)])
def test_batch_equals_the_reference_at_a_step_longer_than_the_internal_step(step, substeps):
    """At h = 0.02 s the plant takes 2 RK4 steps (none longer than 0.01 s), at 0.03 s with
    2 substeps requested 3: the batch engine takes the same (the reference's rule)."""
    exp = Experiment(step=step, substeps=substeps, stop_time=3.0)
    assert exp.rk4_steps == round(step / MAX_INTERNAL_STEP) > substeps
    C = np.array([[draw_plant(12, i, 0.5)[c] for c in COEFFICIENT_COLUMNS] for i in range(3)])
    M = np.array([10.0, 15.0, 20.0])
    for path in ("spline", "circle"):
        loop = BatchLoop(paper_loop(path, "ideal", experiment=exp), C, M)
        res = simulate_batch(loop)
        assert res.ok.all()
        for i in range(3):
            batch = [*res.late_error[i], *res.max_error[i], res.pressure_min[i], res.pressure_max[i]]
            ref = _late_and_peak(loop.scalar_loop(i))
            assert np.max(np.abs(np.subtract(batch, ref))) <= 1e-12, (path, i, batch, ref)


def test_the_batch_sweeps_cross_check_over_the_fmus_passes_at_a_step_of_0_02(tmp_path):
    scenario = tmp_path / "h02.toml"
    scenario.write_text("[experiment]\nstep = 0.02\nstop_time = 3.0\n")
    out = tmp_path / "sweep"
    r = CliRunner().invoke(cli, ["sweep", str(scenario), "--engine", "batch", "--samples", "2", "--masses", "10,20",
                                 "--check-every", "1", "--workers", "0", "--no-plots", "--out", str(out)])
    assert r.exit_code == 0, r.output
    check = json.loads((out / "summary.json").read_text())["check"]
    assert check["rows"] == 4 and check["mismatched"] == 0 and check["worst_delta_rad"] <= 1e-12, check


@pytest.mark.parametrize("p", [1.0, 4.0])
@pytest.mark.parametrize("d", [(0.02, 0.01, 0.005), (0.005, 0.0025, 0.001), (0.01, 0.0025, 0.000625)])
def test_observed_order_and_richardson_recover_a_known_expansion(p, d):
    v = [0.3 + 2.0 * x ** p for x in d]  # the limit 0.3, order p
    assert observed_order(d, v) == pytest.approx(p, abs=1e-6)
    assert order_of_differences(d, abs(v[0] - v[1]), abs(v[1] - v[2])) == pytest.approx(p, abs=1e-6)
    assert richardson(d[1], v[1], d[2], v[2], p) == pytest.approx(0.3, abs=1e-12)
    assert abs(richardson(d[1], v[1], d[2], v[2], p + 1) - 0.3) > 0.1 * (v[2] - 0.3)  # the order matters


def test_observed_order_is_none_below_round_off_or_without_monotone_convergence():
    d = (0.02, 0.01, 0.005)
    assert observed_order(d, [1.0, 1.0 + 1e-13, 1.0 + 2e-13]) is None  # shift below 1e-12
    assert observed_order(d, [1.0, 1.0 + 1e-9, 1.0 + 1e-9 + 1e-14]) is None  # finer difference is round-off
    assert observed_order(d, [1.0, 1.1, 1.0]) is None  # oscillates
    assert observed_order(d, [1.0, 1.1, 1.11]) == pytest.approx(np.log2(10))


def _within(p, kind) -> bool:
    p0, tol = ORDERS[kind]
    return abs(p - p0) <= tol


def test_the_study_of_two_experiments_at_two_steps_gives_rk4s_order_4():
    study = refine(["spline_set2", "circle_set1"], ("m",), steps=(0.01, 0.005), check_steps=None, echo=lambda s: None)
    d = study["length_units"]["m"]
    for name, ex in d["experiments"].items():
        assert [i["step_s"] for i in ex["integration"]] == [0.01, 0.005]
        for i in ex["integration"]:
            assert i["rk4_steps"] == [1, 4, 16]
            for q in TRAJECTORY:  # the trajectory's integration error: resolved and of order 4 at both steps
                assert i["order"][q] is not None and _within(i["order"][q], "integration"), (name, i["step_s"], q, i["order"])
            assert 0 < i["error"][TRAJECTORY[1]][0] < 1e-7  # 1 substep: RK4's error against the limit
            assert abs(i["error"][TRAJECTORY[1]][1]) < i["error"][TRAJECTORY[1]][0] / 100  # 4 substeps: ×256 smaller
        assert all(v == [] for v in ex["sampling"]["order"].values())  # a sampling order needs three steps
        v = ex["sampling"]["values"]
        assert ex["sampling"]["limit"][LATE[1]] == pytest.approx(2 * v[1][LATE[1]] - v[0][LATE[1]], abs=1e-15)
        for c, verdict in ex["verdicts"].items():
            assert verdict["held"] and verdict["flips"] == [] and verdict["ratio"] < 0.05, (name, c, verdict)
    assert d["summary"]["order_violations"]["all"]["trajectory"] == []


def test_the_sampling_order_of_two_experiments_over_three_steps_is_1():
    study = refine(["spline_set2", "circle_set1"], ("m",), steps=(0.01, 0.005, 0.0025), substeps=(1, 4),
                   check_steps=None, echo=lambda s: None)
    for name, ex in study["length_units"]["m"]["experiments"].items():
        s = ex["sampling"]
        for q in TRAJECTORY:
            (p,) = s["order"][q]
            assert p is not None and _within(p, "sampling"), (name, q, p)
        # the controller's sampling moves the trajectory far more than the integration does
        assert min(s["shift_at_reproduction_step"][q] for q in TRAJECTORY) > 1e3 * ex["integration"][0]["error"][TRAJECTORY[0]][0]


def test_the_studys_run_at_the_reproductions_step_is_the_reproductions():
    study = refine(["line_set3"], ("cm",), steps=(0.01,), substeps=(1,), check_steps=None, echo=lambda s: None)
    rep = json.loads((DOCS / "reproduction.json").read_text())
    got = study["length_units"]["cm"]["experiments"]["line_set3"]["reproduction"]
    want = rep["length_units"]["cm"]["runs"]["line_set3"]["summary"]
    assert [got[q] for q in LATE] == pytest.approx(want["max_error_after_transient_rad"], abs=1e-12)
    assert got["pressure_min_kPa"] == pytest.approx(want["pressure_min_kPa"], abs=1e-9)


def test_the_committed_report_is_what_reproduce_refine_writes():
    rep = json.loads((DOCS / "reproduction.json").read_text())
    study = json.loads((DOCS / "refine.json").read_text())
    assert (DOCS / "report.md").read_text() == markdown(rep, study)
    assert (DOCS / "figures" / "step_late_errors.png").is_file()
    for lu, d in study["length_units"].items():  # the study's acceptance, as committed
        assert d["summary"]["flips"] == [], lu
        assert max(d["cross_check"]["worst_abs_difference"][q] for q in LATE) <= 1e-12, lu
        assert d["summary"]["orders"]["headline"]["integration"]["trajectory"]["within_tolerance"] == 24, lu
        # θ's sampling order is 1 ± 0.3 except where σ leaves the boundary layer after the transient
        irregular = {v.split(":")[0] for v in d["summary"]["order_violations"]["headline"]["trajectory"]}
        switching = {n for n, r in rep["length_units"][lu]["runs"].items()
                     if max(r["assumptions"]["late"]["fraction_outside_boundary_layer"]) > 0}
        assert irregular <= switching, (lu, irregular - switching)
    assert study["length_units"]["m"]["summary"]["order_violations"]["headline"]["trajectory"] == []


def test_the_map_rerun_at_the_same_step_changes_nothing_and_a_missing_map_is_one_line(tmp_path, capsys):
    rows = path_mass_changes("line", 17.5, [0.6, 0.9], 12, 12, (0.01, 0.01))
    assert [r["changed"] for r in rows] == [{"within_bound": 0, "elbow_error_exceeds_shoulder": 0, "pressures_in_band": 0}] * 2
    assert all(r["max_abs_late_difference_rad"] == 0.0 for r in rows)
    assert rows[1]["counts_at_base_step"]["within_bound"] < 12  # the claim fails for some of these plants
    assert step_map_main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: cannot read") and "map.json" in err[0]
    assert list(tmp_path.iterdir()) == []
