"""Ctrl-C that never lands inside a unit.

The units' Python code runs in this interpreter (pythonfmu), so a KeyboardInterrupt raised
in the middle of an FMI call is caught by the unit and reported as a failed call — a good
plant would be stored as failed. While :func:`deferred` is active, SIGINT (and SIGTERM) only
set a flag; the execution calls :func:`check` between FMI calls, which raises
:class:`Interrupted` there. Outside the main thread nothing is installed and Python's own
handling applies.

Which signal stopped a command decides its exit code (128 + the signal: 130 for Ctrl-C, 143
for SIGTERM): every handler here records it (:func:`last_signal`). :func:`terminate_as_interrupt`
makes SIGTERM raise :class:`Terminated` (a KeyboardInterrupt) for a whole command, so its
``finally`` blocks remove what it made (temporary folders, half-built files) as Ctrl-C does.
:func:`forwarding` passes a signal on to a child process started in its own session, once.
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["Interrupted", "Terminated", "deferred", "check", "pending", "take", "last_signal", "terminate_as_interrupt",
           "forwarding"]

_state = {"pending": False, "depth": 0, "signal": None}


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) during a run (a run that was interrupted returns its rows,
    :attr:`harness.results.Result.interrupted`; this is raised where none are kept)."""

    def __init__(self, message: str = "interrupted"):
        super().__init__(message)


class Terminated(KeyboardInterrupt):
    """SIGTERM outside a run's steps (under :func:`terminate_as_interrupt`)."""


def last_signal() -> int | None:
    """The last SIGINT/SIGTERM a handler of this module saw (None: none)."""
    return _state["signal"]


def _handler(signum, frame) -> None:
    _state["signal"] = signum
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


def take() -> bool:
    """Whether a signal arrived while deferred (and forget it: the caller stops there)."""
    was, _state["pending"] = _state["pending"], False
    return was


def _terminated(signum, frame) -> None:
    _state["signal"] = signum
    raise Terminated(f"interrupted by signal {signal.Signals(signum).name}")


@contextmanager
def terminate_as_interrupt():
    """SIGTERM raises Terminated (a KeyboardInterrupt) until the block ends; ``last_signal``
    starts afresh. Outside the main thread nothing is installed."""
    _state["signal"] = None
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def forwarding(proc):
    """SIGINT/SIGTERM passed on to the child process ``proc`` (started in its own session,
    so a Ctrl-C at the terminal reaches it only this way), once: it stops between its steps
    and answers with its rows. A second signal raises Interrupted here."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sent = []

    def handler(signum, frame) -> None:
        _state["signal"] = signum
        if sent or proc.poll() is not None:
            raise Interrupted(f"interrupted by signal {signal.Signals(signum).name}")
        sent.append(signum)
        proc.send_signal(signum)

    previous = (signal.signal(signal.SIGINT, handler), signal.signal(signal.SIGTERM, handler))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])


def check() -> None:
    """Raise Interrupted if a signal arrived while deferred."""
    if _state["pending"]:
        _state["pending"] = False
        raise Interrupted()
