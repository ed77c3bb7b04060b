"""The FMU contract: fmus.parameters, the adapters' dependencies, and the built FMUs.

Layers: the parameter mapping and start values against the dataclasses (no FMU); the
declared ModelStructure dependencies against what the adapter classes really compute
(no FMU); then the three built FMUs through fmpy's FMU2Slave: validation, the
modelDescription, stepping, agreement with pmarm_models (equilibrium, control law,
joint references), errors the FMI way, FMU state round trips, the bundle running in a
clean interpreter, and the closed loop against ``pmarm_models.reference.simulate``.
"""
from __future__ import annotations

import ast
import json
import math
import os
import random
import subprocess
import sys
import zipfile
from dataclasses import fields, replace
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Discard,
    fmi2Error,
    fmi2LastSuccessfulTime,
)
from fmpy.validation import validate_fmu
from lxml import etree

from fmus import interface, parameters, path_csv, start_values
from fmus.build import BuildError, build_fmus, variable_table
from fmus.pmarm_plant import PMArmPlant
from fmus.sliding_mode_controller import SlidingModeController
from fmus.trajectory_source import TrajectorySource
from pmarm_models.actuation import INITIAL_DIRECTION, ActuatorParameters, update_direction
from pmarm_models.arm import ArmParameters
from pmarm_models.equilibrium import THETA_EQ, nominal_pressures
from pmarm_models.errors import ParameterError, WorkspaceError
from pmarm_models.muscle import IDEAL, P_MIN_KPA, MuscleCoefficients, coefficient_set
from pmarm_models.paths import SampledPath, joint_reference, make_path
from pmarm_models.plant import PlantModel
from pmarm_models.reference import Experiment, paper_loop, simulate
from pmarm_models.signals import (
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUTS,
    TRAJECTORY_OUTPUTS,
)
from pmarm_models.paths import JointReference
from pmarm_models.sliding_mode import SlidingModeParameters, control_law

MODELS = ("PMArmPlant", "SlidingModeController", "TrajectorySource")
H = Experiment().step


# =========================================================================================
# fmus.parameters: generated from the dataclasses, and back
# =========================================================================================


def test_parameter_names_and_defaults_come_from_the_dataclasses():
    pp, cp = parameters.PLANT_PARAMETERS, parameters.CONTROLLER_PARAMETERS
    for f in fields(ArmParameters):
        assert pp[f.name].default == getattr(ArmParameters(), f.name) == cp[f.name].default
    for name in ("n_s", "n_e"):
        assert pp[name].type == "Integer" and pp[name].default == getattr(ActuatorParameters(), name)
    for f in fields(MuscleCoefficients):
        if f.name != "length_unit":
            assert pp[f"shoulder_{f.name}"].default == getattr(IDEAL, f.name) == pp[f"elbow_{f.name}"].default
    assert pp["shoulder_set"].default == "ideal" and pp["length_unit"].default == "m"
    nominal = nominal_pressures(ArmParameters(), ActuatorParameters(), THETA_EQ)
    assert [pp[n].default for n in ("P0bs", "P0ts", "P0be", "P0te")] == list(nominal.as_tuple())
    assert pp["substeps"].default == Experiment().substeps and pp["clamp_pressures"].default is False
    smc = SlidingModeParameters()
    for f in fields(SlidingModeParameters):
        name = {"k1": "k1_fixed", "k2": "k2_fixed"}.get(f.name, f.name)
        assert cp[name].default == getattr(smc, f.name)
    assert "k1" not in cp and "k1" in CONTROLLER_OUTPUTS  # outputs keep the signals.py names
    assert parameters.TRAJECTORY_PARAMETERS["l2"].default == ArmParameters().l2


@pytest.mark.parametrize(
    "loop",
    [
        paper_loop("spline", "set1"),
        paper_loop("circle", "set3", mass=20.0, length_unit="cm"),
        paper_loop("line", "ideal", experiment=Experiment(substeps=4),
                   controller=SlidingModeParameters(gain_mode="bound", delta12=0.1)),
    ],
    ids=["spline-set1", "circle-set3-cm-20kg", "line-ideal-bound"],
)
def test_start_values_rebuild_the_loop_exactly(loop):
    sv = start_values.start_values(loop)
    assert set(sv) == {"trajectory", "controller", "plant"}
    plant, s0, substeps = parameters.plant_from(sv["plant"])
    assert plant == loop.plant and substeps == loop.experiment.substeps
    _, ref0 = joint_reference(loop.path, loop.experiment.start_time, loop.plant.arm)
    assert s0 == (ref0.theta[0], ref0.theta[1], 0.0, 0.0)
    assert parameters.controller_from(sv["controller"]) == (loop.controller, loop.model)
    path, arm, offset = parameters.trajectory_from(sv["trajectory"], None)
    assert type(path) is type(loop.path) and (arm.l1, arm.l2) == (loop.plant.arm.l1, loop.plant.arm.l2)
    assert offset == 0.0


