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

The batch engine (``engine="batch"``, :mod:`harness.sweep.chunks`) computes the rows in
chunks, one task each, and commits each chunk's rows in one transaction; some rows are
cross-checked by the harness engine over the FMUs in the same task.

Store and resume: :mod:`harness.sweep.store` (DIR/sweep.sqlite). Each finished row (or
batch chunk) is committed at once; a run computes only the rows that the store lacks, and refuses a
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
from pathlib import Path
from typing import Callable, Mapping

from ..errors import StoreMismatch, SweepError
from .analysis import analyze, write_outputs
from .chunks import DEFAULT_CHECK_EVERY, DEFAULT_CHUNK, check_job, check_keys, make_chunks, run_chunk_futures, run_chunk_rows
from .plan import PATH_CSV, Job, RowSpec, SweepPlan
from .cluster import CONNECT_TIMEOUT_S, dask_client, probe_scheduler, run_windowed
from .store import STORE_NAME, SweepStore, remove_store
from .worker import files_plugin, materialize, run_on_worker, simulate_row, warm_up

__all__ = ["SweepReport", "run_sweep", "default_workers", "cap_workers", "CONNECT_TIMEOUT_S"]

TASK_RETRIES = 1  # re-runs of a task that raised (infrastructure, not simulation, errors)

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


MAX_WORKERS_PER_CORE = 4


def cap_workers(workers: int | None) -> tuple[int | None, str | None]:
    """(workers, a note when capped): more than 4 local workers per core only thrash."""
    limit = MAX_WORKERS_PER_CORE * default_workers()
    if isinstance(workers, int) and not isinstance(workers, bool) and workers > limit:
        return limit, f"--workers {workers} is more than {MAX_WORKERS_PER_CORE} per core: using {limit}"
    return workers, None


def _payload_files(plan: SweepPlan, fmu_dir: Path | None, check: bool) -> dict[str, bytes]:
    """The bytes the workers need: the three FMUs (harness engine, or the batch engine's
    cross-check) and the path CSV."""
    files: dict[str, bytes] = {}
    if plan.csv_bytes is not None:
        files[PATH_CSV] = plan.csv_bytes
    if plan.engine == "harness" or check:
        from ..fmu_cache import ensure_fmus

        for p in ensure_fmus(fmu_dir, path_csv=plan.scenario.path_csv_file).values():
            files[Path(p).name] = Path(p).read_bytes()
    return files


