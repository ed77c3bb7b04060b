"""The PM-arm plant: (A1) driven by (3.1)–(3.5), integrated with classical RK4.

State s = (θ1, θ2, θ̇1, θ̇2). Over one communication step the commanded Δp is held
(zero-order hold) and the step is split into ``substeps`` RK4 steps. The muscles'
inflation status changes only when the command changes (actuation's docstring).
With ``clamp`` the pressures are limited to the model's band, as a real valve would;
without it (default, the paper's model) they pass unchanged and are only flagged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .actuation import (
    ActuatorParameters,
    Direction,
    NominalPressures,
    clamp_pressures,
    joint_torques,
    pressures,
)
from .arm import ArmParameters, forward_dynamics, forward_kinematics
from .errors import NonFiniteStateError
from .linalg2 import Vec2
from .muscle import P_MAX_KPA, P_MIN_KPA

__all__ = ["State", "PlantModel", "PlantOutputs", "in_band", "MAX_INTERNAL_STEP", "rk4_substeps"]

#: The longest RK4 step [s] the plant takes: a communication step h is split into at
#: least ceil(h / MAX_INTERNAL_STEP) steps, so every h a host chooses is integrated accurately.
MAX_INTERNAL_STEP = 0.01

State = tuple[float, float, float, float]  # θ1 [rad], θ2 [rad], θ̇1 [rad/s], θ̇2 [rad/s]


def in_band(P) -> bool:
    """True when every pressure lies in [206.844, 620.532] kPa."""
    return all(P_MIN_KPA <= p <= P_MAX_KPA for p in P)


@dataclass(frozen=True)
class PlantOutputs:
    """Everything the plant reports at one instant."""

    x: float  # end effector [m]
    y: float
    P: tuple[float, float, float, float]  # applied (bs, ts, be, te) [kPa]
    tau: Vec2  # (τ_s, τ_e) [N m]
    in_band: bool  # commanded pressures inside the valid band


@dataclass(frozen=True)
class PlantModel:
    """The actual arm: its links, its muscles, the nominal pressures and the valve."""

    arm: ArmParameters
    act: ActuatorParameters
    nominal: NominalPressures
    clamp: bool = False

    def applied_pressures(self, dp: Vec2) -> tuple[float, float, float, float]:
        P = pressures(self.nominal, dp)
        return clamp_pressures(P) if self.clamp else P

    def derivatives(self, s: State, dp: Vec2, direction: Direction) -> State:
        """ds/dt with Δp held."""
        theta, dtheta = (s[0], s[1]), (s[2], s[3])
        tau = joint_torques(theta, dtheta, self.applied_pressures(dp), direction, self.act)
        dd = forward_dynamics(theta, dtheta, tau, self.arm)
        return (s[2], s[3], dd[0], dd[1])

    def step(self, s: State, dp: Vec2, direction: Direction, h: float, substeps: int = 1) -> State:
        """State after h [s] with Δp held, by ``substeps`` classical RK4 steps."""
        dt = h / substeps

        def f(state: State, dp: Vec2, direction: Direction) -> State:
            if not all(math.isfinite(v) for v in state):
                raise NonFiniteStateError(f"the plant state became non-finite: {state}")
            return self.derivatives(state, dp, direction)

        for _ in range(substeps):
            k1 = f(s, dp, direction)
            s2 = tuple(si + 0.5 * dt * ki for si, ki in zip(s, k1))
            k2 = f(s2, dp, direction)
            s3 = tuple(si + 0.5 * dt * ki for si, ki in zip(s, k2))
            k3 = f(s3, dp, direction)
            s4 = tuple(si + dt * ki for si, ki in zip(s, k3))
            k4 = f(s4, dp, direction)
            s = tuple(si + dt / 6.0 * (a + 2 * b + 2 * c + d) for si, a, b, c, d in zip(s, k1, k2, k3, k4))
        if not all(math.isfinite(v) for v in s):
            raise NonFiniteStateError(f"the plant state became non-finite: {s}")
        return s  # type: ignore[return-value]

    def outputs(self, s: State, dp: Vec2, direction: Direction) -> PlantOutputs:
        """Position, applied pressures, torques and band flag at state s under Δp."""
        theta, dtheta = (s[0], s[1]), (s[2], s[3])
        P_cmd = pressures(self.nominal, dp)
        P = clamp_pressures(P_cmd) if self.clamp else P_cmd
        tau = joint_torques(theta, dtheta, P, direction, self.act)
        x, y = forward_kinematics(theta, self.arm)
        return PlantOutputs(x=x, y=y, P=P, tau=tau, in_band=in_band(P_cmd))


def rk4_substeps(h: float, substeps: int, max_step: float = MAX_INTERNAL_STEP) -> int:
    """RK4 steps for a communication step h [s]: ``substeps``, or more so that none exceeds
    ``max_step`` [s] (h = k * max_step up to rounding gives k)."""
    return max(substeps, math.ceil(h / max_step * (1.0 - 1e-9)))
