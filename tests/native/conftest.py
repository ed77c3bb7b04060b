"""Shared helpers for the native-host tests: toy pythonfmu FMUs, a C compiler,
the C host of host.c, the ecos command line and an environment without Python hints.

The plain functions find_cc, compile_host, ecos_cli, run_ecos_cli, read_ecos_csv_columns,
unpack and native_env are also imported by tests/test_exchange.py."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
FMI2_HEADERS = REPO / "fmus" / "native" / "fmi2"

if str(REPO) not in sys.path:  # make `fmus.native.shim` importable from any cwd
    sys.path.insert(0, str(REPO))

# y' = k*u, y(0) = y0, forward Euler (exact for constant u).
INTEGRATOR = '''
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Integrator(Fmi2Slave):
    """y' = k * u, y(0) = y0."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.y0 = 1.0
        self.u = 0.0
        self.y = 1.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("y0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.y = self.y0

    def do_step(self, current_time, step_size):
        self.y = math.fsum([self.y, self.k * self.u * step_size])  # math is a C extension module
        return True
'''

# Constant output s = a.
SOURCE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Source(Fmi2Slave):
    """s = a."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 3.0
        self.s = 3.0
        self.register_variable(Real("a", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("s", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.s = self.a

    def do_step(self, current_time, step_size):
        self.s = self.a
        return True
'''

# Imports a package of the venv's site-packages (not bundled in the FMU).
NUMPY_USER = '''
import numpy

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class NumpyUser(Fmi2Slave):
    """r = sqrt(2) computed by numpy."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.r = float(numpy.sqrt(2.0))
        self.register_variable(Real("r", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def build_toy_fmu(source: str, module: str, dest: Path) -> Path:
    """Build a pythonfmu FMU from `source` (module name `module`) into `dest`."""
    dest.mkdir(parents=True, exist_ok=True)
    script = dest / f"{module}.py"
    script.write_text(textwrap.dedent(source))
    proc = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, f"pythonfmu build failed:\n{proc.stdout}\n{proc.stderr}"
    fmus = [p for p in dest.glob("*.fmu")]
    assert len(fmus) == 1, fmus
    return fmus[0]


def model_info(fmu: Path) -> dict:
    """modelIdentifier, guid and {variable name: value reference} of an FMU."""
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    return {
        "model_identifier": root.find("CoSimulation").get("modelIdentifier"),
        "guid": root.get("guid"),
        "vr": {v.get("name"): int(v.get("valueReference")) for v in root.iter("ScalarVariable")},
    }


def unpack(fmu: Path, dest: Path) -> Path:
    shutil.rmtree(dest, ignore_errors=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    return dest


def native_env(**extra: str) -> dict:
    """The caller's environment without anything that would help Python load:
    no LD_PRELOAD, PYTHONHOME, PYTHONPATH, PMARM_LIBPYTHON, venv, and a PATH
    whose only python3 is the system's (a different 3.11 than the build one)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", "LD_LIBRARY_PATH", "PYTHONHOME", "PYTHONPATH",
                        "PMARM_LIBPYTHON", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env["PATH"] = "/usr/bin:/bin"
    env.update(extra)
    return env


def find_cc() -> str:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    pytest.fail("no C compiler (cc/gcc/clang) on PATH: the native-host tests need one "
                "(Debian: apt-get install -y gcc)")


@pytest.fixture(scope="session")
def cc() -> str:
    return find_cc()


def compile_host(cc: str, dest: Path) -> Path:
    """tests/native/host.c compiled warning-free into dest/host, linked only with -ldl."""
    exe = Path(dest) / "host"
    proc = subprocess.run(
        [cc, "-O2", "-Wall", "-Wextra", "-Werror", f"-I{FMI2_HEADERS}", str(HERE / "host.c"),
         "-o", str(exe), "-ldl"],
        capture_output=True, text=True,
    )
    assert proc.returncode == 0, f"compiling host.c failed:\n{proc.stderr}"
    return exe


@pytest.fixture(scope="session")
def host_exe(cc, tmp_path_factory) -> Path:
    """tests/native/host.c compiled warning-free, linked only with -ldl."""
    return compile_host(cc, tmp_path_factory.mktemp("host"))


def ecos_cli(dest: Path) -> Path:
    """The `ecos` command line of the ecospy wheel (with its `proxyfmu`), copied into
    dest with the run bit set (the wheel ships them without it); fails the test when
    a system library is missing (libtbb12)."""
    import ecospy

    src = Path(ecospy.__file__).parent / "binaries"
    for name in ("ecos", "proxyfmu"):
        shutil.copy2(src / name, Path(dest) / name)
        os.chmod(Path(dest) / name, 0o755)
    exe = Path(dest) / "ecos"
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True)
    missing = [line.strip() for line in ldd.stdout.splitlines() if "not found" in line]
    if missing:
        pytest.fail(f"ecos needs system libraries: {missing} (Debian: apt-get install -y libtbb12)")
    return exe


def run_ecos_cli(ecos: Path, ssp: Path, cwd: Path, step: float, stop_time: float,
                 parameter_set: str | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """`ecos simulate` of ssp in cwd (the CSV goes to cwd/<stem of ssp>.csv) with
    native_env(): no LD_PRELOAD, no Python variables, TMPDIR = cwd/tmp (ecos unpacks
    the FMUs to $TMPDIR/ecos_* and leaves them there).  ecos accumulates time and
    skips a last step that would pass stopTime by rounding, so it is asked for
    stop_time + step/2."""
    cwd = Path(cwd)
    (cwd / "tmp").mkdir(parents=True, exist_ok=True)
    cmd = [str(ecos), "simulate", "--path", str(ssp), "--stepSize", repr(step),
           "--stopTime", repr(stop_time + step / 2), "--logLevel", "warn"]
    if parameter_set is not None:
        cmd += ["--parameterSet", parameter_set]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=native_env(TMPDIR=str(cwd / "tmp")))


def read_ecos_csv_columns(path: Path, names: list[str]) -> dict[str, "np.ndarray"]:
    """The named columns (e.g. "time", "plant::theta1[REAL]") of an ecos CSV as floats;
    other columns (also [STR] ones, which are not numbers) are not parsed."""
    import numpy as np

    lines = Path(path).read_text().strip().splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    missing = [n for n in names if n not in header]
    assert not missing, f"{path}: no columns {missing}; header: {header}"
    index = [header.index(n) for n in names]
    rows = [line.split(",") for line in lines[1:]]
    return {n: np.array([float(r[i]) for r in rows]) for n, i in zip(names, index)}


@pytest.fixture(scope="session")
def toy_fmus(tmp_path_factory) -> dict[str, Path]:
    """Unshimmed toy FMUs, built once per session: {'Integrator': path, ...}."""
    root = tmp_path_factory.mktemp("toy_fmus")
    return {
        "Integrator": build_toy_fmu(INTEGRATOR, "integrator", root / "integrator"),
        "Source": build_toy_fmu(SOURCE, "source", root / "source"),
        "NumpyUser": build_toy_fmu(NUMPY_USER, "numpy_user", root / "numpy_user"),
    }


@pytest.fixture(scope="session")
def shimmed_fmus(toy_fmus, cc, tmp_path_factory) -> dict[str, Path]:
    """Copies of the toy FMUs with the shim installed for sys.executable."""
    from fmus.native.shim import install_shim

    root = tmp_path_factory.mktemp("shimmed_fmus")
    out = {}
    for name, fmu in toy_fmus.items():
        out[name] = root / fmu.name
        shutil.copy2(fmu, out[name])
        install_shim(out[name])
    return out
