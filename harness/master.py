"""The master algorithm: fixed-step co-simulation of connected slaves.

Coupling semantics (proved by tests/test_master.py with mock slaves):

* Time is counted in whole steps: t_k = t0 + k h (never accumulated).
* Initialization: instantiate, setupExperiment, start values, enterInitializationMode,
  propagate every connection in dependency order (below), exitInitializationMode.
* Dependency order. A connection A.y → B.u must be transferred after every connection
  into an input of A on which y depends directly (direct feedthrough, from the FMU's
  ModelStructure). The connections are sorted topologically on that graph; a cycle is
  an algebraic loop and is rejected before anything runs (harness.checks).
* "gauss-seidel" (default): at each t_k, before any unit steps, the connections are
  transferred in dependency order, so a direct-feedthrough unit (the controller) sees
  its inputs of t_k before its outputs are read and a unit fed by it (the plant) steps
  from t_k with the output computed from t_k. Then every unit steps t_k → t_{k+1}.
  No signal is delayed.
* "jacobi": every unit steps from t_k with the inputs it holds; after all have stepped,
  every output is read once at t_{k+1} and only then written to the inputs. An output
  with direct feedthrough is therefore read before its unit has seen the inputs of
  t_{k+1}: it reaches its consumers one step late (a one-step delay in the loop).
  Initialization propagates as above, so the first step sees consistent inputs.
* Recording: row k holds every recorded output at t_k after the transfers of t_k
  (gauss-seidel) or as read for the transfer at t_k (jacobi).
* A unit that returns fmi2Discard, fmi2Error or fmi2Fatal stops the run: the result
  keeps the rows computed until then and names the unit, the function, the status,
  the time and the unit's last log message.
"""
from __future__ import annotations

import ctypes
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from .result import Result
from .system import System

__all__ = [
    "ALGORITHMS",
    "STATUS_LABELS",
    "VariableInfo",
    "SlaveError",
    "Slave",
    "Master",
]

ALGORITHMS = ("gauss-seidel", "jacobi")
STATUS_LABELS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


@dataclass(frozen=True)
class VariableInfo:
    """What the master needs of one model variable."""

    name: str
    value_reference: int
    type: str  # Real, Integer, Boolean, String, Enumeration
    causality: str
    variability: str
    unit: str = ""
    start: str | None = None
    depends_on: tuple[str, ...] = ()  # inputs this output depends on directly


class SlaveError(RuntimeError):
    """An FMI call of one unit failed."""

    def __init__(self, instance: str, function: str, status: int | None, log: str = "", time: float | None = None):
        self.instance, self.function, self.status, self.log, self.time = instance, function, status, log, time
        label = STATUS_LABELS.get(status, "failure") if status is not None else "failure"
        at = f" at t = {time:.6g} s" if time is not None else ""
        tail = f": {log}" if log else ""
        super().__init__(f"{instance}: {function} returned {label}{at}{tail}")


class Port(Protocol):
    values: list  # or a ctypes array

    def read(self): ...

    def write(self) -> None: ...


class Slave(Protocol):
    """What the master drives; FMUSlave (fmpy) and the tests' mock slaves implement it."""

    name: str
    variables: dict[str, VariableInfo]

    def instantiate(self) -> None: ...

    def setup_experiment(self, start_time: float, stop_time: float | None) -> None: ...

    def enter_initialization_mode(self) -> None: ...

    def exit_initialization_mode(self) -> None: ...

    def port(self, names: list[str]) -> Port: ...

    def set_start(self, name: str, value) -> None: ...

    def do_step(self, t: float, h: float) -> None: ...

    def terminate(self) -> None: ...

    def free(self) -> None: ...


class _Transfer:
    """Values of one source port copied into one target port (one FMI call each)."""

    def __init__(self, src: Port, dst: Port, pairs: list[tuple[int, int]]):
        self.src, self.dst, self.pairs = src, dst, pairs
        if pairs == [(i, i) for i in range(len(pairs))] and len(src.values) == len(pairs):
            dst.values = src.values  # same order: one shared buffer, no copy per step
            self.pairs = []

    def copy(self) -> None:
        d, v = self.dst.values, self.src.values
        for i, j in self.pairs:
            d[j] = v[i]

    def run(self) -> None:
        self.src.read()
        self.copy()
        self.dst.write()


