"""`pmarm run --ssp` on SSP systems of the C test FMUs (FMI 2.0 and 3.0): each unit alone
equals fmpy.simulate_fmu at the same step, mixed systems run, refused ones give one line."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from harness.results import Result

from any_ssp import make_ssp

H, STOP = 0.01, 0.5
ALONE = [  # (model, FMI version, parameters, compared outputs)
    ("lag", 2, {"T": 0.3, "k": 1.5, "u": 2.0}, ["y"]),
    ("lag", 3, {"T": 0.3, "k": 1.5, "u": 2.0}, ["y"]),
    ("counter", 2, {"increment": 2}, ["count", "odd"]),
    ("counter", 3, {"increment": 2}, ["count", "odd"]),
    ("table", 2, {}, ["y", "rows"]),
    ("table", 3, {}, ["y", "rows"]),
    ("feedthrough", 2, {"in_float64": 1.25, "in_int32": -3, "in_boolean": True, "in_string": "four"},
     ["out_float64", "out_int32", "out_boolean", "out_string_length"]),
    ("feedthrough", 3, {"in_float64": 1.25, "in_int8": -3, "in_uint16": 7, "in_boolean": True, "in_string": "four"},
     ["out_float64", "out_int8", "out_uint16", "out_boolean", "out_string_length"]),
]


def pmarm(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


@pytest.mark.parametrize("model,version,params,outputs", ALONE, ids=[f"{m}-fmi{v}" for m, v, _, _ in ALONE])
def test_unit_alone_equals_simulate_fmu(c_fmu, tmp_path, model, version, params, outputs):
    import fmpy

    fmu = c_fmu(model, version)
    ssp = make_ssp(tmp_path / "one.ssp", [("unit", fmu, params)], stop=STOP, step=H)
    out = tmp_path / "out"
    r = pmarm("run", "--ssp", ssp, "--no-plots", "--out", out)
    assert r.returncode == 0, r.stderr
    got = Result.from_csv(out / "results.csv")
    ref = fmpy.simulate_fmu(str(fmu), step_size=H, stop_time=STOP, output_interval=H, start_values=params,
                            output=outputs, fmi_type="CoSimulation")
    assert len(got.time) == len(ref) == round(STOP / H) + 1
    np.testing.assert_allclose(got.time, ref["time"], rtol=0, atol=1e-12)
    for name in outputs:
        np.testing.assert_allclose(got[f"unit.{name}"], ref[name].astype(float), rtol=0, atol=1e-12, err_msg=name)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and "max_error_rad" not in summary  # no plant: no paper metrics


def test_mixed_fmi2_fmi3_chain_step_and_stop_override(c_fmu, tmp_path):
    """Lag (FMI 3.0) → Lag (FMI 2.0) in the harness: the second lags the first (checked
    against the exact discrete recurrence of two lags), --step/--stop-time win over the SSD."""
    ssp = make_ssp(tmp_path / "chain.ssp", [("a", c_fmu("lag", 3), {"T": 0.2, "k": 1.0, "u": 1.0}),
                                            ("b", c_fmu("lag", 2), {"T": 0.1, "k": 3.0})],
                   [("a", "y", "b", "u")], stop=5.0, step=0.1)
    out = tmp_path / "out"
    r = pmarm("run", "--ssp", ssp, "--no-plots", "--out", out, "--step", 0.02, "--stop-time", 1.0)
    assert r.returncode == 0, r.stderr
    got = Result.from_csv(out / "results.csv")
    assert got.time[-1] == pytest.approx(1.0) and len(got.time) == 51
    assert got.units["a.y"] is not None and set(got.names) == {"a.y", "b.y"}
    assert got["a.y"][-1] == pytest.approx(1 - np.exp(-1.0 / 0.2), abs=1e-3)
    assert 0 < got["b.y"][-1] < 3.0 * got["a.y"][-1]  # behind the first lag, gain 3


def test_unconnected_inputs_are_one_warning(c_fmu, tmp_path):
    ssp = make_ssp(tmp_path / "open.ssp", [("a", c_fmu("lag", 2), {}), ("b", c_fmu("lag", 3), {})])
    r = pmarm("run", "--ssp", ssp, "--no-plots", "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    warnings = [line for line in r.stderr.splitlines() if "unconnected" in line]
    assert len(warnings) == 1 and "a.u" in warnings[0] and "b.u" in warnings[0]


@pytest.mark.parametrize("engine,says", [("reference", "the reference engine runs scenarios, not SSPs")])
def test_engine_refuses_by_capability(c_fmu, tmp_path, engine, says):
    ssp = make_ssp(tmp_path / "one.ssp", [("a", c_fmu("lag", 3), {})])
    out = tmp_path / "out"
    r = pmarm("run", "--ssp", ssp, "--no-plots", "--out", out, "--engine", engine)
    assert r.returncode == 2 and says in r.stderr and r.stderr.count("error:") == 1, r.stderr
    assert not out.exists()


def _chain(tmp_path, c_fmu, first: int, second: int):
    return make_ssp(tmp_path / f"chain{first}{second}.ssp", [("a", c_fmu("lag", first), {"T": 0.2, "u": 1.0}),
                                                             ("b", c_fmu("lag", second), {"T": 0.1})],
                    [("a", "y", "b", "u")], stop=1.0, step=0.01)


@pytest.mark.integration
@pytest.mark.parametrize("versions", [(2, 2), (3, 2), (2, 3), (3, 3)], ids=lambda v: f"fmi{v[0]}-fmi{v[1]}")
def test_mixed_system_in_ecos_equals_harness_jacobi(c_fmu, tmp_path, versions):
    """Ecos (Jacobi) and our master under Jacobi agree on FMI 2.0 / 3.0 chains to rounding."""
    from harness.engines import engine_module
    from harness.errors import EngineUnavailable

    try:
        engine_module("ecos")
    except EngineUnavailable as exc:
        pytest.skip(str(exc))
    ssp = _chain(tmp_path, c_fmu, *versions)
    runs = {}
    for engine, extra in (("ecos", []), ("harness", ["--coupling", "jacobi"])):
        r = pmarm("run", "--ssp", ssp, "--no-plots", "--out", tmp_path / engine, "--engine", engine, *extra)
        assert r.returncode == 0, r.stderr
        runs[engine] = Result.from_csv(tmp_path / engine / "results.csv")
    assert runs["ecos"].names == runs["harness"].names == ["a.y", "b.y"]
    for name in ("a.y", "b.y"):
        np.testing.assert_allclose(runs["ecos"][name], runs["harness"][name], rtol=0, atol=1e-12)
    assert runs["harness"]["b.y"][-1] > 1.0  # the chain moved (gain 2 of the second lag)


def test_libcosim_refuses_an_fmi3_component_up_front(c_fmu, tmp_path):
    ssp = _chain(tmp_path, c_fmu, 2, 3)
    r = pmarm("run", "--ssp", ssp, "--no-plots", "--out", tmp_path / "o", "--engine", "libcosim")
    assert r.returncode == 2 and r.stderr.count("error:") == 1, r.stderr
    assert "libcosim engine loads FMI 2.0 units only: component b is FMI 3.0" in r.stderr
