"""``pmarm reproduce``: every experiment of Section VI, claim by claim, under both
readings of the coefficients' length unit (PHYSICS.md), with figures like the paper's.

Each experiment runs through the FMUs on the chosen engine (default: our harness) and,
as a cross-check of the FMU exchange, on the in-process reference; the numbers record
the largest difference between the two. A claim that fails is reported as failing,
with the measured Section V assumptions (5.1)–(5.2) that explain it. The markdown is
rendered by :mod:`harness.reproduce.report`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from pmarm_models.assumptions import SERIES as ASSUMPTION_SERIES, measure_assumptions
from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA
from pmarm_models.sliding_mode import SlidingModeParameters

from ..engines import ORACLE
from ..interrupts import Interrupted
from ..errors import RunStopped
from ..experiments import FIGURES, PAPER_EXPERIMENTS, experiment_data
from ..results import Result, summarize, write_atomic, write_json
from ..run import execute
from ..scenario import scenario_from_dict
from .excursions import band_warnings, excursions, quiet_band_warnings
from .report import markdown

__all__ = ["reproduce", "CLAIMS"]

_BOUND = SlidingModeParameters().error_bound
LENGTH_UNITS = ("m", "cm")
CLAIMS = {
    "bound": f"after the transient each joint's tracking error stays within Γ/μ = {_BOUND[0]:g} rad (5.14), (6.3)",
    "elbow_larger": "the elbow error is larger than the shoulder error",
    "pressures": f"all four muscle pressures stay within {P_MIN_KPA}–{P_MAX_KPA} kPa",
}


def _why(claim: str, s: dict, a: dict) -> str:
    """The reason a claim failed, from the measured sliding condition and assumptions."""
    if claim == "bound":
        late = a["late"]
        reasons = []
        for i, joint in enumerate(("shoulder", "elbow")):
            f = late["fraction_outside_boundary_layer"][i]
            if f > 0:
                reasons.append(
                    f"the {joint}'s σ{i + 1} leaves the boundary layer for {100 * f:.0f} % of t ≥ {s['transient_s']:g} s "
                    f"(max |σ{i + 1}| = {late['max_abs_sigma'][i]:.2f} > Γ{i + 1} = {a['Gamma'][i]:g}), so (5.14) does not apply: "
                    f"the switching gain k{i + 1} does not dominate a drift error |â{i + 1} − a{i + 1}| up to {late['max_drift_error'][i]:.1f} rad/s² "
                    f"(A{i + 1} = {a['A'][i]:g}) while the true gain is down to {late['min_gain_fraction'][i]:.2f} of the model's (1 + Δ{i + 1}{i + 1})"
                )
        if not s["pressures_in_band"]:
            reasons.append("and the pressures leave the model's valid band")
        return "; ".join(reasons) or (
            "σ stays in the boundary layer after the transient, but the error is still decaying from the transient "
            "(the bound (5.14) is asymptotic)"
        )
    if claim == "elbow_larger":
        e = s["max_error_after_transient_rad"]
        return f"shoulder {e[0]:.4f} rad ≥ elbow {e[1]:.4f} rad: (5.14) bounds each joint alone and does not order them"
    lo, hi = s["pressure_min_kPa"], s["pressure_max_kPa"]
    side = []
    if lo < P_MIN_KPA:
        side.append(f"min {lo:.1f} < {P_MIN_KPA}")
    if hi > P_MAX_KPA:
        side.append(f"max {hi:.1f} > {P_MAX_KPA}")
    return "the commanded Δp drives a muscle out of the band (" + ", ".join(side) + "); Section IV's nominal pressures leave too little margin for this plant"


def _series(r: Result) -> dict[str, list[float]]:
    """The signals measure_assumptions reads, from a result's instance columns."""
    inst = {n: ("trajectory" if n.endswith("_ref") else "controller" if n in ("dp_s", "dp_e", "k1", "k2") else "plant")
            for n in ASSUMPTION_SERIES if n != "time"}
    return {"time": list(r.time), **{n: list(r[f"{i}.{n}"]) for n, i in inst.items()}}


def _completed(outcome, what: str):
    """``outcome``, or Interrupted / RunStopped when its run did not complete."""
    if outcome.stop == "interrupted":
        raise Interrupted(outcome.error)
    if outcome.stop == "stopped":
        raise RunStopped(f"{what}: {outcome.error}")
    return outcome


def _held(s: dict) -> dict[str, bool]:
    return {"bound": s["within_bound"], "elbow_larger": s["elbow_error_exceeds_shoulder"], "pressures": s["pressures_in_band"]}


