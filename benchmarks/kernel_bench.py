"""Cost of the kernel per step: today's pmarm_models against the frozen baseline copy.

``benchmarks.baseline_kernel`` is pmarm_models as it was before the speed-up of issue
11 (commit 5f6725f), imported under another name. Both run the same closed loop
(circle path, coefficient set 1, 500 steps of 0.01 s) through their own
``reference.simulate``, side by side in one process: interleaved rounds, so drift of
the machine affects both alike; medians, spread (min–max) and the ratio of the medians
new / baseline, and the median and range of the per-round ratios, are reported with
the machine's core count; also the CPU-time ratio and the load average, since on a
shared machine the wall clock includes waiting for a core.

:func:`to_baseline` rebuilds a pmarm_models closed loop from the baseline's own classes
(field by field), so the baseline is an independent computation of the same experiment;
:func:`section_vi_loops` gives the 12 Section VI experiments of ``examples/``.
"""
from __future__ import annotations

import dataclasses
import importlib
import os
import statistics
import time
from pathlib import Path

from benchmarks.baseline_kernel import reference as baseline_reference
from pmarm_models import paths as new_paths
from pmarm_models.reference import ClosedLoop, simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
BASELINE = "benchmarks.baseline_kernel"
ROUNDS = 11
CASE = "circle_set1"
GOAL_RATIO = 0.6  # issue 11 item 3: new ≤ 0.6 × baseline per step


def section_vi_loops() -> dict[str, ClosedLoop]:
    """{name: closed loop} of the 12 Section VI scenarios (examples/*.toml, not sampled_path)."""
    from harness.scenario import load_scenario

    files = sorted(p for p in EXAMPLES.glob("*.toml") if p.stem != "sampled_path")
    return {p.stem: load_scenario(p).closed_loop() for p in files}


def _baseline_path(path):
    """The baseline's own path object for a pmarm_models path."""
    bp = importlib.import_module(f"{BASELINE}.paths")
    if isinstance(path, new_paths.OffsetPath):
        return bp.OffsetPath(_baseline_path(path.inner), path.offset)
    if isinstance(path, new_paths.SampledPath):
        return bp.SampledPath(list(path.t), list(path.x), list(path.y))
    if type(path) in (new_paths.SplinePath, new_paths.LinePath, new_paths.CirclePath):
        return getattr(bp, type(path).__name__)()
    raise TypeError(f"no baseline counterpart for path {path!r}")


def to_baseline(obj):
    """``obj`` (a pmarm_models dataclass, path or value) rebuilt from the baseline's classes.

    Each dataclass becomes the baseline class of the same module and name, built from
    the baseline class's own init fields read off ``obj``.
    """
    if isinstance(obj, new_paths.DesiredPath):
        return _baseline_path(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        module = type(obj).__module__.rsplit(".", 1)[-1]
        cls = getattr(importlib.import_module(f"{BASELINE}.{module}"), type(obj).__name__)
        kw = {f.name: to_baseline(getattr(obj, f.name)) for f in dataclasses.fields(cls) if f.init}
        return cls(**kw)
    if isinstance(obj, tuple):
        return tuple(to_baseline(v) for v in obj)
    return obj


def max_difference(a: dict[str, list[float]], b: dict[str, list[float]]) -> tuple[float, str]:
    """(max |a − b| over every column and row, the column where it occurs); columns must match."""
    if list(a) != list(b):
        raise ValueError(f"columns differ: {list(a)} vs {list(b)}")
    worst, where = 0.0, ""
    for name in a:
        if len(a[name]) != len(b[name]):
            raise ValueError(f"column {name}: {len(a[name])} rows vs {len(b[name])}")
        d = max((abs(x - y) for x, y in zip(a[name], b[name])), default=0.0)
        if d > worst or d != d:
            worst, where = d, name
    return worst, where


def _timed(f) -> tuple[float, float]:
    """(wall-clock, CPU) seconds of f(); CPU time leaves out the time the process waited for a core."""
    t, c = time.perf_counter(), time.process_time()
    f()
    return time.perf_counter() - t, time.process_time() - c


def run(rounds: int = ROUNDS) -> dict:
    """Both kernels on circle/set1, interleaved; and max |Δ| over the 12 experiments."""
    loops = section_vi_loops()
    loop = loops[CASE]
    base = to_baseline(loop)
    n = loop.experiment.n_steps
    cases = {"baseline": lambda: baseline_reference.simulate(base), "new": lambda: simulate(loop)}
    for f in cases.values():  # warm-up (imports, caches)
        f()
    times: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for k, f in cases.items():
            wall, c = _timed(f)
            times[k].append(wall)
            cpu[k].append(c)
    us = {k: [1e6 * t / n for t in v] for k, v in times.items()}
    med = {k: statistics.median(v) for k, v in us.items()}
    ratios = [a / b for a, b in zip(times["new"], times["baseline"])]  # per round: robust to drift
    cpu_med = {k: statistics.median(v) for k, v in cpu.items()}
    diffs = {}
    for name, lp in loops.items():
        d, col = max_difference(simulate(lp), baseline_reference.simulate(to_baseline(lp)))
        diffs[name] = {"max_abs_difference": d, "column": col}
    return {
        "case": CASE,
        "steps": n,
        "rounds": rounds,
        "cores": os.cpu_count(),
        "us_per_step_median": med,
        "us_per_step_min": {k: min(v) for k, v in us.items()},
        "us_per_step_max": {k: max(v) for k, v in us.items()},
        "ratio_new_over_baseline": med["new"] / med["baseline"],
        "ratio_per_round_median": statistics.median(ratios),
        "ratio_per_round_min": min(ratios),
        "ratio_per_round_max": max(ratios),
        "cpu_us_per_step_median": {k: 1e6 * v / n for k, v in cpu_med.items()},
        "cpu_ratio_new_over_baseline": cpu_med["new"] / cpu_med["baseline"],
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "goal_ratio": GOAL_RATIO,
        "max_abs_difference": max(v["max_abs_difference"] for v in diffs.values()),
        "experiments": diffs,
    }


def report(res: dict) -> str:
    lines = [
        f"kernel cost per step ({res['case']}, {res['steps']} steps, median of {res['rounds']} "
        f"interleaved rounds, {res['cores']} cores)",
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
        f"max |new - baseline| over {len(res['experiments'])} Section VI experiments, every column: "
        f"{res['max_abs_difference']:.3g}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
