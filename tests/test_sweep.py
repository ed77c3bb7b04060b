"""Robustness sweeps (harness.sweep): the draws, the store, resume, failures, the Dask
cluster's lifecycle and the command line.

Tests that start a LocalCluster are marked ``integration``; they keep N small and use
the in-process reference engine except where the FMUs are the point.
"""
from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from click.testing import CliRunner

from harness.scenario import scenario_from_dict
from harness.cli import cli
from harness.errors import StoreMismatch, SweepError
from harness.sweep.analysis import spearman
from harness.sweep.plan import draw_plant, plan_sweep
from harness.sweep.store import COEFFICIENT_COLUMNS, FLAG_COLUMNS, METRIC_COLUMNS, STORE_NAME, SweepStore
from sweep_faults import ExitAlways, ExitOnce, Unstable, committed_rows, running, sweep, with_faults
from sweep_faults import by_key as _by_key, store_rows as _rows
from pmarm_models.muscle import IDEAL

REPO = Path(__file__).resolve().parents[1]
METRICS = ("status", *METRIC_COLUMNS, *FLAG_COLUMNS, "error")


def _plan(samples=4, spread=0.5, seed=7, engine="reference", **kw):
    return plan_sweep(scenario_from_dict({}), samples, spread, seed, engine=engine, **kw)


def _faulted_sweep(out: Path, samples: int, fault):
    """(plan, report, rows by key) of a sweep of ``samples`` samples on two workers with ``fault``."""
    plan = _plan(samples=samples)
    report = sweep(with_faults(plan, fault), out, workers=2, plots=False)
    return plan, report, _by_key(_rows(out))


def _dask_children() -> set[int]:
    """Live child processes of this test process, other than multiprocessing's tracker."""
    out = set()
    for p in psutil.Process().children(recursive=True):
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE and "resource_tracker" not in " ".join(p.cmdline()):
                out.add(p.pid)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.fixture
def no_stray_workers():
    """check() fails if a process started since the test began is still alive once the
    processes that were exiting have exited (their exits observed, up to 120 s on a loaded
    machine); called again when the test ends."""
    before = _dask_children()

    def check() -> None:
        exiting = []
        for pid in _dask_children() - before:
            try:
                exiting.append(psutil.Process(pid))
            except psutil.NoSuchProcess:
                pass
        _, alive = psutil.wait_procs(exiting, timeout=120)
        stray = {p.pid for p in alive} & _dask_children()
        assert not stray, f"stray processes after the sweep: {[psutil.Process(p).cmdline() for p in stray]}"

    yield check
    check()


# -- the draws ------------------------------------------------------------------------
def test_draw_is_uniform_within_the_spread_of_the_ideal_coefficients():
    nominal = IDEAL.numbers()
    draws = [draw_plant(3, i, 0.5) for i in range(200)]
    for col in COEFFICIENT_COLUMNS:
        v = nominal[col.split("_", 1)[1]]
        ratios = [d[col] / v for d in draws]
        assert all(0.5 <= r < 1.5 for r in ratios), col
        assert min(ratios) < 0.6 and max(ratios) > 1.4, col  # covers the interval
    # shoulder and elbow are drawn independently
    assert all(d["shoulder_F1"] != d["elbow_F1"] for d in draws)


def test_sample_i_is_the_same_plant_whatever_n():
    small, large = _plan(samples=4), _plan(samples=8)
    a = [r.coefficients for r in small.rows()]
    b = [r.coefficients for r in large.rows()]
    assert a == b[:4]
    assert len(set(b)) == 8
    assert draw_plant(7, 2, 0.5) == draw_plant(7, 2, 0.5) != draw_plant(8, 2, 0.5)


def test_several_paths_and_masses_share_each_sample_plant():
    plan = _plan(samples=3, paths="spline,circle", masses="10,20")
    rows = list(plan.rows())
    assert len(rows) == plan.n_rows == 12
    assert len({r.key for r in rows}) == 12
    for i in range(3):
        assert len({r.coefficients for r in rows if r.sample_id == i}) == 1


