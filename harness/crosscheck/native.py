"""The native hosts of the crosscheck: the plain C host (host.c) and the ``ecos`` binary.

Both run with :func:`native_env`: no Python variables in their environment, so the
FMUs' native shim has to load Python by itself (docs/EXCHANGE.md).

* :func:`compile_host` compiles ``host.c`` (shipped next to this module) with ``cc``;
  :func:`run_c_host` runs one unpacked FMU in it: typed start values before
  initialization, recorded real inputs per step, the chosen reals printed with ``%.17g``.
* :func:`ecos_cli` copies the ``ecos`` command line of the ecospy wheel (and its
  ``proxyfmu``) with the run bit set; :func:`run_ecos_cli` runs an SSP in it and
  :func:`read_ecos_csv_columns` reads the CSV it writes.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

from ..errors import EngineError

__all__ = ["HOST_SOURCE", "native_env", "find_cc", "compile_host", "unpack", "run_c_host", "ecos_binaries",
           "ecos_cli", "missing_libraries", "run_ecos_cli", "read_ecos_csv_columns"]

HOST_SOURCE = Path(__file__).resolve().parent / "host.c"
_HIDDEN = ("LD_PRELOAD", "LD_LIBRARY_PATH", "PYTHONHOME", "PYTHONPATH", "PMARM_LIBPYTHON", "VIRTUAL_ENV",
           "PYTHONSTARTUP")


def native_env(**extra: str) -> dict:
    """The caller's environment without anything that would help Python load:
    no LD_PRELOAD, PYTHONHOME, PYTHONPATH, PMARM_LIBPYTHON, venv, and a PATH
    whose only python3 is the system's."""
    env = {k: v for k, v in os.environ.items() if k not in _HIDDEN}
    env["PATH"] = "/usr/bin:/bin"
    env.update(extra)
    return env


def find_cc() -> str | None:
    """The C compiler ($CC, cc, gcc or clang on PATH), None when there is none."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def compile_host(cc: str, dest: Path) -> Path:
    """host.c compiled warning-free into dest/host, linked only with -ldl (EngineError if not)."""
    from fmus.native.shim import FMI2_HEADERS

    exe = Path(dest) / "host"
    Path(dest).mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        [cc, "-O2", "-Wall", "-Wextra", "-Werror", f"-I{FMI2_HEADERS}", str(HOST_SOURCE), "-o", str(exe), "-ldl"],
        capture_output=True, text=True,
    )
    if proc.returncode != 0:
        raise EngineError("c-host", f"compiling {HOST_SOURCE} failed: {proc.stderr.strip()}")
    return exe


def unpack(fmu: Path, dest: Path) -> Path:
    """The FMU unzipped into ``dest`` (emptied first)."""
    shutil.rmtree(dest, ignore_errors=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    return Path(dest)


def _set_arg(vr: int, kind: str, value) -> str:
    if kind == "Real":
        return f"{vr}={float(value)!r}"
    if kind == "Integer":
        return f"i:{vr}={int(value)}"
    if kind == "Boolean":
        return f"b:{vr}={int(bool(value))}"
    return f"s:{vr}={value}"


def run_c_host(host: Path, fmu: Path, workdir: Path, n_steps: int, h: float, sets: dict, gets: list[str],
               inputs: dict | None = None, timeout: float = 600):
    """host.c on ``fmu`` (unpacked into workdir/fmu): ``sets`` (name → value, any FMI
    type) before initialization, ``inputs`` (name → values at t_0 … t_{n-1}) set before
    each step, the reals ``gets`` read after initialization and after each doStep.

    Returns the rows (time, *gets) as a NumPy array; EngineError when the host fails.
    """
    import fmpy
    import numpy as np

    md = fmpy.read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}
    args = [_set_arg(var[n].valueReference, var[n].type, v) for n, v in sets.items()]
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if inputs:
        table = workdir / "inputs.csv"
        columns = np.column_stack([np.asarray(v, dtype=float) for v in inputs.values()])
        lines = [",".join(str(var[n].valueReference) for n in inputs)]
        lines += [",".join(repr(float(x)) for x in row) for row in columns]
        table.write_text("\n".join(lines) + "\n")
        args.append(f"@{table}")
    args += [str(var[n].valueReference) for n in gets]
    cmd = [str(host), str(unpack(fmu, workdir / "fmu")), md.coSimulation.modelIdentifier, md.guid, str(n_steps),
           repr(h), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=native_env())
    if proc.returncode != 0:
        tail = " ".join(proc.stderr.strip().splitlines()[-3:])
        raise EngineError("c-host", f"{fmu.name} exited with status {proc.returncode}: {tail}")
    lines = proc.stdout.strip().splitlines()
    expected = ["time", *(str(var[n].valueReference) for n in gets)]
    if not lines or lines[0].split(",") != expected:
        raise EngineError("c-host", f"{fmu.name}: header {lines[:1]}, expected {','.join(expected)}")
    return np.array([[float(x) for x in line.split(",")] for line in lines[1:]]).reshape(-1, len(gets) + 1)


def ecos_binaries() -> Path | None:
    """The folder of the ecospy wheel's ``ecos`` and ``proxyfmu``, None without ecospy."""
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        return None
    folder = Path(list(spec.submodule_search_locations)[0]) / "binaries"
    return folder if (folder / "ecos").is_file() else None


