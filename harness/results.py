"""One result type (time first, columns ``instance.variable``, units alongside), its
summary (summary.json, ARCHITECTURE.md), and atomic writing of CSV and JSON files."""
from __future__ import annotations

import csv
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["RUN_FIGURES", "Result", "current_umask", "write_atomic", "write_json", "summarize", "subsample", "first_non_finite"]


RUN_FIGURES = ("path.png", "effort.png", "errors.png")  # the figures of one run (harness.plots)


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


def current_umask() -> int:
    """The process's umask, read without changing it where the system allows.

    Linux reports it in /proc/self/status (``Umask:``); elsewhere it is read by setting
    and restoring it (``os.umask``), which is not atomic against other threads.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: Path, writer, mode: str = "w", **open_kwargs) -> None:
    """Write ``path`` through a temporary file in its folder, then rename.

    ``writer(f)`` receives the open temporary file. Nothing half-written is ever left
    at ``path``: on any error the temporary file is removed. The file gets the mode a
    plain ``open()`` would give it, 0o666 less the umask (mkstemp's own is 0o600).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        with os.fdopen(fd, mode, **open_kwargs) as f:
            writer(f)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_json(path: Path, data) -> None:
    """``data`` as indented JSON, written atomically."""
    write_atomic(Path(path), lambda f: json.dump(data, f, indent=2, default=float) or f.write("\n"))


def subsample(r: Result, every: int) -> Result:
    """Every ``every``-th row of ``r``, and the last."""
    if every == 1:
        return r
    idx = list(range(0, len(r.time), every))
    if idx[-1] != len(r.time) - 1:
        idx.append(len(r.time) - 1)
    return Result(r.time[idx], {k: v[idx] for k, v in r.columns.items()}, r.units, r.engine, r.error)


def first_non_finite(result: Result) -> str | None:
    """"column from t = ..." of the first non-finite value of ``result``, or None."""
    for name, values in result.columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            return f"{name} became non-finite at t = {result.time[bad[0]]:.6g} s"
    return None


def summarize(result: Result, loop, described: dict) -> dict:
    """summary.json of ``result``, a run of the closed loop ``loop`` (a pmarm_models
    ClosedLoop); ``described``: what ran (the scenario, or the SSP).

    Complete also for a run that stopped: the metrics that need rows it does not have
    (the late errors of a run that ended in the transient) are null, as are non-finite values.
    """
    from pmarm_models.errors import ModelError
    from pmarm_models.reference import metrics

    e1 = result["plant.theta1"] - result["trajectory.theta1_ref"]
    e2 = result["plant.theta2"] - result["trajectory.theta2_ref"]
    P = [result[f"plant.{n}"] for n in ("P_bs", "P_ts", "P_be", "P_te")]
    args = (list(result.time), list(e1), list(e2), [list(p) for p in P])
    try:
        m = metrics(*args, loop.experiment.transient, loop.controller.error_bound)
    except (ModelError, ValueError):  # no row after the transient (or none at all)
        m = _partial_metrics(e1, e2, P, loop)
    summary = {
        **m,
        "nominal_pressures_kPa": list(loop.plant.nominal.as_tuple()),
        "engine": result.engine,
        "completed": result.error is None,
        "error": result.error,
        "steps_recorded": int(len(result.time)),
        "scenario": described,
    }
    return _finite_or_none(summary)


def _partial_metrics(e1, e2, P, loop) -> dict:
    """The metrics of a run too short for the late errors: what its rows allow, else null."""
    have = len(e1) > 0
    return {
        "max_error_after_transient_rad": [None, None],
        "max_error_rad": [float(np.max(np.abs(e1))), float(np.max(np.abs(e2)))] if have else [None, None],
        "transient_s": loop.experiment.transient,
        "error_bound_rad": list(loop.controller.error_bound),
        "pressure_min_kPa": float(min(np.min(p) for p in P)) if have else None,
        "pressure_max_kPa": float(max(np.max(p) for p in P)) if have else None,
        "within_bound": None,
        "elbow_error_exceeds_shoulder": None,
        "pressures_in_band": None,
    }


def _finite_or_none(value):
    """``value`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value