# -- Spearman ---------------------------------------------------------------------------
def test_spearman_by_hand_with_ties():
    # ranks of y (ties averaged): 1 2 3.5 5 3.5 → ρ = 8 / sqrt(10 · 9.5)
    assert spearman([1, 2, 3, 4, 5], [5, 6, 7, 8, 7]) == pytest.approx(8 / math.sqrt(95), rel=1e-12)
    assert spearman([1, 2, 3], [30, 20, 10]) == pytest.approx(-1.0)
    assert spearman([0.1, 5, 2, 9], [math.exp(v) for v in [0.1, 5, 2, 9]]) == pytest.approx(1.0)
    assert math.isnan(spearman([1, 2, 3], [4, 4, 4]))


# -- validation and the store --------------------------------------------------------------
@pytest.mark.parametrize(
    "kw, match",
    [
        ({"samples": 0}, "--samples"),
        ({"samples": -3}, "--samples"),
        ({"spread": 0.0}, "--spread"),
        ({"spread": 1.0}, "--spread"),
        ({"spread": -0.2}, "--spread"),
        ({"seed": -1}, "--seed"),
        ({"paths": "spline,square"}, "unknown path 'square'"),
        ({"masses": "10,-5"}, "positive"),
        ({"masses": "ten"}, "not a number"),
        ({"engine": "libcosim"}, "harness, reference or batch"),
    ],
)
def test_plan_rejects_bad_parameters(kw, match):
    with pytest.raises(SweepError, match=match):
        _plan(**kw)


def test_store_refuses_another_sweep_naming_the_difference(tmp_path):
    a = _plan(seed=1).identity()
    with SweepStore(tmp_path / STORE_NAME) as store:
        store.claim(a)
        store.claim(a)  # the same sweep resumes
        store.claim(_plan(seed=1, samples=9, paths="line").identity())  # more rows: the same sweep
        with pytest.raises(StoreMismatch, match=r"seed 1, not 2"):
            store.claim(_plan(seed=2).identity())
        with pytest.raises(StoreMismatch, match=r"spreads \[0.5\], not \[0.3\]"):
            store.claim(_plan(seed=1, spread=0.3).identity())
        other = plan_sweep(scenario_from_dict({"experiment": {"stop_time": 3.0}}), 4, 0.5, 1, engine="reference")
        with pytest.raises(StoreMismatch, match=r"experiment.stop_time: absent in the store, 3.0 now"):
            store.claim(other.identity())


def test_store_rows_are_committed_one_by_one_in_wal_mode(tmp_path):
    with SweepStore(tmp_path / STORE_NAME) as store:
        store.claim(_plan().identity())
        spec = next(_plan().rows())
        store.put({"sample_id": 0, "path": "spline", "mass": 10.0, "spread": 0.5, "seed": 7, **spec.coefficient_map(),
                   "status": "failed", "error": "boom", "engine": "reference"})
        # another connection sees the row at once: it was committed
        other = sqlite3.connect(tmp_path / STORE_NAME)
        assert other.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert other.execute("SELECT error FROM samples").fetchall() == [("boom",)]
        other.close()


# -- in-process sweeps (no cluster) ----------------------------------------------------------
def test_in_process_sweep_resumes_and_records_a_failure(tmp_path):
    plan = _plan(samples=5)

    def stop_after_two(done, total, status):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(with_faults(plan, Unstable(3)), tmp_path, workers=0, progress=stop_after_two, plots=False)
    first = _by_key(_rows(tmp_path))
    assert sorted(k[0] for k in first) == [0, 1]
    report = sweep(with_faults(plan, Unstable(3)), tmp_path, workers=0, plots=False)
    assert (report.computed, report.skipped) == (3, 2)
    rows = _by_key(_rows(tmp_path))
    assert sorted(k[0] for k in rows) == [0, 1, 2, 3, 4]
    for k in first:
        assert rows[k]["finished_at"] == first[k]["finished_at"]  # not recomputed
    bad = [r for r in rows.values() if r["status"] == "failed"]
    assert [r["sample_id"] for r in bad] == [3]
    assert "non-finite" in bad[0]["error"]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert (s["count"], s["completed"], s["failed"], s["missing"]) == (5, 4, 1, 0)
    assert s["failures"][0]["sample_id"] == 3 and "non-finite" in s["failures"][0]["error"]
    # a failed row is final: the same command computes nothing
    assert sweep(with_faults(plan, Unstable(3)), tmp_path, workers=0, plots=False).computed == 0
    # unless asked to retry the failures
    assert sweep(plan, tmp_path, workers=0, retry_failed=True, plots=False).computed == 1