def _row(plan: SweepPlan, spec: RowSpec, outcome: Mapping) -> dict:
    """The store's row of ``spec`` with its outcome."""
    return {
        "sample_id": spec.sample_id,
        "path": spec.path,
        "mass": spec.mass,
        "spread": spec.spread,
        "seed": plan.seed,
        **spec.coefficient_map(),
        "engine": plan.engine,
        **outcome,
    }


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
    timeout: float = CONNECT_TIMEOUT_S,
    chunk: int = DEFAULT_CHUNK,
    check_every: int = DEFAULT_CHECK_EVERY,
    check_fault: Callable[[RowSpec], RowSpec] | None = None,
) -> SweepReport:
    """Compute the rows of ``plan`` that ``out``/sweep.sqlite lacks; write the summary.

    workers: LocalCluster worker processes (default: the core count; 0: run the rows in
    this process, without Dask). scheduler: address of a running Dask scheduler
    (instead of a LocalCluster). fmu_dir: prebuilt FMUs (default: the build cache).
    progress(done, total, status): called after each stored row (the CLI's bar).
    on_row(spec, outcome): called after each row is committed (tests use it to
    interrupt). fault: a test's hook, applied on the worker (see :class:`Job`).
    retry_failed: compute the rows stored as failed again (e.g. after fixing an FMU).
    timeout: seconds to wait for a scheduler's answer and for its first worker.
    Batch engine only: chunk: rows per chunk (one task); check_every: every K-th row
    of the plan (and at least 3 per run) is also run by the harness engine over the
    FMUs (0: none); check_fault: a test's hook applied to those runs only.

    Raises SweepError before any work (bad store, no scheduler, a silent one); a store
    this call created is removed again when no row was stored. KeyboardInterrupt
    propagates after the cluster and the store are closed, every finished row stored.
    """
    out = Path(out)
    if workers is not None and scheduler:
        raise SweepError("give either --workers or --scheduler, not both")
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise SweepError(f"--workers must be a whole number >= 0, got {workers!r}")
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise SweepError(f"--timeout must be a positive number of seconds, got {timeout!r}")
    for name, value, least in (("--chunk", chunk, 1), ("--check-every", check_every, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise SweepError(f"{name} must be a whole number >= {least}, got {value!r}")
    if scheduler:
        probe_scheduler(scheduler, timeout)  # before any file: a silent or absent scheduler writes nothing
    report = SweepReport(out=out, summary={})
    store_path = out / STORE_NAME
    created = not store_path.exists()
    try:
        with SweepStore(store_path) as store:
            try:
                store.claim(plan.identity())
            except StoreMismatch as exc:
                raise SweepError(str(exc)) from None
            finished = store.finished_keys(("ok",) if retry_failed else ("ok", "failed"))
            todo = [s for s in plan.rows() if s.key not in finished]
            report.skipped = plan.n_rows - len(todo)
            if todo:
                check = check_every if plan.engine == "batch" else 0
                opt = _Options(workers, scheduler, fmu_dir, on_row, progress, fault, timeout, chunk, check, check_fault)
                _execute(plan, todo, store, report, opt)
            rows = store.rows(plan.keys())
    except BaseException:
        if created and report.computed == 0:
            remove_store(store_path)
        raise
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
    timeout: float
    chunk: int = DEFAULT_CHUNK
    check_every: int = 0
    check_fault: Callable | None = None


def _execute(plan, todo, store, report, opt: _Options) -> None:
    """Compute ``todo``: in process (workers == 0) or on Dask; store each row (each batch
    chunk) as it ends."""
    batch = plan.engine == "batch"
    chunks = make_chunks(todo, opt.chunk, check_keys(plan, todo, opt.check_every)) if batch else []
    files = _payload_files(plan, opt.fmu_dir, batch and any(c.checks for c in chunks))
    t0 = time.perf_counter()

    @contextmanager
    def computing():
        report.startup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            yield
        finally:
            report.compute_s = time.perf_counter() - t1

    def done_many(specs, outcomes) -> None:
        store.put_many(_row(plan, spec, outcome) for spec, outcome in zip(specs, outcomes))
        for spec, outcome in zip(specs, outcomes):
            report.computed += 1
            if opt.progress is not None:
                opt.progress(report.skipped + report.computed, plan.n_rows, outcome["status"])
            if opt.on_row is not None:
                opt.on_row(spec, outcome)

    def done(spec: RowSpec, outcome: dict) -> None:
        done_many([spec], [outcome])

    workers, scheduler = opt.workers, opt.scheduler
    if workers == 0 and not scheduler:
        with tempfile.TemporaryDirectory(prefix="pmarm-sweep-") as tmp:
            base_dir = materialize(files, Path(tmp) / "files") if files else None
            fmu = base_dir if plan.engine == "harness" or batch else None
            job = Job(plan.base, plan.engine, plan.csv_label, None, opt.fault)
            check = check_job(plan, None, opt.fault, opt.check_fault)
            with computing():
                for c in chunks:
                    outcomes = run_chunk_rows(job, c, fmu, base_dir, check if c.checks else None)
                    done_many(c.specs, [{**o, "worker": "in-process"} for o in outcomes])
                for spec in todo if not batch else ():
                    outcome = simulate_row(job, spec, fmu, base_dir)
                    outcome["worker"] = "in-process"
                    done(spec, outcome)
        return

    token = uuid.uuid4().hex[:8]  # this run's: task keys and plugin never meet another sweep's
    plugin = f"pmarm-sweep-{hashlib.sha256(b''.join(files.values())).hexdigest()[:12]}-{token}" if files else None
    with dask_client(workers, scheduler, opt.timeout) as client:
        registered = False
        try:
            if plugin is not None:
                client.register_plugin(files_plugin(plugin, files), name=plugin)
                registered = True
            client.run(warm_up)
            report.workers = sum(client.nthreads().values())
            job = Job(plan.base, plan.engine, plan.csv_label, plugin, opt.fault)
            with computing():
                if batch:
                    check = check_job(plan, plugin, opt.fault, opt.check_fault) if opt.check_every else None
                    run_chunk_futures(client, job, check, chunks, token, 2 * report.workers + 1, done_many, TASK_RETRIES)
                else:
                    _run_futures(client, job, todo, token, 4 * report.workers + 4, done)
        finally:
            if registered and scheduler:  # a shared cluster keeps no trace of this sweep
                try:
                    client.unregister_worker_plugin(plugin)
                except (OSError, RuntimeError, ValueError, TimeoutError) as exc:
                    log.warning("could not unregister the worker plugin %s: %s", plugin, exc)


def _run_futures(client, job: Job, todo: list[RowSpec], token: str, window: int, done) -> None:
    """Keep ``window`` row tasks in flight; store each row as it completes (a task that
    broke, not its simulation, is a ``lost`` row)."""
    def finished(spec: RowSpec, outcome, lost: str | None) -> None:
        done(spec, outcome if lost is None else {"status": "lost", "error": lost})

    run_windowed(client, run_on_worker, todo, (job,), lambda s: f"pmarm-row-{s.sample_id}-{s.path}-{s.mass:g}-{s.spread:g}-{token}",
                 window, TASK_RETRIES, finished)