def reproduce(out: Path, engine: str = "harness", fmu_dir: Path | None = None, echo: Callable[[str], None] = print,
              refine: bool = False) -> dict:
    """Run everything; write out/report.md, out/reproduction.json and the figures; with
    ``refine`` also the step study (:mod:`.refine`): out/refine.json, its figure, and its
    column and section in the report."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rep: dict = {"engine": engine, "length_units": {}, "claims": CLAIMS}
    with quiet_band_warnings():  # one warning per excursion instead, naming the run
        _reproduce(rep, out, engine, fmu_dir, echo)
    write_json(out / "reproduction.json", rep)
    study = _refine(out, fmu_dir, echo) if refine else None
    write_atomic(out / "report.md", lambda f: f.write(markdown(rep, study)))
    echo(f"{out / 'report.md'}")
    return rep


def _reproduce(rep: dict, out: Path, engine: str, fmu_dir: Path | None, echo) -> None:
    import logging

    log, runs_out = logging.getLogger("pmarm.reproduce"), []
    for lu in LENGTH_UNITS:
        runs: dict[str, dict] = {}
        results: dict[str, Result] = {}
        for name, section, path, cset, mass in PAPER_EXPERIMENTS:
            sc = scenario_from_dict(experiment_data(name, lu), name)
            outcome = _completed(execute(sc, engine, fmu_dir=fmu_dir), f"{name} ({lu})")
            r, loop = outcome.result, outcome.loop
            by_engine = {engine: r}
            ref = by_engine[ORACLE] if ORACLE in by_engine else _completed(execute(sc, ORACLE, loop=loop), name).result
            s = summarize(r, loop, {}, outcome.metrics)
            s.pop("scenario")
            a = measure_assumptions(loop, _series(r))
            diff = max(float(np.max(np.abs(r[f"plant.theta{j}"] - ref[f"plant.theta{j}"]))) for j in (1, 2))
            held = _held(s)
            runs[name] = {
                "section": section, "path": path, "coefficients": cset, "mass_kg": mass,
                "summary": s, "assumptions": a, "claims": held,
                "why": {c: _why(c, s, a) for c, ok in held.items() if not ok},
                "max_theta_difference_vs_reference_rad": diff,
            }
            results[name] = r
            spans = excursions(r.time, r["plant.pressure_in_band"])
            for line in band_warnings(f"{name} ({lu})", spans):
                log.warning("%s", line)
            runs_out += [f"{name} ({lu})"] if spans else []
            e = s["max_error_after_transient_rad"]
            echo(f"[{lu}] {name:18s} late error {e[0]:.4f} / {e[1]:.4f} rad, P {s['pressure_min_kPa']:.1f}–{s['pressure_max_kPa']:.1f} kPa, claims {'/'.join('ok' if v else 'FAIL' for v in held.values())}")
        fig_dir = out / ("figures" if lu == "m" else "figures_cm")
        figs = _figures(results, fig_dir)
        first = next(iter(runs.values()))
        rep["length_units"][lu] = {"runs": runs, "figures": [str(f.relative_to(out)) for f in figs],
                                   "nominal_pressures_kPa": first["summary"]["nominal_pressures_kPa"]}
    if len(runs_out) > 1:
        total = sum(len(PAPER_EXPERIMENTS) for _ in LENGTH_UNITS)
        log.warning("the commanded pressures left the valid band in %d of %d runs (report.md: the pressures claim)",
                    len(runs_out), total)


def _refine(out: Path, fmu_dir: Path | None, echo: Callable[[str], None]) -> dict:
    """The step study: out/refine.json and its figure."""
    from .refine import refine
    from .refine_report import FIGURE, plot_late_errors

    study = refine(fmu_dir=fmu_dir, echo=echo)
    write_json(out / "refine.json", study)
    plot_late_errors(study["length_units"]["m"], out / FIGURE, "Late errors against the communication step, x in m")
    return study


def _figures(results: dict[str, Result], fig_dir: Path) -> list[Path]:
    from ..plots import plot_effort, plot_error_comparison, plot_path

    files = []
    for fig, (kind, what) in FIGURES.items():
        f = fig_dir / f"{fig}.png"
        if kind == "path":
            plot_path(results[what], f"Spatial tracking, {what.replace('_', ', ')}", f)
        elif kind == "effort":
            plot_effort(results[what], f"Control effort, {what.replace('_', ', ')}", f)
        else:
            sets = {f"coefficient {n.split('_')[1]}": results[n] for n in results if n.startswith(what + "_") and not n.endswith("kg")}
            plot_error_comparison(sets, 2, _BOUND[1], f"Elbow tracking errors, {what} path, 10 kg", f)
        files.append(f)
    return files