def test_summary_and_figures(tmp_path):
    report = sweep(_plan(samples=6), tmp_path, workers=0)
    s = report.summary
    assert s == json.loads((tmp_path / "summary.json").read_text())
    assert s["count"] == 6 and s["fraction_within_bound"] == s["claims"]["within_bound"]["fraction"]
    assert set(s["claims"]) == {"within_bound", "elbow_error_exceeds_shoulder", "pressures_in_band"}
    assert s["worst_samples"][0]["late_error_over_bound"] >= s["worst_samples"][-1]["late_error_over_bound"]
    sens = s["sensitivity"]
    assert sens["n"] == 6
    for joint in ("shoulder", "elbow"):
        assert {d["coefficient"] for d in sens[joint]} == set(COEFFICIENT_COLUMNS)
        rhos = [abs(d["rho"]) for d in sens[joint]]
        assert rhos == sorted(rhos, reverse=True)
    figures = [f for f in s["files"] if f.endswith(".png")]
    for name in figures:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(figures) == 3
    table = (tmp_path / "sensitivity.csv").read_text().splitlines()
    assert table[0] == "coefficient,rho_shoulder,p_shoulder,rho_elbow,p_elbow" and len(table) == 17
    first = table[1].split(",")
    top = max(abs(sens["shoulder"][0]["rho"]), abs(sens["elbow"][0]["rho"]))
    assert max(abs(float(first[1])), abs(float(first[3]))) == pytest.approx(top, rel=1e-5)


# -- on a LocalCluster ----------------------------------------------------------------------
@pytest.mark.integration
def test_same_metrics_whatever_the_workers_and_n(tmp_path, no_stray_workers):
    a = sweep(_plan(samples=4), tmp_path / "w1", workers=1, plots=False)
    b = sweep(_plan(samples=8), tmp_path / "w2", workers=2, plots=False)
    assert (a.workers, b.workers) == (1, 2)
    ra, rb = _by_key(_rows(tmp_path / "w1")), _by_key(_rows(tmp_path / "w2"))
    assert len(ra) == 4 and len(rb) == 8
    assert {r["worker"] for r in rb.values()} and len({r["worker"] for r in rb.values()}) == 2
    for k, row in ra.items():
        for col in COEFFICIENT_COLUMNS + METRICS:
            assert row[col] == rb[k][col], (k, col)
    assert all(r["status"] == "ok" for r in rb.values())


@pytest.mark.integration
def test_interrupted_sweep_resumes_with_exactly_n_rows(tmp_path, no_stray_workers):
    plan = _plan(samples=8)

    def interrupt(done, total, status):  # Ctrl-C in the client after three committed rows
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(plan, tmp_path, workers=2, progress=interrupt, plots=False)
    no_stray_workers()  # the cluster did not outlive the interruption
    first = _by_key(_rows(tmp_path))
    assert len(first) == 3

    report = sweep(plan, tmp_path, workers=2, plots=False)
    assert (report.computed, report.skipped) == (5, 3)
    rows = _rows(tmp_path)
    assert len(rows) == 8 and len({(r["sample_id"], r["path"], r["mass"]) for r in rows}) == 8
    assert sorted(r["sample_id"] for r in rows) == list(range(8))
    now = _by_key(rows)
    for k, r in first.items():
        assert now[k]["finished_at"] == r["finished_at"]
    assert report.summary["count"] == 8


@pytest.mark.integration
def test_failed_sample_is_stored_with_its_message_and_not_retried(tmp_path, no_stray_workers):
    _, report, rows = _faulted_sweep(tmp_path, 4, Unstable(1))
    failed = rows[(1, "spline", 10.0, 0.5)]
    assert failed["status"] == "failed"
    assert "plant state became non-finite" in failed["error"]
    assert failed["late_error_shoulder_rad"] is None
    assert failed["shoulder_F1"] == draw_plant(7, 1, 0.5)["shoulder_F1"]  # the sample's plant; the fault is the test's
    assert [r["status"] for k, r in sorted(rows.items()) if k[0] != 1] == ["ok"] * 3
    assert report.summary["failed"] == 1 and report.summary["fraction_within_bound"] == 0.75


