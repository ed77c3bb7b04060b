"""Run an SSP system in libcosim (open-simulation-platform, via libcosimpy).

``run_ssp(ssp_path, variables, stop_time=None, step=None) -> Result``; ``run(request)``: the engine contract.

How libcosim 0.11 (libcosimpy 0.0.6) runs it — read in ``cosim/ssp/ssp_parser.cpp``,
``ssp_loader.cpp``, ``algorithm/fixed_step_algorithm.cpp``, ``slave_simulator.cpp``,
``execution.cpp`` and confirmed with the toy chain in ``tests/test_foreign_engines.py``:

* Loading: ``cosim_ssp_execution_create`` on the ``.ssp`` file itself (libcosim
  unzips files ending in ``.ssp``; other names are linked to one).  FMUs are loaded
  in-process with FMI Library; pythonfmu FMUs work (the embedded interpreter is
  this process's Python).
* Step size: from the SSD's ``ssd:DefaultExperiment/ssd:Annotations/
  ssc:Annotation[type="com.opensimulationplatform"]/osp:Algorithm/
  osp:FixedStepAlgorithm/@baseStepSize`` (what :func:`harness.ssp.write_ssp`
  writes).  With ``step=`` given, or an SSP without that annotation,
  ``cosim_ssp_fixed_step_execution_create`` is used with ``round(step*1e9)`` ns
  (libcosim time is integer nanoseconds). Start time: ``DefaultExperiment
  startTime``; libcosim ignores ``stopTime`` — we take the stop time from the SSD
  (or ``stop_time=``) and call ``step()`` that many times.
* Parameter values: the first ``ssv:ParameterSet`` bound to each component
  (``ssd:ParameterBinding source=...ssv`` or inline), bare variable names, applied
  as initial values to parameters and inputs only (others are dropped with a
  logged warning). They are set in the *instantiated* state, before
  ``fmi2SetupExperiment``/``fmi2EnterInitializationMode``.
* Initialization: setup + ``fmi2EnterInitializationMode`` for all, then N
  (= number of simulators) rounds of "set inputs, get outputs, transfer all
  connections" inside initialization mode, then ``fmi2ExitInitializationMode``
  (inputs set right before it) and one more transfer.  So output→input values
  DO propagate during initialization (through chains up to N long), and an
  output computed in exitInitializationMode reaches its consumers before the
  first step.
* Coupling: Jacobi.  The step from t_k: every slave gets the inputs that were
  transferred after the previous step (= the sources' outputs at t_k), all do
  ``fmi2DoStep(t_k, h)`` in parallel, then their outputs at t_{k+1} are read and
  transferred to the connected inputs — which are *buffered* and written into the
  FMU only at the start of the next step.  An input value set at t_k therefore
  affects the step t_k → t_{k+1} (and nothing before).
* Recording (time-series observer): the sample at t_k is taken after the step
  that ended at t_k and after the transfer, reading the FMU's variables: outputs
  are y(t_k); an *input* is the value the FMU actually holds, i.e. the one used in
  the step t_{k-1} → t_k (= the source's output at t_{k-1}), NOT the value just
  transferred (that one shows up at t_{k+1}).  The sample at t_0 is taken after
  initialization (inputs then hold the propagated initial outputs).
  Example, src.y = a*t + b → hold.u, hold.y(t_{k+1}) = k*u(t_k):
  recorded hold.u(t_k) = src.y(t_{k-1}) (k ≥ 1), hold.u(t_0) = src.y(t_0);
  hold.y(t_k) = k*src.y(t_{k-1}), hold.y(t_0) = k*src.y(t_0).
* Only Real and Integer variables can be recorded (libcosim's time-series
  observer supports no others); Integer values are returned as floats.

libcosimpy pitfall: ``CosimObserver.time_series_*_samples`` trims its result by
counting zero step numbers, which drops a real sample whenever step 0 is in the
window; this module calls ``cosim_observer_slave_get_*_samples`` directly.
"""
from __future__ import annotations

import ctypes
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import EngineError, EngineUnavailable, SspError
from ..results import Result
from ..ssp import NS_OSP, NS_SSC, NS_SSD, OSP_ANNOTATION_TYPE, open_ssd
from . import capabilities
from ..interrupts import take
from .foreign import (child_main, finish, interrupted_at, prepare, run_any_ssp, run_paper_system, run_ssp_isolated,
                      stepping, unit_of)

__all__ = ["ENGINE", "NAME", "RECORDS", "available", "run", "run_ssp"]

ENGINE = NAME = "libcosim"
RECORDS = capabilities(NAME).record_types  # the variable types it can record
_NS = 1_000_000_000


def available() -> str | None:
    """None when libcosimpy is installed, else what to install."""
    import importlib.util

    if importlib.util.find_spec("libcosimpy") is None:
        return "the libcosim engine needs libcosimpy: pip install 'pmarm[engines]'"
    return None


def _has_osp_step(ssp_path: Path) -> bool:
    """Whether the SSD carries the OSP FixedStepAlgorithm annotation libcosim reads."""
    root = open_ssd(ssp_path)
    de = root.find(f"{{{NS_SSD}}}DefaultExperiment")
    if de is None:
        return False
    for ann in de.iterfind(f"{{{NS_SSD}}}Annotations/{{{NS_SSC}}}Annotation"):
        if ann.get("type") == OSP_ANNOTATION_TYPE and ann.find(
            f"{{{NS_OSP}}}Algorithm/{{{NS_OSP}}}FixedStepAlgorithm"
        ) is not None:
            return True
    return False


