"""The pmarm shim makes pythonfmu FMUs run in a plain C host (no Python in the
process, no environment set by the user) and changes nothing inside Python."""
from __future__ import annotations

import ctypes
import shutil
import stat
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import model_info, native_env, unpack
from fmus.native import shim

pytestmark = pytest.mark.integration

K, U, Y0 = 0.5, 3.0, 1.0  # values the host sets before initialization
N_STEPS, H = 10, 0.1

CS_FUNCTIONS = """fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate
fmi2FreeInstance fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode
fmi2Terminate fmi2Reset fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal
fmi2SetInteger fmi2SetBoolean fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate
fmi2SerializedFMUstateSize fmi2SerializeFMUstate fmi2DeSerializeFMUstate
fmi2GetDirectionalDerivative fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives
fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus fmi2GetIntegerStatus
fmi2GetBooleanStatus fmi2GetStringStatus""".split()


def run_host(host: Path, fmu_dir: Path, fmu: Path, args: list[str], **env: str):
    info = model_info(fmu)
    cmd = [str(host), str(fmu_dir), info["model_identifier"], info["guid"], *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=native_env(**env))


def integrator_args(fmu: Path) -> list[str]:
    vr = model_info(fmu)["vr"]
    return [str(N_STEPS), str(H), f"{vr['k']}={K}", f"{vr['u']}={U}", f"{vr['y0']}={Y0}", str(vr["y"])]


def parse_csv(text: str) -> tuple[list[str], np.ndarray]:
    lines = text.strip().splitlines()
    return lines[0].split(","), np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def test_unshimmed_fmu_fails_in_c_host(host_exe, toy_fmus, tmp_path):
    """The 'before': pythonfmu's binary alone cannot be loaded by a C program."""
    fmu = toy_fmus["Integrator"]
    proc = run_host(host_exe, unpack(fmu, tmp_path / "fmu"), fmu, integrator_args(fmu))
    assert proc.returncode != 0
    assert "undefined symbol" in proc.stderr and "Py" in proc.stderr, proc.stderr


