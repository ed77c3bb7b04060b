"""The batch closed loop (harness.batch) against the reference, row by row.

The rows of a reference-engine sweep (each sample a full pmarm_models.reference run,
through harness.results.summarize) and the batch engine's rows of the same plants agree in
status, error text and every metric to 1e-12 (relative above 1, absolute below); the
flags are equal. Failed samples are masked without touching the others.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.batch import BatchLoop, run_chunk, simulate_batch
from harness.scenario import scenario_from_dict
from harness.sweep.plan import draw_plant, plan_sweep
from sweep_faults import Unstable, sweep, with_faults
from harness.sweep.store import COEFFICIENT_COLUMNS, FLAG_COLUMNS, METRIC_COLUMNS, STORE_NAME, SweepStore, outcome_rows
from pmarm_models.errors import ModelError
from pmarm_models.paths import SampledPath
from pmarm_models.metrics import metrics
from pmarm_models.reference import Experiment, paper_loop, simulate

TOL = 1e-12
# a sampled path (t = 0 … 3 s) in reach until x ≈ 0.87 m (t ≈ 1.6 s), then on to x = 2 m
SAMPLED_PATH_T = [k / 10 for k in range(31)]
SAMPLED_PATH_X = [0.3 + 0.1 * t if t <= 1 else 0.4 + 0.8 * (t - 1) for t in SAMPLED_PATH_T]
SAMPLED_PATH_Y = [0.3 for _ in SAMPLED_PATH_T]


def close(a: float, b: float) -> bool:
    return abs(a - b) <= TOL * max(1.0, abs(b))


def draws(seed: int, n: int, spread: float) -> np.ndarray:
    plants = [draw_plant(seed, i, spread) for i in range(n)]
    return np.array([[d[c] for c in COEFFICIENT_COLUMNS] for d in plants])


def reference_row(loop, record_every: int = 1) -> dict:
    """What the reference engine's sweep row holds: metrics, or the error text."""
    try:
        out = simulate(loop)
    except ModelError as exc:
        return {"status": "failed", "error": str(exc)}
    idx = list(range(0, len(out["time"]), record_every))
    if idx[-1] != len(out["time"]) - 1:
        idx.append(len(out["time"]) - 1)
    sub = {k: [v[i] for i in idx] for k, v in out.items()}
    m = metrics(sub["time"], sub["e1"], sub["e2"], [sub[k] for k in ("P_bs", "P_ts", "P_be", "P_te")],
                loop.experiment.transient, loop.controller.error_bound)
    late, peak = m["max_error_after_transient_rad"], m["max_error_rad"]
    return {
        "status": "ok", "error": None,
        **dict(zip(METRIC_COLUMNS, (*late, *peak, m["pressure_min_kPa"], m["pressure_max_kPa"]))),
        **{k: int(m[k]) for k in FLAG_COLUMNS},
    }


def assert_rows_equal(batch: dict, ref: dict, label) -> None:
    assert batch["status"] == ref["status"], (label, batch.get("error"), ref.get("error"))
    assert batch["error"] == ref["error"], label
    for k in METRIC_COLUMNS:
        if ref["status"] == "ok":
            assert close(batch[k], ref[k]), (label, k, batch[k], ref[k])
        else:
            assert batch.get(k) is None, (label, k)
    for k in FLAG_COLUMNS:
        assert batch.get(k) == ref.get(k), (label, k)


def columns(o) -> dict:
    """A ChunkOutcome's arrays under the sweep store's column names (nan / 0 where failed)."""
    d = {"status": np.where(o.ok, "ok", "failed"), "error": np.array(o.error, dtype=object)}
    d.update(zip(METRIC_COLUMNS, (o.late_error[:, 0], o.late_error[:, 1], o.max_error[:, 0], o.max_error[:, 1],
                                  o.pressure_min, o.pressure_max)))
    d.update((k, o.flags[k].astype(int)) for k in FLAG_COLUMNS)
    return d


@pytest.mark.slow
def test_batch_rows_equal_the_reference_sweep_rows(tmp_path):
    """60 rows (30 plants of spread 0.9 at 10 and 20 kg, sample 4 made unstable), stored
    by the reference-engine sweep; the batch engine recomputes them from the stored
    coefficients and masses in one chunk."""
    plan = plan_sweep(scenario_from_dict({}), 30, 0.9, seed=5, masses="10,20", engine="reference")
    sweep(with_faults(plan, Unstable(4)), tmp_path, workers=0, plots=False)
    with SweepStore(tmp_path / STORE_NAME) as store:
        stored = store.rows()
    assert len(stored) == 60 and {r["mass"] for r in stored} == {10.0, 20.0}
    # the store keeps each sample's drawn plant; the fault perturbed sample 4 on the worker
    C = np.array([[r[c] * (1e3 if (r["sample_id"], c) == (4, "shoulder_F1") else 1.0) for c in COEFFICIENT_COLUMNS]
                  for r in stored])
    M = np.array([r["mass"] for r in stored])
    rows = outcome_rows(run_chunk(plan.scenario, C, M))
    failed = [r for r in stored if r["status"] == "failed"]
    assert {r["sample_id"] for r in failed} >= {4} and len(failed) < 60
    assert sum(r["within_bound"] == 0 for r in stored if r["status"] == "ok") > 0  # the claim fails for some
    for b, r in zip(rows, stored):
        ref = {k: r[k] for k in ("status", "error", *METRIC_COLUMNS, *FLAG_COLUMNS)}
        if ref["status"] == "failed":
            ref = {k: v for k, v in ref.items() if v is not None}
        assert_rows_equal(b, ref, (r["sample_id"], r["mass"]))
        assert set(b) == {"status", "error", "elapsed_s", *([] if b["status"] == "failed" else [*METRIC_COLUMNS, *FLAG_COLUMNS])}


