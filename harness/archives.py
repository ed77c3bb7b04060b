"""Checks of the zip archives a user hands us (FMUs, SSPs), before anything is extracted.

:func:`check_archive` refuses, naming the file and the entry: a file that is not a zip,
entries with absolute paths or ``..``, symbolic links, a missing required entry, and
archives whose uncompressed size exceeds a limit (zip bombs; default 1 GiB), all from the
central directory, before a byte is unpacked. :func:`safe_extract` extracts only such an
archive. Messages never echo an entry's content.
"""
from __future__ import annotations

import stat
import zipfile
from pathlib import Path, PurePosixPath

from .errors import UserError

__all__ = ["MAX_UNPACKED_BYTES", "archive_problems", "check_archive", "safe_extract"]

MAX_UNPACKED_BYTES = 1 << 30  # 1 GiB


def archive_problems(path: Path, required: str | None = None, limit: int = MAX_UNPACKED_BYTES) -> list[str]:
    """Everything wrong with the archive at ``path`` (empty: safe to extract)."""
    path = Path(path)
    if not path.is_file():
        return [f"{path}: not a file"]
    try:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        return [f"{path}: not a zip archive ({type(exc).__name__})"]
    problems = []
    names = set()
    for info in infos:
        name = info.filename
        names.add(name.rstrip("/"))
        parts = PurePosixPath(name.replace("\\", "/")).parts
        if name.startswith(("/", "\\")) or (parts and ":" in parts[0]):
            problems.append(f"{path}: entry {name!r} has an absolute path")
        elif ".." in parts:
            problems.append(f"{path}: entry {name!r} leads out of the archive (..)")
        if stat.S_ISLNK(info.external_attr >> 16):
            problems.append(f"{path}: entry {name!r} is a symbolic link")
    total = sum(i.file_size for i in infos)
    if total > limit:
        problems.append(f"{path}: unpacks to {total} bytes, more than the limit of {limit} bytes")
    if required is not None and required not in names:
        problems.append(f"{path}: no {required} in the archive")
    return problems


def check_archive(path: Path, required: str | None = None, limit: int = MAX_UNPACKED_BYTES,
                  error: type[UserError] = UserError) -> None:
    """``error`` naming the first problem of :func:`archive_problems`, if any."""
    problems = archive_problems(path, required, limit)
    if problems:
        raise error(problems[0])


def safe_extract(path: Path, dest: Path, required: str | None = None, error: type[UserError] = UserError) -> None:
    """Extract the archive at ``path`` into ``dest`` after :func:`check_archive`."""
    check_archive(path, required, error=error)
    with zipfile.ZipFile(path) as z:
        z.extractall(Path(dest))
