"""Executing a sweep: the rows a store lacks, as work units on an executor, each stored as
it ends.

``run_sweep(plan, executor, options)``: the plan says what to compute (rows, each
path's closed loop, the sweep engine; :mod:`harness.sweep.plan`), the executor where
(in this process or on Dask; :mod:`harness.sweep.executors`), the options how much to
do and what to tell (:class:`SweepOptions`). The rows the store lacks become work
units (:mod:`harness.sweep.units`: one row each, or chunks of rows for the batch
engine, some cross-checked over the FMUs); a window of units stays in flight, and each
unit's rows are committed in one transaction as it completes.

A simulation that fails is a result: its row is stored with the message and not retried
(``retry_failed`` asks for it). A worker that dies has its tasks rescheduled by Dask
(``distributed.scheduler.allowed-failures``); a task that still cannot finish is stored
as "lost" and is computed again by the next run.

Store and resume: :mod:`harness.sweep.store` (DIR/sweep.sqlite), opened by its one
writer (:func:`harness.sweep.store.owned_store`: a second sweep on the same folder is
refused while this one runs). A run computes only the rows that the store lacks, and
refuses a store made with another seed, spread, engine or scenario. Outputs:
:func:`harness.sweep.analysis.write_outputs`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Callable

from ..errors import RunStopped, StoreMismatch, SweepError
from . import sweep_engine
from .analysis import analyze, write_outputs
from .chunks import DEFAULT_CHECK_EVERY, DEFAULT_CHUNK
from .plan import PATH_CSV, RowSpec, SweepPlan
from .store import STORE_NAME, owned_store
from .units import lost_outcomes, units_of

__all__ = ["SweepOptions", "SweepReport", "run_sweep"]


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs, whatever runs it.

    out: the folder (DIR/sweep.sqlite, summary.json, figures); fmu_dir: prebuilt FMUs
    (default: the build cache); progress(done, total, status): called after each stored
    row (the CLI's bar); plots: write the figures; retry_failed: compute the rows stored
    as failed again (e.g. after fixing an FMU). Chunked engines (batch) only: chunk, the
    rows per chunk (one task, one commit); check_every: every K-th row of the plan (and
    at least 3 per run) is also run by the checker over the FMUs (0: none).
    """

    out: Path
    fmu_dir: Path | None = None
    progress: Callable[[int, int, str], None] | None = None
    plots: bool = True
    retry_failed: bool = False
    chunk: int = DEFAULT_CHUNK
    check_every: int = DEFAULT_CHECK_EVERY

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        for name, value, least in (("--chunk", self.chunk, 1), ("--check-every", self.check_every, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise SweepError(f"{name} must be a whole number >= {least}, got {value!r}")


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


def run_sweep(plan: SweepPlan, executor, options: SweepOptions) -> SweepReport:
    """Compute the rows of ``plan`` that ``options.out``/sweep.sqlite lacks on ``executor``;
    write the summary.

    Raises SweepError before any work (a store in use by another sweep, a store of
    another sweep, an unreadable one); a store this call created is removed again when
    no row was stored. KeyboardInterrupt propagates after the executor and the store
    are closed, every finished row stored.
    """
    report = SweepReport(out=options.out, summary={})
    with owned_store(options.out / STORE_NAME) as store:
        try:
            store.claim(plan.identity())
        except StoreMismatch as exc:
            raise SweepError(str(exc)) from None
        finished = store.finished_keys(("ok",) if options.retry_failed else ("ok", "failed"))
        todo = [s for s in plan.rows() if s.key not in finished]
        report.skipped = plan.n_rows - len(todo)
        if todo:
            store.check_writable()
            check_every = options.check_every if sweep_engine(plan.engine).checked_by else 0
            units = units_of(plan, todo, options.chunk, check_every)

            def done(unit, outcomes: list[dict]) -> None:
                store.put_many(_row(plan, spec, o) for spec, o in zip(unit.specs, outcomes))
                for o in outcomes:
                    report.computed += 1
                    if options.progress is not None:
                        options.progress(report.skipped + report.computed, plan.n_rows, o["status"])

            files = _payload_files(plan, options.fmu_dir, any(getattr(u, "checks", ()) for u in units))
            _execute(executor, plan, units, files, report, done)
        rows = store.rows(plan.keys())
    report.summary = analyze(rows, plan)
    try:
        write_outputs(options.out, report.summary, rows, plan, options.plots)
    except OSError as exc:  # a full disk: the rows are committed, the summary is not
        raise RunStopped(f"{options.out}: cannot write the summary ({exc.strerror or exc}); the rows are kept in "
                         f"{options.out / STORE_NAME}") from None
    return report


def _execute(executor, plan: SweepPlan, units: list, files: dict, report: SweepReport, done) -> None:
    """Run ``units`` on ``executor``, a window of them in flight; ``done(unit, outcomes)``
    as each completes (a broken task's rows are ``lost``)."""
    t0 = time.perf_counter()
    with executor.session(plan.task(), files) as session:
        report.workers = session.workers
        report.startup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            w = session.workers
            pending = iter(units)
            session.submit(list(islice(pending, 2 * w + 1 if sweep_engine(plan.engine).chunked else 4 * w + 4)))
            for batch in session.completed():
                for unit, outcomes, lost in batch:
                    done(unit, outcomes if lost is None else lost_outcomes(unit, lost))
                session.submit(list(islice(pending, len(batch))))
        finally:
            report.compute_s = time.perf_counter() - t1


def _payload_files(plan: SweepPlan, fmu_dir: Path | None, checks: bool) -> dict[str, bytes]:
    """The bytes the units need: the three FMUs (a row engine that runs them, or the
    checker of a chunked engine when some rows are checked) and the path CSV."""
    files: dict[str, bytes] = {}
    if plan.csv_bytes is not None:
        files[PATH_CSV] = plan.csv_bytes
    e = sweep_engine(plan.engine)
    if e.uses_fmus and (checks or not e.chunked):
        from ..fmu_cache import ensure_fmus

        for p in ensure_fmus(fmu_dir, path_csv=plan.scenario.path_csv_file).values():
            files[Path(p).name] = Path(p).read_bytes()
    return files


def _row(plan: SweepPlan, spec: RowSpec, outcome: dict) -> dict:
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
