"""Calls a unit refuses in any state (raw ctypes host, tests/fmi2_raw.py): what
fmi2Instantiate refuses, FMU states that are not the instance's, communication points
that go back or skip, out-of-range values, a doStep too long to compute, and a failed
initialization that says fmi2Error and nothing fatal. Each row: the status, one message
saying why, the process alive and (where the standard allows) the instance usable.
"""
from __future__ import annotations

import ctypes
import time

import pytest
from fmpy import extract
from fmpy.fmi2 import fmi2ModelExchange

from fmi2_raw import ERROR, H, OK, REACH, RawUnit

pytestmark = pytest.mark.integration

MODELS = ("PMArmPlant", "SlidingModeController", "TrajectorySource")


@pytest.fixture(scope="module")
def unpacked(built_fmus, tmp_path_factory):
    root = tmp_path_factory.mktemp("unit_calls")
    return {m: extract(str(built_fmus[m]), str(root / m)) for m in MODELS}


def _unit(built_fmus, unpacked, model, **kw):
    return RawUnit(built_fmus[model], unpacked[model], **kw)


# -- fmi2Instantiate ----------------------------------------------------------------------
INSTANTIATE = {  # case: (keyword arguments of RawUnit.instantiate, what the message says)
    "model exchange": (dict(kind=fmi2ModelExchange), "co-simulation only"),
    "wrong GUID": (dict(guid="00000000-0000-5000-8000-000000000000"), "GUID '00000000"),
    "another unit's GUID": (dict(guid="other"), "this FMU's GUID is"),
    "no such folder": (dict(location="file:///nonexistent/pmarm/resources"), "no such folder"),
    "not a file URI": (dict(location="http://example.org/resources"), "not a file URI"),
    "not the resources": (dict(location="file:///tmp"), "has no slavemodule.txt"),
}


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", INSTANTIATE)
def test_instantiate_refuses_with_a_message(built_fmus, unpacked, model, case):
    kwargs, says = INSTANTIATE[case]
    if case == "another unit's GUID":
        other = next(m for m in MODELS if m != model)
        kwargs = dict(guid=RawUnit(built_fmus[other], unpacked[other], instantiate=False).md.guid)
    u = _unit(built_fmus, unpacked, model, instantiate=False)
    assert not u.instantiate(**kwargs)  # NULL, and the process is alive
    assert any(says in m for _, m in u.messages), u.messages
    assert u.instantiate()  # the right call still works
    u.free()


# -- FMU states ---------------------------------------------------------------------------
def test_a_freed_state_is_null_and_refused(built_fmus, unpacked):
    u = _unit(built_fmus, unpacked, "PMArmPlant")
    REACH["stepComplete"](u)
    status, s = u.get_state()
    stale = ctypes.c_void_p(s.value)
    assert status == OK and s.value
    assert u.call("FreeFMUstate", ctypes.byref(s)) == OK and s.value is None  # FMI 2.0: set to NULL
    assert u.call("FreeFMUstate", ctypes.byref(s)) == OK  # a NULL state is ignored
    for call, args in (("SetFMUstate", (stale,)), ("FreeFMUstate", (ctypes.byref(stale),)),
                       ("SerializedFMUstateSize", (stale, ctypes.byref(ctypes.c_size_t())))):
        assert u.call(call, *args) == ERROR, call
        assert "is not a live FMU state of this instance" in u.messages[-1][1]
    assert u.step() == OK  # still usable
    u.free()


def test_another_instances_state_is_refused(built_fmus, unpacked):
    a, b = (_unit(built_fmus, unpacked, "PMArmPlant") for _ in range(2))
    for u in (a, b):
        REACH["stepComplete"](u)
    status, s = a.get_state()
    assert b.call("SetFMUstate", s) == ERROR and "another instance's" in b.messages[-1][1]
    assert a.call("SetFMUstate", s) == OK
    a.free()
    b.free()


def test_serialized_bytes_of_something_else_are_refused(built_fmus, unpacked):
    u = _unit(built_fmus, unpacked, "SlidingModeController")
    REACH["stepComplete"](u)
    fresh = ctypes.c_void_p()
    for data in (b"", b"{}", b"pmst\x01\x04\x00\x00not json"):
        assert u.call("DeSerializeFMUstate", data, len(data), ctypes.byref(fresh)) == ERROR, data
        assert fresh.value is None
    assert u.step() == OK
    u.free()


