"""FMI 2.0 co-simulation slaves on fmpy's raw tier — the one module that imports fmpy.

:class:`FMUSlave` implements the :class:`harness.cosim.slave.Slave` protocol over
``fmpy.fmi2.FMU2Slave``: every FMI call goes through the raw ctypes function with
preallocated value-reference and value arrays (no per-step allocation), and every
status is checked in one place (:meth:`FMUSlave._check`), raised as
:class:`harness.errors.SlaveError` with the instance, the function, the status and
the unit's last log message.

The units' log messages go to Python :mod:`logging`, one logger per instance
(``pmarm.fmu.<instance>``), at the level of their FMI status (ok → INFO, warning and
discard → WARNING, error → ERROR, fatal → CRITICAL), with the simulation time of the
call in the record (``sim_time`` [s], None before the experiment is set up) and the
instance (``instance``). This module never prints: who shows them is the application's
choice (the CLI's ``--log-level``); without one, a NullHandler on ``pmarm`` keeps them quiet.
"""
from __future__ import annotations

import atexit
import hashlib
import io
import logging
import os
import shutil
import tempfile
from collections import deque
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)

from ..archives import check_archive
from ..errors import STATUS_LABELS, FmuError, SlaveError
from .slave import VariableInfo, variable_infos

__all__ = ["FMUSlave", "LOGGER", "model_variables", "read_model_description", "read_fmu_description"]

_OK_OR_WARNING = 1
_FATAL = 4
LOGGER = "pmarm.fmu"  # the units' messages: LOGGER + "." + instance
_LEVELS = {0: logging.INFO, 1: logging.WARNING, 2: logging.WARNING, 3: logging.ERROR, 4: logging.CRITICAL, 5: logging.INFO}
logging.getLogger("pmarm").addHandler(logging.NullHandler())


# One unpacked folder per FMU content and process, removed at exit. A folder is never
# unpacked twice: the units' libraries (and pythonfmu's) do not unload, so a new folder per
# run would map new copies of them and grow the process by ~1 MB a run; and extracting
# into a folder whose library is loaded can crash the process.
_UNPACKED: dict[str, Path] = {}
# An FMU whose folder holds a folder of this name (the build cache's, harness.fmu_cache) is
# unpacked once into it and the copy kept across processes: the Python modules a unit
# bundles are then compiled to bytecode once (__pycache__ beside them), not at every run.
# The copy appears whole (unpacked beside it, then renamed) and is never written again.
KEEP_UNPACKED = ".unpacked"
_KEPT: set[Path] = set()


def _content(fmu: Path) -> tuple[bytes, str]:
    """(bytes, sha256 hex) of ``fmu``, read once per file status and process."""
    st = os.stat(fmu)
    status = (os.path.abspath(fmu), st.st_size, st.st_mtime_ns, st.st_ino)
    if _LAST_READ.get("status") != status:
        data = Path(fmu).read_bytes()
        _LAST_READ.update(status=status, data=data, key=hashlib.sha256(data).hexdigest())
    return _LAST_READ["data"], _LAST_READ["key"]


_LAST_READ: dict = {}


def unpacked(fmu: Path) -> Path:
    """The folder this process unpacked ``fmu`` into (unpacked now if it has none)."""
    data, key = _content(fmu)
    folder = _UNPACKED.get(key)
    if folder is None or not folder.is_dir():
        keep = Path(fmu).parent / KEEP_UNPACKED
        folder = _kept(keep, key, data) if keep.is_dir() else None
        if folder is None:
            folder = Path(tempfile.mkdtemp(prefix="pmarm-fmu-"))
            _extract(data, folder)
        _UNPACKED[key] = folder
    return folder


def _extract(data: bytes, folder: Path) -> None:
    try:
        extract(io.BytesIO(data), str(folder))  # the bytes read once: hashed and unpacked
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)  # nothing left behind on a failed unpack
        raise


def _kept(keep: Path, key: str, data: bytes) -> Path | None:
    """``keep/<key>``, unpacked now if missing; None when ``keep`` cannot be written."""
    folder = keep / key[:32]
    if (folder / "modelDescription.xml").is_file():
        _KEPT.add(folder)
        return folder
    try:
        tmp = Path(tempfile.mkdtemp(prefix=".unpack-", dir=keep))
    except OSError:
        return None
    _extract(data, tmp)
    try:
        os.rename(tmp, folder)  # atomic; fails when another process was first
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / "modelDescription.xml").is_file():
            return None
    _KEPT.add(folder)
    return folder


