"""A non-Python host runs the plant FMU on a machine without the build's Python, with
any CPython 3.9–3.13 it finds, and gets fmpy's θ step for step.

The build's interpreter is made invisible: host.c runs in a private mount namespace
(``unshare -m``, needs root or user namespaces) where an empty folder is bound over the
recorded prefix and the venv, with ``env -i PATH=/usr/bin:/bin`` (no Python variable).
Then the shim must find a Python by itself (the python3 on PATH, or a standard soname),
or take the one ``PMARM_LIBPYTHON`` names. Which library it loaded is read from the
dynamic loader's own trace (``LD_DEBUG=files``), not from the shim. The ``ecos`` binary
runs the paper's SSP the same way.
"""
from __future__ import annotations

import glob
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import unpack

pytestmark = pytest.mark.integration

N_STEPS, H = 100, 0.01
# pushed off the equilibrium, so that θ moves (values host.c sets before initialization)
SETS = {"m1": 12.0, "theta1_0": -0.7, "dtheta2_0": 0.2, "dp_s": 20.0, "dp_e": -15.0}
GETS = ["theta1", "theta2", "dtheta1", "dtheta2"]
SYSTEM_PREFIXES = {"/", "/usr", "/usr/local"}


def _shared_libpythons() -> dict[str, str]:
    """{"3.X.Y (where)": real path} of the CPython 3.9–3.13 shared libraries on this machine."""
    found = {}
    patterns = [os.path.expanduser("~/.pyenv/versions/*/lib/libpython3.*.so.1.0"),
                "/usr/lib/x86_64-linux-gnu/libpython3.*.so.1.0", "/usr/lib64/libpython3.*.so.1.0",
                "/usr/local/lib/libpython3.*.so.1.0", "/opt/*/lib/libpython3.*.so.1.0"]
    for pattern in patterns:
        for lib in sorted(glob.glob(pattern)):
            m = re.search(r"libpython3\.(\d+)\.so", lib)
            if m and 9 <= int(m.group(1)) <= 13:
                real = os.path.realpath(lib)
                version = re.search(r"/versions/([\d.]+)/", real)
                found[f"3.{m.group(1)} {version.group(1) if version else os.path.dirname(real)}"] = real
    return found


LIBPYTHONS = _shared_libpythons()


def _prefix_of(lib: str) -> str:
    d = Path(lib).parent
    return str(d.parent if d.name in ("lib", "lib64") else d.parent.parent)


@pytest.fixture(scope="module")
def plant(built_fmus, tmp_path_factory):
    """(unpacked plant FMU, model description) of the session's build."""
    import fmpy

    fmu = built_fmus["PMArmPlant"]
    return unpack(fmu, tmp_path_factory.mktemp("plant") / "fmu"), fmpy.read_model_description(str(fmu)), fmu


def _hideable(fmu: Path) -> tuple[list[str], str]:
    """(the folders to bind an empty one over: the recorded prefix and the venv, or [];
    why they cannot be hidden, or "")."""
    from fmus.native.shim import recorded_libpython

    recorded = os.path.realpath(recorded_libpython(fmu))
    folders = sorted({_prefix_of(recorded), os.path.realpath(sys.prefix)})
    if set(folders) & SYSTEM_PREFIXES:
        return [], f"the build's Python lives in a system prefix ({folders}): it cannot be hidden"
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return [], f"unshare -m refused here: {probe.stderr.strip()}"
    assert any(recorded.startswith(f + "/") for f in folders), (recorded, folders)
    return folders, ""


@pytest.fixture(scope="module")
def hideable(plant) -> tuple[list[str], str]:
    return _hideable(plant[2])


@pytest.fixture(scope="module")
def hidden(hideable) -> list[str]:
    """The folders bound over by an empty one (skips the test when that cannot be done)."""
    folders, why = hideable
    if not folders:
        pytest.skip(why)
    return folders


