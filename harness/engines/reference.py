"""The in-process reference: pmarm_models' monolithic closed loop (the oracle)."""
from __future__ import annotations

import numpy as np

from pmarm_models import signals
from pmarm_models.reference import simulate_until_stop

from ..paper import output_names
from .outputs import pressure_in_band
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
    """Every output of the three units, as the reference computes them, at every step.

    plant.pressure_in_band is ``pmarm_models.plant.in_band`` of the commanded pressures
    for the Δp the plant applies (the reference's dp_s, dp_e), as the plant FMU reports it.
    A run that fails (out of reach, non-finite) returns its rows until then, ``error`` set;
    so does one stopped by Ctrl-C or SIGTERM (marked ``interrupted``: no unit runs here, so
    the signal may land anywhere).
    """
    import logging

    from pmarm_models.errors import ModelError

    logging.getLogger("pmarm.reference").debug("stepping %d steps", request.loop.experiment.n_steps)
    out, stop = simulate_until_stop(request.loop, (ModelError, KeyboardInterrupt))
    interrupted = isinstance(stop, KeyboardInterrupt)
    if interrupted:
        t = out["time"][-1] if out["time"] else request.loop.experiment.start_time
        error = f"interrupted at t = {t:.6g} s"
    else:
        error = None if stop is None else str(stop)
    columns, units = {}, {}
    for inst, table in _TABLES:
        for name, (unit, _) in table.items():
            columns[f"{inst}.{name}"] = np.asarray(out[name], dtype=float)
            units[f"{inst}.{name}"] = unit
    columns["plant.pressure_in_band"] = np.asarray(pressure_in_band(request.loop, out["dp_s"], out["dp_e"]))
    order = output_names()
    return Result(np.asarray(out["time"], dtype=float), {n: columns[n] for n in order},
                  {n: units.get(n, "") for n in order}, engine=NAME, error=error, interrupted=interrupted)
