"""The built FMUs a run uses: a folder the user gives, or the build cache.

The cache (``$PMARM_CACHE``, else ``$XDG_CACHE_HOME/pmarm``, else ``~/.cache/pmarm``)
holds one folder per build key (:func:`fmus.build.build_key`): a digest of the sources
that go into the units, an embedded path CSV and the interpreter (version, executable and
libpython real paths), so a cache never serves stale units nor units bound to another
Python; units whose recorded libpython is gone are rebuilt. Folders appear atomically:
a build goes to a temporary folder that is renamed into place. The key is remembered in
``keys/`` against the inputs' file status (:func:`fmus.cache_key.build_key`), so a run
hashes nothing while no source changed. Each key folder holds ``.unpacked/``, where the
harness keeps the units unpacked once (:data:`harness.unpack_cache.KEEP_UNPACKED`), so their
bundled Python modules are compiled to bytecode once, not at every run.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from .archives import check_archive
from .errors import FmuError
from .paper import FMU_FILES
from .unpack_cache import KEEP_UNPACKED

__all__ = ["fmu_cache_dir", "ensure_fmus"]


def fmu_cache_dir() -> Path:
    base = os.environ.get("PMARM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "pmarm"
    )
    return Path(base)


def ensure_fmus(fmu_dir: Path | None = None, path_csv: Path | None = None, native_shim: bool = True,
                fmi: int = 2) -> dict[str, Path]:
    """instance → FMU path; builds the FMUs into the cache when missing.

    fmu_dir: use the FMUs of this folder (FmuError when one is missing).
    path_csv: the TrajectorySource carries those samples in its resources.
    fmi: the FMI 2.0 editions (2) or the FMI 3.0 ones (3, in the cache under their own key).
    """
    from fmus.cache_key import build_key, fmu_binding_ok  # light: fmus.build only when building

    if fmu_dir is not None:
        paths = {inst: Path(fmu_dir) / f for inst, f in FMU_FILES.items()}
        missing = [str(p) for p in paths.values() if not p.is_file()]
        if missing:
            raise FmuError(f"FMU(s) not found: {', '.join(missing)} (run 'pmarm build --out {fmu_dir}')")
        for p in paths.values():
            check_archive(p, "modelDescription.xml", error=FmuError)
        return paths
    cache = fmu_cache_dir()
    key = build_key(path_csv, native_shim, memo_dir=cache / "keys", fmi=fmi)  # the sources and the interpreter
    out = cache / (f"fmus-{key}" if fmi == 2 else f"fmus{fmi}-{key}")
    paths = {inst: out / f for inst, f in FMU_FILES.items()}
    if not all(p.is_file() and fmu_binding_ok(p) for p in paths.values()):
        from fmus.build import build_fmus

        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=out.parent))
        try:
            build_fmus(tmp, native_shim=native_shim, path_csv=path_csv, fmi=fmi)
            if out.exists():  # incomplete, or bound to a libpython that is gone: never reused
                shutil.rmtree(out, ignore_errors=True)
            try:
                os.replace(tmp, out)  # atomic
            except OSError:
                if not all(p.is_file() for p in paths.values()):
                    raise
                # a concurrent build of the same key won
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    (out / KEEP_UNPACKED).mkdir(exist_ok=True)  # the units' unpacked copies persist (harness.unpack_cache)
    return paths
