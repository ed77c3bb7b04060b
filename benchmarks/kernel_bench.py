"""Cost of the kernel per step: today's pmarm_models against the one of an earlier commit.

The baseline is ``pmarm_models`` of a git commit: a checkout given with ``--before``, or
else a worktree of :data:`BASELINE_REF` (the commit before the kernel's speed-up), made
on demand beside the repository's git folder and removed afterwards. pmarm_models needs
only the standard library, so the commit's tree runs as it is, without installing it.

Each kernel runs in its own child process (:data:`CHILD`, the same code for both, with
the tree's folder first on ``sys.path``): it builds circle/set1 (500 steps of 0.01 s)
with its own ``paper_loop`` and times its own ``reference.simulate``, one round per
request, the two children asked in turn, so drift of the machine affects both alike.
Medians, spread (min–max), the ratio of the medians new / baseline and the median and
range of the per-round ratios, with the machine's core count; also the CPU-time ratio
and the load average, since on a shared machine the wall clock includes waiting for a
core. Each child also runs the 12 Section VI experiments once and returns every column:
the largest difference of any column between the two kernels is reported (0: the new
kernel does the same arithmetic). Correctness itself is guarded by tests/test_golden.py.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from benchmarks import BenchmarkError

REPO = Path(__file__).resolve().parents[1]
BASELINE_REF = "5f6725f"
ROUNDS = 11
CASE = "circle_set1"
GOAL_RATIO = 0.6  # new ≤ 0.6 × baseline per step

# Run in a tree's folder: one line in ("time" | "columns"), one JSON line out.
CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from pmarm_models.reference import paper_loop, simulate
experiments = json.loads(sys.argv[2])
case = paper_loop(*experiments[sys.argv[3]])
simulate(case)  # warm-up (imports, caches)
for line in sys.stdin:
    if line.strip() == "time":
        c, w = time.process_time(), time.perf_counter()
        simulate(case)
        out = {"wall": time.perf_counter() - w, "cpu": time.process_time() - c, "steps": case.experiment.n_steps}
    else:
        out = {name: simulate(paper_loop(*args)) for name, args in experiments.items()}
    print(json.dumps(out), flush=True)
"""


def experiments() -> dict[str, tuple[str, str, float]]:
    """name → (path, coefficient set, link mass) of the 12 Section VI experiments."""
    from harness.experiments import PAPER_EXPERIMENTS

    return {name: (path, cset, mass) for name, _, path, cset, mass in PAPER_EXPERIMENTS}


@contextmanager
def baseline_tree(before: Path | None = None, ref: str = BASELINE_REF):
    """The folder of the baseline's source tree: ``before``, or a worktree of ``ref``
    (``git worktree add --detach``) removed on exit; (folder, commit)."""
    if before is not None:
        before = Path(before).resolve()
        head = subprocess.run(["git", "-C", str(before), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        yield before, head.stdout.strip() or str(before)
        return
    folder = Path(tempfile.mkdtemp(prefix="pmarm-kernel-")) / "tree"
    try:
        add = subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(folder), ref],
                             capture_output=True, text=True)
        if add.returncode != 0:
            raise BenchmarkError(f"git worktree add {ref}: {add.stderr.strip()}")
        head = subprocess.run(["git", "-C", str(folder), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
        yield folder, head.stdout.strip()
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(folder)], capture_output=True)
        shutil.rmtree(folder.parent, ignore_errors=True)


