"""The closed loop as one FMU (harness.container) and the second checker (harness.validation).

Experiment line_set3 (line path, coefficients set 3): neither is the units' default, so
a container that dropped the scenario's start values would run another experiment.

Measured semantics (docs/EXCHANGE.md, "The closed loop as one FMU"):

* parallel mode (what ``pmarm build --closed-loop`` writes) = the harness's Jacobi, to
  the last bit, and ≠ its Gauss–Seidel by ~3e-3 rad;
* sequential mode = classical sequential Gauss–Seidel in the order trajectory,
  controller, plant (each unit stepped with the outputs just computed by those before
  it), reproduced here by a hand-written loop over the three FMUs, and equal to
  neither harness coupling.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from lxml import etree

from harness.cli import cli
from harness.container import FMU_NAME, build_closed_loop, description, exposed_outputs
from harness.examples import example_path
from harness.paper import INSTANCES
from harness.scenario import load_scenario
from pmarm_models import signals

pytestmark = pytest.mark.integration

EXAMPLE = "line_set3"
THETA = ["plant.theta1", "plant.theta2"]


def invoke(args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def theta_of(result) -> np.ndarray:
    return np.column_stack([np.asarray(result[n], dtype=float) for n in THETA])


_SIMULATE = """
import sys, numpy as np
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], output=sys.argv[3:], logger=lambda *a: None)
np.save(sys.argv[2], np.column_stack([np.asarray(r[n], dtype=float) for n in sys.argv[3:]]))
"""


def simulate(fmu: Path) -> np.ndarray:
    """fmpy.simulate_fmu on the container, in a fresh process: the container binary loads
    the units' libraries into its host process (in this one, next to other units, it can crash)."""
    import subprocess
    import sys

    out = Path(fmu).with_suffix(".theta.npy")
    subprocess.run([sys.executable, "-c", _SIMULATE, str(fmu), str(out), *THETA], check=True, capture_output=True,
                   timeout=600)
    return np.load(out)


@pytest.fixture(scope="module")
def loop():
    return load_scenario(example_path(EXAMPLE)).closed_loop()


@pytest.fixture(scope="module")
def cli_build(tmp_path_factory):
    out = tmp_path_factory.mktemp("closed_loop")
    r = invoke(["build", "--closed-loop", "--example", EXAMPLE, "--out", out])
    return out / FMU_NAME, r


@pytest.fixture(scope="module")
def closed_loop_fmu(cli_build) -> Path:
    fmu, r = cli_build
    assert r.exit_code == 0, r.output
    return fmu


@pytest.fixture(scope="module")
def fmpy_theta(closed_loop_fmu) -> np.ndarray:
    return simulate(closed_loop_fmu)


@pytest.fixture(scope="module")
def runs():
    """θ of the harness and of the reference, in both couplings."""
    from harness.engines import run_scenario

    out = {}
    for coupling in ("gauss-seidel", "jacobi"):
        sc = load_scenario(example_path(EXAMPLE), coupling=coupling)
        for engine in ("harness", "reference"):
            out[engine, coupling] = theta_of(run_scenario(sc, engine=engine))
    return out


def max_diff(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.max(np.abs(a - b)))


# ------------------------------------------------------------------ the build


def test_cli_builds_the_closed_loop_and_names_its_coupling(cli_build):
    fmu, r = cli_build
    assert r.exit_code == 0, r.output
    assert fmu.is_file()
    assert f"{fmu}  {fmu.stat().st_size} bytes, coupling jacobi, step 0.01 s" in r.output
    assert "note: the scenario asks for gauss-seidel" in r.output


def test_cli_refuses_a_scenario_without_closed_loop(tmp_path):
    r = CliRunner().invoke(cli, ["build", "--example", EXAMPLE, "--out", str(tmp_path)])
    assert r.exit_code == 2
    assert "need --closed-loop" in r.output
    assert not list(tmp_path.iterdir())


def test_closed_loop_interface(closed_loop_fmu, loop):
    with zipfile.ZipFile(closed_loop_fmu) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    outputs = [sv.get("name") for sv in root.iter("ScalarVariable") if sv.get("causality") == "output"]
    assert outputs == exposed_outputs()
    assert outputs[:len(signals.PLANT_OUTPUTS)] == [f"plant.{n}" for n in signals.PLANT_OUTPUTS]
    assert {"controller.dp_s", "controller.dp_e", "trajectory.theta1_ref", "plant.pressure_in_band"} <= set(outputs)
    assert not any(n.startswith("controller.sigma") for n in outputs)
    assert root.find("CoSimulation").get("modelIdentifier") == "PMArmClosedLoop"
    e, de = loop.experiment, root.find("DefaultExperiment")
    assert (float(de.get("startTime")), float(de.get("stopTime")), float(de.get("stepSize"))) == (
        e.start_time, e.stop_time, e.step)
    assert {"binaries/linux64/PMArmClosedLoop.so", "resources/container.txt",
            "documentation/PMArmClosedLoop.json"} <= set(names)


