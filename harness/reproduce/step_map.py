"""How many plants of the robustness map (docs/robustness/) change a verdict at a smaller step.

The committed study (``map.json``: path × mass × spread, N plants per cell, seed S) ran at
the communication step 0.01 s. :func:`step_changes` reruns every cell with the batch
engine (``harness.batch.run_chunk``, the reference closed loop vectorized over the
plants) at that step and at a smaller one, plant by plant, and counts per cell the plants
whose verdicts differ: within the bound, elbow error above the shoulder's, pressures in
the band, and the largest and the 99th percentile of the plants' |Δ| of a late error. The run at the committed step must give
the committed map's counts exactly (``reproduces_map``).

``python -m harness.reproduce.step_map DOCS [--step 0.005]`` reads DOCS/map.json and
writes DOCS/step_map.json, then prints the per-cell counts of "within the bound" as a
markdown table (run it under ``nice``: the 135 cells of the committed study are 270,000
plants at each step).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["FLAGS", "path_mass_changes", "step_changes", "markdown_table", "main"]

FLAGS = ("within_bound", "elbow_error_exceeds_shoulder", "pressures_in_band")
MAP_NAME, OUT_NAME = "map.json", "step_map.json"


def _draws(seed: int, samples: int, spread: float) -> np.ndarray:
    from ..sweep.plan import draw_plant
    from ..sweep.store import COEFFICIENT_COLUMNS

    return np.array([[d[c] for c in COEFFICIENT_COLUMNS] for d in (draw_plant(seed, i, spread) for i in range(samples))])


def path_mass_changes(path: str, mass: float, spreads, samples: int, seed: int, steps: tuple[float, float]) -> list[dict]:
    """One row per spread: the cell's plants at steps[0] and steps[1], compared.

    The plants of every spread of one (path, mass) run in one batch per step, as the
    sweep draws them (sample i at spread s: draw_plant(seed, i, s))."""
    from ..batch import run_chunk
    from ..scenario import scenario_from_dict

    C = np.vstack([_draws(seed, samples, s) for s in spreads])
    M = np.full(C.shape[0], float(mass))
    runs = []
    for h in steps:
        sc = scenario_from_dict({"path": {"kind": path}, "experiment": {"step": h}})
        runs.append(run_chunk(sc, C, M))
    rows = []
    a, b = runs
    for j, s in enumerate(spreads):
        cut = slice(j * samples, (j + 1) * samples)
        ok = a.ok[cut] & b.ok[cut]
        row = {"path": path, "mass_kg": float(mass), "spread": float(s), "n": samples,
               "failed": [int(np.sum(~r.ok[cut])) for r in runs]}
        row["counts_at_base_step"] = {f: int(np.sum(a.flags[f][cut])) for f in FLAGS}
        row["changed"] = {f: int(np.sum(ok & (a.flags[f][cut] != b.flags[f][cut]))) for f in FLAGS}
        delta = np.max(np.abs(a.late_error[cut] - b.late_error[cut]), axis=1)[ok]  # per plant, the larger joint's
        row["max_abs_late_difference_rad"] = float(np.max(delta, initial=0.0))
        row["p99_abs_late_difference_rad"] = float(np.quantile(delta, 0.99)) if delta.size else 0.0
        rows.append(row)
    return rows


def step_changes(committed: dict, step: float = 0.005, base_step: float = 0.01,
                 echo: Callable[[str], None] = print) -> dict:
    """Every cell of the committed map (``map.json`` as a dict) at base_step and step."""
    sw = committed["sweep"]
    t0 = time.perf_counter()
    cells: list[dict] = []
    for path in sw["paths"]:
        for mass in sw["masses_kg"]:
            cells += path_mass_changes(path, mass, sw["spreads"], sw["samples"], sw["seed"], (base_step, step))
            echo(f"{path} {mass:g} kg: {sum(c['changed']['within_bound'] for c in cells[-len(sw['spreads']):])} "
                 f"plants change 'within bound' ({time.perf_counter() - t0:.0f} s)")
    committed_k = {(c["path"], c["mass_kg"], c["spread"]): {f: c[f]["k"] for f in FLAGS} for c in committed["map"]}
    reproduces = all(committed_k[(c["path"], c["mass_kg"], c["spread"])] == c["counts_at_base_step"] for c in cells)
    return {
        "command": f"python -m harness.reproduce.step_map docs/robustness --step {step:g}",
        "sweep": sw,
        "steps_s": [base_step, step],
        "reproduces_map": reproduces,
        "plants": sum(c["n"] for c in cells),
        "changed": {f: sum(c["changed"][f] for c in cells) for f in FLAGS},
        "max_changed_per_cell": {f: max(c["changed"][f] for c in cells) for f in FLAGS},
        "max_abs_late_difference_rad": max(c["max_abs_late_difference_rad"] for c in cells),
        "wall_s": round(time.perf_counter() - t0, 1),
        "cells": cells,
    }


def markdown_table(result: dict, flag: str = "within_bound") -> str:
    """Plants per cell whose ``flag`` changes: one row per (path, mass), one column per spread."""
    sw = result["sweep"]
    by = {(c["path"], c["mass_kg"], c["spread"]): c["changed"][flag] for c in result["cells"]}
    L = ["| path | mass [kg] | " + " | ".join(f"±{100 * s:.0f} %" for s in sw["spreads"]) + " | all |",
         "|---|---|" + "---|" * (len(sw["spreads"]) + 1)]
    for p in sw["paths"]:
        for m in sw["masses_kg"]:
            row = [by[(p, float(m), float(s))] for s in sw["spreads"]]
            L.append(f"| {p} | {m:g} | " + " | ".join(str(v) for v in row) + f" | {sum(row)} |")
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harness.reproduce.step_map", description=__doc__.split("\n\n")[0])
    ap.add_argument("docs", type=Path, help=f"the folder with the committed {MAP_NAME}; {OUT_NAME} is written there")
    ap.add_argument("--step", type=float, default=0.005, help="the smaller communication step [s] (default 0.005)")
    args = ap.parse_args(argv)
    src = args.docs / MAP_NAME
    try:
        committed = json.loads(src.read_text())
    except (OSError, ValueError) as exc:
        print(f"error: cannot read {src}: {exc}", file=sys.stderr)
        return 2
    out = step_changes(committed, args.step, echo=lambda s: print(s, file=sys.stderr))
    from ..results import write_json

    write_json(args.docs / OUT_NAME, out)
    print(f"{args.docs / OUT_NAME}: {out['changed']} of {out['plants']} plants change; "
          f"the base step reproduces the committed map: {out['reproduces_map']}\n")
    print(markdown_table(out), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
