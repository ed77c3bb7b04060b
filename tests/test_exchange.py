"""FMU exchange on the real system: the three shimmed FMUs leave pmarm and give the same
trajectories elsewhere.

1. `pmarm export-ssp` writes a schema-valid SSP 1.0 package with the FMUs, the
   connections of ARCHITECTURE.md, the DefaultExperiment and the scenario's values;
2. `pmarm run --ssp` of it equals `pmarm run` of the scenario (harness engine);
3. libcosim and Ecos (Python bindings) reproduce the harness's Jacobi trajectories;
4. the native `ecos` command line runs the package with no Python in its environment;
5. a plain C program (harness/crosscheck/host.c, the crosscheck's c-host) runs each FMU;
6. `pmarm validate` accepts the FMUs and names what is wrong with a broken one.

The FMUs are built once per session, with the native shim (fmus/native/README.md).
"""
from __future__ import annotations

import json

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import xmlschema
from click.testing import CliRunner
from lxml import etree

import fmpy
from harness.cli import cli
from harness.crosscheck.compare import COMPARED, STATES, max_abs
from harness.crosscheck.hosts import ECOS_COLUMNS
from harness.engines import ecos as ecos_engine, libcosim as libcosim_engine
from harness.experiments import experiment_data
from harness.results import Result
from harness.scenario import Scenario, scenario_from_dict
from harness.ssp import NS_OSP, NS_SSC, NS_SSD, NS_SSV, PARAMETER_SET_NAME, read_ssp
from tests.native.conftest import (
    compile_host,
    ecos_cli,
    find_cc,
    native_env,
    read_ecos_csv_columns,
    run_c_host,
    run_ecos_cli,
    unpack,
)

pytestmark = pytest.mark.integration

SCHEMA_DIR = Path(fmpy.__file__).parent / "ssp" / "schema"
NS = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP}
MODELS = {"trajectory": "TrajectorySource", "controller": "SlidingModeController", "plant": "PMArmPlant"}

# ARCHITECTURE.md, "The signals between the units", written out (not generated) on purpose
REFERENCES = ("theta1_ref", "theta2_ref", "dtheta1_ref", "dtheta2_ref", "ddtheta1_ref", "ddtheta2_ref")
ARCHITECTURE_CONNECTIONS = {
    *(("trajectory", n, "controller", n) for n in REFERENCES),
    *(("plant", n, "controller", n) for n in STATES),
    *(("controller", n, "plant", n) for n in ("dp_s", "dp_e")),
}

# compared columns (COMPARED, harness.crosscheck.compare): the plant's state [rad, rad/s],
# the control [kPa], the reference [rad]
STOP, STEP = 5.0, 0.01  # the paper experiments' DefaultExperiment
N_ROWS = round(STOP / STEP) + 1

ENGINE_TOL = 1e-9  # libcosim / Ecos vs harness (Jacobi), every step
# The ecos CSV prints reals with "%f" (6 decimals, correctly rounded by glibc), so a
# printed value is within 0.5e-6 of the double; the engines themselves agree to ~1e-13.
CSV_TOL = 0.5e-6 + 1e-9


def agreement(what: str, diffs: dict[str, float]) -> None:
    """Print the measured agreement (shown with `pytest -s`; quoted in docs/EXCHANGE.md)."""
    print(f"\n[agreement] {what}: " + ", ".join(f"{k} {v:.3g}" for k, v in diffs.items()))


# ------------------------------------------------------------------ fixtures


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """{model name: shimmed .fmu}, built once."""
    from fmus.build import build_fmus
    from fmus.native.shim import has_shim

    paths = build_fmus(tmp_path_factory.mktemp("exchange_fmus"), native_shim=True)
    assert sorted(paths) == sorted(MODELS.values())
    assert all(has_shim(p) for p in paths.values())
    return paths


@pytest.fixture(scope="session")
def fmu_dir(fmus) -> Path:
    (folder,) = {p.parent for p in fmus.values()}
    return folder


