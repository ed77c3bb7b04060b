"""The built FMUs under stress: no memory kept per instance, any step integrated, refused calls.

pythonfmu 0.7 executes the unit's entry module again at every fmi2Instantiate, keeps
every class that execution binds (with its MRO list) and inserts the resources folder
into sys.path each time; the entry modules bind nothing (fmus._slave.pythonfmu_entry)
and the slave drops the duplicate sys.path entry. Checked here by counting (cheap) and
by the resident set size over 1000 life cycles (slow).
"""
from __future__ import annotations

import gc
import sys

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from memory import fmu_life_cycle, fmu_slave

MODELS = ("PMArmPlant", "SlidingModeController", "TrajectorySource")


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_an_instance_leaves_no_class_copy_and_no_sys_path_entry(built_fmus, tmp_path, model):
    def classes() -> list:
        gc.collect()
        return [o for o in gc.get_objects()
                if isinstance(o, type) and o.__name__ == model and o.__module__.startswith("_pmarm_")]

    cycle = fmu_life_cycle(built_fmus[model], tmp_path / model)
    cycle()
    path_length, before = len(sys.path), classes()
    for _ in range(20):
        cycle()
    # the unit's (private) adapter class, not one copy per fmi2Instantiate (other tests of this
    # process may have loaded the same unit from other folders: count what these cycles add)
    assert before and len(classes()) == len(before), (before, classes())
    assert len(sys.path) == path_length


_LEAK_SCRIPT = r"""
import json, sys, tempfile
sys.path.insert(0, sys.argv[2])
from tests.memory import fmu_life_cycle, rss_growth_per_call
cycle = fmu_life_cycle(sys.argv[1], tempfile.mkdtemp())
print(json.dumps(rss_growth_per_call(cycle, n=1000, warmup=300)))
"""


@pytest.mark.timeout(900)  # a child of up to 600 s
@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_a_thousand_life_cycles_keep_the_memory_flat(built_fmus, model):
    """In a fresh interpreter (the test session's own allocations would blur the slope).
    A unit that kept a copy of its class per instance (fmus._slave.pythonfmu_entry) grows
    by 13-23 KiB per cycle; measured here: 0.1-0.2 KiB."""
    import json
    import subprocess
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", _LEAK_SCRIPT, str(built_fmus[model]), str(root)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    per_cycle = json.loads(proc.stdout.strip().splitlines()[-1])
    assert per_cycle <= 1024, f"{model}: {per_cycle / 1024:.2f} KiB per life cycle"


# -- the plant integrates any communication step accurately ----------------------------------

def _plant_theta_after(fmu: FMU2Slave, md, steps: list[float], start: dict) -> list[float]:
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr[n] for n in start], list(start.values()))
        fmu.exitInitializationMode()
        t = 0.0
        for k, h in enumerate(steps):
            fmu.doStep(t, h)
            t = sum(steps[: k + 1])
        return fmu.getReal([vr["theta1"], vr["theta2"]])
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.integration
def test_one_long_plant_step_equals_the_short_steps_and_the_converged_answer(built_fmus, tmp_path):
    from fmus.parameters import PLANT_PARAMETERS, plant_from
    from pmarm_models.actuation import INITIAL_DIRECTION, update_direction

    start = {"theta1_0": 0.2, "theta2_0": 1.3, "dp_s": 30.0, "dp_e": -20.0}  # substeps = 1 (default)
    md = read_model_description(str(built_fmus["PMArmPlant"]))
    fmu = fmu_slave(built_fmus["PMArmPlant"], tmp_path / md.modelName)
    one = _plant_theta_after(fmu, md, [1.0], start)
    hundred = _plant_theta_after(fmu, md, [0.01] * 100, start)
    assert one == pytest.approx(hundred, abs=1e-6)
    # the converged answer, in-process: RK4 with steps of 1e-4 s
    dp = (start["dp_s"], start["dp_e"])
    model = plant_from({p.name: p.default for p in PLANT_PARAMETERS.values()})[0]
    converged = model.step((0.2, 1.3, 0.0, 0.0), dp, update_direction((0.0, 0.0), dp, INITIAL_DIRECTION),
                                  1.0, 10_000)
    assert one == pytest.approx(converged[:2], abs=1e-5)


