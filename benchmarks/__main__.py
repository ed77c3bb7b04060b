"""``python -m benchmarks`` (``make bench``): every benchmark, a table each, and
benchmarks/results.json with all results ({"startup": ..., "kernel": ..., "master": ..., "fmi": ..., "loops": ...,
"sweep": ..., "sweep_before": ..., "batch": ..., "cfmu": ...}).

The sweep benchmark's options (--engine, --samples, --target, --repeat, --before) and the batch
benchmark's (--chunk, --scalar-samples, --harness-samples, --rounds, --study, --workers)
pass through; ``--only startup``, ``kernel``, ``master``, ``fmi``, ``loops``, ``sweep``, ``batch`` or ``cfmu`` runs one.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results.json"


def main(argv: list[str] | None = None) -> int:
    from benchmarks import batch_bench, sweep_bench

    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("startup", "kernel", "master", "fmi", "loops", "sweep", "batch", "cfmu"))
    ap.add_argument("--out", type=Path, default=RESULTS)
    sweep_bench.add_arguments(ap)
    ap.add_argument("--before", type=Path, help="a checkout of an earlier commit with its own .venv: its sweep "
                    "benchmark runs after ours, on the same samples (samples/s per core before/after), and its "
                    "reference, master, Ecos and libcosim loops run beside ours")
    batch_bench.add_arguments(ap.add_argument_group("batch benchmark"))
    args = ap.parse_args(argv)
    results: dict = {}
    if args.only in (None, "startup"):
        from benchmarks import startup_bench

        results["startup"] = startup_bench.run()
        print(startup_bench.report(results["startup"]), end="\n\n", flush=True)
    if args.only in (None, "kernel"):
        from benchmarks import kernel_bench

        results["kernel"] = kernel_bench.run()
        print(kernel_bench.report(results["kernel"]), end="\n\n", flush=True)
    if args.only in (None, "master"):
        from benchmarks import master_bench

        results["master"] = master_bench.run()
        print(master_bench.report(results["master"]), end="\n\n", flush=True)
    if args.only in (None, "fmi"):
        from benchmarks import fmi_bench

        results["fmi"] = fmi_bench.run()
        print(fmi_bench.report(results["fmi"]), end="\n\n", flush=True)
    if args.only in (None, "cfmu"):
        from benchmarks import cfmu_bench

        results["cfmu"] = cfmu_bench.run()
        print(cfmu_bench.report(results["cfmu"]), end="\n\n", flush=True)
    if args.only in (None, "loops"):
        from benchmarks import loops_bench

        results["loops"] = loops_bench.run(args.before)
        print(loops_bench.report(results["loops"]), end="\n\n", flush=True)
    if args.only in (None, "sweep"):
        try:
            results["sweep"] = sweep_bench.run_from_args(args)
        except sweep_bench.BenchmarkError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(sweep_bench.table(results["sweep"]), flush=True)
        if args.before is not None:
            try:
                results["sweep_before"] = sweep_bench.run_before(args.before, results["sweep"], args.engine)
            except sweep_bench.BenchmarkError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 1
            print("\nbefore (" + results["sweep_before"]["commit"] + "):\n" + sweep_bench.table(results["sweep_before"]))
            print("\n" + sweep_bench.per_core(results["sweep_before"], results["sweep"]), flush=True)
        print(flush=True)
    if args.only in (None, "batch"):
        results["batch"] = batch_bench.run_from_args(args)
        print(batch_bench.table(results["batch"]), flush=True)
    from harness.results import write_atomic

    write_atomic(args.out, lambda f: (json.dump(results, f, indent=2), f.write("\n")))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":  # the guard matters: Dask's worker processes re-import __main__
    sys.exit(main())
