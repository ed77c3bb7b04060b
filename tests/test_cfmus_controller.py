"""The packaged own controller (harness/examples/own_controller: JointPID in C, FMI 2.0 and
3.0) in place of the sliding-mode controller: its law by hand, and the closed loop."""
from __future__ import annotations

import numpy as np
import pytest

from harness.cfmu import OWN_CONTROLLER, build_fmu
from harness.cosim.system import Component, System

from tests.test_cfmus import alone, run

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    from harness.crosscheck.native import find_cc

    if find_cc() is None:
        pytest.skip("no C compiler")
    cache = tmp_path_factory.mktemp("own")
    return {v: build_fmu(OWN_CONTROLLER, v, cache=cache) for v in (2, 3)}


@pytest.mark.parametrize("version", [2, 3])
def test_the_controller_is_a_valid_fmu_with_the_plants_ports(own, version):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    from pmarm_models.signals import CONTROLLER_INPUTS, PLANT_INPUTS

    assert validate_fmu(str(own[version])) == []
    md = read_model_description(str(own[version]))
    ports = {v.name: (v.causality, v.unit) for v in md.modelVariables if v.causality in ("input", "output")}
    assert ports == {**{n: ("input", u) for n, (u, _) in CONTROLLER_INPUTS.items()},
                     **{n: ("output", u) for n, (u, _) in PLANT_INPUTS.items()}}


@pytest.mark.parametrize("version", [2, 3])
def test_the_law_by_hand(own, version):
    starts = {"Kp1": -10.0, "Kd1": -2.0, "Ki1": -4.0, "Ka1": 0.5, "Kp2": 300.0, "Kd2": 1.0, "Ki2": 0.0, "Ka2": 0.0,
              "dp_max": 100.0, "theta1_ref": 0.3, "theta1": 0.1, "dtheta1_ref": 1.0, "dtheta1": 0.25,
              "ddtheta1_ref": 2.0, "theta2_ref": 1.0, "theta2": 0.5}
    r = run(alone(own[version], stop=0.1, **starts))
    e1, h = 0.3 - 0.1, 0.01
    z1 = e1 * h * np.arange(len(r.time))  # the integral of a constant error
    np.testing.assert_allclose(r.columns["unit.dp_s"], -10 * e1 - 2 * 0.75 - 4 * z1 + 0.5 * 2.0, rtol=0, atol=1e-12)
    assert set(r.columns["unit.dp_e"]) == {100.0}  # 300 * 0.5 = 150 limited to dp_max


def _paper_with(own_fmu, built_fmus, name="spline_set1"):
    from harness.experiments import experiment_data
    from harness.paper import INSTANCES, paper_system
    from harness.scenario import scenario_from_dict

    loop = scenario_from_dict(experiment_data(name)).closed_loop()
    system = paper_system(loop, {inst: built_fmus[model] for inst, model in INSTANCES.items()})
    comps = tuple(Component("controller", own_fmu) if c.name == "controller" else c for c in system.components)
    return System(comps, system.connections, system.experiment), loop


def test_the_own_controller_tracks_the_spline_in_both_fmi_versions(own, built_fmus):
    from harness.results import summarize

    results = {}
    for version in (2, 3):
        system, loop = _paper_with(own[version], built_fmus)
        results[version] = run(system)
        assert results[version].error is None
    late = summarize(results[2], loop, {})["max_error_after_transient_rad"]
    assert max(late) < 0.02  # the sliding-mode controller: 0.086 / 0.117 rad on this path
    for name, column in results[2].columns.items():
        np.testing.assert_array_equal(results[3].columns[name], column, err_msg=name)