class _Kernel:
    """One child process running the CHILD loop over ``tree``'s pmarm_models."""

    def __init__(self, tree: Path):
        self.tree = tree
        self.proc = subprocess.Popen([sys.executable, "-c", CHILD, str(tree), json.dumps(experiments()), CASE],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=tree)

    def ask(self, what: str) -> dict:
        self.proc.stdin.write(what + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise BenchmarkError(f"the kernel of {self.tree} stopped (exit {self.proc.wait()})")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def max_difference(a: dict[str, list[float]], b: dict[str, list[float]]) -> tuple[float, str]:
    """(max |a − b| over the columns both have and every row, the column where it occurs)."""
    worst, where = 0.0, ""
    for name in (n for n in a if n in b):
        if len(a[name]) != len(b[name]):
            return float("inf"), f"{name} ({len(a[name])} rows vs {len(b[name])})"
        d = max((abs(x - y) for x, y in zip(a[name], b[name])), default=0.0)
        if d > worst or d != d:
            worst, where = d, name
    return worst, where


def run(before: Path | None = None, rounds: int = ROUNDS, ref: str = BASELINE_REF) -> dict:
    """Both kernels on circle/set1, interleaved; and max |Δ| over the 12 experiments."""
    with baseline_tree(before, ref) as (tree, commit):
        kernels = {"baseline": _Kernel(tree), "new": _Kernel(REPO)}
        try:
            rows: dict[str, list[dict]] = {k: [] for k in kernels}
            for _ in range(rounds):
                for k, kernel in kernels.items():
                    rows[k].append(kernel.ask("time"))
            columns = {k: kernel.ask("columns") for k, kernel in kernels.items()}
        finally:
            for kernel in kernels.values():
                kernel.close()
    n = rows["new"][0]["steps"]
    us = {k: [1e6 * r["wall"] / n for r in v] for k, v in rows.items()}
    cpu = {k: statistics.median(r["cpu"] for r in v) for k, v in rows.items()}
    med = {k: statistics.median(v) for k, v in us.items()}
    ratios = [a / b for a, b in zip(us["new"], us["baseline"])]  # per round: robust to drift
    diffs = {}
    for name in columns["new"]:
        d, col = max_difference(columns["new"][name], columns["baseline"][name])
        diffs[name] = {"max_abs_difference": d, "column": col}
    return {
        "case": CASE, "steps": n, "rounds": rounds, "cores": os.cpu_count(), "baseline_commit": commit,
        "us_per_step_median": med,
        "us_per_step_min": {k: min(v) for k, v in us.items()},
        "us_per_step_max": {k: max(v) for k, v in us.items()},
        "ratio_new_over_baseline": med["new"] / med["baseline"],
        "ratio_per_round_median": statistics.median(ratios),
        "ratio_per_round_min": min(ratios),
        "ratio_per_round_max": max(ratios),
        "cpu_us_per_step_median": {k: 1e6 * v / n for k, v in cpu.items()},
        "cpu_ratio_new_over_baseline": cpu["new"] / cpu["baseline"],
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "goal_ratio": GOAL_RATIO,
        "max_abs_difference": max(v["max_abs_difference"] for v in diffs.values()),
        "experiments": diffs,
    }


def report(res: dict) -> str:
    lines = [
        f"kernel cost per step ({res['case']}, {res['steps']} steps, median of {res['rounds']} "
        f"interleaved rounds, {res['cores']} cores; baseline: pmarm_models of {res['baseline_commit']})",
        "",
        f"{'kernel':10s} {'us/step':>8s} {'min':>8s} {'max':>8s}",
    ]
    for k, v in res["us_per_step_median"].items():
        lines.append(f"{k:10s} {v:8.2f} {res['us_per_step_min'][k]:8.2f} {res['us_per_step_max'][k]:8.2f}")
    r = res["ratio_new_over_baseline"]
    lines += [
        "",
        f"new / baseline = {r:.3f}  (goal <= {res['goal_ratio']}: {'met' if r <= res['goal_ratio'] else 'NOT met'}); "
        f"per round: median {res['ratio_per_round_median']:.3f}, "
        f"{res['ratio_per_round_min']:.3f}–{res['ratio_per_round_max']:.3f}",
        f"CPU time: new {res['cpu_us_per_step_median']['new']:.2f}, baseline "
        f"{res['cpu_us_per_step_median']['baseline']:.2f} us/step, ratio {res['cpu_ratio_new_over_baseline']:.3f}"
        + (f" (load average {res['load_average_1min']:.2f})" if res["load_average_1min"] is not None else ""),
        f"max |new - baseline| over {len(res['experiments'])} Section VI experiments, every column both have: "
        f"{res['max_abs_difference']:.3g}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run(Path(sys.argv[1]) if len(sys.argv) > 1 else None)))
