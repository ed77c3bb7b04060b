"""Ctrl-C: every command exits 130, partial results are kept and marked interrupted, and an
interrupt is never stored as a sample's failure (it is taken between steps, never inside a
unit). The tests wait on observed state (a loaded unit in the log, a committed row), not on time."""
from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from waiting import wait_for

REPO = Path(__file__).resolve().parents[1]
LONG = '[path]\nkind = "circle"\n[experiment]\nstop_time = 400.0\n'  # ~10 s of stepping


def _start(args, tmp_path) -> subprocess.Popen:
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir(exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "harness.cli", *args], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.integration
def test_ctrl_c_stops_a_run_with_130_and_keeps_marked_partial_results(tmp_path):
    (tmp_path / "long.toml").write_text(LONG)
    log = tmp_path / "run.log"
    proc = _start(["run", "long.toml", "--no-plots", "--out", "out", "--log-level", "debug", "--log-file", str(log)],
                  tmp_path)
    # a unit is loaded (unpacked: into TMPDIR, or kept in the build cache): from here on the
    # interrupt is deferred to a step boundary
    wait_for(lambda: log.is_file() and "start values" in log.read_text(), proc, "a loaded unit")
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("interrupted: interrupted at t = ")
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["interrupted"] is True and s["completed"] is False
    assert "interrupted" in s["error"] and "plant" not in s["error"]  # no unit failure
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert len(rows) - 1 == s["steps_recorded"] >= 1
    assert not list((tmp_path / "tmp").glob("pmarm-*")), "unpack folders left behind"


def _rows(store: Path) -> list[tuple]:
    if not store.exists():
        return []
    with sqlite3.connect(store) as db:
        try:
            return db.execute("select sample_id, status, error from samples").fetchall()
        except sqlite3.OperationalError:
            return []


@pytest.mark.timeout(600)  # waits up to 300 + 120 s on the child
@pytest.mark.integration
def test_ctrl_c_in_an_in_process_sweep_stores_no_false_row(tmp_path):
    args = ["sweep", "--samples", "40", "--spread", "0.1", "--engine", "harness", "--workers", "0",
            "--paths", "circle", "--no-plots", "--out", "o"]
    proc = _start(args, tmp_path)
    store = tmp_path / "o" / "sweep.sqlite"
    wait_for(lambda: len(_rows(store)) >= 2, proc, "two committed rows", timeout=300)
    proc.send_signal(signal.SIGINT)  # most likely inside the next row's FMU calls
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    rows = _rows(store)
    assert 2 <= len(rows) < 40
    assert [r for r in rows if r[1] != "ok"] == []  # nothing stored as failed
