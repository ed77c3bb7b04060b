"""Shared helpers for the native-host tests: toy pythonfmu FMUs, a C compiler,
the C host of harness/crosscheck/host.c, the ecos command line and an environment
without Python hints.

The native hosts themselves are product code (harness.crosscheck.native, used by
``pmarm crosscheck``); find_cc and ecos_cli here turn their "not here" into a test
failure. tests/test_exchange.py imports these names from here."""
from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

if str(REPO) not in sys.path:  # make `fmus.native.shim` and `harness` importable from any cwd
    sys.path.insert(0, str(REPO))

from harness.crosscheck import native  # noqa: E402
from harness.crosscheck.native import (  # noqa: E402,F401 - re-exported for the tests
    compile_host,
    native_env,
    read_ecos_csv_columns,
    run_c_host,
    run_ecos_cli,
    unpack,
)
from harness.errors import EngineError  # noqa: E402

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


def find_cc() -> str:
    """The C compiler; fails the test when there is none."""
    cc = native.find_cc()
    if cc is None:
        pytest.fail("no C compiler (cc/gcc/clang) on PATH: the native-host tests need one "
                    "(Debian: apt-get install -y gcc)")
    return cc


@pytest.fixture(scope="session")
def cc() -> str:
    return find_cc()


@pytest.fixture(scope="session")
def host_exe(cc, tmp_path_factory) -> Path:
    """harness/crosscheck/host.c compiled warning-free, linked only with -ldl."""
    return compile_host(cc, tmp_path_factory.mktemp("host"))


def ecos_cli(dest: Path) -> Path:
    """The wheel's `ecos` binary copied with its run bit; fails the test when it cannot run here."""
    try:
        return native.ecos_cli(dest)
    except EngineError as exc:
        pytest.fail(str(exc))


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
