"""Work units of a sweep: what one task computes, wherever it runs.

A unit has ``specs`` (the rows it yields, in order), ``name(token)`` (its task key, unique
within a sweep run) and ``run(task, files) -> [outcome per spec]``, ``files`` the folder
holding the unpacked FMUs and path CSV (None when the sweep needs none). Two kinds:

- :class:`RowUnit`: one row, run by the task's row engine (:func:`harness.sweep.worker.simulate_row`);
- :class:`ChunkUnit`: a chunk of rows in one batch simulation, some of them cross-checked
  (:func:`harness.sweep.chunks.run_chunk_rows`).

:func:`units_of` cuts the rows a store lacks into the units of the plan's sweep engine.
The executors (:mod:`harness.sweep.executors`) run units and know nothing of their kind.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from . import sweep_engine
from .chunks import Chunk, check_keys, make_chunks, run_chunk_rows
from .plan import RowSpec, SweepPlan, Task
from .worker import simulate_row

__all__ = ["RowUnit", "ChunkUnit", "units_of", "lost_outcomes", "run_unit"]


@dataclass(frozen=True)
class RowUnit:
    """One row."""

    spec: RowSpec

    @property
    def specs(self) -> tuple[RowSpec, ...]:
        return (self.spec,)

    def name(self, token: str) -> str:
        s = self.spec
        return f"pmarm-row-{s.sample_id}-{s.path}-{s.mass:g}-{s.spread:g}-{token}"

    def run(self, task: Task, files: Path | None) -> list[dict]:
        return [simulate_row(task, task.faults.row(self.spec), files)]


@dataclass(frozen=True)
class ChunkUnit:
    """A chunk of rows computed together (see :mod:`harness.sweep.chunks`)."""

    chunk: Chunk

    @property
    def specs(self) -> tuple[RowSpec, ...]:
        return self.chunk.specs

    @property
    def checks(self) -> tuple[int, ...]:
        return self.chunk.checks

    def name(self, token: str) -> str:
        return f"pmarm-chunk-{self.chunk.index}-{token}"

    def run(self, task: Task, files: Path | None) -> list[dict]:
        return run_chunk_rows(task, self.chunk, files)


def units_of(plan: SweepPlan, todo: Sequence[RowSpec], chunk: int, check_every: int) -> list:
    """``todo`` as work units: chunks of ``chunk`` rows, every ``check_every``-th row
    cross-checked, for a chunked sweep engine; one unit per row otherwise."""
    if not sweep_engine(plan.engine).chunked:
        return [RowUnit(s) for s in todo]
    return [ChunkUnit(c) for c in make_chunks(todo, chunk, check_keys(plan, todo, check_every))]


def lost_outcomes(unit, why: str) -> list[dict]:
    """The outcomes of a unit whose task broke (not its simulation): every row ``lost``."""
    return [{"status": "lost", "error": why} for _ in unit.specs]


def run_unit(task: Task, unit, files: Path | None, worker: str) -> list[dict]:
    """``unit``'s outcomes, each with the ``worker`` that computed it."""
    return [{**o, "worker": worker} for o in unit.run(task, files)]
