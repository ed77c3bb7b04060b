"""What `pmarm run` leaves for the user: every output in results.csv (Booleans too),
files with the user's umask, the units' log messages on stderr, `--ssp` on any engine."""
from __future__ import annotations

import os
import stat

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import cli
from harness.cosim.observers import Recorder
from harness.cosim.slave import VariableInfo
from harness.results import Result, write_atomic, write_json


def invoke(args, **kwargs):
    return CliRunner(**kwargs).invoke(cli, [str(a) for a in args], catch_exceptions=False)


# ------------------------------------------------------------------ files and the umask


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_result_files_get_the_users_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "a.csv", lambda f: f.write("x\n"))
        write_json(tmp_path / "b.json", {"a": 1})
        Result(np.array([0.0]), {"u.y": np.array([1.0])}).to_csv(tmp_path / "c.csv")
    finally:
        os.umask(old)
    for name in ("a.csv", "b.json", "c.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.json", "c.csv"]  # no temporary left


# ------------------------------------------------------------------ the recorder, every type


class _Port:
    def __init__(self, slave, names):
        self.slave, self.names = slave, names
        self.values = [0] * len(names)

    def read(self):
        self.values[:] = [self.slave.values[n] for n in self.names]
        return self.values


class _Unit:
    def __init__(self, name, types):
        self.name = name
        self.variables = {n: VariableInfo(n, i, t, "output", "discrete", unit="m" if t == "Real" else "")
                          for i, (n, t) in enumerate(types.items())}
        self.values = {n: 0 for n in types}
        self.ports = []

    def port(self, names):
        self.ports.append(names)
        return _Port(self, names)


def test_recorder_records_integers_and_booleans_in_the_order_asked():
    u = _Unit("u", {"r": "Real", "flag": "Boolean", "n": "Integer", "s": "Real", "text": "String"})
    rec = Recorder({"u": u}, ["u.flag", "u.r", "u.n", "u.s"], n_steps=2)
    rec.open()
    assert sorted(map(tuple, u.ports)) == [("flag",), ("n",), ("r", "s")]  # one port per type
    for k, (r, flag, n, s) in enumerate([(0.5, True, 3, -1.0), (1.5, False, -7, 2.0), (2.5, True, 0, 4.0)]):
        u.values.update(r=r, flag=flag, n=n, s=s)
        rec.observe(k)
    res = rec.result(0.0, 0.1, "mock", None)
    assert res.names == ["u.flag", "u.r", "u.n", "u.s"]
    assert list(res["u.flag"]) == [1.0, 0.0, 1.0] and list(res["u.n"]) == [3.0, -7.0, 0.0]
    assert list(res["u.r"]) == [0.5, 1.5, 2.5] and list(res["u.s"]) == [-1.0, 2.0, 4.0]
    assert res.units == {"u.flag": "", "u.r": "m", "u.n": "", "u.s": "m"}
    with pytest.raises(ValueError, match="String"):
        Recorder({"u": u}, ["u.text"], n_steps=1)


# ------------------------------------------------------------------ every output in results.csv


def _fmu_outputs() -> list[str]:
    """"instance.variable" of every output, read from the built FMUs' modelDescription.xml."""
    from fmpy import read_model_description

    from harness.fmu_cache import ensure_fmus

    fmus = ensure_fmus(None)
    return [f"{inst}.{v.name}" for inst, fmu in fmus.items()
            for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"]


@pytest.fixture(scope="module")
def runs_20kg(tmp_path_factory):
    """engine -> results.csv of `pmarm run --example spline_set1_20kg` (pressures leave the band at 1.03 s)."""
    from harness.engines import engine_module
    from harness.errors import EngineUnavailable

    root, cache = tmp_path_factory.mktemp("runs"), {}

    def get(engine: str, *flags) -> Result:
        key = (engine, *flags)
        if key not in cache:
            try:
                engine_module(engine)
            except EngineUnavailable as exc:
                pytest.skip(str(exc))
            out = root / "-".join(key)
            r = invoke(["run", "--example", "spline_set1_20kg", "--engine", engine, *flags, "--no-plots", "--out", out])
            assert r.exit_code == 0, r.output
            cache[key] = Result.from_csv(out / "results.csv")
        return cache[key]

    return get


@pytest.mark.integration
@pytest.mark.parametrize("engine", ["harness", "reference", "libcosim", "ecos"])
def test_results_csv_has_a_column_for_every_output_of_every_unit(engine, runs_20kg):
    r = runs_20kg(engine)
    expected = _fmu_outputs()
    assert "plant.pressure_in_band" in expected and len(expected) == 27
    assert r.names == expected  # modelDescription order, whatever the engine
    band = r["plant.pressure_in_band"]
    assert set(band) == {0.0, 1.0}  # a Boolean, as 0/1; the 20 kg run leaves the band
    P = np.array([r[f"plant.{n}"] for n in ("P_bs", "P_ts", "P_be", "P_te")])
    inside = np.all((P >= 206.844) & (P <= 620.532), axis=0)  # unclamped: applied = commanded
    assert np.array_equal(band, inside.astype(float))  # the flag of the pressures in the same row


@pytest.mark.integration
@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_foreign_pressure_in_band_agrees_with_harness_jacobi(engine, runs_20kg):
    """libcosim cannot record Booleans: its column is derived from the plant's held Δp
    (harness.paper.DERIVED_OUTPUTS) and equals the unit's own flag, as harness-Jacobi records it."""
    a, b = runs_20kg(engine)["plant.pressure_in_band"], runs_20kg("harness", "--coupling", "jacobi")["plant.pressure_in_band"]
    changed = np.flatnonzero(a != b)
    if engine == "libcosim":
        assert changed.size == 0
    else:  # one row earlier in Ecos, at the excursion's start
        assert changed.size == 1 and a[changed[0]] == 0.0 and b[changed[0]] == 1.0
