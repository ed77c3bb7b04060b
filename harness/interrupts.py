"""Ctrl-C that never lands inside a unit.

The units' Python code runs in this interpreter (pythonfmu), so a KeyboardInterrupt raised
in the middle of an FMI call is caught by the unit and reported as a failed call — a good
plant would be stored as failed. While :func:`deferred` is active, SIGINT (and SIGTERM) only
set a flag; the execution calls :func:`check` between FMI calls, which raises
:class:`Interrupted` there. Outside the main thread nothing is installed and Python's own
handling applies.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["Interrupted", "deferred", "check", "pending"]

_state = {"pending": False, "depth": 0}


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) during a run (a run that was interrupted returns its rows,
    :attr:`harness.results.Result.interrupted`; this is raised where none are kept)."""

    def __init__(self, message: str = "interrupted"):
        super().__init__(message)


def _handler(signum, frame) -> None:
    if _state["pending"]:  # a second Ctrl-C: stop at once
        raise Interrupted(f"interrupted by signal {signal.Signals(signum).name}")
    _state["pending"] = True


@contextmanager
def deferred():
    """SIGINT/SIGTERM set a flag instead of raising, until the block ends (re-entrant)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _state["depth"] == 0:
        _state["pending"] = False
        previous = (signal.signal(signal.SIGINT, _handler), signal.signal(signal.SIGTERM, _handler))
    _state["depth"] += 1
    try:
        yield
        check()
    finally:
        _state["depth"] -= 1
        if _state["depth"] == 0:
            signal.signal(signal.SIGINT, previous[0])
            signal.signal(signal.SIGTERM, previous[1])
            _state["pending"] = False


def pending() -> bool:
    return _state["pending"]


def check() -> None:
    """Raise Interrupted if a signal arrived while deferred."""
    if _state["pending"]:
        _state["pending"] = False
        raise Interrupted()
