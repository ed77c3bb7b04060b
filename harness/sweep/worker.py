"""One row of a sweep, on a Dask worker or in process: its scenario, its run, its outcome.

A simulation that fails (non-finite plant state, a path point out of reach, an FMU
error) is a result: the row's outcome says ``failed`` with the message. The files a row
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

from ..scenario import scenario_from_dict
from .plan import Job, RowSpec, scenario_data
from .store import FLAG_COLUMNS

__all__ = ["simulate_row", "run_on_worker", "files_plugin", "materialize", "warm_up"]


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


def simulate_row(job: Job, spec: RowSpec, fmu_dir: Path | None, base_dir: Path | None) -> dict:
    """Run one row; the outcome columns (status, metrics or error, elapsed_s)."""
    from ..interrupts import Interrupted
    from ..run import execute

    if job.fault is not None:
        spec = job.fault(spec)
    t0 = time.perf_counter()
    out: dict = {"status": "ok", "error": None}
    try:
        sc = scenario_from_dict(scenario_data(job, spec), f"sample {spec.sample_id}", base_dir or ".")
        outcome = execute(sc, job.engine, fmu_dir=fmu_dir)
        if outcome.stop == "interrupted":
            raise Interrupted(outcome.error)
        if outcome.stop == "stopped":
            out = {"status": "failed", "error": outcome.error}
        else:
            m = outcome.summary()  # the metrics of every step, whatever the row records
            late, peak = m["max_error_after_transient_rad"], m["max_error_rad"]
            out.update(
                late_error_shoulder_rad=float(late[0]),
                late_error_elbow_rad=float(late[1]),
                max_error_shoulder_rad=float(peak[0]),
                max_error_elbow_rad=float(peak[1]),
                pressure_min_kPa=float(m["pressure_min_kPa"]),
                pressure_max_kPa=float(m["pressure_max_kPa"]),
                **{k: int(bool(m[k])) for k in FLAG_COLUMNS},
            )
    except Exception as exc:  # a sample's failure, of whatever kind, is data: record it
        out = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def run_on_worker(job: Job, spec: RowSpec) -> dict:
    """The Dask task: one row on a worker, with the files its plugin unpacked."""
    from distributed import get_worker

    worker = get_worker()
    fmu_dir = base_dir = None
    if job.plugin is not None:
        plugin = worker.plugins.get(job.plugin)
        if plugin is None or getattr(plugin, "dir", None) is None:
            raise RuntimeError(f"worker {worker.address} lacks the sweep's files (plugin {job.plugin})")
        base_dir = plugin.dir
        fmu_dir = plugin.dir if job.engine == "harness" else None
    out = simulate_row(job, spec, fmu_dir, base_dir)
    out["worker"] = worker.address
    return out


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


def warm_up() -> None:
    """Import the harness on a worker before the clock starts (startup, not compute)."""
    import harness.engines.harness  # noqa: F401
    import harness.engines.reference  # noqa: F401
    import harness.scenario  # noqa: F401
    import harness.cosim.fmi  # noqa: F401  (fmpy)
