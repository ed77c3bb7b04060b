"""The PM-arm plant of pmarm_models.plant for a batch of samples: (A1) driven by
(3.1)–(3.5), integrated with classical RK4 under a held command.

The state is a tuple of four arrays (θ1, θ2, θ̇1, θ̇2), one entry per sample. Under a
held Δp and inflation status, F(P), B(P) and K(P) do not change over the step:
:meth:`Plant.held` computes them once (the scalar plant recomputes the same values at
every RK4 stage). Non-finite states are not raised here; the loop checks the state
after each step (a non-finite stage makes every later stage and the result non-finite).
"""
from __future__ import annotations

from dataclasses import dataclass

from pmarm_models.actuation import NominalPressures
from pmarm_models.plant import PlantModel

from .kernels import (
    Actuator,
    Arm,
    Trig,
    clamp_pressures,
    contractions,
    forward_dynamics,
    group_terms,
    pressures,
    torques_from_terms,
    trig,
)

__all__ = ["Plant"]


@dataclass(frozen=True)
class Plant:
    """The actual arms: links and per-sample masses, per-sample muscles, nominal pressures."""

    arm: Arm
    act: Actuator
    nominal: NominalPressures
    clamp: bool = False

    @classmethod
    def of(cls, p: PlantModel) -> "Plant":
        """One scalar plant (for tests: the same arrays code on a single plant)."""
        return cls(Arm.of(p.arm), Actuator.of(p.act), p.nominal, p.clamp)

    def applied_pressures(self, dp):
        P = pressures(self.nominal, dp)
        return clamp_pressures(P) if self.clamp else P

    def held(self, dp, direction):
        """The muscles' (F, B, K) under Δp held with ``direction`` (for :meth:`derivatives`)."""
        return group_terms(self.applied_pressures(dp), direction, self.act)

    def derivatives(self, s, terms, tr: Trig | None = None):
        """ds/dt with the held muscle ``terms``; ``tr``: trig of s if computed."""
        theta, dtheta = (s[0], s[1]), (s[2], s[3])
        tr = tr or trig(theta)
        x, dx = contractions(theta, dtheta, self.act)
        tau = torques_from_terms(terms, x, dx, self.act)
        dd0, dd1 = forward_dynamics(theta, dtheta, tau, self.arm, tr)
        return (s[2], s[3], dd0, dd1)

    def step(self, s, terms, h: float, substeps: int = 1, tr: Trig | None = None):
        """State after h [s] by ``substeps`` classical RK4 steps (PlantModel.step);
        ``tr``: trig of the initial state if computed."""
        dt = h / substeps
        half, sixth = 0.5 * dt, dt / 6.0  # as the scalar code groups 0.5 * dt * k, dt / 6.0 * (...)
        f = self.derivatives
        for i in range(substeps):
            k1 = f(s, terms, tr if i == 0 else None)
            k2 = f(tuple(si + half * ki for si, ki in zip(s, k1)), terms)
            k3 = f(tuple(si + half * ki for si, ki in zip(s, k2)), terms)
            k4 = f(tuple(si + dt * ki for si, ki in zip(s, k3)), terms)
            s = tuple(si + sixth * (a + 2 * b + 2 * c + d) for si, a, b, c, d in zip(s, k1, k2, k3, k4))
        return s
