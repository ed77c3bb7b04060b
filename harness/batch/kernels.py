"""The muscles, the pulleys and the arm of pmarm_models, vectorized over samples.

Each function mirrors the scalar function of the same name in ``pmarm_models``
(muscle (2.5), actuation (3.1)–(3.10), arm (A1)–(A5)) operation by operation: the same
sub-expressions in the same order, so that numpy's IEEE arithmetic rounds exactly as
Python's floats do (tests/test_batch_kernels.py proves the equality on random inputs).
Where the scalar code multiplies by an exact zero (the 0.0 entry of C, the zero
right-hand sides that build the columns of G), the term is left out: it changes at most
the sign of a zero. Quantities that do not depend on the state (m1 lc1², the gravity
factors, F(P), K(P), B(P) under a held command) are computed once with the scalar
code's own expressions.

Arrays hold one entry per sample (shape (n,)); any parameter may also be a Python float
(the controller's model is one plant for all samples). Angles θ = (θ1, θ2) [rad],
rates θ̇ [rad/s], pressures [kPa], directions (shoulder, elbow) of ±1 as in
:mod:`pmarm_models.actuation`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pmarm_models.actuation import ActuatorParameters, NominalPressures
from pmarm_models.arm import ArmParameters
from pmarm_models.muscle import COEFFICIENT_NAMES, P_MAX_KPA, P_MIN_KPA, MuscleCoefficients

__all__ = [
    "Muscles",
    "Arm",
    "Actuator",
    "Trig",
    "trig",
    "update_direction",
    "contractions",
    "pressures",
    "clamp_pressures",
    "force_terms",
    "muscle_force",
    "group_terms",
    "torques_from_terms",
    "joint_torques",
    "affine_torques",
    "inertia",
    "coriolis",
    "gravity",
    "solve2",
    "forward_dynamics",
    "drift_and_gain",
]

HALF_PI = math.pi / 2


@dataclass(frozen=True)
class Muscles:
    """One matched group's coefficients of (2.2)–(2.4) per sample (arrays or floats).

    scale: metres per coefficient length unit (MuscleCoefficients.scale), one value.
    """

    F0: np.ndarray | float
    F1: np.ndarray | float
    K0: np.ndarray | float
    K1: np.ndarray | float
    B0i: np.ndarray | float
    B1i: np.ndarray | float
    B0d: np.ndarray | float
    B1d: np.ndarray | float
    scale: float = 1.0

    @classmethod
    def of(cls, c: MuscleCoefficients) -> "Muscles":
        """The scalar coefficients ``c`` (one group for every sample)."""
        return cls(**c.numbers(), scale=c.scale)

    @classmethod
    def from_columns(cls, block: np.ndarray, scale: float) -> "Muscles":
        """From an (n, 8) block in MuscleCoefficients order (F0 F1 K0 K1 B0i B1i B0d B1d)."""
        block = np.asarray(block, dtype=float)
        return cls(*(np.ascontiguousarray(block[:, j]) for j in range(len(COEFFICIENT_NAMES))), scale=float(scale))

    def K1_si(self):
        return self._si(self.K1)

    def B1_si(self, inflating):
        return self._si(np.where(inflating, self.B1i, self.B1d))

    def _si(self, v):
        return v if self.scale == 1.0 else v * self.scale  # x * 1.0 == x exactly


@dataclass(frozen=True)
class Arm:
    """ArmParameters with per-sample masses, and the state-independent sub-expressions
    of inertia, coriolis and gravity, each written as the scalar code writes it."""

    l1: float
    l2: float
    lc1: float
    lc2: float
    m1: np.ndarray | float
    m2: np.ndarray | float
    g: float

    @classmethod
    def of(cls, p: ArmParameters, m1=None, m2=None) -> "Arm":
        """``p``'s links, with masses ``m1``, ``m2`` (arrays) instead of p's if given."""
        return cls(p.l1, p.l2, p.lc1, p.lc2, p.m1 if m1 is None else m1, p.m2 if m2 is None else m2, p.g)

    def __post_init__(self) -> None:
        m1, m2, l1, lc1, lc2, g = self.m1, self.m2, self.l1, self.lc1, self.lc2, self.g
        I1, I2 = m1 * lc1**2, m2 * lc2**2  # ArmParameters.I1, I2
        derived = {
            "I1": I1,
            "I2": I2,
            "d11_m1": m1 * lc1**2,  # d11 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 c2) + I1 + I2
            "d11_L": l1**2 + lc2**2,
            "d11_c": 2 * l1 * lc2,
            "lc2_sq": lc2**2,  # d12 = m2 (lc2² + l1 lc2 c2) + I2
            "l1_lc2": l1 * lc2,
            "d22": m2 * lc2**2 + I2,
            "h_s": -m2 * l1 * lc2,  # h = −m2 l1 lc2 sin θ2
            "f1_c": (m1 * lc1 + m2 * l1) * g,  # f1 = (m1 lc1 + m2 l1) g cos θ1 + f2
            "f2_c": m2 * lc2 * g,  # f2 = m2 lc2 g cos(θ1 + θ2)
        }
        for k, v in derived.items():
            object.__setattr__(self, k, v)


@dataclass(frozen=True)
class Actuator:
    """ActuatorParameters with per-sample muscle groups."""

    n_s: int
    n_e: int
    r_s: float
    r_e: float
    shoulder: Muscles
    elbow: Muscles

    @classmethod
    def of(cls, a: ActuatorParameters, shoulder: Muscles | None = None, elbow: Muscles | None = None) -> "Actuator":
        return cls(
            a.n_s, a.n_e, a.r_s, a.r_e,
            Muscles.of(a.shoulder) if shoulder is None else shoulder,
            Muscles.of(a.elbow) if elbow is None else elbow,
        )


class Trig(NamedTuple):
    """The trigonometry of one state: cos θ1, cos θ2, sin θ2, cos(θ1 + θ2)."""

    c1: np.ndarray
    c2: np.ndarray
    s2: np.ndarray
    c12: np.ndarray


def trig(theta) -> Trig:
    return Trig(np.cos(theta[0]), np.cos(theta[1]), np.sin(theta[1]), np.cos(theta[0] + theta[1]))


def update_direction(previous_dp, dp, direction):
    """actuation.update_direction per sample: +1 where Δp rose, −1 where it fell, else
    kept (also where a comparison with nan is false both ways, as in the scalar code)."""

    def one(prev, new, d):
        out = (new > prev).view(np.int8) - (new < prev).view(np.int8)  # +1, −1 or 0 (int8)
        np.copyto(out, d, where=out == 0)
        return out

    return (one(previous_dp[0], dp[0], direction[0]), one(previous_dp[1], dp[1], direction[1]))


def _up(direction):
    """(shoulder, elbow) bicep-inflating flags as numpy booleans (``~`` negates them)."""
    return np.asarray(direction[0]) > 0, np.asarray(direction[1]) > 0


def contractions(theta, dtheta, act: Actuator):
    """((x_ts, x_bs, x_te, x_be), (ẋ_ts, ẋ_bs, ẋ_te, ẋ_be)) [m], [m/s]  (3.2)–(3.3)."""
    r_s, r_e = act.r_s, act.r_e
    x = (r_s * (theta[0] + HALF_PI), r_s * (HALF_PI - theta[0]), r_e * (math.pi - theta[1]), r_e * theta[1])
    dx_ts, dx_be = r_s * dtheta[0], r_e * dtheta[1]
    return x, (dx_ts, -dx_ts, -dx_be, dx_be)  # (−r) ω == −(r ω) exactly


def pressures(nominal: NominalPressures, dp):
    """(P_bs, P_ts, P_be, P_te) [kPa]  (3.4)–(3.5)."""
    return (nominal.P0bs + dp[0], nominal.P0ts - dp[0], nominal.P0be + dp[1], nominal.P0te - dp[1])


def clamp_pressures(P):
    return tuple(np.minimum(np.maximum(p, P_MIN_KPA), P_MAX_KPA) for p in P)


def force_terms(c: Muscles, P, inflating):
    """(F(P), B(P), K(P)) of (2.2)–(2.4) in SI for one muscle of group ``c``."""
    F = c.F0 + c.F1 * P
    B = c._si(np.where(inflating, c.B0i + c.B1i * P, c.B0d + c.B1d * P))
    K = c._si(c.K0 + c.K1 * P)
    return F, B, K


def muscle_force(c: Muscles, P, x, dx, inflating):
    """φ = F(P) − B(P) ẋ − K(P) x  (2.5) [N]."""
    F, B, K = force_terms(c, P, inflating)
    return F - B * dx - K * x


def group_terms(P, direction, act: Actuator):
    """force_terms of (ts, bs, be, te) at pressures P = (bs, ts, be, te) and the
    inflation the directions imply (the bicep inflates iff its direction is +1)."""
    P_bs, P_ts, P_be, P_te = P
    s_up, e_up = _up(direction)
    S, E = act.shoulder, act.elbow
    return (
        force_terms(S, P_ts, ~s_up),
        force_terms(S, P_bs, s_up),
        force_terms(E, P_be, e_up),
        force_terms(E, P_te, ~e_up),
    )


def torques_from_terms(terms, x, dx, act: Actuator):
    """(τ_s, τ_e) of (3.1) from group_terms and the contractions."""
    (x_ts, x_bs, x_te, x_be), (dx_ts, dx_bs, dx_te, dx_be) = x, dx
    (Fts, Bts, Kts), (Fbs, Bbs, Kbs), (Fbe, Bbe, Kbe), (Fte, Bte, Kte) = terms
    phi_ts = Fts - Bts * dx_ts - Kts * x_ts
    phi_bs = Fbs - Bbs * dx_bs - Kbs * x_bs
    phi_be = Fbe - Bbe * dx_be - Kbe * x_be
    phi_te = Fte - Bte * dx_te - Kte * x_te
    return (act.n_s * (phi_ts - phi_bs) * act.r_s, act.n_e * (phi_be - phi_te) * act.r_e)


def joint_torques(theta, dtheta, P, direction, act: Actuator):
    """(τ_s, τ_e) [N m] from (3.1) evaluated directly at pressures P = (bs, ts, be, te)."""
    x, dx = contractions(theta, dtheta, act)
    return torques_from_terms(group_terms(P, direction, act), x, dx, act)


def affine_torques(theta, dtheta, nominal: NominalPressures, direction, act: Actuator, cx=None):
    """(τ0, τ1) of (3.6); ``cx``: the contractions of (θ, θ̇) if already computed."""
    x, dx = cx or contractions(theta, dtheta, act)
    tau0 = torques_from_terms(group_terms(pressures(nominal, (0.0, 0.0)), direction, act), x, dx, act)
    (x_ts, x_bs, x_te, x_be), (dx_ts, dx_bs, dx_te, dx_be) = x, dx
    s_up, e_up = _up(direction)
    S, E = act.shoulder, act.elbow
    tau1s = -act.n_s * act.r_s * (
        2 * S.F1 - S.K1_si() * (x_ts + x_bs) - S.B1_si(~s_up) * dx_ts - S.B1_si(s_up) * dx_bs
    )
    tau1e = act.n_e * act.r_e * (
        2 * E.F1 - E.K1_si() * (x_be + x_te) - E.B1_si(e_up) * dx_be - E.B1_si(~e_up) * dx_te
    )
    return tau0, (tau1s, tau1e)


def inertia(theta, p: Arm, tr: Trig | None = None):
    """D(θ) (A2)–(A3) [kg m²] as (d11, d12, d22) (D is symmetric)."""
    c2 = np.cos(theta[1]) if tr is None else tr.c2
    d11 = p.d11_m1 + p.m2 * (p.d11_L + p.d11_c * c2) + p.I1 + p.I2
    d12 = p.m2 * (p.lc2_sq + p.l1_lc2 * c2) + p.I2
    return d11, d12, p.d22


def coriolis(theta, dtheta, p: Arm, tr: Trig | None = None):
    """C(θ, θ̇) (A4) as (C00, C01, C10); C11 = 0."""
    s2 = np.sin(theta[1]) if tr is None else tr.s2
    h = p.h_s * s2
    C00, hw1 = h * dtheta[1], h * dtheta[0]
    return C00, C00 + hw1, -hw1


def gravity(theta, p: Arm, tr: Trig | None = None):
    """f(θ) (A5) [N m]."""
    tr = tr or trig(theta)
    f2 = p.f2_c * tr.c12
    return p.f1_c * tr.c1 + f2, f2


def solve2(M, b):
    """x with M x = b for M = ((M00, M01), (M10, M11)), Cramer's rule as linalg2.solve2;
    returns (x0, x1, det). A zero det gives inf/nan: the caller masks it."""
    (M00, M01), (M10, M11) = M
    d = M00 * M11 - M01 * M10
    return (b[0] * M11 - M01 * b[1]) / d, (M00 * b[1] - b[0] * M10) / d, d


def forward_dynamics(theta, dtheta, tau, p: Arm, tr: Trig | None = None):
    """θ̈ = D⁻¹ (τ − C θ̇ − f)  from (A1) [rad/s²]."""
    tr = tr or trig(theta)
    d11, d12, d22 = inertia(theta, p, tr)
    C00, C01, C10 = coriolis(theta, dtheta, p, tr)
    f0, f1 = gravity(theta, p, tr)
    rhs0 = tau[0] - C00 * dtheta[0] - C01 * dtheta[1] - f0
    rhs1 = tau[1] - C10 * dtheta[0] - f1
    x0, x1, _ = solve2(((d11, d12), (d12, d22)), (rhs0, rhs1))
    return x0, x1


def drift_and_gain(theta, dtheta, arm: Arm, act: Actuator, nominal: NominalPressures, direction, tr=None, cx=None):
    """(a, G) of (3.8)–(3.10): θ̈ = a + G Δp; G = ((G00, G01), (G10, G11))."""
    tr = tr or trig(theta)
    tau0, tau1 = affine_torques(theta, dtheta, nominal, direction, act, cx)
    d11, d12, d22 = inertia(theta, arm, tr)
    C00, C01, C10 = coriolis(theta, dtheta, arm, tr)
    f0, f1 = gravity(theta, arm, tr)
    rhs0 = -C00 * dtheta[0] - C01 * dtheta[1] - f0 + tau0[0]
    rhs1 = -C10 * dtheta[0] - f1 + tau0[1]
    a0, a1, det = solve2(((d11, d12), (d12, d22)), (rhs0, rhs1))
    # the columns of D⁻¹ diag(τ1): linalg2.solve2 with right-hand sides (τ1s, 0), (0, τ1e)
    G = ((tau1[0] * d22 / det, -(d12 * tau1[1]) / det), (-(tau1[0] * d12) / det, d11 * tau1[1] / det))
    return (a0, a1), G
