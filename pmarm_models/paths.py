"""Section VI paths (6.2), (6.4), (6.5), sampled paths, and joint references via (A6).

Each path gives p(t) = (x, y), ṗ and p̈ analytically. A sampled path interpolates
(t, x, y) with a natural C2 cubic spline (continuous acceleration). Joint references:
θ* from the inverse kinematics (A6), θ̇* = J⁻¹ ṗ, θ̈* = J⁻¹ (p̈ − J̇ θ̇*).
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

from .arm import ArmParameters, inverse_kinematics
from .errors import ParameterError, WorkspaceError
from .linalg2 import Vec2

__all__ = [
    "JointReference",
    "PATH_KINDS",
    "PathPoint",
    "DesiredPath",
    "SplinePath",
    "LinePath",
    "CirclePath",
    "SampledPath",
    "OffsetPath",
    "make_path",
    "joint_reference",
]

PATH_KINDS = ("spline", "line", "circle")
_W = 0.4 * math.pi  # angular frequency of the paper's paths [rad/s]


@dataclass(frozen=True)
class JointReference:
    """θ*, θ̇*, θ̈* [rad, rad/s, rad/s²]."""

    theta: Vec2
    dtheta: Vec2
    ddtheta: Vec2


@dataclass(frozen=True)
class PathPoint:
    """Position [m], velocity [m/s], acceleration [m/s²] of the end effector."""

    x: float
    y: float
    dx: float
    dy: float
    ddx: float
    ddy: float


class DesiredPath:
    """A desired end-effector path p(t)."""

    kind = "path"

    def point(self, t: float) -> PathPoint:  # pragma: no cover - interface
        raise NotImplementedError


def _vertical_sine(t: float) -> tuple[float, float, float]:
    """y of (6.2b)/(6.4b) and its derivatives: 0.39624 + 0.24384 sin(0.4πt − π/2)."""
    a = _W * t - math.pi / 2
    A = 0.24384
    return 0.39624 + A * math.sin(a), A * _W * math.cos(a), -A * _W * _W * math.sin(a)


class SplinePath(DesiredPath):
    """(6.2) sinusoidal spline: x = 0.1524 + 0.1219 t, y as (6.2b)."""

    kind = "spline"

    def point(self, t: float) -> PathPoint:
        y, dy, ddy = _vertical_sine(t)
        return PathPoint(0.1524 + 0.1219 * t, y, 0.1219, dy, 0.0, ddy)


class LinePath(DesiredPath):
    """(6.4) vertical line: x = 0.6096, y as (6.4b)."""

    kind = "line"

    def point(self, t: float) -> PathPoint:
        y, dy, ddy = _vertical_sine(t)
        return PathPoint(0.6096, y, 0.0, dy, 0.0, ddy)


class CirclePath(DesiredPath):
    """(6.5) circle: x = 0.36576 + 0.3048 sin(0.4πt − 0.7754), y = 0.36576 + 0.3048 cos(0.4πt + 2.3462)."""

    kind = "circle"

    def point(self, t: float) -> PathPoint:
        R, c = 0.3048, 0.36576
        ax, ay = _W * t - 0.7754, _W * t + 2.3462
        return PathPoint(
            c + R * math.sin(ax),
            c + R * math.cos(ay),
            R * _W * math.cos(ax),
            -R * _W * math.sin(ay),
            -R * _W * _W * math.sin(ax),
            -R * _W * _W * math.cos(ay),
        )


class _NaturalSpline:
    """Natural cubic spline through (t_i, v_i): C2, zero second derivative at the ends."""

    def __init__(self, t: list[float], v: list[float]):
        n = len(t)
        h = [t[i + 1] - t[i] for i in range(n - 1)]
        # tridiagonal system for the second derivatives M_1..M_{n-2} (Thomas algorithm)
        M = [0.0] * n
        if n > 2:
            a = [h[i - 1] for i in range(1, n - 1)]
            b = [2 * (h[i - 1] + h[i]) for i in range(1, n - 1)]
            c = [h[i] for i in range(1, n - 1)]
            d = [6 * ((v[i + 1] - v[i]) / h[i] - (v[i] - v[i - 1]) / h[i - 1]) for i in range(1, n - 1)]
            m = len(b)
            for i in range(1, m):
                w = a[i] / b[i - 1]
                b[i] -= w * c[i - 1]
                d[i] -= w * d[i - 1]
            sol = [0.0] * m
            sol[-1] = d[-1] / b[-1]
            for i in range(m - 2, -1, -1):
                sol[i] = (d[i] - c[i] * sol[i + 1]) / b[i]
            M[1 : n - 1] = sol
        self.t, self.v, self.h, self.M = t, v, h, M

    def __call__(self, t: float) -> tuple[float, float, float]:
        ts = self.t
        i = min(max(bisect_right(ts, t) - 1, 0), len(ts) - 2)
        h, M, v = self.h[i], self.M, self.v
        A = (ts[i + 1] - t) / h
        B = (t - ts[i]) / h
        val = A * v[i] + B * v[i + 1] + ((A**3 - A) * M[i] + (B**3 - B) * M[i + 1]) * h * h / 6
        der = (v[i + 1] - v[i]) / h + (-(3 * A * A - 1) * M[i] + (3 * B * B - 1) * M[i + 1]) * h / 6
        dd = A * M[i] + B * M[i + 1]
        return val, der, dd


class SampledPath(DesiredPath):
    """A path from samples (t_i, x_i, y_i), interpolated by natural cubic splines.

    Outside [t_0, t_n] the end cubic pieces are extrapolated.
    """

    kind = "sampled"

    def __init__(self, t: list[float], x: list[float], y: list[float]):
        if not (len(t) == len(x) == len(y)):
            raise ParameterError(f"sampled path: t, x, y must have the same length, got {len(t)}, {len(x)}, {len(y)}")
        if len(t) < 2:
            raise ParameterError(f"sampled path needs at least 2 samples, got {len(t)}")
        for i in range(len(t) - 1):
            if not t[i + 1] > t[i]:
                raise ParameterError(f"sampled path times must increase strictly: t[{i}] = {t[i]}, t[{i + 1}] = {t[i + 1]}")
        for name, seq in (("t", t), ("x", x), ("y", y)):
            for i, v in enumerate(seq):
                if not math.isfinite(v):
                    raise ParameterError(f"sampled path {name}[{i}] is not finite: {v!r}")
        self.t, self.x, self.y = list(map(float, t)), list(map(float, x)), list(map(float, y))
        self._sx = _NaturalSpline(self.t, self.x)
        self._sy = _NaturalSpline(self.t, self.y)

    def point(self, t: float) -> PathPoint:
        x, dx, ddx = self._sx(t)
        y, dy, ddy = self._sy(t)
        return PathPoint(x, y, dx, dy, ddx, ddy)


class OffsetPath(DesiredPath):
    """``inner`` evaluated at t + offset: the path time runs ``offset`` seconds ahead."""

    def __init__(self, inner: DesiredPath, offset: float):
        if not math.isfinite(offset):
            raise ParameterError(f"time offset must be finite, got {offset!r}")
        self.inner, self.offset, self.kind = inner, float(offset), inner.kind

    def point(self, t: float) -> PathPoint:
        return self.inner.point(t + self.offset)


def make_path(kind: str) -> DesiredPath:
    """The paper path named ``kind``: "spline", "line" or "circle"."""
    paths = {"spline": SplinePath, "line": LinePath, "circle": CirclePath}
    if kind not in paths:
        raise ParameterError(f"path must be one of {', '.join(PATH_KINDS)}, got {kind!r}")
    return paths[kind]()


def joint_reference(path: DesiredPath, t: float, arm: ArmParameters) -> tuple[PathPoint, JointReference]:
    """The path point at t and the joint reference θ*, θ̇*, θ̈* through (A6) and J.

    θ̇* = J⁻¹ ṗ, θ̈* = J⁻¹ (p̈ − J̇ θ̇*): arm.jacobian and arm.jacobian_dot and linalg2.solve2,
    written out with their sines and cosines shared (the same arithmetic, bit for bit).
    """
    p = path.point(t)
    theta = inverse_kinematics(p.x, p.y, arm, t)
    l1, l2 = arm.l1, arm.l2
    s1, c1 = math.sin(theta[0]), math.cos(theta[0])
    s12, c12 = math.sin(theta[0] + theta[1]), math.cos(theta[0] + theta[1])
    J00, J01, J10, J11 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12  # J
    det = J00 * J11 - J01 * J10
    if det == 0.0:
        raise WorkspaceError(f"path point ({p.x:.6g}, {p.y:.6g}) m at t = {t:.6g} s is a kinematic singularity")
    w1 = (p.dx * J11 - J01 * p.dy) / det  # θ̇* = J⁻¹ ṗ
    w2 = (J00 * p.dy - p.dx * J10) / det
    w12 = w1 + w2
    Jd00, Jd01 = -l1 * c1 * w1 - l2 * c12 * w12, -l2 * c12 * w12  # J̇ along θ̇*
    Jd10, Jd11 = -l1 * s1 * w1 - l2 * s12 * w12, -l2 * s12 * w12
    r1 = p.ddx - Jd00 * w1 - Jd01 * w2  # p̈ − J̇ θ̇*
    r2 = p.ddy - Jd10 * w1 - Jd11 * w2
    return p, JointReference(theta, (w1, w2), ((r1 * J11 - J01 * r2) / det, (J00 * r2 - r1 * J10) / det))
