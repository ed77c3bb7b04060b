"""The observer of an execution: the recorder that becomes the Result.

The :class:`Recorder` takes every recorded variable from one port per unit and type (a
NumPy view of the unit's ctypes buffer where it has one; the ports of the execution's
:class:`harness.cosim.exchange.Exchange`, which also serve the connections, or its own)
into a preallocated float array, at the steps of its schedule (every ``every``-th step, and
the last); ``on_step`` sees the values of every step, recorded or not (the metrics). A record
larger than :data:`IN_MEMORY_BYTES` is held in an unlinked temporary file (a memory map)
instead of memory, so a long run streams to disk and leaves nothing behind.
"""
from __future__ import annotations

import ctypes
import tempfile

import numpy as np

from ..results import Result, record_schedule

__all__ = ["RECORDABLE_TYPES", "Recorder", "record_schedule", "IN_MEMORY_BYTES"]

# the FMI types recorded as numbers (a result column is a float array: an Int64 or UInt64
# beyond 2**53 is rounded); String variables are not recorded
RECORDABLE_TYPES = ("Real", "Integer", "Boolean", "Enumeration",
                    "Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
IN_MEMORY_BYTES = 256 << 20  # larger records go to a memory-mapped temporary file


class Recorder:
    """Records ``names`` ("instance.variable": numbers of :data:`RECORDABLE_TYPES`) of
    ``slaves`` on a schedule, as floats (a Boolean as 0.0 / 1.0).

    One port per unit and type (a port holds one FMI type), so a unit's Booleans are
    read with one fmi2GetBoolean; the columns keep the order of ``names``.
    """

    def __init__(self, slaves: dict, names: list[str], n_steps: int, every: int = 1, on_step=None):
        self.rows = record_schedule(n_steps, every)
        self._on_step = on_step  # on_step(k, values in the order of names), at every step
        self._row_of = {k: i for i, k in enumerate(self.rows)}
        self.names = list(dict.fromkeys(names))
        groups: dict[tuple[str, str], list[tuple[int, str]]] = {}
        self.units = {}
        for j, name in enumerate(self.names):
            inst, var = name.split(".", 1)
            info = slaves[inst].variables[var]
            if info.type not in RECORDABLE_TYPES:
                raise ValueError(f"{name}: cannot record a {info.type} variable (only {', '.join(RECORDABLE_TYPES)})")
            groups.setdefault((inst, info.type), []).append((j, var))
            self.units[name] = info.unit
        self._groups = groups
        self._slaves = slaves
        self._ports: list = []
        self.data = _array((len(self.rows), len(self.names)))
        self._between = np.full(len(self.names), np.nan)  # the values of a step between two rows
        self.done = 0  # rows recorded

    def groups(self) -> dict[tuple[str, str], list[str]]:
        """(instance, type) → the recorded variables of that unit and type, in column order."""
        return {k: [var for _, var in members] for k, members in self._groups.items()}

    def open(self, ports: dict | None = None) -> None:
        """Take the values from ``ports`` ((instance, type) → (port, m): the group's values are
        the first m of the port's, read by whoever owns it before each row, see
        :class:`harness.cosim.exchange.Exchange`); else create own ports (after
        instantiation) and read them at each row."""
        own = []
        for key, members in self._groups.items():
            if ports is None:
                port, m = self._slaves[key[0]].port([var for _, var in members]), len(members)
                own.append(port.read)
            else:
                port, m = ports[key]
            view = np.ctypeslib.as_array(port.values)[:m] if isinstance(port.values, ctypes.Array) else None
            cols = [j for j, _ in members]
            where = slice(cols[0], cols[-1] + 1) if cols == list(range(cols[0], cols[-1] + 1)) else np.array(cols)
            self._ports.append((port, view, where, m))
        if ports is None:
            def refresh() -> None:
                for read in own:
                    read()
            self.refresh = refresh

    def refresh(self) -> None:
        """Make the ports current before a row (set by the owner of the ports, see open)."""

    def observe(self, k: int) -> None:
        """Record the row of step ``k`` if it is on the schedule (and pass it to ``on_step``)."""
        i = self._row_of.get(k)
        if i is None and self._on_step is None:
            return
        self.refresh()
        row = self.data[i] if i is not None else self._between
        for port, view, where, m in self._ports:
            row[where] = view if view is not None else port.values[:m]
        if i is not None:
            self.done = i + 1
        if self._on_step is not None:
            self._on_step(k, row)

    def result(self, t0: float, h: float, engine: str, error: str | None, interrupted: bool = False) -> Result:
        """The rows recorded so far as a Result (time first)."""
        d = self.done
        times = t0 + np.asarray(self.rows[:d], dtype=float) * h
        mapped = isinstance(self.data, np.memmap)  # views of the file, not copies in memory
        columns = {name: self.data[:d, i] if mapped else self.data[:d, i].copy() for i, name in enumerate(self.names)}
        return Result(time=times, columns=columns, units=dict(self.units), engine=engine, error=error,
                      interrupted=interrupted)


def _array(shape: tuple[int, int]) -> np.ndarray:
    """NaN-filled float64 array, in memory or (above IN_MEMORY_BYTES) in an unlinked temporary file."""
    if shape[0] * shape[1] * 8 <= IN_MEMORY_BYTES:
        return np.full(shape, np.nan)
    data = np.memmap(tempfile.TemporaryFile(prefix="pmarm-record-"), dtype=np.float64, mode="w+", shape=shape)
    data[:] = np.nan
    return data
