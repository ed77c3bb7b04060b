"""Section IV (4.1)–(4.10): nominal pressures that hold the arm at an equilibrium pose.

Balancing the static torques at (θ1eq, θ2eq) with Δp = 0 and ẋ = 0 gives
P0ts = m_s P0bs + c_s (4.3)–(4.5) and P0be = m_e P0te + c_e (4.8)–(4.10), with
m_s = [F1s − K1s r_s(π/2 − θ1eq)]/Δ_s, c_s = (2 K0s r_s θ1eq + τ12/(n_s r_s))/Δ_s,
Δ_s = F1s − K1s r_s(θ1eq + π/2); m_e = [F1e − K1e r_e(π − θ2eq)]/Δ_e,
c_e = [K0e r_e(2θ2eq − π) + τ2/(n_e r_e)]/Δ_e, Δ_e = F1e − K1e r_e θ2eq.
τ12 and τ2 (4.2), (4.7) are the gravity torques f(θeq) of (A5). K in SI (the
coefficients' length unit applied).
"""
from __future__ import annotations

import math

from .actuation import ActuatorParameters, NominalPressures
from .arm import ArmParameters, gravity
from .errors import ParameterError

__all__ = ["THETA_EQ", "P0BS_PAPER", "P0TE_PAPER", "PAPER_PRINTED", "nominal_pressures"]

THETA_EQ = (-math.pi / 4, math.pi / 2)  # Section IV's equilibrium pose [rad]
P0BS_PAPER = 310.3  # chosen P0bs [kPa] (45 psi)
P0TE_PAPER = 310.3  # chosen P0te [kPa]
# What Section VI prints as the result of (4.3) and (4.8) [kPa].
PAPER_PRINTED = {"P0ts": 449.6, "P0be": 310.5}


def nominal_pressures(
    arm: ArmParameters,
    act: ActuatorParameters,
    theta_eq: tuple[float, float] = THETA_EQ,
    P0bs: float = P0BS_PAPER,
    P0te: float = P0TE_PAPER,
) -> NominalPressures:
    """P0ts from P0bs (4.3) and P0be from P0te (4.8) for equilibrium at theta_eq."""
    th1, th2 = theta_eq
    tau12, tau2 = gravity(theta_eq, arm)
    S, E = act.shoulder, act.elbow
    r_s, r_e = act.r_s, act.r_e
    K0s, K1s = S.K0 * S.scale, S.K1 * S.scale
    K0e, K1e = E.K0 * E.scale, E.K1 * E.scale
    Delta_s = S.F1 - K1s * r_s * (th1 + math.pi / 2)  # (4.5)
    Delta_e = E.F1 - K1e * r_e * th2  # (4.10)
    if Delta_s == 0 or Delta_e == 0:
        raise ParameterError(
            f"nominal pressures undefined: Delta_s = {Delta_s!r}, Delta_e = {Delta_e!r} (expected non-zero)"
        )
    m_s = (S.F1 - K1s * r_s * (math.pi / 2 - th1)) / Delta_s  # (4.4a)
    c_s = (2 * K0s * r_s * th1 + tau12 / (act.n_s * r_s)) / Delta_s  # (4.4b)
    m_e = (E.F1 - K1e * r_e * (math.pi - th2)) / Delta_e  # (4.9a)
    c_e = (K0e * r_e * (2 * th2 - math.pi) + tau2 / (act.n_e * r_e)) / Delta_e  # (4.9b)
    return NominalPressures(P0bs=P0bs, P0ts=m_s * P0bs + c_s, P0be=m_e * P0te + c_e, P0te=P0te)
