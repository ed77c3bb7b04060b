"""Value access and call failures of the pmarm units, for fmus._slave (standard library only).

Values. pythonfmu 0.7's generic ``get_real``/``set_real``/... look every value reference up
in ``self.vars`` and call one Python lambda per value. :class:`ValueAccess` answers them
from tables built once per class, ``vr -> (source, name)`` for each FMI type, where the
source is the parameter dict, the input dict or the output cache (the unit's outputs,
computed once per step by ``_evaluate`` and kept until an input, a parameter or the
time changes). Same values, same types (``float``/``int``/``bool``/``str`` as pythonfmu
converts them), same variables.

Failures. A call that the unit refuses (an unknown value reference, a variable of another
type, setting an output or a fixed parameter, a state buffer that is not the unit's)
must return fmi2Error and leave the instance usable. pythonfmu 0.7 knows only two
outcomes: a normal return (fmi2OK) or an exception, which becomes fmi2Fatal after it has
released the instance's Python objects. So a refused call returns normally (with
placeholder values where pythonfmu reads some) and tells the native shim
(fmus/native/pmarm_shim.c) through ``pmarm_shim_call_failed``, which makes the shim
answer that one call with fmi2Error. Without the shim (the library cannot be found) the
refusal raises :class:`CallRefused` instead: fmi2Fatal, as before.
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import os
import re
import sys
from typing import Any, Callable

__all__ = ["CallRefused", "ValueAccess", "description_problem", "input_names", "report_refusal",
           "report_refusal_to_all", "shim_reporter", "value_tables"]

_OUTPUT, _STATE, _PARAMETER, _INPUT = "output", "state", "parameter", "input"
_COERCE: dict[str, Callable[[Any], Any]] = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
_PLACEHOLDER = {"Real": math.nan, "Integer": 0, "Boolean": False, "String": ""}
_SHIM_SYMBOL = "pmarm_shim_call_failed"
# shim library path -> its reporting function (None: no shim there); every copy loaded here
_REPORTERS: dict[str, Any] = {}


class CallRefused(ValueError):
    """A refused FMI call in an FMU without the native shim (pythonfmu: fmi2Fatal)."""


def shim_reporter(resources: str | None, model_identifier: str, platform: str = "linux64"):
    """The shim's ``pmarm_shim_call_failed`` of the FMU unpacked around ``resources``, or None
    (``platform``: the binaries folder, "x86_64-linux" for an FMI 3.0 unit)."""
    if not resources or not sys.platform.startswith("linux"):
        return None
    path = os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries", platform, model_identifier + ".so")
    if path not in _REPORTERS:
        report = None
        if os.path.isfile(path):
            try:
                report = getattr(ctypes.CDLL(path), _SHIM_SYMBOL)  # the host loaded it: the same handle
            except (OSError, AttributeError):  # not loadable here, or pythonfmu's library (no shim)
                report = None
            else:
                report.argtypes, report.restype = [ctypes.c_char_p], None
        _REPORTERS[path] = report
    return _REPORTERS[path]


GUID_PLACEHOLDER = "00000000-0000-0000-0000-000000000000"  # the GUID while the build hashes the content
_GUID = re.compile(rb'guid="[^"]*"')


def description_digest(xml: bytes) -> str:
    """sha256 of a modelDescription.xml with its GUID replaced by the placeholder."""
    return hashlib.sha256(_GUID.sub(f'guid="{GUID_PLACEHOLDER}"'.encode(), xml, count=1)).hexdigest()


def description_problem(resources: str | None, model_identifier: str) -> str | None:
    """Why the modelDescription.xml beside ``resources`` is not the one the unit was built
    with (its digest, recorded by the build in the shim's marker), or None (also when
    either file is absent: nothing to compare)."""
    if not resources:
        return None
    root = os.path.dirname(os.path.abspath(resources))
    marker = os.path.join(root, "binaries", "linux64", "pmarm_shim.txt")
    try:
        with open(marker, encoding="utf-8") as f:
            recorded = next((line.split("=", 1)[1].strip() for line in f if line.startswith("description_sha256=")), None)
        with open(os.path.join(root, "modelDescription.xml"), "rb") as f:
            xml = f.read()
    except OSError:
        return None
    if recorded is None or description_digest(xml) == recorded:
        return None
    return (f"{model_identifier}: the modelDescription.xml in {root} is not the one this unit was built with "
            "(changed after the build: its variables and value references cannot be trusted); refused")


def report_refusal(reporter, message: str | None) -> None:
    """Make the shim answer the current call with fmi2Error; ``message`` (if given) is
    logged by the shim (for calls without an instance, where the unit cannot log)."""
    if reporter is None:
        raise CallRefused(message or "the call was refused")
    reporter(None if message is None else message.replace("%", "%%").encode("utf-8", "replace"))


def report_refusal_to_all(message: str) -> bool:
    """For a call with no instance known (fmi2DeSerializeFMUstate): every shim loaded in
    this process is told (each clears the flag before the calls it forwards, so only the
    one forwarding this call answers fmi2Error). False when there is no shim."""
    reporters = [r for r in _REPORTERS.values() if r is not None]
    for r in reporters:
        report_refusal(r, message)
    return bool(reporters)


def input_names(tables: dict[str, dict[int, tuple[str, str]]]) -> dict[str, dict[int, str]]:
    return {t: {vr: name for vr, (source, name) in table.items() if source == _INPUT} for t, table in tables.items()}


def value_tables(variables, state_outputs=frozenset()) -> dict[str, dict[int, tuple[str, str]]]:
    """{FMI type: {value reference: (source, name)}} for variables registered in order;
    ``state_outputs`` are served from the state cache (outputs without direct feedthrough)."""
    tables: dict[str, dict[int, tuple[str, str]]] = {t: {} for t in _COERCE}
    for vr, v in enumerate(variables):
        if v.causality in (_PARAMETER, _INPUT):
            source = v.causality
        else:
            source = _STATE if v.name in state_outputs else _OUTPUT
        tables[v.type][vr] = (source, v.name)
    return tables


class ValueAccess:
    """get_*/set_* of pythonfmu's Fmi2Slave over ``_tables`` (see the module docstring).

    The host class provides ``params``, ``inputs``, ``_outputs`` (the cache, None when
    stale), ``_current_outputs()`` and ``_current_state_outputs()`` (the outputs without
    direct feedthrough, kept when an input is set), ``_invalidate()``,
    ``_set_parameter_value(name, type, value)``, ``_parameter_problem(name, type, value)`` (why
    a value cannot be that parameter, or None) and ``_refuse(message)``.
    """

    _tables: dict[str, dict[int, tuple[str, str]]]
    _input_names: dict[str, dict[int, str]]  # the inputs of _tables: {type: {vr: name}}

    def get_real(self, vrs):
        return self._get(vrs, "Real")

    def get_integer(self, vrs):
        return self._get(vrs, "Integer")

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean")

    def get_string(self, vrs):
        return self._get(vrs, "String")

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set(vrs, values, "String")

    def _get(self, vrs, fmi_type: str) -> list:
        table, coerce = self._tables[fmi_type], _COERCE[fmi_type]
        out = state = None
        values = []
        for vr in vrs:
            entry = table.get(vr)
            if entry is None:
                self._refuse(f"get{fmi_type}: {self._not_a(vr, fmi_type)}")
                return [_PLACEHOLDER[fmi_type]] * len(vrs)  # pythonfmu reads len(vrs) values
            source, name = entry
            if source is _OUTPUT:
                if out is None:
                    out = self._current_outputs()
                values.append(coerce(out[name]) if out else _PLACEHOLDER[fmi_type])
            elif source is _STATE:
                if state is None:
                    state = self._current_state_outputs()
                values.append(coerce(state[name]) if state else _PLACEHOLDER[fmi_type])
            elif source is _INPUT:
                values.append(coerce(self.inputs[name]))
            else:
                values.append(coerce(self.params[name]))
        return values

    def _set(self, vrs, values, fmi_type: str) -> None:
        names = self._input_names[fmi_type]
        if len(vrs) == len(values):  # the common call: inputs only
            for vr in vrs:
                if vr not in names:
                    break
            else:
                inputs = self.inputs
                for vr, value in zip(vrs, values):
                    inputs[names[vr]] = float(value)
                self._outputs = None
                return None
        table = self._tables[fmi_type]
        entries = []
        for vr in vrs:
            entry = table.get(vr)
            if entry is None:
                return self._refuse(f"set{fmi_type}: {self._not_a(vr, fmi_type)}")
            if entry[0] is _OUTPUT or entry[0] is _STATE:
                return self._refuse(f"set{fmi_type}: {entry[1]} (valueReference {vr}) is not an input or a "
                                    "parameter: it cannot be set")
            if entry[0] is _PARAMETER and self.initialized:
                return self._refuse(f"set{fmi_type}: parameter {entry[1]} is fixed: it can only be set before "
                                    "exitInitializationMode")
            entries.append(entry)
        if len(values) != len(entries):
            return self._refuse(f"set{fmi_type}: {len(entries)} value references but {len(values)} values")
        for (source, name), value in zip(entries, values):
            problem = self._parameter_problem(name, fmi_type, value) if source is _PARAMETER else None
            if problem:
                return self._refuse(f"set{fmi_type}: {problem}; refused, nothing was set")
        for (source, name), value in zip(entries, values):
            if source is _INPUT:
                self.inputs[name] = float(value)
            else:
                self._set_parameter_value(name, fmi_type, value)
        self._invalidate()

    def _not_a(self, vr, fmi_type: str) -> str:
        known = sorted(self._tables[fmi_type])
        span = f"{known[0]}…{known[-1]}" if known else "none"
        for other, table in self._tables.items():
            if vr in table:
                return f"valueReference {vr} is {table[vr][1]}, a {other} variable, not a {fmi_type} one"
        return f"valueReference {vr!r} is not a variable of {self.modelName} ({fmi_type} value references: {span})"
