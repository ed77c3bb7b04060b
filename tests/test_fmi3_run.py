"""``pmarm run --fmi 3``: the FMI 3.0 editions of the three units in the harness master and in
Ecos give the FMI 2.0 editions' results bit for bit; an engine that cannot load them says so."""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.examples import example_path
from harness.experiments import PAPER_EXPERIMENTS
from harness.run import execute
from harness.scenario import load_scenario


def _columns(outcome) -> dict:
    r = outcome.result
    assert outcome.stop == "completed", outcome.error
    return {"time": np.asarray(r.time), **{k: np.asarray(v) for k, v in r.columns.items()}}


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("name", [e[0] for e in PAPER_EXPERIMENTS])
def test_the_fmi3_units_give_the_fmi2_results_bit_for_bit(name, coupling):
    sc = load_scenario(example_path(name), coupling=coupling)
    two, three = (_columns(execute(sc, "harness", fmi=fmi)) for fmi in (2, 3))
    assert two.keys() == three.keys() and len(two) > 20
    for k in two:
        np.testing.assert_array_equal(three[k], two[k], err_msg=k)  # exact, NaN where NaN


@pytest.mark.integration
def test_the_fmi3_units_in_ecos_give_the_fmi2_results(tmp_path):
    pytest.importorskip("ecospy")
    sc = load_scenario(example_path("circle_set1"))
    two, three = (_columns(execute(sc, "ecos", fmi=fmi)) for fmi in (2, 3))
    for k in two:
        np.testing.assert_array_equal(three[k], two[k], err_msg=k)


@pytest.mark.parametrize("engine, says", [
    ("libcosim", "error: --fmi 3: the libcosim engine loads FMI 2.0 units only"),
    ("reference", "error: --fmi 3: the reference engine runs no FMUs"),
])
def test_an_engine_that_cannot_load_the_fmi3_units_is_refused_before_anything(engine, says, tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["run", "--example", "circle_set1", "--fmi", "3", "--engine", engine, "--out", str(out)])
    assert r.exit_code == 2 and r.output.strip().splitlines() == [says], r.output
    assert not out.exists()


def test_fmi_with_an_ssp_is_refused(tmp_path):
    ssp = tmp_path / "s.ssp"
    ssp.write_bytes(b"not read")
    r = CliRunner().invoke(cli, ["run", "--ssp", str(ssp), "--fmi", "3", "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "--fmi" in r.output and "cannot be combined" in r.output, r.output