def test_start_table_carries_the_scenarios_values(loop):
    from fmus.interface import INTERFACES

    desc = description(loop)
    starts = {(f, n): v for f, n, v in desc["start"]}
    assert starts["PMArmPlant.fmu", "shoulder_set"] == "set3"
    assert starts["TrajectorySource.fmu", "path"] == "line"
    assert float(starts["PMArmPlant.fmu", "m1"]) == loop.plant.arm.m1
    # the units' own defaults are another experiment: the table is needed
    defaults = {v.name: v.start for v in INTERFACES["PMArmPlant"].variables}
    assert defaults["shoulder_set"] != "set3"
    assert {v.name: v.start for v in INTERFACES["TrajectorySource"].variables}["path"] != "line"
    n_parameters = sum(1 for i in INTERFACES.values() for v in i.variables if v.causality == "parameter")
    assert len(starts) == n_parameters


# ------------------------------------------------------------------ coupling semantics


def test_parallel_container_is_the_harness_jacobi(fmpy_theta, runs):
    assert max_diff(fmpy_theta, runs["harness", "jacobi"]) <= 1e-12
    assert max_diff(fmpy_theta, runs["reference", "jacobi"]) <= 1e-12
    # ... and not Gauss–Seidel: the comparison can tell the couplings apart
    assert max_diff(fmpy_theta, runs["harness", "gauss-seidel"]) > 1e-4
    assert max_diff(fmpy_theta, runs["reference", "gauss-seidel"]) > 1e-4


def _sequential_by_hand(loop) -> np.ndarray:
    """Classical sequential Gauss–Seidel over the three FMUs with fmpy: per step, each
    unit in the order trajectory, controller, plant gets its inputs from the latest
    outputs, steps, and publishes its outputs."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmus.start_values import start_values
    from harness.fmu_cache import ensure_fmus

    fmus, starts, units = ensure_fmus(), start_values(loop), {}
    for inst in INSTANCES:
        md = read_model_description(str(fmus[inst]))
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmus[inst])),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=inst)
        vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
        s.instantiate()
        s.setupExperiment(startTime=loop.experiment.start_time)
        for name, value in starts[inst].items():
            ref, typ = vr[name]
            getattr(s, f"set{typ}")([ref], [value])
        s.enterInitializationMode()
        s.exitInitializationMode()
        units[inst] = (s, vr)

    def get(inst, name):
        s, vr = units[inst]
        return s.getReal([vr[name][0]])[0]

    conns = [("trajectory", n, "controller") for n in signals.CONTROLLER_INPUTS if n.endswith("_ref")]
    conns += [("plant", n, "controller") for n in signals.PLANT_STATE_OUTPUTS]
    conns += [("controller", n, "plant") for n in signals.PLANT_INPUTS]
    latest = {(a, n): get(a, n) for a, n, _ in conns}
    e = loop.experiment
    rows = [(get("plant", "theta1"), get("plant", "theta2"))]
    try:
        for k in range(e.n_steps):
            for inst in INSTANCES:
                s, vr = units[inst]
                for a, n, b in conns:
                    if b == inst:
                        s.setReal([vr[n][0]], [latest[a, n]])
                s.doStep(e.start_time + k * e.step, e.step)
                latest.update({(a, n): get(a, n) for a, n, _ in conns if a == inst})
            rows.append((get("plant", "theta1"), get("plant", "theta2")))
    finally:
        for s, _ in units.values():
            s.terminate()
            s.freeInstance()
    return np.array(rows)


@pytest.mark.slow
def test_sequential_container_is_sequential_gauss_seidel(loop, runs, tmp_path):
    built = build_closed_loop(loop, tmp_path, sequential=True)
    assert built.coupling == "sequential"
    theta = simulate(built.path)
    assert max_diff(theta, _sequential_by_hand(loop)) <= 1e-12
    assert max_diff(theta, runs["harness", "gauss-seidel"]) > 1e-4
    assert max_diff(theta, runs["harness", "jacobi"]) > 1e-4


# ------------------------------------------------------------------ other hosts


FMPY_ONLY = """
import json, sys
from fmpy import simulate_fmu
r = simulate_fmu(sys.argv[1], output=["plant.theta1", "plant.theta2"], logger=lambda *a: None)
# the units' own (private-named) copies of fmus and pmarm_models load from the FMU's resources; nothing else of pmarm
ours = {m: getattr(mod, "__file__", None) for m, mod in sys.modules.items()
        if m.split(".")[0] in ("harness", "fmus", "pmarm_models", "click", "pydantic") or m.startswith("_pmarm_")}
