"""Output places checked before a command writes anything: a folder (``--out``) or a file
(``--out`` of export-ssp, ``--log-file``) that can really be written.

The check tries it: a probe folder made (and removed at once) in the nearest folder that
exists, so that ``/proc``, a read-only mount or a folder of another user are refused as
they are, whatever the permission bits say to root.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import UserError

__all__ = ["check_out_dir", "check_out_file"]


def _nearest(path: Path) -> Path:
    probe = Path(os.path.abspath(path))
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def _try_writing(folder: Path, flag: str, path: Path) -> None:
    if not folder.is_dir():
        raise UserError(f"{flag} {path}: {folder} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".pmarm-probe-", dir=folder))
    except OSError as exc:
        raise UserError(f"{flag} {path}: cannot write in {folder} ({exc.strerror or type(exc).__name__})") from None


def check_out_dir(out: Path, flag: str = "--out") -> None:
    """UserError unless ``out`` is a folder (or can become one) that can be written."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{flag} {out}: exists and is not a folder")
    _try_writing(_nearest(out), flag, out)


def check_out_file(path: Path, flag: str) -> None:
    """UserError unless the file ``path`` can be written (created, or replaced)."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{flag} {path}: is a folder, a file was expected")
    if path.exists() and not path.is_file():
        raise UserError(f"{flag} {path}: is not a regular file")
    folder = _nearest(path.parent)
    _try_writing(folder, flag, path)
    if path.exists():
        try:
            with open(path, "r+b"):
                pass
        except OSError as exc:
            raise UserError(f"{flag} {path}: cannot be written ({exc.strerror})") from None
