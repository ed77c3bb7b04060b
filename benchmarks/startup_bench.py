"""Start-up: whole processes, measured side by side.

Cases, interleaved round by round (median and spread of ``REPEATS`` rounds after one
warm-up round that is not counted):

* ``python``: ``python -c pass`` (the interpreter's own start, for scale);
* ``help``: ``pmarm --help``;
* ``run``: ``pmarm run --example circle_set1 --no-plots --out D`` (harness engine, the FMUs
  prebuilt in the cache);
* ``ecos``: a Python process that runs the same system, exported by
  ``pmarm export-ssp --example circle_set1``, in Ecos through ecospy (load, init with the
  SSP's parameter set, 500 steps of 0.01 s, terminate; nothing recorded).

The processes run with this environment minus ``PYTHONDONTWRITEBYTECODE``: Python's
default, where the bytecode of imported modules is cached (``__pycache__``); with the
variable set every process compiles every module it imports from source again, ours,
the FMUs' bundled modules and Ecos' alike.

Import budgets, from ``python -X importtime``: the cumulative import time of
``harness.cli`` and the total of all imports of ``pmarm run --no-plots``, with the top
offenders (self time summed per top-level package) and the modules that must not be
imported by that command (:data:`FORBIDDEN`).
"""
from __future__ import annotations

import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from benchmarks.tables import median_rows

REPEATS = 7
GOAL_RUN_OVER_ECOS = 1.2
BUDGET_CLI_MS = 60.0  # import harness.cli (click and the command table; no command loaded)
BUDGET_RUN_MS = 250.0  # every import of `pmarm run --no-plots`
FORBIDDEN = ("scipy", "matplotlib", "dask", "distributed", "tqdm", "pandas", "xmlschema", "ecospy", "libcosimpy")

ECOS_SCRIPT = """
import sys
from ecospy import EcosLib, EcosSimulation
EcosLib.set_log_level("warn")
sim = EcosSimulation(step_size=float(sys.argv[2]), ssp_path=sys.argv[1])
if not sim.init(0.0, "start_values"):
    sys.exit("init failed: " + str(EcosLib.get_last_error()))
for _ in range(int(sys.argv[3])):
    sim.step(1)
sim.terminate()
sim.free()
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _pmarm() -> list[str]:
    """The pmarm console script of this environment, run by this interpreter."""
    script = Path(sys.executable).with_name("pmarm")
    return [sys.executable, str(script)] if script.is_file() else [sys.executable, "-m", "harness.cli"]


def _timed(cmd: list[str], env: dict) -> tuple[float, float]:
    """(wall s, CPU s of the child) of running ``cmd`` to completion."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def parse_importtime(text: str) -> list[tuple[str, int, int, int]]:
    """(module, self µs, cumulative µs, depth) of each line of ``-X importtime`` output."""
    rows = []
    for line in text.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, cum_us, name = line.split(":", 1)[1].split("|", 2)
        depth = (len(name) - len(name.lstrip(" "))) // 2
        rows.append((name.strip(), int(self_us), int(cum_us), depth))
    return rows


def import_budgets(env: dict, out_dir: Path) -> dict:
    """The import figures of ``import harness.cli`` and of ``pmarm run --no-plots``."""
    cli = subprocess.run([sys.executable, "-X", "importtime", "-c", "import harness.cli"],
                         env=env, capture_output=True, text=True, check=True)
    rows = parse_importtime(cli.stderr)
    cli_us = next(c for name, _, c, depth in rows if name == "harness.cli" and depth <= 1)
    run = subprocess.run([*_pmarm()[:1], "-X", "importtime", *_pmarm()[1:], "run", "--example", "circle_set1",
                          "--no-plots", "--out", str(out_dir)], env=env, capture_output=True, text=True, check=True)
    rows = parse_importtime(run.stderr)
    per_package: Counter = Counter()
    for name, self_us, _, _ in rows:
        per_package[name.split(".")[0]] += self_us
    top_level = sorted(((c, name) for name, _, c, depth in rows if depth == 0), reverse=True)[:10]
    names = {name for name, *_ in rows}
    return {
        "harness_cli_ms": cli_us / 1e3,
        "budget_harness_cli_ms": BUDGET_CLI_MS,
        "run_imports_ms": sum(s for _, s, _, _ in rows) / 1e3,
        "budget_run_imports_ms": BUDGET_RUN_MS,
        "run_modules": len(rows),
        "run_top_packages_ms": {k: v / 1e3 for k, v in per_package.most_common(12)},
        "run_top_level_cumulative_ms": {name: c / 1e3 for c, name in top_level},
        "run_forbidden_imported": sorted({n.split(".")[0] for n in names} & set(FORBIDDEN)),
    }


