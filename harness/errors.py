"""One error hierarchy for the harness; the CLI turns each into one line ``error: ...``.

``exit_code`` says what kind of failure it is (ARCHITECTURE.md's contract): 2 for a
user error found before anything ran (nothing written), 1 for a run that started and
stopped (partial results kept). Model-layer errors (``pmarm_models.errors.ModelError``)
met while checking user input are wrapped as :class:`ScenarioError`.
"""
from __future__ import annotations

__all__ = [
    "PmarmError",
    "UserError",
    "ScenarioError",
    "SystemCheckError",
    "FmuError",
    "SspError",
    "SlaveError",
    "EngineError",
    "EngineUnavailable",
    "RunStopped",
    "OutputError",
    "SweepError",
    "StoreMismatch",
    "CrosscheckError",
    "STATUS_LABELS",
]

STATUS_LABELS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class PmarmError(Exception):
    """Base of every error the harness raises on purpose; the message is for the user."""

    exit_code = 2


class UserError(PmarmError, ValueError):
    """A bad input (file, flag, value), found before any simulation started."""


class ScenarioError(UserError):
    """A scenario file or flag is invalid; the message names the key."""


class SystemCheckError(UserError):
    """The system is wired wrongly; the message names what and where."""


class FmuError(UserError):
    """An FMU is missing, unreadable or not one of ours where one of ours is needed."""


class SspError(UserError):
    """An SSP file cannot be read or written; the message names the entry."""


class SweepError(UserError):
    """A sweep cannot start: a bad parameter, an incompatible store, no scheduler."""


class StoreMismatch(SweepError):
    """The sweep store was made by a sweep with another identity."""


class CrosscheckError(UserError):
    """A crosscheck cannot start: an unknown host, a bad tolerance or output folder."""


class EngineUnavailable(UserError):
    """The chosen engine is not installed; the message says what to install."""


class SlaveError(PmarmError):
    """An FMI call of one unit failed (instance, function, status, time, last log line)."""

    exit_code = 1

    def __init__(self, instance: str, function: str, status: int | None, log: str = "", time: float | None = None):
        self.instance, self.function, self.status, self.log, self.time = instance, function, status, log, time
        label = STATUS_LABELS.get(status, "failure") if status is not None else "failure"
        at = f" at t = {time:.6g} s" if time is not None else ""
        tail = f": {log}" if log else ""
        super().__init__(f"{instance}: {function} returned {label}{at}{tail}")


class EngineError(PmarmError):
    """A failure of an engine that keeps a run from starting or from returning (its
    loader, its process). A run that stops returns its rows with the reason instead
    (:class:`harness.results.Result`).

    engine: its name; message: the engine's message.
    """

    exit_code = 1

    def __init__(self, engine: str, message: str):
        super().__init__(f"{engine}: {message}")
        self.engine = engine
        self.message = message


class RunStopped(PmarmError):
    """A run started and stopped early; its partial results were written to ``out``."""

    exit_code = 1


class OutputError(PmarmError):
    """Results computed but not written (a full disk, a folder gone): the previous ones stay."""

    exit_code = 1
