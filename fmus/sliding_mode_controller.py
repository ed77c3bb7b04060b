"""SlidingModeController: the Section V law as an FMI 2.0 co-simulation unit (thin adapter).

Inputs (reference and measured state) → ``pmarm_models.sliding_mode.control_law`` →
outputs. Coupling semantics (those of ``pmarm_models.reference``):

* dp_s, dp_e, sigma1, sigma2, k1, k2 are direct feedthrough: the law
  ``control_law(theta, dtheta, ref, params, model, direction)`` at the current inputs
  and the controller's current inflation status, cached until an input is set or the
  status changes.
* doStep(t, h) commits c = the law at the current inputs (the cached value):
  ``direction = update_direction(previous_command, c, direction)``,
  ``previous_command = c``; the direction starts at ``INITIAL_DIRECTION``, the previous
  command at (0, 0). A read after doStep without new inputs gives the law at the same
  inputs with the new status (the "jacobi" coupling of the reference).
* A law that cannot be evaluated (singular G-hat, non-finite command) logs an error, its
  outputs read as NaN, and the next doStep fails (fmi2Discard) without committing.
"""
from __future__ import annotations

import math
from typing import Any


from pmarm_models.actuation import INITIAL_DIRECTION, update_direction
from pmarm_models.errors import NonFiniteStateError
from pmarm_models.paths import JointReference
from pmarm_models.sliding_mode import control_law

from fmus import parameters
from fmus.interface import CONTROLLER
from fmus._slave import PmarmSlave


class SlidingModeController(PmarmSlave, interface=CONTROLLER, parameters=parameters.CONTROLLER_PARAMETERS):
    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        self.direction = INITIAL_DIRECTION
        self.previous = (0.0, 0.0)

    def _configure(self, params):
        return parameters.controller_from(params)  # (SlidingModeParameters, ControllerModel)

    def _reset_unit(self) -> None:
        self.direction = INITIAL_DIRECTION
        self.previous = (0.0, 0.0)

    def _evaluate(self):
        law, model = self.config
        u = self.inputs
        ref = JointReference(
            (u["theta1_ref"], u["theta2_ref"]), (u["dtheta1_ref"], u["dtheta2_ref"]), (u["ddtheta1_ref"], u["ddtheta2_ref"])
        )
        c = control_law((u["theta1"], u["theta2"]), (u["dtheta1"], u["dtheta2"]), ref, law, model, self.direction)
        if not (math.isfinite(c.dp[0]) and math.isfinite(c.dp[1])):
            raise NonFiniteStateError(f"the command (dp_s, dp_e) = ({c.dp[0]!r}, {c.dp[1]!r}) kPa is not finite")
        return {
            "dp_s": c.dp[0], "dp_e": c.dp[1],
            "sigma1": c.sigma[0], "sigma2": c.sigma[1],
            "k1": c.k[0], "k2": c.k[1],
            "P0ts_used": model.nominal.P0ts, "P0be_used": model.nominal.P0be,
        }

    def _step(self, t: float, h: float) -> None:
        out = self._evaluated()
        c = (out["dp_s"], out["dp_e"])
        self.direction = update_direction(self.previous, c, self.direction)
        self.previous = c

    def _unit_state(self):
        return {"direction": list(self.direction), "previous": list(self.previous)}

    def _restore_unit_state(self, state) -> None:
        self.direction = tuple(int(v) for v in state["direction"])
        self.previous = tuple(float(v) for v in state["previous"])
