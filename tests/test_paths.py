"""Section VI paths (6.2), (6.4), (6.5), sampled paths and joint references (pmarm_models.paths)."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pmarm_models.arm import ArmParameters, forward_kinematics, inverse_kinematics, jacobian
from pmarm_models.errors import ParameterError, WorkspaceError
from pmarm_models.paths import (
    PATH_KINDS,
    CirclePath,
    LinePath,
    DesiredPath,
    PathPoint,
    SampledPath,
    SplinePath,
    joint_reference,
    make_path,
)

W = 0.4 * math.pi
times = st.floats(0.0, 5.0)


def smooth(t):
    """A smooth test function for sampled paths (inside the Section VI workspace)."""
    return 0.45 + 0.1 * math.sin(1.3 * t) + 0.02 * t, 0.3 + 0.15 * math.cos(0.9 * t + 0.4)


def smooth_path(n=201, t0=0.0, t1=5.0):
    ts = [t0 + (t1 - t0) * i / (n - 1) for i in range(n)]
    xy = [smooth(t) for t in ts]
    return SampledPath(ts, [p[0] for p in xy], [p[1] for p in xy])


def central_derivatives(path: DesiredPath, t: float, h: float):
    """(ẋ, ẏ, ẍ, ÿ) by central differences of point().x, .y."""
    pm, p0, pp = path.point(t - h), path.point(t), path.point(t + h)
    return (
        (pp.x - pm.x) / (2 * h),
        (pp.y - pm.y) / (2 * h),
        (pp.x - 2 * p0.x + pm.x) / (h * h),
        (pp.y - 2 * p0.y + pm.y) / (h * h),
    )


# ---------------------------------------------------------------------------
# The paper's paths
# ---------------------------------------------------------------------------


def test_paths_as_printed():
    assert PATH_KINDS == ("spline", "line", "circle")
    for t in (0.0, 0.7, 1.25, 3.3, 5.0):
        y = 0.39624 + 0.24384 * math.sin(W * t - math.pi / 2)
        p = SplinePath().point(t)
        assert (p.x, p.y) == pytest.approx((0.1524 + 0.1219 * t, y), abs=1e-15)  # (6.2)
        p = LinePath().point(t)
        assert (p.x, p.y) == pytest.approx((0.6096, y), abs=1e-15)  # (6.4)
        p = CirclePath().point(t)  # (6.5)
        assert (p.x, p.y) == pytest.approx(
            (0.36576 + 0.3048 * math.sin(W * t - 0.7754), 0.36576 + 0.3048 * math.cos(W * t + 2.3462)), abs=1e-15
        )
    # hand values: the spline and the line start at their lowest point y = 0.1524
    assert SplinePath().point(0.0).y == pytest.approx(0.1524, abs=1e-15)
    assert SplinePath().point(2.5).y == pytest.approx(0.64008, abs=1e-15)
    assert LinePath().point(0.0).dx == 0.0 and LinePath().point(1.0).ddx == 0.0


def test_printed_circle_is_only_nearly_a_circle():
    """(6.5)'s phases −0.7754 and 2.3462 differ from a circle's (π − 0.7754 = 2.3662) by 0.02:
    the radius varies by about ±1 % (recorded, not corrected)."""
    r = [math.hypot(p.x - 0.36576, p.y - 0.36576) for p in (CirclePath().point(t) for t in np.linspace(0, 5, 501))]
    assert 0.005 * 0.3048 < (max(r) - min(r)) / 2 < 0.015 * 0.3048


def test_make_path():
    assert isinstance(make_path("spline"), SplinePath)
    assert isinstance(make_path("line"), LinePath)
    assert isinstance(make_path("circle"), CirclePath)
    with pytest.raises(ParameterError, match="'ellipse'"):
        make_path("ellipse")


@pytest.mark.parametrize("kind", PATH_KINDS)
@settings(max_examples=50, deadline=None)
@given(t=times)
def test_paper_path_derivatives_match_finite_differences(kind, t):
    path = make_path(kind)
    p = path.point(t)
    dx, dy, _, _ = central_derivatives(path, t, 1e-6)
    _, _, ddx, ddy = central_derivatives(path, t, 1e-4)
    assert (p.dx, p.dy) == pytest.approx((dx, dy), abs=1e-8)
    assert (p.ddx, p.ddy) == pytest.approx((ddx, ddy), abs=1e-6)
    # second derivative also as the derivative of the analytic first derivative
    h = 1e-6
    pp, pm = path.point(t + h), path.point(t - h)
    assert (p.ddx, p.ddy) == pytest.approx(((pp.dx - pm.dx) / (2 * h), (pp.dy - pm.dy) / (2 * h)), abs=1e-8)


@pytest.mark.parametrize("kind", PATH_KINDS)
def test_paper_paths_stay_in_the_workspace(kind):
    arm = ArmParameters()
    for t in np.linspace(0.0, 5.0, 501):
        p, ref = joint_reference(make_path(kind), float(t), arm)
        assert -math.pi / 2 < ref.theta[0] < math.pi / 2
        assert 0 < ref.theta[1] < math.pi


# ---------------------------------------------------------------------------
# Joint references
# ---------------------------------------------------------------------------


def theta_star(path, t, arm):
    p = path.point(t)
    return np.array(inverse_kinematics(p.x, p.y, arm, t))


@pytest.mark.parametrize("kind", [*PATH_KINDS, "sampled"])
@settings(max_examples=40, deadline=None)
@given(t=st.floats(0.01, 4.99))
@example(t=0.05)  # on a knot of the sampled path (found by hypothesis)
def test_joint_reference_derivatives_match_finite_differences_of_ik(kind, t):
    arm = ArmParameters()
    path = smooth_path() if kind == "sampled" else make_path(kind)
    p, ref = joint_reference(path, t, arm)
    th = theta_star(path, t, arm)
    np.testing.assert_allclose(ref.theta, th, atol=1e-14)
    h1, h2 = 1e-6, 1e-4
    d_fd = (theta_star(path, t + h1, arm) - theta_star(path, t - h1, arm)) / (2 * h1)
    np.testing.assert_allclose(ref.dtheta, d_fd, atol=1e-7)
    if kind == "sampled":
        # across a knot the path's third derivative jumps, and a central second difference
        # of θ* with h2 is off by about h2·jump: difference the (checked) θ̇* instead
        dd_fd = (np.array(joint_reference(path, t + h1, arm)[1].dtheta)
                 - np.array(joint_reference(path, t - h1, arm)[1].dtheta)) / (2 * h1)
        np.testing.assert_allclose(ref.ddtheta, dd_fd, atol=1e-5)  # ≈ h1·jump ≈ 1e-6 at a knot
    else:
        dd_fd = (theta_star(path, t + h2, arm) - 2 * th + theta_star(path, t - h2, arm)) / (h2 * h2)
        np.testing.assert_allclose(ref.ddtheta, dd_fd, atol=2e-5)
    # consistency with the kinematics: FK(θ*) = p, J θ̇* = ṗ
    assert forward_kinematics(ref.theta, arm) == pytest.approx((p.x, p.y), abs=1e-13)
    np.testing.assert_allclose(np.array(jacobian(ref.theta, arm)) @ np.array(ref.dtheta), (p.dx, p.dy), atol=1e-13)


class _Leaving(DesiredPath):
    """Leaves the reach of the Section VI arm (0.92 m) after t = 0.5 s."""

    def point(self, t):
        r = 0.5 if t < 0.5 else 1.2
        return PathPoint(r, 0.1, 0.0, 0.0, 0.0, 0.0)


def test_joint_reference_out_of_reach_names_the_time():
    arm = ArmParameters()
    joint_reference(_Leaving(), 0.25, arm)
    with pytest.raises(WorkspaceError, match=re.escape("(1.2, 0.1)")) as info:
        joint_reference(_Leaving(), 0.75, arm)
    assert "t = 0.75 s" in str(info.value)


# ---------------------------------------------------------------------------
# Sampled paths
# ---------------------------------------------------------------------------


@st.composite
def samples(draw):
    n = draw(st.integers(2, 12))
    gaps = draw(st.lists(st.floats(0.05, 2.0), min_size=n - 1, max_size=n - 1))
    t0 = draw(st.floats(-3.0, 3.0))
    t = [t0]
    for g in gaps:
        t.append(t[-1] + g)
    x = draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n))
    y = draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n))
    return t, x, y


def natural_spline_numpy(t, v):
    """Second derivatives of the natural cubic spline by a dense numpy solve."""
    n = len(t)
    A = np.zeros((n, n))
    b = np.zeros(n)
    A[0, 0] = A[-1, -1] = 1.0
    for i in range(1, n - 1):
        h0, h1 = t[i] - t[i - 1], t[i + 1] - t[i]
        A[i, i - 1], A[i, i], A[i, i + 1] = h0 / 6, (h0 + h1) / 3, h1 / 6
        b[i] = (v[i + 1] - v[i]) / h1 - (v[i] - v[i - 1]) / h0
    return np.linalg.solve(A, b)


@settings(max_examples=150, deadline=None)
@given(s=samples())
def test_sampled_path_interpolates_its_samples(s):
    t, x, y = s
    path = SampledPath(t, x, y)
    for ti, xi, yi in zip(t, x, y):
        p = path.point(ti)
        assert p.x == pytest.approx(xi, abs=1e-12)
        assert p.y == pytest.approx(yi, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(s=samples())
def test_sampled_path_is_c2_and_natural(s):
    t, x, y = s
    path = SampledPath(t, x, y)
    scale = 1 + max(map(abs, x + y)) / min(b - a for a, b in zip(t, t[1:])) ** 2
    for ti in t[1:-1]:
        left = path.point(math.nextafter(ti, -math.inf))
        right = path.point(math.nextafter(ti, math.inf))
        for name in ("x", "y", "dx", "dy", "ddx", "ddy"):
            assert getattr(left, name) == pytest.approx(getattr(right, name), abs=1e-9 * scale), (ti, name)
    # natural end conditions
    for end in (t[0], t[-1]):
        p = path.point(end)
        assert p.ddx == pytest.approx(0.0, abs=1e-9 * scale)
        assert p.ddy == pytest.approx(0.0, abs=1e-9 * scale)


@settings(max_examples=100, deadline=None)
@given(s=samples(), frac=st.floats(0.0, 1.0))
def test_sampled_path_equals_independent_natural_spline(s, frac):
    t, x, y = s
    path = SampledPath(t, x, y)
    tq = t[0] + frac * (t[-1] - t[0])
    i = min(max(int(np.searchsorted(t, tq, side="right")) - 1, 0), len(t) - 2)
    for v, attr in ((x, ("x", "dx", "ddx")), (y, ("y", "dy", "ddy"))):
        M = natural_spline_numpy(t, v)
        h = t[i + 1] - t[i]
        a, b = (t[i + 1] - tq) / h, (tq - t[i]) / h
        val = a * v[i] + b * v[i + 1] + ((a**3 - a) * M[i] + (b**3 - b) * M[i + 1]) * h * h / 6
        dd = a * M[i] + b * M[i + 1]
        p = path.point(tq)
        scale = 1 + float(np.abs(M).max())
        assert getattr(p, attr[0]) == pytest.approx(val, abs=1e-10 * scale)
        assert getattr(p, attr[2]) == pytest.approx(dd, abs=1e-10 * scale)


@settings(max_examples=60, deadline=None)
@given(t=st.floats(0.0, 5.0))
def test_sampled_path_derivatives_match_finite_differences(t):
    path = smooth_path(n=26)
    p = path.point(t)
    dx, dy, _, _ = central_derivatives(path, t, 1e-6)
    assert (p.dx, p.dy) == pytest.approx((dx, dy), abs=1e-7)
    # ẍ as the derivative of the spline's own ẋ (continuous across knots)
    h = 1e-6
    pp, pm = path.point(t + h), path.point(t - h)
    assert (p.ddx, p.ddy) == pytest.approx(((pp.dx - pm.dx) / (2 * h), (pp.dy - pm.dy) / (2 * h)), abs=1e-6)


def test_sampled_path_approximates_the_sampled_function():
    path = smooth_path(n=201)
    for t in np.linspace(0.5, 4.5, 41):  # away from the natural ends
        p = path.point(float(t))
        fx, fy = smooth(float(t))
        assert (p.x, p.y) == pytest.approx((fx, fy), abs=1e-8)
        assert p.dx == pytest.approx(0.13 * math.cos(1.3 * t) + 0.02, abs=1e-5)
        assert p.ddy == pytest.approx(-0.15 * 0.81 * math.cos(0.9 * t + 0.4), abs=1e-3)


def test_sampled_path_two_samples_is_a_line():
    path = SampledPath([0.0, 2.0], [0.0, 1.0], [1.0, 1.0])
    p = path.point(0.5)
    assert (p.x, p.y, p.dx, p.dy, p.ddx, p.ddy) == pytest.approx((0.25, 1.0, 0.5, 0.0, 0.0, 0.0))


@pytest.mark.parametrize(
    "t, x, y, match",
    [
        ([0.0, 2.0, 1.0], [0, 0, 0], [0, 0, 0], r"increase strictly: t\[1\] = 2.0, t\[2\] = 1.0"),
        ([0.0, 1.0, 1.0], [0, 0, 0], [0, 0, 0], "increase strictly"),
        ([0.0, 1.0, 2.0], [0, 0], [0, 0, 0], "same length, got 3, 2, 3"),
        ([0.0, 1.0], [0, 0], [0, 0, 0], "same length"),
        ([0.0, 1.0, 2.0], [0, math.nan, 0], [0, 0, 0], r"x\[1\] is not finite"),
        ([0.0, 1.0, 2.0], [0, 0, 0], [0, 0, math.inf], r"y\[2\] is not finite"),
        ([0.0, math.nan, 2.0], [0, 0, 0], [0, 0, 0], r"t\["),
        ([0.0], [0.0], [0.0], "at least 2 samples"),
    ],
)
def test_sampled_path_rejects_bad_input(t, x, y, match):
    with pytest.raises(ParameterError, match=match):
        SampledPath(t, x, y)