@atexit.register
def _remove_unpacked() -> None:
    for folder in _UNPACKED.values():
        if folder not in _KEPT:
            shutil.rmtree(folder, ignore_errors=True)


def read_fmu_description(fmu: Path, validate: bool = True):
    """fmpy's ModelDescription of a checked FMU archive; FmuError naming the file otherwise."""
    check_archive(fmu, "modelDescription.xml", error=FmuError)
    try:
        return read_model_description(str(fmu), validate=validate)
    except Exception as exc:  # fmpy raises lxml's, zipfile's or its own errors
        raise FmuError(f"{fmu}: its modelDescription.xml cannot be read ({type(exc).__name__})") from None


def checked_description(fmu: Path):
    """:func:`read_fmu_description` (validated against the FMI schema); for a unit kept
    unpacked (KEEP_UNPACKED) the schema check runs once per content and fmpy version, its
    verdict remembered beside the copy (in a fresh process the check costs ~25 ms: it loads
    the schema)."""
    keep = Path(fmu).parent / KEEP_UNPACKED
    if not keep.is_dir():
        return read_fmu_description(fmu)
    marker = keep / f"{_content(fmu)[1][:32]}.valid"
    stamp = f"valid for fmpy {_fmpy_version()}\n"
    try:
        if marker.read_text() == stamp:
            return read_fmu_description(fmu, validate=False)
    except OSError:
        pass
    md = read_fmu_description(fmu)
    try:
        tmp = marker.with_name(f".{marker.name}.{os.getpid()}")
        tmp.write_text(stamp)
        os.replace(tmp, marker)
    except OSError:
        pass  # not writable: checked again next time
    return md


def _fmpy_version() -> str:
    import fmpy

    return getattr(fmpy, "__version__", "?")


def model_variables(fmu: Path, model_description=None) -> dict[str, VariableInfo]:
    """name → VariableInfo for every variable of the FMU, with feedthrough deps."""
    return variable_infos(model_description or read_fmu_description(fmu))


