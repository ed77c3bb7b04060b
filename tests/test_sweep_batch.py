"""``pmarm sweep --engine batch`` (harness.sweep.chunks): the batch engine's rows equal
the reference engine's, chunks are committed whole and resumed without duplicates, the
cross-check over the FMUs can fail, the --spreads grid's map is the direct computation.

The batch and reference sweeps of one seed are compared row by row (status, error text,
every metric to 1e-12, the flags exactly); a diverging plant fails alone; SIGINT and
SIGKILL of ``python -m harness.cli sweep`` are sent once the sqlite store holds
committed rows (observed, not timed), and the resumed sweep has exactly N rows.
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

import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.scenario import scenario_from_dict
from harness.errors import SweepError
from harness.sweep import SWEEP_ENGINES
from harness.sweep.analysis import check_failure
from harness.sweep.chunks import CHECK_TOLERANCE_RAD, check_keys, make_chunks
from harness.sweep.plan import draw_plant, plan_sweep
from harness.sweep.store import COEFFICIENT_COLUMNS, FLAG_COLUMNS, METRIC_COLUMNS, STORE_NAME, SweepStore
from sweep_faults import ExitAlways, ExitOnce, Nudge, Unstable, committed_rows, running, sweep, with_faults
from sweep_faults import by_key as _by_key, store_rows as _rows

REPO = Path(__file__).resolve().parents[1]
TOL = 1e-12
Z = 1.959963984540054  # the 97.5 % point of the standard normal


def _plan(samples=6, spread=0.5, seed=7, engine="batch", **kw):
    return plan_sweep(scenario_from_dict({}), samples, spread, seed, engine=engine, **kw)


def _close(a, b) -> bool:
    return abs(a - b) <= TOL * max(1.0, abs(b))


def test_batch_is_a_sweep_engine_and_its_store_is_another_sweeps(tmp_path):
    assert "batch" in SWEEP_ENGINES
    a, b = _plan().identity(), _plan(engine="reference").identity()
    assert a["engine"] == "batch" and b["engine"] == "reference" and a["format"] == "pmarm-sweep/2"
    assert _plan(spreads="0.2,0.4").identity()["spreads"] == [0.2, 0.4]
    sweep(_plan(samples=2), tmp_path, workers=0, plots=False, check_every=0)
    for other, what in ((_plan(samples=2, engine="reference"), "engine 'batch', not 'reference'"),
                        (_plan(samples=2, spreads="0.5,0.6"), "spreads [0.5], not [0.5, 0.6]"),
                        (_plan(samples=2, seed=8), "seed 7, not 8")):
        with pytest.raises(SweepError, match=what.replace("[", r"\[").replace("]", r"\]")):
            sweep(other, tmp_path, workers=0, plots=False, check_every=0)
    assert len(_rows(tmp_path)) == 2


def test_a_store_of_format_1_is_refused(tmp_path):
    db = sqlite3.connect(tmp_path / STORE_NAME)
    with db:
        db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        db.execute("INSERT INTO meta VALUES ('format', '\"pmarm-sweep/1\"')")
    db.close()
    with pytest.raises(SweepError, match=r"format 'pmarm-sweep/1', not 'pmarm-sweep/2'"):
        sweep(_plan(samples=2), tmp_path, workers=0, plots=False, check_every=0)


@pytest.mark.slow
def test_batch_and_reference_stores_of_one_seed_agree_row_by_row(tmp_path):
    """60 random plants of spread 0.9 at 10 and 20 kg (120 rows), sample 4 made to
    diverge in both sweeps; the batch sweep in chunks of 7 rows, cross-checked."""
    kw = dict(samples=60, spread=0.9, seed=21, masses="10,20")
    ref = sweep(with_faults(_plan(engine="reference", **kw), Unstable(4)), tmp_path / "r", workers=0, plots=False)
    bat = sweep(with_faults(_plan(**kw), Unstable(4)), tmp_path / "b", workers=0, plots=False, chunk=7, check_every=40)
    r, b = _by_key(_rows(tmp_path / "r")), _by_key(_rows(tmp_path / "b"))
    assert set(r) == set(b) and len(r) == 120 and ref.computed == bat.computed == 120
    failed = [k for k, row in r.items() if row["status"] == "failed"]
    assert {k[0] for k in failed} >= {4} and len(failed) < 120
    for k, row in r.items():
        got = b[k]
        assert got["engine"] == "batch" and row["engine"] == "reference"
        assert [got[c] for c in COEFFICIENT_COLUMNS] == [row[c] for c in COEFFICIENT_COLUMNS], k
        assert (got["status"], got["error"]) == (row["status"], row["error"]), k
        for c in METRIC_COLUMNS:
            if row["status"] == "ok":
                assert _close(got[c], row[c]), (k, c, got[c], row[c])
            else:
                assert got[c] is None and row[c] is None, (k, c)
        assert [got[c] for c in FLAG_COLUMNS] == [row[c] for c in FLAG_COLUMNS], k
    for k in failed:  # the cause and the time of the failure
        assert "t = " in b[k]["error"], b[k]["error"]
    check = bat.summary["check"]
    checked = [k for k, row in b.items() if row["check_delta_rad"] is not None]
    assert check["rows"] == len(checked) == 3 and check["mismatched"] == 0  # plan rows 0, 40, 80
    assert 0.0 <= check["worst_delta_rad"] <= CHECK_TOLERANCE_RAD
    assert {(k[0], k[2]) for k in checked} == {(0, 10.0), (20, 10.0), (40, 10.0)}


def test_a_diverging_sample_fails_alone_in_its_chunk(tmp_path):
    plan = _plan(samples=8, spread=0.5, seed=3)
    sweep(plan, tmp_path / "clean", workers=0, plots=False, chunk=100, check_every=0)
    sweep(with_faults(plan, Unstable(5)), tmp_path / "bad", workers=0, plots=False, chunk=100, check_every=0)
    clean, bad = _by_key(_rows(tmp_path / "clean")), _by_key(_rows(tmp_path / "bad"))
    assert [bad[k]["status"] for k in sorted(bad)] == ["ok"] * 5 + ["failed"] + ["ok"] * 2
    k5 = next(k for k in bad if k[0] == 5)
    assert "t = " in bad[k5]["error"] and bad[k5]["late_error_shoulder_rad"] is None
    assert bad[k5]["finished_at"] == bad[next(iter(bad))]["finished_at"]  # one chunk, one commit
    for k, row in bad.items():
        if k[0] != 5:  # bit for bit what the sample gives in a chunk without the diverging one
            assert all(row[c] == clean[k][c] for c in (*METRIC_COLUMNS, *FLAG_COLUMNS)), k


def test_each_chunk_is_committed_in_one_transaction(tmp_path):
    seen = []

    def progress(done, total, status):
        seen.append(committed_rows(tmp_path / STORE_NAME))

    report = sweep(_plan(samples=10), tmp_path, workers=0, plots=False, chunk=4, check_every=0, progress=progress)
    assert report.computed == 10
    assert seen == [4] * 4 + [8] * 4 + [10] * 2  # every row of a chunk is visible with its first
    with SweepStore(tmp_path / "other.sqlite") as store:
        rows = [dict(_rows(tmp_path)[0]), {"sample_id": 1, "no_such_column": 1}]
        rows[0].pop("finished_at")
        with pytest.raises(KeyError, match="no_such_column"):
            store.put_many(rows)
        assert store.count() == 0  # neither row: one transaction
        store.put_many(rows[:1])
        assert store.count() == 1


def test_rows_are_chunked_by_path_and_the_checks_are_every_kth_row():
    plan = _plan(samples=5, paths="spline,line", masses="10,20", spreads="0.2,0.4")
    rows = list(plan.rows())
    assert len(rows) == plan.n_rows == 40
    keys = check_keys(plan, rows, 7)
    assert keys == {rows[j].key for j in range(0, 40, 7)}
    assert len(check_keys(plan, rows, 500)) == 3 and check_keys(plan, rows, 0) == set()
    assert check_keys(plan, rows[:2], 500) == {rows[0].key, rows[1].key}
    chunks = make_chunks(rows, 6, keys)
    assert sum(len(c.specs) for c in chunks) == 40 and all(len(c.specs) <= 6 for c in chunks)
    assert sorted(s.key for c in chunks for s in c.specs) == sorted(s.key for s in rows)
    assert sum(len(c.checks) for c in chunks) == len(keys)
    assert sum(len({s.path for s in c.specs}) > 1 for c in chunks) <= 1  # ordered by path first


@pytest.mark.integration
def test_a_mismatching_cross_check_fails_the_sweep_with_exit_1_naming_the_sample(tmp_path):
    """The check run of sample 0 gets a plant off by 1e-6 in one coefficient."""
    args = ["--samples", "6", "--seed", "7", "--engine", "batch", "--workers", "0", "--no-plots", "--out", str(tmp_path)]
    report = sweep(with_faults(_plan(), checks=Nudge(0)), tmp_path, workers=0, plots=False)
    check = report.summary["check"]
    assert check["rows"] == 3 and check["mismatched"] == 1
    assert check["mismatches"][0]["sample_id"] == 0 and check["mismatches"][0]["delta_rad"] > CHECK_TOLERANCE_RAD
    assert check["worst"]["sample_id"] == 0
    assert "sample 0 (spline, 10 kg, spread 0.5" in check_failure(report.summary)
    # the command line over the same store (nothing left to compute) fails with exit 1, naming it
    result = CliRunner().invoke(cli, ["sweep", *args])
    assert result.exit_code == 1, result.output
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("error: cross-check failed") and "sample 0 (spline, 10 kg, spread 0.5" in line, line
    # a clean cross-check passes
    clean = CliRunner().invoke(cli, ["sweep", *args[:-1], str(tmp_path / "clean")])
    assert clean.exit_code == 0, clean.output
    s = json.loads((tmp_path / "clean" / "summary.json").read_text())
    assert s["check"]["rows"] == 3 and s["check"]["mismatched"] == 0
    assert s["check"]["worst_delta_rad"] <= CHECK_TOLERANCE_RAD


def _wilson(k: int, n: int) -> tuple[float, float]:
    p = k / n
    centre = (p + Z * Z / (2 * n)) / (1 + Z * Z / n)
    half = Z * math.sqrt(p * (1 - p) / n + Z * Z / (4 * n * n)) / (1 + Z * Z / n)
    return centre - half, centre + half


@pytest.mark.slow
def test_the_spreads_grid_summary_is_the_direct_computation(tmp_path):
    plan = _plan(samples=40, seed=11, masses="10,20", spreads="0.3,0.9")
    report = sweep(plan, tmp_path, workers=0, chunk=50, check_every=0)
    rows = _rows(tmp_path)
    assert len(rows) == 160
    for r in rows[::17]:  # sample i at spread s is draw_plant(seed, i, s)
        d = draw_plant(11, r["sample_id"], r["spread"])
        assert [r[c] for c in COEFFICIENT_COLUMNS] == [d[c] for c in COEFFICIENT_COLUMNS]
    cells = report.summary["map"]
    assert [(c["path"], c["mass_kg"], c["spread"]) for c in cells] == [
        ("spline", m, s) for m in (10.0, 20.0) for s in (0.3, 0.9)]
    for c in cells:
        sub = [r for r in rows if (r["mass"], r["spread"]) == (c["mass_kg"], c["spread"])]
        ok = [r for r in sub if r["status"] == "ok"]
        assert c["n"] == len(sub) == 40 and c["n_ok"] == len(ok)
        for flag, over in (("within_bound", sub), ("pressures_in_band", sub), ("elbow_error_exceeds_shoulder", ok)):
            k = sum(1 for r in over if r["status"] == "ok" and r[flag])
            f = c[flag]
            assert (f["k"], f["n"]) == (k, len(over)) and f["value"] == pytest.approx(k / len(over))
            lo, hi = _wilson(k, len(over))
            assert f["ci95"][0] == pytest.approx(max(lo, 0.0), abs=1e-12)
            assert f["ci95"][1] == pytest.approx(min(hi, 1.0), abs=1e-12)
            assert f["ci95"][0] <= f["value"] <= f["ci95"][1]
        for joint in ("shoulder", "elbow"):
            late = sorted(r[f"late_error_{joint}_rad"] for r in ok)
            q = c["late_error_quantiles_rad"][joint]
            pos = 0.95 * (len(late) - 1)  # linear interpolation between order statistics
            lo_i = int(pos)
            direct95 = late[lo_i] + (pos - lo_i) * (late[min(lo_i + 1, len(late) - 1)] - late[lo_i])
            assert q["95"] == pytest.approx(direct95, rel=1e-12)
            assert q["50"] <= q["95"] <= q["99"] <= late[-1]
    within = {(c["mass_kg"], c["spread"]): c["within_bound"]["value"] for c in cells}
    assert within[(10.0, 0.3)] > within[(10.0, 0.9)]  # a wider spread keeps the bound less often
    files = report.summary["files"]
    assert {"map_spline.png", "quantiles_spline.png"} <= set(files)
    assert (tmp_path / "map_spline.png").read_bytes()[:4] == b"\x89PNG"
    assert len(report.summary["by_case"]) == 4


@pytest.mark.parametrize(
    "args, match",
    [
        (["--chunk", "0"], "--chunk must be a whole number >= 1, got 0"),
        (["--spreads", "0,2"], "--spreads: each spread must lie in (0, 1)"),
        (["--spreads", "0.2,x"], "--spreads: 'x' is not a number"),
        (["--check-every", "-1"], "--check-every must be a whole number >= 0, got -1"),
        (["--spread", "0.3", "--spreads", "0.2,0.4"], "either --spread or --spreads"),
    ],
)
def test_bad_batch_arguments_give_one_line_and_exit_2(tmp_path, args, match):
    result = CliRunner().invoke(cli, ["sweep", *args, "--engine", "batch", "--workers", "0", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], result.stderr
    assert not (tmp_path / "o" / STORE_NAME).exists()


def _interrupt_and_resume(tmp_path: Path, sig: int, workers: str) -> None:
    """Start a 6,000-row batch sweep (chunks of 100), send ``sig`` to its process group
    once 300 rows are committed, check the store holds whole chunks only, resume."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "harness.cli", "sweep", "--engine", "batch", "--samples", "3000", "--spreads", "0.3,0.7",
           "--seed", "5", "--chunk", "100", "--check-every", "0", "--workers", workers, "--no-plots", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    if sig == signal.SIGKILL:  # a killed process cannot remove its temporary folder: not the session's
        (tmp_path / "tmp").mkdir()
        env["TMPDIR"] = str(tmp_path / "tmp")
    with running(cmd, REPO, env) as proc:
        deadline = time.monotonic() + 240
        while proc.poll() is None and committed_rows(out / STORE_NAME) < 300 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep ended before it was interrupted"
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err.decode()[-2000:]
        assert b"run the same command to resume" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    before = committed_rows(out / STORE_NAME)
    assert 300 <= before < 6000 and before % 100 == 0, before  # whole chunks only
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    db = sqlite3.connect(out / STORE_NAME)
    n, distinct = db.execute(
        "SELECT count(*), count(DISTINCT sample_id || '/' || path || '/' || mass || '/' || spread) FROM samples").fetchone()
    per_spread = dict(db.execute("SELECT spread, count(DISTINCT sample_id) FROM samples GROUP BY spread").fetchall())
    db.close()
    assert n == distinct == 6000 and per_spread == {0.3: 3000, 0.7: 3000}
    assert b"6000 of 6000 rows" in done.stdout


