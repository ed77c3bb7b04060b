"""One run, one outcome: `execute` returns the rows, the loop, what ran and why it
stopped; the closed loop is built once; the metrics come from every communication step,
whatever is recorded; what an engine cannot do is refused before anything runs."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.experiments import experiment_data
from harness.run import STOPS, Outcome, execute
from harness.scenario import scenario_from_dict


@pytest.fixture
def fmu_dir(built_fmus):
    return next(iter(built_fmus.values())).parent


def _heavy_spline(record_interval: float | None = None) -> dict:
    """spline, set1, 16 kg: the elbow's late error (0.2796 rad) peaks between t = 2.5 s and 5 s."""
    data = experiment_data("spline_set1")
    data["arm"] = {"m1": 16.0, "m2": 16.0}
    if record_interval is not None:
        data["experiment"]["record_interval"] = record_interval
    return data


GAUSS_SEIDEL = ("harness", "reference")  # the others couple Jacobi (0.2885 rad)


def _installed(engine: str):
    from harness.engines import engine_module
    from harness.errors import EngineUnavailable

    try:
        engine_module(engine)
    except EngineUnavailable as exc:
        return pytest.param(engine, marks=pytest.mark.skip(reason=str(exc)))
    return engine


# the master records every K-th step itself; the others return every step and the registry subsamples
@pytest.mark.parametrize("engine", ["harness", "reference", _installed("libcosim"), _installed("ecos")])
def test_metrics_come_from_every_step_whatever_is_recorded(engine, fmu_dir):
    every = execute(scenario_from_dict(_heavy_spline()), engine, fmu_dir=fmu_dir).summary()
    sparse = execute(scenario_from_dict(_heavy_spline(2.5)), engine, fmu_dir=fmu_dir)
    s = sparse.summary()
    assert s["steps_recorded"] == 3 and list(sparse.result.time) == pytest.approx([0.0, 2.5, 5.0])  # Ecos adds its steps up
    assert every["max_error_after_transient_rad"][1] == pytest.approx(0.2796 if engine in GAUSS_SEIDEL else 0.2885,
                                                                        abs=1e-4)
    assert every["within_bound"] is False
    for key in ("max_error_after_transient_rad", "max_error_rad", "pressure_min_kPa", "pressure_max_kPa",
                "within_bound", "elbow_error_exceeds_shoulder", "pressures_in_band"):
        assert s[key] == every[key], key
    # the recorded rows alone would say otherwise (what a summary of the subsample used to report)
    rows = sparse.result
    late_rows = np.abs(rows["plant.theta2"] - rows["trajectory.theta2_ref"])[rows.time >= 1.0]
    assert late_rows.max() < 0.2 < s["max_error_after_transient_rad"][1]


def test_a_pmarm_run_builds_the_closed_loop_once(tmp_path, monkeypatch):
    import harness.scenario as scenario

    built = []
    original = scenario.Scenario._build_loop
    monkeypatch.setattr(scenario.Scenario, "_build_loop", lambda self: built.append(1) or original(self))
    r = CliRunner().invoke(cli, ["run", "--example", "line_set1", "--engine", "reference", "--no-plots",
                                 "--out", str(tmp_path / "out")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert len(built) == 1
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["completed"] is True


def test_execute_runs_a_prebuilt_loop_without_building_another(monkeypatch):
    import dataclasses

    import harness.scenario as scenario

    sc = scenario_from_dict(experiment_data("line_set1"))
    loop = sc.closed_loop()
    short = dataclasses.replace(loop, experiment=dataclasses.replace(loop.experiment, stop_time=1.5))
    monkeypatch.setattr(scenario.Scenario, "_build_loop", lambda self: pytest.fail("built the loop again"))
    out = execute(sc, "reference", loop=short)
    assert out.loop is short and out.result.time[-1] == pytest.approx(1.5)


def test_a_run_that_stops_is_an_outcome_with_its_rows_and_why():
    data = experiment_data("line_set1")
    data["arm"] = {"l1": 0.35, "l2": 0.35}  # the line leaves the shorter arm's reach at t = 1.08 s
    out = execute(scenario_from_dict(data), "reference")
    assert isinstance(out, Outcome) and out.stop == "stopped" and out.stop in STOPS
    assert out.error and "reach" in out.error
    assert len(out.result.time) == 108 and out.result.time[-1] == pytest.approx(1.07)
    s = out.summary()
    assert s["completed"] is False and s["error"] == out.error and s["interrupted"] is False
    assert s["max_error_after_transient_rad"][0] is not None  # 7 rows after the transient


def test_a_completed_outcome():
    out = execute(scenario_from_dict(experiment_data("circle_set2")), "reference")
    assert out.stop == "completed" and out.error is None and len(out.result.time) == 501


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_an_engine_is_refused_a_coupling_it_cannot_run(engine, tmp_path):
    r = CliRunner().invoke(cli, ["run", "--example", "circle_set1", "--engine", engine, "--coupling", "gauss-seidel",
                                 "--out", str(tmp_path / "out")])
    assert r.exit_code == 2
    assert r.output.strip() == f"error: coupling 'gauss-seidel': the {engine} engine couples jacobi only"
    assert not (tmp_path / "out").exists()


def test_pmarm_run_judges_every_step_when_it_records_every_250th(tmp_path):
    """summary.json of `pmarm run` with [experiment] record_interval = 2.5 s (3 rows)."""
    import tomli_w

    scenario = tmp_path / "heavy.toml"
    scenario.write_text(tomli_w.dumps(_heavy_spline(2.5)))
    r = CliRunner().invoke(cli, ["run", str(scenario), "--engine", "reference", "--no-plots",
                                 "--out", str(tmp_path / "out")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["steps_recorded"] == 3
    assert s["max_error_after_transient_rad"][1] == pytest.approx(0.2796, abs=1e-4)  # not 0.189 of the 3 rows
    assert s["within_bound"] is False
