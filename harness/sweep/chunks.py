"""The batch engine in a sweep: rows in chunks, each chunk one batch simulation
(:func:`harness.batch.run_grid_chunk` over the plan's path loops) in one work unit, and
the cross-check of some rows by the sweep engine's checker (the harness engine) over
the FMUs.

Chunks. The rows a store lacks are ordered by (path, spread, sample, mass) and cut
into chunks of ``size`` rows, so a chunk mostly holds one path (one batch per path it
holds). Each row is the plant of its RowSpec (drawn by the plan: draw_plant(seed, i,
spread)), whatever the engine. A sample that fails (divergence, out of reach, a
non-finite command) is masked by the batch loop and its row says ``failed`` with the
reference engine's message and time; the chunk goes on. A chunk that raises as a whole
(an infrastructure error) has its rows stored as ``lost``, computed again by the next run.

Cross-check. The rows chosen by :func:`check_keys` (every K-th row of the plan, and at
least 3 per run) are also run by the harness engine over the three FMUs
(:func:`harness.sweep.worker.simulate_row`) in the same unit; the row keeps
``check_delta_rad``, the largest |Δ| of the two late errors (0 when both runs failed,
inf when only one did). The sweep fails when one exceeds :data:`CHECK_TOLERANCE_RAD`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:  # the command line reads the defaults below without numpy or the scenario
    from .plan import RowSpec, SweepPlan, Task

__all__ = [
    "DEFAULT_CHUNK",
    "DEFAULT_CHECK_EVERY",
    "MIN_CHECKS",
    "CHECK_TOLERANCE_RAD",
    "Chunk",
    "check_keys",
    "make_chunks",
    "run_chunk_rows",
]

DEFAULT_CHUNK = 2000  # rows per chunk
DEFAULT_CHECK_EVERY = 500  # every K-th row is cross-checked over the FMUs
MIN_CHECKS = 3  # cross-checked rows per run, at least (or every row, if fewer)
CHECK_TOLERANCE_RAD = 1e-9  # the largest |Δ| of a late error the cross-check accepts
LATE = ("late_error_shoulder_rad", "late_error_elbow_rad")


@dataclass(frozen=True)
class Chunk:
    """``specs``, computed together; ``checks``: the positions in ``specs`` of the rows
    the checker runs too."""

    index: int
    specs: tuple[RowSpec, ...]
    checks: tuple[int, ...] = ()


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


def run_chunk_rows(task: Task, chunk: Chunk, files: Path | None) -> list[dict]:
    """The outcome of each row of ``chunk`` (simulate_row's columns), in its order; the
    rows at ``chunk.checks`` also run on ``task.checker`` and get ``check_delta_rad``.

    task.faults (tests only) perturb the rows before they run, and the check runs.
    """
    import numpy as np

    from ..batch import run_grid_chunk
    from .store import outcome_rows

    specs = [task.faults.row(s) for s in chunk.specs]
    try:
        C = np.array([s.coefficients for s in specs], dtype=float)
        M = np.array([s.mass for s in specs], dtype=float)
        out = outcome_rows(run_grid_chunk(task.loops, [s.path for s in specs], C, M, task.record_every))
    except Exception as exc:  # the chunk as a whole broke: not a result, computed again next run
        return [{"status": "lost", "error": f"the chunk failed: {type(exc).__name__}: {exc}"} for _ in specs]
    if chunk.checks and task.checker is not None:
        from .worker import simulate_row

        for i in chunk.checks:
            t0 = time.perf_counter()
            other = simulate_row(task, task.faults.check(chunk.specs[i]), files, task.checker)
            out[i]["check_delta_rad"] = _delta(out[i], other)
            out[i]["elapsed_s"] += time.perf_counter() - t0
    return out
