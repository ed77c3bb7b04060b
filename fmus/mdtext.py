"""The text of numbers in a modelDescription.xml, for both editions' builds (standard library only)."""
from __future__ import annotations

import math

from .bundle import BuildError

__all__ = ["number"]


def number(v: float | int) -> str:
    """Round-trip exact text of a number (pythonfmu's %.16g is not)."""
    if isinstance(v, bool):
        raise TypeError(v)
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        raise BuildError(f"non-finite number {v!r} in modelDescription.xml")
    return repr(float(v))
