"""The step study (:func:`harness.reproduce.refine.refine`) as markdown and one figure."""
from __future__ import annotations

from pathlib import Path

from .refine import CLAIMS, LATE, ORDERS, REPRODUCTION_STEP, TRAJECTORY

__all__ = ["FIGURE", "claim_column", "markdown_section", "plot_late_errors"]

FIGURE = "figures/step_late_errors.png"  # relative to the reproduction's folder
CLAIM_LABELS = {"bound": "bound", "elbow_larger": "elbow > shoulder", "pressures": "band"}


def _p(v) -> str:
    return "–" if v is None else f"{v:.2f}"


def _pair(d: dict, keys, fmt: str = "{:.1e}") -> str:
    return " / ".join("–" if d[k] is None else fmt.format(d[k]) for k in keys)


def claim_column(ex: dict | None) -> str:
    """The claims table's cell for one experiment: shift / margin of each verdict over the
    steps, and whether any flips (– if the study did not run it)."""
    if ex is None:
        return "–"
    v = ex["verdicts"]
    ratios = " · ".join(f"{v[c]['ratio']:.1e}" for c in CLAIMS)
    flips = [c for c in CLAIMS if v[c]["flips"]]
    return ratios + (" — no flip" if not flips else " — **flips: " + ", ".join(CLAIM_LABELS[c] for c in flips) + "**")


def _late_table(study: dict, steps) -> list[str]:
    L = ["| experiment | " + " | ".join(f"h = {h:g} s" for h in steps) + " | h → 0 |",
         "|---|" + "---|" * (len(steps) + 1)]
    for name, ex in study.items():
        by_h = {r["step_s"]: r for r in ex["runs"] if r["substeps"] == 1}
        cells = [_pair(by_h[h], LATE, "{:.6f}") for h in steps] + [_pair(ex["sampling"]["limit"], LATE, "{:.6f}")]
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    return L


def _order_table(study: dict) -> list[str]:
    L = ["| experiment | integration error at 0.01 s, θ [rad] | integration order at 0.01 s: θ · late | "
         "sampling shift 0.01 s → 0: θ · late [rad] | sampling order (0.005, 0.0025, 0.001 s): θ · late |",
         "|---|---|---|---|---|"]
    for name, ex in study.items():
        i = next(x for x in ex["integration"] if x["step_s"] == REPRODUCTION_STEP)
        s = ex["sampling"]
        err = {q: i["error"][q][0] for q in TRAJECTORY}
        last = {q: v[-1] if v else None for q, v in s["order"].items()}
        sh = s["shift_at_reproduction_step"]
        L.append(f"| {name} | {_pair(err, TRAJECTORY)} | {_pair(i['order'], TRAJECTORY, '{:.2f}')} · "
                 f"{_pair(i['order'], LATE, '{:.2f}')} | {_pair(sh, TRAJECTORY)} · {_pair(sh, LATE)} | "
                 f"{_pair(last, TRAJECTORY, '{:.2f}')} · {_pair(last, LATE, '{:.2f}')} |")
    return L


def _verdict_table(study: dict) -> list[str]:
    L = ["| experiment | late error at 0.01 s [rad] | distance to Γ/μ [rad] | shift over the steps [rad] | "
         "shift / margin: bound · elbow > shoulder · band | flips |",
         "|---|---|---|---|---|---|"]
    for name, ex in study.items():
        r, b, v = ex["reproduction"], ex["error_bound_rad"], ex["verdicts"]
        dist = {q: abs(b[j] - r[q]) for j, q in enumerate(LATE)}
        flips = "; ".join(f"{CLAIM_LABELS[c]} at {', '.join(v[c]['flips'])}" for c in CLAIMS if v[c]["flips"]) or "none"
        ratios = " · ".join(f"{v[c]['ratio']:.1e}" for c in CLAIMS)
        L.append(f"| {name} | {_pair(r, LATE, '{:.4f}')} | {_pair(dist, LATE, '{:.4f}')} | "
                 f"{_pair(ex['late_error_shift_rad'], LATE)} | {ratios} | {flips} |")
    return L


def _orders_sentence(summary: dict) -> str:
    parts = []
    for kind in ORDERS:
        p0, tol = ORDERS[kind]
        for g, label in (("trajectory", "θ"), ("late_error", "late errors")):
            o = summary["orders"]["headline"][kind][g]
            a = summary["orders"]["all"][kind][g]
            parts.append(f"{kind}, {label}: {o['within_tolerance']} of {o['resolved']} headline orders within {p0:g} ± {tol:g} "
                         f"(range {_p(o['min'])}–{_p(o['max'])}; over every step or triple {a['within_tolerance']} of {a['resolved']}, "
                         f"{_p(a['min'])}–{_p(a['max'])})")
    return "; ".join(parts) + "."


