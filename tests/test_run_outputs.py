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
    (harness.engines.outputs.DERIVED_OUTPUTS) and equals the unit's own flag, as harness-Jacobi records it."""
    a, b = runs_20kg(engine)["plant.pressure_in_band"], runs_20kg("harness", "--coupling", "jacobi")["plant.pressure_in_band"]
    changed = np.flatnonzero(a != b)
    if engine == "libcosim":
        assert changed.size == 0
    else:  # one row earlier in Ecos, at the excursion's start
        assert changed.size == 1 and a[changed[0]] == 0.0 and b[changed[0]] == 1.0


# ------------------------------------------------------------------ the units' messages


def _pmarm(*args, cwd=None):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd)


BAND_WARNING = r"^warning: plant at t = 1\.03 s: from t = 1\.03 s the commanded pressures leave the valid band"


@pytest.mark.integration
def test_unit_warnings_reach_stderr_with_instance_and_time(tmp_path):
    """The 20 kg set-1 run leaves the pressure band at t = 1.03 s: the plant's warning is on
    stderr, once, naming the instance and the time; stderr is no terminal, so no progress bar."""
    import re

    p = _pmarm("run", "--example", "spline_set1_20kg", "--no-plots", "--out", tmp_path / "o", "--log-file", tmp_path / "run.log")
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    assert len([line for line in lines if re.match(BAND_WARNING, line)]) == 1, p.stderr
    assert all(line.startswith("warning: plant at t = ") for line in lines), p.stderr  # no bar, no other noise
    assert "P_bs = 206.836 kPa" in p.stderr  # the unit's own words
    logged = (tmp_path / "run.log").read_text().splitlines()
    assert len(logged) == 1 and re.search(BAND_WARNING[1:], logged[0]) and re.match(r"\d{4}-\d\d-\d\d ", logged[0])
    assert p.stdout.startswith(str(tmp_path / "o"))  # the summary line


@pytest.mark.integration
@pytest.mark.parametrize("flags, shown", [(["--log-level", "error"], False), (["-q"], False), (["--log-level", "info"], True)])
def test_log_level_and_quiet(tmp_path, flags, shown):
    r = invoke(["run", "--example", "spline_set1_20kg", "--no-plots", "--out", tmp_path / "o", *flags])
    assert r.exit_code == 0, r.output
    assert ("leave the valid band" in r.stderr) == shown
    assert (r.stdout == "") == ("-q" in flags)
    assert (tmp_path / "o" / "results.csv").is_file()


@pytest.mark.integration
def test_units_messages_go_through_logging_not_print(caplog, capfd):
    """harness modules never print: the message is a logging record of ``pmarm.fmu.plant``
    carrying the instance and the simulation time."""
    import logging

    from harness.engines import run_scenario
    from harness.examples import example_path
    from harness.scenario import load_scenario

    with caplog.at_level(logging.INFO, logger="pmarm"):
        r = run_scenario(load_scenario(example_path("spline_set1_20kg")), engine="harness")
    assert r.error is None
    records = [x for x in caplog.records if x.name == "pmarm.fmu.plant"]
    assert [(x.levelno, x.instance, x.sim_time, x.fmi_status) for x in records] == [(logging.WARNING, "plant", 1.03, "warning")]
    assert records[0].getMessage().startswith("from t = 1.03 s the commanded pressures leave")
    assert capfd.readouterr() == ("", "")


def test_progress_only_on_a_terminal_unless_asked(monkeypatch):
    from harness.cli.common import Output

    class Tty:
        def __init__(self, tty):
            self.tty = tty

        def isatty(self):
            return self.tty

        def write(self, s):
            pass

    for tty in (False, True):
        monkeypatch.setattr("sys.stderr", Tty(tty))
        assert Output().progress is tty
        assert Output(progress=True).progress is True and Output(progress=False).progress is False
        assert Output(quiet=True, progress=True).progress is False
        assert Output(progress=False).progress_bar("x")[0] is None


# ------------------------------------------------------------------ run --ssp on an engine


@pytest.fixture(scope="module")
def ssp_20kg(tmp_path_factory):
    """`pmarm export-ssp --example spline_set1_20kg --coupling jacobi` (FMUs from the cache)."""
    out = tmp_path_factory.mktemp("ssp") / "arm.ssp"
    r = invoke(["export-ssp", "--example", "spline_set1_20kg", "--coupling", "jacobi", "--out", out])
    assert r.exit_code == 0, r.output
    return out


def _foreign_ssp_without_annotation(ssp, tmp_path):
    """A copy of ``ssp`` as another tool would write it: no pmarm annotation."""
    import zipfile

    from lxml import etree

    from harness.ssp import NS_SSC, PMARM_ANNOTATION_TYPE, read_pmarm_experiment

    out = tmp_path / "foreign.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                root = etree.fromstring(data)
                for ann in root.iter(f"{{{NS_SSC}}}Annotation"):
                    if ann.get("type") == PMARM_ANNOTATION_TYPE:
                        ann.getparent().remove(ann)
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            zout.writestr(item, data)
    return out, root, read_pmarm_experiment(out)


