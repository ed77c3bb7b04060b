"""Run an SSP system in Ecos (Ecos-platform/ecos, via ecospy).

``run_ssp(ssp_path, variables, stop_time=None, step=None) -> Result``; ``run(request)``: the engine contract.

How Ecos 0.7 (ecospy 0.7.2) runs it — read in ``ecos/ssp/ssp.cpp``,
``ssp_loader.cpp``, ``simulation.cpp``, ``algorithm/fixed_step_algorithm.cpp`` and
confirmed with the toy chain in ``tests/test_foreign_engines.py``:

* System packages: ``libecosc.so`` needs ``libtbb.so.12`` (Debian/Ubuntu package
  ``libtbb12``); without it ``import ecospy`` fails with an OSError, reported here
  as EngineError.
* Loading: ``ecos_simulation_create_from_ssp(path, step)`` on the ``.ssp`` file
  (unzipped by Ecos; requires ``SystemStructure.ssd`` and ``version="1.0"``).  FMUs
  are loaded in-process (FMI Library); pythonfmu FMUs work.
* Step size: Ecos never reads it from the SSP — it is an argument of the create
  call.  We pass the OSP ``osp:FixedStepAlgorithm baseStepSize`` annotation written by
  :func:`harness.ssp.write_ssp` (read with :func:`harness.ssp.read_experiment`), or
  ``step=``.  Start time: ``DefaultExperiment startTime``, passed to ``init()``;
  the stop time: the SSD's stopTime or ``stop_time=``.
* Parameter values: Ecos groups the component-level ``ssv:ParameterSet`` s of all
  components by set *name* and applies one only when its name is given to
  ``init()`` — without a name nothing is applied.  We pass the (first) set name
  found in the SSD (:func:`harness.ssp.parameter_set_names`; write_ssp uses one
  name, ``"start_values"``).  Values are set after ``fmi2EnterInitializationMode``.
* Initialization: ``fmi2EnterInitializationMode`` (+ parameter set) for each
  instance, then N (= number of instances) rounds of "set inputs, get outputs,
  transfer all connections" in initialization mode, ``fmi2ExitInitializationMode``,
  get outputs, transfer, set inputs, get outputs.  So output→input values DO
  propagate during initialization, including outputs computed in
  exitInitializationMode.
* Coupling: Jacobi.  Step from t_k: each instance writes its pending inputs, does
  ``fmi2DoStep(t_k, h)`` and reads its outputs (all instances, in parallel, from the
  same state); then all connections transfer outputs(t_{k+1}) → inputs and the
  inputs are written into the FMUs immediately (before the next step, so an input
  set at t_k is the one used by the step t_k → t_{k+1}).
* Recording (``get_real`` etc. polled after ``init()`` and after every ``step()``):
  the value at t_k is read after the step and after the transfer: outputs are
  y(t_k) and an *input* already holds the transferred value, i.e. the source's
  output at t_k (unlike libcosim, which shows the value used in the step that
  just ended).  Example, src.y = a*t + b → hold.u, hold.y(t_{k+1}) = k*u(t_k):
  recorded hold.u(t_k) = src.y(t_k); hold.y(t_k) = k*src.y(t_{k-1}) (k ≥ 1),
  hold.y(t_0) = k*src.y(t_0).
* Time: Ecos accumulates ``t += h`` in floating point, so the recorded times are
  its own (e.g. 0.30000000000000004 for 3×0.1).
* Variable identifiers in ecospy are ``"instance::variable"``; Real, Integer and
  Boolean (as 0.0/1.0) can be recorded, String cannot.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ..errors import EngineError, EngineUnavailable
from ..results import Result
from ..ssp import parameter_set_names
from . import capabilities
from ..interrupts import take
from .foreign import (child_main, finish, interrupted_at, own_tmpdir, prepare, run_any_ssp, run_paper_system,
                      run_ssp_isolated, stepping, unit_of)

__all__ = ["ENGINE", "NAME", "RECORDS", "available", "run", "run_ssp"]

ENGINE = NAME = "ecos"
RECORDS = capabilities(NAME).record_types  # the variable types it can record


def _pip_tbb() -> Path | None:
    """libtbb.so.12 of the PyPI package ``tbb`` (installed into ``<prefix>/lib``), if any."""
    import sys

    candidate = Path(sys.prefix) / "lib" / "libtbb.so.12"
    return candidate if candidate.is_file() else None


def available() -> str | None:
    """None when ecospy is installed, else what to install."""
    import importlib.util

    if importlib.util.find_spec("ecospy") is None:
        return "the ecos engine needs ecospy: pip install 'pmarm[engines]'"
    return None


def _import_ecospy():
    missing = available()
    if missing:
        raise EngineUnavailable(missing)
    try:
        import ecospy
    except OSError as e:  # typically libtbb.so.12 missing
        tbb = _pip_tbb() if "libtbb" in str(e) else None
        if tbb is None:
            raise EngineError(
                ENGINE,
                f"cannot load libecosc ({e}); install libtbb12 (apt-get install -y libtbb12) "
                "or the PyPI package tbb into this environment",
            ) from e
        import ctypes

        ctypes.CDLL(str(tbb), mode=ctypes.RTLD_GLOBAL)  # satisfies libecosc's DT_NEEDED by soname
        import ecospy
    return ecospy


def run_ssp(
    ssp_path: Path,
    variables: list[str],
    stop_time: float | None = None,
    step: float | None = None,
    *,
    in_process: bool = False,
    timeout: float | None = None,
) -> Result:
    """Run the SSP at ``ssp_path`` in Ecos and record ``variables`` at every step.

    variables: ``"instance.variable"`` (Real, Integer or Boolean).
    stop_time, step: override the SSP's DefaultExperiment stopTime / OSP baseStepSize.
    Returns a Result (time from t = start, one row per communication point, engine
    "ecos", units from the FMUs). Raises SspError for unknown or unsupported
    variables and EngineError for anything Ecos reports; on a failure during the run
    the Result holds the rows until then, ``error`` set.

    in_process: run in this process instead of a child process (see
        :mod:`harness.engines.foreign` for why the child is the default).
    timeout: seconds to wait for the child process (None: no limit).
    """
    if not in_process:
        return run_ssp_isolated("harness.engines.ecos", ENGINE, ssp_path, variables, stop_time, step, timeout)
    _import_ecospy()
    from ecospy import EcosLib, EcosSimulation

    req = prepare(ENGINE, ssp_path, variables, stop_time, step, RECORDS)
    ssp_path, table, setup, h = req.ssp_path, req.table, req.setup, req.setup.step
    n_steps = setup.n_steps
    sets = parameter_set_names(ssp_path)
    if len(sets) > 1:
        warnings.warn(f"{ssp_path}: several parameter set names {sets}; Ecos applies only {sets[0]!r}")
    parameter_set = sets[0] if sets else None

    EcosLib.set_log_level("warn")
    with own_tmpdir(ENGINE):  # Ecos unpacks the SSP into TMPDIR/ecos_ssp_<uuid> and leaves it
        try:
            sim = EcosSimulation(step_size=h, ssp_path=str(ssp_path))
        except Exception as e:  # ecospy raises a bare Exception with Ecos' last error
            raise EngineError(ENGINE, f"cannot load {ssp_path}: {e}") from None
        try:
            times, rows, readers, error = _run_and_record(sim, EcosLib, table, req.start_time, parameter_set, n_steps)
        finally:
            sim.free()

    data = np.array(rows, dtype=float).reshape(len(rows), len(readers))
    return finish(
        ENGINE,
        times,
        {column: data[:, j].copy() for j, (column, _, _) in enumerate(readers)},
        {column: unit_of(v) for column, _, _, v in table},
        error,
    )


def _run_and_record(sim, EcosLib, table, start_time: float, parameter_set, n_steps: int):
    """Initialize, step ``n_steps`` times recording ``table``; (times, rows, readers, error)."""
    getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool,
               "Float64": sim.get_real, "Int32": sim.get_integer}  # FMI 3.0 (any system)
    readers = [(column, getters[v.type], f"{inst}::{name}") for column, inst, name, v in table]
    rows: list[list[float]] = []
    times: list[float] = []
    error = None

    def record():
        row = []
        for column, get, ident in readers:
            try:
                row.append(float(get(ident)))
            except Exception as e:
                raise EngineError(ENGINE, f"read {column}: {e}") from None
        rows.append(row)
        times.append(sim.get_time())

    if not sim.init(start_time, parameter_set):
        raise EngineError(ENGINE, f"init failed: {EcosLib.get_last_error()}")
    record()
    with stepping():
        for _ in range(n_steps):
            if take():
                error = interrupted_at(times[-1])
                break
            before = sim.get_time()
            t = sim.step(1)
            if not math.isfinite(t) or t <= before:
                error = EcosLib.get_last_error() or f"step returned {t!r}"
                break
            record()
    try:
        sim.terminate()
    except Exception as e:
        if error is None:
            error = f"terminate: {e}"
    return times, rows, readers, error



def run(request) -> Result:
    """The paper's system of ``request``, exported as an SSP and run here (engine contract)."""
    return run_paper_system(run_ssp, ENGINE, request, RECORDS)


def run_any(system, ssp, coupling: str, progress=None, record_every: int = 1) -> Result:
    """Any SSP system here (its own coupling), every recordable output."""
    return run_any_ssp(run_ssp, system, ssp, RECORDS)


if __name__ == "__main__":
    import sys

    child_main(run_ssp, ENGINE, sys.argv[1:])
