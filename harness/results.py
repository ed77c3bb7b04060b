"""One result type (time first, columns ``instance.variable``, units alongside), its
summary (summary.json, ARCHITECTURE.md), and atomic writing of CSV and JSON files."""
from __future__ import annotations

import csv
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["RUN_FIGURES", "METRIC_COLUMNS", "Result", "current_umask", "write_atomic", "replacing_set", "write_json", "summarize", "subsample",
           "first_non_finite", "metric_row", "record_schedule", "reduce_metrics"]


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
    interrupted: the stop was Ctrl-C / SIGTERM (``error`` says when).
    """

    time: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    engine: str = ""
    error: str | None = None
    interrupted: bool = False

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


@contextmanager
def replacing_set(out: Path, owned=()):
    """Write a set of files into the folder ``out`` as a whole: yields a staging folder.

    The files written into the staging folder (a hidden folder inside ``out``, so on the
    same filesystem, each rename atomic) replace those of the same names in ``out`` once
    the block has ended without error; then the names of ``owned`` that the new set does
    not have are removed (the files of the previous set). On any error nothing in ``out``
    changes: the staging folder goes and the previous set stays. Files of other names in
    ``out`` (the user's) are never touched. Renames need no space, so a full disk stops
    the writing, not the swap.
    """
    from .errors import OutputError

    out, stage = Path(out), None
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
            stage = Path(tempfile.mkdtemp(prefix=".pmarm-new-", dir=out))
            yield stage
        except OSError as exc:
            raise OutputError(f"{out}: cannot write the results ({exc.strerror or exc}); "
                              "the previous ones there are unchanged") from None
        written = sorted(p.name for p in stage.iterdir())
        for name in written:
            os.replace(stage / name, out / name)
        for name in owned:
            if name not in written:
                (out / name).unlink(missing_ok=True)
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)


def write_json(path: Path, data) -> None:
    """``data`` as indented JSON, written atomically."""
    write_atomic(Path(path), lambda f: json.dump(data, f, indent=2, default=float) or f.write("\n"))


def record_schedule(n_steps: int, every: int) -> list[int]:
    """The recorded step numbers of a run of ``n_steps`` steps: 0, every, 2·every, …, and n_steps."""
    if not (isinstance(every, int) and not isinstance(every, bool) and every >= 1):
        raise ValueError(f"record_every must be a whole number of steps >= 1, got {every!r}")
    rows = list(range(0, n_steps + 1, every))
    if rows[-1] != n_steps:
        rows.append(n_steps)
    return rows


def subsample(r: Result, every: int) -> Result:
    """The rows of ``r`` (one per step) on the :func:`record_schedule`."""
    if every == 1:
        return r
    idx = record_schedule(len(r.time) - 1, every) if len(r.time) else []
    return Result(r.time[idx], {k: v[idx] for k, v in r.columns.items()}, r.units, r.engine, r.error, r.interrupted)


def first_non_finite(result: Result) -> str | None:
    """"column from t = ..." of the first non-finite value of ``result``, or None."""
    for name, values in result.columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            return f"{name} became non-finite at t = {result.time[bad[0]]:.6g} s"
    return None


# the columns the metrics read: the joint angles, their references, the four muscle pressures
METRIC_COLUMNS = ("plant.theta1", "trajectory.theta1_ref", "plant.theta2", "trajectory.theta2_ref",
                  "plant.P_bs", "plant.P_ts", "plant.P_be", "plant.P_te")


def metric_row(row) -> tuple:
    """(e1, e2, pressures) of one row of :data:`METRIC_COLUMNS` (indexable, in that order)."""
    return row[0] - row[1], row[2] - row[3], (row[4], row[5], row[6], row[7])


def reduce_metrics(result: Result, metrics):
    """Feed every row of ``result`` to ``metrics`` (a pmarm_models.metrics.StepMetrics); it."""
    cols = [result[n].tolist() for n in METRIC_COLUMNS]
    for k, t in enumerate(result.time.tolist()):
        metrics.add(t, *metric_row([c[k] for c in cols]))
    return metrics


def summarize(result: Result, loop, described: dict, metrics=None) -> dict:
    """summary.json of ``result``, a run of the closed loop ``loop`` (a pmarm_models
    ClosedLoop); ``described``: what ran (the scenario, or the SSP); ``metrics``: the
    StepMetrics of every communication step (None: of ``result``'s rows).

    Complete also for a run that stopped: the metrics that need rows it does not have
    (the late errors of a run that ended in the transient) are null, as are non-finite values.
    """
    from pmarm_models.metrics import StepMetrics

    if metrics is None:
        metrics = reduce_metrics(result, StepMetrics(loop.experiment.transient, loop.controller.error_bound))
    summary = {
        **metrics.summary(),
        "nominal_pressures_kPa": list(loop.plant.nominal.as_tuple()),
        "engine": result.engine,
        "completed": result.error is None,
        "error": result.error,
        "steps_recorded": int(len(result.time)),
        "scenario": described,
    }
    return _finite_or_none(summary)


def _finite_or_none(value):
    """``value`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value
