"""How the reproduction's verdicts depend on the step: integration error and sampling.

The paper gives no sampling rate for its controller; the reproduction holds the command
over the communication step h = 0.01 s (zero-order hold) while the plant integrates by
RK4. :func:`refine` runs every experiment of Section VI on the in-process reference
(``pmarm_models.reference``) at the communication steps :data:`STEPS`, each with the
RK4 substeps :data:`SUBSTEPS` requested (the plant takes ``Experiment.rk4_steps`` of
them: at least ceil(h / 0.01)), and separates two effects on the late errors
(max |θ̃_i| for t ≥ 1 s) and the pressure range:

* integration, at a fixed h (a fixed sampling): the RK4 step h/m varies. Its limit
  L(h) is the Richardson extrapolation of the two finest RK4 steps with RK4's order 4;
  the observed order comes from the three RK4 steps (:func:`observed_order`, any ratio).
* sampling, with the integration converged: L(h) against h. The observed order comes
  from each three consecutive steps; the limit h → 0, S0, is the Richardson
  extrapolation of the two finest steps with the zero-order hold's order 1.

An order is counted when its shift (the coarser difference) exceeds :data:`RESOLUTION`
and the finer difference exceeds :data:`ROUNDOFF` (below, round-off): else it is None.
Orders are measured on the late errors and on the trajectories θ1, θ2 (sup over the
coarsest step's time points of the difference of two solutions). The headline orders
are the integration's at the reproduction's step and the sampling's of the three finest
steps (the asymptotic range); refine.json holds every step and every triple.

Each claim is a signed margin g of the measured quantities, held when g ≤ 0 (bound:
g = max_i(late_i − Γ_i/μ_i)), g > 0 (elbow larger: late_2 − late_1) or g ≥ 0 (pressures:
distance of the range inside the band). Its margin is |g| of the reproduction's run
(h = 0.01 s, 1 substep), its shift the largest |g − g_repro| over every run and the
limit h → 0, and it flips where a run's verdict (or the limit's) differs from the
reproduction's. Likewise each late error's shift is its largest change from the
reproduction's over the runs and the limit.

The study is cross-checked on the harness engine (the three FMUs over fmpy) at
:data:`CHECK_STEPS`: each experiment with 1 substep, against the reference's run.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA
from pmarm_models.metrics import metrics
from pmarm_models.reference import simulate

from ..experiments import PAPER_EXPERIMENTS, experiment_data
from ..scenario import scenario_from_dict

__all__ = [
    "STEPS", "SUBSTEPS", "CHECK_STEPS", "REPRODUCTION_STEP", "RESOLUTION", "ROUNDOFF", "QUANTITIES", "LATE", "TRAJECTORY", "ORDERS",
    "observed_order", "order_of_differences", "richardson", "measure", "refine_experiment", "cross_check", "refine", "order_violations",
]

STEPS = (0.02, 0.01, 0.005, 0.0025, 0.001)  # communication steps h [s], coarse to fine
SUBSTEPS = (1, 4, 16)  # RK4 substeps requested per communication step
CHECK_STEPS = (0.02, 0.005)  # the harness engine's cross-check [s]
REPRODUCTION_STEP = 0.01  # the step of `pmarm reproduce` (paper.experiment_data) [s]
RESOLUTION = 1e-12  # the shift (the coarser difference) an order needs [rad]
ROUNDOFF = 1e-13  # the finer difference an order needs: below, round-off [rad]
LATE = ("late_error_shoulder_rad", "late_error_elbow_rad")
QUANTITIES = (*LATE, "pressure_min_kPa", "pressure_max_kPa")
TRAJECTORY = ("theta_shoulder_rad", "theta_elbow_rad")  # sup over time of |Δθ_i| between solutions
ORDERS = {"integration": (4.0, 0.3), "sampling": (1.0, 0.3)}  # nominal order, tolerance of the observed one
CLAIMS = ("bound", "elbow_larger", "pressures")


def observed_order(d: Sequence[float], v: Sequence[float]) -> float | None:
    """The order p with (v1 − v2) / (v2 − v3) = (d1^p − d2^p) / (d2^p − d3^p).

    d: three step sizes, coarse to fine (any ratios); v: the values computed with them.
    None when the differences are too small (order_of_differences) or the values do not
    converge monotonically.
    """
    a, b = v[0] - v[1], v[1] - v[2]
    return None if a * b <= 0 else order_of_differences(d, abs(a), abs(b))


def order_of_differences(d: Sequence[float], a: float, b: float) -> float | None:
    """The order p with a / b = (d1^p − d2^p) / (d2^p − d3^p): a = |v1 − v2| and
    b = |v2 − v3| (or their norms) of solutions with steps d1 > d2 > d3. None when a
    is at most RESOLUTION, b at most ROUNDOFF, or no p in (0, 16) fits."""
    if a <= RESOLUTION or b <= ROUNDOFF:
        return None
    r = a / b

    def f(p: float) -> float:
        return (d[0] ** p - d[1] ** p) / (d[1] ** p - d[2] ** p)

    lo, hi = 1e-6, 16.0
    if not f(lo) < r < f(hi):
        return None
    for _ in range(200):  # f increases with p: bisection
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < r else (lo, mid)
    return 0.5 * (lo + hi)


def richardson(d_coarse: float, v_coarse: float, d_fine: float, v_fine: float, p: float) -> float:
    """The limit d → 0 of values of order p computed with steps d_coarse > d_fine."""
    return v_fine + (v_fine - v_coarse) / ((d_coarse / d_fine) ** p - 1.0)


def _scenario(name: str, length_unit: str, step: float, substeps: int = 1):
    d = experiment_data(name, length_unit)
    d["experiment"] = {**d["experiment"], "step": step, "substeps": substeps}
    return scenario_from_dict(d, name)


def measure(loop, stride: int = 1) -> tuple[dict[str, float], np.ndarray]:
    """The QUANTITIES of one closed loop, run by ``pmarm_models.reference.simulate``, and
    its joint angles θ1, θ2 [rad] at every ``stride``-th communication point, (2, K)."""
    out = simulate(loop)
    m = metrics(out["time"], out["e1"], out["e2"], [out[k] for k in ("P_bs", "P_ts", "P_be", "P_te")],
                loop.experiment.transient, loop.controller.error_bound)
    late = m["max_error_after_transient_rad"]
    values = {LATE[0]: late[0], LATE[1]: late[1], "pressure_min_kPa": m["pressure_min_kPa"],
              "pressure_max_kPa": m["pressure_max_kPa"]}
    return values, np.array([out["theta1"][::stride], out["theta2"][::stride]])


def _sup(a: np.ndarray, b: np.ndarray) -> list[float]:
    """max over time of |a − b| for each joint."""
    return [float(v) for v in np.max(np.abs(a - b), axis=1)]


def _orders(d: Sequence[float], values: list[dict], theta: list[np.ndarray]) -> dict:
    """Observed orders of the late errors and of the trajectories θ1, θ2 (sup over the
    common time points of consecutive solutions' differences) from three solutions."""
    if len(values) < 3:
        return {q: None for q in (*LATE, *TRAJECTORY)}
    a, b = _sup(theta[0], theta[1]), _sup(theta[1], theta[2])
    return {**{q: observed_order(d, [v[q] for v in values]) for q in LATE},
            **{q: order_of_differences(d, a[j], b[j]) for j, q in enumerate(TRAJECTORY)}}


def _integration(h: float, runs: list[dict], theta: list[np.ndarray]) -> tuple[dict, np.ndarray]:
    """Limit, errors and observed orders at one communication step from its runs (by
    increasing RK4 steps) and their trajectories; and the limit trajectory."""
    d = [h / r["rk4_steps"] for r in runs]
    p = ORDERS["integration"][0]
    if len(runs) < 2:
        limit, theta_limit = {q: runs[-1][q] for q in QUANTITIES}, theta[-1]
    else:
        limit = {q: richardson(d[-2], runs[-2][q], d[-1], runs[-1][q], p) for q in QUANTITIES}
        theta_limit = richardson(d[-2], theta[-2], d[-1], theta[-1], p)
    error = {q: [r[q] - limit[q] for r in runs] for q in LATE}
    error.update({q: [_sup(t, theta_limit)[j] for t in theta] for j, q in enumerate(TRAJECTORY)})
    return {
        "step_s": h, "rk4_steps": [r["rk4_steps"] for r in runs], "limit": limit, "error": error,
        "order": _orders(d[-3:], runs[-3:], theta[-3:]),
    }, theta_limit


def _sampling(steps: Sequence[float], limits: list[dict], theta: list[np.ndarray]) -> dict:
    """Observed orders (each three consecutive steps) and the limit h → 0 of the
    integration-converged values ``limits`` and trajectories ``theta`` (one per step,
    coarse to fine); the shift of the reproduction's step from that limit."""
    p = ORDERS["sampling"][0]
    orders = [_orders(steps[i:i + 3], limits[i:i + 3], theta[i:i + 3]) for i in range(len(steps) - 2)]
    if len(steps) < 2:
        limit, theta0 = dict(limits[-1]), theta[-1]
    else:
        limit = {q: richardson(steps[-2], limits[-2][q], steps[-1], limits[-1][q], p) for q in QUANTITIES}
        theta0 = richardson(steps[-2], theta[-2], steps[-1], theta[-1], p)
    i = list(steps).index(REPRODUCTION_STEP)
    shift = {q: abs(limits[i][q] - limit[q]) for q in LATE}
    shift.update({q: _sup(theta[i], theta0)[j] for j, q in enumerate(TRAJECTORY)})
    return {"steps_s": list(steps), "values": limits, "order": {q: [o[q] for o in orders] for q in (*LATE, *TRAJECTORY)},
            "limit": limit, "shift_at_reproduction_step": shift}


def _margins(v: dict, bound) -> dict[str, float]:
    """The signed margin g of each claim (held: bound g ≤ 0, elbow_larger g > 0, pressures g ≥ 0)."""
    return {
        "bound": max(v[LATE[0]] - bound[0], v[LATE[1]] - bound[1]),
        "elbow_larger": v[LATE[1]] - v[LATE[0]],
        "pressures": min(v["pressure_min_kPa"] - P_MIN_KPA, P_MAX_KPA - v["pressure_max_kPa"]),
    }


def _held(claim: str, g: float) -> bool:
    return g <= 0 if claim == "bound" else g > 0 if claim == "elbow_larger" else g >= 0


def _verdicts(runs: list[dict], limit: dict, repro: dict, bound) -> dict:
    g0 = _margins(repro, bound)
    cases = [(f"h = {r['step_s']:g} s, {r['substeps']} substeps", r) for r in runs]
    cases.append(("h → 0", limit))
    out = {}
    for c in CLAIMS:
        gs = [(label, _margins(v, bound)[c]) for label, v in cases]
        shift = max(abs(g - g0[c]) for _, g in gs)
        margin = abs(g0[c])
        out[c] = {
            "held": _held(c, g0[c]), "margin": margin, "shift": shift,
            "ratio": shift / margin if margin > 0 else math.inf,
            "flips": [label for label, g in gs if _held(c, g) != _held(c, g0[c])],
        }
    return out


def refine_experiment(name: str, length_unit: str = "m", steps: Sequence[float] = STEPS,
                      substeps: Sequence[int] = SUBSTEPS) -> dict:
    """The study of one experiment: its runs, integration at each step, sampling, verdicts."""
    if REPRODUCTION_STEP not in steps or 1 not in substeps:
        raise ValueError(f"the steps must include {REPRODUCTION_STEP} s and the substeps 1 (the reproduction's run)")
    steps = sorted(steps, reverse=True)
    runs, integration, limits = [], [], []
    for h in steps:
        at_h: dict[int, tuple[dict, np.ndarray]] = {}
        stride = round(steps[0] / h)  # θ compared at the coarsest step's points
        if abs(steps[0] / h - stride) > 1e-9:
            raise ValueError(f"each step must divide the coarsest, {steps[0]:g} s; {h:g} s does not")
        for n in sorted(substeps):
            loop = _scenario(name, length_unit, h, n).closed_loop()
            m = loop.experiment.rk4_steps
            if m not in at_h:  # e.g. 1 and 2 substeps requested at h = 0.02 s are both 2 RK4 steps
                values, theta = measure(loop, stride)
                at_h[m] = ({"step_s": h, "substeps": n, "rk4_steps": m, **values}, theta)
        ordered = [at_h[m] for m in sorted(at_h)]
        runs += [r for r, _ in ordered]
        result, theta_limit = _integration(h, [r for r, _ in ordered], [t for _, t in ordered])
        integration.append(result)
        limits.append(theta_limit)
    sampling = _sampling(steps, [i["limit"] for i in integration], limits)
    repro = next(r for r in runs if r["step_s"] == REPRODUCTION_STEP and r["substeps"] == 1)
    bound = _scenario(name, length_unit, REPRODUCTION_STEP).closed_loop().controller.error_bound
    return {
        "runs": runs, "integration": integration, "sampling": sampling, "reproduction": repro,
        "error_bound_rad": list(bound),
        "late_error_shift_rad": {q: max(abs(v[q] - repro[q]) for v in (*runs, sampling["limit"])) for q in LATE},
        "verdicts": _verdicts(runs, sampling["limit"], repro, bound),
    }


def cross_check(study: dict, length_unit: str, steps: Sequence[float] = CHECK_STEPS, fmu_dir=None) -> dict:
    """Each experiment of ``study`` (name → refine_experiment) rerun on the harness
    engine at ``steps`` with 1 substep; the worst |Δ| of each quantity against the
    reference's run of the same step."""
    from ..engines import run_scenario
    from ..errors import RunStopped
    from ..results import summarize

    worst = {q: 0.0 for q in QUANTITIES}
    count = 0
    for name, ex in study.items():
        for h in steps:
            ref = next(r for r in ex["runs"] if r["step_s"] == h and r["substeps"] == 1)
            sc = _scenario(name, length_unit, h)
            r = run_scenario(sc, engine="harness", fmu_dir=fmu_dir)
            if r.error is not None:
                raise RunStopped(f"{name} ({length_unit}, h = {h:g} s): {r.error}")
            s = summarize(r, sc.closed_loop(), {})
            got = dict(zip(LATE, s["max_error_after_transient_rad"]),
                       pressure_min_kPa=s["pressure_min_kPa"], pressure_max_kPa=s["pressure_max_kPa"])
            for q in QUANTITIES:
                worst[q] = max(worst[q], abs(got[q] - ref[q]))
            count += 1
    return {"engine": "harness", "steps_s": list(steps), "runs": count, "worst_abs_difference": worst}


def _order_cases(ex: dict, headline: bool = False) -> list[tuple[str, str, dict]]:
    """(kind, where, {quantity: order}) of one experiment's study: every step and every
    three consecutive steps, or (headline) the integration at the reproduction's step and
    the sampling of the three finest steps."""
    cases = [("integration", f"h = {i['step_s']:g} s", i["order"]) for i in ex["integration"]
             if not headline or i["step_s"] == REPRODUCTION_STEP]
    h, orders = ex["sampling"]["steps_s"], ex["sampling"]["order"]
    triples = range(len(h) - 3, len(h) - 2) if headline else range(len(h) - 2)
    cases += [("sampling", f"h = {h[i]:g}, {h[i + 1]:g}, {h[i + 2]:g} s", {q: v[i] for q, v in orders.items()})
              for i in triples if i >= 0]
    return cases


def order_violations(study: dict, quantities: Sequence[str] = TRAJECTORY, headline: bool = True) -> list[str]:
    """Every resolved observed order of ``quantities`` outside its nominal order ±
    tolerance (ORDERS), as text; headline: only the headline orders (_order_cases)."""
    bad = []
    for name, ex in study.items():
        for kind, where, orders in _order_cases(ex, headline):
            p0, tol = ORDERS[kind]
            bad += [f"{name}: {kind} order {orders[q]:.2f} of {q} at {where}" for q in quantities
                    if orders[q] is not None and abs(orders[q] - p0) > tol]
    return bad


def _order_summary(study: dict, kind: str, quantities: Sequence[str], headline: bool) -> dict:
    p0, tol = ORDERS[kind]
    ps = [o[q] for ex in study.values() for k, _, o in _order_cases(ex, headline) if k == kind for q in quantities]
    got = [p for p in ps if p is not None]
    return {"cases": len(ps), "resolved": len(got), "within_tolerance": sum(abs(p - p0) <= tol for p in got),
            "min": min(got, default=None), "max": max(got, default=None)}


def _summary(study: dict) -> dict:
    ratio, name, claim = max((v["ratio"], name, c) for name, ex in study.items() for c, v in ex["verdicts"].items())
    groups = {"trajectory": TRAJECTORY, "late_error": LATE}
    return {
        "largest_ratio": {"ratio": ratio, "experiment": name, "claim": claim},
        "flips": [f"{n}: {c} at {f}" for n, ex in study.items() for c, v in ex["verdicts"].items() for f in v["flips"]],
        "orders": {which: {kind: {g: _order_summary(study, kind, qs, which == "headline") for g, qs in groups.items()}
                           for kind in ORDERS} for which in ("headline", "all")},
        "order_violations": {which: {g: order_violations(study, qs, which == "headline") for g, qs in groups.items()}
                             for which in ("headline", "all")},
    }


def refine(names: Sequence[str] | None = None, length_units: Sequence[str] = ("m", "cm"),
           steps: Sequence[float] = STEPS, substeps: Sequence[int] = SUBSTEPS,
           check_steps: Sequence[float] | None = CHECK_STEPS, fmu_dir=None,
           echo: Callable[[str], None] = print) -> dict:
    """The whole study (see the module docstring), as refine.json holds it."""
    names = list(names or [n for n, *_ in PAPER_EXPERIMENTS])
    out: dict = {"steps_s": sorted(steps, reverse=True), "substeps": list(substeps), "reproduction_step_s": REPRODUCTION_STEP,
                 "resolution": RESOLUTION, "roundoff": ROUNDOFF, "orders": {k: list(v) for k, v in ORDERS.items()}, "length_units": {}}
    for lu in length_units:
        study = {}
        for name in names:
            study[name] = ex = refine_experiment(name, lu, steps, substeps)
            v = ex["verdicts"]
            echo(f"[{lu}] {name:18s} step study: shift / margin " + ", ".join(f"{c} {v[c]['ratio']:.3g}" for c in CLAIMS)
                 + ("" if not any(v[c]["flips"] for c in CLAIMS) else "  VERDICT FLIPS"))
        entry = {"experiments": study, "summary": _summary(study)}
        if check_steps:
            entry["cross_check"] = cross_check(study, lu, check_steps, fmu_dir)
            echo(f"[{lu}] harness cross-check at h = {', '.join(f'{h:g}' for h in check_steps)} s: worst |Δ| "
                 + ", ".join(f"{q} {d:.1e}" for q, d in entry["cross_check"]["worst_abs_difference"].items()))
        out["length_units"][lu] = entry
    return out
