"""``pmarm crosscheck``: every host on the machine against its baseline.

* the comparison and the report on synthetic results (no FMU): a mismatch fails, the
  tolerance scales with the signal, the JUnit file records failures, errors and skips;
* bad input stops with one line ``error: ...`` and exit 2 before anything runs;
* the real matrix on two experiments with every installed host passes; with
  ``--tolerance 1e-30`` it fails and junit.xml says where; a host whose software is
  missing is reported as skipped with the reason.
"""
from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.crosscheck.compare import COMPARED, SIGNALS, Check, compare
from harness.crosscheck.hosts import HOSTS
from harness.crosscheck import matrix
from harness.crosscheck.matrix import Report
from harness.crosscheck.native import read_ecos_csv_columns
from harness.crosscheck.report import junit_tree, markdown
from harness.results import Result

EXPERIMENTS = ["spline_set1", "circle_set3"]
ROWS = [h.label for h in HOSTS]


def invoke(args):
    return CliRunner().invoke(cli, ["crosscheck", *map(str, args)], catch_exceptions=False)


def fake_result(n: int = 11, offset: float = 0.0, dp_scale: float = 300.0) -> Result:
    t = np.arange(n) * 0.01
    cols = {name: np.sin(t + k) + offset for k, name in enumerate(COMPARED)}
    cols["controller.dp_s"] = dp_scale * np.cos(t) + offset
    return Result(t, cols)


# ------------------------------------------------------------------ comparison and report, no FMU


def test_compare_passes_equal_and_fails_a_difference():
    base = fake_result()
    ok = compare(Check("x", "x", "e", "b"), fake_result(), base, 1e-12)
    assert ok.status == "pass" and [s.name for s in ok.signals] == SIGNALS
    assert all(s.max_abs_diff == 0.0 for s in ok.signals)

    moved = fake_result()
    moved.columns["plant.theta2"] = moved.columns["plant.theta2"] + np.r_[np.zeros(10), 3e-9]  # last row only
    bad = compare(Check("x", "x", "e", "b"), moved, base, 1e-9)
    assert bad.status == "fail" and "plant.theta2" in bad.message
    assert bad.signal("plant.theta2").max_abs_diff == pytest.approx(3e-9, rel=1e-6)
    assert [s.name for s in bad.signals if not s.passed] == ["plant.theta2"]


def test_tolerance_scales_with_the_signal_and_per_signal_bounds_are_absolute():
    base = fake_result(dp_scale=300.0)
    moved = fake_result(dp_scale=300.0)
    moved.columns["controller.dp_s"] = moved.columns["controller.dp_s"] + 1e-10  # 3e-13 relative
    c = compare(Check("x", "x", "e", "b"), moved, base, 1e-12)
    dp = c.signal("controller.dp_s")
    assert c.status == "pass" and dp.scale == pytest.approx(300.0) and dp.tolerance == pytest.approx(3e-10)
    c = compare(Check("x", "x", "e", "b"), moved, base, 1e-12, per_signal={"controller.dp_s": 1e-11})
    assert c.status == "fail" and c.signal("controller.dp_s").tolerance == 1e-11


def test_compare_fails_nan_and_another_row_count():
    base = fake_result()
    nan = fake_result()
    nan.columns["plant.dtheta1"][4] = np.nan
    assert compare(Check("x", "x", "e", "b"), nan, base, 1.0).status == "fail"
    short = fake_result(n=10)
    c = compare(Check("x", "x", "e", "b"), short, base, 1.0)
    assert c.status == "fail" and "10 rows" in c.message


