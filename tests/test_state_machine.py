"""The FMI 2.0 co-simulation calling sequence (section 4.2.4) in the three units, through a
raw ctypes host (tests/fmi2_raw.py) so that illegal calls reach them.

One row per (state, call) of the standard's table: the units are driven into each state
they can be in (instantiated, initialization mode, stepComplete, stepFailed, terminated,
error; stepInProgress and stepCanceled need an asynchronous doStep, which they do not
have, and nothing of theirs is fatal for the process), then every co-simulation call is
made once. A call the table does not allow answers fmi2Error with one message naming the
state, and the instance is unchanged (a probe legal in that state still succeeds); an
allowed call gets the status the standard gives it.
"""
from __future__ import annotations

import ctypes
import math

import pytest
from fmpy import extract

from fmi2_raw import DISCARD, ERROR, H, OK, REACH, STATES, RawUnit

pytestmark = pytest.mark.integration

MODELS = ("PMArmPlant", "SlidingModeController", "TrajectorySource")
ALL = frozenset(STATES)
GET = ALL - {"instantiated"}
SET = frozenset({"instantiated", "initialization", "stepComplete"})
STATUS = frozenset({"stepComplete", "stepFailed", "terminated"})
# The standard's table, restricted to the states above: call -> states where it is allowed
TABLE: dict[str, frozenset] = {
    "SetDebugLogging": ALL,
    "SetupExperiment": frozenset({"instantiated"}),
    "EnterInitializationMode": frozenset({"instantiated"}),
    "ExitInitializationMode": frozenset({"initialization"}),
    "Terminate": frozenset({"stepComplete", "stepFailed"}),
    "Reset": ALL,
    **{f"Get{t}": GET for t in ("Real", "Integer", "Boolean", "String")},
    **{f"Set{t}": SET for t in ("Real", "Integer", "Boolean", "String")},
    **{f: ALL for f in ("GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializedFMUstateSize",
                        "SerializeFMUstate", "DeSerializeFMUstate")},
    "GetDirectionalDerivative": GET,
    "SetRealInputDerivatives": SET,
    "GetRealOutputDerivatives": frozenset({"stepComplete", "stepFailed", "terminated", "error"}),
    "DoStep": frozenset({"stepComplete"}),
    "CancelStep": frozenset(),  # stepInProgress only
    **{f"Get{k}Status": STATUS for k in ("", "Real", "Integer", "Boolean", "String")},
    "FreeInstance": ALL,
}
# What an allowed call answers when it is not fmi2OK (capabilities the units do not have)
NOT_OK = {
    "GetDirectionalDerivative": ERROR,  # providesDirectionalDerivative="false"
    "SetRealInputDerivatives": ERROR,  # canInterpolateInputs="false"
    "GetRealOutputDerivatives": ERROR,  # maxOutputDerivativeOrder="0"
    "GetStatus": DISCARD, "GetIntegerStatus": DISCARD, "GetStringStatus": DISCARD,  # no such status
}
CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int, "String": ctypes.c_char_p}


def _getter(kind: str):
    def call(u: RawUnit):
        names = u.first(kind, ("output", "parameter", "input", "calculatedParameter"))
        out = (CTYPES[kind] * max(1, len(names)))()
        status = u.call(f"Get{kind}", u.vrs(*names), len(names), out)
        return status, list(out)
    return call


def _setter(kind: str):
    def call(u: RawUnit):
        names = u.first(kind, ("input",))  # an input may be set in every state that allows it
        values = (CTYPES[kind] * max(1, len(names)))()
        return u.call(f"Set{kind}", u.vrs(*names), len(names), values), None
    return call


def _with_state(what):
    def call(u: RawUnit):
        status, s = u.get_state()
        assert status == OK, u.messages
        return what(u, s)
    return call


def _serialized(u: RawUnit, s) -> bytes:
    size = ctypes.c_size_t()
    assert u.call("SerializedFMUstateSize", s, ctypes.byref(size)) == OK
    buf = (ctypes.c_char * size.value)()
    assert u.call("SerializeFMUstate", s, buf, size.value) == OK
    return bytes(buf)


def _deserialize(u: RawUnit, s):
    data = _serialized(u, s)
    fresh = ctypes.c_void_p()
    return u.call("DeSerializeFMUstate", data, len(data), ctypes.byref(fresh)), fresh


def _free_state(u: RawUnit, s):
    status = u.call("FreeFMUstate", ctypes.byref(s))
    return status, s.value  # FMI 2.0: the pointer is NULL afterwards


def _free_instance(u: RawUnit):
    u.f["fmi2FreeInstance"](u.c)
    u.c = None
    return OK, None


