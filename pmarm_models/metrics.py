"""The metrics of Section VI, once: late tracking errors, the error bound, the pressure band.

A run is judged on every communication step t_k (never on a recorded subsample):

* ``max_error_after_transient_rad``: max |θ_i − θ_i*| over the rows with t_k ≥ transient
  (a row at transient − :data:`TRANSIENT_EPS` counts: the grid's t_k = t0 + k h may land
  a rounding below it);
* ``max_error_rad``: the same over every row;
* ``pressure_min_kPa`` / ``pressure_max_kPa``: the extremes of the four muscle pressures;
* the claims (:func:`claims`): ``within_bound`` (late error ≤ bound for both joints),
  ``elbow_error_exceeds_shoulder``, ``pressures_in_band`` ([P_MIN_KPA, P_MAX_KPA]).

:class:`StepMetrics` reduces row by row (an observer of a run, or a finished series);
:func:`claims` and :func:`late` work on floats and on NumPy arrays alike (the batch
engine's plants). A non-finite value makes its metric non-finite (never skipped).
Standard library only.
"""
from __future__ import annotations

from .errors import ParameterError
from .muscle import P_MAX_KPA, P_MIN_KPA

__all__ = ["TRANSIENT_EPS", "METRIC_NAMES", "late", "no_late_rows", "claims", "StepMetrics", "metrics"]

TRANSIENT_EPS = 1e-9  # [s] a row this close below the transient counts as late

# the keys of a metrics dict, in summary.json's order
METRIC_NAMES = (
    "max_error_after_transient_rad", "max_error_rad", "transient_s", "error_bound_rad", "pressure_min_kPa",
    "pressure_max_kPa", "within_bound", "elbow_error_exceeds_shoulder", "pressures_in_band",
)


def late(t, transient: float):
    """Whether the row(s) at ``t`` count after the transient (a float or an array)."""
    return t >= transient - TRANSIENT_EPS


def no_late_rows(transient: float, end: float) -> str:
    """The message of a run whose rows all lie in the transient."""
    return f"transient {transient} s leaves no samples (run ends at {end} s)"


def claims(late1, late2, pmin, pmax, bound: tuple[float, float]) -> dict:
    """within_bound, elbow_error_exceeds_shoulder, pressures_in_band (floats or arrays)."""
    return {
        "within_bound": (late1 <= bound[0]) & (late2 <= bound[1]),
        "elbow_error_exceeds_shoulder": late2 > late1,
        "pressures_in_band": (pmin >= P_MIN_KPA) & (pmax <= P_MAX_KPA),
    }


def _peak(current, value):
    """max(current, value); a NaN, once met, stays (None: no value yet)."""
    if current is None or (current == current and (value != value or value > current)):
        return value
    return current


def _low(current, value):
    """min(current, value); a NaN, once met, stays (None: no value yet)."""
    if current is None or (current == current and (value != value or value < current)):
        return value
    return current


class StepMetrics:
    """The metrics reduced row by row: :meth:`add` one communication step at a time."""

    def __init__(self, transient: float, bound: tuple[float, float]):
        self.transient, self.bound = transient, tuple(bound)
        self.peak = [None, None]  # max |e_i| over every row
        self.late = [None, None]  # max |e_i| over the late rows
        self.pmin = self.pmax = None
        self.rows = 0
        self.end: float | None = None  # time of the last row

    def add(self, t: float, e1: float, e2: float, pressures) -> None:
        """One row: the time, the joint errors θ − θ* [rad], the four pressures [kPa]."""
        a = (abs(e1), abs(e2))
        for i in (0, 1):
            self.peak[i] = _peak(self.peak[i], a[i])
        if late(t, self.transient):
            for i in (0, 1):
                self.late[i] = _peak(self.late[i], a[i])
        for p in pressures:
            self.pmin, self.pmax = _low(self.pmin, p), _peak(self.pmax, p)
        self.rows += 1
        self.end = t

    def add_series(self, time, e1, e2, pressures) -> "StepMetrics":
        """Every row of finished series (pressures: the four series); self."""
        series = list(pressures.values()) if isinstance(pressures, dict) else list(pressures)
        for k, t in enumerate(time):
            self.add(t, e1[k], e2[k], [s[k] for s in series])
        return self

    @property
    def has_late_rows(self) -> bool:
        return self.late[0] is not None

    def summary(self) -> dict:
        """The metrics (:data:`METRIC_NAMES`); those the rows do not allow are None (no
        late row: the late errors and the claims; no row at all: everything measured)."""
        late1, late2 = (float(v) if v is not None else None for v in self.late)
        m = {
            "max_error_after_transient_rad": [late1, late2],
            "max_error_rad": [float(v) if v is not None else None for v in self.peak],
            "transient_s": self.transient,
            "error_bound_rad": list(self.bound),
            "pressure_min_kPa": float(self.pmin) if self.pmin is not None else None,
            "pressure_max_kPa": float(self.pmax) if self.pmax is not None else None,
        }
        if self.has_late_rows:
            m.update({k: bool(v) for k, v in claims(late1, late2, m["pressure_min_kPa"], m["pressure_max_kPa"],
                                                    self.bound).items()})
        else:
            m.update(dict.fromkeys(("within_bound", "elbow_error_exceeds_shoulder", "pressures_in_band")))
        return m


def metrics(time, e1, e2, pressures, transient: float, bound: tuple[float, float]) -> dict:
    """Section VI metrics of finished series (pressures: the four series, or a dict of
    them); ParameterError when no row lies after the transient."""
    m = StepMetrics(transient, bound).add_series(time, e1, e2, pressures)
    if not m.has_late_rows:
        raise ParameterError(no_late_rows(transient, time[-1] if len(time) else None))
    return m.summary()
