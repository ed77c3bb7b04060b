"""One result type: time first, columns ``instance.variable``, units alongside."""
from __future__ import annotations

import csv
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Result", "write_atomic"]


@dataclass
class Result:
    """Time series of one run.

    time: communication points [s], shape (n,).
    columns: "instance.variable" → values, each shape (n,).
    units: "instance.variable" → unit string ("" when dimensionless).
    engine: which engine produced it.
    error: None for a completed run, else the message that stopped it (the columns
        then hold what was computed until the stop).
    """

    time: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    engine: str = ""
    error: str | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        return self.columns[name]

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def find(self, variable: str) -> np.ndarray:
        """The one column whose variable part is ``variable`` (any instance)."""
        hits = [k for k in self.columns if k.split(".", 1)[-1] == variable]
        if len(hits) != 1:
            raise KeyError(f"variable {variable!r} matches {len(hits)} columns: {hits}")
        return self.columns[hits[0]]

    def to_csv(self, path: Path) -> None:
        """Write CSV atomically; header cells are ``name [unit]``."""
        header = ["time [s]"] + [
            f"{k} [{self.units[k]}]" if self.units.get(k) else k for k in self.columns
        ]
        data = np.column_stack([self.time] + [self.columns[k] for k in self.columns])

        def write(f):
            w = csv.writer(f)
            w.writerow(header)
            for row in data:
                w.writerow([repr(float(v)) for v in row])

        write_atomic(Path(path), write, newline="")

    @classmethod
    def from_csv(cls, path: Path, engine: str = "") -> "Result":
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        header, body = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
        names, units = [], {}
        for cell in header[1:]:
            name, _, unit = cell.partition(" [")
            names.append(name)
            units[name] = unit.rstrip("]")
        return cls(
            time=body[:, 0],
            columns={n: body[:, i + 1] for i, n in enumerate(names)},
            units=units,
            engine=engine,
        )


def write_atomic(path: Path, writer, mode: str = "w", **open_kwargs) -> None:
    """Write ``path`` through a temporary file in its folder, then rename.

    ``writer(f)`` receives the open temporary file. Nothing half-written is ever left
    at ``path``: on any error the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as f:
            writer(f)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