class Master:
    """Fixed-step co-simulation of ``slaves`` wired as ``system``.

    slaves: instance name → Slave (already created, not instantiated).
    order: connections in dependency order (harness.checks.plan_system).
    record: "instance.variable" names of Real outputs to record.
    """

    def __init__(
        self,
        system: System,
        slaves: dict[str, Slave],
        order,
        record: list[str],
        algorithm: str = "gauss-seidel",
        record_every: int = 1,
    ):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")
        if not (isinstance(record_every, int) and record_every >= 1):
            raise ValueError(f"record_every must be a whole number of steps >= 1, got {record_every!r}")
        self.system, self.slaves, self.algorithm = system, slaves, algorithm
        self.record_every = record_every
        self.loop_seconds: float | None = None  # wall time of the stepping loop, after a run
        self.record = list(record)
        self._order = list(order)
        self._stepped = False

    # -- set-up ------------------------------------------------------------------
    def _build_transfers(self) -> None:
        """Group consecutive connections with the same source and target unit."""
        groups: list[tuple[str, str, list]] = []
        for c in self._order:
            if groups and groups[-1][0] == c.source and groups[-1][1] == c.target:
                groups[-1][2].append(c)
            else:
                groups.append((c.source, c.target, [c]))
        self._transfers = []
        for src, dst, conns in groups:
            s_names = list(dict.fromkeys(c.source_variable for c in conns))
            d_names = [c.target_variable for c in conns]
            sp = self.slaves[src].port(s_names)
            dp = self.slaves[dst].port(d_names)
            pairs = [(s_names.index(c.source_variable), j) for j, c in enumerate(conns)]
            self._transfers.append(_Transfer(sp, dp, pairs))
        # recording: one port per unit
        by_unit: dict[str, list[str]] = {}
        for name in self.record:
            inst, var = name.split(".", 1)
            by_unit.setdefault(inst, []).append(var)
        self._rec_ports = []
        for inst, vars_ in by_unit.items():
            port = self.slaves[inst].port(vars_)
            # a NumPy view of a ctypes buffer: one copy into the row, no list
            view = np.ctypeslib.as_array(port.values) if isinstance(port.values, ctypes.Array) else None
            self._rec_ports.append((port, view, len(vars_)))

    def _propagate(self) -> None:
        for tr in self._transfers:
            tr.run()

    def _read_record(self, row: np.ndarray) -> None:
        i = 0
        for port, view, n in self._rec_ports:
            v = port.read()
            row[i : i + n] = view if view is not None else v
            i += n

    # -- running -----------------------------------------------------------------
    def run(self, progress: Callable[[int, int], None] | None = None) -> Result:
        """Initialize, step to the stop time, and return the Result (partial on failure)."""
        exp = self.system.experiment
        n = exp.n_steps
        t0, h = exp.start_time, exp.step
        m = self.record_every
        rows = [k for k in range(n + 1) if k % m == 0 or k == n]  # recorded step numbers
        row_of = {k: i for i, k in enumerate(rows)}
        data = np.full((len(rows), len(self.record)), np.nan)
        done = 0  # rows recorded
        t_now = t0
        error = None
        instantiated: list[Slave] = []
        try:
            for comp in self.system.components:
                s = self.slaves[comp.name]
                s.instantiate()
                instantiated.append(s)
                s.setup_experiment(t0, exp.stop_time)
                for var, value in comp.start_values.items():
                    s.set_start(var, value)
            for s in instantiated:
                s.enter_initialization_mode()
            self._build_transfers()
            self._propagate()
            for s in instantiated:
                s.exit_initialization_mode()
            self._propagate()
            self._read_record(data[0])
            done = 1
            units = list(self.slaves.values())
            jacobi = self.algorithm == "jacobi"
            loop_start = time.perf_counter()
            for k in range(n):
                t = t_now = t0 + k * h
                for s in units:
                    s.do_step(t, h)
                t_now = t0 + (k + 1) * h
                if jacobi:
                    # read every output once at t_{k+1}, then write all inputs
                    for tr in self._transfers:
                        tr.src.read()
                        tr.copy()
                    i = row_of.get(k + 1)
                    if i is not None:
                        self._read_record(data[i])
                    for tr in self._transfers:
                        tr.dst.write()
                else:
                    self._propagate()
                    i = row_of.get(k + 1)
                    if i is not None:
                        self._read_record(data[i])
                if i is not None:
                    done = i + 1
                if progress is not None:
                    progress(k + 1, n)
            self.loop_seconds = time.perf_counter() - loop_start
        except SlaveError as exc:
            if exc.time is None:
                exc = SlaveError(exc.instance, exc.function, exc.status, exc.log, time=t_now)
            error = str(exc)
        finally:
            for s in instantiated:
                try:
                    s.terminate()
                except SlaveError:
                    pass
            for s in self.slaves.values():
                s.free()
        times = t0 + np.asarray(rows[:done], dtype=float) * h
        columns = {name: data[:done, i].copy() for i, name in enumerate(self._record_names())}
        units = {name: self._unit_of(name) for name in columns}
        return Result(time=times, columns=columns, units=units, engine="harness", error=error)

    def _record_names(self) -> list[str]:
        names = []
        by_unit: dict[str, list[str]] = {}
        for name in self.record:
            inst, var = name.split(".", 1)
            by_unit.setdefault(inst, []).append(var)
        for inst, vars_ in by_unit.items():
            names += [f"{inst}.{v}" for v in vars_]
        return names

    def _unit_of(self, name: str) -> str:
        inst, var = name.split(".", 1)
        return self.slaves[inst].variables[var].unit
