"""The engines behind one contract: ``run(request) -> Result``.

=========  ==============================================================  ===========
engine     what runs the paper's system                                     needs
=========  ==============================================================  ===========
harness    our master (:mod:`harness.cosim`) over the three FMUs (fmpy)      —
reference  pmarm_models' monolithic closed loop, in process (the oracle)     —
libcosim   the exported SSP in libcosim (libcosimpy), in a child process     [engines]
ecos       the exported SSP in Ecos (ecospy), in a child process             [engines]
=========  ==============================================================  ===========

Each engine module has ``NAME``, ``available() -> None | str`` (what to install) and
``run(request: RunRequest) -> Result``; a run that stops returns its partial Result
with ``error`` set. Add an engine: a module here with those three names, and a line in
:data:`ENGINES`. Modules are imported only when their engine is chosen.
"""
from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..errors import EngineUnavailable, ScenarioError

__all__ = ["ENGINES", "RunRequest", "engine_module", "run_scenario", "run_request"]

# engine name -> module (imported on first use)
ENGINES = {
    "harness": "harness.engines.harness",
    "reference": "harness.engines.reference",
    "libcosim": "harness.engines.libcosim",
    "ecos": "harness.engines.ecos",
}


@dataclass(frozen=True)
class RunRequest:
    """One run of the paper's system.

    loop: the closed loop (pmarm_models.reference.ClosedLoop) with its experiment;
    path_csv: the sampled path file embedded into TrajectorySource, if any;
    fmu_dir: prebuilt FMUs (default: the build cache); record_every: steps between rows;
    progress(k, n): called after each step by engines that can.
    """

    loop: object
    path_csv: Path | None = None
    fmu_dir: Path | None = None
    record_every: int = 1
    progress: Callable[[int, int], None] | None = None


def engine_module(name: str):
    """The module of engine ``name``; ScenarioError for an unknown one, EngineUnavailable
    (naming the package to install) for one that is not installed."""
    if name not in ENGINES:
        raise ScenarioError(f"unknown engine {name!r}: expected {', '.join(ENGINES)}")
    module = importlib.import_module(ENGINES[name])
    missing = module.available()
    if missing:
        raise EngineUnavailable(missing)
    return module


def run_request(engine: str, request: RunRequest):
    """Run ``request`` on ``engine``; its Result, rows every ``request.record_every`` steps."""
    from ..results import first_non_finite, subsample

    result = engine_module(engine).run(request)
    if result.error is None:  # an engine that ignores a failed or diverging unit (Ecos does)
        bad = first_non_finite(result)
        if bad is not None:
            result = dataclasses.replace(result, error=bad)
    return subsample(result, request.record_every) if engine != "harness" else result


def run_scenario(scenario, engine: str | None = None, fmu_dir: Path | None = None,
                 progress: Callable[[int, int], None] | None = None):
    """Run a :class:`harness.scenario.Scenario` on ``engine`` (default: the scenario's)."""
    request = RunRequest(
        loop=scenario.closed_loop(),
        path_csv=scenario.path_csv_file,
        fmu_dir=fmu_dir,
        record_every=scenario.record_every,
        progress=progress,
    )
    return run_request(engine or scenario.engine, request)
