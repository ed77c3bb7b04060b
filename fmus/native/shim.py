"""Install the native-host shim into a pythonfmu FMU (stdlib only).

pythonfmu's FMU binary needs the Python C API to be present in the host
process already, so non-Python hosts (ecos CLI, FMI Compliance Checker, plain
C programs) fail with ``undefined symbol: _Py_NoneStruct``.  ``install_shim``
compiles ``pmarm_shim.c`` and rewrites the FMU so that
``binaries/linux64/<modelIdentifier>.so`` is the shim, which finds and loads a
libpython (see pmarm_shim.c for the search order) and then forwards to
pythonfmu's original library, kept as ``binaries/linux64/pythonfmu-export.so``.
``binaries/linux64/pmarm_shim.txt`` records the libpython of the interpreter
the FMU was built with, the first one the shim tries after $PMARM_LIBPYTHON.

Usage::

    from fmus.native.shim import install_shim
    install_shim(Path("Model.fmu"))            # records sys.executable's libpython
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

__all__ = ["ShimBuildError", "install_shim", "install_guard", "has_shim", "python_config", "build_shim", "marker_text",
           "shim_entries", "recorded_libpython"]

HERE = pathlib.Path(__file__).resolve().parent
SHIM_SOURCE = HERE / "pmarm_shim.c"  # #includes pmarm_states.c
FMI2_HEADERS = HERE / "fmi2"
#: The FMI 3.0 shim (in front of pythonfmu3's library; it includes pmarm_shim.c) and its headers.
SHIM3_SOURCE = HERE / "pmarm_shim3.c"
FMI3_HEADERS = HERE / "fmi3"
#: Name under which pythonfmu's original library is kept in the FMU.
ORIGINAL_NAME = "pythonfmu-export.so"
#: Name under which pythonfmu3's original library is kept in an FMI 3.0 FMU.
ORIGINAL3_NAME = "pythonfmu3-export.so"
#: Small text file written beside the shim; its presence marks a shimmed FMU.
MARKER_NAME = "pmarm_shim.txt"
PLATFORM_DIR = "binaries/linux64"
PLATFORM3_DIR = "binaries/x86_64-linux"  # FMI 3.0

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


def build_shim(output: pathlib.Path, config: dict | None = None, *, fmi: int = 2) -> pathlib.Path:
    """Compile pmarm_shim.c (``fmi=3``: pmarm_shim3.c) into ``output``. The library is the
    same for every interpreter (it reads the recorded one from MARKER_NAME beside it at run
    time); ``config`` is accepted for compatibility and unused. The compiler runs in this
    folder on relative names, so no build-machine path ends up in the binary."""
    source, includes, original = ((SHIM_SOURCE, ["-Ifmi2"], ORIGINAL_NAME) if fmi == 2 else
                                  (SHIM3_SOURCE, ["-Ifmi2", "-Ifmi3"], ORIGINAL3_NAME))
    cmd = [
        _find_compiler(), "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-fvisibility=hidden",
        *includes, f"-DPMARM_ORIGINAL_NAME={_c_string(original)}",
        f"-DPMARM_MARKER_NAME={_c_string(MARKER_NAME)}",
        source.name, "-o", str(pathlib.Path(output).resolve()), "-Wl,-z,nodelete", "-ldl", "-pthread",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=HERE)
    if proc.returncode != 0:
        raise ShimBuildError(f"compiling the shim failed ({' '.join(cmd)}):\n{proc.stderr}")
    return output


def marker_text(config: dict, site_packages: bool = False, guid: str | None = None) -> str:
    """The content of MARKER_NAME: ``libpython=`` (the hint the shim tries after
    $PMARM_LIBPYTHON), ``version=``, with ``site_packages``, ``site_packages=`` (appended to
    PYTHONPATH when the recorded libpython is the one loaded), and with ``guid`` the
    ``guid=`` the shim's fmi2Instantiate requires of the host."""
    keys = ("libpython", "version", "site_packages") if site_packages else ("libpython", "version")
    text = "".join(f"{k}={config[k]}\n" for k in keys)
    return text + (f"guid={guid}\n" if guid is not None else "")


