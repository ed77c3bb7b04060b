"""Robustness sweeps (random plants around the ideal muscle), split by concept:

- :mod:`.plan`: the draws and the grid of rows (validated before anything runs);
- :mod:`.worker`: one row, on a Dask worker or in process;
- :mod:`.execute`: the rows a store lacks, in process or on Dask (LocalCluster or a scheduler);
- :mod:`.chunks`: the batch engine's chunks (harness.batch) and their cross-check over the FMUs;
- :mod:`.store`: the SQLite store that makes sweeps resumable;
- :mod:`.analysis` and :mod:`.plots`: summary.json, sensitivity.csv and the figures.

The command is :mod:`harness.cli.sweep`. Import the submodules you need: this package
imports nothing heavy by itself.
"""
from __future__ import annotations

__all__ = ["SWEEP_ENGINES"]

SWEEP_ENGINES = ("harness", "reference", "batch")  # who runs each row (batch: a chunk of rows at once)
