"""Foreign co-simulation engines (libcosim, Ecos) running a system from an SSP file.

Each engine module offers ``run(ssp_path, variables, stop_time=None, step=None) -> Result``.

By default a run happens in a child Python process (``python -m
harness.engines.<module> REQUEST RESPONSE``), because in-process runs are not safe:

* pythonfmu FMUs import their model script as a top-level module of *this*
  interpreter; a second FMU whose script has the same module name (e.g. a rebuilt
  variant) silently gets the first one's cached class (wrong value references →
  fatal FMU errors; cf. NTNU-IHB/PythonFMU#228);
* libcosim aborts the process (``std::terminate`` on an uncaught ``cosim::error``)
  and Ecos can segfault when an FMU fails fatally.

A crash of the child becomes an :class:`EngineError`.  ``in_process=True`` runs in
this process (what the child does).
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["EngineError", "resolve_variables", "run_isolated", "unit_of"]


class EngineError(RuntimeError):
    """A failure reported by a foreign engine (or its loader, or its process).

    engine: "libcosim" / "ecos"; message: the engine's message; result: the partial
    Result (``error`` set) when the run failed after it started, else None.
    """

    def __init__(self, engine: str, message: str, result=None):
        super().__init__(f"{engine}: {message}")
        self.engine = engine
        self.message = message
        self.result = result


def resolve_variables(ssp_path, variables: list[str]) -> list[tuple[str, str, str, object]]:
    """``"instance.variable"`` names → (column, instance, variable, fmpy ModelVariable).

    The instance is the part before the first dot (variable names may contain dots).
    Raises ValueError for an unknown instance or variable.
    """
    from harness.ssp import read_model_descriptions

    mds = read_model_descriptions(ssp_path)
    out = []
    for column in variables:
        instance, sep, name = column.partition(".")
        if not sep or instance not in mds:
            raise ValueError(f"{column!r}: no instance {instance!r} in {ssp_path} (instances: {sorted(mds)})")
        found = [v for v in mds[instance].modelVariables if v.name == name]
        if not found:
            raise ValueError(f"{column!r}: instance {instance!r} has no variable {name!r}")
        out.append((column, instance, name, found[0]))
    return out


def unit_of(variable) -> str:
    """The unit of an fmpy ModelVariable ("" when none)."""
    if variable.type != "Real":
        return ""
    if variable.unit:
        return variable.unit
    declared = getattr(variable, "declaredType", None)
    return (getattr(declared, "unit", None) or "") if declared is not None else ""


def _describe_returncode(rc: int) -> str:
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    return f"exited with status {rc}"


def run_isolated(module: str, engine: str, kwargs: dict, timeout: float | None = None):
    """Run ``module``'s ``run(**kwargs, in_process=True)`` in a child process.

    Returns its Result; re-raises its ValueError / EngineError (with partial
    result); a crash, a timeout or a missing response becomes EngineError.
    """
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryDirectory(prefix=f"pmarm-{engine}-") as tmp:
        request, response = Path(tmp) / "request.pkl", Path(tmp) / "response.pkl"
        request.write_bytes(pickle.dumps(kwargs))
        try:
            proc = subprocess.run(
                [sys.executable, "-m", module, str(request), str(response)],
                capture_output=True,
                text=True,
                timeout=timeout,
                env=env,
                cwd=tmp,
            )
        except subprocess.TimeoutExpired:
            raise EngineError(engine, f"no result within {timeout} s") from None
        if not response.exists():
            tail = "\n".join((proc.stderr or proc.stdout or "").strip().splitlines()[-15:])
            raise EngineError(engine, f"engine process {_describe_returncode(proc.returncode)}: {tail}")
        answer = pickle.loads(response.read_bytes())
    if "result" in answer:
        return answer["result"]
    kind, message, result = answer["error"]
    if kind == "ValueError":
        raise ValueError(message)
    raise EngineError(engine, message, result=result)


def finish(engine: str, time, columns: dict, units: dict, error: str | None, where: str):
    """The engines' Result; a run stopped by ``error`` raises EngineError carrying it."""
    import numpy as np

    from harness.result import Result

    result = Result(time=np.asarray(time, dtype=float), columns=columns, units=units, engine=engine, error=error)
    if error is not None:
        raise EngineError(engine, f"{where} failed: {error.strip()}", result=result)
    return result


def run_ssp_isolated(module: str, engine: str, ssp_path, variables, stop_time, step, timeout):
    """The engines' default: check the request here, run ``module`` in a child process."""
    if not Path(ssp_path).exists():
        raise EngineError(engine, f"no such SSP: {ssp_path}")
    resolve_variables(Path(ssp_path), variables)  # fail fast on bad names
    return run_isolated(
        module,
        engine,
        dict(ssp_path=str(ssp_path), variables=list(variables), stop_time=stop_time, step=step),
        timeout=timeout,
    )


def child_main(run, engine: str, argv: list[str]) -> None:
    """Entry point of the child process: ``argv`` = [request.pkl, response.pkl]."""
    request, response = Path(argv[0]), Path(argv[1])
    kwargs = pickle.loads(request.read_bytes())
    try:
        answer = {"result": run(**kwargs, in_process=True)}
    except EngineError as e:
        answer = {"error": ("EngineError", e.message, e.result)}
    except ValueError as e:
        answer = {"error": ("ValueError", str(e), None)}
    except Exception as e:  # anything else the engine bindings throw
        answer = {"error": ("EngineError", f"{type(e).__name__}: {e}", None)}
    tmp = response.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps(answer))
    os.replace(tmp, response)
    sys.stdout.flush()
    sys.stderr.flush()
    # skip interpreter teardown: unloading FMUs with embedded Python at exit can crash
    os._exit(0)
