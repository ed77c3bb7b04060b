"""``python -m benchmarks`` (``make bench``): every benchmark, a table each, and
benchmarks/results.json with all results ({"startup": ..., "kernel": ..., "master": ..., "fmi": ..., "cfmu": ..., "loops": ...,
"sweep": ..., "sweep_before": ..., "batch": ...}).

The sweep benchmark's options (--engine, --samples, --target, --repeat, --before) and the batch
benchmark's (--chunk, --scalar-samples, --harness-samples, --rounds, --study, --workers)
pass through; ``--only startup``, ``kernel``, ``master``, ``fmi``, ``cfmu``, ``loops``, ``sweep`` or ``batch`` runs one.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from benchmarks import BenchmarkError
from benchmarks.kernel_bench import BASELINE_REF

RESULTS = Path(__file__).resolve().parent / "results.json"


# the benchmarks that print one report: name -> how benchmarks.<name>_bench runs
ALONE = {
    "startup": lambda m, args: m.run(),
    "kernel": lambda m, args: m.run(args.before),
    "master": lambda m, args: m.run(),
    "fmi": lambda m, args: m.run(),
    "cfmu": lambda m, args: m.run(),
    "loops": lambda m, args: m.run(args.before),
}


def _sweep(args, results: dict) -> None:
    from benchmarks import sweep_bench

    results["sweep"] = sweep_bench.run_from_args(args)
    print(sweep_bench.table(results["sweep"]), flush=True)
    if args.before is not None:
        results["sweep_before"] = sweep_bench.run_before(args.before, results["sweep"], args.engine)
        print("\nbefore (" + results["sweep_before"]["commit"] + "):\n" + sweep_bench.table(results["sweep_before"]))
        print("\n" + sweep_bench.per_core(results["sweep_before"], results["sweep"]), flush=True)
    print(flush=True)


def main(argv: list[str] | None = None) -> int:
    from benchmarks import batch_bench, sweep_bench

    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=(*ALONE, "sweep", "batch"))
    ap.add_argument("--out", type=Path, default=RESULTS)
    sweep_bench.add_arguments(ap)
    ap.add_argument("--before", type=Path, help="a checkout of an earlier commit with its own .venv: its sweep "
                    "benchmark runs after ours, on the same samples (samples/s per core before/after), its "
                    "reference, master, Ecos and libcosim loops run beside ours, and its kernel is the kernel "
                    f"benchmark's baseline (default: a worktree of {BASELINE_REF}, made for the run)")
    batch_bench.add_arguments(ap.add_argument_group("batch benchmark"))
    args = ap.parse_args(argv)
    results: dict = {}
    try:
        for name, run in ALONE.items():
            if args.only in (None, name):
                module = importlib.import_module(f"benchmarks.{name}_bench")
                results[name] = run(module, args)
                print(module.report(results[name]), end="\n\n", flush=True)
        if args.only in (None, "sweep"):
            _sweep(args, results)
    except BenchmarkError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.only in (None, "batch"):
        results["batch"] = batch_bench.run_from_args(args)
        print(batch_bench.table(results["batch"]), flush=True)
    from harness.results import write_atomic

    write_atomic(args.out, lambda f: (json.dump(results, f, indent=2), f.write("\n")))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":  # the guard matters: Dask's worker processes re-import __main__
    sys.exit(main())
