"""The paper's system, wired once: TrajectorySource → SlidingModeController ↔ PMArmPlant.

:data:`INSTANCES` (instance → model, in the order the units run), :data:`FMU_FILES`,
:data:`CONNECTIONS` (as ARCHITECTURE.md wires them), :func:`paper_system` (the System
with a closed loop's start values) and :func:`output_names` (every output of the three
units: the columns of every engine's results.csv). The run, the SSP export and the
closed-loop container all wire the units from here.
"""
from __future__ import annotations

from pathlib import Path

from pmarm_models import signals
from pmarm_models.reference import ClosedLoop

from fmus.interface import CONTROLLER, PLANT, TRAJECTORY

from .cosim.system import Component, Connection, ExperimentSetup, System

__all__ = ["INSTANCES", "FMU_FILES", "CONNECTIONS", "paper_system", "output_names", "output_type"]

# instance name -> model name (the FMU file is <model>.fmu), in the order the units run
INSTANCES = {"trajectory": TRAJECTORY.model_name, "controller": CONTROLLER.model_name, "plant": PLANT.model_name}
FMU_FILES = {inst: f"{model}.fmu" for inst, model in INSTANCES.items()}
_INTERFACES = {"trajectory": TRAJECTORY, "controller": CONTROLLER, "plant": PLANT}

# (source instance, output, target instance, input): the references, the state, the command
CONNECTIONS = (
    *(("trajectory", n, "controller", n) for n in signals.CONTROLLER_INPUTS if n.endswith("_ref")),
    *(("plant", n, "controller", n) for n in signals.PLANT_STATE_OUTPUTS),
    *(("controller", n, "plant", n) for n in signals.PLANT_INPUTS),
)


def output_names() -> list[str]:
    """"instance.variable" of every output of the three units (Real and Boolean), in
    modelDescription order: the columns of every engine's results.csv."""
    return [f"{inst}.{v.name}" for inst, iface in _INTERFACES.items() for v in iface.of("output")]


def output_type(column: str) -> str:
    """The FMI type of the output ``column`` ("instance.variable")."""
    inst, _, name = column.partition(".")
    return _INTERFACES[inst].variable(name).type


def paper_system(loop: ClosedLoop, fmus: dict[str, Path]) -> System:
    """The three units wired as :data:`CONNECTIONS`, with the loop's start values (a
    sampled path is read from the TrajectorySource's resources, where the build put it)."""
    from fmus.start_values import start_values

    starts = start_values(loop)
    comps = tuple(Component(inst, Path(fmus[inst]), starts.get(inst, {})) for inst in INSTANCES)
    conns = tuple(Connection(*c) for c in CONNECTIONS)
    e = loop.experiment
    return System(comps, conns, ExperimentSetup(e.start_time, e.stop_time, e.step))
