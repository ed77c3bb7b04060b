"""One host's run against its baseline: per signal, max |Δ| over all rows, the tolerance, pass/fail.

The compared signals are the ones docs/EXCHANGE.md compares: the plant's state, the
controller's command and the trajectory's reference, and the time grid.  A host's
Result carries them under the harness's names (a host that records a signal under
another name maps it, e.g. Ecos's ``plant.dp_s`` for ``controller.dp_s``).

A tolerance T is applied to the signal's scale: a signal passes when max |Δ| ≤ T ·
max(1, max |baseline|) (in the signal's unit). The command is hundreds of kPa and the
harness and the reference compute it in a different order, so it differs by ~1e-12 kPa
(3e-15 relative) where the angles differ by 5e-16 rad. A host's own per-signal
tolerance (ecos-cli: the printed precision) is absolute.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["STATES", "COMPARED", "SIGNALS", "THETA", "Signal", "Check", "compare", "max_abs"]

STATES = ("theta1", "theta2", "dtheta1", "dtheta2")
# compared columns: the plant's state [rad, rad/s], the control [kPa], the reference [rad]
COMPARED = [f"plant.{n}" for n in STATES] + ["controller.dp_s", "controller.dp_e",
                                             "trajectory.theta1_ref", "trajectory.theta2_ref"]
SIGNALS = ["time", *COMPARED]
THETA = ("plant.theta1", "plant.theta2")


def max_abs(a, b) -> float:
    """max |a - b| over all rows (inf when the shapes differ, nan when a value is nan)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return math.inf
    return float(np.max(np.abs(a - b))) if a.size else 0.0


@dataclass(frozen=True)
class Signal:
    """One signal of one check: max |Δ| over every row, the tolerance, and the verdict."""

    name: str
    max_abs_diff: float
    tolerance: float  # the bound applied (already scaled)
    scale: float = 1.0

    @property
    def passed(self) -> bool:
        return self.max_abs_diff <= self.tolerance  # nan fails

    def as_dict(self) -> dict:
        d = self.max_abs_diff
        return {"max_abs_diff": d if math.isfinite(d) else str(d), "tolerance": self.tolerance, "scale": self.scale,
                "passed": self.passed}


@dataclass
class Check:
    """One host × experiment: status "pass", "fail", "error", "skipped" or "baseline".

    host: the --hosts name; label: the row (e.g. "harness (jacobi)"); baseline: what it
    was compared with; signals: the per-signal comparison; message: why it failed,
    errored or was skipped.
    """

    host: str
    label: str
    experiment: str
    baseline: str
    status: str = "pass"
    signals: list[Signal] = field(default_factory=list)
    message: str = ""
    rows: int = 0
    seconds: float = 0.0

    @property
    def failed(self) -> bool:
        return self.status in ("fail", "error")

    def signal(self, name: str) -> Signal | None:
        return next((s for s in self.signals if s.name == name), None)

    def max_theta(self) -> float | None:
        """max |Δθ| over both joints, None when not compared."""
        found = [s.max_abs_diff for s in self.signals if s.name in THETA]
        return max(found) if found else None

    def as_dict(self) -> dict:
        return {
            "host": self.host, "label": self.label, "experiment": self.experiment, "baseline": self.baseline,
            "status": self.status, "message": self.message, "rows": self.rows, "seconds": round(self.seconds, 3),
            "signals": {s.name: s.as_dict() for s in self.signals},
        }


def compare(check: Check, result, baseline, tolerance: float, per_signal: dict | None = None,
            compared: list[str] | None = None) -> Check:
    """Fill ``check`` with every signal of :data:`SIGNALS` (or of ``compared``, and the
    time) ``result`` has, against ``baseline``.

    tolerance: for every signal (times its scale), unless ``per_signal`` names one (an
    absolute bound). A result with another number of rows, or none of the compared
    signals, fails.
    """
    per_signal = per_signal or {}
    check.rows = len(result.time)
    compared = COMPARED if compared is None else compared
    missing = [n for n in compared if n not in result.columns]
    for name in ["time", *compared]:
        if name != "time" and name in missing:
            continue
        diff = max_abs(result[name], baseline[name])
        if name in per_signal:
            check.signals.append(Signal(name, diff, per_signal[name]))
        else:
            values = np.asarray(baseline[name], dtype=float)
            scale = max(1.0, float(np.max(np.abs(values)))) if values.size else 1.0
            check.signals.append(Signal(name, diff, tolerance * scale, scale))
    bad = [s.name for s in check.signals if not s.passed]
    if len(result.time) != len(baseline.time):
        check.status, check.message = "fail", f"{len(result.time)} rows, the baseline has {len(baseline.time)}"
    elif missing and not check.signals[1:]:
        check.status, check.message = "fail", f"none of the compared signals recorded (missing {missing})"
    elif bad:
        worst = [f"{s.name} {s.max_abs_diff:.3g} > {s.tolerance:.3g}" for s in check.signals if not s.passed]
        check.status, check.message = "fail", "max |Δ| above the tolerance: " + ", ".join(worst)
    else:
        check.status = "pass"
    return check
