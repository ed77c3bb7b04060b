"""The plant's RK4 (pmarm_models.plant) and the monolithic closed loop (pmarm_models.reference).

The plant's right-hand side is compared with an independent numpy implementation of
(A1)–(A5) driven by (2.5), (3.1)–(3.5) written here; its integrator with a classical RK4
written here and with a 100× finer reference solution (scipy is not in the venv, so no
solve_ivp); the closed loop by tracking with a perfect model, by replaying its rows
step by step, and by its time grid.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmarm_models.actuation import INITIAL_DIRECTION, ActuatorParameters, NominalPressures, joint_torques, pressures, update_direction
from pmarm_models.arm import ArmParameters, forward_kinematics, inverse_kinematics
from pmarm_models.equilibrium import THETA_EQ, nominal_pressures
from pmarm_models.errors import NonFiniteStateError, ParameterError, WorkspaceError
from pmarm_models.muscle import COEFFICIENT_SETS, IDEAL, P_MAX_KPA, P_MIN_KPA, coefficient_set
from pmarm_models.paths import PATH_KINDS, DesiredPath, PathPoint, joint_reference
from pmarm_models.plant import PlantModel, in_band
from pmarm_models.metrics import metrics
from pmarm_models.reference import COUPLINGS, ClosedLoop, Experiment, paper_loop, simulate
from pmarm_models.sliding_mode import SlidingModeParameters, control_law

HALF_PI = math.pi / 2
PRESSURES = ("P_bs", "P_ts", "P_be", "P_te")


# ---------------------------------------------------------------------------
# An independent plant: (A1)–(A5) and (2.5), (3.1)–(3.5) in numpy
# ---------------------------------------------------------------------------


def independent_rhs(s, dp, direction, arm: ArmParameters, act: ActuatorParameters, nom: NominalPressures):
    q1, q2, w1, w2 = s
    m1, m2, l1, lc1, lc2, g = arm.m1, arm.m2, arm.l1, arm.lc1, arm.lc2, arm.g
    I1, I2 = m1 * lc1**2, m2 * lc2**2
    c2 = math.cos(q2)
    D = np.array([
        [m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2, m2 * (lc2**2 + l1 * lc2 * c2) + I2],
        [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2],
    ])
    hh = -m2 * l1 * lc2 * math.sin(q2)
    Cqd = np.array([hh * w2 * w1 + (hh * w2 + hh * w1) * w2, -hh * w1 * w1])
    f = np.array([
        (m1 * lc1 + m2 * l1) * g * math.cos(q1) + m2 * lc2 * g * math.cos(q1 + q2),
        m2 * lc2 * g * math.cos(q1 + q2),
    ])
    unit = {"m": 1.0, "cm": 100.0}

    def phi(c, P, x, dx, inflating):
        u = unit[c.length_unit]
        B = (c.B0i + c.B1i * P) if inflating else (c.B0d + c.B1d * P)
        return c.F0 + c.F1 * P - B * u * dx - (c.K0 + c.K1 * P) * u * x

    r_s, r_e = act.r_s, act.r_e
    S, E = act.shoulder, act.elbow
    up_s, up_e = direction[0] > 0, direction[1] > 0
    P_bs, P_ts = nom.P0bs + dp[0], nom.P0ts - dp[0]
    P_be, P_te = nom.P0be + dp[1], nom.P0te - dp[1]
    tau = np.array([
        act.n_s * r_s * (phi(S, P_ts, r_s * (q1 + HALF_PI), r_s * w1, not up_s)
                         - phi(S, P_bs, r_s * (HALF_PI - q1), -r_s * w1, up_s)),
        act.n_e * r_e * (phi(E, P_be, r_e * q2, r_e * w2, up_e)
                         - phi(E, P_te, r_e * (math.pi - q2), -r_e * w2, not up_e)),
    ])
    qdd = np.linalg.solve(D, tau - Cqd - f)
    return np.array([w1, w2, qdd[0], qdd[1]])


def rk4_numpy(rhs, s, h, n):
    s = np.array(s, dtype=float)
    dt = h / n
    for _ in range(n):
        k1 = rhs(s)
        k2 = rhs(s + 0.5 * dt * k1)
        k3 = rhs(s + 0.5 * dt * k2)
        k4 = rhs(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def make_plant(coefficients="set1", unit="m", mass=10.0, clamp=False):
    """Table I muscles and ``mass`` links, nominal pressures of the 10 kg ideal model."""
    s, e = coefficient_set(coefficients, unit)
    si, ei = coefficient_set("ideal", unit)
    nominal = nominal_pressures(ArmParameters(), ActuatorParameters(shoulder=si, elbow=ei))
    arm, act = ArmParameters(m1=mass, m2=mass), ActuatorParameters(shoulder=s, elbow=e)
    return PlantModel(arm, act, nominal, clamp)


@settings(max_examples=100, deadline=None)
@given(
    coefficients=st.sampled_from(COEFFICIENT_SETS), unit=st.sampled_from(["m", "cm"]), mass=st.floats(2, 30),
    q1=st.floats(-1.5, 1.5), q2=st.floats(0.05, 3.1), w1=st.floats(-3, 3), w2=st.floats(-3, 3),
    dp_s=st.floats(-150, 150), dp_e=st.floats(-150, 150),
    ds=st.sampled_from([1, -1]), de=st.sampled_from([1, -1]),
)
def test_plant_derivatives_equal_independent_model(coefficients, unit, mass, q1, q2, w1, w2, dp_s, dp_e, ds, de):
    plant = make_plant(coefficients, unit, mass)
    s = (q1, q2, w1, w2)
    got = plant.derivatives(s, (dp_s, dp_e), (ds, de))
    expected = independent_rhs(s, (dp_s, dp_e), (ds, de), plant.arm, plant.act, plant.nominal)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


def test_one_rk4_step_is_classical_rk4():
    plant = make_plant("set2", "cm")
    s0, dp, d = (0.2, 1.3, 0.5, -0.7), (30.0, -20.0), (1, -1)
    h = 0.01
    f = lambda s: np.array(plant.derivatives(tuple(s), dp, d))  # noqa: E731
    expected = rk4_numpy(f, s0, h, 1)
    got = plant.step(s0, dp, d, h)
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-15)
    # the substeps split h evenly
    np.testing.assert_allclose(plant.step(s0, dp, d, h, substeps=7), rk4_numpy(f, s0, h, 7), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("unit", ["m", "cm"])
def test_rk4_over_half_a_second_matches_a_fine_independent_solution(unit):
    plant = make_plant("set1", unit)
    s0, dp, d = (-0.6, 1.2, 0.8, -1.0), (40.0, -25.0), (1, -1)
    rhs = lambda s: independent_rhs(s, dp, d, plant.arm, plant.act, plant.nominal)  # noqa: E731
    fine = rk4_numpy(rhs, s0, 0.5, 5000)
    # the reference itself is converged: halving its step changes it by < 1e-12
    assert np.abs(rk4_numpy(rhs, s0, 0.5, 10000) - fine).max() < 1e-12
    err = {n: np.abs(np.array(plant.step(s0, dp, d, 0.5, substeps=n)) - fine).max() for n in (50, 100, 200)}
    assert err[200] < 1e-7
    # fourth order: halving the step divides the error by about 16
    assert 12 < err[50] / err[100] < 20
    assert 12 < err[100] / err[200] < 20
    # and the motion is not trivial
    assert np.abs(fine - np.array(s0)).max() > 0.1


def test_equilibrium_is_a_fixed_point_of_the_integrator():
    s, e = coefficient_set("set3")
    arm, act = ArmParameters(), ActuatorParameters(shoulder=s, elbow=e)
    plant = PlantModel(arm, act, nominal_pressures(arm, act))
    state = (*THETA_EQ, 0.0, 0.0)
    end = plant.step(state, (0.0, 0.0), (1, 1), 0.5, substeps=50)
    assert end == pytest.approx(state, abs=1e-10)


def test_non_finite_state_raises():
    plant = make_plant()
    with pytest.raises(NonFiniteStateError, match="non-finite"):
        plant.step((math.nan, 1.0, 0.0, 0.0), (0.0, 0.0), (1, 1), 0.01)
    with pytest.raises(NonFiniteStateError, match="non-finite"):
        plant.step((0.0, 1.0, 0.0, math.nan), (0.0, 0.0), (1, 1), 0.01, substeps=3)


def test_blow_up_inside_a_step_raises_non_finite_state_error():
    """BUG (plant.PlantModel.step): finiteness is checked only after the last substep. When
    an RK4 stage overflows to inf, the next stage evaluates math.cos(inf) in arm.inertia
    and a bare ``ValueError: math domain error`` escapes instead of NonFiniteStateError
    (so reference.simulate cannot add the time, and the FMU reports no state). Reproduce:
    Δp_s = 1e308 makes τ_s = −inf, k1 = (0, 0, ±inf, …), s3 = θ ± inf; likewise an
    infinite rate in the state (s2 = θ + inf). Fix: check each
    stage state before evaluating f, e.g. in step()::

        def f(s, dp, direction):
            if not all(math.isfinite(v) for v in s):
                raise NonFiniteStateError(f"the plant state became non-finite: {s}")
            return self.derivatives(s, dp, direction)

    (and keep the final check), or catch (ValueError, OverflowError) from the stage
    evaluation and re-raise as NonFiniteStateError.
    """
    plant = make_plant()
    with pytest.raises(NonFiniteStateError, match="non-finite"):
        plant.step((0.0, 1.0, 0.0, 0.0), (1e308, 0.0), (1, 1), 0.01)
    with pytest.raises(NonFiniteStateError, match="non-finite"):  # an infinite rate, same path
        plant.step((0.0, 1.0, math.inf, 0.0), (0.0, 0.0), (1, 1), 0.01)


def test_plant_outputs():
    plant = make_plant("set1")
    s = (0.1, 1.4, 0.3, -0.2)
    y = plant.outputs(s, (500.0, -20.0), (1, -1))
    assert (y.x, y.y) == forward_kinematics((0.1, 1.4), plant.arm)
    assert y.P == pressures(plant.nominal, (500.0, -20.0))
    assert y.tau == joint_torques((0.1, 1.4), (0.3, -0.2), y.P, (1, -1), plant.act)
    assert not y.in_band  # P_bs = 310.3 + 500 > 620.532
    clamped = replace(plant, clamp=True).outputs(s, (500.0, -20.0), (1, -1))
    assert clamped.P[0] == P_MAX_KPA and not clamped.in_band
    assert in_band((P_MIN_KPA, 300.0, 400.0, P_MAX_KPA)) and not in_band((P_MIN_KPA - 1e-6, 300, 300, 300))


# ---------------------------------------------------------------------------
# The closed loop
# ---------------------------------------------------------------------------


def late_error(out, transient=1.0):
    late = [i for i, t in enumerate(out["time"]) if t >= transient - 1e-9]
    return max(abs(out["e1"][i]) for i in late), max(abs(out["e2"][i]) for i in late)


@pytest.mark.parametrize("unit", ["m", "cm"])
@pytest.mark.parametrize("kind", PATH_KINDS)
def test_perfect_model_tracks_every_paper_path(kind, unit):
    out = simulate(paper_loop(kind, "ideal", length_unit=unit))
    e1, e2 = late_error(out)
    assert e1 < 0.01 and e2 < 0.01  # far inside the 0.2 rad bound
    assert len(out["time"]) == 501


def test_simulate_starts_at_rest_on_the_first_point():
    loop = paper_loop("circle", "set2")
    out = simulate(loop)
    p0 = loop.path.point(0.0)
    th0 = inverse_kinematics(p0.x, p0.y, loop.plant.arm)
    assert (out["theta1"][0], out["theta2"][0]) == pytest.approx(th0, abs=1e-15)
    assert (out["dtheta1"][0], out["dtheta2"][0]) == (0.0, 0.0)
    assert (out["e1"][0], out["e2"][0]) == (0.0, 0.0)
    assert (out["x"][0], out["y"][0]) == pytest.approx((p0.x, p0.y), abs=1e-12)
    assert set(out) >= {"time", "theta1", "theta2", "dp_s", "dp_e", "sigma1", "k1", "e1", "e2", *PRESSURES}
    assert len({len(v) for v in out.values()}) == 1


def replay(loop, out, jacobi=False):
    """Recompute every row from the previous one with the units' own calls."""
    exp, plant = loop.experiment, loop.plant
    c_dir, c_prev, p_dir, p_prev = INITIAL_DIRECTION, (0.0, 0.0), INITIAL_DIRECTION, (0.0, 0.0)
    s = (out["theta1"][0], out["theta2"][0], out["dtheta1"][0], out["dtheta2"][0])
    delivered = None
    for k in range(exp.n_steps + 1):
        row = (out["theta1"][k], out["theta2"][k], out["dtheta1"][k], out["dtheta2"][k])
        assert row == pytest.approx(s, rel=1e-12, abs=1e-12), k
        _, ref = joint_reference(loop.path, exp.time(k), plant.arm)
        u = control_law(s[:2], s[2:], ref, loop.controller, loop.model, c_dir)
        applied = u.dp if (not jacobi or delivered is None) else delivered
        assert (out["dp_s"][k], out["dp_e"][k]) == pytest.approx(applied, rel=1e-12, abs=1e-12), k
        c_dir, c_prev = update_direction(c_prev, u.dp, c_dir), u.dp
        if jacobi:  # d_{k+1} = law(inputs of t_k, status after committing c_k)
            delivered = control_law(s[:2], s[2:], ref, loop.controller, loop.model, c_dir).dp
        p_dir, p_prev = update_direction(p_prev, applied, p_dir), applied
        assert tuple(out[n][k] for n in PRESSURES) == pytest.approx(pressures(plant.nominal, applied), rel=1e-12)
        if k < exp.n_steps:
            s = plant.step(s, applied, p_dir, exp.step, exp.substeps)


