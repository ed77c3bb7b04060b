"""Install the native-host shim into a pythonfmu FMU (stdlib only).

pythonfmu's FMU binary needs the Python C API to be present in the host
process already, so non-Python hosts (ecos CLI, FMI Compliance Checker, plain
C programs) fail with ``undefined symbol: _Py_NoneStruct``.  ``install_shim``
compiles ``pmarm_shim.c`` for one Python interpreter and rewrites the FMU so
that ``binaries/linux64/<modelIdentifier>.so`` is the shim, which loads that
interpreter's libpython and then forwards to pythonfmu's original library,
kept in the FMU as ``binaries/linux64/pythonfmu-export.so``.

Usage::

    from fmus.native.shim import install_shim
    install_shim(Path("Model.fmu"))            # for sys.executable
    install_shim(Path("Model.fmu"), "/usr/bin/python3")
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile

__all__ = ["ShimBuildError", "install_shim", "has_shim", "python_config", "build_shim"]

HERE = pathlib.Path(__file__).resolve().parent
SHIM_SOURCE = HERE / "pmarm_shim.c"
FMI2_HEADERS = HERE / "fmi2"
#: Name under which pythonfmu's original library is kept in the FMU.
ORIGINAL_NAME = "pythonfmu-export.so"
#: Small text file written beside the shim; its presence marks a shimmed FMU.
MARKER_NAME = "pmarm_shim.txt"
PLATFORM_DIR = "binaries/linux64"

# Run inside the target interpreter: where its libpython, home and
# site-packages are.
_PROBE = r"""
import json, os, sys, sysconfig
cv = sysconfig.get_config_var
names = [n for n in (cv("INSTSONAME"), cv("LDLIBRARY")) if n and ".so" in n]
ver = (cv("VERSION") or "%d.%d" % sys.version_info[:2]) + (cv("ABIFLAGS") or "")
names += ["libpython%s.so.1.0" % ver, "libpython%s.so" % ver]
dirs = [cv("LIBDIR"), cv("LIBPL"), os.path.join(sys.base_prefix, "lib")]
if cv("LIBDIR") and cv("MULTIARCH"):
    dirs.append(os.path.join(cv("LIBDIR"), cv("MULTIARCH")))
    dirs.append(os.path.join("/usr/lib", cv("MULTIARCH")))
candidates = []
for d in dirs:
    for n in names:
        if d and os.path.join(d, n) not in candidates:
            candidates.append(os.path.join(d, n))