@pytest.mark.integration
def test_resume_after_sigint_on_dask_gives_exactly_n_rows(tmp_path):
    _interrupt_and_resume(tmp_path, signal.SIGINT, "2")


@pytest.mark.integration
def test_resume_after_sigkill_gives_exactly_n_rows(tmp_path):
    _interrupt_and_resume(tmp_path, signal.SIGKILL, "0")


@pytest.mark.integration
def test_batch_chunks_on_an_existing_scheduler_ship_the_path_csv_and_the_fmus(tmp_path):
    """Chunks of 4 rows on a scheduler's 2 workers, a sampled path from a CSV, every
    other row cross-checked over the FMUs (the files travel in the worker plugin):
    the rows are those of the same sweep in process."""
    import logging

    from distributed import LocalCluster

    (tmp_path / "p.csv").write_text("t,x,y\n" + "".join(f"{k / 10},{0.5 + 0.004 * k},0.3\n" for k in range(51)))
    plan = plan_sweep(scenario_from_dict({"path": {"csv": "p.csv"}}, base_dir=tmp_path), 10, 0.6, 7, engine="batch")
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster:
        report = sweep(plan, tmp_path / "d", scheduler=cluster.scheduler_address, plots=False, chunk=4, check_every=2)
    local = sweep(plan, tmp_path / "l", workers=0, plots=False, chunk=4, check_every=2)
    assert report.workers == 2 and report.summary["completed"] == local.summary["completed"] == 10
    assert report.summary["check"]["rows"] == 5 and report.summary["check"]["mismatched"] == 0
    d, lo = _by_key(_rows(tmp_path / "d")), _by_key(_rows(tmp_path / "l"))
    assert set(d) == set(lo) and {k[1] for k in d} == {"csv:p.csv"}
    assert all(r["worker"].startswith("tcp://127.0.0.1:") for r in d.values())
    assert all(r["worker"] == "in-process" for r in lo.values())
    for k, r in d.items():
        assert all(r[c] == lo[k][c] for c in (*METRIC_COLUMNS, *FLAG_COLUMNS, "status")), k
        assert (r["check_delta_rad"] is None) == (lo[k]["check_delta_rad"] is None), k