@pytest.fixture(scope="module")
def reference(plant) -> np.ndarray:
    """The rows (t, θ1, θ2, θ̇1, θ̇2) fmpy gives, in this process's interpreter."""
    import shutil

    from fmpy.fmi2 import FMU2Slave

    fmu_dir, md, _ = plant
    vr = {v.name: v.valueReference for v in md.modelVariables}
    copy = Path(str(fmu_dir) + "-fmpy")
    shutil.copytree(fmu_dir, copy, dirs_exist_ok=True)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(copy), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="instance")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vr[n] for n in SETS], list(SETS.values()))
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        rows = []
        for k in range(N_STEPS + 1):
            if k:
                slave.doStep((k - 1) * H, H)
            rows.append([k * H, *slave.getReal([vr[n] for n in GETS])])
        slave.terminate()
    finally:
        slave.freeInstance()
    return np.array(rows)


def host_args(host: Path, plant, n_steps: int = N_STEPS) -> list[str]:
    fmu_dir, md, _ = plant
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return [str(host), str(fmu_dir), md.coSimulation.modelIdentifier, md.guid, str(n_steps), repr(H),
            *(f"{vr[n]}={v!r}" for n, v in SETS.items()), *(str(vr[n]) for n in GETS)]


def run_isolated(args: list[str], binds: list[tuple[Path, str]], env: dict[str, str]):
    """``args`` in a mount namespace where each (source, target) of ``binds`` is bound,
    with only PATH=/usr/bin:/bin (and ``env``) set; returns (process, the libpython the
    dynamic loader opened, or None)."""
    mounts = "".join(f"mount --bind {shlex.quote(str(src))} {shlex.quote(dst)} && " for src, dst in binds)
    variables = {"PATH": "/usr/bin:/bin", **env, "LD_DEBUG": "files"}
    script = (f"{mounts}exec /usr/bin/env -i {' '.join(shlex.quote(f'{k}={v}') for k, v in variables.items())} "
              f"{' '.join(map(shlex.quote, args))}")
    launcher = ["unshare", "-m", "sh", "-c"] if binds else ["sh", "-c"]
    proc = subprocess.run([*launcher, script], capture_output=True, text=True, timeout=180)
    opened = re.findall(r"opening file=(\S*libpython3[^\s\[]*)", proc.stderr)
    return proc, (os.path.realpath(opened[0]) if opened else None)


def run_hidden(host: Path, plant, hide: list[str], env: dict[str, str], empty: Path):
    """host.c over the plant with the folders ``hide`` empty."""
    return run_isolated(host_args(host, plant), [(empty, d) for d in hide], env)


def parse_rows(stdout: str) -> np.ndarray:
    lines = stdout.strip().splitlines()
    return np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def _system_python_lib() -> str | None:
    """The shared libpython of /usr/bin/python3 (what the shim should find on PATH)."""
    try:
        out = subprocess.run(["/usr/bin/python3", "-I", "-c", "import sysconfig as s; v = s.get_config_var; "
                              "print(v('LIBDIR') + '/' + (v('INSTSONAME') or ''))"],
                             capture_output=True, text=True, timeout=60).stdout.strip()
    except OSError:
        return None
    return os.path.realpath(out) if out and os.path.isfile(out) else None