def scenario_toml(name: str, dest: Path) -> Path:
    path = dest / f"{name}.toml"
    path.write_text(tomli_w.dumps(experiment_data(name)))
    return path


def scenario(name: str, **experiment) -> Scenario:
    data = experiment_data(name)
    data["experiment"].update(experiment)
    return scenario_from_dict(data, name, Path("."))


def invoke(args: list[str]):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="session")
def exported(fmu_dir, tmp_path_factory):
    """name -> the .ssp that `pmarm export-ssp SCENARIO --fmu-dir ...` wrote (cached)."""
    root = tmp_path_factory.mktemp("exported")
    cache: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in cache:
            out = root / f"{name}.ssp"
            r = invoke(["export-ssp", scenario_toml(name, root), "--fmu-dir", fmu_dir, "--out", out])
            assert r.exit_code == 0, r.output
            assert r.output.strip() == str(out) and out.is_file()
            cache[name] = out
        return cache[name]

    return get


@pytest.fixture(scope="session")
def jacobi(fmu_dir):
    """name -> harness Result of the experiment with coupling "jacobi" (cached)."""
    from harness.engines import run_scenario

    cache: dict[str, Result] = {}

    def get(name: str) -> Result:
        if name not in cache:
            r = run_scenario(scenario(name, coupling="jacobi"), engine="harness", fmu_dir=fmu_dir)
            assert r.error is None and len(r.time) == N_ROWS
            assert np.ptp(r["plant.theta1"]) > 0.1  # the arm moves: the comparisons mean something
            cache[name] = r
        return cache[name]

    return get


def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def ssv_values(data: bytes) -> dict[str, tuple[str, str]]:
    root = etree.fromstring(data)
    return {p.get("name"): (etree.QName(p[0]).localname, p[0].get("value"))
            for p in root.findall("ssv:Parameters/ssv:Parameter", NS)}


# ------------------------------------------------------------------ 1. export-ssp


# experiment -> (link mass of the plant [kg], coefficient set, path)
EXPORTED = {"spline_set1_20kg": (20.0, "set1", "spline"), "circle_set3": (10.0, "set3", "circle")}


@pytest.mark.parametrize("name", list(EXPORTED))
def test_export_ssp_of_paper_experiment(name, exported, fmus):
    from fmus.start_values import start_values

    ssp = exported(name)
    files = members(ssp)

    # schema-valid SSD and one .ssv per component (the SSP 1.0 schemas fmpy ships)
    ssd_schema = xmlschema.XMLSchema(str(SCHEMA_DIR / "SystemStructureDescription.xsd"))
    ssv_schema = xmlschema.XMLSchema(str(SCHEMA_DIR / "SystemStructureParameterValues.xsd"))
    ssd_schema.validate(etree.fromstring(files["SystemStructure.ssd"]))
    ssvs = sorted(n for n in files if n.endswith(".ssv"))
    assert ssvs == sorted(f"parameters/{inst}.ssv" for inst in MODELS)
    for n in ssvs:
        ssv_schema.validate(etree.fromstring(files[n]))
        assert etree.fromstring(files[n]).get("name") == PARAMETER_SET_NAME
    from fmpy.ssp.ssd import read_ssd

    assert [c.name for c in read_ssd(str(ssp), validate=True).system.elements] == list(MODELS)

    # the three shimmed FMUs, byte for byte
    assert sorted(n for n in files if n.startswith("resources/")) == sorted(
        f"resources/{m}.fmu" for m in MODELS.values())
    for model, path in fmus.items():
        assert files[f"resources/{model}.fmu"] == path.read_bytes()

    root = etree.fromstring(files["SystemStructure.ssd"])
    comps = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert {c.get("name"): c.get("source") for c in comps} == {
        inst: f"resources/{m}.fmu" for inst, m in MODELS.items()}
    for c in comps:
        (binding,) = c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        assert binding.get("source") == f"parameters/{c.get('name')}.ssv"

    connections = {(k.get("startElement"), k.get("startConnector"), k.get("endElement"), k.get("endConnector"))
                   for k in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)}
    assert connections == ARCHITECTURE_CONNECTIONS

    de = root.find("ssd:DefaultExperiment", NS)
    assert (float(de.get("startTime")), float(de.get("stopTime"))) == (0.0, STOP)
    step = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == STEP

    # the scenario's values: all of them, and a few spelled out
    loop = scenario(name).closed_loop()
    system = read_ssp(ssp, ssp.parent / f"{name}_read")
    expected = start_values(loop)
    for inst in MODELS:
        assert system.component(inst).start_values == expected[inst], inst
    mass, cset, path = EXPORTED[name]
    plant, controller, trajectory = (ssv_values(files[f"parameters/{i}.ssv"])
                                     for i in ("plant", "controller", "trajectory"))
    assert plant["m1"] == plant["m2"] == ("Real", repr(mass))
    assert plant["shoulder_set"] == plant["elbow_set"] == ("String", cset)
    assert controller["m1"] == ("Real", "10.0") and controller["shoulder_set"] == ("String", "ideal")
    assert trajectory["path"] == ("String", path)


