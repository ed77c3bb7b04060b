"""The batch engine in a sweep: rows in chunks, each chunk one batch simulation
(:func:`harness.batch.run_grid_chunk`) in one Dask task (or one call in process), and
the cross-check of some rows against the harness engine over the FMUs.

Chunks. The rows a store lacks are ordered by (path, spread, sample, mass) and cut
into chunks of ``size`` rows, so a chunk mostly holds one path (one batch per path it
holds). Each row is the plant of its RowSpec (drawn by the plan: draw_plant(seed, i,
spread)), whatever the engine. A sample that fails (divergence, out of reach, a
non-finite command) is masked by the batch loop and its row says ``failed`` with the
reference engine's message and time; the chunk goes on. A chunk that raises as a whole
(an infrastructure error) has its rows stored as ``lost``, computed again by the next run.

Cross-check. The rows chosen by :func:`check_keys` (every K-th row of the plan, and at
least 3 per run) are also run by the harness engine over the three FMUs
(:func:`harness.sweep.worker.simulate_row`) in the same task; the row keeps
``check_delta_rad``, the largest |Δ| of the two late errors (0 when both runs failed,
inf when only one did). The sweep fails when one exceeds :data:`CHECK_TOLERANCE_RAD`.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from .plan import Job, RowSpec, SweepPlan, row_engine, scenario_data

__all__ = [
    "DEFAULT_CHUNK",
    "DEFAULT_CHECK_EVERY",
    "MIN_CHECKS",
    "CHECK_TOLERANCE_RAD",
    "Chunk",
    "check_keys",
    "make_chunks",
    "run_chunk_rows",
    "chunk_on_worker",
    "run_chunk_futures",
]

DEFAULT_CHUNK = 2000  # rows per chunk
DEFAULT_CHECK_EVERY = 500  # every K-th row is cross-checked over the FMUs
MIN_CHECKS = 3  # cross-checked rows per run, at least (or every row, if fewer)
CHECK_TOLERANCE_RAD = 1e-9  # the largest |Δ| of a late error the cross-check accepts
LATE = ("late_error_shoulder_rad", "late_error_elbow_rad")


@dataclass(frozen=True)
class Chunk:
    """``specs``, computed together; ``checks``: the positions in ``specs`` of the rows
    the harness engine runs too."""

    index: int
    specs: tuple[RowSpec, ...]
    checks: tuple[int, ...] = ()


@dataclass(frozen=True)
class _Both:
    """A check run's fault: the rows' fault, then the check's own."""

    first: Callable | None
    second: Callable | None

    def __call__(self, spec: RowSpec) -> RowSpec:
        for f in (self.first, self.second):
            if f is not None:
                spec = f(spec)
        return spec


def check_job(plan: SweepPlan, plugin: str | None, fault, check_fault) -> Job:
    """The Job of the cross-check runs: the harness engine, with both faults."""
    both = _Both(fault, check_fault) if (fault or check_fault) else None
    return Job(plan.base, "harness", plan.csv_label, plugin, both)


def check_keys(plan: SweepPlan, todo: Sequence[RowSpec], every: int) -> set:
    """Keys of the rows of ``todo`` to cross-check: those at a plan position j with
    j % every == 0, and more, evenly spaced over ``todo``, until there are
    min(MIN_CHECKS, len(todo)). None with every == 0."""
    if every == 0 or not todo:
        return set()
    wanted = {s.key for s in todo}
    keys = {s.key for j, s in enumerate(plan.rows()) if j % every == 0 and s.key in wanted}
    need = min(MIN_CHECKS, len(todo))
    if len(keys) < need:
        n = len(todo)
        for q in range(need):
            keys.add(todo[round(q * (n - 1) / max(need - 1, 1))].key)
            if len(keys) >= need:
                break
        for s in todo:  # the evenly spaced ones fell on checked rows: any others
            if len(keys) >= need:
                break
            keys.add(s.key)
    return keys