def test_rows_replay_gauss_seidel():
    loop = paper_loop("spline", "set1", experiment=Experiment(stop_time=1.0))
    replay(loop, simulate(loop))


def test_rows_replay_jacobi():
    loop = paper_loop("line", "set3", experiment=Experiment(stop_time=1.0, coupling="jacobi"))
    replay(loop, simulate(loop), jacobi=True)


def test_jacobi_differs_from_gauss_seidel_but_tracks():
    gs = simulate(paper_loop("spline", "ideal"))
    ja = simulate(paper_loop("spline", "ideal", experiment=Experiment(coupling="jacobi")))
    assert COUPLINGS == ("gauss-seidel", "jacobi")
    # d_0 = c_0: the first row agrees, later rows do not
    assert (ja["dp_s"][0], ja["dp_e"][0]) == (gs["dp_s"][0], gs["dp_e"][0])
    diff = max(abs(a - b) for a, b in zip(ja["theta2"], gs["theta2"]))
    assert diff > 1e-7
    e1, e2 = late_error(ja)
    assert e1 < 0.01 and e2 < 0.01


def test_time_column_is_integer_step_counting():
    exp = Experiment(start_time=0.1, stop_time=1.1, step=0.01)
    assert exp.n_steps == 100
    out = simulate(paper_loop("spline", "set1", experiment=exp))
    assert len(out["time"]) == 101
    assert all(t == 0.1 + k * 0.01 for k, t in enumerate(out["time"]))
    # the check discriminates: accumulating t += h drifts away from t0 + k h
    acc, drifted = 0.1, False
    for k in range(1, 101):
        acc += 0.01
        drifted |= acc != 0.1 + k * 0.01
    assert drifted
    assert out["time"][-1] == pytest.approx(1.1, abs=1e-12)


