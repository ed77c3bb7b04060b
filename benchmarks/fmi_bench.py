"""The FMI layer's cost per step: the harness against the in-process reference (issue 11, item 2).

circle/set1, 500 steps of 0.01 s, loading and initialization excluded, three cases
interleaved round by round (median and spread of ``REPEATS`` rounds):

* ``reference``: ``pmarm_models.reference.simulate`` (no FMI at all);
* ``harness``: our master over the three FMUs, whose value access is fmus._access
  (value-reference tables over the output cache); its exchange
  (harness.cosim.exchange) makes 4 getReal, 1 getBoolean, 2 setReal and 3 doStep per step;
* ``floor``: the FMI calls the master made before the exchange, hand-written
  (master_bench's floor: 6 getReal, 3 setReal, 3 doStep per step) — what the units cost;
* ``floor-merged``: 3 getReal, 2 setReal, 3 doStep per step, hand-written: one getReal per
  unit serves both the connections and the recording. A lower bound, not a master: the
  plant's recorded pressures and torques depend directly on its inputs and would be
  recorded as read before those were written (the harness reads the plant once more);
* ``harness-generic``: the same, with pythonfmu's generic ``get_*``/``set_*`` (one getter
  lambda per value) put back for the round. The FMUs run in this process, each on the
  private copy of ``fmus._slave`` it bundles (``_pmarm_<digest>_fmus._slave``, loaded
  once per process by the first unit): swapping that class's methods (and its bundled
  pythonfmu's ``Fmi2Slave``'s) swaps what the units execute: a before/after in one run.

Times are CPU seconds of this process (``time.process_time``, also for the master's loop
clock): on a machine shared with other work, wall times swing by a factor of two with
the others' load, CPU time much less. Wall-clock medians are reported alongside.
"""
from __future__ import annotations

import os
import statistics
import sys
import time
import types

from pythonfmu import Fmi2Slave

from fmus._slave import PmarmSlave
from harness.fmu_cache import ensure_fmus
from harness.experiments import experiment_data
from harness.paper import paper_system
from harness.scenario import scenario_from_dict
from pmarm_models.reference import simulate

import harness.cosim.execution as execution
from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from benchmarks.master_bench import _harness, _loop, _slaves

_CPU_CLOCK = types.SimpleNamespace(perf_counter=time.process_time)

REPEATS = 5
_ACCESSORS = ("get_real", "get_integer", "get_boolean", "get_string",
              "set_real", "set_integer", "set_boolean", "set_string")


def _timed(f) -> tuple[float, float]:
    """(CPU s, wall s) of f()."""
    c, w = time.process_time(), time.perf_counter()
    f()
    return time.process_time() - c, time.perf_counter() - w


def _master(system) -> tuple[float, float]:
    """(CPU s, wall s) of the master's stepping loop."""
    wall = _harness(system)
    saved = execution.time
    execution.time = _CPU_CLOCK  # the master's loop clock, for this one run
    try:
        cpu = _harness(system)
    finally:
        execution.time = saved
    return cpu, wall


def _floor(system) -> tuple[float, float]:
    import benchmarks.master_bench as mb

    saved = mb.time
    try:
        wall = _loop(system, wrappers=False)
        mb.time = _CPU_CLOCK
        return _loop(system, wrappers=False), wall
    finally:
        mb.time = saved


def _merged_loop(system, clock) -> float:
    """Gauss-Seidel as the master does it, each unit's outputs read once per step."""
    slaves = _slaves(system)
    try:
        exp = system.experiment
        outs = {k: [v for v in s.variables.values() if v.causality == "output" and v.type == "Real"]
                for k, s in slaves.items()}
        index = {k: {v.name: i for i, v in enumerate(vs)} for k, vs in outs.items()}
        reads = {k: ((fmi2ValueReference * len(vs))(*[v.value_reference for v in vs]), (fmi2Real * len(vs))(), len(vs))
                 for k, vs in outs.items()}
        def target(dst: str, srcs: tuple[str, ...]):
            conns = [c for c in system.connections if c.target == dst and c.source in srcs]
            vr = (fmi2ValueReference * len(conns))(*[slaves[dst].variables[c.target_variable].value_reference
                                                     for c in conns])
            return vr, (fmi2Real * len(conns))(), [(c.source, index[c.source][c.source_variable]) for c in conns]
        to_controller, to_plant = target("controller", ("trajectory", "plant")), target("plant", ("controller",))
        sl = slaves
        def read(k):
            a, v, m = reads[k]
            sl[k]._get_real(sl[k]._c, a, m, v)
        def write(k, tgt):
            vr, buf, src = tgt
            for j, (s, i) in enumerate(src):
                buf[j] = reads[s][1][i]
            sl[k]._set_real(sl[k]._c, vr, len(src), buf)
        steps = [(s._do_step, s._c) for s in slaves.values()]
        n, h, t0 = exp.n_steps, exp.step, exp.start_time
        start = clock()
        for k in range(n + 1):
            read("trajectory")
            read("plant")
            write("controller", to_controller)
            read("controller")
            write("plant", to_plant)
            if k < n:
                t = t0 + k * h
                for do, c in steps:
                    do(c, t, h, 1)
        return clock() - start
    finally:
        for s in slaves.values():
            s.terminate()
            s.free()


