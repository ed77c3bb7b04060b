"""The FMI layer's cost per step: the harness against the in-process reference (issue 11, item 2).

circle/set1, 500 steps of 0.01 s, loading and initialization excluded, three cases
interleaved round by round (median and spread of ``REPEATS`` rounds):

* ``reference``: ``pmarm_models.reference.simulate`` (no FMI at all);
* ``harness``: our master over the three FMUs, whose value access is fmus._access
  (value-reference tables over the output cache);
* ``harness-generic``: the same, with pythonfmu's generic ``get_*``/``set_*`` (one getter
  lambda per value) put back for the round. The FMUs run in this process and import
  the ``fmus`` package already loaded here, so swapping the class's methods swaps what
  the units execute: a before/after in one run.
"""
from __future__ import annotations

import os
import statistics

from pythonfmu import Fmi2Slave

from fmus._slave import PmarmSlave
from harness.experiments import experiment_data
from harness.scenario import scenario_from_dict
from harness.run import ensure_fmus, paper_system
from pmarm_models.reference import simulate

from benchmarks.master_bench import _harness, _timed

REPEATS = 5
_ACCESSORS = ("get_real", "get_integer", "get_boolean", "get_string",
              "set_real", "set_integer", "set_boolean", "set_string")


def _generic(system) -> float:
    saved = {n: PmarmSlave.__dict__.get(n) for n in _ACCESSORS}
    try:
        for n in _ACCESSORS:
            setattr(PmarmSlave, n, getattr(Fmi2Slave, n))
        return _harness(system)
    finally:
        for n, f in saved.items():
            if f is None:
                delattr(PmarmSlave, n)
            else:
                setattr(PmarmSlave, n, f)


def run() -> dict:
    loop = scenario_from_dict(experiment_data("circle_set1")).closed_loop()
    system = paper_system(loop, ensure_fmus())
    n = system.experiment.n_steps
    cases = {
        "reference": lambda: _timed(lambda: simulate(loop)),
        "harness": lambda: _harness(system),
        "harness-generic": lambda: _generic(system),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(REPEATS):
        for k, f in cases.items():
            times[k].append(f())
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "experiment": "circle_set1",
        "steps": n,
        "repeats": REPEATS,
        "cores": os.cpu_count(),
        "us_per_step": {k: 1e6 * v / n for k, v in med.items()},
        "spread_us_per_step": {k: [1e6 * min(v) / n, 1e6 * max(v) / n] for k, v in times.items()},
        "harness_over_reference": med["harness"] / med["reference"],
        "generic_over_reference": med["harness-generic"] / med["reference"],
        "goal_harness_over_reference": 1.3,
    }


def report(res: dict) -> str:
    lines = [f"FMI layer per step ({res['experiment']}, {res['steps']} steps, median of {res['repeats']} "
             f"interleaved rounds, {res['cores']} cores)", "", f"{'loop':16s} {'us/step':>8s}  spread"]
    for k, v in res["us_per_step"].items():
        lo, hi = res["spread_us_per_step"][k]
        lines.append(f"{k:16s} {v:8.1f}  [{lo:.1f}, {hi:.1f}]")
    lines += ["", f"harness / reference         = {res['harness_over_reference']:.2f} "
                  f"(goal <= {res['goal_harness_over_reference']})",
              f"harness-generic / reference = {res['generic_over_reference']:.2f}"]
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run()))