@pytest.mark.parametrize(
    "start, stop, step",
    [(0.0, 1.005, 0.01), (0.0, 1.0, 0.3), (0.0, 5.0, 0.03), (0.2, 1.0, 0.25)],
)
def test_experiment_rejects_stop_time_off_the_grid(start, stop, step):
    with pytest.raises(ParameterError, match="whole number of steps"):
        Experiment(start_time=start, stop_time=stop, step=step)


def test_experiment_accepts_grid_stop_times():
    assert Experiment().n_steps == 500
    assert Experiment(start_time=0.1, stop_time=0.4, step=0.1).n_steps == 3  # (0.4-0.1)/0.1 = 2.9999999999999996
    assert Experiment(stop_time=5.0, step=0.001).n_steps == 5000
    with pytest.raises(ParameterError, match="stop_time"):
        Experiment(start_time=1.0, stop_time=1.0)
    with pytest.raises(ParameterError, match="substeps"):
        Experiment(substeps=0)
    with pytest.raises(ParameterError, match="'bogus'"):
        Experiment(coupling="bogus")


def test_paper_loop_doubled_mass_keeps_the_10_kg_controller():
    loop = paper_loop("spline", "set1", mass=20.0)
    assert (loop.plant.arm.m1, loop.plant.arm.m2) == (20.0, 20.0)
    assert (loop.model.arm.m1, loop.model.arm.m2) == (10.0, 10.0)
    s1, e1 = coefficient_set("set1")
    assert loop.plant.act.shoulder == s1 and loop.plant.act.elbow == e1
    assert loop.model.act.shoulder == IDEAL and loop.model.act.elbow == IDEAL
    expected = nominal_pressures(ArmParameters(m1=10.0, m2=10.0), ActuatorParameters())
    assert loop.model.nominal == expected and loop.plant.nominal == expected
    # the lengths of the model and plant are the same; only masses and muscles differ
    assert replace(loop.plant.arm, m1=10.0, m2=10.0) == loop.model.arm
    cm = paper_loop("spline", "set1", length_unit="cm")
    assert cm.plant.act.shoulder.length_unit == "cm" and cm.model.act.shoulder.length_unit == "cm"
    assert cm.model.nominal == nominal_pressures(ArmParameters(), ActuatorParameters(
        shoulder=IDEAL.with_length_unit("cm"), elbow=IDEAL.with_length_unit("cm")))