def _status(kind: str, which: int, ctype):
    def call(u: RawUnit):
        value = ctype()
        return u.call(f"Get{kind}Status", which, ctypes.byref(value)), value.value
    return call


def _size(u: RawUnit, s):
    size = ctypes.c_size_t()
    return u.call("SerializedFMUstateSize", s, ctypes.byref(size)), size.value


def _serialize(u: RawUnit, s):
    size = ctypes.c_size_t()
    u.call("SerializedFMUstateSize", s, ctypes.byref(size))
    buf = (ctypes.c_char * size.value)()
    return u.call("SerializeFMUstate", s, buf, size.value), bytes(buf[:4])


def _one_real(u: RawUnit, name: str):
    vr, v, order = u.vrs(*u.first("Real", ("output",))), (ctypes.c_double * 1)(), (ctypes.c_int * 1)(1)
    if name == "GetDirectionalDerivative":
        return u.call(name, vr, 1, vr, 1, (ctypes.c_double * 1)(1.0), v), None
    return u.call(name, vr, 1, order, v), None


CALLS = {
    "SetDebugLogging": lambda u: (u.call("SetDebugLogging", 1, 0, None), None),
    "SetupExperiment": lambda u: (u.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0), None),
    "EnterInitializationMode": lambda u: (u.call("EnterInitializationMode"), None),
    "ExitInitializationMode": lambda u: (u.call("ExitInitializationMode"), None),
    "Terminate": lambda u: (u.call("Terminate"), None),
    "Reset": lambda u: (u.call("Reset"), None),
    **{f"Get{t}": _getter(t) for t in ("Real", "Integer", "Boolean", "String")},
    **{f"Set{t}": _setter(t) for t in ("Real", "Integer", "Boolean", "String")},
    "GetFMUstate": lambda u: u.get_state(),
    "SetFMUstate": _with_state(lambda u, s: (u.call("SetFMUstate", s), None)),
    "FreeFMUstate": _with_state(_free_state),
    "SerializedFMUstateSize": _with_state(_size),
    "SerializeFMUstate": _with_state(_serialize),
    "DeSerializeFMUstate": _with_state(_deserialize),
    "GetDirectionalDerivative": lambda u: _one_real(u, "GetDirectionalDerivative"),
    "SetRealInputDerivatives": lambda u: (u.call("SetRealInputDerivatives", None, 0, None, None), None),
    "GetRealOutputDerivatives": lambda u: _one_real(u, "GetRealOutputDerivatives"),
    "DoStep": lambda u: (u.call("DoStep", u.time, H, 1), None),
    "CancelStep": lambda u: (u.call("CancelStep"), None),
    "GetStatus": _status("", 0, ctypes.c_int),  # fmi2DoStepStatus
    "GetRealStatus": _status("Real", 2, ctypes.c_double),  # fmi2LastSuccessfulTime
    "GetIntegerStatus": _status("Integer", 0, ctypes.c_int),
    "GetBooleanStatus": _status("Boolean", 3, ctypes.c_int),  # fmi2Terminated
    "GetStringStatus": _status("String", 1, ctypes.c_char_p),  # fmi2PendingStatus
    "FreeInstance": _free_instance,
}
assert set(CALLS) == set(TABLE)

# A call legal in each state that shows the instance still works there
PROBES = {
    "instantiated": lambda u: u.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK,
    "initialization": lambda u: _getter("Real")(u)[0] == OK,
    "stepComplete": lambda u: u.call("DoStep", u.time, H, 1) == OK,
    "stepFailed": lambda u: _status("Real", 2, ctypes.c_double)(u)[0] == OK,
    "terminated": lambda u: _getter("Real")(u)[0] == OK,
    "error": lambda u: u.call("SetDebugLogging", 0, 0, None) == OK and _getter("Real")(u)[0] == ERROR,
}
ROWS = [(state, call) for call in TABLE for state in STATES]


@pytest.fixture(scope="module")
def unpacked(built_fmus, tmp_path_factory):
    root = tmp_path_factory.mktemp("state_machine")
    return {m: extract(str(built_fmus[m]), str(root / m)) for m in MODELS}


def _expected(state: str, call: str) -> int:
    if call.startswith("Get") and call[3:] in CTYPES and state == "error":
        return ERROR  # the values of an instance in the error state are undefined
    return NOT_OK.get(call, OK)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("state,call", ROWS, ids=[f"{s}-{c}" for s, c in ROWS])
