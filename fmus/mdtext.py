"""The text of numbers in a modelDescription.xml, for both editions' builds (standard library only)."""
from __future__ import annotations

import math

from .bundle import BuildError

__all__ = ["number", "set_attributes"]


def number(v: float | int) -> str:
    """Round-trip exact text of a number (pythonfmu's %.16g is not)."""
    if isinstance(v, bool):
        raise TypeError(v)
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        raise BuildError(f"non-finite number {v!r} in modelDescription.xml")
    return repr(float(v))


def set_attributes(element, v) -> None:
    """The attributes both editions write from an ``interface.Variable`` on its typed element
    (FMI 2.0: the type child of ScalarVariable; FMI 3.0: the variable element): declaredType,
    unit (Real only), min and max."""
    if v.declared_type:
        element.set("declaredType", v.declared_type)
    if v.unit and v.type == "Real":
        element.set("unit", v.unit)
    if v.min is not None:
        element.set("min", number(v.min))
    if v.max is not None:
        element.set("max", number(v.max))
