"""Observers of an execution: the recorder that becomes the Result, and progress.

The :class:`Recorder` reads every recorded output with one call per unit (a NumPy view
of the unit's ctypes buffer where it has one) into a preallocated array, at the steps
of its schedule (every ``every``-th step, and the last). A record larger than
:data:`IN_MEMORY_BYTES` is held in an unlinked temporary file (a memory map) instead of
memory, so a long run streams to disk and leaves nothing behind.
"""
from __future__ import annotations

import ctypes
import tempfile
from typing import Callable

import numpy as np

from ..results import Result

__all__ = ["Recorder", "record_schedule", "IN_MEMORY_BYTES"]

IN_MEMORY_BYTES = 256 << 20  # larger records go to a memory-mapped temporary file


def record_schedule(n_steps: int, every: int) -> list[int]:
    """The recorded step numbers: 0, every, 2·every, …, and n_steps."""
    if not (isinstance(every, int) and not isinstance(every, bool) and every >= 1):
        raise ValueError(f"record_every must be a whole number of steps >= 1, got {every!r}")
    rows = list(range(0, n_steps + 1, every))
    if rows[-1] != n_steps:
        rows.append(n_steps)
    return rows


class Recorder:
    """Records ``names`` ("instance.variable", Real outputs) of ``slaves`` on a schedule."""

    def __init__(self, slaves: dict, names: list[str], n_steps: int, every: int = 1):
        self.rows = record_schedule(n_steps, every)
        self._row_of = {k: i for i, k in enumerate(self.rows)}
        by_unit: dict[str, list[str]] = {}
        for name in names:
            inst, var = name.split(".", 1)
            by_unit.setdefault(inst, []).append(var)
        self.names = [f"{inst}.{v}" for inst, vs in by_unit.items() for v in vs]
        self.units = {f"{inst}.{v}": slaves[inst].variables[v].unit for inst, vs in by_unit.items() for v in vs}
        self._by_unit = by_unit
        self._slaves = slaves
        self._ports: list = []
        self.data = _array((len(self.rows), len(self.names)))
        self.done = 0  # rows recorded

    def open(self) -> None:
        """Create the ports (after instantiation)."""
        for inst, vars_ in self._by_unit.items():
            port = self._slaves[inst].port(vars_)
            view = np.ctypeslib.as_array(port.values) if isinstance(port.values, ctypes.Array) else None
            self._ports.append((port, view, len(vars_)))

    def observe(self, k: int) -> None:
        """Record the row of step ``k`` if it is on the schedule."""
        i = self._row_of.get(k)
        if i is None:
            return
        row, j = self.data[i], 0
        for port, view, n in self._ports:
            v = port.read()
            row[j : j + n] = view if view is not None else v
            j += n
        self.done = i + 1

    def result(self, t0: float, h: float, engine: str, error: str | None) -> Result:
        """The rows recorded so far as a Result (time first)."""
        d = self.done
        times = t0 + np.asarray(self.rows[:d], dtype=float) * h
        mapped = isinstance(self.data, np.memmap)  # views of the file, not copies in memory
        columns = {name: self.data[:d, i] if mapped else self.data[:d, i].copy() for i, name in enumerate(self.names)}
        return Result(time=times, columns=columns, units=dict(self.units), engine=engine, error=error)


def _array(shape: tuple[int, int]) -> np.ndarray:
    """NaN-filled float64 array, in memory or (above IN_MEMORY_BYTES) in an unlinked temporary file."""
    if shape[0] * shape[1] * 8 <= IN_MEMORY_BYTES:
        return np.full(shape, np.nan)
    data = np.memmap(tempfile.TemporaryFile(prefix="pmarm-record-"), dtype=np.float64, mode="w+", shape=shape)
    data[:] = np.nan
    return data


def progress_observer(progress: Callable[[int, int], None] | None, n: int) -> Callable[[int], None] | None:
    """``progress(k, n)`` after step k, or None."""
    if progress is None:
        return None
    return lambda k: progress(k, n)