# ------------------------------------------------------------------ 2. run --ssp


@pytest.mark.parametrize("coupling", [None, "jacobi"], ids=["default-coupling", "jacobi"])
def test_run_ssp_equals_run(coupling, exported, fmu_dir, tmp_path):
    """The coupling travels in the SSP (export-ssp --coupling, read back by run --ssp)."""
    name = "spline_set1"
    flags = ["--coupling", coupling] if coupling else []
    ssp = exported(name)
    if coupling:
        ssp = tmp_path / "coupled.ssp"
        r = invoke(["export-ssp", scenario_toml(name, tmp_path), "--fmu-dir", fmu_dir, *flags, "--out", ssp])
        assert r.exit_code == 0, r.output
    r = invoke(["run", "--ssp", ssp, "--no-plots", "--out", tmp_path / "ssp"])
    assert r.exit_code == 0, r.output
    r = invoke(["run", scenario_toml(name, tmp_path), "--fmu-dir", fmu_dir, *flags, "--no-plots",
                "--out", tmp_path / "scenario"])
    assert r.exit_code == 0, r.output

    a = Result.from_csv(tmp_path / "ssp" / "results.csv")
    b = Result.from_csv(tmp_path / "scenario" / "results.csv")
    assert a.names == b.names and set(COMPARED) <= set(a.names)
    assert a.units == b.units
    assert len(a.time) == len(b.time) == N_ROWS
    np.testing.assert_allclose(a.time, b.time, rtol=0, atol=1e-12)
    diffs = {n: max_abs(a[n], b[n]) for n in a.names}
    agreement(f"run --ssp vs run, {name}, {coupling or 'gauss-seidel'}",
              {"max over all columns": max(diffs.values())})
    bad = {n: d for n, d in diffs.items() if not d <= 1e-12}
    assert not bad, bad


def test_run_ssp_summary_describes_the_ssp(exported, fmu_dir, tmp_path):
    """The summary of `run --ssp` comes from the SSP's start values, not from defaults."""
    name = "spline_set1_20kg"
    r = invoke(["run", "--ssp", exported(name), "--no-plots", "--out", tmp_path / "ssp"])
    assert r.exit_code == 0, r.output
    r = invoke(["run", scenario_toml(name, tmp_path), "--fmu-dir", fmu_dir, "--no-plots", "--out", tmp_path / "sc"])
    assert r.exit_code == 0, r.output
    a = json.loads((tmp_path / "ssp" / "summary.json").read_text())
    b = json.loads((tmp_path / "sc" / "summary.json").read_text())
    assert a["scenario"] == {"ssp": str(exported(name))}
    for key in ("max_error_after_transient_rad", "nominal_pressures_kPa", "pressure_min_kPa", "within_bound"):
        assert a[key] == b[key], key
    assert a["within_bound"] is False  # the 20 kg plant, not the default 10 kg one


