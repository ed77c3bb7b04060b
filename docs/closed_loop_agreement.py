"""The agreement table of docs/EXCHANGE.md, "The closed loop as one FMU".

    .venv/bin/python docs/closed_loop_agreement.py [EXPERIMENT ...]   # default: all twelve

For each experiment of Section VI: PMArmClosedLoop.fmu built in the container's parallel
and sequential modes, run with fmpy.simulate_fmu, and its max |Δθ| [rad] against the
harness and pmarm_models.reference in both couplings. Builds go to a temporary folder.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu

from harness.container import build_closed_loop
from harness.engines import run_scenario
from harness.examples import example_path
from harness.experiments import PAPER_EXPERIMENTS
from harness.scenario import load_scenario

THETA = ["plant.theta1", "plant.theta2"]


def theta(result) -> np.ndarray:
    return np.column_stack([np.asarray(result[n], dtype=float) for n in THETA])


def row(name: str, tmp: Path) -> str:
    runs = {}
    for coupling in ("gauss-seidel", "jacobi"):
        sc = load_scenario(example_path(name), coupling=coupling)
        for engine in ("harness", "reference"):
            runs[engine, coupling] = theta(run_scenario(sc, engine=engine))
    loop = load_scenario(example_path(name)).closed_loop()
    got = {}
    for mode, sequential in (("parallel", False), ("sequential", True)):
        built = build_closed_loop(loop, tmp / f"{name}-{mode}", sequential=sequential)
        got[mode] = theta(simulate_fmu(str(built.path), output=THETA, logger=lambda *a: None))

    def d(mode, engine, coupling):
        return f"{np.max(np.abs(got[mode] - runs[engine, coupling])):.2g}"

    return (f"| {name} | {d('parallel', 'harness', 'jacobi')} | {d('parallel', 'reference', 'jacobi')} | "
            f"{d('parallel', 'harness', 'gauss-seidel')} | {d('sequential', 'harness', 'gauss-seidel')} | "
            f"{d('sequential', 'harness', 'jacobi')} |")


def main(names: list[str]) -> None:
    print("| experiment | parallel vs harness Jacobi | parallel vs reference Jacobi | parallel vs harness GS "
          "| sequential vs harness GS | sequential vs harness Jacobi |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in names or [n for n, *_ in PAPER_EXPERIMENTS]:
            print(row(name, Path(tmp)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
