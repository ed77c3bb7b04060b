"""One run of a scenario on an engine: the paper's system, the engines, the summary.

Engines behind one interface, :func:`run_scenario` (scenario → Result):
"harness" (our fmpy master over the three FMUs), "reference" (pmarm_models' monolithic
closed loop, in process), "libcosim" and "ecos" (the exported SSP in those engines).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from pmarm_models import signals
from pmarm_models.reference import ClosedLoop, metrics, simulate
from pmarm_models.errors import ModelError

from .checks import plan_system
from .engines import EngineError
from .master import Master
from .result import Result
from .scenario import Scenario
from .system import Component, Connection, ExperimentSetup, System

__all__ = [
    "INSTANCES",
    "FMU_FILES",
    "RunError",
    "fmu_cache_dir",
    "ensure_fmus",
    "paper_system",
    "run_system",
    "run_scenario",
    "loop_from_system",
    "summarize",
    "summarize_loop",
]

# instance name -> FMU file of the paper's system
INSTANCES = {"trajectory": "TrajectorySource", "controller": "SlidingModeController", "plant": "PMArmPlant"}
FMU_FILES = {inst: f"{model}.fmu" for inst, model in INSTANCES.items()}


class RunError(RuntimeError):
    """A run could not start or did not finish; the message says why."""


def fmu_cache_dir() -> Path:
    base = os.environ.get("PMARM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "pmarm"
    )
    return Path(base)


def ensure_fmus(fmu_dir: Path | None = None, path_csv: Path | None = None, native_shim: bool = True) -> dict[str, Path]:
    """instance → FMU path; builds the FMUs into the cache when missing.

    With ``path_csv`` the TrajectorySource carries those samples in its resources.
    """
    from fmus.build import build_fmus, build_key, fmu_binding_ok

    if fmu_dir is not None:
        paths = {inst: Path(fmu_dir) / f for inst, f in FMU_FILES.items()}
        missing = [str(p) for p in paths.values() if not p.is_file()]
        if missing:
            raise RunError(f"FMU(s) not found: {', '.join(missing)} (run 'pmarm build --out {fmu_dir}')")
        return paths
    key = build_key(path_csv, native_shim)  # sources and interpreter
    out = fmu_cache_dir() / f"fmus-{key}"
    paths = {inst: out / f for inst, f in FMU_FILES.items()}
    if not all(p.is_file() and fmu_binding_ok(p) for p in paths.values()):
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=out.parent))
        build_fmus(tmp, native_shim=native_shim, path_csv=path_csv)
        if out.exists():  # incomplete, or bound to a libpython that is gone
            import shutil

            shutil.rmtree(out, ignore_errors=True)
        try:
            os.replace(tmp, out)  # atomic: a concurrent build of the same key wins
        except OSError:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return paths


def paper_system(loop: ClosedLoop, fmus: dict[str, Path], sampled_path_file: str | None = None) -> System:
    """The three units wired as ARCHITECTURE.md, with the loop's start values."""
    from fmus.parameters import start_values

    starts = start_values(loop, sampled_path_file=sampled_path_file)
    comps = tuple(Component(inst, Path(fmus[inst]), starts.get(inst, {})) for inst in INSTANCES)
    conns = [Connection("trajectory", n, "controller", n) for n in signals.CONTROLLER_INPUTS if n.endswith("_ref")]
    conns += [Connection("plant", n, "controller", n) for n in signals.PLANT_STATE_OUTPUTS]
    conns += [Connection("controller", n, "plant", n) for n in signals.PLANT_INPUTS]
    e = loop.experiment
    return System(comps, tuple(conns), ExperimentSetup(e.start_time, e.stop_time, e.step))


def _record_list(variables) -> list[str]:
    return [
        f"{inst}.{v.name}"
        for inst, vs in variables.items()
        for v in vs.values()
        if v.causality == "output" and v.type == "Real"
    ]


