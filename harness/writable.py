"""Output places checked before a command writes anything: a folder (``--out``) or a file
(``--out`` of export-ssp, ``--log-file``) that can really be written, and none of them one
of the command's inputs (:func:`check_outputs`).

The check tries it: a probe folder made (and removed at once) in the nearest folder that
exists, so that ``/proc``, a read-only mount or a folder of another user are refused as
they are, whatever the permission bits say to root.
"""
from __future__ import annotations

import fnmatch
import os
import tempfile
from pathlib import Path

from .errors import UserError

__all__ = ["check_out_dir", "check_out_file", "check_outputs"]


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



def _real(path) -> Path:
    return Path(os.path.realpath(path))


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def _same(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` are one file: one resolved path (symlinks followed) or one inode (hard links)."""
    if _real(a) == _real(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False


def _read_by(path: Path, inp: tuple) -> bool:
    """Whether ``path`` is one of the files the input ``inp`` = (path, glob) stands for: that
    file, or (a folder with a glob) a file of the folder the glob matches; None: the whole folder."""
    folder, glob = inp
    if not _real(folder).is_dir():
        return _same(path, folder)
    if glob is None:
        return _inside(_real(path), _real(folder))
    if _real(path).parent == _real(folder) and fnmatch.fnmatch(_real(path).name, glob):
        return True
    return any(_same(path, p) for p in Path(folder).glob(glob))  # a hard link of one


def _replaces(out: Path, names, inp: tuple) -> bool:
    """Whether writing the folder ``out`` (the entries ``names`` in it, None: anything) can replace an input."""
    o, (i, glob) = _real(out), (_real(inp[0]), inp[1])
    if names is None:  # the folder is all the command's: it must neither hold an input nor lie in an input folder
        return _inside(i, o) or (i.is_dir() and _inside(o, i))
    return any(_read_by(out / n, inp) or _inside(i, _real(out / n)) for n in names)


def check_outputs(inputs: dict, files: dict | None = None, folders: dict | None = None) -> None:
    """UserError, naming both, when an output is one of the inputs, or empty.

    inputs: flag → path of what the command reads (a file, or a folder all of whose files it
    may read; None: not given), or (folder, glob): the folder's files the glob matches (``*.fmu``);
    files: flag → path of a file the command writes (``--log-file``, export-ssp's ``--out``);
    folders: flag → (path, names): a folder the command writes into (``--out``) and the
    entries it writes there (None: the folder is all the command's).
    Paths are compared resolved (symlinks followed) and by inode (hard links): a file
    output must not be an input file nor lie in an input folder; a folder output must not
    lie in an input folder (when it is all the command's), and none of the entries it writes
    may be (or hold) an input.
    Two file outputs must not be one file, nor a file output one of a folder's named entries.
    """
    files, folders = files or {}, folders or {}
    for flag, path in [*files.items(), *((f, pn[0]) for f, pn in folders.items())]:
        if path is not None and str(path).strip() == "":
            raise UserError(f"{flag}: an empty path names no file (give a folder or file name)")
    inputs = {flag: path if isinstance(path, tuple) else (path, None) for flag, path in inputs.items()
              if path is not None and (not isinstance(path, tuple) or path[0] is not None)}
    files = {flag: path for flag, path in files.items() if path is not None}
    folders = {flag: pn for flag, pn in folders.items() if pn[0] is not None}
    for in_flag, inp in inputs.items():
        shown = inp[0] if inp[1] is None else Path(inp[0]) / inp[1]
        for flag, path in files.items():
            if _read_by(path, inp):
                raise UserError(f"{flag} {path} would overwrite the input {in_flag} {shown}: give another {flag}")
        for flag, (path, names) in folders.items():
            if _replaces(path, names, inp):
                raise UserError(f"{flag} {path} would overwrite the input {in_flag} {shown}: give another {flag}")
    written = list(files.items())
    for flag, path in written:
        for other, opath in written:
            if other != flag and _same(path, opath):
                raise UserError(f"{flag} {path} and {other} {opath} are one file: give each its own")
        for other, (opath, names) in folders.items():
            if names is not None and _replaces(opath, names, (path, None)):
                raise UserError(f"{flag} {path} is a file that {other} {opath} writes: give another {flag}")