def test_start_values_custom_coefficients_and_sampled_path(tmp_path):
    custom = replace(coefficient_set("set2")[0], F1=1.5)
    loop = paper_loop("spline", "set2")
    loop = replace(loop, plant=replace(loop.plant, act=replace(loop.plant.act, shoulder=custom)),
                   path=SampledPath([0.0, 1.0, 2.0], [0.3, 0.35, 0.4], [0.3, 0.32, 0.3]),
                   initial_state=(0.1, 1.0, 0.0, 0.0))
    sv = start_values.start_values(loop, sampled_path_file="paths/my.csv")
    assert sv["plant"]["shoulder_set"] == "custom" and sv["plant"]["elbow_set"] == "set2"
    assert parameters.plant_from(sv["plant"])[:2] == (loop.plant, (0.1, 1.0, 0.0, 0.0))
    assert sv["trajectory"]["path"] == "sampled" and sv["trajectory"]["path_file"] == "paths/my.csv"
    (tmp_path / "paths").mkdir()
    path_csv.write_path_csv(loop.path, tmp_path / "paths" / "my.csv")
    path, _, _ = parameters.trajectory_from(sv["trajectory"], str(tmp_path))
    assert (path.t, path.x, path.y) == (loop.path.t, loop.path.x, loop.path.y)
    assert path.point(0.7) == loop.path.point(0.7)


@pytest.mark.parametrize(
    "table, name, value, match",
    [
        ("plant", "m1", -1.0, r"m1 must lie in \[0, inf\] kg, got -1.0"),
        ("plant", "m2", 0.0, r"m2 must be a positive finite number"),
        ("plant", "n_s", 0, r"n_s must lie in \[1, inf\]"),
        ("plant", "shoulder_set", "set9", r"shoulder_set must be one of ideal, set1, set2, set3, custom"),
        ("plant", "length_unit", "mm", r"length_unit must be one of m, cm"),
        ("plant", "P0bs", math.nan, r"P0bs must be a finite number"),
        ("controller", "gain_mode", "adaptive", r"gain_mode must be one of fixed, bound"),
        ("controller", "mu1", 0.0, r"mu1 must be positive"),
        ("trajectory", "path", "spiral", r"path must be one of spline, line, circle, sampled"),
    ],
)
def test_invalid_parameters_name_the_parameter(table, name, value, match):
    tables = {"plant": (parameters.PLANT_PARAMETERS, parameters.plant_from),
              "controller": (parameters.CONTROLLER_PARAMETERS, parameters.controller_from),
              "trajectory": (parameters.TRAJECTORY_PARAMETERS, lambda v: parameters.trajectory_from(v, None))}
    t, build = tables[table]
    values = {**parameters.defaults(t), name: value}
    with pytest.raises(ParameterError, match=match):
        build(values)


@pytest.mark.parametrize("name", ["/etc/passwd", "../secret.csv", "a/../../b.csv", ""])
def test_path_file_stays_inside_the_resources(tmp_path, name):
    with pytest.raises(ParameterError, match="path_file"):
        path_csv.resource_file(str(tmp_path), name)


def test_path_csv_round_trip_is_exact_and_errors_name_the_line(tmp_path):
    p = SampledPath([0.0, 0.1, 0.3], [0.1 + 0.2, 1 / 3, 0.5], [math.pi / 10, 0.2, 0.25])
    path_csv.write_path_csv(p, tmp_path / "p.csv")
    q = path_csv.read_path_csv(tmp_path / "p.csv")
    assert (q.t, q.x, q.y) == (p.t, p.x, p.y)
    (tmp_path / "bad.csv").write_text("t,x,y\n0,0.3,0.3\n# comment\n1,abc,0.3\n")
    with pytest.raises(ParameterError, match=r"line 4: expected three numbers"):
        path_csv.read_path_csv(tmp_path / "bad.csv")
    (tmp_path / "hdr.csv").write_text("time,x,y\n0,0.3,0.3\n1,0.3,0.3\n")
    with pytest.raises(ParameterError, match="header t,x,y"):
        path_csv.read_path_csv(tmp_path / "hdr.csv")


def test_build_refuses_a_bad_path_csv_before_building(tmp_path):
    (tmp_path / "bad.csv").write_text("t,x,y\n0,0.3,0.3\n")  # one sample: no spline
    with pytest.raises(BuildError, match="at least 2 samples"):
        build_fmus(tmp_path / "out", path_csv=tmp_path / "bad.csv")
    assert not list((tmp_path / "out").glob("*.fmu"))


# =========================================================================================
# The declared dependencies against what the adapters compute (in process, no FMU)
# =========================================================================================