@pytest.mark.integration
def test_export_ssp_writes_the_coupling_and_run_ssp_reads_it_back(ssp_20kg, tmp_path, runs_20kg):
    from fmpy.ssp.ssd import read_ssd

    from harness.ssp import read_pmarm_experiment

    assert read_pmarm_experiment(ssp_20kg) == {"coupling": "jacobi", "transient": 1.0}
    read_ssd(str(ssp_20kg), validate=True)  # still schema-valid SSP 1.0 with our annotation
    default = tmp_path / "default.ssp"
    assert invoke(["export-ssp", "--example", "spline_set1_20kg", "--out", default]).exit_code == 0
    assert read_pmarm_experiment(default) == {"coupling": "gauss-seidel", "transient": 1.0}
    foreign, _, settings = _foreign_ssp_without_annotation(ssp_20kg, tmp_path)
    assert settings == {}
    r = invoke(["run", "--ssp", ssp_20kg, "--no-plots", "--out", tmp_path / "o"])
    assert r.exit_code == 0, r.output
    a, b = Result.from_csv(tmp_path / "o" / "results.csv"), runs_20kg("harness", "--coupling", "jacobi")
    assert a.names == b.names and all(np.array_equal(a[n], b[n]) for n in a.names)  # Jacobi, bit for bit
    assert not np.array_equal(a["plant.theta1"], runs_20kg("harness")["plant.theta1"])  # not Gauss–Seidel
    r = invoke(["run", "--ssp", foreign, "--no-plots", "--out", tmp_path / "f"])  # no annotation: Gauss–Seidel
    assert r.exit_code == 0, r.output
    assert np.array_equal(Result.from_csv(tmp_path / "f" / "results.csv")["plant.theta1"], runs_20kg("harness")["plant.theta1"])


@pytest.mark.integration
@pytest.mark.parametrize("engine", ["ecos", "libcosim"])
def test_run_ssp_runs_in_the_chosen_engine(engine, ssp_20kg, tmp_path, runs_20kg):
    """`run --ssp FILE --engine ecos` runs the file in Ecos: its own time grid (Ecos adds
    t += h: 6e-14 s off at 5 s, libcosim's nanoseconds < 1e-15 s), the summary says the
    engine, and the arm equals harness-Jacobi's to 1e-9 rad."""
    import json

    from harness.engines import engine_module
    from harness.errors import EngineUnavailable

    try:
        engine_module(engine)
    except EngineUnavailable as exc:
        pytest.skip(str(exc))
    r = invoke(["run", "--ssp", ssp_20kg, "--engine", engine, "--no-plots", "--out", tmp_path / "o"])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["engine"] == engine and summary["scenario"] == {"ssp": str(ssp_20kg)}
    a, b = Result.from_csv(tmp_path / "o" / "results.csv"), runs_20kg("harness", "--coupling", "jacobi")
    assert a.names == b.names and len(a.time) == len(b.time) == 501
    dt = np.max(np.abs(a.time - b.time))  # harness: t0 + k h; libcosim: integer ns; Ecos: t += h
    assert dt < 1e-12 and (dt > 2e-15) == (engine == "ecos")
    for n in ("plant.theta1", "plant.theta2", "plant.dtheta1", "plant.dtheta2"):
        assert np.max(np.abs(a[n] - b[n])) < 1e-9, n
    assert set(a["plant.pressure_in_band"]) == {0.0, 1.0}


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--mass", "20"], "--mass"),
        (["--example", "spline_set1"], "--example"),
        (["--path", "line", "--coefficients", "set2"], "--path, --coefficients"),
        (["--fmu-dir", "."], "--fmu-dir"),
        (["scenario.toml"], "SCENARIO"),
    ],
)
def test_scenario_flags_with_ssp_are_refused_with_one_line(tmp_path, flags, named):
    ssp = tmp_path / "any.ssp"
    ssp.write_bytes(b"not read: refused before")
    (tmp_path / "scenario.toml").write_text("")
    p = _pmarm("run", "--ssp", ssp, *flags, "--out", tmp_path / "o", "--log-file", tmp_path / "l" / "run.log", cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --ssp runs the SSP's own system: {named} cannot"), p.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "l").exists()  # nothing written


def test_write_ssp_refuses_unknown_experiment_keys(tmp_path):
    from harness.errors import SspError
    from harness.fmu_cache import ensure_fmus
    from harness.paper import paper_system
    from harness.ssp import write_ssp
    from pmarm_models.reference import paper_loop

    system = paper_system(paper_loop("spline", "set1"), ensure_fmus(None))
    with pytest.raises(SspError, match=r"unknown keys \['step'\]"):
        write_ssp(system, tmp_path / "x.ssp", experiment={"coupling": "jacobi", "step": 0.1})
    assert not (tmp_path / "x.ssp").exists()


def test_reference_engine_runs_no_ssp(tmp_path):
    ssp = tmp_path / "any.ssp"
    ssp.write_bytes(b"")
    p = _pmarm("run", "--ssp", ssp, "--engine", "reference", "--out", tmp_path / "o")
    assert p.returncode == 2 and p.stderr.startswith("error: --ssp: the reference engine runs scenarios, not SSPs")
    assert not (tmp_path / "o").exists()


def test_libcosim_printed_unit_messages_are_forwarded_to_logging(caplog):
    import logging

    from harness.engines.foreign import forward_log

    printed = (
        "[2026-12-15 19:57:29.075497] [0x00007fabdc9ff6c0] [warning] [FMI status=warning, category=logStatusWarning] "
        "PMArmPlant 'plant': from t = 1.05 s the commanded pressures leave the valid band\n"
        "[2026-12-15 19:57:29.1] [0x1] [error] Simulation error: trajectory: Step not complete\n"
        "some other line\n"
    )
    with caplog.at_level(logging.DEBUG, logger="pmarm"):
        forward_log("libcosim", printed)
    got = [(r.name, r.levelno, getattr(r, "instance", None), r.getMessage()) for r in caplog.records]
    assert got == [
        ("pmarm.engine.libcosim", logging.WARNING, "plant", "from t = 1.05 s the commanded pressures leave the valid band"),
        ("pmarm.engine.libcosim", logging.ERROR, None, "Simulation error: trajectory: Step not complete"),
        ("pmarm.engine.libcosim", logging.DEBUG, None, "some other line"),
    ]