def test_junit_records_failures_errors_and_skips_natively():
    base = fake_result()
    checks = [compare(Check("h", "h", "e1", "b"), fake_result(offset=1.0), base, 1e-9),
              compare(Check("h", "h", "e2", "b"), fake_result(), base, 1e-9),
              Check("k", "k", "e1", "b", "error", message="k: boom"),
              Check("s", "s", "e1", "b", "skipped", message="pip install 'pmarm[engines]'")]
    report = Report(["e1", "e2"], [], None, checks)
    root = ET.fromstring(ET.tostring(junit_tree(report).getroot()))
    suite = root.find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors"), suite.get("skipped")) == ("4", "1", "1", "1")
    cases = {(c.get("classname"), c.get("name")): c for c in suite.iter("testcase")}
    assert cases["crosscheck.e1", "h"].find("failure") is not None
    assert cases["crosscheck.e2", "h"].find("failure") is None and cases["crosscheck.e2", "h"].find("error") is None
    assert cases["crosscheck.e1", "k"].find("error").get("message") == "k: boom"
    assert cases["crosscheck.e1", "s"].find("skipped").get("message") == "pip install 'pmarm[engines]'"
    assert not report.passed and "FAILED" in markdown(report)


def test_ecos_csv_precision_is_half_the_last_printed_digit(tmp_path):
    csv = tmp_path / "x.csv"
    csv.write_text("iterations, time, a::b[REAL]\n0, 0, 1.250000\n1, 0.01, -2.000001\n2, 5, 0.000000\n")
    precision: dict = {}
    data = read_ecos_csv_columns(csv, ["time", "a::b[REAL]"], precision)
    assert list(data["a::b[REAL]"]) == [1.25, -2.000001, 0.0] and list(data["time"]) == [0.0, 0.01, 5.0]
    assert precision == {"time": pytest.approx(0.5e-5), "a::b[REAL]": pytest.approx(0.5e-6)}


# ------------------------------------------------------------------ bad input: exit 2, nothing runs


@pytest.mark.parametrize("args, message", [
    (["--example", "spline_set1", "--hosts", "harness,nosuchhost"], "unknown host(s) nosuchhost"),
    (["--example", "spline_set1", "--tolerance", "-1"], "--tolerance must be a finite number >= 0"),
    (["--example", "nosuchexample"], "no example 'nosuchexample'"),
    (["no/such/scenario.toml"], "scenario.toml"),
    (["--example", "spline_set1", "--fmu-dir", "{empty}"], "FMU(s) not found"),
], ids=["unknown-host", "negative-tolerance", "unknown-example", "missing-scenario", "empty-fmu-dir"])
def test_bad_input_is_one_line_exit_2_before_any_run(args, message, tmp_path):
    (tmp_path / "empty").mkdir()
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["crosscheck", *[a.format(empty=tmp_path / "empty") for a in args], "--out", str(out)])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.output
    assert not out.exists()


# ------------------------------------------------------------------ the real matrix


def load(out):
    data = json.loads((out / "crosscheck.json").read_text())
    junit = ET.parse(out / "junit.xml").getroot().find("testsuite")
    return data, junit