def make_chunks(todo: Sequence[RowSpec], size: int, checks: set) -> list[Chunk]:
    """``todo`` ordered by (path, spread, sample, mass), cut into chunks of ``size`` rows."""
    ordered = sorted(todo, key=lambda s: (s.path, s.spread, s.sample_id, s.mass))
    chunks = []
    for k, start in enumerate(range(0, len(ordered), size)):
        specs = tuple(ordered[start:start + size])
        chunks.append(Chunk(k, specs, tuple(i for i, s in enumerate(specs) if s.key in checks)))
    return chunks


def _delta(batch: dict, harness: dict) -> float:
    """The largest |Δ| of the late errors (0: both failed; inf: one failed)."""
    if batch["status"] != "ok" or harness["status"] != "ok":
        return 0.0 if batch["status"] == harness["status"] else math.inf
    return max(abs(batch[k] - harness[k]) for k in LATE)


def _bases(job: Job, specs: Sequence[RowSpec], base_dir) -> dict:
    """path label → the Scenario of the chunk's rows on that path (reference semantics)."""
    from ..scenario import scenario_from_dict

    rows_job = dataclasses.replace(job, engine=row_engine(job.engine), fault=None)
    bases = {}
    for spec in specs:
        if spec.path not in bases:
            data = scenario_data(rows_job, spec)
            bases[spec.path] = scenario_from_dict(data, f"sweep chunk ({spec.path})", base_dir or ".")
    return bases


def run_chunk_rows(job: Job, chunk: Chunk, fmu_dir, base_dir, check: Job | None = None) -> list[dict]:
    """The outcome of each row of ``chunk`` (simulate_row's columns), in its order.

    job.fault (a test's hook) perturbs the rows before they run; ``check``: the Job of
    the cross-check runs (None: no cross-check), whose rows get ``check_delta_rad``.
    """
    import numpy as np

    from ..batch import outcome_rows, run_grid_chunk

    specs = [job.fault(s) if job.fault is not None else s for s in chunk.specs]
    try:
        C = np.array([s.coefficients for s in specs], dtype=float)
        M = np.array([s.mass for s in specs], dtype=float)
        out = outcome_rows(run_grid_chunk(_bases(job, specs, base_dir), [s.path for s in specs], C, M))
    except Exception as exc:  # the chunk as a whole broke: not a result, computed again next run
        return [{"status": "lost", "error": f"the chunk failed: {type(exc).__name__}: {exc}"} for _ in specs]
    if check is not None:
        from .worker import simulate_row

        for i in chunk.checks:
            t0 = time.perf_counter()
            other = simulate_row(check, chunk.specs[i], fmu_dir, base_dir)
            out[i]["check_delta_rad"] = _delta(out[i], other)
            out[i]["elapsed_s"] += time.perf_counter() - t0
    return out


def chunk_on_worker(job: Job, check: Job | None, chunk: Chunk) -> list[dict]:
    """The Dask task: one chunk on a worker, with the files its plugin unpacked."""
    from distributed import get_worker

    worker = get_worker()
    base_dir = None
    if job.plugin is not None:
        plugin = worker.plugins.get(job.plugin)
        if plugin is None or getattr(plugin, "dir", None) is None:
            raise RuntimeError(f"worker {worker.address} lacks the sweep's files (plugin {job.plugin})")
        base_dir = plugin.dir
    out = run_chunk_rows(job, chunk, base_dir if check is not None else None, base_dir, check)
    for row in out:
        row["worker"] = worker.address
    return out


def run_chunk_futures(client, job: Job, check: Job | None, chunks: list[Chunk], token: str, window: int,
                      done: Callable[[Sequence[RowSpec], list[dict]], None], retries: int = 1) -> None:
    """Keep ``window`` chunk tasks in flight; ``done(specs, outcomes)`` as each completes
    (a task that broke, e.g. KilledWorker after the retries: its rows are ``lost``)."""
    from .cluster import run_windowed

    def finished(chunk: Chunk, result, lost: str | None) -> None:
        done(chunk.specs, result if lost is None else [{"status": "lost", "error": lost} for _ in chunk.specs])

    run_windowed(client, chunk_on_worker, chunks, (job, check), lambda c: f"pmarm-chunk-{c.index}-{token}",
                 window, retries, finished)
