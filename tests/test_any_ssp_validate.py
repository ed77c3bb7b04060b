"""`pmarm validate FILE.ssp`: the SSP schema, both FMU checkers, the pre-run checks."""
from __future__ import annotations

import zipfile

from click.testing import CliRunner

from harness.cli import cli

from any_ssp import make_ssp


def _validate(ssp):
    return CliRunner().invoke(cli, ["validate", str(ssp)])


def test_valid_mixed_system(c_fmu, tmp_path):
    ssp = make_ssp(tmp_path / "s.ssp", [("a", c_fmu("lag", 3), {"T": 0.5}), ("b", c_fmu("lag", 2), {})],
                   [("a", "y", "b", "u")])
    r = _validate(ssp)
    assert r.exit_code == 0, r.output
    assert "SSP 1.0 schema: valid" in r.output and "before simulating: runs" in r.output
    assert r.output.count("fmpy: valid") == 2 and r.output.count("fmu-manipulation-toolbox: valid") == 2


def test_loop_is_a_problem_not_a_run(c_fmu, tmp_path):
    ft = c_fmu("feedthrough", 2)
    ssp = make_ssp(tmp_path / "s.ssp", [("a", ft, {}), ("b", ft, {})],
                   [("a", "out_float64", "b", "in_float64"), ("b", "out_float64", "a", "in_float64")])
    r = _validate(ssp)
    assert r.exit_code == 1, r.output
    assert "before simulating: algebraic loop through direct feedthrough" in r.output


def test_schema_problem_is_named(c_fmu, tmp_path):
    ssp = make_ssp(tmp_path / "s.ssp", [("a", c_fmu("lag", 2), {"T": 0.5})])
    with zipfile.ZipFile(ssp) as z:
        members = {n: z.read(n) for n in z.namelist()}
    members["SystemStructure.ssd"] = members["SystemStructure.ssd"].replace(b'version="1.0" name="test"', b'name="test"')
    with zipfile.ZipFile(ssp, "w") as z:
        for n, d in members.items():
            z.writestr(n, d)
    r = _validate(ssp)
    assert r.exit_code == 1, r.output
    assert "SystemStructure.ssd:1: " in r.output and "version" in r.output


def test_paper_ssp_is_valid(tmp_path):
    r = CliRunner().invoke(cli, ["export-ssp", "--example", "circle_set1", "--out", str(tmp_path / "c.ssp")])
    assert r.exit_code == 0, r.output
    r = _validate(tmp_path / "c.ssp")
    assert r.exit_code == 0 and "problem" not in r.output, r.output
    assert r.output.count("fmpy: valid") == r.output.count("fmu-manipulation-toolbox: valid") == 3, r.output
