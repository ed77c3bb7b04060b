"""The built FMUs a run uses: a folder the user gives, or the build cache.

The cache (``$PMARM_CACHE``, else ``$XDG_CACHE_HOME/pmarm``, else ``~/.cache/pmarm``)
holds one folder per build key: a digest of the sources that go into the units (and of
an embedded path CSV), so a cache never serves stale units. Folders appear atomically:
a build goes to a temporary folder that is renamed into place.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

from .archives import check_archive
from .errors import FmuError
from .paper import FMU_FILES

__all__ = ["fmu_cache_dir", "ensure_fmus"]


def _source_digest(extra: bytes = b"") -> str:
    """Hash of the sources that go into the FMUs (so a cache never serves stale units)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(extra)
    for pkg in ("pmarm_models", "fmus"):
        for p in sorted((root / pkg).rglob("*")):
            if p.suffix in (".py", ".c") and "__pycache__" not in p.parts:
                h.update(p.relative_to(root).as_posix().encode())
                h.update(p.read_bytes())
    return h.hexdigest()[:16]


def fmu_cache_dir() -> Path:
    base = os.environ.get("PMARM_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "pmarm"
    )
    return Path(base)


def ensure_fmus(fmu_dir: Path | None = None, path_csv: Path | None = None, native_shim: bool = True) -> dict[str, Path]:
    """instance → FMU path; builds the FMUs into the cache when missing.

    fmu_dir: use the FMUs of this folder (FmuError when one is missing).
    path_csv: the TrajectorySource carries those samples in its resources.
    """
    from fmus.build import build_fmus

    if fmu_dir is not None:
        paths = {inst: Path(fmu_dir) / f for inst, f in FMU_FILES.items()}
        missing = [str(p) for p in paths.values() if not p.is_file()]
        if missing:
            raise FmuError(f"FMU(s) not found: {', '.join(missing)} (run 'pmarm build --out {fmu_dir}')")
        for p in paths.values():
            check_archive(p, "modelDescription.xml", error=FmuError)
        return paths
    extra = Path(path_csv).read_bytes() if path_csv else b""
    key = _source_digest(extra + (b"shim" if native_shim else b""))
    out = fmu_cache_dir() / f"fmus-{key}"
    paths = {inst: out / f for inst, f in FMU_FILES.items()}
    if not all(p.is_file() for p in paths.values()):
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=out.parent))
        try:
            build_fmus(tmp, native_shim=native_shim, path_csv=path_csv)
            try:
                os.replace(tmp, out)  # atomic
            except OSError:
                if not all(p.is_file() for p in paths.values()):
                    raise
                # a concurrent build of the same key won
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return paths
