"""The reproduction's numbers (:func:`harness.reproduce.run.reproduce`) as markdown."""
from __future__ import annotations

from pathlib import Path

from pmarm_models.equilibrium import PAPER_PRINTED

__all__ = ["markdown"]


def markdown(rep: dict, refine: dict | None = None) -> str:
    """The report; with ``refine`` (the step study, refine.refine) the claims tables gain
    a column on the step and the report a section on it."""
    from .refine_report import claim_column, markdown_section

    L = ["# Reproduction of Lilly & Quesada, Section VI", ""]
    L.append(f"Engine: **{rep['engine']}** (the three FMUs co-simulated by our fmpy master) — every run also "
             "ran on the in-process reference; the column Δθ gives the largest difference between the two.")
    L.append("")
    L.append("## Section IV: nominal pressures")
    L.append("")
    L.append("| reading | P0bs | P0ts (4.3) | P0be (4.8) | P0te | paper prints P0ts / P0be |")
    L.append("|---|---|---|---|---|---|")
    for lu, d in rep["length_units"].items():
        p = d["nominal_pressures_kPa"]
        L.append(f"| x in {lu} | {p[0]:.1f} | {p[1]:.1f} | {p[2]:.1f} | {p[3]:.1f} | {PAPER_PRINTED['P0ts']} / {PAPER_PRINTED['P0be']} |")
    L.append("")
    L.append(f"Neither reading gives the printed {PAPER_PRINTED['P0ts']} / {PAPER_PRINTED['P0be']} kPa: the formulas (4.3)–(4.10) with the ideal "
             "coefficients and 10 kg links give the values above; we use the computed values (PHYSICS.md).")
    L.append("")
    L.append("## Claims")
    L.append("")
    for c, text in rep["claims"].items():
        L.append(f"- **{c}**: {text}")
    for lu, d in rep["length_units"].items():
        L.append("")
        L.append(f"### Coefficients' length unit: {lu}" + (" (default reading)" if lu == "m" else " (physical variant: K, B ×100)"))
        L.append("")
        step = (refine or {}).get("length_units", {}).get(lu)
        L.append("| experiment | late error shoulder / elbow [rad] | pressures [kPa] | bound | elbow > shoulder | pressures in band | Δθ vs reference [rad] |"
                 + (f" step {max(refine['steps_s']):g}–{min(refine['steps_s']):g} s: shift / margin (bound · elbow · band) |" if step else ""))
        L.append("|---|---|---|---|---|---|---|" + ("---|" if step else ""))
        for name, r in d["runs"].items():
            s, h = r["summary"], r["claims"]
            e = s["max_error_after_transient_rad"]
            mark = lambda ok: "held" if ok else "**failed**"  # noqa: E731
            L.append(f"| {name} | {e[0]:.4f} / {e[1]:.4f} | {s['pressure_min_kPa']:.1f}–{s['pressure_max_kPa']:.1f} | "
                     f"{mark(h['bound'])} | {mark(h['elbow_larger'])} | {mark(h['pressures'])} | {r['max_theta_difference_vs_reference_rad']:.1e} |"
                     + (f" {claim_column(step['experiments'].get(name))} |" if step else ""))
        n_runs = len(d["runs"])
        n51 = sum(all(r["assumptions"]["late"]["drift_bound_holds"]) for r in d["runs"].values())
        n52 = sum(r["assumptions"]["late"]["gain_bound_holds"] for r in d["runs"].values())
        L.append("")
        L.append(f"Section V's assumptions with the paper's constants (A = (12.5, 15), δ = diag(0.5, 0.5)), measured "
                 f"for t ≥ 1 s: (5.1) holds in {n51} of {n_runs} runs, (5.2) in {n52} of {n_runs} — they are violated "
                 "also where every claim holds, so they are sufficient, not necessary. What separates the failing runs "
                 "is whether σ stays in the boundary layer |σ_i| ≤ Γ_i after the transient (`pmarm_models.assumptions`):")
        L.append("")
        L.append("| experiment | (5.1) max|â−a| late [rad/s²] | (5.2) max|Δ| late | min 1+Δ_ii | max |σ| late | |σ| > Γ (late) |")
        L.append("|---|---|---|---|---|---|")
        for name, r in d["runs"].items():
            la = r["assumptions"]["late"]
            D = la["max_Delta"]
            L.append(f"| {name} | {la['max_drift_error'][0]:.1f} / {la['max_drift_error'][1]:.1f} | "
                     f"[[{D[0][0]:.2f}, {D[0][1]:.2f}], [{D[1][0]:.2f}, {D[1][1]:.2f}]] | "
                     f"{la['min_gain_fraction'][0]:.2f} / {la['min_gain_fraction'][1]:.2f} | "
                     f"{la['max_abs_sigma'][0]:.2f} / {la['max_abs_sigma'][1]:.2f} | "
                     f"{100 * la['fraction_outside_boundary_layer'][0]:.0f} % / {100 * la['fraction_outside_boundary_layer'][1]:.0f} % |")
        fails = [(n, c, w) for n, r in d["runs"].items() for c, w in r["why"].items()]
        if fails:
            L.append("")
            L.append("Why the failed claims fail:")
            L.append("")
            for n, c, w in fails:
                L.append(f"- {n}, {c}: {w}")
        L.append("")
        for f in d["figures"]:
            L.append(f"![{Path(f).stem}]({f})")
        L.append("")
    if refine:
        L += [*markdown_section(refine), ""]
    return "\n".join(L) + "\n"
