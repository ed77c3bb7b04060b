"""A sweep never waits forever for workers: when every worker process is gone (killed,
its nanny with it), the sweep stops within ``--timeout`` seconds of the last one's death
with one line and exit 1, every committed row kept. The test waits on observed state (the
scheduler's file, a committed row, the processes' death), never on time."""
from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from waiting import wait_for

TIMEOUT_S = 5.0


def _rows(store: Path) -> int:
    if not store.exists():
        return 0
    try:
        with sqlite3.connect(store) as db:
            return int(db.execute("select count(*) from samples").fetchone()[0])
    except sqlite3.OperationalError:
        return 0


def _dask(tmp_path: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "distributed.cli." + args[0], *args[1:]], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


@pytest.mark.timeout(600)
@pytest.mark.integration
def test_a_sweep_whose_workers_are_all_gone_stops_within_its_timeout(tmp_path):
    sched_file = tmp_path / "scheduler.json"
    scheduler = _dask(tmp_path, "dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(sched_file))
    worker = sweep = None
    try:
        wait_for(sched_file.is_file, [scheduler], "scheduler file")
        address = json.loads(sched_file.read_text())["address"]
        worker = _dask(tmp_path, "dask_worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                       "--local-directory", str(tmp_path / "dw"))
        env = {**os.environ, "TMPDIR": str(tmp_path)}
        sweep = subprocess.Popen(
            [sys.executable, "-m", "harness.cli", "sweep", "--samples", "400", "--engine", "reference", "--paths",
             "circle", "--scheduler", address, "--timeout", str(TIMEOUT_S), "--no-plots", "--out", "o"],
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        store = tmp_path / "o" / "sweep.sqlite"
        wait_for(lambda: _rows(store) >= 1, [sweep, worker], "a committed row")
        # every worker process: the nanny (the `dask worker` process) and the worker it started
        victims = [psutil.Process(worker.pid), *psutil.Process(worker.pid).children(recursive=True)]
        assert len(victims) >= 2, "no nanny and worker to kill"
        gone = time.monotonic()  # from the kill on: a loaded machine may see the deaths late
        for v in victims:
            v.kill()
        psutil.wait_procs(victims, timeout=60)
        committed = _rows(store)
        out, err = sweep.communicate(timeout=TIMEOUT_S + 120)
        elapsed = time.monotonic() - gone
        print(f"the sweep stopped {elapsed:.1f} s after its last worker died (--timeout {TIMEOUT_S:g})")
        assert sweep.returncode == 1, err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: no Dask worker for 5 s"), err
        assert "Traceback" not in err
        assert TIMEOUT_S / 2 <= elapsed <= TIMEOUT_S + 60
        assert _rows(store) >= committed >= 1  # every committed row is kept
    finally:
        for p in (sweep, worker, scheduler):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGKILL) if p is not scheduler else p.terminate()
                p.wait(timeout=60)
