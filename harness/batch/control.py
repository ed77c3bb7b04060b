"""The sliding-mode law (5.3)–(5.11) of pmarm_models.sliding_mode, vectorized over samples.

Operation by operation as the scalar ``control_law``; â and Ĝ from the controller's
model (:class:`Model`: usually one scalar model for every sample, the ideal one) and
each sample's own inflation status. Instead of raising on a singular Ĝ, the result
carries det Ĝ: the loop masks the samples where it is 0.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pmarm_models.actuation import NominalPressures
from pmarm_models.sliding_mode import ControllerModel, JointReference, SlidingModeParameters

from .kernels import Actuator, Arm, Trig, drift_and_gain, solve2

__all__ = ["Model", "ControlOutput", "sat", "sliding_variables", "bound_gains", "control_law"]


class Model(NamedTuple):
    """What the controller believes (ControllerModel with array-capable parameters)."""

    arm: Arm
    act: Actuator
    nominal: NominalPressures

    @classmethod
    def of(cls, m: ControllerModel) -> "Model":
        return cls(Arm.of(m.arm), Actuator.of(m.act), m.nominal)


class ControlOutput(NamedTuple):
    """Δp [kPa], σ [rad/s], gains k [rad/s²], tracking error θ̃ [rad], and det Ĝ."""

    dp: tuple
    sigma: tuple
    k: tuple
    error: tuple
    det: np.ndarray


def sat(y):
    """(5.11): y for |y| ≤ 1, sgn(y) otherwise (nan stays nan)."""
    return np.minimum(np.maximum(y, -1.0), 1.0)


def sliding_variables(theta, dtheta, ref: JointReference, mu):
    """(θ̃, θ̃̇, σ) with σ_i = θ̃̇_i + μ_i θ̃_i (5.3)."""
    e = (theta[0] - ref.theta[0], theta[1] - ref.theta[1])
    de = (dtheta[0] - ref.dtheta[0], dtheta[1] - ref.dtheta[1])
    sigma = (de[0] + mu[0] * e[0], de[1] + mu[1] * e[1])
    return e, de, sigma


def bound_gains(ddtheta_r, a_hat, p: SlidingModeParameters):
    """[k1, k2] solving (5.9) as sliding_mode.bound_gains."""
    d = p.delta
    u = (np.abs(ddtheta_r[0] - a_hat[0]), np.abs(ddtheta_r[1] - a_hat[1]))
    rhs = (
        p.A1 + d[0][0] * u[0] + d[0][1] * u[1] + p.eta1,
        p.A2 + d[1][0] * u[0] + d[1][1] * u[1] + p.eta2,
    )
    M = ((1 - d[0][0], -d[0][1]), (-d[1][0], 1 - d[1][1]))
    k0, k1, _ = solve2(M, rhs)
    return k0, k1


def control_law(
    theta,
    dtheta,
    ref: JointReference,
    p: SlidingModeParameters,
    model: Model,
    direction,
    tr: Trig | None = None,
    cx=None,
) -> ControlOutput:
    """Δp of (5.10) per sample; ``tr``, ``cx``: trig and contractions of θ if computed."""
    e, de, sigma = sliding_variables(theta, dtheta, ref, p.mu)
    ddtheta_r = (ref.ddtheta[0] - p.mu1 * de[0], ref.ddtheta[1] - p.mu2 * de[1])
    a_hat, G_hat = drift_and_gain(theta, dtheta, model.arm, model.act, model.nominal, direction, tr, cx)
    k = bound_gains(ddtheta_r, a_hat, p) if p.gain_mode == "bound" else (p.k1, p.k2)
    v = (
        ddtheta_r[0] - a_hat[0] - k[0] * sat(sigma[0] / p.Gamma1),
        ddtheta_r[1] - a_hat[1] - k[1] * sat(sigma[1] / p.Gamma2),
    )
    dp0, dp1, det = solve2(G_hat, v)
    return ControlOutput(dp=(dp0, dp1), sigma=sigma, k=k, error=e, det=det)