@pytest.mark.integration
@pytest.mark.slow
def test_crosscheck_two_experiments_every_installed_host_passes(tmp_path):
    out = tmp_path / "cc"
    r = invoke([*(a for e in EXPERIMENTS for a in ("--example", e)), "--out", out])
    data, junit = load(out)
    assert r.exit_code == 0, r.output
    assert data["passed"] is True and data["experiments"] == EXPERIMENTS
    checks = {(c["label"], c["experiment"]): c for c in data["checks"]}
    assert set(checks) == {(row, e) for row in ROWS for e in EXPERIMENTS}  # no host silently dropped
    assert int(junit.get("tests")) == len(ROWS) * len(EXPERIMENTS) and junit.get("failures") == "0"
    skipped = {h["label"]: h["skipped_reason"] for h in data["hosts"] if not h["available"]}
    for (row, e), c in checks.items():
        if row in skipped:
            assert c["status"] == "skipped" and c["message"] == skipped[row]
        elif row == "reference":
            assert c["status"] == "baseline"
        elif c["status"] != "skipped":
            assert c["status"] == "pass", c
            assert set(c["signals"]) == set(SIGNALS)
            assert all(s["passed"] and s["max_abs_diff"] <= s["tolerance"] for s in c["signals"].values())
    # the test venv has the engines and cc: they ran, and against the right baseline
    for row, baseline in [("libcosim", "harness (jacobi)"), ("ecos", "harness (jacobi)"),
                          ("ecos-cli", "harness (jacobi)"), ("c-host", "harness (jacobi)"),
                          ("fmpy-single", "harness (jacobi)"), ("harness (jacobi)", "reference (jacobi)"),
                          ("harness (gauss-seidel)", "reference (gauss-seidel)")]:
        for e in EXPERIMENTS:
            assert checks[row, e]["status"] == "pass" and checks[row, e]["baseline"] == baseline, (row, e)
    # ecos-cli is held to its printed precision (6 decimals), the others much tighter
    ecos_cli = checks["ecos-cli", "spline_set1"]["signals"]["plant.theta1"]
    assert ecos_cli["tolerance"] == pytest.approx(0.5e-6 + 1e-9) and 1e-8 < ecos_cli["max_abs_diff"] <= 0.5e-6 + 1e-9
    # the replays run each FMU with the nominal step: the plant equals the harness's bit for bit
    for row in ("c-host", "fmpy-single"):
        assert all(checks[row, e]["signals"][n]["max_abs_diff"] == 0.0 for e in EXPERIMENTS for n in COMPARED[:4])
    md = (out / "crosscheck.md").read_text()
    assert "| host | baseline | spline_set1 | circle_set3 |" in md and "PASSED" in md


@pytest.mark.integration
def test_crosscheck_with_a_tolerance_of_1e30_fails_and_junit_records_it(tmp_path):
    out = tmp_path / "cc"
    r = invoke(["--example", "spline_set1", "--hosts", "harness,reference,libcosim", "--tolerance", "1e-30",
                "--out", out])
    assert r.exit_code == 1, r.output
    data, junit = load(out)
    assert data["passed"] is False
    failed = {c.get("name"): c.find("failure") for c in junit.iter("testcase") if c.find("failure") is not None}
    assert set(failed) == {"harness (gauss-seidel)", "harness (jacobi)", "libcosim"}
    assert junit.get("failures") == "3" and junit.get("errors") == "0"
    for name, failure in failed.items():
        assert "above the tolerance" in failure.get("message") and "FAIL" in failure.text, name
    assert "✗" in (out / "crosscheck.md").read_text()


@pytest.mark.integration
def test_a_missing_host_is_reported_as_skipped_with_the_reason(tmp_path, monkeypatch):
    reason = "the libcosim engine needs libcosimpy: pip install 'pmarm[engines]'"
    patched = [dataclasses.replace(h, available=lambda: reason) if h.name == "libcosim" else h for h in HOSTS]
    monkeypatch.setattr(matrix, "HOSTS", patched)  # as if libcosimpy were not installed
    out = tmp_path / "cc"
    r = invoke(["--example", "spline_set1", "--hosts", "libcosim,container,reference", "--out", out])
    assert r.exit_code == 0, r.output
    data, junit = load(out)
    checks = {c["label"]: c for c in data["checks"]}
    assert checks["libcosim"]["status"] == "skipped" and checks["libcosim"]["message"] == reason
    assert checks["reference"]["status"] == "baseline"
    assert junit.get("skipped") == str(sum(c["status"] == "skipped" for c in data["checks"]))
    case = next(c for c in junit.iter("testcase") if c.get("name") == "libcosim")
    assert case.find("skipped").get("message") == reason
    assert f"libcosim: skipped — {reason}" in (out / "crosscheck.md").read_text()
    container = checks["container"]
    assert container["status"] in ("pass", "skipped"), container
    if container["status"] == "skipped":  # fmu-manipulation-toolbox missing: says what to install
        assert "fmu-manipulation-toolbox" in container["message"]


def test_the_help_names_every_host_and_the_default_tolerances():
    text = " ".join(CliRunner().invoke(cli, ["crosscheck", "--help"]).output.split())
    names = list(dict.fromkeys(h.name for h in HOSTS))
    assert f"(default: all): {', '.join(names)}." in text.replace("fmpy- single", "fmpy-single")
    assert "1e-12 in process, 1e-9 binary hosts" in text


