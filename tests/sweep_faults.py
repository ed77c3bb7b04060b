"""Test-only faults for sweeps, put into a plan with :func:`with_faults` (never part of a row),
:func:`sweep`, run_sweep with the executor the command line's flags would pick,
:func:`committed_rows`, what another process sees of a running sweep's store, and the
reading of a finished store (:func:`store_rows`, :func:`by_key`), and :func:`running`, a
command-line sweep in its own process group.

Each is applied on the worker before the row runs. They are pickled by value
(``cloudpickle.register_pickle_by_value``), so Dask workers need not import this module.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import subprocess
from pathlib import Path

import cloudpickle

from harness.sweep.store import COEFFICIENT_COLUMNS

_F1 = COEFFICIENT_COLUMNS.index("shoulder_F1")


@dataclasses.dataclass(frozen=True)
class Unstable:
    """Multiply sample ``sample``'s shoulder F1 by 1e3 so its plant diverges."""

    sample: int

    def __call__(self, spec):
        if spec.sample_id != self.sample:
            return spec
        c = list(spec.coefficients)
        c[_F1] *= 1e3
        return dataclasses.replace(spec, coefficients=tuple(c))


@dataclasses.dataclass(frozen=True)
class Nudge:
    """Multiply sample ``sample``'s shoulder F1 by ``factor`` (a plant slightly off the
    drawn one: as a cross-check run's fault, the check must see the difference)."""

    sample: int
    factor: float = 1.0 + 1e-6

    def __call__(self, spec):
        if spec.sample_id != self.sample:
            return spec
        c = list(spec.coefficients)
        c[_F1] *= self.factor
        return dataclasses.replace(spec, coefficients=tuple(c))


@dataclasses.dataclass(frozen=True)
class ExitOnce:
    """Kill the worker process on the first attempt of ``sample`` (``marker`` marks it)."""

    sample: int
    marker: str

    def __call__(self, spec):
        if spec.sample_id == self.sample and not Path(self.marker).exists():
            Path(self.marker).write_text(f"sample {spec.sample_id} killed its worker (pid {os.getpid()})\n")
            os._exit(70)
        return spec


@dataclasses.dataclass(frozen=True)
class ExitAlways:
    """Kill every worker that runs ``sample``, as a crash or the OOM killer would."""

    sample: int

    def __call__(self, spec):
        if spec.sample_id == self.sample:
            os._exit(70)
        return spec



def with_faults(plan, rows=None, checks=None):
    """``plan`` with test faults: ``rows`` applied before each row runs (on the worker),
    ``checks`` to the cross-check runs only (harness.sweep.plan.Faults)."""
    from harness.sweep.plan import Faults

    return dataclasses.replace(plan, faults=Faults(rows, checks))


def committed_rows(store: Path) -> int:
    """The rows another process sees committed in a sweep store (0 before it exists)."""
    import sqlite3

    if not store.exists():
        return 0
    try:
        db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=1.0)
        try:
            return db.execute("SELECT count(*) FROM samples").fetchone()[0]
        finally:
            db.close()
    except sqlite3.OperationalError:
        return 0


def store_rows(out: Path) -> list[dict]:
    """The rows of the sweep store in folder ``out``."""
    from harness.sweep.store import STORE_NAME, SweepStore

    with SweepStore(out / STORE_NAME) as store:
        return store.rows()


def by_key(rows):
    """``rows`` by their (sample_id, path, mass, spread)."""
    return {(r["sample_id"], r["path"], r["mass"], r["spread"]): r for r in rows}


@contextlib.contextmanager
def running(cmd: list[str], cwd: Path, env: dict):
    """``cmd`` started in a session of its own (its output piped); its process group killed
    if it still runs when the block ends."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def sweep(plan, out, workers=0, scheduler=None, **options):
    """run_sweep(plan, executor_for(workers, scheduler), SweepOptions(out, **options))."""
    from harness.sweep.execute import SweepOptions, run_sweep
    from harness.sweep.executors import executor_for

    return run_sweep(plan, executor_for(None if scheduler else workers, scheduler), SweepOptions(out, **options))


cloudpickle.register_pickle_by_value(__import__(__name__))