def missing_libraries(exe: Path) -> list[str]:
    """The shared libraries ``ldd`` cannot find for ``exe``."""
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True)
    return [line.strip() for line in ldd.stdout.splitlines() if "not found" in line]


def ecos_cli(dest: Path) -> Path:
    """The `ecos` command line of the ecospy wheel (with its `proxyfmu`), copied into
    dest with the run bit set (the wheel ships them without it). EngineError when
    ecospy is missing or a system library is (libtbb12)."""
    src = ecos_binaries()
    if src is None:
        raise EngineError("ecos-cli", "the ecos command line comes with ecospy: pip install 'pmarm[engines]'")
    Path(dest).mkdir(parents=True, exist_ok=True)
    for name in ("ecos", "proxyfmu"):
        shutil.copy2(src / name, Path(dest) / name)
        os.chmod(Path(dest) / name, 0o755)
    exe = Path(dest) / "ecos"
    missing = missing_libraries(exe)
    if missing:
        raise EngineError("ecos-cli", f"ecos needs system libraries: {missing} (Debian: apt-get install -y libtbb12)")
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


def read_ecos_csv_columns(path: Path, names: list[str], precision: dict | None = None) -> dict:
    """The named columns (e.g. "time", "plant::theta1[REAL]") of an ecos CSV as floats;
    other columns (also [STR] ones, which are not numbers) are not parsed.

    precision: filled with name → how far a printed value can be from the double: half
    a unit of the last decimal for a column printed with a fixed number of decimals
    (ecos's reals, "%f"), else half a unit of the 6th significant digit of its largest
    value (ecos's time, "%g"). EngineError for a missing column.
    """
    import math

    import numpy as np

    lines = Path(path).read_text().strip().splitlines()
    header = [h.strip() for h in lines[0].split(",")]
    missing = [n for n in names if n not in header]
    if missing:
        raise EngineError("ecos-cli", f"{path}: no columns {missing}; header: {header}")
    index = [header.index(n) for n in names]
    rows = [line.split(",") for line in lines[1:]]
    out = {}
    for n, i in zip(names, index):
        cells = [r[i].strip() for r in rows]
        out[n] = np.array([float(c) for c in cells])
        if precision is not None:
            decimals = {len(c.partition(".")[2]) if "e" not in c.lower() else -1 for c in cells}
            if len(decimals) == 1 and min(decimals) >= 0:
                precision[n] = 0.5 * 10.0 ** -decimals.pop()
            else:
                top = float(np.max(np.abs(out[n]))) if len(cells) else 0.0
                precision[n] = 0.5 * 10.0 ** (math.floor(math.log10(top)) - 5) if top > 0 else 0.0
    return out