class FMUSlave:
    """One FMU instance (fmpy raw tier)."""

    def __init__(self, name: str, fmu: Path, unpack_dir: Path | None = None, log_lines: int = 20):
        self.name = name
        self.fmu = Path(fmu)
        self.md = checked_description(self.fmu)
        if self.md.coSimulation is None:
            raise SlaveError(name, "read_model_description", None, f"{self.fmu} has no co-simulation interface")
        self.variables = model_variables(self.fmu, self.md)
        if unpack_dir is None:
            self._dir = unpacked(self.fmu)
        else:
            self._dir = Path(unpack_dir)
            extract(str(self.fmu), str(self._dir))
        self.log: deque[str] = deque(maxlen=log_lines)
        self.logger = logging.getLogger(f"{LOGGER}.{name}")
        self.time: float | None = None  # simulation time of the current call, for the log
        self._own_prefix = f"{self.md.modelName} {name!r}: "  # how our units start a message
        self._fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(self._dir),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        f = self._fmu._functions  # the raw ctypes functions (no fmpy wrapper)
        self._get_real, self._set_real = f["fmi2GetReal"], f["fmi2SetReal"]
        self._get_int, self._set_int = f["fmi2GetInteger"], f["fmi2SetInteger"]
        self._get_bool, self._set_bool = f["fmi2GetBoolean"], f["fmi2SetBoolean"]
        self._do_step = f["fmi2DoStep"]
        self._c = None
        self._fatal = False
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # No fmpy.logging.addLoggerProxy: it keeps ONE process-wide pointer to the last
        # logger it wrapped, so with several instances every message would reach the
        # last one (and a dangling pointer once that slave is gone). Messages arrive as
        # printf formats; ours carry no arguments, so only "%%" needs undoing.

    # -- logging and status ------------------------------------------------------
    def _on_log(self, env, instance, status, category, message) -> None:
        text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
        label = STATUS_LABELS.get(status, str(status))
        self.log.append(f"[{label}] {text}")
        level = _LEVELS.get(status, logging.ERROR)
        if self.logger.isEnabledFor(level):
            shown = text[len(self._own_prefix):] if text.startswith(self._own_prefix) else text
            self.logger.log(level, "%s", shown, extra={
                "instance": self.name, "sim_time": self.time, "fmi_status": label,
                "category": category.decode("utf-8", "replace") if category else "",
            })

    @property
    def last_log(self) -> str:
        for line in reversed(self.log):
            if not line.startswith("[ok]"):
                return line
        return self.log[-1] if self.log else ""

    def _check(self, function: str, status: int, time: float | None = None) -> None:
        if status > _OK_OR_WARNING:
            if status == _FATAL:
                # FMI 2.0: after fmi2Fatal no function of the instance may be called
                # (pythonfmu has dropped it: fmi2Terminate would crash the process)
                self._fatal = True
            raise SlaveError(self.name, function, status, self.last_log, time=time)

    # -- lifecycle ---------------------------------------------------------------
    def instantiate(self, logging_on: bool = True) -> None:
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as exc:
            raise SlaveError(self.name, "fmi2Instantiate", None, self.last_log or str(exc)) from None
        self._c = self._fmu.component

    def setup_experiment(self, start_time: float, stop_time: float | None) -> None:
        self.time = start_time
        f = self._fmu._functions["fmi2SetupExperiment"]
        self._check(
            "fmi2SetupExperiment",
            f(self._c, 0, 0.0, start_time, stop_time is not None, stop_time if stop_time is not None else 0.0),
        )

    def enter_initialization_mode(self) -> None:
        self._check("fmi2EnterInitializationMode", self._fmu._functions["fmi2EnterInitializationMode"](self._c))

    def exit_initialization_mode(self) -> None:
        self._check("fmi2ExitInitializationMode", self._fmu._functions["fmi2ExitInitializationMode"](self._c))

    def do_step(self, t: float, h: float) -> None:
        self.time = t
        status = self._do_step(self._c, t, h, 1)
        if status > _OK_OR_WARNING:
            self._check("fmi2DoStep", status, time=t)
        self.time = t + h

    def terminate(self) -> None:
        if self._c is not None and not self._fatal:
            self._fmu._functions["fmi2Terminate"](self._c)

    def free(self) -> None:
        try:
            if self._c is not None and not self._fatal:
                self._fmu._functions["fmi2FreeInstance"](self._c)
            self._c = None
        finally:
            if not self._fatal:
                self._fmu.freeLibrary()

    # -- values: preallocated ports ---------------------------------------------
    def port(self, names: list[str]) -> "Port":
        """A batch of same-typed variables read/written with one FMI call."""
        return Port(self, names)

    def set_start(self, name: str, value) -> None:
        p = Port(self, [name])
        p.values[0] = value
        p.write()


class Port:
    """Preallocated arrays for one batch of variables of one type."""

    def __init__(self, slave: FMUSlave, names: list[str]):
        types = {slave.variables[n].type for n in names}
        if len(types) != 1:
            raise ValueError(f"a port holds one type, got {types} for {names}")
        self.slave, self.names, self.type = slave, list(names), types.pop()
        n = len(names)
        self.n = n
        self.vr = (fmi2ValueReference * n)(*[slave.variables[x].value_reference for x in names])
        ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean, "Enumeration": fmi2Integer}.get(self.type)
        self._string = self.type == "String"
        if self._string:
            self.values = [""] * n
            return
        self.values = (ctype * n)()
        f = slave._fmu._functions
        key = "Integer" if self.type == "Enumeration" else self.type
        self._get, self._set = f[f"fmi2Get{key}"], f[f"fmi2Set{key}"]
        self._get_name, self._set_name = f"fmi2Get{key}", f"fmi2Set{key}"

    def read(self):
        if self._string:
            self.values[:] = list(self.slave._fmu.getString(list(self.vr)))  # in place: may be shared
            return self.values
        status = self._get(self.slave._c, self.vr, self.n, self.values)
        if status > _OK_OR_WARNING:
            self.slave._check(self._get_name, status)
        return self.values

    def write(self) -> None:
        if self._string:
            try:
                self.slave._fmu.setString(list(self.vr), [str(s) for s in self.values])
            except Exception:
                raise SlaveError(self.slave.name, "fmi2SetString", 3, self.slave.last_log) from None
            return
        status = self._set(self.slave._c, self.vr, self.n, self.values)
        if status > _OK_OR_WARNING:
            self.slave._check(self._set_name, status)