def run() -> dict:
    from harness.fmu_cache import ensure_fmus

    ensure_fmus()  # prebuilt: the runs below find them in the cache
    env = _env()
    work = Path(tempfile.mkdtemp(prefix="pmarm-startup-"))
    try:
        ssp = work / "circle_set1.ssp"
        subprocess.run([*_pmarm(), "export-ssp", "--example", "circle_set1", "--out", str(ssp)],
                       env=env, check=True, stdout=subprocess.DEVNULL)
        cases = {
            "python": [sys.executable, "-c", "pass"],
            "help": [*_pmarm(), "--help"],
            "run": [*_pmarm(), "run", "--example", "circle_set1", "--no-plots", "--out", str(work / "run")],
            "ecos": [sys.executable, "-c", ECOS_SCRIPT, str(ssp), "0.01", "500"],
        }
        walls: dict[str, list[float]] = {k: [] for k in cases}
        cpus: dict[str, list[float]] = {k: [] for k in cases}
        for r in range(REPEATS + 1):
            for k, cmd in cases.items():
                wall, cpu = _timed(cmd, env)
                if r:  # round 0 warms the caches (bytecode, unpacked units, the key memo)
                    walls[k].append(wall)
                    cpus[k].append(cpu)
        budgets = import_budgets(env, work / "importtime")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in walls.items()}
    cpu_med = {k: statistics.median(v) for k, v in cpus.items()}
    return {
        "repeats": REPEATS,
        "cores": os.cpu_count(),
        "env_without": "PYTHONDONTWRITEBYTECODE",
        "wall_s": med,
        "wall_spread_s": {k: [min(v), max(v)] for k, v in walls.items()},
        "cpu_s": cpu_med,
        "run_over_ecos": med["run"] / med["ecos"],
        "run_over_ecos_cpu": cpu_med["run"] / cpu_med["ecos"],
        "goal_run_over_ecos": GOAL_RUN_OVER_ECOS,
        "imports": budgets,
    }


def report(res: dict) -> str:
    lines = [f"start-up, whole processes (median of {res['repeats']} interleaved rounds after a warm-up, "
             f"{res['cores']} cores; environment without {res['env_without']})", "",
             f"{'process':8s} {'wall s':>7s}  {'spread':16s} {'CPU s':>6s}"]
    lines += median_rows(res["wall_s"], res["wall_spread_s"], res["cpu_s"], (8, 7, 6), 3)
    im = res["imports"]
    lines += ["", f"pmarm run / ecos process = {res['run_over_ecos']:.2f} wall, {res['run_over_ecos_cpu']:.2f} CPU "
                  f"(goal <= {res['goal_run_over_ecos']})", "",
              "python -X importtime budgets:",
              f"  import harness.cli            {im['harness_cli_ms']:6.1f} ms (budget {im['budget_harness_cli_ms']:g} ms)",
              f"  pmarm run --no-plots, all     {im['run_imports_ms']:6.1f} ms in {im['run_modules']} modules "
              f"(budget {im['budget_run_imports_ms']:g} ms)",
              f"  forbidden modules imported    {', '.join(im['run_forbidden_imported']) or 'none'}",
              "  top offenders (self time per top-level package, ms):",
              "    " + ", ".join(f"{k} {v:.1f}" for k, v in im["run_top_packages_ms"].items()),
              "  top-level imports (cumulative, ms):",
              "    " + ", ".join(f"{k} {v:.1f}" for k, v in im["run_top_level_cumulative_ms"].items())]
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
