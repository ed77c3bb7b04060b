"""The paper's system: the three units, their wiring, and the experiments of Section VI.

:func:`paper_system` wires TrajectorySource → SlidingModeController ↔ PMArmPlant as
ARCHITECTURE.md says, with a closed loop's start values; :func:`loop_from_system` reads
the closed loop back from a system's start values (an SSP). :data:`PAPER_EXPERIMENTS`
are the twelve runs of Section VI (examples/*.toml and the packaged examples are
written from :func:`experiment_data`).
"""
from __future__ import annotations

import zipfile
from pathlib import Path

from pmarm_models import signals
from pmarm_models.errors import ModelError
from pmarm_models.reference import ClosedLoop

from fmus.interface import CONTROLLER, PLANT, TRAJECTORY

from .cosim.system import Component, Connection, ExperimentSetup, System
from .errors import ScenarioError

__all__ = [
    "INSTANCES",
    "FMU_FILES",
    "PAPER_EXPERIMENTS",
    "FIGURES",
    "paper_system",
    "loop_from_system",
    "output_names",
    "DERIVED_OUTPUTS",
    "recording_plan",
    "pressure_in_band",
    "with_all_outputs",
    "experiment_data",
    "example_toml",
    "examples",
    "example_path",
]

# instance name -> model name (the FMU file is <model>.fmu), in the order the units run
INSTANCES = {"trajectory": TRAJECTORY.model_name, "controller": CONTROLLER.model_name, "plant": PLANT.model_name}
FMU_FILES = {inst: f"{model}.fmu" for inst, model in INSTANCES.items()}
_INTERFACES = {"trajectory": TRAJECTORY, "controller": CONTROLLER, "plant": PLANT}

# (name, section, path, coefficient set, link mass [kg])
PAPER_EXPERIMENTS = [
    *(("spline_%s" % s, "VI.A", "spline", s, 10.0) for s in ("set1", "set2", "set3")),
    *(("line_%s" % s, "VI.B", "line", s, 10.0) for s in ("set1", "set2", "set3")),
    *(("circle_%s" % s, "VI.C", "circle", s, 10.0) for s in ("set1", "set2", "set3")),
    *(("spline_%s_20kg" % s, "VI.D", "spline", s, 20.0) for s in ("set1", "set2", "set3")),
]

# the paper's figures: figure -> (kind, experiments)
FIGURES = {
    "fig04_spline_path_set1": ("path", "spline_set1"),
    "fig05_spline_effort_set1": ("effort", "spline_set1"),
    "fig06_spline_elbow_errors": ("errors", "spline"),
    "fig07_line_path_set3": ("path", "line_set3"),
    "fig08_line_effort_set3": ("effort", "line_set3"),
    "fig09_line_elbow_errors": ("errors", "line"),
    "fig10_circle_path_set1": ("path", "circle_set1"),
    "fig11_circle_effort_set1": ("effort", "circle_set1"),
    "fig12_circle_elbow_errors": ("errors", "circle"),
    "fig13_spline_effort_set1_20kg": ("effort", "spline_set1_20kg"),
}


def output_names() -> list[str]:
    """"instance.variable" of every output of the three units (Real and Boolean), in
    modelDescription order: the columns of every engine's results.csv."""
    return [f"{inst}.{v.name}" for inst, iface in _INTERFACES.items() for v in iface.of("output")]


def _type_of(column: str) -> str:
    inst, _, name = column.partition(".")
    return _INTERFACES[inst].variable(name).type


def recording_plan(types: tuple[str, ...]) -> list[str]:
    """What an engine that records only variables of ``types`` records of the paper's
    system: every output of those types, and the variables the others are derived from."""
    record = [n for n in output_names() if _type_of(n) in types]
    for column, (sources, _) in DERIVED_OUTPUTS.items():
        if _type_of(column) not in types:
            record += [s for s in sources if s not in record]
    return record


def pressure_in_band(loop: ClosedLoop, dp_s, dp_e) -> list[float]:
    """plant.pressure_in_band (1.0 / 0.0) for the pressure differentials the plant holds
    (``pmarm_models.plant.in_band`` of the commanded pressures (3.4)–(3.5), before any clamp)."""
    from pmarm_models.actuation import pressures
    from pmarm_models.plant import in_band

    nominal = loop.plant.nominal
    return [float(in_band(pressures(nominal, (a, b)))) for a, b in zip(dp_s, dp_e)]


# outputs an engine that cannot record their type gets from variables it can record:
# column -> (the variables it is computed from, f(loop, *their columns))
DERIVED_OUTPUTS = {"plant.pressure_in_band": (("plant.dp_s", "plant.dp_e"), pressure_in_band)}


def with_all_outputs(result, loop: ClosedLoop):
    """``result`` with the columns of :func:`output_names`, in that order.

    An output the engine could not record is computed from the variables of
    :data:`DERIVED_OUTPUTS` it recorded instead (which are then dropped); one that
    cannot be computed either is all NaN (documented per engine in docs/EXCHANGE.md).
    """
    import numpy as np

    from .results import Result

    cols, units = {}, {}
    for name in output_names():
        if name in result.columns:
            cols[name], units[name] = result.columns[name], result.units.get(name, "")
        elif name in DERIVED_OUTPUTS and all(s in result.columns for s in DERIVED_OUTPUTS[name][0]):
            sources, derive = DERIVED_OUTPUTS[name]
            cols[name] = np.asarray(derive(loop, *(result.columns[s] for s in sources)), dtype=float)
            units[name] = ""
        else:
            cols[name], units[name] = np.full(len(result.time), np.nan), ""
    return Result(result.time, cols, units, result.engine, result.error)


