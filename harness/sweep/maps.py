"""Robustness maps: sweep rows grouped by (path, mass, spread), the paper's claims as
fractions with Wilson intervals, and the late-error quantiles.

Pure functions over the rows of a sweep store (dicts with ``path``, ``mass``,
``status``, the late errors and the claim flags; ``spread`` per row, or one value for
all). In a cell of n final rows (status "ok" or "failed"; "lost" rows are not results
and are left out):

* fraction within the bound and fraction in the pressure band count over all n: a
  sample that diverged kept neither the bound nor the band;
* fraction with the elbow error above the shoulder's counts over the n_ok completed
  samples (a diverged sample has no late errors to compare);
* the late-error quantiles (50, 95, 99 %) are over the completed samples (numpy's
  default linear interpolation), None when there are none;
* every fraction k/m carries its Wilson score interval at 95 % (z = Φ⁻¹(0.975)).
"""
from __future__ import annotations

import math
from collections import defaultdict
from typing import Iterable, Mapping, Sequence

import numpy as np

from pmarm_models.actuation import JOINTS

__all__ = [
    "Z95",
    "QUANTILES",
    "wilson_interval",
    "map_cells",
    "largest_spread_keeping",
    "empirical_rank",
]

Z95 = 1.959963984540054  # Φ⁻¹(0.975)
QUANTILES = (0.5, 0.95, 0.99)
FINAL = ("ok", "failed")


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval of the proportion k/n: (p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)."""
    if n <= 0:
        return None
    if not 0 <= k <= n:
        raise ValueError(f"successes must lie in [0, {n}], got {k}")
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact ends: the rounding of centre − half is ~1e-17
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _fraction(k: int, n: int) -> dict:
    return {"k": k, "n": n, "value": k / n if n else None, "ci95": list(wilson_interval(k, n) or []) or None}


def _quantiles(values: Sequence[float]) -> dict | None:
    if not values:
        return None
    q = np.quantile(np.asarray(values, dtype=float), QUANTILES)
    return {f"{100 * p:g}": float(v) for p, v in zip(QUANTILES, q)}


def _cell(path: str, mass: float, spread: float, rows: list[Mapping]) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    n, n_ok = len(rows), len(ok)
    within = sum(int(r["within_bound"]) for r in ok)
    band = sum(int(r["pressures_in_band"]) for r in ok)
    elbow = sum(int(r["elbow_error_exceeds_shoulder"]) for r in ok)
    return {
        "path": path,
        "mass_kg": mass,
        "spread": spread,
        "n": n,
        "n_ok": n_ok,
        "n_failed": n - n_ok,
        "within_bound": _fraction(within, n),
        "pressures_in_band": _fraction(band, n),
        "elbow_error_exceeds_shoulder": _fraction(elbow, n_ok),
        "late_error_quantiles_rad": {j: _quantiles([r[f"late_error_{j}_rad"] for r in ok]) for j in JOINTS},
    }


def map_cells(rows: Iterable[Mapping], spread: float | None = None) -> list[dict]:
    """One dict per (path, mass, spread) cell, sorted by path, mass, spread.

    rows: sweep rows; each needs ``spread`` unless ``spread`` gives it for all.
    A cell: path, mass_kg, spread, n, n_ok, n_failed; within_bound, pressures_in_band,
    elbow_error_exceeds_shoulder as {k, n, value, ci95: [lo, hi]} (see the module
    docstring for what counts); late_error_quantiles_rad {joint: {"50", "95", "99"}}.
    """
    groups: dict[tuple, list] = defaultdict(list)
    for r in rows:
        if r["status"] not in FINAL:
            continue
        s = r.get("spread", spread) if spread is None else spread
        if s is None:
            raise ValueError("a row has no spread: give spread= for all rows")
        groups[(r["path"], float(r["mass"]), float(s))].append(r)
    return [_cell(p, m, s, groups[(p, m, s)]) for p, m, s in sorted(groups)]


def largest_spread_keeping(cells: Iterable[Mapping], level: float = 0.95, use: str = "value") -> dict:
    """Per (path, mass): the largest spread s of the grid such that at s and at every
    smaller spread of the grid the fraction within the bound is ≥ ``level`` (None if
    the smallest already misses it). ``use``: "value" (the estimate) or "lower" (the
    Wilson interval's lower end, the conservative answer)."""
    if use not in ("value", "lower"):
        raise ValueError(f"use must be 'value' or 'lower', got {use!r}")
    by: dict[tuple, list] = defaultdict(list)
    for c in cells:
        by[(c["path"], c["mass_kg"])].append(c)
    out = {}
    for key, cs in sorted(by.items()):
        best = None
        for c in sorted(cs, key=lambda c: c["spread"]):
            f = c["within_bound"]
            x = f["value"] if use == "value" else (f["ci95"] or [None])[0]
            if x is None or x < level:
                break
            best = c["spread"]
        out[key] = best
    return out


def empirical_rank(samples: Sequence[float], value: float) -> float:
    """Fraction of ``samples`` at or below ``value`` (where a hand-picked plant's late
    error falls within the drawn distribution: 0.5 is the median plant)."""
    a = np.asarray(samples, dtype=float)
    if a.size == 0:
        raise ValueError("no samples to rank against")
    return float(np.count_nonzero(a <= value) / a.size)