def markdown_section(refine: dict) -> list[str]:
    """The report's section on the step: per reading, the late errors per step, the
    orders, the verdicts' margins; the figure (default reading)."""
    steps = refine["steps_s"]
    L = ["## Dependence on the step: integration and controller sampling", ""]
    L.append(f"Every experiment ran again on the in-process reference at h = {', '.join(f'{h:g}' for h in steps)} s, each with "
             f"{', '.join(str(n) for n in refine['substeps'])} RK4 substeps requested (at least ceil(h / 0.01 s) taken). "
             "Integration: at a fixed h (a fixed sampling) against the RK4 step, limit by Richardson extrapolation (order 4). "
             "Sampling: the integration-converged values against h, limit h → 0 by Richardson extrapolation (order 1). "
             "θ: the joint angles' largest difference over the run between two solutions; late: the late errors. "
             f"An order needs a shift above {refine['resolution']:g} rad (and a finer difference above {refine['roundoff']:g} rad); "
             "– marks one below. Shift / margin: the largest change of a claim's signed margin over every run and h → 0, "
             "over its distance from the threshold at h = 0.01 s; a verdict flips only where that ratio reaches 1. "
             "Numbers: `refine.json`.")
    for lu, d in refine["length_units"].items():
        study, s = d["experiments"], d["summary"]
        L += ["", f"### Coefficients' length unit: {lu}", ""]
        L.append("Late errors shoulder / elbow [rad] with 1 substep requested, and the limit h → 0:")
        L += ["", *_late_table(study, steps), "", *_order_table(study), "", *_verdict_table(study), ""]
        r = s["largest_ratio"]
        L.append(f"Orders — {_orders_sentence(s)} Largest shift / margin: {r['ratio']:.2e} ({r['experiment']}, "
                 f"{CLAIM_LABELS[r['claim']]}); verdicts that flip: {len(s['flips'])}.")
        L += ["", "The late error is the largest |θ̃| over the communication points after the transient: on the spline "
              "mostly the value at its last point, on the line and the circle an interior peak sampled on the grid of h, "
              "which adds a term of order h² that depends on where the grid falls on the peak. Where the first-order "
              "shift is small against that term, or σ leaves the boundary layer (the control saturates), three steps "
              "give no clean order of a late error; the orders of θ are those of the method."]
        if "cross_check" in d:
            c = d["cross_check"]
            L += ["", f"Cross-check on the harness engine (the three FMUs) at h = {', '.join(f'{h:g}' for h in c['steps_s'])} s, "
                  f"{c['runs']} runs: worst |Δ| against the reference " +
                  ", ".join(f"{q} {v:.1e}" for q, v in c["worst_abs_difference"].items()) + "."]
        if lu == next(iter(refine["length_units"])):
            L += ["", f"![late errors against the step]({FIGURE})"]
    return L


def plot_late_errors(refine_lu: dict, path: Path, title: str) -> Path:
    """Late error against h per experiment (log-log), both joints, with the bound and the limit h → 0."""
    import matplotlib.pyplot as plt

    from ..plots import save_figure

    study = refine_lu["experiments"]
    cols = 3
    rows = -(-len(study) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.7 * rows), squeeze=False, sharex=True)
    for ax, (name, ex) in zip(axes.flat, study.items()):
        runs = sorted((r for r in ex["runs"] if r["substeps"] == 1), key=lambda r: r["step_s"])
        h = [r["step_s"] for r in runs]
        for j, (q, label) in enumerate(zip(LATE, ("shoulder", "elbow"))):
            ax.loglog(h, [r[q] for r in runs], "o-", color=f"C{j}", ms=3.5, lw=1.2, label=label)
            ax.axhline(ex["sampling"]["limit"][q], color=f"C{j}", ls=":", lw=0.9)
        ax.axhline(ex["error_bound_rad"][1], color="r", ls="--", lw=1.0, label="Γ/μ")
        ax.axvline(REPRODUCTION_STEP, color="0.6", lw=0.7)
        ax.set_title(name, fontsize=9)
        ax.tick_params(which="both", labelsize=7)
    for ax in axes.flat[len(study):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("h [s]", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("late error [rad]", fontsize=8)
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(title + " (dotted: h → 0; grey: the reproduction's h)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