class _Leaving(DesiredPath):
    def point(self, t):
        x = 0.5 if t < 0.3 - 1e-9 else 1.5
        return PathPoint(x, 0.2, 0.0, 0.0, 0.0, 0.0)


def test_simulate_names_the_time_when_the_path_leaves_the_workspace():
    loop = ClosedLoop(
        plant=make_plant("ideal"), controller=SlidingModeParameters(),
        model=paper_loop("spline", "ideal").model, path=_Leaving(), experiment=Experiment(stop_time=1.0),
    )
    with pytest.raises(WorkspaceError, match=r"t = 0\.3 s"):
        simulate(loop)


# ---------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------


def test_metrics_hand_computed():
    time = [0.0, 0.5, 1.0, 1.5, 2.0]
    e1 = [0.5, -0.3, 0.05, -0.12, 0.02]
    e2 = [-0.9, 0.4, -0.15, 0.1, 0.01]
    P = {"bs": [300, 310, 320, 330, 340], "ts": [450, 460, 400, 410, 420],
         "be": [250, 260, 270, 280, 210], "te": [300, 300, 300, 300, 300]}
    m = metrics(time, e1, e2, P, transient=1.0, bound=(0.2, 0.2))
    assert m["max_error_after_transient_rad"] == [0.12, 0.15]
    assert m["max_error_rad"] == [0.5, 0.9]
    assert m["transient_s"] == 1.0 and m["error_bound_rad"] == [0.2, 0.2]
    assert m["pressure_min_kPa"] == 210 and m["pressure_max_kPa"] == 460
    assert m["within_bound"] is True
    assert m["elbow_error_exceeds_shoulder"] is True
    assert m["pressures_in_band"] is True
    # a tighter bound on one joint, a pressure outside the band, the shoulder worse
    m = metrics(time, [0, 0, 0.3, 0, 0], e2, list(P.values()) + [[100.0] * 5], transient=1.0, bound=(0.5, 0.14))
    assert m["max_error_after_transient_rad"] == [0.3, 0.15]
    assert m["within_bound"] is False
    assert m["elbow_error_exceeds_shoulder"] is False
    assert m["pressures_in_band"] is False and m["pressure_min_kPa"] == 100.0


def test_metrics_transient_boundary_and_empty_window():
    time = [0.0, 0.01, 0.02]
    # t = 0.02 counts for transient 0.02 even when the grid value is a hair below
    m = metrics([0.0, 0.01, 0.019999999999999997], [1.0, 1.0, 0.1], [1.0, 1.0, 0.2], [[300] * 3], 0.02, (1, 1))
    assert m["max_error_after_transient_rad"] == [0.1, 0.2]
    with pytest.raises(ParameterError, match="transient"):
        metrics(time, [0] * 3, [0] * 3, [[300] * 3], transient=0.5, bound=(0.2, 0.2))


def test_metrics_of_a_simulation_match_the_series():
    out = simulate(paper_loop("line", "set2"))
    m = metrics(out["time"], out["e1"], out["e2"], {n: out[n] for n in PRESSURES}, 1.0, (0.2, 0.2))
    late = [i for i, t in enumerate(out["time"]) if t >= 1.0 - 1e-9]
    assert late[0] == 100
    assert m["max_error_after_transient_rad"][1] == max(abs(out["e2"][i]) for i in late)
    assert m["pressure_min_kPa"] == min(min(out[n]) for n in PRESSURES)