def shim_entries(model_id: str, original: bytes, shim_so: bytes, marker: str, python: bool = True, *,
                 fmi: int = 2) -> dict[str, bytes]:
    """The linux64 (``fmi=3``: x86_64-linux) entries of a shimmed FMU: {archive name: bytes}
    (``python``: the library wrapped is pythonfmu's)."""
    if python and b"Py_IsInitialized" not in original:
        raise ShimBuildError(f"{model_id}: the library to wrap is not pythonfmu's (no Python symbols)")
    folder, name = (PLATFORM_DIR, ORIGINAL_NAME) if fmi == 2 else (PLATFORM3_DIR, ORIGINAL3_NAME)
    return {
        f"{folder}/{model_id}.so": shim_so,
        f"{folder}/{name}": original,
        f"{folder}/{MARKER_NAME}": marker.encode(),
    }


def recorded_libpython(fmu_path: pathlib.Path) -> str | None:
    """The ``libpython=`` hint of a shimmed FMU, FMI 2.0 or 3.0 (None when the FMU has no shim)."""
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
        marker = next((f"{d}/{MARKER_NAME}" for d in (PLATFORM_DIR, PLATFORM3_DIR) if f"{d}/{MARKER_NAME}" in names),
                      None)
        if marker is None:
            return None
        text = zf.read(marker).decode()
    for line in text.splitlines():
        if line.startswith("libpython="):
            return line[len("libpython="):]
    return None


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
    """True if the FMU's linux64 binary (FMI 3.0: x86_64-linux) is the pmarm shim."""
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
    return any(f"{d}/{MARKER_NAME}" in names and f"{d}/{o}" in names
               for d, o in ((PLATFORM_DIR, ORIGINAL_NAME), (PLATFORM3_DIR, ORIGINAL3_NAME)))


def install_shim(fmu_path: pathlib.Path, python_executable: str | None = None, *,
                 site_packages: bool = True) -> None:
    """Make ``fmu_path`` loadable by non-Python hosts; ``python_executable``'s libpython
    is recorded as the first one to try (after $PMARM_LIBPYTHON).

    site_packages: also record that interpreter's site-packages, for models that import
        packages not bundled in the FMU (the pmarm build records none: its FMUs bundle
        everything they import).
    Rewrites the FMU atomically (temporary file in the same folder, then
    ``os.replace``).  Re-installing on a shimmed FMU replaces the shim and
    keeps the original pythonfmu library.
    """
    config = python_config(python_executable)
    _install(pathlib.Path(fmu_path), lambda guid: marker_text(config, site_packages, guid), python=True)


def install_guard(fmu_path: pathlib.Path, resources_file: str) -> None:
    """Put the shim, as the guard of the FMI 2.0 calling sequence only, in front of the
    linux64 library of any FMU (e.g. a container the toolbox made): no Python is loaded;
    fmi2Instantiate requires the FMU's GUID and a resources folder holding
    ``resources_file``. Atomic, as :func:`install_shim`."""
    _install(pathlib.Path(fmu_path), lambda guid: f"python=no\nresources_file={resources_file}\nguid={guid}\n",
             python=False)


def _install(fmu_path: pathlib.Path, marker, python: bool) -> None:
    with zipfile.ZipFile(fmu_path) as zf:
        model_id = _model_identifier(zf)
        binary = f"{PLATFORM_DIR}/{model_id}.so"
        original = f"{PLATFORM_DIR}/{ORIGINAL_NAME}"
        names = zf.namelist()
        source = original if original in names else binary  # on re-install `binary` is an old shim
        if source not in names:
            raise ShimBuildError(f"{fmu_path} has no {binary}: not an FMU with a linux64 binary")
        source_info = zf.getinfo(source)
        with tempfile.TemporaryDirectory(prefix="pmarm_shim_") as tmp:
            shim_so = build_shim(pathlib.Path(tmp) / "shim.so").read_bytes()
        guid = ET.fromstring(zf.read("modelDescription.xml")).get("guid")
        new = shim_entries(model_id, zf.read(source_info), shim_so, marker(guid), python=python)
        fd, tmp_fmu = tempfile.mkstemp(prefix=f".{fmu_path.name}.", suffix=".tmp", dir=fmu_path.parent)
        os.close(fd)
        try:
            with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as out:
                for item in zf.infolist():
                    if item.filename not in new:
                        out.writestr(item, zf.read(item))
                for name, data in new.items():
                    info = zipfile.ZipInfo(name, date_time=source_info.date_time)
                    info.external_attr, info.compress_type = source_info.external_attr, zipfile.ZIP_DEFLATED
                    out.writestr(info, data)
            os.chmod(tmp_fmu, os.stat(fmu_path).st_mode & 0o777)
            os.replace(tmp_fmu, fmu_path)
        except BaseException:
            os.unlink(tmp_fmu)
            raise
