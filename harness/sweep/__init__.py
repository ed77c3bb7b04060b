"""Robustness sweeps (random plants around the ideal muscle), split by concept:

- :mod:`.plan`: the draws and the grid of rows, each path's closed loop built once
  (validated before anything runs); faults that only tests make;
- :mod:`.units`: the work units (a row, a chunk of rows), each runnable anywhere;
- :mod:`.worker`: one row's run; :mod:`.chunks`: the batch engine's chunks and their
  cross-check over the FMUs;
- :mod:`.executors`: where units run (in this process, or on Dask), behind one
  submit / completed interface;
- :mod:`.execute`: ``run_sweep(plan, executor, options)``, the rows a store lacks;
- :mod:`.store` and :mod:`.lock`: the SQLite store that makes sweeps resumable, and its
  one writer;
- :mod:`.analysis`, :mod:`.maps`, :mod:`.plots`, :mod:`.map_plots`: summary.json, the
  robustness map, sensitivity.csv and the figures; :mod:`.study`: docs/robustness/.

The command is :mod:`harness.cli.sweep`. Import the submodules you need: this package
imports nothing heavy by itself.

A sweep engine says how a sweep computes its rows (:class:`SweepEngine`): which run
engine's closed loop a row is, whether rows go in chunks (the batch engine) or one per
task, and which run engine cross-checks some rows. The row engines are the run engines
that run in process (:func:`harness.engines.capabilities`); the batch engine computes
the oracle's closed loop for a chunk of plants at once.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..engines import CAPABILITIES, ORACLE, capabilities

__all__ = ["SweepEngine", "SWEEP_ENGINES", "sweep_engine", "DEFAULT_SPREAD", "DEFAULT_SAMPLES"]

DEFAULT_SPREAD = 0.5  # each coefficient uniform within ±50 % of its ideal value
DEFAULT_SAMPLES = 100


@dataclass(frozen=True)
class SweepEngine:
    """How a sweep computes rows. computes: the run engine whose closed loop each row is
    (its results are that engine's); chunked: rows go in chunks, one batch simulation
    each (else one row per task, run by ``computes``); checked_by: the run engine that
    also runs some rows, to cross-check them (None: no cross-check)."""

    name: str
    computes: str
    chunked: bool = False
    checked_by: str | None = None

    @property
    def uses_fmus(self) -> bool:
        """Whether its tasks need the built FMUs (its row engine's or its checker's)."""
        runs = [] if self.chunked else [self.computes]
        return any(capabilities(e).uses_fmus for e in runs + ([self.checked_by] if self.checked_by else []))


_ROW_ENGINES = {name: SweepEngine(name, computes=name) for name, (_, caps) in CAPABILITIES.items() if caps.in_process}
_BATCH = SweepEngine("batch", computes=ORACLE, chunked=True,
                     checked_by=next(n for n, (_, c) in CAPABILITIES.items() if c.uses_fmus and c.in_process))
_SWEEP_ENGINES = {**_ROW_ENGINES, _BATCH.name: _BATCH}
SWEEP_ENGINES = tuple(_SWEEP_ENGINES)  # who runs each row (batch: a chunk of rows at once)


def sweep_engine(name: str) -> SweepEngine:
    """The sweep engine ``name`` (KeyError for an unknown one: plans validate names first)."""
    return _SWEEP_ENGINES[name]
