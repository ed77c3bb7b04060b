"""A raw FMI 2.0 host over ctypes (fmpy's loaded functions, no status checks), for the
state-machine tests: every call reaches the unit, legal or not, and every message the
unit logs is kept.

``RawUnit(fmu, unpacked)`` instantiates one co-simulation instance; ``call(name, ...)``
calls ``fmi2<name>`` with the instance and returns the status; ``messages`` holds
``(status, text)`` of everything logged. :data:`REACH` brings an instance into each state
of FMI 2.0 section 4.2.4 that the units can be in.
"""
from __future__ import annotations

import ctypes
import math
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation

__all__ = ["RawUnit", "STATES", "REACH", "OK", "DISCARD", "ERROR"]

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
STATES = ("instantiated", "initialization", "stepComplete", "stepFailed", "terminated", "error")
H = 0.01


class RawUnit:
    def __init__(self, fmu: Path, unpacked: Path, name: str = "u", instantiate: bool = True):
        self.md = read_model_description(str(fmu))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unpacked),
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.f = self.slave._functions
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._on_log)
        self.callbacks.logger = self._logger
        self.time = 0.0
        self.c = None
        if instantiate:
            self.instantiate()

    def _on_log(self, env, instance, status, category, message) -> None:
        self.messages.append((status, (message or b"").decode("utf-8", "replace").replace("%%", "%")))

    def instantiate(self, kind=fmi2CoSimulation, guid: str | None = None, location: str | None = None):
        uri = location if location is not None else (Path(self.slave.unzipDirectory) / "resources").as_uri()
        self.c = self.f["fmi2Instantiate"](b"u", kind, (guid or self.md.guid).encode(), uri.encode(),
                                           ctypes.byref(self.callbacks), 0, 1)
        return self.c

    def call(self, name: str, *args) -> int:
        return self.f["fmi2" + name](self.c, *args)

    def free(self) -> None:
        if self.c:
            self.f["fmi2FreeInstance"](self.c)
            self.c = None

    def refusals(self) -> list[str]:
        return [m for s, m in self.messages if "is not allowed in the" in m]

    # -- values --------------------------------------------------------------------
    def vrs(self, *names: str):
        return (ctypes.c_uint * len(names))(*[self.vars[n].valueReference for n in names])

    def first(self, type_: str, causality: tuple[str, ...]) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.type == type_ and v.causality in causality][:1]

    def set_real(self, **values: float) -> int:
        return self.call("SetReal", self.vrs(*values), len(values), (ctypes.c_double * len(values))(*values.values()))

    def set_string(self, **values: str) -> int:
        vals = (ctypes.c_char_p * len(values))(*[v.encode() for v in values.values()])
        return self.call("SetString", self.vrs(*values), len(values), vals)

    def get_real(self, *names: str) -> tuple[int, list[float]]:
        out = (ctypes.c_double * len(names))()
        return self.call("GetReal", self.vrs(*names), len(names), out), list(out)

    def get_state(self):
        s = ctypes.c_void_p()
        status = self.call("GetFMUstate", ctypes.byref(s))
        return status, s

    def step(self, h: float = H) -> int:
        status = self.call("DoStep", self.time, h, 1)
        if status == OK:
            self.time += h
        return status


def _instantiated(u: RawUnit) -> None:
    assert u.c, u.messages


def _initialization(u: RawUnit) -> None:
    _instantiated(u)
    if u.md.modelName == "TrajectorySource":  # the sampled path leaves the arm's reach at t ≈ 1.6 s
        assert u.set_string(path="sampled") == OK, u.messages
    assert u.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK, u.messages
    assert u.call("EnterInitializationMode") == OK, u.messages


def _step_complete(u: RawUnit) -> None:
    _initialization(u)
    assert u.call("ExitInitializationMode") == OK, u.messages


def _step_failed(u: RawUnit) -> None:
    """A discarded doStep: a non-finite input (plant, controller), a point out of reach."""
    _step_complete(u)
    model, h = u.md.modelName, H
    if model == "PMArmPlant":
        assert u.set_real(dp_s=1e300) == OK
    elif model == "SlidingModeController":
        assert u.set_real(theta1=math.nan) == OK
    else:
        h = 2.0
    assert u.call("DoStep", 0.0, h, 1) == DISCARD, u.messages


def _terminated(u: RawUnit) -> None:
    _step_complete(u)
    assert u.call("Terminate") == OK, u.messages


def _error(u: RawUnit) -> None:
    """A doStep after a discarded one, with no state restored."""
    _step_failed(u)
    assert u.call("DoStep", 0.0, H, 1) == ERROR


REACH = {
    "instantiated": _instantiated, "initialization": _initialization, "stepComplete": _step_complete,
    "stepFailed": _step_failed, "terminated": _terminated, "error": _error,
}
