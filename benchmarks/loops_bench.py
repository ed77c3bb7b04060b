"""Four loops on circle/set1, 500 steps of 0.01 s, side by side (issue 11, item 4):

* ``reference``: ``pmarm_models.reference.simulate`` in-process (no FMI);
* ``harness``: our master over the three FMUs (the stepping loop, recording every output);
* ``ecos``: Ecos (ecospy) on the SSP exported by ``pmarm export-ssp --example circle_set1``,
  in-process: 500 ``step(1)`` after ``init`` (nothing recorded);
* ``libcosim``: libcosim (libcosimpy) on the same SSP, in-process: 500 ``step()`` after a
  first step (libcosim initializes in its first step; nothing recorded).

``ecos-1cpu`` and ``libcosim-1cpu``: the same, the child pinned to one CPU (see PINNED).

Loading and initialization are excluded from every timing. Each case runs in a fresh
child process per round (two co-simulation libraries and our master in one process would
share the units' interpreter state), the cases interleaved round by round; the child
times only its loop. Medians and spreads of ``REPEATS`` rounds, wall and CPU time of the
child's loop (Ecos may step its units on several threads: wall below CPU).

The foreign engines record nothing while the harness records its 27 outputs at every
step: the ratios below favour them.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

REPEATS = 5
STEPS = 500
CASES = ("reference", "harness", "ecos", "libcosim")
# Ecos and libcosim step their units on thread pools; pythonfmu units then hand the GIL between
# threads, which costs a varying multiple of the step (2-5x between runs on the same machine).
# Pinned to one CPU (sched_setaffinity before the library loads) their pools run one thread.
PINNED = ("ecos-1cpu", "libcosim-1cpu")
GOALS = {"libcosim_over_harness": 5.0, "harness_over_ecos": 0.8}


def _loop():
    from harness.experiments import experiment_data
    from harness.scenario import scenario_from_dict

    return scenario_from_dict(experiment_data("circle_set1")).closed_loop()


def _reference() -> tuple[float, float, int]:
    from pmarm_models.reference import simulate

    loop = _loop()
    c, w = time.process_time(), time.perf_counter()
    simulate(loop)
    return time.perf_counter() - w, time.process_time() - c, loop.experiment.n_steps


def _harness() -> tuple[float, float, int]:
    import harness.cosim.execution as execution
    from harness.engines.harness import run_system
    from harness.fmu_cache import ensure_fmus
    from harness.paper import paper_system

    loop = _loop()
    system = paper_system(loop, ensure_fmus())
    cpu: list[float] = []

    def clock() -> float:  # the master reads its loop clock at the start and the end of the loop
        cpu.append(time.process_time())
        return time.perf_counter()

    execution.time = types.SimpleNamespace(perf_counter=clock)
    walls: list[float] = []
    orig = execution.Master.run

    def run(self, progress=None):
        r = orig(self, progress)
        walls.append(self.loop_seconds)
        return r

    execution.Master.run = run
    result = run_system(system)
    assert result.error is None, result.error
    return walls[-1], cpu[-1] - cpu[-2], system.experiment.n_steps


def _ecos(ssp: str) -> tuple[float, float, int]:
    from harness.engines.ecos import _import_ecospy

    _import_ecospy()
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    sim = EcosSimulation(step_size=0.01, ssp_path=ssp)
    try:
        if not sim.init(0.0, "start_values"):
            raise RuntimeError(f"ecos init: {EcosLib.get_last_error()}")
        c, w = time.process_time(), time.perf_counter()
        for _ in range(STEPS):
            sim.step(1)
        wall, cpu = time.perf_counter() - w, time.process_time() - c
        sim.terminate()
    finally:
        sim.free()
    return wall, cpu, STEPS


def _libcosim(ssp: str) -> tuple[float, float, int]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp)
    if not execution.step():  # initializes, then steps once: not timed
        raise RuntimeError("libcosim: the first step failed")
    c, w = time.process_time(), time.perf_counter()
    for _ in range(STEPS):
        if not execution.step():
            raise RuntimeError("libcosim: a step failed")
    wall, cpu = time.perf_counter() - w, time.process_time() - c
    del execution
    return wall, cpu, STEPS


def child(case: str, ssp: str) -> None:
    """Run one case here and print {"wall": s, "cpu": s, "steps": n} (the loop only)."""
    if case.endswith("-1cpu"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        case = case[: -len("-1cpu")]
    f = {"reference": _reference, "harness": _harness,
         "ecos": lambda: _ecos(ssp), "libcosim": lambda: _libcosim(ssp)}[case]
    wall, cpu, n = f()
    print(json.dumps({"wall": wall, "cpu": cpu, "steps": n}))


# The reference and the master of an earlier checkout (the layout before issue 10), run by its
# own interpreter in its own folder: the same two loops, timed the same way.
BEFORE_CHILD = """
import json, sys, time, types
import harness.master
from harness.experiments import experiment_data
from harness.run import ensure_fmus, paper_system
from harness.scenario import scenario_from_dict
from pmarm_models.reference import simulate
from benchmarks.master_bench import _harness
loop = scenario_from_dict(experiment_data("circle_set1")).closed_loop()
if sys.argv[1] == "reference":
    c, w = time.process_time(), time.perf_counter()
    simulate(loop)
    wall, cpu = time.perf_counter() - w, time.process_time() - c
