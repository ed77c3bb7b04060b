"""Sampled paths as CSV files: ``t,x,y`` [s, m, m], in the harness and in an FMU's resources.

Standard library only: the TrajectorySource bundles this module and reads its
``resources/path.csv`` with it.
"""
from __future__ import annotations

import csv
import os

from pmarm_models.errors import ParameterError
from pmarm_models.paths import SampledPath

__all__ = ["resource_file", "read_path_csv", "write_path_csv"]



def resource_file(resources: str | None, name: str) -> str:
    """The file ``name`` inside the folder ``resources``; relative names only, no way out."""
    if not name:
        raise ParameterError("path_file is empty: expected a CSV file name relative to the FMU's resources")
    parts = name.replace("\\", "/").split("/")
    if name.startswith(("/", "\\")) or os.path.isabs(name) or ":" in parts[0] or ".." in parts:
        raise ParameterError(f"path_file must be relative to the FMU's resources folder, got {name!r}")
    if not resources:
        raise ParameterError(f"the FMU's resources folder is unknown, cannot read path_file {name!r}")
    return os.path.join(resources, *parts)


def read_path_csv(file: str | os.PathLike) -> SampledPath:
    """A SampledPath from a CSV with header ``t,x,y`` [s, m, m]; '#' lines are comments."""
    rows: list[tuple[float, float, float]] = []
    try:
        with open(file, newline="", encoding="utf-8") as fh:
            lines = [(i, line) for i, line in enumerate(fh, 1) if line.strip() and not line.lstrip().startswith("#")]
    except OSError as exc:
        raise ParameterError(f"cannot read the sampled path {os.fspath(file)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"sampled path {os.fspath(file)!r} is not a text file (a t,x,y CSV was expected)") from None
    if not lines:
        raise ParameterError(f"sampled path {os.fspath(file)!r} is empty: expected a header t,x,y and samples")
    header = [h.strip().lower() for h in next(csv.reader([lines[0][1]]))]
    if header != ["t", "x", "y"]:
        raise ParameterError(f"sampled path {os.fspath(file)!r}: expected the header t,x,y, got {','.join(header)}")
    for lineno, row in zip((i for i, _ in lines[1:]), csv.reader([line for _, line in lines[1:]])):
        try:
            t, x, y = (float(v) for v in row)
        except ValueError:
            raise ParameterError(
                f"sampled path {os.fspath(file)!r} line {lineno}: expected three numbers t,x,y, got {','.join(row)!r}"
            ) from None
        rows.append((t, x, y))
    return SampledPath([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows])


def write_path_csv(path: SampledPath, file: str | os.PathLike) -> None:
    """Write ``path``'s samples as ``t,x,y`` with round-trip exact numbers (repr)."""
    with open(file, "w", newline="", encoding="utf-8") as fh:
        fh.write("t,x,y\n")
        for t, x, y in zip(path.t, path.x, path.y):
            fh.write(f"{t!r},{x!r},{y!r}\n")