def test_engine_failure_mid_run_keeps_partial_results(fmus, tmp_path):
    """libcosim stops at the step a unit fails; the CLI keeps what was computed."""
    t = [0.5 * k for k in range(11)]
    csv = tmp_path / "p.csv"
    csv.write_text("t,x,y\n" + "".join(f"{a},{0.3 if a < 2.5 else 1.5},0.3\n" for a in t))
    out = tmp_path / "o"
    r = CliRunner().invoke(cli, ["run", "--path-csv", str(csv), "--engine", "libcosim", "--no-plots", "--out", str(out)])
    assert r.exit_code == 1, r.output
    assert "run stopped" in r.output and "Traceback" not in r.output
    res = Result.from_csv(out / "results.csv")
    assert 1.0 < res.time[-1] < 3.0
    assert json.loads((out / "summary.json").read_text())["completed"] is False


# ------------------------------------------------------------------ 3. libcosim, Ecos


ENGINE_EXPERIMENTS = ["spline_set1", "circle_set3", "line_set2"]

# harness column -> the engine's column holding the same values.  Ecos records a unit's
# variables after the inputs of the next step have been set, and the controller's dp
# is direct feedthrough: Ecos's "controller.dp_s" at t_k is re-evaluated from theta(t_k)
# (a value no unit ever receives), while the plant's input "plant.dp_s" at t_k holds
# what the harness records as the controller's output at t_k.
ENGINE_COLUMNS = {"libcosim": {n: n for n in COMPARED}, "ecos": ECOS_COLUMNS}
ENGINES = {"libcosim": libcosim_engine, "ecos": ecos_engine}


@pytest.mark.parametrize("engine", list(ENGINES))
@pytest.mark.parametrize("name", ENGINE_EXPERIMENTS)
def test_foreign_engine_reproduces_harness(engine, name, exported, jacobi):
    """Both engines are Jacobi masters; step size and stop time come from the SSP."""
    columns = ENGINE_COLUMNS[engine]
    ref = jacobi(name)
    r = ENGINES[engine].run_ssp(exported(name), sorted({*columns.values(), "controller.dp_s"}))
    assert r.engine == engine and r.error is None
    assert len(r.time) == len(ref.time) == N_ROWS
    np.testing.assert_allclose(r.time, ref.time, rtol=0, atol=1e-9)
    diffs = {n: max_abs(r[c], ref[n]) for n, c in columns.items()}
    agreement(f"{engine} vs harness jacobi, {name}", {
        "time": max_abs(r.time, ref.time),
        "theta": max(diffs["plant.theta1"], diffs["plant.theta2"]),
        "dtheta": max(diffs["plant.dtheta1"], diffs["plant.dtheta2"]),
        "dp": max(diffs["controller.dp_s"], diffs["controller.dp_e"]),
        "theta_ref": max(diffs["trajectory.theta1_ref"], diffs["trajectory.theta2_ref"]),
    })
    for n, c in columns.items():
        np.testing.assert_allclose(r[c], ref[n], rtol=0, atol=ENGINE_TOL, err_msg=f"{n} vs {engine}'s {c}")
    if engine == "ecos":  # the recording quirk above (docs/EXCHANGE.md); remove when Ecos changes
        assert r["controller.dp_s"][0] == pytest.approx(ref["controller.dp_s"][0], abs=ENGINE_TOL)
        assert max_abs(r["controller.dp_s"], ref["controller.dp_s"]) > 1e-3


# ------------------------------------------------------------------ 4. ecos CLI


@pytest.fixture(scope="session")
def ecos_exe(tmp_path_factory) -> Path:
    return ecos_cli(tmp_path_factory.mktemp("ecos_bin"))