def test_every_call_in_every_state(built_fmus, unpacked, model, state, call):
    u = RawUnit(built_fmus[model], unpacked[model])
    try:
        REACH[state](u)
        before = len(u.messages)
        status, value = CALLS[call](u)
        said = [m for _, m in u.messages[before:]]
        refused = [m for m in said if "is not allowed in the" in m]
        if state == "stepFailed" and call == "DoStep":  # the master went on past a discarded step
            assert status == ERROR and any("was discarded and the master went on" in m for m in said)
            assert PROBES["error"](u), u.messages
        elif state in TABLE[call]:
            assert not refused, refused
            assert status == _expected(state, call), said
            if call == "FreeFMUstate":
                assert value is None  # the caller's pointer is NULL
            if call == "GetReal" and state == "error":
                assert all(math.isnan(v) for v in value)
        else:
            assert status == ERROR
            assert len(refused) == 1 and f"in the {_STATE_TEXT[state]} state" in refused[0], said
            assert PROBES[state](u), u.messages  # refused, the instance unchanged
    finally:
        u.free()


_STATE_TEXT = {"initialization": "initialization mode"} | {s: s for s in STATES if s != "initialization"}


def table_markdown() -> str:
    """The implemented table as Markdown (state x call -> status), for the docs and reports."""
    head = "| call | " + " | ".join(STATES) + " |\n|---|" + "---|" * len(STATES) + "\n"
    names = {OK: "OK", DISCARD: "Discard", ERROR: "Error"}
    rows = []
    for call in TABLE:
        cells = []
        for s in STATES:
            if s == "stepFailed" and call == "DoStep":
                cells.append("Error → error")
            elif s in TABLE[call]:
                cells.append(names[_expected(s, call)])
            else:
                cells.append("**Error** (refused)")
        rows.append(f"| fmi2{call} | " + " | ".join(cells) + " |")
    return head + "\n".join(rows) + "\n"


# -- the closed-loop FMU (fmu-manipulation-toolbox's container behind the shim's guard) ------
CONTAINER_STATES = ("instantiated", "initialization", "stepComplete", "terminated")  # no discard, no error reachable
CONTAINER_ROWS = [(state, call) for call in TABLE for state in CONTAINER_STATES]
STATE_CALLS = {"GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializedFMUstateSize", "SerializeFMUstate",
               "DeSerializeFMUstate"}  # canGetAndSetFMUstate="false" in the container


@pytest.fixture(scope="module")
def container_fmu(built_fmus, tmp_path_factory):
    from pathlib import Path

    from harness import container

    if container.available():
        pytest.skip(container.available())
    from harness.scenario import load_scenario

    loop = load_scenario(path_kind="circle", coefficients="set1").closed_loop()
    out = tmp_path_factory.mktemp("container")
    fmu = container.build_closed_loop(loop, out, fmu_dir=Path(built_fmus["PMArmPlant"]).parent).path
    return fmu, extract(str(fmu), str(out / "unpacked"))


@pytest.mark.parametrize("state,call", CONTAINER_ROWS, ids=[f"{s}-{c}" for s, c in CONTAINER_ROWS])
def test_the_closed_loop_fmu_in_every_state(container_fmu, state, call):
    u = RawUnit(*container_fmu)
    try:
        REACH[state](u)
        before = len(u.messages)
        if call in STATE_CALLS and call != "GetFMUstate":
            status = u.call(call, *_NO_STATE[call])  # no state can be taken: a NULL one
        else:
            status, _ = CALLS[call](u)
        refused = [m for _, m in u.messages[before:] if "is not allowed in the" in m]
        if state in TABLE[call]:
            assert not refused, refused
            assert status == (ERROR if call in STATE_CALLS else _expected(state, call))
        else:
            assert status == ERROR and len(refused) == 1, u.messages[before:]
            assert PROBES[state](u), u.messages
    finally:
        u.free()


_NO_STATE = {
    "SetFMUstate": (None,), "FreeFMUstate": (None,), "SerializedFMUstateSize": (None, ctypes.byref(ctypes.c_size_t())),
    "SerializeFMUstate": (None, None, 0), "DeSerializeFMUstate": (b"", 0, ctypes.byref(ctypes.c_void_p())),
}


def test_the_closed_loop_fmu_checks_the_guid_and_its_resources(container_fmu):
    u = RawUnit(*container_fmu, instantiate=False)
    assert not u.instantiate(guid="d2a720aa-0704-4058-b07f-43c2696394ca")
    assert not u.instantiate(location="file:///nonexistent/resources")
    assert any("GUID" in m for _, m in u.messages) and any("no such folder" in m for _, m in u.messages)
    assert u.instantiate()
    u.free()
