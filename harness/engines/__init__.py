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
with ``error`` set. Add an engine: a module here with those three names, and its line in
:data:`CAPABILITIES` (what it can do; callers ask :func:`capabilities`, never compare
names). Modules are imported only when their engine is chosen.

=========  =====  =======  ===  =====  ===  ====================  ==========  ================================
engine     FMUs   every K  SSP  any    FMI  couplings             in process  records
=========  =====  =======  ===  =====  ===  ====================  ==========  ================================
harness    yes    yes      yes  yes    2.0  gauss-seidel, jacobi  yes         Real, Integer, Boolean, Enumeration
reference  no     no       no   no     —    gauss-seidel, jacobi  yes         Real, Integer, Boolean, Enumeration
libcosim   yes    no       yes  yes    2.0  jacobi                no          Real, Integer
ecos       yes    no       yes  yes    2.0  jacobi                no          Real, Integer, Boolean
=========  =====  =======  ===  =====  ===  ====================  ==========  ================================
"""
from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..errors import EngineUnavailable, ScenarioError

__all__ = ["ENGINES", "CAPABILITIES", "ORACLE", "Capabilities", "capabilities", "RunRequest", "engine_module",
           "run_scenario", "run_request"]


@dataclass(frozen=True)
class Capabilities:
    """What an engine can do; callers ask for a capability, never for an engine's name.

    uses_fmus: it runs the built FMUs (else it computes the loop itself);
    records_every: it records every K-th step itself (else it returns every step and
    the registry subsamples); runs_ssp: it runs an SSP file; any_system: it runs systems
    other than the paper's; fmi_versions: the FMI versions of the units it loads;
    couplings: the master algorithms it runs; in_process: it runs in this process (else
    in a child process); record_types: the variable types it records.
    """

    uses_fmus: bool
    records_every: bool
    runs_ssp: bool
    any_system: bool
    fmi_versions: tuple[str, ...]
    couplings: tuple[str, ...]
    in_process: bool
    record_types: tuple[str, ...]


_BOTH = ("gauss-seidel", "jacobi")
_NUMBERS = ("Real", "Integer", "Boolean", "Enumeration")

# engine name -> (its module, imported on first use; what it can do)
CAPABILITIES = {
    "harness": ("harness.engines.harness", Capabilities(
        uses_fmus=True, records_every=True, runs_ssp=True, any_system=True, fmi_versions=("2.0",),
        couplings=_BOTH, in_process=True, record_types=_NUMBERS)),
    "reference": ("harness.engines.reference", Capabilities(
        uses_fmus=False, records_every=False, runs_ssp=False, any_system=False, fmi_versions=(),
        couplings=_BOTH, in_process=True, record_types=_NUMBERS)),
    "libcosim": ("harness.engines.libcosim", Capabilities(
        uses_fmus=True, records_every=False, runs_ssp=True, any_system=True, fmi_versions=("2.0",),
        couplings=("jacobi",), in_process=False, record_types=("Real", "Integer"))),
    "ecos": ("harness.engines.ecos", Capabilities(
        uses_fmus=True, records_every=False, runs_ssp=True, any_system=True, fmi_versions=("2.0",),
        couplings=("jacobi",), in_process=False, record_types=("Real", "Integer", "Boolean"))),
}
ENGINES = {name: module for name, (module, _) in CAPABILITIES.items()}  # engine name -> module
ORACLE = "reference"  # the engine every other is compared with (reproduce, crosscheck)


def capabilities(name: str) -> Capabilities:
    """What engine ``name`` can do (ScenarioError for an unknown engine)."""
    if name not in CAPABILITIES:
        raise ScenarioError(f"unknown engine {name!r}: expected {', '.join(CAPABILITIES)}")
    return CAPABILITIES[name][1]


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
    capabilities(name)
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
    return result if capabilities(engine).records_every else subsample(result, request.record_every)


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
