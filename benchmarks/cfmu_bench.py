"""Any system's cost per FMU-step: a chain of N first-order lags (the C FMU tests/cfmus/lag,
built with cc) in our master, beside fmpy.simulate_fmu of one lag.

* ``harness``: Gauss–Seidel over lag0 → lag1 → … → lag(N-1), N = 1, 5, 10, 20, FMI 3.0 and
  FMI 2.0 builds, every output recorded; the master's stepping loop (loading and
  initialization excluded) in CPU seconds, divided by steps × N: µs per FMU-step. Constant
  in N when a step costs O(N).
* ``fmpy``: ``fmpy.simulate_fmu`` of one lag at the same step; its marginal cost per step
  (the CPU time of a long run minus a short one, over the steps between), so loading and
  initialization cancel.

Median of ``REPEATS`` rounds (interleaved). CPU time of this process (time.process_time),
as fmi_bench: on a shared machine wall times swing with the others' load.
"""
from __future__ import annotations

import statistics
import time
import types
from pathlib import Path

import harness.cosim.execution as execution
from harness.cfmu import build_fmu
from harness.cosim.checks import plan_system
from harness.cosim.execution import Master
from harness.cosim.fmi3 import open_slave
from harness.cosim.system import Component, Connection, ExperimentSetup, System
from harness.engines.harness import record_list

LAG = Path(__file__).resolve().parents[1] / "tests" / "cfmus" / "lag"
REPEATS = 3
STEPS = 2000
STEP = 0.005
SIZES = (1, 5, 10, 20)


def _chain(fmu: Path, n: int, steps: int) -> System:
    comps = tuple(Component(f"lag{i}", fmu, {"T": 0.05 + 0.01 * i}) for i in range(n))
    conns = tuple(Connection(f"lag{i}", "y", f"lag{i + 1}", "u") for i in range(n - 1))
    return System(comps, conns, ExperimentSetup(0.0, steps * STEP, STEP))


def _harness(fmu: Path, n: int) -> float:
    """µs (CPU) per FMU-step of the master's loop over a chain of n lags."""
    system = _chain(fmu, n, STEPS)
    slaves = {c.name: open_slave(c.name, c.fmu) for c in system.components}
    variables = {k: s.variables for k, s in slaves.items()}
    master = Master(system, slaves, plan_system(system, variables, require_connected_inputs=False),
                    record_list(variables))
    clock, execution.time = execution.time, types.SimpleNamespace(perf_counter=time.process_time)
    try:
        result = master.run()
    finally:
        execution.time = clock
    assert result.error is None, result.error
    return master.loop_seconds / (STEPS * n) * 1e6


def _fmpy(fmu: Path) -> float:
    """µs (CPU) per step of fmpy.simulate_fmu of one lag (marginal: long run minus short run)."""
    import fmpy

    def cpu(steps: int) -> float:
        c = time.process_time()
        fmpy.simulate_fmu(str(fmu), stop_time=steps * STEP, output_interval=STEP)
        return time.process_time() - c

    short, long = STEPS // 10, STEPS
    return (cpu(long) - cpu(short)) / (long - short) * 1e6


def run() -> dict:
    fmus = {v: build_fmu(LAG, v) for v in (3, 2)}
    cases = {f"harness-fmi{v}-N{n}": (lambda f=f, n=n: _harness(f, n)) for v, f in fmus.items() for n in SIZES}
    cases.update({f"fmpy-fmi{v}": (lambda f=f: _fmpy(f)) for v, f in fmus.items()})
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(REPEATS):
        for k, f in cases.items():
            times[k].append(f())
    return {"steps": STEPS, "step_s": STEP, "repeats": REPEATS,
            "us_per_fmu_step": {k: statistics.median(v) for k, v in times.items()},
            "spread": {k: [min(v), max(v)] for k, v in times.items()}}


def report(results: dict) -> str:
    rows = [f"C lag chains, {results['steps']} steps of {results['step_s']} s: µs (CPU) per FMU-step, median of "
            f"{results['repeats']}", f"{'case':<22} {'µs/FMU-step':>12}  spread"]
    for k, v in results["us_per_fmu_step"].items():
        lo, hi = results["spread"][k]
        rows.append(f"{k:<22} {v:12.2f}  {lo:.2f} … {hi:.2f}")
    return "\n".join(rows)


if __name__ == "__main__":
    print(report(run()))
