"""Analysis of a sweep's rows: claims, worst samples, coefficient sensitivity, the
robustness map over (path, mass, spread) (:mod:`.maps`), the chunked engine's
cross-check, outputs."""
from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA

from ..results import write_atomic
from . import sweep_engine
from .maps import map_cells
from .store import COEFFICIENT_COLUMNS, FLAG_COLUMNS, JOINTS

if TYPE_CHECKING:
    from .plan import SweepPlan

__all__ = ["analyze", "check_failure", "spearman", "spearman_test", "write_outputs", "SUMMARY_NAME", "SENSITIVITY_NAME"]

SUMMARY_NAME = "summary.json"
SENSITIVITY_NAME = "sensitivity.csv"
WORST = 10  # worst samples listed in summary.json
FAILURES_LISTED = 20


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman's rank correlation ρ of two samples (NaN when either is constant)."""
    return spearman_test(x, y)[0]


def spearman_test(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """(ρ, two-sided p) from scipy.stats.spearmanr; (NaN, NaN) when either is constant."""
    if len(set(x)) < 2 or len(set(y)) < 2:
        return float("nan"), float("nan")
    from scipy import stats  # imported here: only the sweep's analysis needs scipy

    res = stats.spearmanr(x, y)
    return float(res.statistic), float(res.pvalue)


def _sensitivity(ok: list[dict]) -> dict | None:
    """Coefficients ranked by |ρ| with each joint's late error."""
    n = len(ok)
    if n < 3:
        return None
    out: dict = {
        "method": "Spearman rank correlation of each drawn coefficient with each joint's late error "
        "(max |error| for t >= transient), over the completed rows; two-sided p (scipy.stats.spearmanr)",
        "n": n,
    }
    for joint in JOINTS:
        err = [r[f"late_error_{joint}_rad"] for r in ok]
        ranked = []
        for col in COEFFICIENT_COLUMNS:
            rho, p = spearman_test([r[col] for r in ok], err)
            finite = math.isfinite(rho)
            ranked.append({"coefficient": col, "rho": rho if finite else None, "p": p if finite else None})
        ranked.sort(key=lambda d: -abs(d["rho"]) if d["rho"] is not None else 0.0)
        out[joint] = ranked
    out["dominant"] = {j: out[j][0]["coefficient"] for j in JOINTS}
    return out


def _fraction(k: int, n: int) -> float | None:
    return k / n if n else None


def _claims(ok: list[dict], n_finished: int) -> dict:
    within = sum(r["within_bound"] for r in ok)
    claims = {
        k: {"holds": int(sum(r[k] for r in ok)), "of": len(ok), "fraction": _fraction(int(sum(r[k] for r in ok)), len(ok))}
        for k in FLAG_COLUMNS
    }
    return {"fraction_within_bound": _fraction(int(within), n_finished), "claims": claims}


def _stats(values: list[float]) -> dict | None:
    if not values:
        return None
    a = np.asarray(values)
    return {"min": float(a.min()), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def analyze(rows: list[dict], plan: SweepPlan) -> dict:
    """summary.json of a sweep from its stored rows.

    fraction_within_bound counts over every finished row (a failed simulation is not
    within the bound); the per-claim fractions count over the completed rows.
    """
    bound = list(plan.error_bound)
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
    lost = [r for r in rows if r["status"] == "lost"]
    finished = len(ok) + len(failed)

    def severity(r: dict) -> float:
        return max(r["late_error_shoulder_rad"] / bound[0], r["late_error_elbow_rad"] / bound[1])

    worst = sorted(ok, key=severity, reverse=True)[:WORST]
    summary: dict = {
        "sweep": {
            "samples": plan.samples,
            "spread": plan.spread,
            "spreads": list(plan.spreads),
            "seed": plan.seed,
            "paths": list(plan.paths),
            "masses_kg": list(plan.masses),
            "engine": plan.engine,
            "nominal": "ideal coefficients (Section II), each drawn uniformly within ±spread",
            "length_unit": plan.scenario.actuator.length_unit,
        },
        "planned": plan.n_rows,
        "count": finished,
        "completed": len(ok),
        "failed": len(failed),
        "missing": plan.n_rows - finished,
        "lost": len(lost),
        **_claims(ok, finished),
        "error_bound_rad": bound,
        "pressure_band_kPa": [P_MIN_KPA, P_MAX_KPA],
        "late_error_rad": {j: _stats([r[f"late_error_{j}_rad"] for r in ok]) for j in JOINTS},
        "pressure_kPa": {
            "min": _stats([r["pressure_min_kPa"] for r in ok]),
            "max": _stats([r["pressure_max_kPa"] for r in ok]),
        },
        "worst_samples": [
            {
                "sample_id": r["sample_id"],
                "path": r["path"],
                "mass_kg": r["mass"],
                "spread": r["spread"],
                "late_error_rad": [r["late_error_shoulder_rad"], r["late_error_elbow_rad"]],
                "late_error_over_bound": severity(r),
                "pressure_kPa": [r["pressure_min_kPa"], r["pressure_max_kPa"]],
                "within_bound": bool(r["within_bound"]),
                "coefficients": {c: r[c] for c in COEFFICIENT_COLUMNS},
            }
            for r in worst
        ],
        "failures": [
            {**_where(r), "error": r["error"]}
            for r in failed[:FAILURES_LISTED]
        ],
        "lost_rows": [
            {**_where(r), "error": r["error"]}
            for r in lost[:FAILURES_LISTED]
        ],
        "sensitivity": _sensitivity(ok),
        "map": map_cells(rows),
        "check": _check(rows, plan),
    }
    if len(plan.paths) * len(plan.masses) * len(plan.spreads) > 1:
        summary["by_case"] = _by_case(rows, plan)
    return summary


def _where(r: dict) -> dict:
    return {"sample_id": r["sample_id"], "path": r["path"], "mass_kg": r["mass"], "spread": r["spread"]}


def _check(rows: list[dict], plan: SweepPlan) -> dict | None:
    """A chunked engine's cross-check over the FMUs: rows checked, the worst |Δ|, the rows
    beyond the tolerance (None for an engine without a checker)."""
    from .chunks import CHECK_TOLERANCE_RAD

    checker = sweep_engine(plan.engine).checked_by
    if checker is None:
        return None
    checked = [r for r in rows if r.get("check_delta_rad") is not None]
    bad = [r for r in checked if not r["check_delta_rad"] <= CHECK_TOLERANCE_RAD]
    worst = max(checked, key=lambda r: r["check_delta_rad"], default=None)

    def delta(r: dict) -> float | None:  # inf (one engine failed, the other not) is no JSON number
        return r["check_delta_rad"] if math.isfinite(r["check_delta_rad"]) else None

    return {
        "engine": f"{checker} (the three FMUs under the harness master)",
        "what": "max over both joints of |late error (batch) - late error (harness)|; null: one engine failed, the other not",
        "tolerance_rad": CHECK_TOLERANCE_RAD,
        "rows": len(checked),
        "worst_delta_rad": None if worst is None else delta(worst),
        "worst": None if worst is None else _where(worst),
        "mismatched": len(bad),
        "mismatches": [{**_where(r), "delta_rad": delta(r)} for r in bad[:FAILURES_LISTED]],
    }


def check_failure(summary: dict) -> str | None:
    """The message of a failed cross-check (None if it passed or did not run)."""
    c = summary.get("check")
    if not c or not c["mismatched"]:
        return None
    named = ", ".join(
        f"sample {m['sample_id']} ({m['path']}, {m['mass_kg']:g} kg, spread {m['spread']:g}: "
        + ("one engine failed, the other did not" if m["delta_rad"] is None else f"|Δ| = {m['delta_rad']:.3g} rad")
        + ")"
        for m in c["mismatches"][:5]
    )
    more = f" and {c['mismatched'] - 5} more" if c["mismatched"] > 5 else ""
    return (f"cross-check failed: the harness engine over the FMUs differs from the batch engine by more than "
            f"{c['tolerance_rad']:g} rad on {c['mismatched']} of {c['rows']} checked row(s): {named}{more}")


def _by_case(rows: list[dict], plan: SweepPlan) -> list[dict]:
    """The claims and late errors of each (path, mass, spread) of the grid."""
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((r["path"], r["mass"], r["spread"]), []).append(r)
    cases = []
    for p, m, s in itertools.product(plan.paths, plan.masses, plan.spreads):
        sub = groups.get((p, m, s), [])
        sub_ok = [r for r in sub if r["status"] == "ok"]
        sub_fin = sum(r["status"] in ("ok", "failed") for r in sub)
        sens = _sensitivity(sub_ok)
        cases.append(
            {
                "path": p,
                "mass_kg": m,
                "spread": s,
                "count": sub_fin,
                "completed": len(sub_ok),
                **_claims(sub_ok, sub_fin),
                "late_error_rad": {j: _stats([r[f"late_error_{j}_rad"] for r in sub_ok]) for j in JOINTS},
                "dominant": sens["dominant"] if sens else None,
            }
        )
    return cases


def _write_sensitivity_table(out: Path, sensitivity: dict) -> None:
    """DIR/sensitivity.csv: one line per coefficient, ranked by its largest |ρ|."""
    by = {j: {d["coefficient"]: d for d in sensitivity[j]} for j in JOINTS}

    def strength(c: str) -> float:
        return max(abs(by[j][c]["rho"] or 0.0) for j in JOINTS)

    def cell(v) -> str:
        return "" if v is None else f"{v:.6g}"

    lines = ["coefficient," + ",".join(f"rho_{j},p_{j}" for j in JOINTS)]
    for c in sorted(COEFFICIENT_COLUMNS, key=strength, reverse=True):
        lines.append(c + "," + ",".join(f"{cell(by[j][c]['rho'])},{cell(by[j][c]['p'])}" for j in JOINTS))
    write_atomic(out / SENSITIVITY_NAME, lambda f: f.write("\n".join(lines) + "\n"))


def write_outputs(out: Path, summary: dict, rows: list[dict], plan: SweepPlan, plots: bool) -> None:
    """DIR/summary.json, DIR/sensitivity.csv and the figures (each written atomically)."""
    files: list[str] = []
    ok = [r for r in rows if r["status"] == "ok"]
    if summary.get("sensitivity"):
        _write_sensitivity_table(out, summary["sensitivity"])
        files.append(SENSITIVITY_NAME)
    if plots and ok:
        from .plots import save_sweep_figures

        files += [p.name for p in save_sweep_figures(ok, summary, out)]
        if len(summary["map"]) > 1:
            from .map_plots import save_map_figures

            files += [p.name for p in save_map_figures(summary["map"], out, summary["error_bound_rad"])]
    summary["files"] = files
    write_atomic(out / SUMMARY_NAME, lambda f: (json.dump(summary, f, indent=2), f.write("\n")))


