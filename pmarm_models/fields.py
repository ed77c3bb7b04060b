"""What a parameter's field says besides its default: unit, description, range, choices.

Written once, on the dataclass field (``l1: float = param(0.46, "m", "upper-arm length
l1")``); the FMUs' parameters (``fmus.parameters``), their modelDescription.xml and the
docs are generated from it. ``min``/``max`` are the inclusive bounds an FMU may declare
(the dataclasses check their own, possibly strict, ones).
"""
from __future__ import annotations

from dataclasses import MISSING, Field, field
from typing import Callable

from .errors import ParameterError

__all__ = ["param", "meta", "require"]


def param(default=MISSING, unit: str | None = None, description: str = "", *, min: float | None = None,
          max: float | None = None, choices: tuple[str, ...] | None = None):
    """A dataclass field with its unit, description and range as metadata."""
    info = {"unit": unit, "description": description, "min": min, "max": max, "choices": choices}
    return field(default=default, metadata=info)


def meta(f: Field) -> dict:
    """The metadata :func:`param` put on field ``f``; KeyError naming a field without it."""
    if "description" not in f.metadata:
        raise KeyError(f"field {f.name} has no unit and description: declare it with pmarm_models.fields.param")
    return dict(f.metadata)


def require(obj, names: tuple[str, ...], ok: Callable[[object], bool], message: str) -> None:
    """ParameterError ``message`` (a format string of ``name`` and ``v``) for the first field
    of ``names`` on ``obj`` whose value ``v`` fails ``ok``."""
    for name in names:
        v = getattr(obj, name)
        if not ok(v):
            raise ParameterError(message.format(name=name, v=v))