def run_system(
    system: System,
    algorithm: str = "gauss-seidel",
    record: list[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    record_every: int = 1,
) -> Result:
    """Check and run ``system`` with our master (fmpy)."""
    from .fmu_slave import FMUSlave

    slaves = {}
    try:
        for c in system.components:
            slaves[c.name] = FMUSlave(c.name, c.fmu)
        variables = {n: s.variables for n, s in slaves.items()}
        order = plan_system(system, variables)
        master = Master(system, slaves, order, record or _record_list(variables), algorithm, record_every)
    except BaseException:
        for s in slaves.values():
            s.free()
        raise
    return master.run(progress)


def _reference_result(loop: ClosedLoop) -> Result:
    try:
        out = simulate(loop)
        error = None
    except ModelError as exc:
        raise RunError(str(exc)) from None
    tables = (
        ("trajectory", signals.TRAJECTORY_OUTPUTS),
        ("controller", signals.CONTROLLER_OUTPUTS),
        ("plant", signals.PLANT_OUTPUTS),
    )
    columns, units = {}, {}
    for inst, table in tables:
        for name, (unit, _) in table.items():
            columns[f"{inst}.{name}"] = np.asarray(out[name], dtype=float)
            units[f"{inst}.{name}"] = unit
    return Result(np.asarray(out["time"]), columns, units, engine="reference", error=error)


def run_scenario(
    scenario: Scenario,
    engine: str | None = None,
    fmu_dir: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Result:
    """Run ``scenario`` on ``engine`` (default: the scenario's)."""
    engine = engine or scenario.engine
    loop = scenario.closed_loop()
    every = scenario.record_every
    if engine == "reference":
        return _subsample(_reference_result(loop), every)
    csv_path = Path(scenario.base_dir) / scenario.path.csv if scenario.path.csv else None
    fmus = ensure_fmus(fmu_dir, path_csv=csv_path)
    system = paper_system(loop, fmus, sampled_path_file="path.csv" if csv_path else None)
    if engine == "harness":
        return run_system(system, loop.experiment.coupling, progress=progress, record_every=every)
    if engine in ("libcosim", "ecos"):
        from .ssp import write_ssp

        with tempfile.TemporaryDirectory(prefix="pmarm-ssp-") as tmp:
            ssp = Path(tmp) / "system.ssp"
            write_ssp(system, ssp)
            record = [n for n in _reference_result_names()]
            if engine == "libcosim":
                from .engines.libcosim_engine import run as run_engine
            else:
                from .engines.ecos_engine import run as run_engine
            try:
                r = run_engine(ssp, record, stop_time=system.experiment.stop_time, step=system.experiment.step)
            except EngineError as exc:
                if exc.result is None:
                    raise RunError(str(exc)) from None
                r = exc.result  # what was computed until the stop, with .error set
            return _subsample(r, every)
    raise RunError(f"unknown engine {engine!r}: expected harness, reference, libcosim or ecos")


def _subsample(r: Result, every: int) -> Result:
    """Every ``every``-th row, and the last."""
    if every == 1:
        return r
    idx = list(range(0, len(r.time), every))
    if idx[-1] != len(r.time) - 1:
        idx.append(len(r.time) - 1)
    return Result(r.time[idx], {k: v[idx] for k, v in r.columns.items()}, r.units, r.engine, r.error)


def _reference_result_names() -> list[str]:
    names = [f"trajectory.{n}" for n in signals.TRAJECTORY_OUTPUTS]
    names += [f"controller.{n}" for n in signals.CONTROLLER_OUTPUTS]
    names += [f"plant.{n}" for n in signals.PLANT_OUTPUTS]
    return names


def loop_from_system(system: System, workdir: Path) -> ClosedLoop:
    """The closed loop an (SSP) system describes, from its units' start values.

    Missing parameters take the FMUs' defaults; a sampled path is read from the
    TrajectorySource's resources (unpacked into ``workdir``).
    """
    import zipfile

    from fmus import parameters as fp
    from pmarm_models.reference import Experiment

    def values(inst: str, table) -> dict:
        return {**fp.defaults(table), **system.component(inst).start_values}

    resources = Path(workdir) / "trajectory-resources"
    with zipfile.ZipFile(system.component("trajectory").fmu) as z:
        for name in z.namelist():
            if name.startswith("resources/") and name.endswith(".csv"):
                z.extract(name, resources)
    try:
        plant, s0, substeps = fp.plant_from(values("plant", fp.PLANT_PARAMETERS))
        law, model = fp.controller_from(values("controller", fp.CONTROLLER_PARAMETERS))
        path, _, offset = fp.trajectory_from(values("trajectory", fp.TRAJECTORY_PARAMETERS), str(resources / "resources"))
    except ModelError as exc:
        raise RunError(f"the system's start values do not describe a pmarm loop: {exc}") from None
    e = system.experiment
    from pmarm_models.paths import OffsetPath

    return ClosedLoop(
        plant=plant, controller=law, model=model,
        path=OffsetPath(path, offset) if offset else path,
        experiment=Experiment(start_time=e.start_time, stop_time=e.stop_time, step=e.step, substeps=substeps),
        initial_state=s0,
    )


def summarize(result: Result, scenario: Scenario) -> dict:
    """summary.json: the metrics of ARCHITECTURE.md, the engine, and the scenario."""
    return summarize_loop(result, scenario.closed_loop(), scenario.model_dump(exclude={"base_dir"}))


def summarize_loop(result: Result, loop: ClosedLoop, described: dict) -> dict:
    """summary.json for ``result`` of ``loop``; ``described``: what ran (the scenario)."""
    e1 = result["plant.theta1"] - result["trajectory.theta1_ref"]
    e2 = result["plant.theta2"] - result["trajectory.theta2_ref"]
    P = [result[f"plant.{n}"] for n in ("P_bs", "P_ts", "P_be", "P_te")]
    m = metrics(
        list(result.time),
        list(e1),
        list(e2),
        [list(p) for p in P],
        loop.experiment.transient,
        loop.controller.error_bound,
    )
    return {
        **m,
        "nominal_pressures_kPa": list(loop.plant.nominal.as_tuple()),
        "engine": result.engine,
        "completed": result.error is None,
        "error": result.error,
        "steps_recorded": int(len(result.time)),
        "scenario": described,
    }
