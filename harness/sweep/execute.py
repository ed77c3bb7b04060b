"""Executing a sweep: the rows a store lacks, in process or on Dask, each stored as it ends.

Execution. Each row is a full run (:func:`harness.sweep.worker.simulate_row`: engine
"harness", the three FMUs under our master, or "reference", the in-process closed
loop) in a Dask task, by default on a LocalCluster (W worker processes, one thread
each, bound to 127.0.0.1, no dashboard), or on the workers of an existing scheduler.
The FMUs (and a path CSV) travel to the workers as a worker plugin holding their bytes,
so no shared filesystem is assumed (the workers need the pmarm package). A simulation
that fails is a result: its row is stored with the message and not retried
(``retry_failed`` asks for it). A worker that dies has its tasks rescheduled by Dask
(``distributed.scheduler.allowed-failures``); a task that still cannot finish is stored
as "lost" and is computed again by the next run.

Store and resume: :mod:`harness.sweep.store` (DIR/sweep.sqlite). Each finished row is
committed at once; a run computes only the rows that the store lacks, and refuses a
store made with another seed, spread, engine or scenario. Outputs:
:func:`harness.sweep.analysis.write_outputs`.
"""
from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Callable, Mapping

from ..errors import StoreMismatch, SweepError
from .analysis import analyze, write_outputs
from .plan import PATH_CSV, Job, RowSpec, SweepPlan
from .store import STORE_NAME, SweepStore
from .worker import files_plugin, materialize, run_on_worker, simulate_row, warm_up

__all__ = ["SweepReport", "run_sweep", "default_workers", "CONNECT_TIMEOUT_S"]

TASK_RETRIES = 1  # re-runs of a task that raised (infrastructure, not simulation, errors)
CONNECT_TIMEOUT_S = 10.0

log = logging.getLogger(__name__)


@dataclass
class SweepReport:
    """What one call of :func:`run_sweep` did.

    summary: DIR/summary.json's content. computed: rows computed by this run (stored,
    whatever their status); skipped: rows the store already had; workers: the number
    of worker threads (0: in process); startup_s: cluster start, file upload and
    warm-up [s]; compute_s: from the first submission to the last stored row [s].
    """

    out: Path
    summary: dict
    computed: int = 0
    skipped: int = 0
    workers: int = 0
    startup_s: float = 0.0
    compute_s: float = 0.0

    @property
    def rate(self) -> float:
        """Rows per second of compute time."""
        return self.computed / self.compute_s if self.compute_s > 0 else float("nan")

    @property
    def missing(self) -> int:
        return int(self.summary.get("missing", 0))