json.dump({"theta1": r["plant.theta1"].tolist(), "theta2": r["plant.theta2"].tolist(), "ours": ours},
          open(sys.argv[2], "w"))
"""


@pytest.fixture(scope="module")
def fmpy_only_python(tmp_path_factory) -> Path:
    """A venv with only fmpy (and its dependencies): python3.11 -m venv + pip install fmpy."""
    venv = tmp_path_factory.mktemp("fmpy_only") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True, timeout=300)
    py = venv / "bin" / "python"
    pip = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "fmpy"], capture_output=True, text=True,
                         timeout=600)
    if pip.returncode != 0:
        pytest.skip(f"cannot install fmpy into a fresh venv: {pip.stderr.strip()[-300:]}")
    listed = subprocess.run([str(py), "-m", "pip", "list", "--format=json"], capture_output=True, text=True,
                            check=True)
    names = {p["name"].lower() for p in json.loads(listed.stdout)}
    assert "fmpy" in names and not names & {"pmarm", "pythonfmu", "fmu-manipulation-toolbox"}, names
    return py


@pytest.mark.timeout(1200)  # the fixture makes a venv and installs fmpy (up to 900 s)
@pytest.mark.slow
def test_runs_in_an_fmpy_only_venv(fmpy_only_python, closed_loop_fmu, fmpy_theta, tmp_path):
    script, out = tmp_path / "host.py", tmp_path / "theta.json"
    script.write_text(FMPY_ONLY)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "PMARM"))}
    proc = subprocess.run([str(fmpy_only_python), "-I", str(script), str(closed_loop_fmu), str(out)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(out.read_text())
    repo = str(Path(__file__).resolve().parents[1])
    assert not [m for m in got["ours"] if m.split(".")[0] in ("harness", "click", "pydantic")], got["ours"]
    assert got["ours"] and all(f and not f.startswith(repo) and "/resources/" in f for f in got["ours"].values()), got["ours"]
    assert max_diff(np.column_stack([got["theta1"], got["theta2"]]), fmpy_theta) == 0.0


def test_runs_in_the_c_host(closed_loop_fmu, fmpy_theta, tmp_path):
    from tests.native.conftest import compile_host, find_cc, model_info, native_env, unpack

    host = compile_host(find_cc(), tmp_path)
    info = model_info(closed_loop_fmu)
    n = len(fmpy_theta) - 1
    proc = subprocess.run(
        [str(host), str(unpack(closed_loop_fmu, tmp_path / "fmu")), info["model_identifier"], info["guid"], str(n),
         "0.01", *(str(info["vr"][v]) for v in THETA)],
        capture_output=True, text=True, timeout=300, env=native_env(),
    )
    assert proc.returncode == 0, proc.stderr
    rows = np.array([[float(x) for x in line.split(",")] for line in proc.stdout.strip().splitlines()[1:]])
    np.testing.assert_array_equal(rows[:, 0], np.arange(n + 1) * 0.01)
    assert max_diff(rows[:, 1:], fmpy_theta) == 0.0


def test_runs_in_ecos(closed_loop_fmu, fmpy_theta, loop, tmp_path):
    from harness.cosim.system import Component, ExperimentSetup, System
    from harness.engines import ecos
    from harness.ssp import write_ssp

    if ecos.available():
        pytest.skip(ecos.available())
    e = loop.experiment
    ssp = tmp_path / "closed_loop.ssp"
    write_ssp(System((Component("loop", closed_loop_fmu, {}),), (), ExperimentSetup(e.start_time, e.stop_time, e.step)),
              ssp)
    r = ecos.run_ssp(ssp, [f"loop.{v}" for v in THETA])
    assert max_diff(np.column_stack([r[f"loop.{v}"] for v in THETA]), fmpy_theta) == 0.0


# ------------------------------------------------------------------ validation


def test_closed_loop_validates_with_both_checkers(closed_loop_fmu):
    from harness.validation import validate

    results = validate(closed_loop_fmu)
    assert [r.checker for r in results] == ["fmpy", "fmu-manipulation-toolbox", "archive"]
    assert [r.status for r in results] == ["valid", "valid", "valid"], results
    assert "FMU Semantic Checks" in results[1].checks


def test_validate_command_names_both_checkers(closed_loop_fmu):
    r = invoke(["validate", closed_loop_fmu])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[0] == f"{closed_loop_fmu}: valid"
    assert lines[1] == "  fmpy: valid (validate_fmu)"
    assert lines[2].startswith("  fmu-manipulation-toolbox: valid (FMU Generic Conformity Checks")


def test_toolbox_names_a_semantic_error(closed_loop_fmu, tmp_path):
    """A continuous parameter breaks FMI 2.0 §2.2.7 (causality × variability)."""
    from harness.validation import validate

    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(closed_loop_fmu) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'causality="output"', b'causality="parameter"', 1)
            zout.writestr(item, data)
    fmpy_result, toolbox, _ = validate(bad)
    assert toolbox.status == "invalid"
    assert any("plant.theta1" in m for m in toolbox.messages), toolbox.messages
    assert fmpy_result.status == "invalid"
    # the second checker sees what fmpy does not: <Outputs> lists a variable that is no output
    assert any("<Outputs>" in m for m in toolbox.messages) and not any("Outputs" in m for m in fmpy_result.messages)
    r = invoke(["validate", bad])
    assert r.exit_code == 1
    assert "fmu-manipulation-toolbox:" in r.output and "problem(s)" in r.output


def test_missing_toolbox_is_reported_as_skipped(closed_loop_fmu, monkeypatch):
    for name in ("fmu_manipulation_toolbox.checker", "fmu_manipulation_toolbox.operations"):
        monkeypatch.setitem(sys.modules, name, None)  # import raises ImportError
    r = invoke(["validate", closed_loop_fmu])
    assert r.exit_code == 0, r.output
    assert "  fmpy: valid (validate_fmu)" in r.output.splitlines()
    assert "  fmu-manipulation-toolbox: skipped, not installed (pip install 'pmarm[container]')" in r.output


def test_not_an_fmu_is_invalid_for_both_checkers(tmp_path):
    from harness.validation import validate

    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip archive")
    results = validate(junk)
    assert [(r.checker, r.status) for r in results] == [
        ("fmpy", "invalid"), ("fmu-manipulation-toolbox", "invalid"), ("archive", "invalid")]
    assert "not a zip file" in results[0].messages[0] and "not a ZIP archive" in results[1].messages[0]


def test_build_without_the_toolbox_says_what_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "fmu_manipulation_toolbox.container", None)
    r = CliRunner().invoke(cli, ["build", "--closed-loop", "--example", EXAMPLE, "--out", str(tmp_path / "out")])
    assert r.exit_code == 2
    assert "pip install 'pmarm[container]'" in r.output
    assert not (tmp_path / "out").exists()


def test_two_builds_of_the_closed_loop_are_byte_identical_and_keep_a_content_guid(closed_loop_fmu, loop, tmp_path):
    """No date, no random GUID: the same loop gives the same bytes; the GUID is the content's
    (the calling-sequence guard's marker holds the same one), and a changed loop changes it."""
    import re

    from fmus.bundle import GUID_PLACEHOLDER, content_guid
    from fmus.native.shim import MARKER_NAME, PLATFORM_DIR

    again = build_closed_loop(loop, tmp_path / "again").path
    assert again.read_bytes() == closed_loop_fmu.read_bytes()
    with zipfile.ZipFile(again) as z:
        entries = {n: z.read(n) for n in z.namelist() if not n.endswith("/")}
    xml = entries["modelDescription.xml"].decode()
    assert "generationDateAndTime" not in xml
    guid = re.search(r'\sguid="([^"]+)"', xml).group(1)
    marker = f"{PLATFORM_DIR}/{MARKER_NAME}"
    assert f"guid={guid}\n".encode() in entries[marker]
    entries["modelDescription.xml"] = xml.replace(f'guid="{guid}"', f'guid="{GUID_PLACEHOLDER}"').encode()
    entries[marker] = entries[marker].replace(f"guid={guid}".encode(), f"guid={GUID_PLACEHOLDER}".encode())
    assert content_guid(entries) == guid
    import dataclasses

    heavier = dataclasses.replace(loop, plant=dataclasses.replace(
        loop.plant, arm=dataclasses.replace(loop.plant.arm, m1=loop.plant.arm.m1 + 1.0)))
    other = build_closed_loop(heavier, tmp_path / "other").path
    with zipfile.ZipFile(other) as z:
        assert re.search(r'\sguid="([^"]+)"', z.read("modelDescription.xml").decode()).group(1) != guid