def _python_unit(cls, values: dict, start_time: float = 0.0, resources: str | None = None):
    """An adapter instance driven through pythonfmu's Python API, initialized."""
    u = cls(instance_name="probe", resources=resources)
    for name, v in values.items():
        var = next(x for x in u.vars.values() if x.name == name)
        kind = type(var).__name__
        getattr(u, f"set_{kind.lower()}")([var.value_reference], [v])
    u.setup_experiment(start_time, None, None)
    u.enter_initialization_mode()
    u.exit_initialization_mode()
    return u


def _read(u, names) -> dict:
    out = {}
    for x in u.vars.values():
        if x.name in names:
            kind = type(x).__name__.lower()
            out[x.name] = getattr(u, f"get_{kind}")([x.value_reference])[0]
    return out


def _changed(a: dict, b: dict) -> set[str]:
    return {n for n in a if not (a[n] == b[n] or (isinstance(a[n], float) and math.isnan(a[n]) and math.isnan(b[n])))}


_PLANT_BASE = {"theta1_0": 0.3, "theta2_0": 1.2, "dtheta1_0": 0.4, "dtheta2_0": -0.7, "dp_s": 5.0, "dp_e": -3.0,
               "shoulder_set": "set1", "elbow_set": "set2"}
_CONTROLLER_BASE = {"gain_mode": "bound", "delta12": 0.1, "delta21": 0.05,
                    "theta1": 0.3, "theta2": 1.2, "dtheta1": 0.4, "dtheta2": -0.7,
                    "theta1_ref": 0.25, "theta2_ref": 1.25, "dtheta1_ref": 0.3, "dtheta2_ref": -0.6,
                    "ddtheta1_ref": 0.2, "ddtheta2_ref": -0.1}


@pytest.mark.parametrize("cls, base", [(PMArmPlant, _PLANT_BASE), (SlidingModeController, _CONTROLLER_BASE)],
                         ids=["plant", "controller"])
def test_output_dependencies_are_exactly_the_direct_feedthrough(cls, base):
    """Perturb each input after initialization: the outputs that change are the declared
    ones (Booleans, which a small change need not flip: at least no undeclared change)."""
    iface = cls.interface
    outputs = [v.name for v in iface.of("output")]
    u = _python_unit(cls, base)
    ref = _read(u, outputs)
    for inp in iface.of("input"):
        x = _read(u, [inp.name])[inp.name]
        u.set_real([u_vr(u, inp.name)], [x + 1e-3])
        changed = _changed(ref, _read(u, outputs))
        u.set_real([u_vr(u, inp.name)], [x])
        for out in iface.of("output"):
            declared = inp.name in out.depends
            if out.type == "Real":
                assert (out.name in changed) == declared, f"{out.name} vs {inp.name}"
            else:
                assert declared or out.name not in changed
    assert _read(u, outputs) == ref


def u_vr(u, name: str) -> int:
    return next(x.value_reference for x in u.vars.values() if x.name == name)


def _perturbed(p: parameters.Parameter, v):
    if p.type == "Real":
        return v * 1.01 + 1e-3
    if p.type == "Integer":
        return v + 1
    if p.type == "Boolean":
        return not v
    others = [c for c in p.choices or () if c != v and c not in ("sampled", "custom")]
    return others[0] if others else None


@pytest.mark.parametrize(
    "cls, table, bases",
    [
        (PMArmPlant, parameters.PLANT_PARAMETERS,
         [_PLANT_BASE, {**_PLANT_BASE, "nominal_from_equilibrium": True, "shoulder_set": "custom", "elbow_set": "custom"}]),
        (SlidingModeController, parameters.CONTROLLER_PARAMETERS,
         [_CONTROLLER_BASE, {**_CONTROLLER_BASE, "gain_mode": "fixed", "nominal_from_equilibrium": True}]),
        (TrajectorySource, parameters.TRAJECTORY_PARAMETERS, [{"path": "circle"}, {"path": "line", "time_offset": 0.4}]),
    ],
    ids=["plant", "controller", "trajectory"],
)
def test_initial_unknowns_declare_every_parameter_and_input_they_use(cls, table, bases):
    iface = cls.interface
    unknowns = [v for v in iface.variables if v.causality in ("output", "calculatedParameter")]
    names = [v.name for v in unknowns]
    knowns = [(n, table[n]) for n in table] + [(v.name, None) for v in iface.of("input")]
    for base in bases:
        ref = _read(_python_unit(cls, base, start_time=0.3), names)
        for name, p in knowns:
            start = base.get(name, p.default if p else iface.variable(name).start)
            value = _perturbed(p, start) if p else start + 1e-3
            if value is None:
                continue
            try:
                got = _read(_python_unit(cls, {**base, name: value}, start_time=0.3), names)
            except (ParameterError, WorkspaceError):
                continue
            for v in unknowns:
                if v.name in _changed(ref, got):
                    assert name in v.initial_depends, f"{v.name} changes with {name} but does not declare it"