print(json.dumps({
    "executable": sys.executable,
    "version": sys.version.split()[0],
    "shared": bool(cv("Py_ENABLE_SHARED")),
    "candidates": candidates,
    "base_prefix": sys.base_prefix,
    "site_packages": os.pathsep.join(dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))),
}))
"""


class ShimBuildError(RuntimeError):
    """The shim cannot be built (no C compiler, no shared libpython, bad FMU)."""


def python_config(python_executable: str | None = None) -> dict:
    """Return libpython path, base prefix and site-packages of an interpreter.

    Keys: ``executable``, ``version``, ``libpython``, ``pythonhome`` (its
    ``sys.base_prefix``), ``site_packages`` (purelib[:platlib], the venv's
    when it is a venv).  Raises :class:`ShimBuildError` when the interpreter
    has no shared libpython (e.g. a static build without Debian's
    ``libpython3.X`` package installed).
    """
    exe = python_executable or sys.executable
    try:
        out = subprocess.run([exe, "-I", "-c", _PROBE], check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        raise ShimBuildError(f"cannot query the Python interpreter {exe!r}: {exc}") from exc
    info = json.loads(out.stdout)
    libpython = next((c for c in info["candidates"] if os.path.isfile(c)), None)
    if libpython is None:
        raise ShimBuildError(
            f"no shared libpython found for {info['executable']} (Python {info['version']}, "
            f"Py_ENABLE_SHARED={int(info['shared'])}); looked for: {', '.join(info['candidates'])}. "
            "Use a Python built with --enable-shared or install the distribution's "
            "libpython3.X package (Debian: apt-get install libpython3.11)."
        )
    return {
        "executable": info["executable"],
        "version": info["version"],
        "libpython": os.path.realpath(libpython),
        "pythonhome": info["base_prefix"],
        "site_packages": info["site_packages"],
    }


def _find_compiler() -> str:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    raise ShimBuildError("no C compiler found (tried $CC, cc, gcc, clang); install one, e.g. apt-get install gcc")


def _c_string(value: str) -> str:
    """Quote a value as a C string literal for a -D option."""
    return json.dumps(value, ensure_ascii=False)  # JSON escapes (\\, \") are valid in C


def build_shim(output: pathlib.Path, config: dict) -> pathlib.Path:
    """Compile pmarm_shim.c for ``config`` (from :func:`python_config`) into ``output``."""
    cmd = [
        _find_compiler(), "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-fvisibility=hidden",
        f"-I{FMI2_HEADERS}",
        f"-DPMARM_LIBPYTHON={_c_string(config['libpython'])}",
        f"-DPMARM_PYTHONHOME={_c_string(config['pythonhome'])}",
        f"-DPMARM_SITE_PACKAGES={_c_string(config['site_packages'])}",
        f"-DPMARM_ORIGINAL_NAME={_c_string(ORIGINAL_NAME)}",
        str(SHIM_SOURCE), "-o", str(output), "-Wl,-z,nodelete", "-ldl", "-pthread",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ShimBuildError(f"compiling the shim failed ({' '.join(cmd)}):\n{proc.stderr}")
    return output


def _model_identifier(zf: zipfile.ZipFile) -> str:
    try:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    except KeyError as exc:
        raise ShimBuildError("the FMU has no modelDescription.xml") from exc
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise ShimBuildError("modelDescription.xml has no CoSimulation modelIdentifier")
    return cs.get("modelIdentifier")


def has_shim(fmu_path: pathlib.Path) -> bool:
    """True if the FMU's linux64 binary is the pmarm shim."""
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
    return f"{PLATFORM_DIR}/{MARKER_NAME}" in names and f"{PLATFORM_DIR}/{ORIGINAL_NAME}" in names


def install_shim(fmu_path: pathlib.Path, python_executable: str | None = None) -> None:
    """Make ``fmu_path`` loadable by non-Python hosts, for ``python_executable``.

    Rewrites the FMU atomically (temporary file in the same folder, then
    ``os.replace``).  Re-installing on a shimmed FMU replaces the shim and
    keeps the original pythonfmu library.
    """
    fmu_path = pathlib.Path(fmu_path)
    config = python_config(python_executable)
    with zipfile.ZipFile(fmu_path) as zf:
        model_id = _model_identifier(zf)
        binary = f"{PLATFORM_DIR}/{model_id}.so"
        original = f"{PLATFORM_DIR}/{ORIGINAL_NAME}"
        marker = f"{PLATFORM_DIR}/{MARKER_NAME}"
        names = zf.namelist()
        source = original if original in names else binary  # on re-install `binary` is an old shim
        if source not in names:
            raise ShimBuildError(f"{fmu_path} has no {binary}: not an FMU with a linux64 binary")
        source_info = zf.getinfo(source)
        original_bytes = zf.read(source_info)
        if b"Py_IsInitialized" not in original_bytes:
            raise ShimBuildError(f"{fmu_path}: {source} is not pythonfmu's library (no Python symbols)")
        kept = zipfile.ZipInfo(original, date_time=source_info.date_time)
        kept.external_attr, kept.compress_type = source_info.external_attr, zipfile.ZIP_DEFLATED

        with tempfile.TemporaryDirectory(prefix="pmarm_shim_") as tmp:
            shim_so = build_shim(pathlib.Path(tmp) / "shim.so", config)
            fd, tmp_fmu = tempfile.mkstemp(prefix=f".{fmu_path.name}.", suffix=".tmp", dir=fmu_path.parent)
            os.close(fd)
            try:
                with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as out:
                    for item in zf.infolist():
                        if item.filename not in (binary, marker, original):
                            out.writestr(item, zf.read(item))
                    out.writestr(kept, original_bytes)
                    out.write(shim_so, binary)
                    out.writestr(marker, "".join(f"{k}={v}\n" for k, v in config.items()))
                os.chmod(tmp_fmu, os.stat(fmu_path).st_mode & 0o777)
                os.replace(tmp_fmu, fmu_path)
            except BaseException:
                os.unlink(tmp_fmu)
                raise
