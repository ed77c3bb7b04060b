"""The built FMUs under stress: no memory kept per instance (issue 13, item 1).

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
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from tests.memory import rss_growth_per_call

MODELS = ("PMArmPlant", "SlidingModeController", "TrajectorySource")


def _slave(fmu, tmp_path) -> FMU2Slave:
    md = read_model_description(str(fmu))
    unpacked = extract(str(fmu), str(tmp_path / md.modelName))
    return FMU2Slave(guid=md.guid, unzipDirectory=unpacked, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="leak")


def _life_cycle(fmu: FMU2Slave):
    def cycle() -> None:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.01)
        fmu.terminate()
        fmu.freeInstance()
    return cycle


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_an_instance_leaves_no_class_copy_and_no_sys_path_entry(built_fmus, tmp_path, model):
    cycle = _life_cycle(_slave(built_fmus[model], tmp_path))
    cycle()
    path_length = len(sys.path)
    for _ in range(20):
        cycle()
    gc.collect()
    classes = [o for o in gc.get_objects() if isinstance(o, type) and o.__name__ == model]
    assert len(classes) == 1, classes  # the adapter class, not one copy per fmi2Instantiate
    assert len(sys.path) == path_length


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS)
def test_a_thousand_life_cycles_keep_the_memory_flat(built_fmus, tmp_path, model):
    """Before the fix: 23 (plant), 16 (controller), 13 (trajectory) KiB per cycle."""
    per_cycle = rss_growth_per_call(_life_cycle(_slave(built_fmus[model], tmp_path)), n=1000, warmup=500)
    assert per_cycle <= 1024, f"{model}: {per_cycle / 1024:.2f} KiB per life cycle"


# -- issue 13, item 5: the plant integrates any communication step accurately -------------------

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
    fmu = _slave(built_fmus["PMArmPlant"], tmp_path)
    one = _plant_theta_after(fmu, md, [1.0], start)
    hundred = _plant_theta_after(fmu, md, [0.01] * 100, start)
    assert one == pytest.approx(hundred, abs=1e-6)
    # the converged answer, in-process: RK4 with steps of 1e-4 s
    dp = (start["dp_s"], start["dp_e"])
    model = plant_from({p.name: p.default for p in PLANT_PARAMETERS.values()})[0]
    converged = model.step((0.2, 1.3, 0.0, 0.0), dp, update_direction((0.0, 0.0), dp, INITIAL_DIRECTION),
                                  1.0, 10_000)
    assert one == pytest.approx(converged[:2], abs=1e-5)