@pytest.fixture(scope="module")
def empty(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("empty")


def _check(proc, loaded, reference, want_lib=None):
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert loaded is not None, "the loader opened no libpython"
    if want_lib is not None:
        assert loaded == want_lib
    got = parse_rows(proc.stdout)
    assert got.shape == reference.shape
    assert np.ptp(got[:, 1]) > 1e-3  # θ1 moved
    np.testing.assert_array_equal(got, reference)  # %.17g round-trips: bit for bit


def test_no_variable_finds_the_system_python(host_exe, plant, hidden, reference, empty):
    """Recorded Python invisible, nothing set: the shim takes the python3 on PATH's."""
    want = _system_python_lib()
    if want is None:
        pytest.skip("/usr/bin/python3 has no shared libpython here: nothing for the shim to find")
    proc, loaded = run_hidden(host_exe, plant, hidden, {}, empty)
    _check(proc, loaded, reference, want)
    assert not any(loaded.startswith(h + "/") for h in hidden)


def test_no_python3_on_path_finds_a_standard_soname(host_exe, plant, hidden, reference, empty):
    """No python3 on PATH either: the shim opens libpython3.13.so.1.0 … 3.9 by name."""
    ldconfig = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True).stdout
    if not re.search(r"libpython3\.(9|1[0-3])\.so\.1\.0", ldconfig):
        pytest.skip("no libpython3.9–3.13 in the dynamic loader's cache")
    proc, loaded = run_hidden(host_exe, plant, hidden, {"PATH": "/nonexistent"}, empty)
    _check(proc, loaded, reference)


def test_pmarm_libpython_only(host_exe, plant, hidden, reference, empty):
    want = _system_python_lib()
    if want is None:
        pytest.skip("/usr/bin/python3 has no shared libpython here")
    proc, loaded = run_hidden(host_exe, plant, hidden, {"PMARM_LIBPYTHON": want}, empty)
    _check(proc, loaded, reference, want)


@pytest.mark.parametrize("python", sorted(LIBPYTHONS))
def test_every_python_present(python, host_exe, plant, hideable, reference, empty):
    """Each CPython 3.9–3.13 with a shared libpython on the machine runs pythonfmu's one
    binary and the bundle: the recorded one with nothing set and nothing hidden, any
    other with PMARM_LIBPYTHON only and the recorded one hidden (where it can be)."""
    from fmus.native.shim import recorded_libpython

    lib, hidden = LIBPYTHONS[python], hideable[0]
    if lib == os.path.realpath(recorded_libpython(plant[2])):
        proc, loaded = run_hidden(host_exe, plant, [], {}, empty)
    else:
        proc, loaded = run_hidden(host_exe, plant, hidden, {"PMARM_LIBPYTHON": lib}, empty)
    _check(proc, loaded, reference, lib)


def test_nothing_found_fails_with_one_clear_message(host_exe, plant, hidden, empty, tmp_path):
    """Every libpython hidden as well (an empty file bound over each) and no python3 on
    PATH: fmi2Instantiate returns NULL after one log line that names what was tried and
    how to fix it."""
    empty_file = tmp_path / "empty.so"
    empty_file.write_bytes(b"")
    ldconfig = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True).stdout
    libs = {os.path.realpath(p) for p in re.findall(r"=> (\S*libpython3\S*)", ldconfig)}
    for pattern in ("/usr/lib/*/libpython3*.so*", "/usr/lib*/libpython3*.so*", "/usr/local/lib/libpython3*.so*"):
        libs |= {os.path.realpath(p) for p in glob.glob(pattern)}
    binds = [(empty, d) for d in hidden] + [(empty_file, f) for f in sorted(libs) if os.path.isfile(f)]
    proc, _ = run_isolated(host_args(host_exe, plant, 1), binds, {"PATH": "/nonexistent"})
    assert proc.returncode != 0
    log = [line for line in proc.stderr.splitlines() if line.startswith("[LOG]")]
    assert len(log) == 1, proc.stderr[-3000:]
    line = log[0]
    assert "logStatusFatal" in line and "no usable Python library" in line
    for tried in ("$PMARM_LIBPYTHON: not set", "recorded at build time", "python3 on PATH",
                  "libpython3.13.so.1.0", "libpython3.9.so.1.0", "Fix:", "PMARM_LIBPYTHON"):
        assert tried in line, (tried, line)
    assert "fmi2Instantiate returned NULL" in proc.stderr


