"""One sweep chunk: n plants of one (path, mass grid) scenario in one batch simulation.

:func:`run_chunk` is what a Dask task of ``pmarm sweep --engine batch`` calls: the
base scenario (or closed loop), the (n, 16) drawn coefficients in the sweep store's
column order (shoulder F0 … B1d, then elbow; :data:`COEFFICIENT_COLUMNS`) and the (n,)
link masses. It returns the outcome columns of a sweep row (those of
``harness.sweep.worker.simulate_row``) as arrays; :func:`outcome_rows` turns them into the
per-row dicts the store takes, with the metrics of a failed row left out (NULL).
"""
from __future__ import annotations

import time
from typing import Mapping, Sequence

import numpy as np

from pmarm_models.reference import ClosedLoop

from ..sweep.store import COEFFICIENT_COLUMNS, FLAG_COLUMNS, METRIC_COLUMNS  # the store's columns
from .loop import BatchLoop, simulate_batch

__all__ = [
    "COEFFICIENT_COLUMNS",
    "METRIC_COLUMNS",
    "FLAG_COLUMNS",
    "OUTCOME_FIELDS",
    "run_chunk",
    "run_grid_chunk",
    "outcome_rows",
]

OUTCOME_FIELDS = ("status", "error", *METRIC_COLUMNS, *FLAG_COLUMNS, "elapsed_s")


def _loop_of(base) -> tuple[ClosedLoop, int]:
    """(closed loop, record_every) of a Scenario (harness.scenario) or a ClosedLoop."""
    if isinstance(base, ClosedLoop):
        return base, 1
    if hasattr(base, "closed_loop") and hasattr(base, "record_every"):
        return base.closed_loop(), base.record_every
    raise TypeError(f"run_chunk needs a Scenario or a ClosedLoop, got {type(base).__name__}")


def run_chunk(base, coefficients, masses, record_every: int | None = None) -> dict[str, np.ndarray]:
    """The outcome columns of n sweep rows, computed together.

    base: a harness Scenario (its closed loop and record interval) or a ClosedLoop;
    its plant's muscle coefficients and masses are replaced per sample, everything else
    (controller and its model, nominal pressures, path, experiment) is shared.
    coefficients: (n, 16) in COEFFICIENT_COLUMNS order, in the base's length unit;
    masses: (n,) link masses m1 = m2 [kg]; record_every overrides the scenario's.

    Returns {field: array (n,)} for OUTCOME_FIELDS: status "ok" / "failed" (object),
    error (object: None, or the reference engine's message with the time), the six
    metrics [rad, kPa] (nan where failed), the three flags (int8 0/1, 0 where failed)
    and elapsed_s (the chunk's wall time shared equally by its rows).
    """
    loop, every = _loop_of(base)
    t0 = time.perf_counter()
    res = simulate_batch(BatchLoop(loop, coefficients, masses, record_every or every))
    n = res.ok.shape[0]
    out: dict[str, np.ndarray] = {
        "status": np.where(res.ok, "ok", "failed").astype(object),
        "error": np.array(res.error + [None], dtype=object)[:n],
    }
    columns = (res.late_error[:, 0], res.late_error[:, 1], res.max_error[:, 0], res.max_error[:, 1],
               res.pressure_min, res.pressure_max)
    out.update(zip(METRIC_COLUMNS, columns))
    out.update((k, res.flags[k].astype(np.int8)) for k in FLAG_COLUMNS)
    out["elapsed_s"] = np.full(n, (time.perf_counter() - t0) / max(n, 1))
    return out


def run_grid_chunk(bases: Mapping[str, object], paths: Sequence[str], coefficients, masses) -> dict[str, np.ndarray]:
    """run_chunk for a chunk whose rows lie on several paths (a sweep grid's rows go
    sample → path → mass): one batch per distinct path, results back in row order.

    bases: path label → its Scenario or ClosedLoop; paths: (n,) the row's path label.
    """
    paths = np.asarray(paths, dtype=object)
    C, M = np.asarray(coefficients, dtype=float), np.asarray(masses, dtype=float)
    n = paths.shape[0]
    out: dict[str, np.ndarray] | None = None
    for label in dict.fromkeys(paths.tolist()):
        idx = np.flatnonzero(paths == label)
        part = run_chunk(bases[label], C[idx], M[idx])
        if out is None:
            out = {k: np.empty(n, dtype=v.dtype) for k, v in part.items()}
        for k, v in part.items():
            out[k][idx] = v
    if out is None:
        raise ValueError("an empty chunk")
    return out


def outcome_rows(chunk: dict[str, np.ndarray]) -> list[dict]:
    """The chunk as one outcome dict per row, as harness.sweep.worker.simulate_row returns it:
    status, error, elapsed_s, and for an ok row the metrics (float) and flags (int)."""
    rows = []
    for i in range(len(chunk["status"])):
        row = {"status": chunk["status"][i], "error": chunk["error"][i]}
        if row["status"] == "ok":
            row.update((k, float(chunk[k][i])) for k in METRIC_COLUMNS)
            row.update((k, int(chunk[k][i])) for k in FLAG_COLUMNS)
        row["elapsed_s"] = float(chunk["elapsed_s"][i])
        rows.append(row)
    return rows
