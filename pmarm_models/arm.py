"""(A1)–(A6) the two-link planar arm: dynamics, kinematics and inverse kinematics.

D(θ) θ̈ + C(θ, θ̇) θ̇ + f(θ) = τ  (A1), with D from (A3) (d12 with I2, the standard
form; the printed (A3b) drops it), C from (A4), gravity f from (A5), I_i = m_i l_ci².
Forward kinematics, the Jacobian J and its time derivative J̇, and the elbow solution
θ2 ∈ (0, π) of (A6) with atan2. θ1 shoulder, θ2 elbow (relative), angles in rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from .errors import ParameterError, WorkspaceError
from .fields import param, require
from .linalg2 import Mat2, Vec2, solve2

__all__ = [
    "ArmParameters",
    "THETA1_RANGE",
    "THETA2_RANGE",
    "inertia",
    "coriolis",
    "gravity",
    "forward_dynamics",
    "forward_kinematics",
    "jacobian",
    "jacobian_dot",
    "inverse_kinematics",
]

THETA1_RANGE = (-math.pi / 2, math.pi / 2)  # shoulder joint range [rad] (open interval)
THETA2_RANGE = (0.0, math.pi)  # elbow joint range [rad] (open interval)


@dataclass(frozen=True)
class ArmParameters:
    """The links of Fig. A1 (Section VI values).

    l1, l2: link lengths [m]; lc1, lc2: joint-to-centre-of-mass distances [m];
    m1, m2: link masses [kg]; g: gravity [m/s²].
    """

    l1: float = param(0.46, "m", "upper-arm length l1 (shoulder to elbow)", min=0.0)
    l2: float = param(0.46, "m", "forearm length l2 (elbow to end effector)", min=0.0)
    lc1: float = param(0.23, "m", "distance shoulder to the upper arm's centre of mass lc1", min=0.0)
    lc2: float = param(0.23, "m", "distance elbow to the forearm's centre of mass lc2", min=0.0)
    m1: float = param(10.0, "kg", "upper-arm mass m1", min=0.0)
    m2: float = param(10.0, "kg", "forearm mass m2", min=0.0)
    g: float = param(9.81, "m/s2", "gravitational acceleration g", min=0.0)

    def __post_init__(self) -> None:
        require(self, ("l1", "l2", "lc1", "lc2", "m1", "m2"),
                lambda v: isinstance(v, (int, float)) and v > 0 and math.isfinite(v),
                "arm parameter {name} must be a positive finite number, got {v!r}")
        if not (math.isfinite(self.g) and self.g >= 0):
            raise ParameterError(f"arm parameter g must be finite and >= 0, got {self.g!r}")

    @property
    def I1(self) -> float:
        """Link 1 inertia about its centre of mass [kg m²] (I_i = m_i l_ci²)."""
        return self.m1 * self.lc1**2

    @property
    def I2(self) -> float:
        return self.m2 * self.lc2**2

    @cached_property
    def constants(self) -> tuple[float, ...]:
        """The constant subexpressions of (A3)–(A5), computed once (see pmarm_models.kernel):
        (m1 lc1², l1² + lc2², 2 l1 lc2, I1, I2, m2, lc2², l1 lc2, d22, h0, g1, g2) with
        h = h0 sin θ2 (h0 = −m2 l1 lc2), f2 = g2 cos(θ1 + θ2) (g2 = m2 lc2 g),
        f1 = g1 cos θ1 + f2 (g1 = (m1 lc1 + m2 l1) g). Each written as in inertia(),
        coriolis() and gravity(), so the kernels' results are theirs bit for bit."""
        return (
            self.m1 * self.lc1**2,
            self.l1**2 + self.lc2**2,
            2 * self.l1 * self.lc2,
            self.I1,
            self.I2,
            self.m2,
            self.lc2**2,
            self.l1 * self.lc2,
            self.m2 * self.lc2**2 + self.I2,
            -self.m2 * self.l1 * self.lc2,
            (self.m1 * self.lc1 + self.m2 * self.l1) * self.g,
            self.m2 * self.lc2 * self.g,
        )


def inertia(theta: Vec2, p: ArmParameters) -> Mat2:
    """D(θ) (A2)–(A3) [kg m²]."""
    c2 = math.cos(theta[1])
    d11 = p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2 + 2 * p.l1 * p.lc2 * c2) + p.I1 + p.I2
    d12 = p.m2 * (p.lc2**2 + p.l1 * p.lc2 * c2) + p.I2
    d22 = p.m2 * p.lc2**2 + p.I2
    return ((d11, d12), (d12, d22))