# =========================================================================================
# The built FMUs through fmpy
# =========================================================================================


def _callbacks(log: list):
    def on_log(env, instance, status, category, message):
        log.append((status, message.decode("utf-8", "replace")))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(on_log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


class Unit:
    """One instance of a built FMU on fmpy's FMU2Slave, in initialization mode, its log kept."""

    def __init__(self, fmu: Path, workdir: Path, name: str, start: dict | None = None, start_time: float = 0.0):
        self.md = read_model_description(str(fmu))
        self.vars = {v.name: v for v in self.md.modelVariables}
        unpacked = workdir / f"{name}-{len(list(workdir.iterdir()))}"
        extract(str(fmu), str(unpacked))
        self.log: list[tuple[int, str]] = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unpacked),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=_callbacks(self.log), loggingOn=True)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**(start or {}))

    def vr(self, names) -> list[int]:
        return [self.vars[n].valueReference for n in names]

    def set(self, **values) -> None:
        for name, v in values.items():
            var = self.vars[name]
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[var.type]
            setter([var.valueReference], [v])

    def set_reals(self, names, values) -> None:
        self.fmu.setReal(self.vr(names), list(values))

    def reals(self, names) -> list[float]:
        return self.fmu.getReal(self.vr(names))

    def get(self, name):
        var = self.vars[name]
        getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                  "Boolean": self.fmu.getBoolean, "String": self.fmu.getString}[var.type]
        return getter([var.valueReference])[0]

    def exit(self) -> "Unit":
        self.fmu.exitInitializationMode()
        return self

    def step(self, t: float, h: float = H) -> None:
        self.fmu.doStep(t, h)

    def messages(self, status: int) -> list[str]:
        return [m for s, m in self.log if s == status]


@pytest.fixture
def unit(tmp_path, built_fmus):
    """unit(model, **start) -> Unit; every unit is terminated and freed afterwards."""
    made: list[Unit] = []

    def make(model: str, start_time: float = 0.0, **start) -> Unit:
        u = Unit(built_fmus[model], tmp_path, model, start, start_time)
        made.append(u)
        return u

    yield make
    for u in made:
        try:
            u.fmu.terminate()
        except FMICallException:  # an instance in error: FMI allows only freeing it
            pass
        u.fmu.freeInstance()


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_fmu_passes_fmpy_validation(built_fmus, model):
    assert validate_fmu(str(built_fmus[model])) == []


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_model_description_is_complete(built_fmus, model):
    md = read_model_description(str(built_fmus[model]))
    iface = interface.INTERFACES[model]
    units = {u.name: u for u in md.unitDefinitions}
    assert [v.name for v in md.modelVariables] == list(iface.names)
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
    cs = md.coSimulation
    assert (cs.needsExecutionTool, cs.canGetAndSetFMUstate, cs.canSerializeFMUstate) == (False, True, True)
    e = Experiment()
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (e.start_time, e.stop_time, e.step)
    index = {v.name: i for i, v in enumerate(md.modelVariables)}
    outputs = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert outputs == {v.name: list(v.depends) for v in iface.of("output")}
    initial = {u.variable.name: [d.name for d in u.dependencies] for u in md.initialUnknowns}
    assert initial == {v.name: list(v.initial_depends) for v in iface.variables
                       if v.causality in ("output", "calculatedParameter")}
    assert all(list(map(index.get, d)) == sorted(map(index.get, d)) for d in initial.values())


@pytest.mark.integration
def test_units_are_si_and_starts_are_the_dataclass_defaults(built_fmus):
    with zipfile.ZipFile(built_fmus["PMArmPlant"]) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    base = {u.get("name"): dict(u.find("BaseUnit").attrib) for u in root.iter("Unit")}
    assert base["kPa"] == {"kg": "1", "m": "-1", "s": "-2", "factor": "1000.0"}
    assert base["N.m"] == {"kg": "1", "m": "2", "s": "-2"}
    assert base["N/kPa"] == {"m": "2", "factor": "0.001"}

    def start(model, name):
        md = read_model_description(str(built_fmus[model]))
        v = next(v for v in md.modelVariables if v.name == name)
        return float(v.start) if v.type == "Real" else v.start

    nominal = nominal_pressures(ArmParameters(), ActuatorParameters(), THETA_EQ)
    assert start("PMArmPlant", "m1") == ArmParameters().m1
    assert start("PMArmPlant", "P0ts") == nominal.P0ts  # exact: written with repr, not %.16g
    assert start("PMArmPlant", "elbow_B1d") == IDEAL.B1d
    assert start("SlidingModeController", "k1_fixed") == SlidingModeParameters().k1
    assert start("SlidingModeController", "Gamma2") == SlidingModeParameters().Gamma2
    assert start("TrajectorySource", "path_file") == parameters.SAMPLED_PATH_FILE


