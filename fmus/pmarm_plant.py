"""PMArmPlant: the pneumatic-muscle arm as an FMI 2.0 co-simulation unit (thin adapter).

Inputs dp_s, dp_e [kPa] → ``pmarm_models.plant.PlantModel`` → outputs. Coupling
semantics (those of ``pmarm_models.reference``):

* theta1, theta2, dtheta1, dtheta2 are the state (no direct feedthrough); x, y follow
  from the state.
* P_bs, P_ts, P_be, P_te, tau_s, tau_e and pressure_in_band are direct feedthrough of
  the current dp_s, dp_e: ``PlantModel.outputs(state, dp, d)`` with
  ``d = update_direction(previous_applied, dp, direction)`` evaluated, not committed.
* doStep(t, h): ``direction = update_direction(previous_applied, dp, direction)``,
  ``previous_applied = dp``, ``state = PlantModel.step(state, dp, direction, h, n)`` with
  ``n = rk4_substeps(h, substeps, max_internal_step)``: no RK4 step is longer than
  max_internal_step (default 0.01 s), whatever h the host chooses.
  The direction starts at ``INITIAL_DIRECTION``, previous_applied at (0, 0).
* Commanded pressures outside [206.844, 620.532] kPa: pressure_in_band is false and the
  log gets one warning per excursion (at the step where it starts); with
  ``clamp_pressures`` the applied pressures are limited to the band.
* A doStep that would take more than ``MAX_RK4_STEPS_PER_DOSTEP`` RK4 steps is refused
  (fmi2Error, nothing done), so that no host waits hours for one call.
* A non-finite input or state fails the step (fmi2Discard, error logged with the time);
  the unit stays at the step's start.
"""
from __future__ import annotations

import math
from typing import Any

from pythonfmu.enums import Fmi2Status

from pmarm_models.actuation import INITIAL_DIRECTION, pressures, update_direction
from pmarm_models.arm import forward_kinematics
from pmarm_models.errors import NonFiniteStateError
from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA
from pmarm_models.plant import in_band, rk4_substeps

from fmus import parameters
from fmus.interface import PLANT
from fmus._slave import PmarmSlave

_PRESSURES = ("P_bs", "P_ts", "P_be", "P_te")
#: The most RK4 steps one doStep may take (~10 s of work here): a longer step is refused
MAX_RK4_STEPS_PER_DOSTEP = 1_000_000


class PMArmPlant(PmarmSlave, interface=PLANT, parameters=parameters.PLANT_PARAMETERS):
    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        self.s = tuple(float(self.params[f"{n}_0"]) for n in ("theta1", "theta2", "dtheta1", "dtheta2"))
        self.direction = INITIAL_DIRECTION
        self.previous = (0.0, 0.0)
        self.excursion = False

    def _configure(self, params):
        # (PlantModel, initial state, substeps, max_internal_step)
        return (*parameters.plant_from(params), float(params["max_internal_step"]))

    def _reset_unit(self) -> None:
        self.s = self.config[1]
        self.direction = INITIAL_DIRECTION
        self.previous = (0.0, 0.0)
        self.excursion = False

    def _dp(self) -> tuple[float, float]:
        return (self.inputs["dp_s"], self.inputs["dp_e"])

    def _evaluate(self):
        model = self.config[0]
        s, dp = self.s, self._dp()
        y = model.outputs(s, dp, update_direction(self.previous, dp, self.direction))
        return {
            "theta1": s[0], "theta2": s[1], "dtheta1": s[2], "dtheta2": s[3],
            "x": y.x, "y": y.y,
            "P_bs": y.P[0], "P_ts": y.P[1], "P_be": y.P[2], "P_te": y.P[3],
            "tau_s": y.tau[0], "tau_e": y.tau[1],
            "pressure_in_band": y.in_band,
            "P0ts_used": model.nominal.P0ts, "P0be_used": model.nominal.P0be,
        }

    def _evaluate_state(self):
        model, s = self.config[0], self.s
        x, y = forward_kinematics((s[0], s[1]), model.arm)
        return {
            "theta1": s[0], "theta2": s[1], "dtheta1": s[2], "dtheta2": s[3], "x": x, "y": y,
            "P0ts_used": model.nominal.P0ts, "P0be_used": model.nominal.P0be,
        }

    def _step_limit(self, h: float) -> str | None:
        _, _, substeps, max_step = self.config
        n = rk4_substeps(h, substeps, max_step)
        if n > MAX_RK4_STEPS_PER_DOSTEP:
            return (f"it would take {n} RK4 steps (max_internal_step = {max_step:.6g} s, substeps = {substeps}), "
                    f"more than the {MAX_RK4_STEPS_PER_DOSTEP} one doStep may take: use shorter communication steps")
        return None

    def _step(self, t: float, h: float) -> None:
        model, _, substeps, max_step = self.config
        dp = self._dp()
        if not (math.isfinite(dp[0]) and math.isfinite(dp[1])):
            raise NonFiniteStateError(f"the input (dp_s, dp_e) = ({dp[0]!r}, {dp[1]!r}) kPa is not finite")
        direction = update_direction(self.previous, dp, self.direction)
        s = model.step(self.s, dp, direction, h, rk4_substeps(h, substeps, max_step))
        self.s, self.direction, self.previous = s, direction, dp
        self._flag_band(model, dp, t)

    def _flag_band(self, model, dp, t: float) -> None:
        """One warning when the commanded pressures leave the band, one note when they return."""
        P = pressures(model.nominal, dp)
        if in_band(P):
            if self.excursion:
                self._log(Fmi2Status.ok, f"the commanded pressures are back in the valid band from t = {t:.6g} s")
                self.excursion = False
        elif not self.excursion:
            outside = ", ".join(f"{n} = {p:.6g} kPa" for n, p in zip(_PRESSURES, P) if not P_MIN_KPA <= p <= P_MAX_KPA)
            what = "clamped to the band" if model.clamp else "applied unclamped: the muscle model is outside its validity"
            self._warning(f"from t = {t:.6g} s the commanded pressures leave the valid band "
                          f"[{P_MIN_KPA}, {P_MAX_KPA}] kPa: {outside} ({what})")
            self.excursion = True

    def _unit_state(self):
        return {"s": list(self.s), "direction": list(self.direction), "previous": list(self.previous),
                "excursion": self.excursion}

    def _restore_unit_state(self, state) -> None:
        self.s = tuple(float(v) for v in state["s"])
        self.direction = tuple(int(v) for v in state["direction"])
        self.previous = tuple(float(v) for v in state["previous"])
        self.excursion = bool(state["excursion"])
