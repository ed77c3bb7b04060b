"""Hand-written hosts that run the paper's closed loop with either edition of the units, for
the FMI 3.0 tests: fmpy's FMU2Slave / FMU3Slave stepped Gauss–Seidel or Jacobi (as
harness/cosim/algorithms.py documents them), and Ecos (ecospy's simulation structure).

Each returns {"instance.variable": [value per communication point]} of every Real output,
so the two editions' runs compare value for value.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from fmpy import extract, read_model_description

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from fmus.start_values import start_values  # noqa: E402
from harness.paper import INSTANCES, paper_system  # noqa: E402

__all__ = ["paper_loop", "run_fmpy", "run_ecos", "fmu_paths"]


def paper_loop(name: str):
    """The closed loop of the Section VI experiment ``name`` (its packaged example)."""
    from harness.examples import example_path
    from harness.scenario import load_scenario

    return load_scenario(example_path(name)).closed_loop()


def fmu_paths(folder: Path) -> dict[str, Path]:
    return {inst: Path(folder) / f"{model}.fmu" for inst, model in INSTANCES.items()}


class _Unit:
    """One instance over fmpy, values by name, for either edition."""

    def __init__(self, fmu: Path, name: str, unpack: Path):
        md = read_model_description(str(fmu))
        self.fmi3 = md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
        kw = dict(unzipDirectory=extract(str(fmu), str(unpack)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
        if self.fmi3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=md.guid, **kw)
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(guid=md.guid, **kw)
        self.fmu.instantiate()

    def set(self, values: dict) -> None:
        for name, value in values.items():
            t, vr = self.type[name], [self.vr[name]]
            if t in ("Real", "Float64"):
                (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)(vr, [float(value)])
            elif t in ("Integer", "Int32"):
                (self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger)(vr, [int(value)])
            elif t == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def get(self, names: list[str]) -> list[float]:
        vrs = [self.vr[n] for n in names]
        return list(self.fmu.getFloat64(vrs) if self.fmi3 else self.fmu.getReal(vrs))

    def initialize(self, t0: float) -> None:
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=t0)
        else:
            self.fmu.setupExperiment(startTime=t0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def run_fmpy(fmus: dict[str, Path], loop, coupling: str, unpack: Path, n_steps: int | None = None) -> dict:
    """The closed loop with fmpy, ``coupling`` "gauss-seidel" or "jacobi"."""
    system = paper_system(loop, fmus)
    starts = start_values(loop)
    e = system.experiment
    n = n_steps if n_steps is not None else round((e.stop_time - e.start_time) / e.step)
    units = {c.name: _Unit(c.fmu, c.name, Path(unpack) / c.name) for c in system.components}
    conns = system.connections  # in dependency order: trajectory, plant -> controller, controller -> plant
    rows: dict[str, list[float]] = {f"{i}.{o}": [] for i, u in units.items() for o in u.outputs}

    def transfer_in_order() -> None:
        for c in conns:
            units[c.target].set({c.target_variable: units[c.source].get([c.source_variable])[0]})

    def record() -> None:
        for i, u in units.items():
            for o, v in zip(u.outputs, u.get(u.outputs)):
                rows[f"{i}.{o}"].append(v)

    try:
        for inst, u in units.items():
            u.set(starts.get(inst, {}))
            u.initialize(e.start_time)
        transfer_in_order()
        record()
        for k in range(n):
            t = e.start_time + k * e.step
            for u in units.values():
                u.step(t, e.step)
            if coupling == "gauss-seidel":
                transfer_in_order()
                record()
            else:
                values = [units[c.source].get([c.source_variable])[0] for c in conns]
                record()
                for c, v in zip(conns, values):
                    units[c.target].set({c.target_variable: v})
    finally:
        for u in units.values():
            u.close()
    return rows


# Run in a child: Ecos loads the FMUs in its own way (FMI Library) and keeps them to exit.
_ECOS = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from tests.fmi3_hosts import _ecos_in_process
print(json.dumps(_ecos_in_process(json.loads(sys.argv[2]))))
"""


def run_ecos(fmus: dict[str, Path], experiment: str, n_steps: int) -> dict:
    """The closed loop in Ecos (Jacobi, its only coupling), in a child process."""
    import subprocess

    job = {"fmus": {k: str(v) for k, v in fmus.items()}, "experiment": experiment, "n_steps": n_steps}
    proc = subprocess.run([sys.executable, "-c", _ECOS, str(REPO), json.dumps(job)], capture_output=True,
                          text=True, timeout=900)
    if proc.returncode != 0:
        raise RuntimeError(f"ecos child failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _ecos_in_process(job: dict) -> dict:
    from harness.engines.ecos import _import_ecospy

    _import_ecospy()
    from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

    loop = paper_loop(job["experiment"])
    fmus = {k: Path(v) for k, v in job["fmus"].items()}
    system = paper_system(loop, fmus)
    e = system.experiment
    EcosLib.set_log_level("warn")
    structure = EcosSimulationStructure()
    outputs = {}
    for c in system.components:
        structure.add_model(c.name, str(c.fmu))
        md = read_model_description(str(c.fmu))
        outputs[c.name] = [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
    params = {f"{i}::{n}": v for i, vals in start_values(loop).items() for n, v in vals.items()}
    structure.add_parameter_set("start", params)
    for c in system.connections:
        structure.make_real_connection(f"{c.source}::{c.source_variable}", f"{c.target}::{c.target_variable}")
    sim = EcosSimulation(step_size=e.step, structure=structure)
    rows: dict[str, list[float]] = {f"{i}.{o}": [] for i, names in outputs.items() for o in names}

    def record():
        for i, names in outputs.items():
            for o in names:
                rows[f"{i}.{o}"].append(sim.get_real(f"{i}::{o}"))

    try:
        if not sim.init(e.start_time, "start"):
            raise RuntimeError(f"ecos init failed: {EcosLib.get_last_error()}")
        record()
        for _ in range(job["n_steps"]):
            sim.step(1)
            record()
        sim.terminate()
    finally:
        sim.free()
    return rows
