"""The step study (:func:`harness.reproduce.refine.refine`) as markdown and one figure."""
from __future__ import annotations

from pathlib import Path

from pmarm_models.plant import MAX_INTERNAL_STEP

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


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _late_row(ex: dict, steps) -> list[str]:
    by_h = {r["step_s"]: r for r in ex["runs"] if r["substeps"] == 1}
    return [_pair(by_h[h], LATE, "{:.6f}") for h in steps] + [_pair(ex["sampling"]["limit"], LATE, "{:.6f}")]


def _order_row(ex: dict) -> list[str]:
    i = next(x for x in ex["integration"] if x["step_s"] == REPRODUCTION_STEP)
    s = ex["sampling"]
    err = {q: i["error"][q][0] for q in TRAJECTORY}
    last = {q: v[-1] if v else None for q, v in s["order"].items()}
    sh = s["shift_at_reproduction_step"]
    return [_pair(err, TRAJECTORY), f"{_pair(i['order'], TRAJECTORY, '{:.2f}')} · {_pair(i['order'], LATE, '{:.2f}')}",
            f"{_pair(sh, TRAJECTORY)} · {_pair(sh, LATE)}", f"{_pair(last, TRAJECTORY, '{:.2f}')} · {_pair(last, LATE, '{:.2f}')}"]


def _verdict_row(ex: dict) -> list[str]:
    r, b, v = ex["reproduction"], ex["error_bound_rad"], ex["verdicts"]
    dist = {q: abs(b[j] - r[q]) for j, q in enumerate(LATE)}
    flips = "; ".join(f"{CLAIM_LABELS[c]} at {', '.join(v[c]['flips'])}" for c in CLAIMS if v[c]["flips"]) or "none"
    return [_pair(r, LATE, "{:.4f}"), _pair(dist, LATE, "{:.4f}"), _pair(ex["late_error_shift_rad"], LATE),
            " · ".join(f"{v[c]['ratio']:.1e}" for c in CLAIMS), flips]


def _tables(study: dict, steps) -> list[str]:
    """The late errors per step, the orders and the verdicts' margins, one row per experiment."""
    names = list(study)
    late = _table(["experiment", *(f"h = {h:g} s" for h in steps), "h → 0"],
                  [[n, *_late_row(study[n], steps)] for n in names])
    h0, finest = f"{REPRODUCTION_STEP:g} s", ", ".join(f"{h:g}" for h in steps[-3:])
    orders = _table(["experiment", f"integration error at {h0}, θ [rad]", f"integration order at {h0}: θ · late",
                     f"sampling shift {h0} → 0: θ · late [rad]", f"sampling order ({finest} s): θ · late"],
                    [[n, *_order_row(study[n])] for n in names])
    verdicts = _table(["experiment", f"late error at {h0} [rad]", "distance to Γ/μ [rad]", "shift over the steps [rad]",
                       "shift / margin: bound · elbow > shoulder · band", "flips"],
                      [[n, *_verdict_row(study[n])] for n in names])
    return [*late, "", *orders, "", *verdicts]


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
             f"{', '.join(str(n) for n in refine['substeps'])} RK4 substeps requested (at least ceil(h / {MAX_INTERNAL_STEP:g} s) taken). "
             "Integration: at a fixed h (a fixed sampling) against the RK4 step, limit by Richardson extrapolation (order 4). "
             "Sampling: the integration-converged values against h, limit h → 0 by Richardson extrapolation (order 1). "
             "θ: the joint angles' largest difference over the run between two solutions; late: the late errors. "
             f"An order needs a shift above {refine['resolution']:g} rad (and a finer difference above {refine['roundoff']:g} rad); "
             "– marks one below. Shift / margin: the largest change of a claim's signed margin over every run and h → 0, "
             f"over its distance from the threshold at h = {REPRODUCTION_STEP:g} s; a verdict flips only where that ratio reaches 1. "
             "Numbers: `refine.json`.")
    for lu, d in refine["length_units"].items():
        study, s = d["experiments"], d["summary"]
        L += ["", f"### Coefficients' length unit: {lu}", ""]
        L.append("Late errors shoulder / elbow [rad] with 1 substep requested, and the limit h → 0:")
        L += ["", *_tables(study, steps), ""]
        r = s["largest_ratio"]
        L.append(f"Orders — {_orders_sentence(s)} Largest shift / margin: {r['ratio']:.2e} ({r['experiment']}, "
                 f"{CLAIM_LABELS[r['claim']]}); verdicts that flip: {len(s['flips'])}.")
        L += ["", "The late error is the largest |θ̃| over the communication points after the transient: on the spline "
              "mostly the value at its last point, on the line and the circle an interior peak sampled on the grid of h, "
              "which adds a term of order h² that depends on where the grid falls on the peak: where the first-order "
              "shift is small against that term, three steps give no clean order of a late error, while θ's orders "
              "measure the method. Where σ leaves the boundary layer after the transient (the control saturates and "
              "switches; the section on the claims gives the fraction of the time), the sampled switching makes the "
              "dependence on h irregular, of θ too."]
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
