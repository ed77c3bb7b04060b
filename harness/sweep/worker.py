"""One row of a sweep, on a Dask worker or in process: its scenario, its run, its outcome.

A simulation that fails (non-finite plant state, a path point out of reach, an FMU
error) is a result: the row's outcome says ``failed`` with the message. The row's closed
loop is its path's (built once by the plan) with the row's plant. The files a row
needs (the FMUs, a path CSV) reach each worker through a worker plugin holding their
bytes (:func:`files_plugin`), unpacked into the worker's local directory.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Mapping

from .plan import PATH_CSV, RowSpec, Task, row_loop
from .store import metric_columns

__all__ = ["simulate_row", "plugin_dir", "files_plugin", "materialize", "warm_up"]


def materialize(files: Mapping[str, bytes], dest: Path) -> Path:
    """Write ``files`` into ``dest`` (atomically: a complete folder or none)."""
    dest = Path(dest)
    if dest.is_dir():
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".unpack-", dir=dest.parent))
    try:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        os.replace(tmp, dest)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not dest.is_dir():
            raise
    return dest


def simulate_row(task: Task, spec: RowSpec, files: Path | None, engine: str | None = None) -> dict:
    """Run one row on ``engine`` (default: the task's) with the unpacked ``files`` (the
    FMUs, the path CSV); the outcome columns (status, metrics or error, elapsed_s).
    Raises Interrupted when Ctrl-C stopped the run: its row is no result."""
    from ..engines import RunRequest, capabilities, run_engine
    from ..interrupts import Interrupted
    from ..results import summarize

    t0 = time.perf_counter()
    engine = engine or task.engine
    out: dict = {"status": "ok", "error": None}
    try:
        loop = row_loop(task.loops[spec.path], spec)
        csv = Path(files) / PATH_CSV if files is not None and spec.path == task.csv_label else None
        fmu_dir = files if capabilities(engine).uses_fmus else None
        request = RunRequest(loop=loop, path_csv=csv, fmu_dir=fmu_dir, record_every=task.record_every)
        result, metrics = run_engine(engine, request)
        if result.interrupted:
            raise Interrupted(result.error)
        if result.error is not None:
            out = {"status": "failed", "error": result.error}
        else:
            m = summarize(result, loop, {}, metrics)  # the metrics of every step, whatever the row records
            out.update(metric_columns(m["max_error_after_transient_rad"], m["max_error_rad"], m["pressure_min_kPa"],
                                      m["pressure_max_kPa"], m))
    except Exception as exc:  # a sample's failure, of whatever kind, is data: record it
        out = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def plugin_dir(plugin: str | None) -> Path | None:
    """On a Dask worker: the folder where the sweep's worker plugin ``plugin`` unpacked
    its files (None without a plugin)."""
    if plugin is None:
        return None
    from distributed import get_worker

    worker = get_worker()
    found = worker.plugins.get(plugin)
    if found is None or getattr(found, "dir", None) is None:
        raise RuntimeError(f"worker {worker.address} lacks the sweep's files (plugin {plugin})")
    return found.dir


def files_plugin(name: str, files: dict[str, bytes]):
    from distributed.diagnostics.plugin import WorkerPlugin

    class SweepFiles(WorkerPlugin):
        """Unpacks the sweep's FMUs (and path CSV) into each worker's local directory."""

        def __init__(self):
            self.name, self.files, self.dir = name, files, None

        def setup(self, worker) -> None:
            self.dir = materialize(self.files, Path(worker.local_directory) / self.name)

        def teardown(self, worker) -> None:
            if self.dir is not None:
                shutil.rmtree(self.dir, ignore_errors=True)

    return SweepFiles()


def quiet_interrupts_plugin():
    """A worker plugin that makes a local worker ignore SIGINT (main thread, at setup, on every
    worker and every restart): a Ctrl-C at the terminal reaches the whole process group, and
    the sweep's own process closes the cluster."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class QuietInterrupts(WorkerPlugin):
        name = "pmarm-quiet-interrupts"

        def setup(self, worker) -> None:
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return QuietInterrupts()


def warm_up() -> None:
    """Import the harness on a worker before the clock starts (startup, not compute)."""
    import harness.engines.harness  # noqa: F401
    import harness.engines.reference  # noqa: F401
    import harness.scenario  # noqa: F401
    import harness.cosim.fmi  # noqa: F401  (fmpy)