def paper_system(loop: ClosedLoop, fmus: dict[str, Path], sampled_path_file: str | None = None) -> System:
    """The three units wired as ARCHITECTURE.md, with the loop's start values."""
    from fmus.start_values import start_values

    starts = start_values(loop, sampled_path_file=sampled_path_file)
    comps = tuple(Component(inst, Path(fmus[inst]), starts.get(inst, {})) for inst in INSTANCES)
    conns = [Connection("trajectory", n, "controller", n) for n in signals.CONTROLLER_INPUTS if n.endswith("_ref")]
    conns += [Connection("plant", n, "controller", n) for n in signals.PLANT_STATE_OUTPUTS]
    conns += [Connection("controller", n, "plant", n) for n in signals.PLANT_INPUTS]
    e = loop.experiment
    return System(comps, tuple(conns), ExperimentSetup(e.start_time, e.stop_time, e.step))


def loop_from_system(system: System, workdir: Path, coupling: str | None = None,
                     transient: float | None = None) -> ClosedLoop:
    """The closed loop an (SSP) system describes, from its units' start values.

    Missing parameters take the FMUs' defaults; a sampled path is read from the
    TrajectorySource's resources (unpacked into ``workdir``); coupling and transient (the
    SSP's pmarm annotation) default to the Experiment's. ScenarioError when the start
    values do not describe a pmarm loop.
    """
    from fmus import parameters as fp
    from pmarm_models.paths import OffsetPath
    from pmarm_models.reference import Experiment

    def values(inst: str, table) -> dict:
        return {**fp.defaults(table), **system.component(inst).start_values}

    resources = Path(workdir) / "trajectory-resources"
    with zipfile.ZipFile(system.component("trajectory").fmu) as z:
        for name in z.namelist():
            if name.startswith("resources/") and name.endswith(".csv") and ".." not in name:
                z.extract(name, resources)
    try:
        plant, s0, substeps = fp.plant_from(values("plant", fp.PLANT_PARAMETERS))
        law, model = fp.controller_from(values("controller", fp.CONTROLLER_PARAMETERS))
        path, _, offset = fp.trajectory_from(values("trajectory", fp.TRAJECTORY_PARAMETERS), str(resources / "resources"))
        e = system.experiment
        given = {k: v for k, v in (("coupling", coupling), ("transient", transient)) if v is not None}
        experiment = Experiment(start_time=e.start_time, stop_time=e.stop_time, step=e.step, substeps=substeps, **given)
    except ModelError as exc:
        raise ScenarioError(f"the system's start values do not describe a pmarm loop: {exc}") from None
    return ClosedLoop(
        plant=plant, controller=law, model=model,
        path=OffsetPath(path, offset) if offset else path,
        experiment=experiment,
        initial_state=s0,
    )


def experiment_data(name: str, length_unit: str = "m") -> dict:
    """Scenario data (TOML-shaped) of one experiment of Section VI."""
    for n, section, path, cset, mass in PAPER_EXPERIMENTS:
        if n == name:
            return {
                "name": n,
                "description": f"Section {section}: {path} path, plant coefficients {cset}, m1 = m2 = {mass:g} kg",
                "arm": {"m1": mass, "m2": mass},
                "actuator": {"length_unit": length_unit},
                "shoulder": {"set": cset},
                "elbow": {"set": cset},
                "controller": {"model_set": "ideal"},
                "path": {"kind": path},
                "experiment": {"stop_time": 5.0, "step": 0.01, "transient": 1.0},
            }
    raise KeyError(name)


def example_toml(name: str) -> str:
    """The TOML of the example ``name`` (regenerate examples/ with ``python -m harness.paper``)."""
    import tomli_w

    d = experiment_data(name)
    head = f"# {d['description']}\n# Run: pmarm run --example {name} --out out/{name}\n"
    return head + tomli_w.dumps(d)


def examples() -> dict[str, str]:
    """name → description of every example scenario shipped in the package."""
    import tomllib

    out = {}
    for p in sorted(_EXAMPLES.glob("*.toml")):
        out[p.stem] = tomllib.loads(p.read_text()).get("description", "")
    return out


def example_path(name: str) -> Path:
    """The packaged scenario file of example ``name`` (ScenarioError naming the choices)."""
    p = _EXAMPLES / f"{name}.toml"
    if "/" in name or not p.is_file():
        raise ScenarioError(f"--example: no example {name!r} (pmarm examples lists them: {', '.join(examples())})")
    return p


_EXAMPLES = Path(__file__).resolve().parent / "examples"

if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "examples"
    out.mkdir(exist_ok=True)
    for n, *_ in PAPER_EXPERIMENTS:
        (out / f"{n}.toml").write_text(example_toml(n))
        print(out / f"{n}.toml")
