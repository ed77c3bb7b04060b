"""The harness over the real FMUs: equal to the in-process reference (the FMU-exchange
check), Gauss–Seidel vs Jacobi, clean stops with partial results, scenario round trips."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner

from harness.cli import cli
from harness.experiments import PAPER_EXPERIMENTS, experiment_data
from harness.results import Result
from harness.engines import run_scenario
from harness.scenario import scenario_from_dict

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def fmu_dir(built_fmus) -> Path:
    return next(iter(built_fmus.values())).parent


def _max_diff(a: Result, b: Result, names) -> float:
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in names)


@pytest.mark.parametrize("name", [e[0] for e in PAPER_EXPERIMENTS])
def test_harness_equals_reference_for_every_paper_experiment(name, fmu_dir):
    sc = scenario_from_dict(experiment_data(name))
    h = run_scenario(sc, engine="harness", fmu_dir=fmu_dir)
    r = run_scenario(sc, engine="reference")
    assert h.error is None
    assert np.array_equal(h.time, r.time)
    assert set(r.columns) <= set(h.columns)
    assert _max_diff(h, r, ["plant.theta1", "plant.theta2"]) <= 1e-9
    # every signal, not only the angles
    assert _max_diff(h, r, r.columns) <= 1e-9


@pytest.mark.parametrize("name", ["spline_set1", "line_set3"])
def test_jacobi_is_the_one_step_delayed_loop_and_gauss_seidel_is_not(name, fmu_dir):
    data = experiment_data(name)
    gs = run_scenario(scenario_from_dict(data), engine="harness", fmu_dir=fmu_dir)
    data["experiment"]["coupling"] = "jacobi"
    sc_j = scenario_from_dict(data)
    ja = run_scenario(sc_j, engine="harness", fmu_dir=fmu_dir)
    ref_j = run_scenario(sc_j, engine="reference")
    # Jacobi equals the reference's one-step-delay semantics...
    assert _max_diff(ja, ref_j, ["plant.theta1", "plant.theta2"]) <= 1e-9
    # ... and differs from Gauss-Seidel by much more than rounding
    assert _max_diff(ja, gs, ["plant.theta1", "plant.theta2"]) > 1e-5
    # the delay is visible in the command: Jacobi's dp at t_{k+1} is computed from t_k's inputs
    assert ja["controller.dp_s"][0] == pytest.approx(gs["controller.dp_s"][0], abs=1e-9)
    # both still track within the bound
    for r in (gs, ja):
        late = r.time >= 1.0
        for j in (1, 2):
            e = r[f"plant.theta{j}"] - r[f"trajectory.theta{j}_ref"]
            assert np.max(np.abs(e[late])) <= 0.2


def test_time_offset_shifts_the_path_in_the_fmus_as_in_the_reference(fmu_dir):
    data = experiment_data("line_set1")
    data["path"]["time_offset"] = 0.75
    sc = scenario_from_dict(data)
    h = run_scenario(sc, engine="harness", fmu_dir=fmu_dir)
    r = run_scenario(sc, engine="reference")
    assert _max_diff(h, r, r.columns) <= 1e-9
    unshifted = run_scenario(scenario_from_dict(experiment_data("line_set1")), engine="reference")
    assert h["trajectory.y_ref"][0] != pytest.approx(unshifted["trajectory.y_ref"][0], abs=1e-3)


def test_record_interval_keeps_every_nth_row(fmu_dir):
    data = experiment_data("circle_set2")
    full = run_scenario(scenario_from_dict(data), engine="harness", fmu_dir=fmu_dir)
    data["experiment"]["record_interval"] = 0.05
    part = run_scenario(scenario_from_dict(data), engine="harness", fmu_dir=fmu_dir)
    assert np.allclose(part.time, np.arange(0, 101) * 0.05, atol=1e-12)
    assert np.array_equal(part["plant.theta2"], full["plant.theta2"][::5])


def test_unit_failing_mid_run_stops_cleanly_with_partial_results_on_disk(tmp_path):
    # a sampled path that leaves the workspace between t = 2 and t = 3 s
    t = [0.5 * k for k in range(11)]
    x = [0.3 if tk < 2.5 else 1.5 for tk in t]
    csv = tmp_path / "p.csv"
    csv.write_text("t,x,y\n" + "".join(f"{a},{b},0.3\n" for a, b in zip(t, x)))
    out = tmp_path / "o"
    res = CliRunner().invoke(cli, ["run", "--path-csv", str(csv), "--engine", "harness", "--no-plots", "--out", str(out)])
    assert res.exit_code == 1, res.output
    assert "run stopped" in res.output and "trajectory: fmi2DoStep returned discard" in res.output
    assert "out of reach" in res.output
    r = Result.from_csv(out / "results.csv")
    assert 1.0 < r.time[-1] < 3.0  # the rows until the stop are kept
    assert np.all(np.isfinite(r["plant.theta1"]))
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] is False and "out of reach" in s["error"]


def test_scenario_round_trips_through_the_cli(tmp_path, fmu_dir):
    runner = CliRunner()
    first = tmp_path / "a"
    res = runner.invoke(cli, ["run", "examples/line_set2.toml", "--fmu-dir", str(fmu_dir), "--no-plots", "--out", str(first)],
                        catch_exceptions=False)
    assert res.exit_code == 0, res.output
    scenario = json.loads((first / "summary.json").read_text())["scenario"]
    toml = tmp_path / "again.toml"
    toml.write_text(_clean_toml(scenario))
    second = tmp_path / "b"
    res = runner.invoke(cli, ["run", str(toml), "--fmu-dir", str(fmu_dir), "--no-plots", "--out", str(second)])
    assert res.exit_code == 0, res.output
    assert (first / "results.csv").read_text() == (second / "results.csv").read_text()


def _clean_toml(d: dict) -> str:
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if v is not None}
        return x

    return tomli_w.dumps(strip(d))


@pytest.fixture(autouse=True)
def _repo_cwd(monkeypatch):
    monkeypatch.chdir(Path(__file__).resolve().parent.parent)
