"""Co-simulation algorithms as strategies: what happens in one communication step.

Both step every unit from t_k to t_{k+1} = t_k + h, then differ in when outputs reach
inputs (the semantics are written in :mod:`harness.cosim.execution` and proven by
tests/test_master.py with mock slaves):

* :class:`GaussSeidel`: after all units have stepped, the connections are transferred
  in dependency order (read a source, write its target, then the next), so a
  direct-feedthrough unit sees the inputs of t_{k+1} before its outputs are read. The
  row of t_{k+1} is recorded after the transfers. No signal is delayed.
* :class:`Jacobi`: after all units have stepped, every source is read once at t_{k+1},
  the row is recorded, and only then are the targets written. A direct-feedthrough
  output reaches its consumers one step late.
"""
from __future__ import annotations

from typing import Callable, Protocol, Sequence

from pmarm_models.reference import COUPLINGS

__all__ = ["Algorithm", "GaussSeidel", "Jacobi", "ALGORITHMS", "algorithm"]


class Exchange(Protocol):  # harness.cosim.exchange.Exchange
    def gauss_seidel(self) -> None: ...

    def for_record(self) -> None: ...

    def read_all(self) -> None: ...

    def copy_all(self) -> None: ...

    def write_all(self) -> None: ...


class Algorithm(Protocol):
    name: str
    split_reads: bool  # harness.cosim.exchange.Exchange's split

    def step(self, units: Sequence, exchange: Exchange, t: float, h: float,
             observe: Callable[[int], None], k1: int) -> None:
        """Step every unit from ``t`` by ``h``; transfer; ``observe(k1)``, the row of t + h."""

    def record_reads(self, exchange: Exchange) -> Callable[[], None]:
        """What makes the exchange's ports current for a row, after :meth:`step`'s transfer."""


class GaussSeidel:
    name = COUPLINGS[0]  # "gauss-seidel"
    split_reads = True  # a unit read and then written: separate connection and record ports

    def step(self, units, exchange, t, h, observe, k1) -> None:
        for s in units:
            s.do_step(t, h)
        exchange.gauss_seidel()  # the connections in dependency order
        observe(k1)

    def record_reads(self, exchange):
        return exchange.for_record  # the units written after their last read


class Jacobi:
    name = COUPLINGS[1]  # "jacobi"
    split_reads = False  # every unit read once per step

    def step(self, units, exchange, t, h, observe, k1) -> None:
        for s in units:
            s.do_step(t, h)
        exchange.read_all()  # every output read once at t_{k+1} ...
        exchange.copy_all()
        observe(k1)
        exchange.write_all()  # ... and only then written to the inputs

    def record_reads(self, exchange):
        return _nothing  # read_all made every port current


def _nothing() -> None:
    pass


# one per coupling of the model layer (pmarm_models.reference.COUPLINGS), which names them
ALGORITHMS: dict[str, type] = {a.name: a for a in (GaussSeidel, Jacobi)}


def algorithm(name: str) -> Algorithm:
    """The algorithm called ``name``; ValueError naming the choices otherwise."""
    try:
        return ALGORITHMS[name]()
    except KeyError:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {name!r}") from None
