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

__all__ = ["Algorithm", "GaussSeidel", "Jacobi", "ALGORITHMS", "algorithm"]


class Transfer(Protocol):
    def read(self) -> None: ...

    def copy(self) -> None: ...

    def write(self) -> None: ...

    def run(self) -> None: ...


class Algorithm(Protocol):
    name: str

    def step(self, units: Sequence, transfers: Sequence[Transfer], t: float, h: float,
             observe: Callable[[int], None], k1: int) -> None:
        """Step every unit from ``t`` by ``h``; transfer; ``observe(k1)``, the row of t + h."""


class GaussSeidel:
    name = "gauss-seidel"

    def step(self, units, transfers, t, h, observe, k1) -> None:
        for s in units:
            s.do_step(t, h)
        for tr in transfers:
            tr.run()
        observe(k1)


class Jacobi:
    name = "jacobi"

    def step(self, units, transfers, t, h, observe, k1) -> None:
        for s in units:
            s.do_step(t, h)
        for tr in transfers:  # every output read once at t_{k+1} ...
            tr.read()
            tr.copy()
        observe(k1)
        for tr in transfers:  # ... and only then written to the inputs
            tr.write()


ALGORITHMS: dict[str, type] = {a.name: a for a in (GaussSeidel, Jacobi)}


def algorithm(name: str) -> Algorithm:
    """The algorithm called ``name``; ValueError naming the choices otherwise."""
    try:
        return ALGORITHMS[name]()
    except KeyError:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {name!r}") from None