# -- a refused call answers fmi2Error and the instance stays usable ---------------------------

def _logged_unit(fmu_path, tmp_path, model):
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)

    md = read_model_description(str(fmu_path))
    fmu = fmu_slave(fmu_path, tmp_path / md.modelName)
    log: list[str] = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append((status, msg.decode())))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=cb, loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu._pmarm_callbacks = cb  # kept alive with the instance
    return fmu, md, log


def _state_bytes(fmu) -> bytes:
    state = fmu.getFMUstate()
    blob = bytes(fmu.serializeFMUstate(state))
    fmu.freeFMUstate(state)
    return blob


HEADER = 8  # the shim's header of a serialized state (the calling-sequence state), then the unit's JSON


def _foreign(blob: bytes) -> bytes:
    import json
    d = json.loads(blob[HEADER:])
    d["model"] = "SomeOtherModel"
    return blob[:HEADER] + json.dumps(d).encode()


def _refusals(md):
    """(label, call(fmu, vr, good state bytes), expected words in the message)."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    output = next(v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real")
    param = next(v.name for v in md.modelVariables if v.causality == "parameter" and v.type == "Real")
    return [
        ("getReal unknown vr", lambda f, b: f.getReal([99999]), "valueReference 99999 is not a variable"),
        ("setReal unknown vr", lambda f, b: f.setReal([99999], [1.0]), "valueReference 99999 is not a variable"),
        ("getInteger of a Real", lambda f, b: f.getInteger([vr[output]]), f"{output}, a Real variable"),
        ("setReal on an output", lambda f, b: f.setReal([vr[output]], [1.0]), f"{output} (valueReference"),
        ("fixed parameter", lambda f, b: f.setReal([vr[param]], [1.0]), f"parameter {param} is fixed"),
        ("truncated state", lambda f, b: f.deSerializeFMUstate(b[: len(b) // 2]), "not a"),
        ("corrupted state", lambda f, b: f.deSerializeFMUstate(bytes(255 - c for c in b)), "not a"),
        ("foreign state", lambda f, b: f.deSerializeFMUstate(_foreign(b)), "model 'SomeOtherModel'"),
    ]


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_a_refused_call_fails_alone_with_a_message_and_the_unit_goes_on(built_fmus, tmp_path, model):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Error

    fmu, md, log = _logged_unit(built_fmus[model], tmp_path, model)
    try:
        outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        fmu.doStep(0.0, 0.01)
        good = _state_bytes(fmu)
        expected = fmu.getReal(outputs)
        for label, call, words in _refusals(md):
            log.clear()
            with pytest.raises(FMICallException) as exc:
                call(fmu, good)
            assert exc.value.status == fmi2Error, label
            assert any(status == fmi2Error and words in m for status, m in log), (label, log)
            assert fmu.getReal(outputs) == expected, label  # nothing changed
        state = fmu.deSerializeFMUstate(good)  # a good state still restores
        fmu.doStep(0.01, 0.01)
        fmu.setFMUstate(state)
        assert fmu.getReal(outputs) == expected
        fmu.doStep(0.01, 0.01)
        fmu.freeFMUstate(state)
    finally:
        fmu.terminate()
        fmu.freeInstance()


@pytest.mark.integration
def test_a_state_of_the_wrong_shape_is_refused_and_the_unit_is_unchanged(built_fmus, tmp_path):
    import json

    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Error

    fmu, md, log = _logged_unit(built_fmus["PMArmPlant"], tmp_path, "PMArmPlant")
    try:
        theta = [v.valueReference for v in md.modelVariables if v.name in ("theta1", "theta2")]
        blob = _state_bytes(fmu)
        good = json.loads(blob[HEADER:])
        good["unit"]["s"] = ["not", "a", "state", "!"]
        bad = fmu.deSerializeFMUstate(blob[:HEADER] + json.dumps(good).encode())  # the shape is checked here, values on set
        before = fmu.getReal(theta)
        with pytest.raises(FMICallException) as exc:
            fmu.setFMUstate(bad)
        assert exc.value.status == fmi2Error
        assert any("fmi2SetFMUstate" in m and "unchanged" in m for _, m in log)
        assert fmu.getReal(theta) == before
        fmu.doStep(0.0, 0.01)
    finally:
        fmu.terminate()
        fmu.freeInstance()


# -- the fast value access answers what pythonfmu's generic one does -------------------------

@pytest.mark.parametrize("model", MODELS)
def test_fast_value_access_equals_pythonfmu_generic_access(model):
    from pythonfmu import Fmi2Slave

    from fmus.interface import INTERFACES
    from fmus.pmarm_plant import PMArmPlant
    from fmus.sliding_mode_controller import SlidingModeController
    from fmus.trajectory_source import TrajectorySource

    cls = {"PMArmPlant": PMArmPlant, "SlidingModeController": SlidingModeController,
           "TrajectorySource": TrajectorySource}[model]
    unit = cls(instance_name="fast")
    iface = INTERFACES[model]
    by_type: dict[str, list[int]] = {}
    for vr, v in enumerate(iface.variables):
        by_type.setdefault(v.type, []).append(vr)
    inputs = [vr for vr, v in enumerate(iface.variables) if v.causality == "input"]
    generic = {"Real": Fmi2Slave.get_real, "Integer": Fmi2Slave.get_integer,
               "Boolean": Fmi2Slave.get_boolean, "String": Fmi2Slave.get_string}
    fast = {"Real": unit.get_real, "Integer": unit.get_integer, "Boolean": unit.get_boolean,
            "String": unit.get_string}

    def same() -> None:
        for t, vrs in by_type.items():
            a, b = fast[t](vrs), generic[t](unit, vrs)
            assert a == b and [type(x) for x in a] == [type(x) for x in b], (t, a, b)
            assert fast[t](vrs[::-1]) == generic[t](unit, vrs[::-1])

    same()  # in initialization mode (outputs from the start values)
    unit.exit_initialization_mode()
    state = {n for t in unit._tables.values() for source, n in t.values() if source == "state"}
    if state:  # the outputs without direct feedthrough, served from their own cache
        assert set(unit._evaluate_state()) == state
    for k in range(3):
        if inputs:
            unit.set_real(inputs, [0.01 * (k + 1) * (i + 1) for i in range(len(inputs))])
        same()
        assert unit.do_step(k * 0.01, 0.01)
        same()


@pytest.mark.integration
def test_a_master_that_goes_on_past_a_discarded_step_gets_an_error_and_nan(built_fmus, tmp_path):
    """Ecos ignores fmi2Discard and steps on; the plant then refuses (fmi2Error) and is in
    the error state, where its outputs are undefined: fmi2Error with NaN values, so such a
    result can never pass for a good one. A master that goes back to a saved state may go on."""
    import ctypes

    from fmpy.fmi1 import FMICallException

    fmu, md, log = _logged_unit(built_fmus["PMArmPlant"], tmp_path, "PMArmPlant")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.doStep(0.0, 0.01)
    saved = fmu.getFMUstate()
    fmu.setReal([vr["dp_s"]], [1e308])  # an input that makes the step non-finite
    with pytest.raises(FMICallException) as discarded:
        fmu.doStep(0.01, 0.01)
    assert discarded.value.status == 2  # fmi2Discard: repeat it from a saved state, or stop
    with pytest.raises(FMICallException) as refused:
        fmu.doStep(0.02, 0.01)  # on from the end of the discarded step, as Ecos does
    assert refused.value.status == 3
    assert any("was discarded and the master went on" in m for _, m in log)
    refs, values = (ctypes.c_uint * 2)(vr["theta1"], vr["x"]), (ctypes.c_double * 2)()
    assert fmu._functions["fmi2GetReal"](fmu.component, refs, 2, values) == 3
    assert all(v != v for v in values)  # NaN
    fmu.setFMUstate(saved)  # back to a trusted state: the unit goes on
    fmu.setReal([vr["dp_s"]], [10.0])
    fmu.doStep(0.01, 0.01)
    assert all(v == v for v in fmu.getReal([vr["theta1"], vr["x"]]))
    fmu.freeFMUstate(saved)
    fmu.terminate()
    fmu.freeInstance()