def _merged(system) -> tuple[float, float]:
    return _merged_loop(system, time.process_time), _merged_loop(system, time.perf_counter)


def _bundled_slave_classes() -> list[tuple[type, type]]:
    """(PmarmSlave, Fmi2Slave) of every private fmus._slave loaded in this process (and of the host's)."""
    pairs = [(PmarmSlave, Fmi2Slave)]
    for name, mod in list(sys.modules.items()):
        if name.startswith("_pmarm_") and name.endswith("_fmus._slave") and hasattr(mod, "PmarmSlave"):
            base = next(b for b in mod.PmarmSlave.__mro__ if b.__name__ == "Fmi2Slave")
            pairs.append((mod.PmarmSlave, base))
    return pairs


def _generic(system) -> tuple[float, float]:
    pairs = _bundled_slave_classes()
    saved = [(cls, {n: cls.__dict__.get(n) for n in _ACCESSORS}) for cls, _ in pairs]
    try:
        for cls, base in pairs:
            for n in _ACCESSORS:
                setattr(cls, n, getattr(base, n))
        return _master(system)
    finally:
        for cls, names in saved:
            for n, f in names.items():
                if f is None:
                    delattr(cls, n)
                else:
                    setattr(cls, n, f)


def _call_costs(system, calls: int = 3000) -> dict[str, float]:
    """CPU µs per FMI call of the units themselves (pythonfmu's binary, its Python entry, our
    value access; the ctypes call): getReal of one output already evaluated, setReal of one
    input, and one doStep of the trajectory source (whose step does almost nothing)."""
    slaves = _slaves(system)
    try:
        out: dict[str, float] = {}
        traj, ctrl = slaves["trajectory"], slaves["controller"]
        get = traj.port([next(n for n, v in traj.variables.items() if v.causality == "output" and v.type == "Real")])
        put = ctrl.port([next(n for n, v in ctrl.variables.items() if v.causality == "input" and v.type == "Real")])
        get.read()
        for name, f in (("getReal, 1 value, evaluated", get.read), ("setReal, 1 value", put.write)):
            t = time.process_time()
            for _ in range(calls):
                f()
            out[name] = 1e6 * (time.process_time() - t) / calls
        h, t0 = system.experiment.step, system.experiment.start_time
        t = time.process_time()
        for k in range(calls):
            traj.do_step(t0 + k * h, h)
        out["doStep, trajectory"] = 1e6 * (time.process_time() - t) / calls
        return out
    finally:
        for s in slaves.values():
            s.terminate()
            s.free()


def run() -> dict:
    loop = scenario_from_dict(experiment_data("circle_set1")).closed_loop()
    system = paper_system(loop, ensure_fmus())
    n = system.experiment.n_steps
    cases = {
        "reference": lambda: _timed(lambda: simulate(loop)),
        "harness": lambda: _master(system),
        "floor": lambda: _floor(system),
        "floor-merged": lambda: _merged(system),
        "harness-generic": lambda: _generic(system),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    walls: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(REPEATS):
        for k, f in cases.items():
            cpu, wall = f()
            times[k].append(cpu)
            walls[k].append(wall)
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "experiment": "circle_set1",
        "steps": n,
        "repeats": REPEATS,
        "cores": os.cpu_count(),
        "us_per_step": {k: 1e6 * v / n for k, v in med.items()},
        "spread_us_per_step": {k: [1e6 * min(v) / n, 1e6 * max(v) / n] for k, v in times.items()},
        "wall_us_per_step": {k: 1e6 * statistics.median(v) / n for k, v in walls.items()},
        "harness_over_reference": med["harness"] / med["reference"],
        "generic_over_reference": med["harness-generic"] / med["reference"],
        "floor_over_reference": med["floor"] / med["reference"],
        "merged_over_reference": med["floor-merged"] / med["reference"],
        "goal_harness_over_reference": 1.3,
        "call_cpu_us": _call_costs(system),
    }


def report(res: dict) -> str:
    lines = [f"FMI layer per step ({res['experiment']}, {res['steps']} steps, median of {res['repeats']} "
             f"interleaved rounds, {res['cores']} cores)", "",
             f"{'loop':16s} {'CPU us/step':>11s}  {'spread':16s} {'wall us/step':>12s}"]
    for k, v in res["us_per_step"].items():
        lo, hi = res["spread_us_per_step"][k]
        lines.append(f"{k:16s} {v:11.1f}  [{lo:6.1f}, {hi:6.1f}] {res['wall_us_per_step'][k]:12.1f}")
    lines += ["", f"harness / reference         = {res['harness_over_reference']:.2f} "
                  f"(goal <= {res['goal_harness_over_reference']})",
              f"harness-generic / reference = {res['generic_over_reference']:.2f}",
              f"floor / reference           = {res['floor_over_reference']:.2f}",
              f"floor-merged / reference    = {res['merged_over_reference']:.2f}", "",
              "CPU us per FMI call (the units' fixed cost): " + ", ".join(
                  f"{k} {v:.1f}" for k, v in res["call_cpu_us"].items())]
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
