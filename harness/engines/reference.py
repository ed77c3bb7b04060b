"""The in-process reference: pmarm_models' monolithic closed loop (the oracle)."""
from __future__ import annotations

import numpy as np

from pmarm_models import signals
from pmarm_models.errors import ModelError
from pmarm_models.reference import simulate

from ..errors import ScenarioError
from ..results import Result

__all__ = ["NAME", "available", "run"]

NAME = "reference"
_TABLES = (
    ("trajectory", signals.TRAJECTORY_OUTPUTS),
    ("controller", signals.CONTROLLER_OUTPUTS),
    ("plant", signals.PLANT_OUTPUTS),
)


def available() -> str | None:
    return None


def run(request) -> Result:
    """Every output of the three units, as the reference computes them, at every step."""
    try:
        out = simulate(request.loop)
    except ModelError as exc:
        raise ScenarioError(str(exc)) from None
    columns, units = {}, {}
    for inst, table in _TABLES:
        for name, (unit, _) in table.items():
            columns[f"{inst}.{name}"] = np.asarray(out[name], dtype=float)
            units[f"{inst}.{name}"] = unit
    return Result(np.asarray(out["time"]), columns, units, engine=NAME)