@pytest.mark.integration
def test_variable_table_lists_every_variable(built_fmus):
    for model in MODELS:
        table = variable_table(built_fmus[model])
        assert table.count("\n| `") == len(interface.INTERFACES[model].variables)
        assert "| name | causality | variability | type | unit | default | description |" in table
    # P0ts's default: (4.3)-(4.5) written out by hand (tests/test_equilibrium.py), 409.54 kPa
    from test_equilibrium import paper_numbers_by_hand

    row = next(r for r in variable_table(built_fmus["PMArmPlant"]).splitlines() if r.startswith("| `P0ts` |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:5] == ["parameter", "fixed", "Real", "kPa"]
    assert float(cells[5]) == pytest.approx(paper_numbers_by_hand(1.0)[0], rel=1e-12)
    assert cells[5] == repr(float(cells[5]))  # at full precision


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_loads_and_steps(unit, model):
    u = unit(model)
    names = [v.name for v in u.md.modelVariables if v.type == "Real" and v.causality == "output"]
    in_initialization = u.reals(names)  # InitialUnknowns are readable in initialization mode
    u.exit()
    assert u.reals(names) == in_initialization
    for k in range(5):
        u.step(k * H)
    assert all(math.isfinite(v) for v in u.reals(names))
    assert not u.messages(3) and not u.messages(1)


@pytest.mark.integration
def test_fixed_parameters_cannot_change_after_initialization(unit):
    u = unit("PMArmPlant").exit()
    with pytest.raises(FMICallException) as exc:
        u.set(m1=20.0)
    assert exc.value.status == fmi2Error
    assert u.get("m1") == ArmParameters().m1
    assert any("parameter m1 is fixed" in m for m in u.messages(3))
    u.step(0.0)  # the instance stays usable


@pytest.mark.integration
@pytest.mark.parametrize("length_unit", ["m", "cm"])
def test_plant_at_the_section_iv_equilibrium_stays_put(unit, length_unit):
    """At (theta1_eq, theta2_eq), at rest, dp = 0, ideal muscles and the Section IV nominal
    pressures the arm does not move: the FMU's state is PlantModel.step's, bit for bit.

    Under the paper's reading ("m") the muscles are nearly pure force sources and this
    equilibrium is open-loop unstable (gravity stiffness m2 lc2 g sin 45° ≈ 16 N m/rad
    against ≈ 0.3 N m/rad of muscle stiffness at the elbow: growth ≈ 3.9/s), so the
    rounding-level residual acceleration (~3e-14 rad/s²) grows to ~1e-7 rad by t = 5 s;
    it stays below 1e-9 rad for 3 s. With "cm" (K, B 100 times stiffer) it is stable and
    stays put to 1e-9 rad for the full 5 s.
    """
    si, ei = coefficient_set("ideal", length_unit)
    arm, act = ArmParameters(), ActuatorParameters(shoulder=si, elbow=ei)
    nominal = nominal_pressures(arm, act, THETA_EQ)
    start = dict(theta1_0=THETA_EQ[0], theta2_0=THETA_EQ[1], dtheta1_0=0.0, dtheta2_0=0.0, length_unit=length_unit,
                 shoulder_set="ideal", elbow_set="ideal", dp_s=0.0, dp_e=0.0,
                 **dict(zip(("P0bs", "P0ts", "P0be", "P0te"), nominal.as_tuple())))
    u = unit("PMArmPlant", **start).exit()
    model = PlantModel(arm, act, nominal)
    s = s0 = (THETA_EQ[0], THETA_EQ[1], 0.0, 0.0)
    assert max(map(abs, model.derivatives(s0, (0.0, 0.0), INITIAL_DIRECTION)[2:])) < 1e-12
    drift = []
    for k in range(Experiment().n_steps):
        u.step(k * H)
        s = model.step(s, (0.0, 0.0), INITIAL_DIRECTION, H)
        got = tuple(u.reals(["theta1", "theta2", "dtheta1", "dtheta2"]))
        assert got == s
        drift.append(max(abs(got[0] - s0[0]), abs(got[1] - s0[1])))
    assert u.get("pressure_in_band")
    if length_unit == "cm":
        assert max(drift) < 1e-9
    else:
        assert max(drift[:300]) < 1e-9 and max(drift) < 1e-6


@pytest.mark.integration
@pytest.mark.parametrize("gain_mode", ["fixed", "bound"])
def test_controller_outputs_equal_the_control_law(unit, gain_mode):
    smc = SlidingModeParameters(gain_mode=gain_mode)
    loop = paper_loop("spline", "set1", controller=smc)
    u = unit("SlidingModeController", **start_values.start_values(loop)["controller"]).exit()
    rng = random.Random(20240 + len(gain_mode))
    inputs = list(CONTROLLER_INPUTS)
    outputs = ["dp_s", "dp_e", "sigma1", "sigma2", "k1", "k2"]
    direction, previous = INITIAL_DIRECTION, (0.0, 0.0)

    def law(x):
        v = dict(zip(inputs, x))
        ref = JointReference((v["theta1_ref"], v["theta2_ref"]), (v["dtheta1_ref"], v["dtheta2_ref"]),
                             (v["ddtheta1_ref"], v["ddtheta2_ref"]))
        return control_law((v["theta1"], v["theta2"]), (v["dtheta1"], v["dtheta2"]), ref, loop.controller,
                           loop.model, direction)

    for k in range(8):
        x = [rng.uniform(-1.2, 1.2), rng.uniform(0.3, 2.8), rng.uniform(-2, 2), rng.uniform(-2, 2),
             rng.uniform(-5, 5), rng.uniform(-5, 5)]  # references
        x += [x[0] + rng.uniform(-0.3, 0.3), x[1] + rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), rng.uniform(-2, 2)]
        u.set_reals(inputs, x)
        c = law(x)
        want = [*c.dp, *c.sigma, *c.k]
        got = u.reals(outputs)
        assert all(abs(g - w) <= 1e-12 * max(1.0, abs(w)) for g, w in zip(got, want)), (k, got, want)
        u.step(k * H)  # commits c: the status follows the controller's own commands
        direction, previous = update_direction(previous, c.dp, direction), c.dp
        c2 = law(x)  # a read after doStep without new inputs: same inputs, new status
        got2 = u.reals(outputs)
        assert all(abs(g - w) <= 1e-12 * max(1.0, abs(w)) for g, w in zip(got2, [*c2.dp, *c2.sigma, *c2.k]))


def _embedded_path(fmu: Path) -> SampledPath:
    with zipfile.ZipFile(fmu) as z:
        text = z.read(f"resources/{parameters.SAMPLED_PATH_FILE}").decode()
    rows = [tuple(map(float, line.split(","))) for line in text.splitlines()[1:] if line]
    return SampledPath(*map(list, zip(*rows)))


def _reachable_steps(path, arm, h: float, n: int) -> list[float]:
    """Times t_0 = 0, t_k = t_{k-1} + h (the FMU's arithmetic) while the path is in reach."""
    times, t = [], 0.0
    for _ in range(n + 1):
        try:
            joint_reference(path, t, arm)
        except WorkspaceError:
            break
        times.append(t)
        t = t + h
    return times


@pytest.mark.integration
@pytest.mark.parametrize("kind", ["spline", "line", "circle", "sampled"])
def test_trajectory_outputs_equal_joint_reference(unit, built_fmus, kind):
    arm = ArmParameters()
    path = _embedded_path(built_fmus["TrajectorySource"]) if kind == "sampled" else make_path(kind)
    times = _reachable_steps(path, arm, H, Experiment().n_steps)
    assert len(times) > 100
    u = unit("TrajectorySource", path=kind).exit()
    names = list(TRAJECTORY_OUTPUTS)
    for k, t in enumerate(times):
        if k:
            u.step(times[k - 1])
        p, ref = joint_reference(path, t, arm)
        assert u.reals(names) == [*ref.theta, *ref.dtheta, *ref.ddtheta, p.x, p.y], t


@pytest.mark.integration
def test_out_of_reach_point_fails_the_step_with_time_and_point(unit, built_fmus):
    path, arm = _embedded_path(built_fmus["TrajectorySource"]), ArmParameters()
    times = _reachable_steps(path, arm, H, 1000)
    t_last = times[-1]
    t_bad = t_last + H
    with pytest.raises(WorkspaceError):
        joint_reference(path, t_bad, arm)
    u = unit("TrajectorySource", path="sampled").exit()
    for t in times[:-1]:
        u.step(t)
    before = u.reals(list(TRAJECTORY_OUTPUTS))
    saved = u.fmu.getFMUstate()  # FMI 2.0: a step is redone from a state saved before it
    with pytest.raises(FMICallException) as exc:
        u.step(t_last)
    # pythonfmu 0.7: do_step returning False is fmi2Discard (a smaller step can succeed)
    assert exc.value.status == fmi2Discard
    assert u.fmu.getRealStatus(fmi2LastSuccessfulTime) == t_last
    errors = u.messages(3)
    p = path.point(t_bad)
    assert len(errors) == 1 and "out of reach" in errors[0]
    assert f"t = {t_bad:.6g} s" in errors[0] and f"({p.x:.6g}, {p.y:.6g}) m" in errors[0]
    assert u.reals(list(TRAJECTORY_OUTPUTS)) == before  # nothing committed
    u.fmu.setFMUstate(saved)
    u.fmu.freeFMUstate(saved)
    u.step(t_last, H / 10)  # a smaller step succeeds
    assert math.isfinite(u.reals(["theta1_ref"])[0])


@pytest.mark.integration
def test_out_of_reach_at_the_start_fails_the_initialization(unit):
    u = unit("TrajectorySource", path="sampled", time_offset=2.5)
    with pytest.raises(FMICallException) as exc:
        u.exit()
    # pythonfmu 0.7 says fmi2Fatal; the native shim reports the FMI status, fmi2Error
    assert exc.value.status == fmi2Error
    assert any("out of reach" in m and "t = 2.5 s" in m for m in u.messages(3))
    _assert_instance_unusable(u)


@pytest.mark.integration
def test_parameter_out_of_range_is_refused_when_set(unit):
    u = unit("PMArmPlant")
    with pytest.raises(FMICallException) as exc:
        u.set(m1=-1.0)
    assert exc.value.status == fmi2Error
    assert any("parameter m1 must lie in [0, inf] kg, got -1.0" in m for m in u.messages(3))
    u.exit()  # nothing was set: the unit initializes with its m1
    assert u.get("m1") == 10.0


def _assert_instance_unusable(u) -> None:
    """After a failed initialization the instance is in the error state: its values are
    undefined and it does not step (fmi2Error); fmi2Terminate / fmi2FreeInstance are safe
    (the fixture calls them)."""
    with pytest.raises(FMICallException) as exc:
        u.fmu.getReal([0])
    assert exc.value.status == fmi2Error
    with pytest.raises(FMICallException) as exc:
        u.fmu.doStep(0.0, H)
    assert exc.value.status == fmi2Error


@pytest.mark.integration
def test_non_finite_state_fails_the_step_without_nan_outputs(unit):
    u = unit("PMArmPlant", dp_s=math.nan).exit()
    with pytest.raises(FMICallException):
        u.step(0.0)
    assert any("is not finite" in m for m in u.messages(3))
    u = unit("PMArmPlant", dp_s=1e300).exit()
    before = u.reals(["theta1", "theta2", "dtheta1", "dtheta2"])
    with pytest.raises(FMICallException) as exc:
        u.step(0.0)
    assert exc.value.status == fmi2Discard
    assert any("non-finite" in m and "t = 0 s" in m for m in u.messages(3))
    assert u.reals(["theta1", "theta2", "dtheta1", "dtheta2"]) == before
    with pytest.raises(FMICallException):  # stepFailed: an input cannot be set (FMI 2.0 section 4.2.4)
        u.set(dp_s=math.nan)


@pytest.mark.integration
@pytest.mark.parametrize("clamp", [False, True])
def test_pressure_excursions_are_flagged_once_each(unit, clamp):
    u = unit("PMArmPlant", clamp_pressures=clamp).exit()
    p0ts = u.get("P0ts_used")
    schedule = [0.0] * 3 + [300.0] * 5 + [0.0] * 3 + [-350.0] * 4 + [0.0] * 2
    flags = []
    for k, dp in enumerate(schedule):
        u.set(dp_s=dp)
        flags.append(bool(u.get("pressure_in_band")))
        if dp == 300.0:
            assert u.get("P_ts") == (P_MIN_KPA if clamp else p0ts - 300.0)
        u.step(k * H)
    assert flags == [dp == 0.0 for dp in schedule]
    warnings = u.messages(1)
    assert len(warnings) == 2, warnings
    assert "t = 0.03 s" in warnings[0] and "P_ts" in warnings[0] and "t = 0.11 s" in warnings[1]
    assert ("clamped to the band" in warnings[0]) == clamp


def _record(u: Unit, t0: float, inputs: list[list[float]], names) -> list[list[float]]:
    """Set each row of ``inputs`` (the unit's inputs, in order), read ``names``, step."""
    input_names = [v.name for v in u.md.modelVariables if v.causality == "input"]
    rows = []
    for k, x in enumerate(inputs):
        u.set_reals(input_names, x[: len(input_names)])
        rows.append(u.reals(names))
        u.step(t0 + k * H)
    rows.append(u.reals(names))
    return rows


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_fmu_state_get_set_serialize_round_trip(unit, model):
    start = {"PMArmPlant": {"theta1_0": 0.2, "theta2_0": 1.3, "shoulder_set": "set1", "elbow_set": "set1"},
             "SlidingModeController": {"gain_mode": "bound"},
             "TrajectorySource": {"path": "circle"}}[model]
    u = unit(model, **start).exit()
    names = [v.name for v in u.md.modelVariables if v.type == "Real" and v.causality == "output"]
    rng = random.Random(7)
    n, m = 20, 15
    scale = 60.0 if model == "PMArmPlant" else 0.5  # kPa for the plant, rad(/s) for the controller
    xs = [[rng.uniform(-scale, scale) + (1.0 if i % 2 else 0.0) for i in range(10)] for _ in range(n + m)]
    _record(u, 0.0, xs[:n], names)
    t_n = (n - 1) * H + H
    state = u.fmu.getFMUstate()
    blob = u.fmu.serializeFMUstate(state)
    restored = u.fmu.deSerializeFMUstate(blob)
    first = _record(u, t_n, xs[n:], names)
    u.fmu.setFMUstate(state)
    again = _record(u, t_n, xs[n:], names)
    u.fmu.setFMUstate(restored)
    from_bytes = _record(u, t_n, xs[n:], names)
    assert first == again == from_bytes  # exactly
    assert len({tuple(r) for r in first}) > 1  # the unit did move
    assert bytes(blob[:5]) == b"pmst\x01"  # the shim's header: the calling-sequence state
    assert json.loads(bytes(blob[8:]))["model"] == model
    u.fmu.freeFMUstate(state)
    u.fmu.freeFMUstate(restored)


@pytest.mark.integration
@pytest.mark.parametrize(
    "case, coupling",
    [(("spline", "set1"), "gauss-seidel"), (("circle", "set2"), "gauss-seidel"), (("spline", "set1"), "jacobi")],
    ids=["spline-set1", "circle-set2", "spline-set1-jacobi"],
)
def test_closed_loop_equals_the_reference(built_fmus, case, coupling, caplog):
    """The three units under our master (harness.cosim) compute the reference's closed loop:
    the angles to 1e-12 rad, the command and the pressures to 1e-12 of their scale, and no
    unit logs a warning. In Jacobi the plant holds the command of the step before: its
    pressures at row k + 1 are the reference's at row k (computed with the command of k)."""
    import logging

    from harness.engines import RunRequest, run_request

    loop = paper_loop(*case, experiment=Experiment(coupling=coupling))
    want = simulate(loop)
    with caplog.at_level(logging.WARNING, logger="pmarm.fmu"):
        got = run_request("harness", RunRequest(loop=loop, fmu_dir=next(iter(built_fmus.values())).parent))
    assert got.error is None and len(got.time) == loop.experiment.n_steps + 1
    lag = 1 if coupling == "jacobi" else 0
    for column, name, shift in [("plant.theta1", "theta1", 0), ("plant.theta2", "theta2", 0),
                                ("controller.dp_s", "dp_s", 0), ("plant.P_ts", "P_ts", lag)]:
        scale = max(1.0, max(abs(x) for x in want[name]))
        err = max(abs(a - b) for a, b in zip(got[column][shift:], want[name]))
        assert err <= 1e-12 * scale, (column, err)
    assert not caplog.records, [r.getMessage() for r in caplog.records]


@pytest.mark.integration
def test_the_bundle_runs_in_a_clean_interpreter_and_imports_only_the_stdlib(built_fmus, tmp_path):
    for model, fmu in built_fmus.items():
        with zipfile.ZipFile(fmu) as z:
            sources = [n for n in z.namelist() if n.startswith("resources/") and n.endswith(".py")]
            # the FMU's own top-level modules and packages: all private (fmus.bundle)
            local = {Path(n).stem if n.count("/") == 1 else n.split("/")[1] for n in sources}
            assert all(name.startswith("_pmarm_") for name in local), local
            allowed = set(sys.stdlib_module_names)
            for name in sources:
                for node in ast.walk(ast.parse(z.read(name))):
                    mods = []
                    if isinstance(node, ast.Import):
                        mods = [a.name for a in node.names]
                    elif isinstance(node, ast.ImportFrom) and node.level == 0:
                        mods = [node.module]
                    for mod in mods:
                        assert mod.split(".")[0] in allowed | local, f"{model}: {name} imports {mod}"
    script = r"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
out, dirs = {}, []
for fmu in sys.argv[1:]:
    md = read_model_description(fmu)
    d = extract(fmu)
    dirs.append(str(d))
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    vrs = [v.valueReference for v in md.modelVariables if v.type == "Real" and v.causality == "output"]
    for k in range(10):
        f.doStep(k * 0.01, 0.01)
    out[md.modelName] = f.getReal(vrs)
    f.terminate()
    f.freeInstance()
files = {m: mod.__file__ for m, mod in sys.modules.items() if m.startswith("_pmarm_")}
out["bundled"] = bool(files) and all(any(p.startswith(d) for d in dirs) for p in files.values())
out["files"] = files
out["public"] = [m for m in ("pmarm_models", "fmus", "pythonfmu") if m in sys.modules]
print(json.dumps(out))
"""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-I", "-c", script, *map(str, built_fmus.values())],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["bundled"], out["files"]
    assert out["public"] == [], "the FMUs imported modules under public names"
    for model in MODELS:
        assert all(math.isfinite(v) for v in out[model])


def test_docs_fmus_md_matches_the_built_fmus(built_fmus):
    """docs/FMUS.md (linked from the README) is the built units' variable tables."""
    from fmus.build import variables_document

    doc = Path(__file__).resolve().parent.parent / "docs" / "FMUS.md"
    assert doc.read_text() == variables_document(built_fmus), "regenerate: python -m fmus.build docs/FMUS.md"