@pytest.mark.integration
def test_a_dying_worker_has_its_sample_retried(tmp_path, no_stray_workers):
    # a sampled path: the restarted worker must get the CSV again (worker plugin), as
    # it gets the FMUs with engine="harness"
    (tmp_path / "p.csv").write_text("t,x,y\n" + "".join(f"{k / 10},{0.5 + 0.004 * k},0.3\n" for k in range(51)))
    sc = scenario_from_dict({"path": {"csv": "p.csv"}}, base_dir=tmp_path)
    plan = plan_sweep(sc, 3, 0.5, 7, engine="reference")
    marker = tmp_path / "killed"
    report = sweep(with_faults(plan, ExitOnce(1, str(marker))), tmp_path / "out", workers=1, plots=False)
    assert marker.exists(), "the fault did not kill the worker"
    rows = _rows(tmp_path / "out")
    assert [(r["path"], r["status"]) for r in rows] == [("csv:p.csv", "ok")] * 3, [r["error"] for r in rows]
    # sample 1 finished on the restarted worker (the killed one never returned it), which
    # therefore had the CSV: a worker without the sweep's files fails its rows as "lost"
    assert report.summary["missing"] == 0


@pytest.mark.integration
def test_a_row_that_keeps_killing_workers_is_lost_then_retried_by_the_next_run(tmp_path, no_stray_workers):
    plan, report, rows = _faulted_sweep(tmp_path, 2, ExitAlways(1))
    assert rows[(1, "spline", 10.0, 0.5)]["status"] == "lost"
    assert "KilledWorker" in rows[(1, "spline", 10.0, 0.5)]["error"]
    assert report.missing >= 1 and report.summary["lost_rows"][-1]["sample_id"] == 1
    again = sweep(plan, tmp_path, workers=2, plots=False)  # the crash is gone: compute what is missing
    assert again.computed == report.missing and again.missing == 0
    assert [r["status"] for r in _rows(tmp_path)] == ["ok", "ok"]


@pytest.mark.integration
def test_sweep_on_an_existing_scheduler(tmp_path, no_stray_workers):
    import logging

    from distributed import Client, LocalCluster

    (tmp_path / "p.csv").write_text("t,x,y\n" + "".join(f"{k / 10},{0.5 + 0.004 * k},0.3\n" for k in range(51)))
    plan = plan_sweep(scenario_from_dict({"path": {"csv": "p.csv"}}, base_dir=tmp_path), 3, 0.5, 7, engine="reference")
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster:
        report = sweep(plan, tmp_path / "out", scheduler=cluster.scheduler_address, plots=False)
        with Client(cluster) as client:  # the shared cluster keeps no trace of the sweep
            assert not [n for n in client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.worker_plugins))
                        if n.startswith("pmarm-sweep-")]
    assert report.workers == 2 and report.summary["completed"] == 3


@pytest.mark.integration
def test_harness_engine_ships_the_fmus_to_the_workers(tmp_path, no_stray_workers):
    report = sweep(_plan(samples=2, engine="harness"), tmp_path / "h", workers=2, plots=False)
    rows = _by_key(_rows(tmp_path / "h"))
    assert [r["status"] for r in rows.values()] == ["ok", "ok"], [r["error"] for r in rows.values()]
    assert all(r["engine"] == "harness" and r["worker"].startswith("tcp://127.0.0.1:") for r in rows.values())
    ref = _by_key(_rows_of(sweep(_plan(samples=2), tmp_path / "r", workers=0, plots=False)))
    for k, r in rows.items():
        for col in ("late_error_shoulder_rad", "late_error_elbow_rad", "pressure_min_kPa", "pressure_max_kPa"):
            assert r[col] == pytest.approx(ref[k][col], rel=1e-6, abs=1e-9), (k, col)
    assert report.summary["sweep"]["engine"] == "harness"


def _rows_of(report) -> list[dict]:
    return _rows(report.out)


