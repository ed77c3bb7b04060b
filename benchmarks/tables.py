"""Rows of the benchmarks' text tables."""
from __future__ import annotations

__all__ = ["median_rows"]


def median_rows(medians: dict[str, float], spreads: dict[str, list[float]], beside: dict[str, float],
                widths: tuple[int, int, int], digits: int) -> list[str]:
    """One line a case: its name, the median, [min, max] and a value beside them (e.g. the
    CPU time), in columns of ``widths`` (name, median, beside) with ``digits`` decimals."""
    name, median, other = widths
    return [f"{k:{name}s} {v:{median}.{digits}f}  [{spreads[k][0]:6.{digits}f}, {spreads[k][1]:6.{digits}f}] "
            f"{beside[k]:{other}.{digits}f}" for k, v in medians.items()]
