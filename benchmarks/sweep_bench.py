"""Sweep throughput: samples per second in a plain loop, on 1 and on 2 Dask workers.

All three run the same samples (same seed, same N) through :func:`harness.sweep.execute.run_sweep`
into fresh stores, side by side in one process, so they differ only in how the rows are
executed: ``workers=0`` is the plain loop in this process (no Dask), ``workers=W`` a
LocalCluster of W processes. Startup (cluster start, FMU upload, worker warm-up) is
timed apart from compute (first submission to last stored row); rates are rows per
second of compute. Reported:

* parallel efficiency = rate(2) / (2 · rate(1))          (goal ≥ 85 %)
* Dask overhead = 1 − rate(1 worker) / rate(plain loop), and per sample in ms

N is chosen from a calibration run so that the 1-worker run computes for about
``--target`` seconds (startup amortized); ``--samples`` fixes it instead.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import BenchmarkError

GOAL_EFFICIENCY = 0.85
CONFIGS = (("plain loop", 0), ("dask, 1 worker", 1), ("dask, 2 workers", 2))




def _plan(engine: str, samples: int, seed: int):
    from harness.scenario import scenario_from_dict
    from harness.sweep.plan import plan_sweep

    return plan_sweep(scenario_from_dict({}), samples, 0.5, seed, engine=engine)


def _stored(out: Path) -> list[dict]:
    from harness.sweep.store import STORE_NAME, SweepStore

    with SweepStore(out / STORE_NAME) as store:
        rows = store.rows()
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise BenchmarkError(f"{len(bad)} of {len(rows)} samples did not complete, e.g. sample {bad[0]['sample_id']}: {bad[0]['error']}")
    return rows


def _run(plan, workers: int, root: Path) -> tuple[dict, dict]:
    from harness.sweep.execute import SweepOptions, run_sweep
    from harness.sweep.executors import executor_for
    from harness.sweep.store import METRIC_COLUMNS

    out = Path(tempfile.mkdtemp(prefix=f"w{workers}-", dir=root))
    t0 = time.perf_counter()
    report = run_sweep(plan, executor_for(workers), SweepOptions(out, plots=False))
    wall = time.perf_counter() - t0
    rows = _stored(out)
    busy = sum(r["elapsed_s"] for r in rows) / max(1, workers)
    return (
        {
            "workers": workers,
            "samples": report.computed,
            "startup_s": report.startup_s,
            "compute_s": report.compute_s,
            "wall_s": wall,
            "rate_per_s": report.rate,
            # diagnostics: the time inside the samples, and how busy each worker was
            "sample_median_s": statistics.median(r["elapsed_s"] for r in rows),
            "worker_busy_fraction": busy / report.compute_s,
        },
        {r["sample_id"]: tuple(r[c] for c in METRIC_COLUMNS) for r in rows},
    )


def run(engine: str = "harness", samples: int | None = None, target_s: float = 15.0, repeat: int = 2, seed: int = 11) -> dict:
    """Measure; the results as written to results.json."""
    import dask
    import distributed

    from harness.sweep.execute import default_workers

    load_start = os.getloadavg()
    fmu_build_s = None
    if engine == "harness":
        from harness.fmu_cache import ensure_fmus

        t0 = time.perf_counter()
        ensure_fmus()  # builds into the cache when missing: not part of any measurement
        fmu_build_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="pmarm-bench-") as tmp:
        root = Path(tmp)
        if samples is None:
            calib, _ = _run(_plan(engine, 4, seed + 1), 0, root)
            per_sample = calib["compute_s"] / calib["samples"]
            samples = max(24, min(2000, math.ceil(target_s / per_sample)))
        plan = _plan(engine, samples, seed)
        best: dict[int, dict] = {}
        reference = None
        identical = True
        for _ in range(repeat):
            for _, workers in CONFIGS:
                m, metrics = _run(plan, workers, root)
                if reference is None:
                    reference = metrics
                identical &= metrics == reference
                if workers not in best or m["rate_per_s"] > best[workers]["rate_per_s"]:
                    best[workers] = m
    r0, r1, r2 = (best[w]["rate_per_s"] for w in (0, 1, 2))
    efficiency = r2 / (2 * r1)
    return {
        "benchmark": "sweep",
        "engine": engine,
        "samples": samples,
        "repeat": repeat,
        "configs": [{"name": name, **best[w]} for name, w in CONFIGS],
        "parallel_efficiency": efficiency,
        "parallel_efficiency_vs_plain_loop": r2 / (2 * r0),
        "goal_efficiency": GOAL_EFFICIENCY,
        "meets_goal": efficiency >= GOAL_EFFICIENCY,
        "dask_overhead_fraction": 1 - r1 / r0,
        "dask_overhead_ms_per_sample": (1 / r1 - 1 / r0) * 1e3,
        "identical_metrics_across_configs": identical,
        "fmu_build_or_cache_s": fmu_build_s,
        "machine": {
            "cores": default_workers(),
            "loadavg_start": list(load_start),
            "loadavg_end": list(os.getloadavg()),
            "python": platform.python_version(),
            "dask": dask.__version__,
            "distributed": distributed.__version__,
        },
    }


def table(res: dict) -> str:
    lines = [
        f"sweep benchmark: engine {res['engine']}, {res['samples']} samples per configuration, "
        f"{res['machine']['cores']} cores (load {res['machine']['loadavg_start'][0]:.2f} at start)",
        "",
        f"{'configuration':<18}{'startup [s]':>12}{'compute [s]':>13}{'samples/s':>11}{'ms/sample':>11}"
        f"{'in-sample ms':>14}{'busy':>7}",
    ]
    for c in res["configs"]:
        lines.append(
            f"{c['name']:<18}{c['startup_s']:>12.2f}{c['compute_s']:>13.2f}{c['rate_per_s']:>11.2f}{1e3 / c['rate_per_s']:>11.1f}"
            f"{1e3 * c['sample_median_s']:>14.1f}{100 * c['worker_busy_fraction']:>6.0f}%"
        )
    lines += [
        "",
        f"parallel efficiency rate(2)/(2 rate(1)): {100 * res['parallel_efficiency']:.1f} % "
        f"(goal {100 * res['goal_efficiency']:.0f} %: {'met' if res['meets_goal'] else 'NOT met'}); "
        f"against the plain loop: {100 * res['parallel_efficiency_vs_plain_loop']:.1f} %",
        f"Dask overhead (1 worker vs plain loop): {100 * res['dask_overhead_fraction']:.1f} % "
        f"= {res['dask_overhead_ms_per_sample']:.2f} ms per sample",
        f"identical metrics in all configurations: {res['identical_metrics_across_configs']}",
    ]
    return "\n".join(lines)


def run_before(checkout: Path, after: dict, engine: str = "harness") -> dict:
    """This benchmark as the earlier commit in ``checkout`` (with its own ``.venv``) runs it,
    on ``after``'s number of samples, one run per configuration, with its own FMU cache."""
    import json
    import subprocess

    checkout = Path(checkout).resolve()
    python = checkout / ".venv" / "bin" / "python"
    if not python.is_file():
        raise BenchmarkError(f"{checkout} has no .venv (make .venv/.installed there)")
    code = ("import json, sys; from benchmarks import sweep_bench; "
            f"print(json.dumps(sweep_bench.run({engine!r}, {after['samples']}, 15.0, 1)))")
    env = {**os.environ, "PMARM_CACHE": str(checkout / ".pmarm-cache")}
    proc = subprocess.run([str(python), "-c", code], cwd=checkout, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BenchmarkError(f"the sweep benchmark of {checkout} failed: {proc.stderr[-2000:]}")
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    head = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    res["commit"] = head.stdout.strip() or str(checkout)
    return res


def per_core(before: dict, after: dict) -> str:
    """Samples per second per core, before and after: the plain loop (one core) and 2 workers / 2."""
    def rates(res):
        by = {c["workers"]: c["rate_per_s"] for c in res["configs"]}
        return by[0], by[2] / 2
    (b0, b2), (a0, a2) = rates(before), rates(after)
    return (f"samples/s per core, before -> after: plain loop {b0:.2f} -> {a0:.2f} ({a0 / b0:.2f}x); "
            f"2 workers per core {b2:.2f} -> {a2:.2f} ({a2 / b2:.2f}x)")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--engine", choices=("harness", "reference"), default="harness", help="sweep engine (default: harness)")
    ap.add_argument("--samples", type=int, help="sweep samples per configuration (default: from a calibration run)")
    ap.add_argument("--target", type=float, default=15.0, help="compute seconds of the 1-worker sweep when calibrating")
    ap.add_argument("--repeat", type=int, default=2, help="sweep runs per configuration, interleaved; the best rate counts")


def run_from_args(args: argparse.Namespace) -> dict:
    return run(args.engine, args.samples, args.target, max(1, args.repeat))


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.sweep_bench``: this benchmark alone (results to stdout)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.sweep_bench", description=__doc__.split("\n\n")[0])
    add_arguments(ap)
    try:
        res = run_from_args(ap.parse_args(argv))
    except BenchmarkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(table(res))
    return 0


if __name__ == "__main__":  # the guard matters: Dask's worker processes re-import __main__
    sys.exit(main())
