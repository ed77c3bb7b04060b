"""The closed loop an SSP describes: its system read back into a pmarm_models ClosedLoop.

:func:`read_loop` checks and reads an SSP file (its FMUs unpacked into a folder), and
:func:`loop_from_system` rebuilds the closed loop from the units' start values, the
sampled path from the TrajectorySource's resources, and the coupling and transient from
the SSP's pmarm annotation (``pmarm export-ssp`` writes it).
"""
from __future__ import annotations

import zipfile
from pathlib import Path

from pmarm_models.errors import ModelError
from pmarm_models.reference import ClosedLoop

from ..cosim.system import System
from ..errors import ScenarioError, SspError

__all__ = ["read_loop", "loop_from_system"]


def read_loop(ssp: Path, workdir: Path) -> tuple[System, ClosedLoop]:
    """(the system, the closed loop) of the SSP at ``ssp``, its FMUs unpacked into
    ``workdir``. SspError for a file that is no SSP, ScenarioError for one that does not
    describe a pmarm loop."""
    from ..archives import check_archive
    from .common import SSD_NAME
    from .read import read_pmarm_experiment, read_ssp

    if not Path(ssp).is_dir():
        check_archive(ssp, SSD_NAME, error=SspError)  # a file that is no SSP: a user error before anything runs
    settings = read_pmarm_experiment(ssp)
    system = read_ssp(ssp, Path(workdir))
    return system, loop_from_system(system, Path(workdir), **settings)


def loop_from_system(system: System, workdir: Path, coupling: str | None = None,
                     transient: float | None = None) -> ClosedLoop:
    """The closed loop an (SSP) system describes, from its units' start values.

    Missing parameters take the FMUs' defaults; a sampled path is read from the
    TrajectorySource's resources (unpacked into ``workdir``); coupling and transient (the
    SSP's pmarm annotation) default to the Experiment's. ScenarioError when the start
    values do not describe a pmarm loop.
    """
    from fmus import parameters as fp
    from pmarm_models.paths import OffsetPath
    from pmarm_models.reference import Experiment

    def values(inst: str, table) -> dict:
        return {**fp.defaults(table), **system.component(inst).start_values}

    resources = Path(workdir) / "trajectory-resources"
    with zipfile.ZipFile(system.component("trajectory").fmu) as z:
        for name in z.namelist():
            if name.startswith("resources/") and name.endswith(".csv") and ".." not in name:
                z.extract(name, resources)
    try:
        plant, s0, substeps = fp.plant_from(values("plant", fp.PLANT_PARAMETERS))
        law, model = fp.controller_from(values("controller", fp.CONTROLLER_PARAMETERS))
        path, _, offset = fp.trajectory_from(values("trajectory", fp.TRAJECTORY_PARAMETERS), str(resources / "resources"))
        e = system.experiment
        given = {k: v for k, v in (("coupling", coupling), ("transient", transient)) if v is not None}
        experiment = Experiment(start_time=e.start_time, stop_time=e.stop_time, step=e.step, substeps=substeps, **given)
    except ModelError as exc:
        raise ScenarioError(f"the system's start values do not describe a pmarm loop: {exc}") from None
    return ClosedLoop(
        plant=plant, controller=law, model=model,
        path=OffsetPath(path, offset) if offset else path,
        experiment=experiment,
        initial_state=s0,
    )