else:
    system = paper_system(loop, ensure_fmus())
    cpu_marks = []
    def clock():
        cpu_marks.append(time.process_time())
        return time.perf_counter()
    harness.master.time = types.SimpleNamespace(perf_counter=clock)
    wall = _harness(system)
    cpu = cpu_marks[-1] - cpu_marks[-2]
print(json.dumps({"wall": wall, "cpu": cpu, "steps": loop.experiment.n_steps}))
"""


# Ecos or libcosim on an SSP, the loops of _ecos and _libcosim with nothing of pmarm imported
FOREIGN_CHILD = """
import json, sys, time
engine, ssp, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
if engine == "ecos":
    from ecospy import EcosLib, EcosSimulation
    EcosLib.set_log_level("warn")
    sim = EcosSimulation(step_size=0.01, ssp_path=ssp)
    assert sim.init(0.0, "start_values"), EcosLib.get_last_error()
    step = lambda: sim.step(1)
else:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp)
    assert execution.step()
    step = execution.step
c, w = time.process_time(), time.perf_counter()
for _ in range(steps):
    step()
wall, cpu = time.perf_counter() - w, time.process_time() - c
print(json.dumps({"wall": wall, "cpu": cpu, "steps": steps}))
"""


def _in_child(case: str, ssp: Path, before: Path | None = None) -> dict:
    if case.endswith("-before"):
        # the earlier units import pmarm_models by its plain name: they run with their own checkout
        engine = case.split("-")[0]
        code = BEFORE_CHILD if engine in ("reference", "harness") else FOREIGN_CHILD
        cmd, cwd = [str(before / ".venv" / "bin" / "python"), "-c", code, engine, str(ssp), str(STEPS)], before
        env = {**os.environ, "PMARM_CACHE": str(before / ".pmarm-cache")}
    else:
        cmd = [sys.executable, "-m", "benchmarks.loops_bench", "--child", case, str(ssp)]
        cwd, env = Path(__file__).resolve().parent.parent, None
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"{case}: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _export(venv_bin: Path, out: Path, cwd: Path, env: dict | None = None, example: list[str] | None = None) -> Path:
    """``pmarm export-ssp --example circle_set1`` (or ``example``: how that checkout names the
    scenario) of the environment whose bin folder is ``venv_bin``."""
    subprocess.run([str(venv_bin / "pmarm"), "export-ssp", *(example or ["--example", "circle_set1"]), "--out", str(out)],
                   check=True, stdout=subprocess.DEVNULL, cwd=cwd, env=env)
    return out


def run(before: Path | None = None) -> dict:
    """Measure; ``before``: also the four loops of an earlier checkout with its own .venv
    (its reference and master run there, Ecos and libcosim here on the SSP it exports)."""
    from harness.fmu_cache import ensure_fmus

    ensure_fmus()
    cases = list(CASES) + list(PINNED) + ([f"{k}-before" for k in CASES] if before is not None else [])
    work = Path(tempfile.mkdtemp(prefix="pmarm-loops-"))
    try:
        here = Path(__file__).resolve().parent.parent
        ssps = {"": _export(Path(sys.executable).parent, work / "circle_set1.ssp", here)}
        if before is not None:
            before = Path(before).resolve()
            env = {**os.environ, "PMARM_CACHE": str(before / ".pmarm-cache")}
            ssps["-before"] = _export(before / ".venv" / "bin", work / "before.ssp", before, env,
                                      ["examples/circle_set1.toml"])  # 5f6725f's export-ssp has no --example
        walls: dict[str, list[float]] = {k: [] for k in cases}
        cpus: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(REPEATS):
            for k in cases:
                r = _in_child(k, ssps["-before" if k.endswith("-before") else ""], before)
                walls[k].append(1e6 * r["wall"] / r["steps"])
                cpus[k].append(1e6 * r["cpu"] / r["steps"])
    finally:
        shutil.rmtree(work, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in walls.items()}
    cpu = {k: statistics.median(v) for k, v in cpus.items()}
    return {
        "experiment": "circle_set1", "steps": STEPS, "repeats": REPEATS, "cores": os.cpu_count(),
        "wall_us_per_step": med,
        "wall_spread_us_per_step": {k: [min(v), max(v)] for k, v in walls.items()},
        "cpu_us_per_step": cpu,
        "cpu_spread_us_per_step": {k: [min(v), max(v)] for k, v in cpus.items()},
        "libcosim_over_harness": med["libcosim"] / med["harness"],
        "harness_over_ecos": med["harness"] / med["ecos"],
        "harness_over_reference": med["harness"] / med["reference"],
        "cpu_libcosim_over_harness": cpu["libcosim"] / cpu["harness"],
        "cpu_harness_over_ecos": cpu["harness"] / cpu["ecos"],
        "pinned_libcosim_over_harness": med["libcosim-1cpu"] / med["harness"],
        "pinned_harness_over_ecos": med["harness"] / med["ecos-1cpu"],
        "goals": GOALS,
        "before": str(before) if before is not None else None,
        "after_over_before": {k: med[k] / med[f"{k}-before"] for k in CASES} if before is not None else None,
        "before_ratios": {
            "libcosim_over_harness": med["libcosim-before"] / med["harness-before"],
            "harness_over_ecos": med["harness-before"] / med["ecos-before"],
            "harness_over_reference": med["harness-before"] / med["reference-before"],
        } if before is not None else None,
    }


def report(res: dict) -> str:
    lines = [f"four loops per step ({res['experiment']}, {res['steps']} steps, median of {res['repeats']} "
             f"interleaved rounds, a child process per case and round, {res['cores']} cores; "
             "loading and initialization excluded)", "",
             f"{'loop':17s} {'wall us/step':>12s}  {'spread':16s} {'CPU us/step':>11s}  {'spread':16s}"]
    for k in res["wall_us_per_step"]:
        lo, hi = res["wall_spread_us_per_step"][k]
        clo, chi = res["cpu_spread_us_per_step"][k]
        lines.append(f"{k:17s} {res['wall_us_per_step'][k]:12.1f}  [{lo:6.1f}, {hi:6.1f}] "
                     f"{res['cpu_us_per_step'][k]:11.1f}  [{clo:6.1f}, {chi:6.1f}]")
    g = res["goals"]
    lines += ["",
              f"libcosim / harness  = {res['libcosim_over_harness']:.2f} wall, {res['cpu_libcosim_over_harness']:.2f} CPU "
              f"(goal >= {g['libcosim_over_harness']})",
              f"harness / ecos      = {res['harness_over_ecos']:.2f} wall, {res['cpu_harness_over_ecos']:.2f} CPU "
              f"(goal <= {g['harness_over_ecos']})",
              f"harness / reference = {res['harness_over_reference']:.2f} wall",
              f"pinned to one CPU: libcosim / harness = {res['pinned_libcosim_over_harness']:.2f}, "
              f"harness / ecos = {res['pinned_harness_over_ecos']:.2f} wall"]
    if res.get("before_ratios"):
        b = res["before_ratios"]
        lines += [f"before ({res['before']}): libcosim / harness = {b['libcosim_over_harness']:.2f}, "
                  f"harness / ecos = {b['harness_over_ecos']:.2f}, harness / reference = {b['harness_over_reference']:.2f}",
                  "after / before: " + ", ".join(f"{k} {v:.2f}" for k, v in res["after_over_before"].items())]
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3])
    else:
        print(report(run()))