@pytest.mark.parametrize("name", ["spline_set1", "circle_set3"])
def test_ecos_command_line_runs_exported_ssp(name, exported, jacobi, ecos_exe, tmp_path):
    ssp = exported(name)
    run_dir = tmp_path / "run"
    proc = run_ecos_cli(ecos_exe, ssp, run_dir, STEP, STOP, PARAMETER_SET_NAME)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    columns = {n: "{}::{}[REAL]".format(*c.split(".", 1)) for n, c in ENGINE_COLUMNS["ecos"].items()}
    data = read_ecos_csv_columns(run_dir / f"{ssp.stem}.csv", ["time", "plant::m1[REAL]", *columns.values()])

    mass = experiment_data(name)["arm"]["m1"]
    np.testing.assert_array_equal(data["plant::m1[REAL]"], mass)  # the parameter set was applied
    ref = jacobi(name)
    assert len(data["time"]) == N_ROWS
    np.testing.assert_allclose(data["time"], ref.time, rtol=0, atol=1e-9)
    diffs = {n: max_abs(data[c], ref[n]) for n, c in columns.items()}
    agreement(f"ecos CLI (CSV) vs harness jacobi, {name}", {
        "theta": max(diffs["plant.theta1"], diffs["plant.theta2"]),
        "dtheta": max(diffs["plant.dtheta1"], diffs["plant.dtheta2"]),
        "dp": max(diffs["controller.dp_s"], diffs["controller.dp_e"]),
    })
    for n, c in columns.items():
        np.testing.assert_allclose(data[c], ref[n], rtol=0, atol=CSV_TOL, err_msg=n)


def test_native_environment_has_no_python_hints(monkeypatch):
    """What run_ecos_cli and run_c_host give the native programs, even from a venv with hints set."""
    for name in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH", "PMARM_LIBPYTHON"):
        monkeypatch.setenv(name, "/nonexistent")
    env = native_env()
    assert not {"LD_PRELOAD", "LD_LIBRARY_PATH", "PYTHONHOME", "PYTHONPATH", "PMARM_LIBPYTHON",
                "VIRTUAL_ENV"} & set(env)
    assert env["PATH"] == "/usr/bin:/bin"


# ------------------------------------------------------------------ 5. plain C host


@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> Path:
    exe = compile_host(find_cc(), tmp_path_factory.mktemp("exchange_host"))
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True).stdout
    assert "libpython" not in ldd, ldd  # no Python in the process unless the shim loads it
    return exe


def run_fmpy(fmu: Path, n_steps: int, h: float, sets: dict[str, float], gets: list[str]) -> np.ndarray:
    """The same calls as host.c (setupExperiment(0), setReal, init, doStep(t - h, h)) in fmpy."""
    import shutil

    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="instance")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        if sets:
            slave.setReal([vr[n] for n in sets], list(sets.values()))
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        rows = []
        for k in range(n_steps + 1):
            t = k * h
            if k:
                slave.doStep(t - h, h)
            rows.append([t, *slave.getReal([vr[n] for n in gets])])
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return np.array(rows)


def test_c_host_runs_trajectory_source(c_host, fmus, tmp_path):
    """theta*(t) of the spline path at every step, as pmarm_models computes it."""
    from pmarm_models.arm import ArmParameters
    from pmarm_models.paths import joint_reference, make_path

    n, h = 50, 0.1
    gets = ["theta1_ref", "theta2_ref", "dtheta1_ref", "dtheta2_ref", "x_ref", "y_ref"]
    got = run_c_host(c_host, fmus["TrajectorySource"], tmp_path / "fmu", n, h, {}, gets)
    np.testing.assert_allclose(got[:, 0], np.arange(n + 1) * h, rtol=0, atol=1e-12)
    path, arm = make_path("spline"), ArmParameters()
    expected = []
    for k in range(n + 1):
        t = 0.0 if k == 0 else (k * h - h) + h  # the unit's time: currentCommunicationPoint + h
        p, ref = joint_reference(path, t, arm)
        expected.append([*ref.theta, *ref.dtheta, p.x, p.y])
    expected = np.array(expected)
    agreement("C host TrajectorySource vs joint_reference", {"max": max_abs(got[:, 1:], expected)})
    np.testing.assert_array_equal(got[:, 1:], expected)  # %.17g round-trips a double exactly


