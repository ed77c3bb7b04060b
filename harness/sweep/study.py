"""The robustness study of docs/robustness/: from the output folder of a batch sweep over
(path, mass, spread) to ``map.json``, the figures and the numbers of its report.

``pmarm study OUT DOCS`` (:mod:`harness.cli.study`; ``make robustness`` runs it after the sweep):

* the map's cells (summary.json's ``map``: :mod:`harness.sweep.maps`), the cross-check;
* per path and mass, the largest spread up to which the fraction within the bound is
  ≥ 95 % at that spread and every smaller one (:func:`maps.largest_spread_keeping`),
  from the estimate and from the Wilson interval's lower end;
* the paper's three hand-picked plants (Table I, set1/set2/set3): each coefficient as a
  relative deviation from the ideal one, the set's effective spread (the largest
  |deviation|: the smallest ±spread box holding the set), and the set run through the
  batch engine on every path at every mass of the grid, its late errors ranked
  (:func:`maps.empirical_rank`) among the drawn plants of the cell at the smallest grid
  spread ≥ its effective spread. The rank is taken on the severity max over joints of
  late error / bound; a failed drawn plant counts as infinitely bad.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pmarm_models.muscle import IDEAL, coefficient_set

from ..results import write_atomic
from .maps import empirical_rank, largest_spread_keeping
from .store import COEFFICIENT_COLUMNS, STORE_NAME, SweepStore

__all__ = ["PAPER_SETS", "MAP_NAME", "deviations", "paper_set_ranks", "headline", "write_study"]

PAPER_SETS = ("set1", "set2", "set3")
MAP_NAME = "map.json"


def deviations(name: str) -> dict[str, float]:
    """Each coefficient of Table I's ``name`` as c / ideal − 1, by store column."""
    s, e = coefficient_set(name)
    nominal = IDEAL.numbers()
    values = {f"shoulder_{k}": v for k, v in s.numbers().items()} | {f"elbow_{k}": v for k, v in e.numbers().items()}
    return {col: values[col] / nominal[col.split("_", 1)[1]] - 1.0 for col in COEFFICIENT_COLUMNS}


def _severity(late_s: float, late_e: float, bound) -> float:
    return max(late_s / bound[0], late_e / bound[1])


def paper_set_ranks(store: Path, summary: dict) -> list[dict]:
    """One entry per (set, path, mass): the set's batch-engine late errors and their rank
    among the drawn plants of the matching spread (see the module docstring)."""
    from ..batch import run_chunk
    from ..scenario import scenario_from_dict

    bound = summary["error_bound_rad"]
    spreads = sorted(summary["sweep"]["spreads"])
    masses = summary["sweep"]["masses_kg"]
    out = []
    with SweepStore(store) as st:
        base = st.meta()["scenario"]
        for path in summary["sweep"]["paths"]:
            sc = scenario_from_dict({**base, "path": {**base.get("path", {}), "kind": path}})
            for name in PAPER_SETS:
                dev = deviations(name)
                eff = max(abs(v) for v in dev.values())
                match = next((s for s in spreads if s >= eff - 1e-12), spreads[-1])
                C = np.array([[IDEAL.numbers()[c.split("_", 1)[1]] * (1 + dev[c]) for c in COEFFICIENT_COLUMNS]] * len(masses))
                res = run_chunk(sc, C, np.array(masses, dtype=float))
                for i, m in enumerate(masses):
                    ok = bool(res.ok[i])
                    late = [float(res.late_error[i, 0]), float(res.late_error[i, 1])]
                    sev = _severity(*late, bound) if ok else math.inf
                    drawn = [_severity(a, b, bound) if status == "ok" else math.inf
                             for status, a, b in st.cell_outcomes(path, m, match)]
                    out.append({
                        "set": name, "path": path, "mass_kg": m, "effective_spread": eff, "ranked_at_spread": match,
                        "status": "ok" if ok else "failed", "late_error_rad": late if ok else None,
                        "within_bound": bool(res.flags["within_bound"][i]), "severity": sev if ok else None,
                        "rank": empirical_rank(drawn, sev) if drawn else None, "of": len(drawn),
                    })
    return out


def headline(cells: list[dict], masses=(10.0, 20.0)) -> list[dict]:
    """Per path and mass of ``masses``: the largest spread keeping the bound with ≥ 95 %
    probability, from the estimate and from the Wilson lower bound, with the cell there."""
    est = largest_spread_keeping(cells, 0.95, "value")
    low = largest_spread_keeping(cells, 0.95, "lower")
    by = {(c["path"], c["mass_kg"], c["spread"]): c for c in cells}
    out = []
    for (path, mass), s in est.items():
        if mass not in masses:
            continue
        c = by.get((path, mass, s)) if s is not None else None
        out.append({
            "path": path, "mass_kg": mass, "largest_spread_estimate": s, "largest_spread_wilson_lower": low[(path, mass)],
            "within_bound_there": None if c is None else c["within_bound"],
        })
    return out


def _commit_span_s(store: Path) -> float | None:
    with SweepStore(store) as st:
        return st.commit_span_s()


def write_study(out: Path, docs: Path, wall_s: float | None = None) -> dict:
    """docs/map.json and the map's figures, from the sweep folder ``out``."""
    out, docs = Path(out), Path(docs)
    summary = json.loads((out / "summary.json").read_text())
    docs.mkdir(parents=True, exist_ok=True)
    study = {
        "command": "make robustness",
        "sweep": summary["sweep"],
        "planned": summary["planned"], "count": summary["count"], "failed": summary["failed"],
        "error_bound_rad": summary["error_bound_rad"],
        "wall_s": wall_s,
        "span_first_to_last_commit_s": _commit_span_s(out / STORE_NAME),
        "check": summary["check"],
        "headline": headline(summary["map"]),
        "paper_sets": paper_set_ranks(out / STORE_NAME, summary),
        "map": summary["map"],
    }
    write_atomic(docs / MAP_NAME, lambda f: f.write(json.dumps(study, indent=1) + "\n"))
    for png in sorted(out.glob("map_*.png")) + sorted(out.glob("quantiles_*.png")):
        write_atomic(docs / png.name, lambda f, png=png: f.write(png.read_bytes()), mode="wb")
    return study
