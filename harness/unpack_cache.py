"""The unpacked copies of FMU archives, and the schema verdicts on their descriptions.

An FMI binding (:mod:`harness.cosim.fmi`, or one for another FMI version) asks
:func:`unpacked` for the folder to load a unit from, and :func:`schema_checked` for its
checked model description; this module decides where the copies live and how long.

* One unpacked folder per FMU content and process, removed at exit. A folder is never
  unpacked twice: the units' libraries (and pythonfmu's) do not unload, so a new folder
  per run would map new copies of them and grow the process by ~1 MB a run; and
  extracting into a folder whose library is loaded can crash the process.
* An FMU whose folder holds a folder named :data:`KEEP_UNPACKED` (the build cache's,
  :func:`harness.fmu_cache.ensure_fmus`) is unpacked once into it and the copy kept across
  processes: the Python modules a unit bundles are then compiled to bytecode once
  (``__pycache__`` beside them), not at every run. The copy appears whole (unpacked beside
  it, then renamed) and is never written again. The schema verdict on its description is
  remembered beside it, once per content and checker.
"""
from __future__ import annotations

import atexit
import hashlib
import io
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, TypeVar

__all__ = ["KEEP_UNPACKED", "unpacked", "remove_unpacked", "schema_checked", "content_key"]

KEEP_UNPACKED = ".unpacked"

T = TypeVar("T")
_UNPACKED: dict[str, Path] = {}  # content key -> the folder this process unpacked it into
_KEPT: set[Path] = set()  # folders under a KEEP_UNPACKED folder: never removed
_LAST_READ: dict = {}


def _content(fmu: Path) -> tuple[bytes, str]:
    """(bytes, sha256 hex) of ``fmu``, read once per file status and process."""
    st = os.stat(fmu)
    status = (os.path.abspath(fmu), st.st_size, st.st_mtime_ns, st.st_ino)
    if _LAST_READ.get("status") != status:
        data = Path(fmu).read_bytes()
        _LAST_READ.update(status=status, data=data, key=hashlib.sha256(data).hexdigest())
    return _LAST_READ["data"], _LAST_READ["key"]


def content_key(fmu: Path) -> str:
    """The sha256 hex digest of ``fmu``'s bytes (read once per file status and process)."""
    return _content(fmu)[1]


def unpacked(fmu: Path) -> Path:
    """The folder this process unpacked ``fmu`` into (unpacked now if it has none)."""
    data, key = _content(fmu)
    folder = _UNPACKED.get(key)
    if folder is None or not folder.is_dir():
        keep = Path(fmu).parent / KEEP_UNPACKED
        folder = _kept(keep, key, data) if keep.is_dir() else None
        if folder is None:
            folder = Path(tempfile.mkdtemp(prefix="pmarm-fmu-"))
            _extract(data, folder)
        _UNPACKED[key] = folder
    return folder


def _extract(data: bytes, folder: Path) -> None:
    from fmpy import extract

    try:
        extract(io.BytesIO(data), str(folder))  # the bytes read once: hashed and unpacked
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)  # nothing left behind on a failed unpack
        raise


def _kept(keep: Path, key: str, data: bytes) -> Path | None:
    """``keep/<key>``, unpacked now if missing; None when ``keep`` cannot be written."""
    folder = keep / key[:32]
    if (folder / "modelDescription.xml").is_file():
        _KEPT.add(folder)
        return folder
    try:
        tmp = Path(tempfile.mkdtemp(prefix=".unpack-", dir=keep))
    except OSError:
        return None
    _extract(data, tmp)
    try:
        os.rename(tmp, folder)  # atomic; fails when another process was first
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / "modelDescription.xml").is_file():
            return None
    _KEPT.add(folder)
    return folder


@atexit.register
def remove_unpacked() -> None:
    """Remove the folders this process unpacked units into (at exit; a test session calls it
    before it checks the temp dir). Units kept unpacked stay."""
    for key, folder in list(_UNPACKED.items()):
        if folder not in _KEPT:
            shutil.rmtree(folder, ignore_errors=True)
            del _UNPACKED[key]


def schema_checked(fmu: Path, read: Callable[[bool], T], checker: str) -> T:
    """``read(validate)``'s model description of ``fmu``: validated against the schema
    (``read(True)``), except for a unit kept unpacked (:data:`KEEP_UNPACKED`) whose content
    ``checker`` (e.g. "fmpy 0.3.22") found valid before: its verdict is remembered beside
    the copy, and ``read(False)`` skips the check (in a fresh process it costs ~25 ms:
    loading the schema)."""
    keep = Path(fmu).parent / KEEP_UNPACKED
    if not keep.is_dir():
        return read(True)
    marker = keep / f"{content_key(fmu)[:32]}.valid"
    stamp = f"valid for {checker}\n"
    try:
        if marker.read_text() == stamp:
            return read(False)
    except OSError:
        pass
    md = read(True)
    try:
        tmp = marker.with_name(f".{marker.name}.{os.getpid()}")
        tmp.write_text(stamp)
        os.replace(tmp, marker)
    except OSError:
        pass  # not writable: checked again next time
    return md