def _faulty(C: np.ndarray) -> np.ndarray:
    """Three diverging plants: a command that becomes non-finite early, a state that does
    after the transient (shoulder K1 · −1000), one other (elbow K0 · −1000)."""
    C = C.copy()
    C[1, COEFFICIENT_COLUMNS.index("shoulder_F1")] *= 1e3
    C[4, COEFFICIENT_COLUMNS.index("shoulder_K1")] *= -1e3
    C[6, COEFFICIENT_COLUMNS.index("elbow_K0")] *= -1e3
    return C


@pytest.mark.slow
def test_diverging_samples_are_masked_and_the_others_are_their_single_runs():
    sc = scenario_from_dict({})
    C = draws(3, 8, 0.5)
    M = np.linspace(8.0, 22.0, 8)
    clean = columns(run_chunk(sc, C, M))
    faulty = columns(run_chunk(sc, _faulty(C), M))
    assert list(faulty["status"]) == ["ok", "failed", "ok", "ok", "failed", "ok", "failed", "ok"]
    assert all(clean["status"] == "ok")
    loop = BatchLoop(sc.closed_loop(), _faulty(C), M)
    res = simulate_batch(loop)
    for i in range(8):
        alone = columns(run_chunk(sc, _faulty(C)[i: i + 1], M[i: i + 1]))
        for k in (*METRIC_COLUMNS, *FLAG_COLUMNS):
            if faulty["status"][i] == "ok":  # bit for bit: nothing crosses between samples
                assert faulty[k][i] == clean[k][i] == alone[k][0], (i, k)
        assert faulty["error"][i] == alone["error"][0]
        ref = reference_row(loop.scalar_loop(i))
        assert faulty["error"][i] == ref["error"]
        if ref["status"] == "failed":
            t = float(ref["error"].rsplit("t = ", 1)[1].split(" s")[0].split(" ")[0].rstrip(":"))
            assert res.failed_at_s[i] == pytest.approx(t, abs=1e-9)
            assert math.isnan(faulty["late_error_shoulder_rad"][i]) and faulty["within_bound"][i] == 0
        else:
            assert math.isnan(res.failed_at_s[i])
    assert res.failed_at_s[4] > 1.0 and res.failed_at_s[1] < 0.1  # one after the transient, one at once
    kinds = {"the plant state became non-finite", "the controller command became non-finite"}
    assert {k for k in kinds for i in (1, 4, 6) if k in faulty["error"][i]} == kinds  # both kinds of failure


def test_a_path_out_of_reach_fails_every_sample_with_the_references_message():
    """The sampled path leaves the workspace at t ≈ 1.6 s: every sample still running
    fails there; one that diverged before keeps its own failure."""
    base = paper_loop(SampledPath(SAMPLED_PATH_T, SAMPLED_PATH_X, SAMPLED_PATH_Y), "ideal",
                      experiment=Experiment(stop_time=3.0))
    C = _faulty(draws(8, 8, 0.3))
    loop = BatchLoop(base, C, np.full(8, 10.0))
    res = simulate_batch(loop)
    assert not res.ok.any()
    for i in range(8):
        assert res.error[i] == reference_row(loop.scalar_loop(i))["error"]
    assert "out of reach" in res.error[0] and "out of reach" not in res.error[1]
    assert 1.5 < res.failed_at_s[0] < 1.7 and res.failed_at_s[1] < 0.1


VARIANTS = {
    "jacobi": dict(experiment=Experiment(coupling="jacobi")),
    "substeps-3": dict(experiment=Experiment(substeps=3, stop_time=3.0)),
    "bound-gains-circle": dict(path="circle", controller="bound"),
    "line-cm": dict(path="line", length_unit="cm"),
    "controller-20kg": dict(controller_mass=20.0),
}