def coriolis(theta: Vec2, dtheta: Vec2, p: ArmParameters) -> Mat2:
    """C(θ, θ̇) (A4) [kg m²/s], h = −m2 l1 lc2 sin θ2."""
    h = -p.m2 * p.l1 * p.lc2 * math.sin(theta[1])
    return ((h * dtheta[1], h * dtheta[1] + h * dtheta[0]), (-h * dtheta[0], 0.0))


def gravity(theta: Vec2, p: ArmParameters) -> Vec2:
    """f(θ) (A5) [N m]."""
    c12 = math.cos(theta[0] + theta[1])
    f2 = p.m2 * p.lc2 * p.g * c12
    f1 = (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * math.cos(theta[0]) + f2
    return (f1, f2)


def forward_dynamics(theta: Vec2, dtheta: Vec2, tau: Vec2, p: ArmParameters) -> Vec2:
    """θ̈ = D⁻¹ (τ − C θ̇ − f)  from (A1) [rad/s²]."""
    D = inertia(theta, p)
    C = coriolis(theta, dtheta, p)
    f = gravity(theta, p)
    rhs = (
        tau[0] - C[0][0] * dtheta[0] - C[0][1] * dtheta[1] - f[0],
        tau[1] - C[1][0] * dtheta[0] - C[1][1] * dtheta[1] - f[1],
    )
    return solve2(D, rhs)


def forward_kinematics(theta: Vec2, p: ArmParameters) -> Vec2:
    """End-effector position (x, y) [m]."""
    t12 = theta[0] + theta[1]
    return (
        p.l1 * math.cos(theta[0]) + p.l2 * math.cos(t12),
        p.l1 * math.sin(theta[0]) + p.l2 * math.sin(t12),
    )


def jacobian(theta: Vec2, p: ArmParameters) -> Mat2:
    """J = ∂(x, y)/∂θ [m/rad]."""
    s1, c1 = math.sin(theta[0]), math.cos(theta[0])
    s12, c12 = math.sin(theta[0] + theta[1]), math.cos(theta[0] + theta[1])
    return (
        (-p.l1 * s1 - p.l2 * s12, -p.l2 * s12),
        (p.l1 * c1 + p.l2 * c12, p.l2 * c12),
    )


def jacobian_dot(theta: Vec2, dtheta: Vec2, p: ArmParameters) -> Mat2:
    """dJ/dt along θ̇ [m/(rad s)]."""
    s1, c1 = math.sin(theta[0]), math.cos(theta[0])
    s12, c12 = math.sin(theta[0] + theta[1]), math.cos(theta[0] + theta[1])
    w1, w12 = dtheta[0], dtheta[0] + dtheta[1]
    return (
        (-p.l1 * c1 * w1 - p.l2 * c12 * w12, -p.l2 * c12 * w12),
        (-p.l1 * s1 * w1 - p.l2 * s12 * w12, -p.l2 * s12 * w12),
    )


def _at(t: float | None) -> str:
    return f" at t = {t:.6g} s" if t is not None else ""


def inverse_kinematics(x: float, y: float, p: ArmParameters, t: float | None = None) -> Vec2:
    """(A6): the elbow solution θ2 ∈ (0, π) and θ1 with atan2.

    Raises WorkspaceError naming the time and the point when (x, y) is out of reach
    or the solution lies outside the joint ranges.
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise WorkspaceError(f"path point ({x!r}, {y!r}){_at(t)} is not finite")
    c2 = (x * x + y * y - p.l1**2 - p.l2**2) / (2 * p.l1 * p.l2)
    if not (-1.0 < c2 < 1.0):
        r = math.hypot(x, y)
        raise WorkspaceError(
            f"path point ({x:.6g}, {y:.6g}) m{_at(t)} is out of reach: distance {r:.6g} m, "
            f"expected strictly between {abs(p.l1 - p.l2):.6g} and {p.l1 + p.l2:.6g} m"
        )
    theta2 = math.acos(c2)
    # θ1 = atan2(y, x) − atan2(k2, k1), combined into one atan2 so it stays in (−π, π]
    k1, k2 = p.l1 + p.l2 * math.cos(theta2), p.l2 * math.sin(theta2)
    theta1 = math.atan2(k1 * y - k2 * x, k1 * x + k2 * y)
    if not (THETA1_RANGE[0] < theta1 < THETA1_RANGE[1]):
        raise WorkspaceError(
            f"path point ({x:.6g}, {y:.6g}) m{_at(t)} needs shoulder angle {theta1:.6g} rad, "
            f"outside the joint range (-pi/2, pi/2)"
        )
    return (theta1, theta2)