# ------------------------------------------------------------------ the FMI 3.0 editions


def test_edition_rows_label_each_edition_and_keep_the_reference_once():
    from harness.crosscheck.hosts import edition_rows

    assert [h.label for h in edition_rows(HOSTS)] == ROWS and all(h.fmi in ("2.0", None) for h in edition_rows(HOSTS))
    both = edition_rows(HOSTS, (2, 3))
    labels = [h.label for h in both]
    assert labels.count("reference") == 1 and "harness (jacobi) [FMI 2.0]" in labels
    assert "libcosim [FMI 3.0]" in labels and "container [FMI 3.0]" in labels
    assert len(both) == 2 * len(HOSTS) - 1
    by_label = {h.label: h for h in both}
    assert by_label["libcosim [FMI 3.0]"].edition_skip("3.0") == "libcosim loads FMI 2.0 units only"
    assert by_label["c-host [FMI 3.0]"].edition_skip("3.0") is not None
    assert by_label["ecos [FMI 3.0]"].edition_skip("3.0") is None


@pytest.mark.parametrize("fmi", ["4", "2,x", ","])
def test_a_bad_fmi_edition_is_one_line_exit_2(fmi, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["crosscheck", "--example", "spline_set1", "--fmi", fmi, "--out", str(out)])
    assert r.exit_code == 2 and r.output.startswith("error: --fmi") and len(r.output.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.integration
@pytest.mark.slow
def test_crosscheck_fmi3_every_host_that_loads_fmi3_passes_the_others_are_skipped(tmp_path):
    out = tmp_path / "cc"
    r = invoke(["--example", "spline_set1", "--fmi", "3", "--out", out])
    assert r.exit_code == 0, r.output
    data, junit = load(out)
    assert data["passed"] is True
    checks = {c["label"]: c for c in data["checks"]}
    hosts = {h["label"]: h for h in data["hosts"]}
    assert set(checks) == {"reference"} | {f"{h.label} [FMI 3.0]" for h in HOSTS if h.name != "reference"}
    assert all(h["fmi"] == "3.0" for label, h in hosts.items() if label != "reference")
    assert checks["reference"]["status"] == "baseline"
    for row in ("libcosim", "c-host"):  # FMI 2.0 only: skipped by capability, with the reason
        c = checks[f"{row} [FMI 3.0]"]
        assert c["status"] == "skipped" and c["message"] == f"{row} loads FMI 2.0 units only", c
        assert hosts[f"{row} [FMI 3.0]"]["skipped_reason"] == c["message"]
    for row, baseline in [("harness (gauss-seidel)", "reference (gauss-seidel)"), ("harness (jacobi)", "reference (jacobi)"),
                          ("ecos", "harness (jacobi)"), ("ecos-cli", "harness (jacobi)"),
                          ("fmpy-single", "harness (jacobi)"), ("container", "harness (jacobi)")]:
        c = checks[f"{row} [FMI 3.0]"]
        if c["status"] == "skipped" and hosts[f"{row} [FMI 3.0]"]["skipped_reason"]:
            continue  # its software is missing here (it says what to install)
        assert c["status"] == "pass" and c["baseline"] == baseline, c
        assert set(c["signals"]) == set(SIGNALS)
    # each FMI 3.0 unit alone in fmpy.simulate_fmu, and the FMI 3.0 container, equal the harness bit for bit
    for row in ("fmpy-single", "container"):
        c = checks[f"{row} [FMI 3.0]"]
        if c["status"] == "pass":
            assert all(c["signals"][n]["max_abs_diff"] == 0.0 for n in COMPARED[:4]), row
    assert int(junit.get("skipped")) >= 2 and junit.get("failures") == "0" and junit.get("errors") == "0"
    assert "| libcosim [FMI 3.0] | harness (jacobi) | skipped |" in (out / "crosscheck.md").read_text()