@pytest.mark.parametrize("name", list(VARIANTS))
def test_variants_equal_the_reference(name):
    from pmarm_models.sliding_mode import SlidingModeParameters

    kw = dict(VARIANTS[name])
    if kw.get("controller") == "bound":
        kw["controller"] = SlidingModeParameters(gain_mode="bound")
    base = paper_loop(kw.pop("path", "spline"), "ideal", **kw)
    C, M = draws(11, 5, 0.6), np.array([10.0, 12.0, 15.0, 18.0, 20.0])
    if base.plant.act.shoulder.length_unit == "cm":
        C = C.copy()
    rows = outcome_rows(run_chunk(base, C, M))
    loop = BatchLoop(base, C, M)
    for i, b in enumerate(rows):
        assert_rows_equal(b, reference_row(loop.scalar_loop(i)), (name, i))


def test_clamped_valve_initial_offset_and_record_interval_equal_the_reference():
    """A scenario with the valve clamp, a start off the path and rows every 5th step."""
    from dataclasses import replace

    sc = scenario_from_dict({"nominal": {"clamp_pressures": True}, "experiment": {"record_interval": 0.05}})
    assert sc.record_every == 5
    base = replace(sc.closed_loop(), initial_state=(-0.2, 1.3, 0.0, 0.5))
    C, M = draws(2, 6, 0.8), np.full(6, 14.0)
    rows = outcome_rows(run_chunk(base, C, M, record_every=5))
    loop = BatchLoop(base, C, M, 5)
    for i, b in enumerate(rows):
        ref = reference_row(loop.scalar_loop(i))  # judged on every step, not on the recorded ones
        assert_rows_equal(b, ref, i)
        assert ref != reference_row(loop.scalar_loop(i), 5), "the recorded rows alone judge otherwise"
    assert min(r["pressure_min_kPa"] for r in rows) >= 206.844 - 1e-9  # the clamp acts
    # the record interval changes nothing the metrics say
    dense = outcome_rows(run_chunk(base, C, M, record_every=1))
    timeless = lambda rs: [{k: v for k, v in r.items() if k != "elapsed_s"} for r in rs]  # noqa: E731
    assert timeless(dense) == timeless(rows)


@pytest.mark.parametrize(
    "C, M, match",
    [
        (np.ones((3, 15)), np.ones(3), "coefficients must be"),
        (np.ones((3, 16)), np.ones(2), "coefficients must be"),
        (np.ones((2, 16)), np.array([1.0, -1.0]), "positive"),
        (np.full((2, 16), np.nan), np.ones(2), "finite"),
    ],
)
def test_bad_chunks_are_refused(C, M, match):
    with pytest.raises(ValueError, match=match):
        run_chunk(scenario_from_dict({}), C, M)


def test_run_chunk_refuses_what_is_not_a_loop():
    with pytest.raises(TypeError, match="Scenario or a ClosedLoop"):
        run_chunk({"path": "spline"}, np.ones((1, 16)), np.ones(1))


def test_a_scenario_with_a_sampled_path_csv_equals_the_reference(tmp_path):
    """The joint reference is the scalar code's, so a CSV path costs nothing extra."""
    from fmus.path_csv import write_path_csv

    t = [k / 10 for k in range(21)]
    write_path_csv(SampledPath(t, [0.3 + 0.1 * v for v in t], [0.3 + 0.05 * v * v for v in t]), tmp_path / "p.csv")
    sc = scenario_from_dict({"path": {"csv": "p.csv", "time_offset": 0.1},
                             "experiment": {"stop_time": 1.8, "transient": 0.5}}, "csv", tmp_path)
    C, M = draws(6, 5, 0.7), np.array([9.0, 10.0, 11.0, 12.0, 13.0])
    rows = outcome_rows(run_chunk(sc, C, M))
    loop = BatchLoop(sc.closed_loop(), C, M)
    assert any(r["status"] == "ok" for r in rows)
    for i, b in enumerate(rows):
        assert_rows_equal(b, reference_row(loop.scalar_loop(i)), i)


def test_a_transient_beyond_the_run_is_refused_with_the_scenario_before_any_sample():
    from harness.errors import ScenarioError

    with pytest.raises(ScenarioError, match="transient = 6 s is not shorter than stop_time = 5 s"):
        scenario_from_dict({"experiment": {"transient": 6.0}})


def test_a_grid_chunk_over_several_paths_is_each_paths_chunk():
    from harness.batch import run_grid_chunk

    bases = {p: scenario_from_dict({"path": {"kind": p}}) for p in ("spline", "circle", "line")}
    C = draws(9, 4, 0.4)
    rows_C = np.repeat(C, 3, axis=0)  # sample → path, as a sweep grid orders its rows
    paths = ["spline", "circle", "line"] * 4
    M = np.array([10.0, 15.0, 20.0] * 4)
    grid = columns(run_grid_chunk(bases, paths, rows_C, M))
    for p in bases:
        idx = [i for i, q in enumerate(paths) if q == p]
        alone = columns(run_chunk(bases[p], rows_C[idx], M[idx]))
        for k in (*METRIC_COLUMNS, *FLAG_COLUMNS, "status", "error"):
            assert list(grid[k][idx]) == list(alone[k]), (p, k)
    assert len(set(grid["late_error_elbow_rad"])) == 12  # the paths differ