# (model, real values host.c sets before initialization (parameters and inputs), outputs)
PLANT_OUTPUTS = ["theta1", "theta2", "dtheta1", "dtheta2", "x", "y", "P_bs", "P_te", "tau_s", "tau_e"]
C_HOST_CASES = {
    # default parameters: at rest at the Section IV equilibrium, nominal pressures
    "plant-equilibrium": ("PMArmPlant", {}, PLANT_OUTPUTS),
    # pushed off it: other mass, initial state and pressure differentials
    "plant-pushed": ("PMArmPlant", {"m1": 12.0, "theta1_0": -0.7, "dtheta2_0": 0.2, "dp_s": 20.0, "dp_e": -15.0},
                     PLANT_OUTPUTS),
    "controller": ("SlidingModeController",
                   {"theta1_ref": -0.6, "theta2_ref": 1.4, "dtheta1_ref": 0.3, "ddtheta2_ref": -0.5,
                    "theta1": -0.65, "theta2": 1.45, "dtheta2": 0.1, "k1_fixed": 40.0},
                   ["dp_s", "dp_e", "sigma1", "sigma2", "k1", "k2"]),
}


@pytest.mark.parametrize("case", list(C_HOST_CASES))
def test_c_host_matches_fmpy_step_by_step(case, c_host, fmus, tmp_path):
    from pmarm_models.equilibrium import THETA_EQ

    model, sets, gets = C_HOST_CASES[case]
    n, h = 100, 0.01
    got = run_c_host(c_host, fmus[model], tmp_path / "fmu", n, h, sets, gets)
    want = run_fmpy(fmus[model], n, h, sets, gets)
    assert got.shape == want.shape == (n + 1, len(gets) + 1)
    assert np.all(np.isfinite(got))
    agreement(f"C host {case} vs fmpy", {"max": max_abs(got, want)})
    np.testing.assert_array_equal(got, want)  # same interpreter, same code: bit for bit
    if case == "plant-equilibrium":
        np.testing.assert_allclose(got[:, 1:3], np.tile(THETA_EQ, (n + 1, 1)), rtol=0, atol=1e-9)
    elif case == "plant-pushed":
        assert np.ptp(got[:, 1]) > 1e-3  # it moved


# ------------------------------------------------------------------ 6. validate


def test_validate_built_fmus(fmus):
    r = invoke(["validate", *fmus.values()])
    assert r.exit_code == 0, r.output
    for p in fmus.values():
        assert f"{p}: valid" in r.output.splitlines()


def _truncate(xml: bytes) -> bytes:
    return xml[: xml.rindex(b">", 0, len(xml) // 2) + 1]  # cut after a tag, not inside a value


def _bad_causality(xml: bytes) -> bytes:
    assert b'causality="output"' in xml
    return xml.replace(b'causality="output"', b'causality="outlet"', 1)


@pytest.mark.parametrize("corrupt, message", [
    (_truncate, "Premature end of data"),
    (_bad_causality, "'outlet' is not an element of the set"),
], ids=["truncated-xml", "schema-violation"])
def test_validate_names_the_problem_of_a_broken_fmu(corrupt, message, fmus, tmp_path):
    good = fmus["PMArmPlant"]
    bad = tmp_path / "PMArmPlant.fmu"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, corrupt(data) if item.filename == "modelDescription.xml" else data)
    r = invoke(["validate", good, bad])
    assert r.exit_code != 0
    lines = r.output.splitlines()
    assert f"{good}: valid" in lines
    assert any(line.startswith(f"{bad}: ") and "problem" in line for line in lines), r.output
    assert message in r.output
    assert "1 of 2 FMU(s) failed validation" in r.output


def test_c_host_sees_fmi2error_for_a_bad_parameter(c_host, fmus, tmp_path):
    """No Python in the host: a parameter out of range is refused when set, with the
    standard fmi2Error (3), not a crash and not fmi2Fatal (host.c runs with logging off)."""
    fmu = fmus["PMArmPlant"]
    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cmd = [str(c_host), str(unpack(fmu, tmp_path)), md.coSimulation.modelIdentifier, md.guid, "3", "0.01",
           f"{vr['m1']}=-1.0", str(vr["theta1"])]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=native_env())
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert "setReal(c, set_vr, nset, set_val) returned status 3" in proc.stderr