@pytest.mark.timeout(600)  # waits up to 60 + 300 s on the children
@pytest.mark.integration
def test_ctrl_c_on_the_command_line_stops_cleanly_and_resumes(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "harness.cli", "sweep", "--samples", "600", "--seed", "5", "--engine", "reference",
           "--workers", "2", "--no-plots", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    family: set[int] = set()
    with running(cmd, REPO, env) as proc:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                family |= {p.pid for p in psutil.Process(proc.pid).children(recursive=True)}
            except psutil.NoSuchProcess:
                break
            if (out / STORE_NAME).exists():
                try:
                    n = sqlite3.connect(out / STORE_NAME).execute("SELECT count(*) FROM samples").fetchone()[0]
                except sqlite3.OperationalError:
                    n = 0
                if n >= 10:
                    break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
        _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err.decode()[-2000:]
    assert b"run the same command to resume" in err
    procs = []
    for pid in family:
        try:
            procs.append(psutil.Process(pid))
        except psutil.NoSuchProcess:
            pass
    _, alive = psutil.wait_procs(procs, timeout=120)  # their exits, observed (a loaded machine allowed)
    alive = [p.pid for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, f"processes outlived the interrupted sweep: {alive}"
    n_before = len(_rows(out))
    assert 10 <= n_before < 600

    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    rows = _rows(out)
    assert len(rows) == 600 and sorted(r["sample_id"] for r in rows) == list(range(600))


# -- the command line -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, match",
    [
        (["--samples", "-4"], "--samples must be a whole number >= 1"),
        (["--spread", "1.5"], "--spread must lie in (0, 1)"),
        (["--spread", "0"], "--spread must lie in (0, 1)"),
        (["--paths", "spline,triangle"], "unknown path 'triangle'"),
        (["--masses", "0"], "positive"),
        (["--workers", "-1"], "--workers"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "either --workers or --scheduler"),
        (["missing.toml"], "cannot read scenario"),
    ],
)
def test_cli_bad_arguments_give_one_line_and_exit_2(tmp_path, args, match):
    result = CliRunner().invoke(cli, ["sweep", *args, "--engine", "reference", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], result.stderr


def test_cli_refuses_to_resume_another_sweep(tmp_path):
    base = ["--samples", "2", "--engine", "reference", "--workers", "0", "--no-plots", "--out", str(tmp_path)]
    assert CliRunner().invoke(cli, ["sweep", *base, "--seed", "1"]).exit_code == 0
    result = CliRunner().invoke(cli, ["sweep", *base, "--seed", "2"])
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"error: {tmp_path / STORE_NAME} was made by another sweep (seed 1, not 2): "
        "use the same parameters to resume, or another --out"
    )


def test_cli_in_process_run(tmp_path):
    result = CliRunner().invoke(
        cli, ["sweep", "--samples", "3", "--engine", "reference", "--workers", "0", "--paths", "line", "--masses", "20",
                "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    assert "3 of 3 rows" in result.stdout
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["sweep"]["paths"] == ["line"] and s["sweep"]["masses_kg"] == [20.0]


# -- one writer per store ------------------------------------------------------------------
@pytest.mark.integration
def test_a_second_sweep_on_a_running_sweeps_folder_is_refused_and_the_first_completes(tmp_path):
    """While a sweep runs (its store holds committed rows, observed), the same sweep and
    another one on its --out are refused with exit 2 and touch nothing; the first ends
    with every row, its own."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "harness.cli", "sweep", "--engine", "reference", "--workers", "0", "--no-plots",
           "--samples", "600", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with running([*cmd, "--seed", "1"], REPO, env) as first:
        deadline = time.monotonic() + 300
        while first.poll() is None and committed_rows(out / STORE_NAME) < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert first.poll() is None, "the first sweep ended before the second started"
        for seed in ("1", "2"):  # the same sweep (it would resume), and another one
            second = subprocess.run([*cmd, "--seed", seed], cwd=REPO, env=env, capture_output=True, timeout=120)
            assert second.returncode == 2, second.stderr.decode()[-2000:]
            lines = second.stderr.decode().strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"error: {out / STORE_NAME} is in use by another sweep (pid "), lines
        assert first.poll() is None, "the first sweep ended before the second was refused"
        _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err.decode()[-2000:]
    rows = _rows(out)
    assert sorted(r["sample_id"] for r in rows) == list(range(600))
    assert {(r["seed"], r["status"], r["worker"]) for r in rows} == {(1, "ok", "in-process")}
    assert json.loads((out / "summary.json").read_text())["count"] == 600
    assert sorted(p.name for p in out.iterdir()) == ["sensitivity.csv", "summary.json", "sweep.sqlite"]  # no lock left


def test_a_held_store_is_refused_before_anything_is_touched(tmp_path):
    from harness.sweep.lock import StoreLock

    report = sweep(_plan(samples=2), tmp_path, plots=False)
    assert report.computed == 2
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with StoreLock(tmp_path / STORE_NAME):  # another sweep's, for as long as it runs
        for plan in (_plan(samples=3), _plan(samples=3, seed=8)):
            with pytest.raises(SweepError, match=r"sweep.sqlite is in use by another sweep \(pid \d+\)"):
                sweep(plan, tmp_path, plots=False)
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before  # the store, its rows and the outputs as they were; no lock file left
    assert len(_rows(tmp_path)) == 2


def test_a_store_is_removed_only_by_the_sweep_that_created_it_and_left_it_empty(tmp_path, monkeypatch):
    """A refused sweep never removes a store it did not make, even one without rows; a
    sweep that made the store and failed before its first row removes it."""
    from harness.sweep import execute

    with SweepStore(tmp_path / "a" / STORE_NAME) as store:  # made by another sweep, no row yet
        store.claim(_plan(seed=1).identity())
    with pytest.raises(SweepError, match="was made by another sweep"):
        sweep(_plan(seed=2), tmp_path / "a", plots=False)
    assert (tmp_path / "a" / STORE_NAME).exists()
    with SweepStore(tmp_path / "a" / STORE_NAME) as store:
        assert store.meta()["seed"] == 1

    def broken(*args):
        raise SweepError("the FMUs cannot be built")

    monkeypatch.setattr(execute, "_payload_files", broken)
    with pytest.raises(SweepError, match="cannot be built"):
        sweep(_plan(), tmp_path / "b", plots=False)
    assert list((tmp_path / "b").iterdir()) == []


# -- the closed loop, once per path ---------------------------------------------------------------
@pytest.mark.parametrize("engine, kw", [("reference", {}), ("batch", {"chunk": 3, "check_every": 4})])
def test_a_sweep_builds_each_paths_closed_loop_once(tmp_path, monkeypatch, engine, kw):
    """From the scenario's validation to the summary: one closed loop per path (the
    scenario's own path's is the one its validation built)."""
    from harness.scenario import Scenario

    built = []
    original = Scenario._build_loop

    def counting(self):
        built.append(self.path.kind or "spline")
        return original(self)

    monkeypatch.setattr(Scenario, "_build_loop", counting)
    plan = plan_sweep(scenario_from_dict({}), 3, 0.5, 7, paths="spline,line", masses="10,20", engine=engine)
    report = sweep(plan, tmp_path, plots=False, **kw)
    assert report.computed == 12 and report.summary["completed"] == 12
    assert sorted(built) == ["line", "spline"]
    assert [c["path"] for c in report.summary["map"]] == ["line"] * 2 + ["spline"] * 2


def test_a_rows_loop_is_the_loop_of_its_own_scenario(tmp_path):
    """Each row's closed loop (its path's, built once, with the row's plant) runs to the
    metrics of the scenario that states the row in full (its path, masses and custom
    coefficients), read from a TOML-shaped dict."""
    from harness.engines import run_scenario
    from harness.results import summarize
    from harness.sweep.store import JOINTS

    sc = scenario_from_dict({"path": {"time_offset": 0.2}, "experiment": {"stop_time": 3.0}})
    plan = plan_sweep(sc, 2, 0.6, 3, paths="circle,line,spline", masses="15", engine="reference")
    assert {p: (type(loop.path).__name__, loop.path.kind) for p, loop in plan.loops.items()} == {
        p: ("OffsetPath", p) for p in ("circle", "line", "spline")}
    stored = _by_key(_rows_of(sweep(plan, tmp_path, plots=False)))
    for spec in plan.rows():
        c = spec.coefficient_map()
        data = {"path": {"kind": spec.path, "time_offset": 0.2}, "experiment": {"stop_time": 3.0},
                "arm": {"m1": spec.mass, "m2": spec.mass},
                **{j: {"set": "custom", **{k.split("_", 1)[1]: v for k, v in c.items() if k.startswith(j)}} for j in JOINTS}}
        own = scenario_from_dict(data)
        m = summarize(run_scenario(own, engine="reference"), own.closed_loop(), {})
        row = stored[spec.key]
        assert [row["late_error_shoulder_rad"], row["late_error_elbow_rad"]] == list(m["max_error_after_transient_rad"])
        assert [row["pressure_min_kPa"], row["pressure_max_kPa"]] == [m["pressure_min_kPa"], m["pressure_max_kPa"]]