def test_the_study_report_ranks_the_paper_sets_within_the_drawn_plants(tmp_path):
    """harness.sweep.study over a small grid: Table I's deviations, the headline from the
    map, and each set's rank recomputed from the store's rows."""
    from harness.sweep.study import deviations, write_study
    from pmarm_models.muscle import IDEAL, TABLE_I

    plan = _plan(samples=30, seed=4, masses="10,20", spreads="0.3,0.5")
    sweep(plan, tmp_path / "out", workers=0, chunk=40, check_every=0, plots=True)
    study = write_study(tmp_path / "out", tmp_path / "docs", wall_s=1.5)
    assert json.loads((tmp_path / "docs" / "map.json").read_text()) == json.loads(json.dumps(study))
    # the command line writes the same study (Makefile: make robustness)
    result = CliRunner().invoke(cli, ["study", str(tmp_path / "out"), str(tmp_path / "cli"), "--wall-s", "1.5"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "cli" / "map.json").read_text() == (tmp_path / "docs" / "map.json").read_text()
    assert f"wrote {tmp_path / 'cli' / 'map.json'}" in result.stdout and "set1  spline 10 kg" in result.stdout
    assert (tmp_path / "docs" / "map_spline.png").exists() and study["wall_s"] == 1.5
    d = deviations("set3")
    assert d["elbow_F1"] == pytest.approx(TABLE_I["E3"].F1 / IDEAL.F1 - 1) and d["shoulder_B1d"] == pytest.approx(
        TABLE_I["S3"].B1d / IDEAL.B1d - 1)
    cells = {(c["mass_kg"], c["spread"]): c["within_bound"]["value"] for c in study["map"]}
    for h in study["headline"]:
        keep = [s for s in (0.3, 0.5) if cells[(h["mass_kg"], s)] >= 0.95]
        expect = None if 0.3 not in keep else (0.5 if 0.5 in keep else 0.3)
        assert h["largest_spread_estimate"] == expect, h
    rows = _rows(tmp_path / "out")
    for p in study["paper_sets"]:
        assert p["ranked_at_spread"] == 0.5  # each set's largest deviation is below 0.5
        sev = [max(r["late_error_shoulder_rad"], r["late_error_elbow_rad"]) / 0.2 if r["status"] == "ok" else math.inf
               for r in rows if (r["mass"], r["spread"]) == (p["mass_kg"], 0.5)]
        assert p["of"] == len(sev) == 30
        assert p["rank"] == pytest.approx(sum(v <= p["severity"] for v in sev) / 30)


@pytest.mark.integration
def test_a_chunk_that_kills_its_workers_is_lost_alone_then_computed_by_the_next_run(tmp_path):
    """Chunks of 3 rows on 2 workers; the chunk holding sample 4 kills every worker that
    runs it: its 3 rows are stored as lost, the other chunks' rows as ok, and the next run
    computes exactly the lost rows."""
    plan = _plan(samples=9)
    report = sweep(with_faults(plan, ExitAlways(4)), tmp_path, workers=2, plots=False, chunk=3, check_every=0)
    rows = _by_key(_rows(tmp_path))
    lost = sorted(k[0] for k, r in rows.items() if r["status"] == "lost")
    assert lost == [3, 4, 5] and all("KilledWorker" in rows[k]["error"] for k in rows if k[0] in lost)
    assert all(r["status"] == "ok" for k, r in rows.items() if k[0] not in lost)
    assert report.missing == 3
    again = sweep(plan, tmp_path, workers=2, plots=False, chunk=3, check_every=0)
    assert (again.computed, again.skipped, again.missing) == (3, 6, 0)
    assert [r["status"] for r in _rows(tmp_path)] == ["ok"] * 9


@pytest.mark.integration
def test_a_chunk_whose_worker_died_once_is_retried_whole(tmp_path):
    marker = tmp_path / "killed"
    report = sweep(with_faults(_plan(samples=6), ExitOnce(2, str(marker))), tmp_path / "out", workers=1, plots=False,
                   chunk=3, check_every=0)
    assert marker.exists(), "the fault did not kill the worker"
    assert report.summary["missing"] == 0 and [r["status"] for r in _rows(tmp_path / "out")] == ["ok"] * 6


def test_the_study_of_a_folder_without_a_finished_sweep_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "summary.json").write_text("{}")
    for folder, missing in ((tmp_path / "half", STORE_NAME), (tmp_path, "summary.json")):
        result = CliRunner().invoke(cli, ["study", str(folder), str(tmp_path / "docs")])
        assert result.exit_code == 2, result.output
        assert result.stderr == f"error: {folder}: no {missing} (give the --out folder of a finished pmarm sweep)\n"
    assert not (tmp_path / "docs").exists()
