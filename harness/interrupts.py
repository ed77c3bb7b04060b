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
           "Forward", "forwarding", "ignore_signals"]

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


class Forward:
    """The signals a parent holds for its child process (see :func:`forwarding`)."""

    def __init__(self):
        self.pending: int | None = None
        self.sent = False

    def handler(self, signum, frame) -> None:
        _state["signal"] = signum
        if self.pending is not None:  # a second signal: stop at once
            raise Interrupted(f"interrupted by signal {signal.Signals(signum).name}")
        self.pending = signum

    def send(self, proc, ready: bool) -> None:
        """Pass a held signal on to ``proc`` once the child is ``ready`` to take it (once)."""
        if self.pending is not None and not self.sent and ready and proc.poll() is None:
            proc.send_signal(self.pending)
            self.sent = True


@contextmanager
def forwarding():
    """SIGINT/SIGTERM held for a child process (started in its own session and ignoring
    both until it takes them itself, so a Ctrl-C at the terminal reaches it only this way):
    the caller passes the first on with :meth:`Forward.send` when the child is ready; the
    child stops between its steps and answers with its rows. A second signal raises
    Interrupted here."""
    forward = Forward()
    if threading.current_thread() is not threading.main_thread():
        yield forward
        return
    previous = (signal.signal(signal.SIGINT, forward.handler), signal.signal(signal.SIGTERM, forward.handler))
    try:
        yield forward
    finally:
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])


def ignore_signals() -> None:
    """SIGINT and SIGTERM ignored (a child's preexec_fn: until it installs its own handlers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def check() -> None:
    """Raise Interrupted if a signal arrived while deferred."""
    if _state["pending"]:
        _state["pending"] = False
        raise Interrupted()
