"""The paper's system with a user's own controller: JointPID (harness/examples/own_controller,
C, built with ``cc`` as an FMI 2.0 or 3.0 FMU) in place of the SlidingModeController.

The plant and the trajectory keep the scenario's start values; JointPID keeps its own
(its gains in model.toml). The instance names and the connections are the paper's
(:data:`harness.paper.CONNECTIONS`): the controller takes the references and the
plant's state and gives ``dp_s``, ``dp_e`` [kPa].
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..cosim.system import Component, System

__all__ = ["own_controller_system"]


def own_controller_system(paper: System, version: int, cache: Path | None = None) -> System:
    """``paper`` (the paper's system of a scenario) with JointPID (FMI ``version``, 2 or 3)
    as its controller instance."""
    from ..cfmu import OWN_CONTROLLER, build_fmu

    fmu = build_fmu(OWN_CONTROLLER, version, cache=cache)
    comps = tuple(Component(c.name, fmu, {}) if c.name == "controller" else c for c in paper.components)
    return replace(paper, components=comps)