def default_workers() -> int:
    """The core count available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# A worker's event loop wakes for the statistical profiler (every 10 ms), its tick (20 ms)
# and monitors; each wake takes the GIL from the simulation. A sweep needs none of them
# often (on this 2-core machine rows ran up to ~20 % slower in a worker with the
# defaults; noisy, but never faster).
_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextmanager
def _dask_client(workers: int, scheduler: str | None):
    """A Client on a fresh LocalCluster (closed on every path), or on ``scheduler``."""
    import distributed  # before dask.config.set: distributed's defaults must be loaded
    import dask

    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        with client:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except TimeoutError:
                raise SweepError(f"the Dask scheduler at {scheduler} has no workers") from None
            yield client
        return
    with dask.config.set(_QUIET_WORKERS), distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        # the scheduler's plain HTTP endpoint (health, metrics; no dashboard): loopback, any port
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        # CRITICAL: a simultaneous shutdown makes workers log heartbeat errors (dask/distributed
        # #7105, #9032); every failure that matters reaches us through the futures
        silence_logs=logging.CRITICAL,
    ) as cluster, distributed.Client(cluster, set_as_default=False) as client:
        yield client


def _payload_files(plan: SweepPlan, fmu_dir: Path | None) -> dict[str, bytes]:
    """The bytes the workers need: the three FMUs (harness engine) and the path CSV."""
    files: dict[str, bytes] = {}
    if plan.csv_bytes is not None:
        files[PATH_CSV] = plan.csv_bytes
    if plan.engine == "harness":
        from ..fmu_cache import ensure_fmus

        for p in ensure_fmus(fmu_dir, path_csv=plan.scenario.path_csv_file).values():
            files[Path(p).name] = Path(p).read_bytes()
    return files


def _store_row(store: SweepStore, plan: SweepPlan, spec: RowSpec, outcome: Mapping) -> None:
    store.put(
        {
            "sample_id": spec.sample_id,
            "path": spec.path,
            "mass": spec.mass,
            "seed": plan.seed,
            **spec.coefficient_map(),
            "engine": plan.engine,
            **outcome,
        }
    )


def run_sweep(
    plan: SweepPlan,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    fmu_dir: Path | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    plots: bool = True,
    on_row: Callable[[RowSpec, dict], None] | None = None,
    fault: Callable[[RowSpec], RowSpec] | None = None,
    retry_failed: bool = False,
) -> SweepReport:
    """Compute the rows of ``plan`` that ``out``/sweep.sqlite lacks; write the summary.

    workers: LocalCluster worker processes (default: the core count; 0: run the rows in
    this process, without Dask). scheduler: address of a running Dask scheduler
    (instead of a LocalCluster). fmu_dir: prebuilt FMUs (default: the build cache).
    progress(done, total, status): called after each stored row (the CLI's bar).
    on_row(spec, outcome): called after each row is committed (tests use it to
    interrupt). fault: a test's hook, applied on the worker (see :class:`Job`).
    retry_failed: compute the rows stored as failed again (e.g. after fixing an FMU).

    Raises SweepError before any work (bad store, no scheduler); KeyboardInterrupt
    propagates after the cluster and the store are closed, every finished row stored.
    """
    out = Path(out)
    if workers is not None and scheduler:
        raise SweepError("give either --workers or --scheduler, not both")
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise SweepError(f"--workers must be a whole number >= 0, got {workers!r}")
    report = SweepReport(out=out, summary={})
    with SweepStore(out / STORE_NAME) as store:
        try:
            store.claim(plan.identity())
        except StoreMismatch as exc:
            raise SweepError(str(exc)) from None
        finished = store.finished_keys(("ok",) if retry_failed else ("ok", "failed"))
        todo = [s for s in plan.rows() if s.key not in finished]
        report.skipped = plan.n_rows - len(todo)
        if todo:
            _execute(plan, todo, store, report, _Options(workers, scheduler, fmu_dir, on_row, progress, fault))
        rows = store.rows(plan.keys())
    report.summary = analyze(rows, plan)
    write_outputs(out, report.summary, rows, plan, plots)
    return report


@dataclass(frozen=True)
class _Options:
    workers: int
    scheduler: str | None
    fmu_dir: Path | None
    on_row: Callable | None
    progress: Callable | None
    fault: Callable | None


def _execute(plan, todo, store, report, opt: _Options) -> None:
    """Compute ``todo``: in process (workers == 0) or on Dask; store each row as it ends."""
    files = _payload_files(plan, opt.fmu_dir)
    t0 = time.perf_counter()

    @contextmanager
    def computing():
        report.startup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            yield
        finally:
            report.compute_s = time.perf_counter() - t1

    def done(spec: RowSpec, outcome: dict) -> None:
        _store_row(store, plan, spec, outcome)
        report.computed += 1
        if opt.progress is not None:
            opt.progress(report.skipped + report.computed, plan.n_rows, outcome["status"])
        if opt.on_row is not None:
            opt.on_row(spec, outcome)

    workers, scheduler = opt.workers, opt.scheduler
    if workers == 0 and not scheduler:
        with tempfile.TemporaryDirectory(prefix="pmarm-sweep-") as tmp:
            base_dir = materialize(files, Path(tmp) / "files") if files else None
            fmu = base_dir if plan.engine == "harness" else None
            job = Job(plan.base, plan.engine, plan.csv_label, None, opt.fault)
            with computing():
                for spec in todo:
                    outcome = simulate_row(job, spec, fmu, base_dir)
                    outcome["worker"] = "in-process"
                    done(spec, outcome)
        return

    token = uuid.uuid4().hex[:8]  # this run's: task keys and plugin never meet another sweep's
    plugin = f"pmarm-sweep-{hashlib.sha256(b''.join(files.values())).hexdigest()[:12]}-{token}" if files else None
    with _dask_client(workers, scheduler) as client:
        registered = False
        try:
            if plugin is not None:
                client.register_plugin(files_plugin(plugin, files), name=plugin)
                registered = True
            client.run(warm_up)
            report.workers = sum(client.nthreads().values())
            job = Job(plan.base, plan.engine, plan.csv_label, plugin, opt.fault)
            with computing():
                _run_futures(client, job, todo, token, 4 * report.workers + 4, done)
        finally:
            if registered and scheduler:  # a shared cluster keeps no trace of this sweep
                try:
                    client.unregister_worker_plugin(plugin)
                except (OSError, RuntimeError, ValueError, TimeoutError) as exc:
                    log.warning("could not unregister the worker plugin %s: %s", plugin, exc)


def _run_futures(client, job: Job, todo: list[RowSpec], token: str, window: int, done) -> None:
    """Keep ``window`` row tasks in flight; store each row as it completes.

    Results come with the completions (gathered in the background, in batches), and
    each batch is replaced by as many new tasks with one call: a few Dask messages per
    row, not a round trip each.
    """
    from concurrent.futures import CancelledError

    from distributed import as_completed

    pending = iter(todo)
    spec_of: dict[str, RowSpec] = {}
    ac = as_completed(loop=client.loop, with_results=True, raise_errors=False)

    def submit(n: int) -> None:
        specs = list(islice(pending, n))
        if not specs:
            return
        keys = [f"pmarm-row-{s.sample_id}-{s.path}-{s.mass:g}-{token}" for s in specs]
        futures = client.map(run_on_worker, [job] * len(specs), specs, key=keys, retries=TASK_RETRIES, pure=False)
        for f, spec in zip(futures, specs):
            spec_of[f.key] = spec
        ac.update(futures)

    submit(window)
    for batch in ac.batches():
        for fut, result in batch:
            spec = spec_of.pop(fut.key)
            if isinstance(result, CancelledError) or fut.status == "cancelled":
                outcome = {"status": "lost", "error": f"the task was cancelled: {result}"}
            elif fut.status == "error":  # the task broke, not the simulation (KilledWorker, ...)
                exc = result[1]
                outcome = {"status": "lost", "error": f"{type(exc).__name__}: {exc}"}
            else:
                outcome = result
            fut.release()
            done(spec, outcome)
        submit(len(batch))
