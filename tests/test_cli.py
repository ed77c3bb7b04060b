"""Scenario files and the command line: round trips, flags, outputs, one-line errors."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.examples import example_toml
from harness.experiments import PAPER_EXPERIMENTS, experiment_data
from harness.results import Result
from harness.scenario import ScenarioError, load_scenario, scenario_from_dict
from pmarm_models.reference import paper_loop, simulate

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "harness" / "examples"


@pytest.mark.parametrize("name", [e[0] for e in PAPER_EXPERIMENTS])
def test_examples_are_the_paper_experiments(name):
    path = EXAMPLES / f"{name}.toml"
    assert path.read_text() == example_toml(name), "regenerate with python -m harness.examples"
    sc = load_scenario(path)
    _, _, kind, cset, mass = next(e for e in PAPER_EXPERIMENTS if e[0] == name)
    loop = sc.closed_loop()
    expected = paper_loop(kind, cset, mass=mass)
    assert loop.plant == expected.plant
    assert loop.model == expected.model
    assert loop.controller == expected.controller


def test_scenario_round_trips_through_toml(tmp_path):
    data = experiment_data("circle_set2")
    data["controller"]["gain_mode"] = "bound"
    data["nominal"] = {"P0bs": 300.0, "P0te": 320.0, "clamp_pressures": True}
    sc = scenario_from_dict(data)
    f = tmp_path / "s.toml"
    f.write_text(sc.to_toml())
    la, lb = load_scenario(f).closed_loop(), sc.closed_loop()
    assert (la.plant, la.model, la.controller, la.experiment) == (lb.plant, lb.model, lb.controller, lb.experiment)
    assert la.path.kind == lb.path.kind == "circle"
    assert la.plant.clamp and la.controller.gain_mode == "bound" and la.plant.nominal.P0te == 320.0


def test_flags_override_the_scenario_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(example_toml("spline_set1"))
    sc = load_scenario(f, path_kind="circle", coefficients="set3", mass=20.0, engine="reference", length_unit="cm", coupling="jacobi")
    loop = sc.closed_loop()
    assert loop.path.kind == "circle"
    assert loop.plant.arm.m1 == loop.plant.arm.m2 == 20.0
    assert loop.model.arm.m1 == 10.0  # the controller keeps its model
    assert loop.plant.act.shoulder.length_unit == "cm"
    assert loop.plant.act.shoulder == paper_loop("circle", "set3", length_unit="cm").plant.act.shoulder
    assert sc.engine == "reference"
    assert loop.experiment.coupling == "jacobi"


@pytest.mark.parametrize(
    "data, match",
    [
        ({"arm": {"mass": 3}}, r"arm\.mass: unknown key"),
        ({"arm": {"m1": -1.0}}, "m1 must be a positive"),
        ({"shoulder": {"set": "set9"}}, r"shoulder\.set"),
        ({"shoulder": {"F1": 2.0}}, 'use set = "custom"'),
        ({"experiment": {"step": "fast"}}, r"experiment\.step"),
        ({"experiment": {"stop_time": 5.005}}, "not a whole number of steps"),
        ({"experiment": {"engine": "simulink"}}, r"experiment\.engine"),
        ({"controller": {"gain_mode": "bound", "delta11": 0.9, "delta12": 0.5, "delta21": 0.5, "delta22": 0.9}}, "spectral radius"),
        ({"path": {"kind": "spline", "csv": "p.csv"}}, "either kind or csv"),
        ({"path": {"csv": "does-not-exist.csv"}}, "does-not-exist.csv"),
    ],
)
def test_bad_scenarios_name_the_problem(data, match):
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(data)


def test_run_reference_writes_results_and_summary(tmp_path):
    out = tmp_path / "run"
    res = CliRunner().invoke(cli, ["run", "--engine", "reference", "--path", "line", "--coefficients", "set2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    r = Result.from_csv(out / "results.csv")
    assert r.units["plant.theta1"] == "rad" and r.units["controller.dp_s"] == "kPa"
    ref = simulate(paper_loop("line", "set2"))
    assert list(r["plant.theta2"]) == pytest.approx(ref["theta2"], abs=1e-12)
    s = json.loads((out / "summary.json").read_text())
    for key in ("max_error_after_transient_rad", "max_error_rad", "transient_s", "pressure_min_kPa",
                "pressure_max_kPa", "nominal_pressures_kPa", "within_bound", "engine", "scenario"):
        assert key in s
    assert s["engine"] == "reference"
    assert len(s["max_error_after_transient_rad"]) == 2 and len(s["nominal_pressures_kPa"]) == 4
    late = max(abs(a - b) for a, b, t in zip(ref["theta2"], ref["theta2_ref"], ref["time"]) if t >= 1.0)
    assert s["max_error_after_transient_rad"][1] == pytest.approx(late, abs=1e-12)
    assert {p.name for p in out.glob("*.png")} == {"path.png", "effort.png", "errors.png"}


def test_run_no_plots(tmp_path):
    out = tmp_path / "run"
    res = CliRunner().invoke(cli, ["run", "--engine", "reference", "--no-plots", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert not list(out.glob("*.png"))


def _pmarm(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize(
    "args, match",
    [
        (["run", "missing.toml", "--engine", "reference"], "cannot read scenario missing.toml"),
        (["run", "--engine", "reference", "--mass", "-5"], "m1 must be a positive"),
        (["run", "bad.toml", "--engine", "reference"], "unknown key"),
    ],
)
def test_user_errors_are_one_line_without_traceback(tmp_path, args, match):
    (tmp_path / "bad.toml").write_text("[arm]\nlength = 3\n")
    p = _pmarm(*args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    assert match in lines[0]
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_a_path_leaving_the_reach_stops_the_run_naming_time_and_point(tmp_path):
    """As on every engine: a run that stops, exit 1, one line, the rows until then kept."""
    (tmp_path / "p.csv").write_text("t,x,y\n0,0.3,0.3\n2.5,2.0,0.3\n5,0.3,0.3\n")
    p = _pmarm("run", "--engine", "reference", "--path-csv", "p.csv", "--no-plots", "--out", str(tmp_path / "o"),
               cwd=tmp_path)
    assert p.returncode == 1, p.stderr
    assert p.stderr.startswith("error: run stopped: ") and "out of reach" in p.stderr and "at t = " in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["completed"] is False and 0 < s["steps_recorded"] < 501 and "out of reach" in s["error"]