def test_c_host_runs_shimmed_fmu(host_exe, shimmed_fmus, tmp_path):
    fmu = shimmed_fmus["Integrator"]
    proc = run_host(host_exe, unpack(fmu, tmp_path / "fmu"), fmu, integrator_args(fmu))
    assert proc.returncode == 0, proc.stderr
    header, data = parse_csv(proc.stdout)
    assert header == ["time", str(model_info(fmu)["vr"]["y"])]
    t = np.arange(N_STEPS + 1) * H
    np.testing.assert_allclose(data[:, 0], t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(data[:, 1], Y0 + K * U * t, rtol=0, atol=1e-12)


def test_c_host_imports_venv_site_packages(host_exe, shimmed_fmus, tmp_path):
    """The embedded interpreter finds packages of the build venv (numpy here)."""
    fmu = shimmed_fmus["NumpyUser"]
    proc = run_host(host_exe, unpack(fmu, tmp_path / "fmu"), fmu,
                    ["1", "0.5", str(model_info(fmu)["vr"]["r"])])
    assert proc.returncode == 0, proc.stderr
    _, data = parse_csv(proc.stdout)
    np.testing.assert_allclose(data[:, 1], np.sqrt(2.0), rtol=0, atol=1e-15)


def test_bad_libpython_override_fails_clearly(host_exe, shimmed_fmus, tmp_path):
    fmu = shimmed_fmus["Integrator"]
    proc = run_host(host_exe, unpack(fmu, tmp_path / "fmu"), fmu, integrator_args(fmu),
                    PMARM_LIBPYTHON="/nonexistent/libpython.so")
    assert proc.returncode != 0
    log = [line for line in proc.stderr.splitlines() if line.startswith("[LOG]")]
    assert len(log) == 1, proc.stderr
    assert "logStatusFatal" in log[0]
    assert "PMARM_LIBPYTHON" in log[0] and "/nonexistent/libpython.so" in log[0]
    assert "fmi2Instantiate returned NULL" in proc.stderr
    assert proc.stdout == ""


def fmpy_run(fmu: Path) -> np.ndarray:
    import fmpy

    result = fmpy.simulate_fmu(str(fmu), stop_time=N_STEPS * H, output_interval=H,
                               start_values={"k": K, "u": U, "y0": Y0}, output=["y"])
    return np.column_stack([result["time"], result["y"]])


def test_shimmed_fmu_same_results_in_fmpy(toy_fmus, shimmed_fmus):
    """Inside a Python process the shim only forwards (Python is already there)."""
    plain, shimmed = fmpy_run(toy_fmus["Integrator"]), fmpy_run(shimmed_fmus["Integrator"])
    np.testing.assert_array_equal(shimmed, plain)
    np.testing.assert_allclose(shimmed[:, 1], Y0 + K * U * shimmed[:, 0], rtol=0, atol=1e-12)


def test_install_shim_layout_and_reinstall(toy_fmus, cc, tmp_path):
    fmu = tmp_path / "Integrator.fmu"
    shutil.copy2(toy_fmus["Integrator"], fmu)
    with zipfile.ZipFile(fmu) as zf:
        original = zf.read("binaries/linux64/Integrator.so")
        before = set(zf.namelist())
    assert not shim.has_shim(fmu)

    shim.install_shim(fmu)
    shim.install_shim(fmu)  # twice: must keep pythonfmu's library, not the first shim
    assert shim.has_shim(fmu)
    with zipfile.ZipFile(fmu) as zf:
        assert zf.testzip() is None
        names = set(zf.namelist())
        assert names == before | {"binaries/linux64/pythonfmu-export.so", "binaries/linux64/pmarm_shim.txt"}
        assert zf.read("binaries/linux64/pythonfmu-export.so") == original
        assert zf.read("binaries/linux64/Integrator.so") != original
        marker = zf.read("binaries/linux64/pmarm_shim.txt").decode()
    assert f"libpython={shim.python_config()['libpython']}" in marker
    assert not list(tmp_path.glob(".*.tmp")), "temporary file left behind"


def test_shim_exports_every_cs_function(cc, shimmed_fmus, tmp_path):
    so = unpack(shimmed_fmus["Integrator"], tmp_path / "fmu") / "binaries/linux64/Integrator.so"
    lib = ctypes.CDLL(str(so))  # loading alone does not load Python or pythonfmu
    missing = [name for name in CS_FUNCTIONS if not hasattr(lib, name)]
    assert not missing
    lib.fmi2GetVersion.restype = ctypes.c_char_p
    lib.fmi2GetTypesPlatform.restype = ctypes.c_char_p
    assert lib.fmi2GetVersion() == b"2.0"
    assert lib.fmi2GetTypesPlatform() == b"default"


def test_shim_source_is_warning_free(cc, tmp_path):
    config = shim.python_config()
    proc = subprocess.run(
        [cc, "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden",
         f"-I{shim.FMI2_HEADERS}", f"-DPMARM_LIBPYTHON=\"{config['libpython']}\"",
         str(shim.SHIM_SOURCE), "-o", str(tmp_path / "shim.so"), "-ldl", "-pthread"],
        capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


def test_no_compiler_raises_shim_build_error(toy_fmus, tmp_path, monkeypatch):
    fmu = tmp_path / "Integrator.fmu"
    shutil.copy2(toy_fmus["Integrator"], fmu)
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(shim.shutil, "which", lambda name: None)
    with pytest.raises(shim.ShimBuildError, match="no C compiler"):
        shim.install_shim(fmu)
    assert not shim.has_shim(fmu)


def test_no_shared_libpython_raises_shim_build_error(tmp_path):
    """An interpreter without a shared libpython is refused with the places searched."""
    fake = tmp_path / "python"
    fake.write_text('#!/bin/sh\necho \'{"executable": "/opt/static/python", "version": "3.11.0", '
                    '"shared": false, "candidates": ["/opt/static/lib/libpython3.11.so"], '
                    '"base_prefix": "/opt/static", "site_packages": "/opt/static/sp"}\'\n')
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    with pytest.raises(shim.ShimBuildError, match="no shared libpython.*/opt/static/lib/libpython3.11.so"):
        shim.python_config(str(fake))


def test_failed_python_import_is_reported(host_exe, cc, tmp_path):
    """pythonfmu itself reports nothing when the model's import fails in a native
    host; the shim logs where the embedded interpreter looked."""
    from conftest import build_toy_fmu

    fmu = build_toy_fmu(
        "import os\n"
        "from pythonfmu import Fmi2Causality, Fmi2Slave, Real\n\n\n"
        "class Broken(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        if os.environ.get('PMARM_TEST_BREAK'):  # not at build time\n"
        "            import pmarm_no_such_module  # noqa: F401\n"
        "        self.r = 1.0\n"
        "        self.register_variable(Real('r', causality=Fmi2Causality.output))\n\n"
        "    def do_step(self, current_time, step_size):\n"
        "        return True\n",
        "broken", tmp_path / "build")
    shim.install_shim(fmu)
    fmu_dir = unpack(fmu, tmp_path / "fmu")
    assert run_host(host_exe, fmu_dir, fmu, ["1", "0.5", "0"]).returncode == 0
    proc = run_host(host_exe, fmu_dir, fmu, ["1", "0.5", "0"], PMARM_TEST_BREAK="1")
    assert proc.returncode != 0
    assert "could not instantiate" in proc.stderr and "PYTHONPATH=" in proc.stderr, proc.stderr
