"""Cost of the master per communication step, measured side by side in one run.

Four ways to run the same closed loop (spline path, coefficient set 1, 500 steps):

* ``floor``: a hand-written loop making exactly the FMI calls the master makes
  (same batches, preallocated ctypes arrays, no master logic) — what the FMUs cost;
* ``harness``: our Master (harness.engines.harness.run_system), recording every output;
* ``fmpy-wrappers``: the same loop through fmpy's convenience calls
  (FMU2Slave.getReal/setReal/doStep, which allocate arrays and lists every call);
* ``reference``: pmarm_models' in-process closed loop (no FMI at all).

Loading and initializing the FMUs is excluded from every timing (measured apart).
"""
from __future__ import annotations

import statistics
import time

from fmpy.fmi2 import fmi2Real, fmi2ValueReference

from harness.experiments import experiment_data
from harness.cosim.fmi import FMUSlave
from harness.cosim.checks import plan_system
from harness.cosim.execution import Master
from harness.engines.harness import record_list as _record_list
from harness.fmu_cache import ensure_fmus
from harness.paper import paper_system
from harness.scenario import scenario_from_dict
from pmarm_models.reference import simulate

REPEATS = 5


def _slaves(system):
    slaves = {c.name: FMUSlave(c.name, c.fmu) for c in system.components}
    for c in system.components:
        s = slaves[c.name]
        s.instantiate()
        s.setup_experiment(system.experiment.start_time, system.experiment.stop_time)
        for k, v in c.start_values.items():
            s.set_start(k, v)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
    return slaves


def _groups(system):
    """(source, [source vars], target, [target vars]) in the master's order."""
    order = [
        ("trajectory", "controller", [c for c in system.connections if c.source == "trajectory"]),
        ("plant", "controller", [c for c in system.connections if c.source == "plant"]),
        ("controller", "plant", [c for c in system.connections if c.source == "controller"]),
    ]
    return [(s, [c.source_variable for c in cs], t, [c.target_variable for c in cs]) for s, t, cs in order]


def _loop(system, wrappers: bool) -> float:
    slaves = _slaves(system)
    try:
        n, h, t0 = system.experiment.n_steps, system.experiment.step, system.experiment.start_time
        variables = {k: s.variables for k, s in slaves.items()}
        rec = {}
        for name in _record_list(variables):
            inst, var = name.split(".", 1)
            if variables[inst][var].type == "Real":  # (a Boolean output would need getBoolean)
                rec.setdefault(inst, []).append(variables[inst][var].value_reference)
        groups = [
            (slaves[s], [slaves[s].variables[v].value_reference for v in sv], slaves[t], [slaves[t].variables[v].value_reference for v in tv])
            for s, sv, t, tv in _groups(system)
        ]
        if wrappers:
            fmus = {k: s._fmu for k, s in slaves.items()}
            start = time.perf_counter()
            for k in range(n + 1):
                for src, svr, dst, dvr in groups:
                    dst._fmu.setReal(dvr, src._fmu.getReal(svr))
                for inst, vrs in rec.items():
                    fmus[inst].getReal(vrs)
                if k < n:
                    for f in fmus.values():
                        f.doStep(t0 + k * h, h)
            return time.perf_counter() - start
        prepared = []
        for src, svr, dst, dvr in groups:
            a = (fmi2ValueReference * len(svr))(*svr)
            b = (fmi2ValueReference * len(dvr))(*dvr)
            v = (fmi2Real * len(svr))()
            prepared.append((src._get_real, src._c, a, dst._set_real, dst._c, b, v, len(svr)))
        recs = [(slaves[i]._get_real, slaves[i]._c, (fmi2ValueReference * len(v))(*v), (fmi2Real * len(v))(), len(v)) for i, v in rec.items()]
        steps = [(s._do_step, s._c) for s in slaves.values()]
        start = time.perf_counter()
        for k in range(n + 1):
            for get, sc, a, set_, dc, b, v, m in prepared:
                get(sc, a, m, v)
                set_(dc, b, m, v)
            for get, c, a, v, m in recs:
                get(c, a, m, v)
            if k < n:
                t = t0 + k * h
                for do, c in steps:
                    do(c, t, h, 1)
        return time.perf_counter() - start
    finally:
        for s in slaves.values():
            s.terminate()
            s.free()


def _harness(system) -> float:
    """The Master's stepping loop (its own clock: set-up and initialization excluded)."""
    slaves = {c.name: FMUSlave(c.name, c.fmu) for c in system.components}
    variables = {k: s.variables for k, s in slaves.items()}
    master = Master(system, slaves, plan_system(system, variables), _record_list(variables))
    r = master.run()
    assert r.error is None, r.error
    return master.loop_seconds


def run() -> dict:
    sc = scenario_from_dict(experiment_data("spline_set1"))
    loop = sc.closed_loop()
    fmus = ensure_fmus()
    system = paper_system(loop, fmus)
    n = system.experiment.n_steps
    cases = {
        "floor": lambda: _loop(system, wrappers=False),
        "harness": lambda: _harness(system),
        "fmpy-wrappers": lambda: _loop(system, wrappers=True),
        "reference": lambda: _timed(lambda: simulate(loop)),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(REPEATS):  # interleaved, so drift affects all alike
        for k, f in cases.items():
            times[k].append(f())
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "steps": n,
        "repeats": REPEATS,
        "median_s": med,
        "us_per_step": {k: 1e6 * v / n for k, v in med.items()},
        "harness_over_floor": med["harness"] / med["floor"],
        "wrappers_over_floor": med["fmpy-wrappers"] / med["floor"],
        "harness_over_reference": med["harness"] / med["reference"],
    }


def _timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def report(res: dict) -> str:
    lines = [f"master cost per step (spline/set1, {res['steps']} steps, median of {res['repeats']})", ""]
    lines.append(f"{'loop':16s} {'s/run':>8s} {'us/step':>8s}")
    for k, v in res["median_s"].items():
        lines.append(f"{k:16s} {v:8.4f} {res['us_per_step'][k]:8.1f}")
    lines.append("")
    lines.append(f"harness / floor         = {res['harness_over_floor']:.3f}")
    lines.append(f"fmpy wrappers / floor   = {res['wrappers_over_floor']:.3f}")
    lines.append(f"harness / reference     = {res['harness_over_reference']:.2f}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
