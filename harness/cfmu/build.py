"""Build a C model folder into an FMU with ``cc``, once per content.

:func:`build_fmu` writes cfmu_model.h and modelDescription.xml from model.toml, compiles
``framework/cfmu.c``, ``framework/fmi2.c`` or ``fmi3.c`` and the model's ``model.c``
warning-free against the standard FMI headers (``fmus/native/fmi2``, ``fmus/native/fmi3``)
into ``binaries/<platform>/<modelIdentifier>.so`` (linux64 for FMI 2.0, x86_64-linux for
FMI 3.0), and zips it with the model's ``resources/``. The FMU goes into a folder named by
a digest of everything it is made of (model files, framework, headers, this builder, the
compiler), under ``cache`` (default: the pmarm cache, ``harness.fmu_cache.fmu_cache_dir()``
/ ``cfmus``); a second call with the same content returns it without compiling. A
folder appears whole (built beside it, then renamed).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path

from .description import model_description
from .model import CfmuError, Model, c_header, load_model

__all__ = ["FRAMEWORK", "OWN_CONTROLLER", "PLATFORMS", "build_fmu", "fmi_headers"]

FRAMEWORK = Path(__file__).resolve().parent / "framework"
# the packaged example of a user's own controller for PMArmPlant (JointPID, model.toml + model.c)
OWN_CONTROLLER = Path(__file__).resolve().parents[1] / "examples" / "own_controller"
PLATFORMS = {2: "linux64", 3: "x86_64-linux"}
_BUILDER = [Path(__file__).resolve().parent / n for n in ("model.py", "description.py", "build.py")]


def fmi_headers(version: int) -> Path:
    """The folder of the standard FMI ``version`` headers shipped with pmarm."""
    from fmus.native.shim import FMI2_HEADERS

    return FMI2_HEADERS if version == 2 else FMI2_HEADERS.parent / "fmi3"


def _files(model: Model) -> list[Path]:
    resources = model.folder / "resources"
    extra = sorted(p for p in resources.rglob("*") if p.is_file()) if resources.is_dir() else []
    return [model.folder / "model.toml", model.folder / "model.c", *extra]


def _digest(model: Model, version: int, cc: str) -> str:
    h = hashlib.sha256(f"{version}|{model.name}|{','.join(model.interfaces)}|{cc}".encode())
    framework = [FRAMEWORK / n for n in ("cfmu.h", "cfmu.c", f"fmi{version}.c")]
    for p in [*_files(model), *framework, *sorted(fmi_headers(version).glob("*.h")), *_BUILDER]:
        h.update(str(p.relative_to(model.folder) if p.is_relative_to(model.folder) else p.name).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def build_fmu(folder: Path, version: int, cache: Path | None = None, interfaces: tuple[str, ...] | None = None,
              name: str | None = None) -> Path:
    """The FMI ``version`` (2 or 3) FMU of the model in ``folder``, built now if not cached.

    interfaces: only these (("ModelExchange",) makes a model-exchange-only FMU) instead of
    model.toml's; name: the model name and modelIdentifier instead of model.toml's.
    CfmuError (one line) when the model cannot be read or compiled or there is no compiler.
    """
    from ..crosscheck.native import find_cc

    if version not in PLATFORMS:
        raise CfmuError(f"FMI version must be 2 or 3, got {version!r}")
    model = load_model(folder, interfaces)
    if name is not None:
        model = Model(name, model.description, model.folder, model.interfaces, model.variables, model.units,
                      model.default_step, model.default_stop)
    cc = find_cc()
    if cc is None:
        raise CfmuError("no C compiler to build C FMUs with (cc, gcc or clang on PATH; Debian: apt-get install -y gcc)")
    if cache is None:
        from ..fmu_cache import fmu_cache_dir

        cache = fmu_cache_dir() / "cfmus"
    key = _digest(model, version, cc)
    out = Path(cache) / f"{model.name}-fmi{version}-{key[:20]}"
    fmu = out / f"{model.name}.fmu"
    if fmu.is_file():
        return fmu
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=out.parent))
    try:
        _build(model, version, cc, "{" + str(uuid.UUID(key[:32])) + "}", tmp / fmu.name, tmp)
        try:
            os.replace(tmp, out)  # atomic
        except OSError:
            if not fmu.is_file():  # not a concurrent build of the same content
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return fmu


def _build(model: Model, version: int, cc: str, token: str, fmu: Path, work: Path) -> None:
    include = work / "include"
    include.mkdir()
    (include / "cfmu_model.h").write_text(c_header(model, version, token))
    library = work / f"{model.name}.so"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden",
           f"-I{include}", f"-I{FRAMEWORK}", f"-I{fmi_headers(version)}",
           str(FRAMEWORK / "cfmu.c"), str(FRAMEWORK / f"fmi{version}.c"), str(model.folder / "model.c"),
           "-o", str(library), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        first = next((line for line in proc.stderr.splitlines() if "error" in line), proc.stderr.strip()[:300])
        raise CfmuError(f"compiling {model.folder / 'model.c'} (FMI {version}.0) failed: {first}")
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description(model, version, token))
        z.write(library, f"binaries/{PLATFORMS[version]}/{model.name}.so")
        resources = model.folder / "resources"
        for p in _files(model)[2:]:
            z.write(p, "resources/" + p.relative_to(resources).as_posix())