def _stray_libpython(hidden, tmp_path) -> tuple[str, Path]:
    """(a libpython the hidden folders leave visible, its copy in tmp_path/lib/, away from its prefix)."""
    lib = next((p for p in LIBPYTHONS.values() if not any(p.startswith(h + "/") for h in hidden)), None)
    if lib is None:
        pytest.skip("no libpython besides the build's")
    stray = tmp_path / "lib" / Path(lib).name
    stray.parent.mkdir()
    shutil.copy2(lib, stray)
    return lib, stray


def test_a_libpython_without_its_standard_library_is_refused(host_exe, plant, hidden, empty, tmp_path):
    """A libpython copied away from its prefix: the shim does not guess a home that does
    not exist (the embedded interpreter would die with a Fatal Python error); it says so."""
    lib, stray = _stray_libpython(hidden, tmp_path)
    proc, _ = run_hidden(host_exe, plant, hidden, {"PMARM_LIBPYTHON": str(stray)}, empty)
    assert proc.returncode != 0
    assert "Fatal Python error" not in proc.stderr
    log = [line for line in proc.stderr.splitlines() if line.startswith("[LOG]")]
    assert len(log) == 1 and "no standard library" in log[0] and str(stray) in log[0], proc.stderr[-2000:]


def test_a_pythonhome_the_user_set_is_kept(host_exe, plant, hidden, reference, empty, tmp_path):
    """The same stray libpython runs once the user points PYTHONHOME at its prefix."""
    lib, stray = _stray_libpython(hidden, tmp_path)
    proc, loaded = run_hidden(host_exe, plant, hidden, {"PMARM_LIBPYTHON": str(stray),
                                                         "PYTHONHOME": _prefix_of(lib)}, empty)
    _check(proc, loaded, reference, str(stray))


def test_ecos_command_line_runs_the_paper_ssp_with_the_build_python_hidden(built_fmus, hidden, empty, tmp_path):
    """The `ecos` binary (C++) over the three units, 500 steps: with the recorded Python
    hidden and nothing set, and with the oldest other Python through PMARM_LIBPYTHON, its
    CSV is the same as with the build's Python in plain sight."""
    from conftest import ecos_cli
    from harness.paper import paper_system
    from harness.ssp import write_ssp
    from pmarm_models.reference import paper_loop

    ssp = tmp_path / "spline.ssp"
    write_ssp(paper_system(paper_loop("spline", "set1"), {
        "trajectory": built_fmus["TrajectorySource"], "controller": built_fmus["SlidingModeController"],
        "plant": built_fmus["PMArmPlant"]}), ssp)
    ecos = ecos_cli(tmp_path)
    others = sorted((lib for lib in LIBPYTHONS.values() if not any(lib.startswith(h + "/") for h in hidden)),
                    key=lambda lib: int(re.search(r"libpython3\.(\d+)", lib).group(1)))
    runs = {"seen": ([], {}), "hidden": (hidden, {})}
    if others:
        runs["oldest"] = (hidden, {"PMARM_LIBPYTHON": others[0]})
    csvs = {}
    for name, (hide, env) in runs.items():
        cwd = tmp_path / name
        (cwd / "tmp").mkdir(parents=True)
        args = [str(ecos), "simulate", "--path", str(ssp), "--stepSize", "0.01", "--stopTime", "5.005",
                "--parameterSet", "start_values", "--logLevel", "warn"]
        proc, loaded = run_isolated(["/bin/sh", "-c", f"cd {shlex.quote(str(cwd))} && exec \"$@\"", "sh", *args],
                                    [(empty, d) for d in hide], {**env, "TMPDIR": str(cwd / "tmp")})
        if env:
            assert loaded == env["PMARM_LIBPYTHON"]
        assert proc.returncode == 0, (name, proc.stdout[-2000:], proc.stderr[-2000:])
        csvs[name] = (cwd / "spline.csv").read_text()
        assert len(csvs[name].splitlines()) == 502, name  # header + t = 0 … 5 s
    assert all(text == csvs["seen"] for text in csvs.values())