def test_a_restored_state_brings_back_its_calling_sequence_state(built_fmus, unpacked):
    """A state taken before exitInitializationMode, set after a step: initialization mode again."""
    u = _unit(built_fmus, unpacked, "PMArmPlant")
    REACH["initialization"](u)
    _, early = u.get_state()
    assert u.call("ExitInitializationMode") == OK and u.step() == OK
    assert u.call("SetFMUstate", early) == OK
    assert u.call("DoStep", 0.0, H, 1) == ERROR and "initialization mode" in u.messages[-1][1]
    assert u.call("ExitInitializationMode") == OK
    u.free()


# -- communication points -----------------------------------------------------------------
POINTS = {  # case: (doStep times after one step 0 -> H, from which the bad one)
    "backwards": 0.0,
    "skips ahead": 3 * H,
    "far away": 1e6,
}


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", POINTS)
def test_a_communication_point_that_is_not_the_end_of_the_last_step(built_fmus, unpacked, model, case):
    u = _unit(built_fmus, unpacked, model)
    REACH["stepComplete"](u)
    assert u.step() == OK
    status = u.call("DoStep", POINTS[case], H, 1)
    assert status == ERROR
    assert "currentCommunicationPoint must be the end of the previous step" in u.messages[-1][1]
    assert u.step() == OK  # from the right point the unit goes on
    u.free()


def test_the_first_step_starts_at_the_start_time(built_fmus, unpacked):
    u = _unit(built_fmus, unpacked, "TrajectorySource")
    REACH["stepComplete"](u)
    assert u.call("DoStep", 0.5, H, 1) == ERROR and "the unit is at t = 0 s" in u.messages[-1][1]
    u.free()


# -- values out of range ------------------------------------------------------------------
RANGES = {  # case: (model, FMI type, parameter, value, what the message says)
    "integer below min": ("PMArmPlant", "Integer", "n_s", 0, "must lie in [1, inf]"),
    "real below min": ("PMArmPlant", "Real", "m1", -1.0, "m1 must lie in [0, inf] kg"),
    "real not finite": ("SlidingModeController", "Real", "mu1", float("nan"), "mu1 must be a finite number"),
    "string not a choice": ("TrajectorySource", "String", "path", "zigzag", "path must be one of"),
    "substeps zero": ("PMArmPlant", "Integer", "substeps", 0, "substeps must lie in [1, inf]"),
}


@pytest.mark.parametrize("case", RANGES)
def test_a_set_call_out_of_range_is_refused_and_nothing_set(built_fmus, unpacked, case):
    model, kind, name, value, says = RANGES[case]
    u = _unit(built_fmus, unpacked, model)
    REACH["instantiated"](u)
    ctype = {"Integer": ctypes.c_int, "Real": ctypes.c_double, "String": ctypes.c_char_p}[kind]
    raw = value.encode() if kind == "String" else value
    assert u.call(f"Set{kind}", u.vrs(name), 1, (ctype * 1)(raw)) == ERROR
    assert says in u.messages[-1][1], u.messages
    REACH["stepComplete"](u)  # the start values still hold: the unit initializes
    u.free()


# -- work without bound, failed initialization ----------------------------------------------
@pytest.mark.parametrize("h,max_internal_step", [(1e9, None), (1e6, 1e-3), (20.0, 1e-5)])
def test_a_doStep_beyond_the_rk4_bound_is_refused_promptly(built_fmus, unpacked, h, max_internal_step):
    u = _unit(built_fmus, unpacked, "PMArmPlant")
    if max_internal_step is not None:
        assert u.set_real(max_internal_step=max_internal_step) == OK
    REACH["stepComplete"](u)
    start = time.perf_counter()
    assert u.call("DoStep", 0.0, h, 1) == ERROR
    assert time.perf_counter() - start < 1.0
    assert "RK4 steps" in u.messages[-1][1] and "use shorter communication steps" in u.messages[-1][1]
    assert u.step() == OK
    u.free()


def test_a_failed_initialization_is_an_error_and_nothing_fatal(built_fmus, unpacked):
    """The sampled path is out of reach at t = 2.5 s: fmi2Error, the error state, no [FATAL]."""
    u = _unit(built_fmus, unpacked, "TrajectorySource")
    assert u.set_string(path="sampled") == OK
    assert u.set_real(time_offset=2.5) == OK
    assert u.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK
    assert u.call("EnterInitializationMode") == OK
    assert u.call("ExitInitializationMode") == ERROR
    assert any("initialization at t = 0 s failed" in m and "out of reach" in m for _, m in u.messages)
    assert not [m for s, m in u.messages if s == 4 or "FATAL" in m.upper()], u.messages
    assert u.call("DoStep", 0.0, H, 1) == ERROR and "in the error state" in u.messages[-1][1]
    assert u.call("Reset") == OK  # the error state allows a reset: instantiated again
    assert u.call("SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK
    u.free()