def _samples(lib, observer_ptr, funcname, ctype, slave, vr, count):
    values = (ctype * count)()
    steps = (ctypes.c_int64 * count)()
    times = (ctypes.c_int64 * count)()
    f = getattr(lib, funcname)
    f.restype = ctypes.c_int64
    f.argtypes = [
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_uint32,
        ctypes.c_int64,
        ctypes.c_size_t,
        ctypes.POINTER(ctype),
        ctypes.POINTER(ctypes.c_int64),
        ctypes.POINTER(ctypes.c_int64),
    ]
    n = f(observer_ptr, slave, vr, 0, count, values, steps, times)
    if n < 0:
        raise RuntimeError(funcname)
    return list(steps[:n]), list(values[:n])


def run_ssp(
    ssp_path: Path,
    variables: list[str],
    stop_time: float | None = None,
    step: float | None = None,
    *,
    in_process: bool = False,
    timeout: float | None = None,
) -> Result:
    """Run the SSP at ``ssp_path`` in libcosim and record ``variables`` at every step.

    variables: ``"instance.variable"`` (Real or Integer variables).
    stop_time, step: override the SSP's DefaultExperiment stopTime / OSP baseStepSize.
    Returns a Result (time from t = start, one row per communication point, engine
    "libcosim", units from the FMUs). Raises SspError for unknown or unsupported
    variables and EngineError for anything libcosim reports; on a failure during the
    run the Result holds the rows until then, ``error`` set.

    in_process: run in this process instead of a child process (see
        :mod:`harness.engines.foreign` for why the child is the default).
    timeout: seconds to wait for the child process (None: no limit).
    """
    if not in_process:
        return run_ssp_isolated("harness.engines.libcosim", ENGINE, ssp_path, variables, stop_time, step, timeout)
    missing = available()
    if missing:
        raise EngineUnavailable(missing)
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy._internal import get_last_error_message
    except OSError as e:  # shared library (or a dependency of it) missing
        raise EngineError(ENGINE, f"cannot load libcosimc: {e}") from e

    req = prepare(ENGINE, ssp_path, variables, stop_time, step, RECORDS)
    ssp_path, h, n_steps = req.ssp_path, req.setup.step, req.setup.n_steps

    log_output_level(CosimLogLevel.WARNING)
    with tempfile.TemporaryDirectory(prefix="pmarm-libcosim-") as tmp:
        path = ssp_path
        if path.is_file() and path.suffix != ".ssp":
            path = Path(tmp) / "system.ssp"
            os.symlink(ssp_path, path)
        try:
            if not req.step_given and _has_osp_step(ssp_path):
                execution = CosimExecution.from_ssp_file(str(path))
            else:
                execution = CosimExecution.from_ssp_file(str(path), step_size=int(round(h * _NS)))
        except AssertionError:
            raise EngineError(ENGINE, f"cannot load {ssp_path}: {get_last_error_message()}") from None

        columns, units, times_ns, error = _run_and_record(execution, req.table, n_steps)
        del execution

    return finish(ENGINE, np.array(times_ns, dtype=float) / _NS, columns, units, error)


def _run_and_record(execution, table, n_steps: int):
    """Observe ``table``'s variables, step ``n_steps`` times; (columns, units, times [ns], error)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message, libcosimc

    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {}
    for inst, i in index.items():
        for vd in execution.slave_variables(i):
            refs[(inst, vd.name.decode())] = (i, vd.reference, vd.type)

    observer = CosimObserver.create_time_series()
    if not execution.add_observer(observer):
        raise EngineError(ENGINE, f"add_observer: {get_last_error_message()}")
    for column, inst, name, _ in table:
        if (inst, name) not in refs:
            raise SspError(f"{column}: libcosim does not know this variable")
        i, vr, t = refs[(inst, name)]
        if not observer.start_time_series(i, vr, CosimVariableType(t)):
            raise EngineError(ENGINE, f"observe {column}: {get_last_error_message()}")

    times_ns = [int(execution.status().current_time)]  # start time as libcosim sees it
    error = None
    with stepping():  # a signal is taken after a step: libcosim has no samples before the first
        for k in range(n_steps):
            if not execution.step():
                error = get_last_error_message() or "step failed"
                break
            times_ns.append(int(execution.status().current_time))
            if take() and k < n_steps - 1:
                error = interrupted_at(times_ns[-1] / _NS)
                break
    # samples: step number 0 (after initialization) .. last completed step
    count = len(times_ns)
    columns, units = {}, {}
    lib = libcosimc()
    for column, inst, name, v in table:
        i, vr, t = refs[(inst, name)]
        if v.type == "Real":
            steps, vals = _samples(lib, observer.ptr(), "cosim_observer_slave_get_real_samples", ctypes.c_double, i, vr, count)
        else:
            steps, vals = _samples(lib, observer.ptr(), "cosim_observer_slave_get_integer_samples", ctypes.c_int, i, vr, count)
        data = np.full(count, np.nan)
        for s, x in zip(steps, vals):
            if 0 <= s < count:
                data[s] = float(x)
        columns[column] = data
        units[column] = unit_of(v)
    del observer
    return columns, units, times_ns, error


def run(request) -> Result:
    """The paper's system of ``request``, exported as an SSP and run here (engine contract)."""
    return run_paper_system(run_ssp, ENGINE, request, RECORDS)


def run_any(system, ssp, coupling: str, progress=None, record_every: int = 1) -> Result:
    """Any SSP system here (its own coupling), every recordable output."""
    return run_any_ssp(run_ssp, system, ssp, RECORDS)


if __name__ == "__main__":
    import sys

    child_main(run_ssp, ENGINE, sys.argv[1:])
