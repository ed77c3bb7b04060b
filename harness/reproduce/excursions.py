"""The band warnings of a reproduction: one per excursion, naming the run.

A unit warns each time the commanded pressures leave the valid band; where they chatter
at the band's edge it warns at consecutive steps of what is one excursion, and a
reproduction of 24 runs printed dozens of lines that named no experiment. While
:func:`quiet_band_warnings` is active the plant's band warnings are held back; after each
run :func:`excursions` finds the excursions in its ``plant.pressure_in_band`` column
(out-of-band rows, gaps of fewer than :data:`MERGE_GAP_STEPS` in-band rows bridged) and
:func:`band_warnings` words them: one line per excursion, or one line for a run with more
than :data:`MAX_LINES_PER_RUN`.
"""
from __future__ import annotations

import logging
from contextlib import contextmanager

import numpy as np

from pmarm_models.muscle import P_MAX_KPA, P_MIN_KPA

__all__ = ["MERGE_GAP_STEPS", "MAX_LINES_PER_RUN", "excursions", "band_warnings", "quiet_band_warnings"]

MERGE_GAP_STEPS = 5  # fewer in-band rows than this between two excursions: one excursion
MAX_LINES_PER_RUN = 3  # more excursions in one run: one summary line for it
_PLANT_LOGGER = "pmarm.fmu.plant"  # harness.cosim.fmi.LOGGER + "." + the plant's instance
_BAND_WARNING = "leave the valid band"  # what the plant's warning says (fmus/pmarm_plant.py)


def excursions(time, in_band, merge_gap: int = MERGE_GAP_STEPS) -> list[tuple[float, float]]:
    """(first, last) time [s] of each excursion: the rows where ``in_band`` is 0, runs
    separated by fewer than ``merge_gap`` in-band rows joined."""
    out_rows = np.flatnonzero(np.asarray(in_band, dtype=float) < 0.5)
    if out_rows.size == 0:
        return []
    t = np.asarray(time, dtype=float)
    spans, start, last = [], out_rows[0], out_rows[0]
    for k in out_rows[1:]:
        if k - last > merge_gap:
            spans.append((float(t[start]), float(t[last])))
            start = k
        last = k
    spans.append((float(t[start]), float(t[last])))
    return spans


def band_warnings(run: str, spans: list[tuple[float, float]]) -> list[str]:
    """The warning lines of run ``run``'s excursions."""
    band = f"the valid band [{P_MIN_KPA}, {P_MAX_KPA}] kPa"
    if len(spans) > MAX_LINES_PER_RUN:
        longest = max(spans, key=lambda s: s[1] - s[0])
        return [f"{run}: the commanded pressures leave {band} {len(spans)} times between t = {spans[0][0]:.6g} "
                f"and {spans[-1][1]:.6g} s (the longest from t = {longest[0]:.6g} to {longest[1]:.6g} s)"]
    return [f"{run}: the commanded pressures leave {band} from t = {a:.6g} to {b:.6g} s" for a, b in spans]


class _HoldBandWarnings(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.levelno == logging.WARNING and _BAND_WARNING in record.getMessage())


@contextmanager
def quiet_band_warnings():
    """The plant's band warnings held back (its other messages pass) until the block ends."""
    logger, held = logging.getLogger(_PLANT_LOGGER), _HoldBandWarnings()
    logger.addFilter(held)
    try:
        yield
    finally:
        logger.removeFilter(held)
