"""The error contract, case by case: every user error prints exactly one line ``error: ...``
that names the input, exits 2, writes nothing and never shows a traceback — checked before
any simulation starts. Families: scenario files, flags, paths (CSV), archives (SSP, FMU),
output folders, sweeps, builds.
"""
from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import cli

GOOD = '[path]\nkind = "circle"\n'


def _zip(entries: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return buf.getvalue()


SSD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription '
            'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="s">'
            '<ssd:System name="s"><ssd:Elements>')
SSD_TAIL = "</ssd:Elements></ssd:System></ssd:SystemStructureDescription>"


def _ssd(source: str) -> bytes:
    comp = f'<ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="{source}"/>'
    return (SSD_HEAD + comp + SSD_TAIL).encode()


# file name -> bytes (or str), written into the test's folder before the command runs
FILES = {
    "good.toml": GOOD,
    "bad_syntax.toml": "[arm\nm1 = 3\n",
    "unknown_section.toml": "[muscles]\nF0 = 1.0\n",
    "unknown_key.toml": "[arm]\nmass = 3.0\n",
    "bool_mass.toml": "[arm]\nm1 = true\n",
    "string_mass.toml": '[arm]\nm1 = "10"\n',
    "inf_mass.toml": "[arm]\nm1 = inf\n",
    "nan_step.toml": "[experiment]\nstep = nan\n",
    "negative_mass.toml": "[arm]\nm1 = -1.0\n",
    "zero_length.toml": "[arm]\nl1 = 0.0\n",
    "bad_set.toml": '[shoulder]\nset = "set9"\n',
    "partial_custom.toml": '[elbow]\nset = "custom"\nF0 = 100.0\nF1 = 1.0\n',
    "numbers_without_custom.toml": '[shoulder]\nset = "set1"\nF0 = 100.0\n',
    "negative_pressure.toml": "[nominal]\nP0bs = -5.0\n",
    "zero_pressure.toml": "[nominal]\nP0te = 0.0\n",
    "given_negative_pressure.toml": "[nominal]\nP0ts = -300.0\n",
    "eq_out_of_range.toml": "[nominal]\ntheta2_eq = 4.0\n",
    "stop_before_start.toml": "[experiment]\nstart_time = 2.0\nstop_time = 1.0\n",
    "not_whole_steps.toml": "[experiment]\nstop_time = 1.0\nstep = 0.3\n",
    "float_substeps.toml": "[experiment]\nsubsteps = 2.5\n",
    "zero_substeps.toml": "[experiment]\nsubsteps = 0\n",
    "bad_coupling.toml": '[experiment]\ncoupling = "newton"\n',
    "bad_engine.toml": '[experiment]\nengine = "simulink"\n',
    "bad_record_interval.toml": "[experiment]\nrecord_interval = 0.015\n",
    "huge_run.toml": "[experiment]\nstop_time = 1e6\nstep = 1e-7\n",
    "huge_substeps.toml": "[experiment]\nsubsteps = 100000000\n",
    "small_max_steps.toml": "[experiment]\nmax_steps = 10\n",
    "kind_and_csv.toml": '[path]\nkind = "line"\ncsv = "p.csv"\n',
    "bad_kind.toml": '[path]\nkind = "zigzag"\n',
    "missing_csv.toml": '[path]\ncsv = "nowhere.csv"\n',
    "bad_header_csv.toml": '[path]\ncsv = "hdr.csv"\n',
    "hdr.csv": "a,b,c\n0,0.5,0.3\n",
    "bad_numbers_csv.toml": '[path]\ncsv = "num.csv"\n',
    "num.csv": "t,x,y\n0,0.5,abc\n",
    "empty_csv.toml": '[path]\ncsv = "empty.csv"\n',
    "empty.csv": "",
    "unreachable.toml": '[path]\ncsv = "far.csv"\n',
    "far.csv": "t,x,y\n0,3.0,3.0\n1,3.1,3.0\n2,3.2,3.0\n",
    "binary.toml": bytes(range(256)) * 4,
    "latin1.toml": "name = 'caf\xe9'\n".encode("latin-1"),
    "random.ssp": os.urandom(2048),
    "empty.ssp": _zip({}),
    "no_ssd.ssp": _zip({"resources/x.txt": b"hello"}),
    "truncated.ssp": _zip({"SystemStructure.ssd": _ssd("resources/PMArmPlant.fmu")[:80]}),
    "missing_component.ssp": _zip({"SystemStructure.ssd": _ssd("resources/PMArmPlant.fmu")}),
    "absolute_component.ssp": _zip({"SystemStructure.ssd": _ssd("/etc/passwd")}),
    "escaping_component.ssp": _zip({"SystemStructure.ssd": _ssd("../../outside.fmu")}),
    "random.fmu": os.urandom(2048),
    "empty.fmu": _zip({}),
    "no_md.fmu": _zip({"binaries/linux64/x.so": b"\x7fELF"}),
    "truncated_md.fmu": _zip({"modelDescription.xml": b'<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" mod'}),
    "a_file": "not a folder\n",
    "corrupt_store/sweep.sqlite": os.urandom(4096),
    "fmu_dir/README": "no FMUs here\n",
    "garbage_fmus/PMArmPlant.fmu": os.urandom(512),
    "garbage_fmus/SlidingModeController.fmu": os.urandom(512),
    "garbage_fmus/TrajectorySource.fmu": os.urandom(512),
}

RUN = ["run", "--no-plots", "--out", "out"]
SWEEP = ["sweep", "--samples", "2", "--workers", "0", "--engine", "reference", "--no-plots", "--out", "out"]

# (id, arguments, a substring the one line must contain)
CASES = [
    # -- scenario files ------------------------------------------------------------------
    ("toml-syntax", [*RUN, "bad_syntax.toml"], "bad_syntax.toml: invalid TOML"),
    ("toml-unknown-section", [*RUN, "unknown_section.toml"], "muscles: unknown key"),
    ("toml-unknown-key", [*RUN, "unknown_key.toml"], "arm.mass: unknown key"),
    ("toml-bool-for-number", [*RUN, "bool_mass.toml"], "arm.m1"),
    ("toml-string-for-number", [*RUN, "string_mass.toml"], "arm.m1"),
    ("toml-inf", [*RUN, "inf_mass.toml"], "arm.m1"),
    ("toml-nan", [*RUN, "nan_step.toml"], "experiment.step"),
    ("toml-negative-mass", [*RUN, "negative_mass.toml"], "m1"),
    ("toml-zero-length", [*RUN, "zero_length.toml"], "l1"),
    ("toml-bad-set", [*RUN, "bad_set.toml"], "shoulder.set"),
    ("toml-partial-custom", [*RUN, "partial_custom.toml"], "[elbow] set = \"custom\" needs every coefficient"),
    ("toml-numbers-without-custom", [*RUN, "numbers_without_custom.toml"], "F0 given with set = 'set1'"),
    ("toml-negative-pressure", [*RUN, "negative_pressure.toml"], "P0bs"),
    ("toml-zero-pressure", [*RUN, "zero_pressure.toml"], "P0te"),
    ("toml-given-negative-pressure", [*RUN, "given_negative_pressure.toml"], "P0ts"),
    ("toml-equilibrium-out-of-range", [*RUN, "eq_out_of_range.toml"], "theta2_eq"),
    ("toml-stop-before-start", [*RUN, "stop_before_start.toml"], "stop_time"),
    ("toml-not-whole-steps", [*RUN, "not_whole_steps.toml"], "whole number of steps"),
    ("toml-float-substeps", [*RUN, "float_substeps.toml"], "experiment.substeps"),
    ("toml-zero-substeps", [*RUN, "zero_substeps.toml"], "substeps"),
    ("toml-bad-coupling", [*RUN, "bad_coupling.toml"], "experiment.coupling"),
    ("toml-bad-engine", [*RUN, "bad_engine.toml"], "experiment.engine"),
    ("toml-bad-record-interval", [*RUN, "bad_record_interval.toml"], "record_interval"),
    ("toml-huge-run", [*RUN, "huge_run.toml"], "exceed the limit"),
    ("toml-huge-substeps", [*RUN, "huge_substeps.toml"], "exceed the limit"),
    ("toml-max-steps", [*RUN, "small_max_steps.toml"], "exceed the limit of 10"),
    ("toml-kind-and-csv", [*RUN, "kind_and_csv.toml"], "either kind or csv"),
    ("toml-bad-kind", [*RUN, "bad_kind.toml"], "path.kind"),
    ("toml-missing", [*RUN, "nowhere.toml"], "nowhere.toml"),
    ("toml-binary", [*RUN, "binary.toml"], "binary.toml"),
    ("toml-latin1", [*RUN, "latin1.toml"], "latin1.toml"),
    ("toml-is-a-folder", [*RUN, "fmu_dir"], "fmu_dir"),
    ("example-unknown", [*RUN, "--example", "nope"], "no example 'nope'"),
    ("example-and-scenario", [*RUN, "good.toml", "--example", "circle_set1"], "either SCENARIO or --example"),
    # -- sampled paths --------------------------------------------------------------------
    ("csv-missing", [*RUN, "missing_csv.toml"], "nowhere.csv"),
    ("csv-bad-header", [*RUN, "bad_header_csv.toml"], "hdr.csv"),
    ("csv-bad-numbers", [*RUN, "bad_numbers_csv.toml"], "num.csv"),
    ("csv-empty", [*RUN, "empty_csv.toml"], "empty.csv"),
    ("csv-unreachable", [*RUN, "unreachable.toml"], "out of reach"),
    ("csv-flag-missing", [*RUN, "--path-csv", "nowhere.csv"], "nowhere.csv"),
    ("csv-flag-binary", [*RUN, "--path-csv", "random.fmu"], "random.fmu"),
    # -- flags ----------------------------------------------------------------------------
    ("flag-mass-text", [*RUN, "--mass", "abc"], "--mass"),
    ("flag-mass-negative", [*RUN, "--mass", "-3"], "m1"),
    ("flag-mass-inf", [*RUN, "--mass", "inf"], "m1"),
    ("flag-path", [*RUN, "--path", "zigzag"], "--path"),
    ("flag-coefficients", [*RUN, "--coefficients", "set7"], "--coefficients"),
    ("flag-engine", [*RUN, "--engine", "simulink"], "--engine"),
    ("flag-coupling", [*RUN, "--coupling", "newton"], "--coupling"),
    ("flag-length-unit", [*RUN, "--length-unit", "mm"], "--length-unit"),
    ("flag-max-steps-zero", [*RUN, "--max-steps", "0"], "--max-steps"),
    ("flag-unknown", [*RUN, "--bogus"], "--bogus"),
    ("flag-unknown-command", ["simulate"], "simulate"),
    ("flag-path-and-csv", [*RUN, "--path", "line", "--path-csv", "num.csv"], "--path"),
    # -- archives: SSP and FMU ------------------------------------------------------------
    ("ssp-random-bytes", [*RUN, "--ssp", "random.ssp"], "random.ssp"),
    ("ssp-empty-zip", [*RUN, "--ssp", "empty.ssp"], "empty.ssp"),
    ("ssp-no-ssd", [*RUN, "--ssp", "no_ssd.ssp"], "no_ssd.ssp"),
    ("ssp-truncated-xml", [*RUN, "--ssp", "truncated.ssp"], "truncated.ssp"),
    ("ssp-missing-component", [*RUN, "--ssp", "missing_component.ssp"], "PMArmPlant.fmu"),
    ("ssp-absolute-component", [*RUN, "--ssp", "absolute_component.ssp"], "/etc/passwd"),
    ("ssp-escaping-component", [*RUN, "--ssp", "escaping_component.ssp"], "outside.fmu"),
    ("ssp-is-a-folder", [*RUN, "--ssp", "fmu_dir"], "fmu_dir"),
    ("validate-random-bytes", ["validate", "random.fmu"], "random.fmu"),
    ("validate-empty-zip", ["validate", "empty.fmu"], "empty.fmu"),
    ("validate-no-model-description", ["validate", "no_md.fmu"], "no_md.fmu"),
    ("fmu-dir-without-fmus", [*RUN, "good.toml", "--fmu-dir", "fmu_dir"], "fmu_dir"),
    ("fmu-dir-garbage", [*RUN, "good.toml", "--fmu-dir", "garbage_fmus"], "garbage_fmus"),
    # -- output folders -------------------------------------------------------------------
    ("out-is-a-file", ["run", "good.toml", "--engine", "reference", "--out", "a_file"], "a_file"),
    ("out-below-a-file", ["run", "good.toml", "--engine", "reference", "--out", "a_file/run"], "a_file"),
    ("export-out-is-a-folder", ["export-ssp", "good.toml", "--out", "fmu_dir"], "fmu_dir"),
    ("reproduce-out-is-a-file", ["reproduce", "--out", "a_file"], "a_file"),
    ("build-out-is-a-file", ["build", "--out", "a_file"], "a_file"),
    ("build-bad-csv", ["build", "--out", "b", "--path-csv", "num.csv"], "num.csv"),
    # -- sweeps ---------------------------------------------------------------------------
    ("sweep-samples-zero", [*SWEEP[:2], "0", *SWEEP[3:]], "--samples"),
    ("sweep-spread-too-large", [*SWEEP, "--spread", "1.5"], "--spread"),
    ("sweep-seed-negative", [*SWEEP, "--seed", "-1"], "--seed"),
    ("sweep-paths-unknown", [*SWEEP, "--paths", "spline,zigzag"], "zigzag"),
    ("sweep-paths-empty-item", [*SWEEP, "--paths", "spline,,line"], "--paths"),
    ("sweep-masses-text", [*SWEEP, "--masses", "10,heavy"], "heavy"),
    ("sweep-masses-negative", [*SWEEP, "--masses", "-5"], "--masses"),
    ("sweep-workers-negative", ["sweep", "--samples", "2", "--workers", "-1", "--out", "out"], "--workers"),
    ("sweep-workers-and-scheduler", [*SWEEP, "--scheduler", "tcp://127.0.0.1:1"], "either --workers or --scheduler"),
    ("sweep-timeout-zero", [*SWEEP, "--timeout", "0"], "--timeout"),
    ("sweep-corrupt-store", ["sweep", "--samples", "2", "--workers", "0", "--engine", "reference", "--out", "corrupt_store"],
     "sweep.sqlite"),
    ("sweep-before-transient", [*SWEEP, "stop_before_transient.toml"], "transient"),
    ("sweep-unreachable-path", [*SWEEP, "unreachable.toml"], "every sample would fail"),
    ("sweep-bad-scenario", [*SWEEP, "bool_mass.toml"], "arm.m1"),
]
FILES["stop_before_transient.toml"] = "[experiment]\nstop_time = 0.5\ntransient = 1.0\n"


def _listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    for name, data in FILES.items():
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    return tmp_path


def test_the_catalogue_is_large_and_covers_every_family():
    families = {c[0].split("-")[0] for c in CASES}
    assert len(CASES) >= 60
    assert {"toml", "csv", "flag", "ssp", "validate", "out", "sweep", "build"} <= families
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_line_exit_2_and_no_files(case, workdir):
    _, args, needle = case
    before = _listing(workdir)
    result = CliRunner().invoke(cli, args)
    err = result.stderr
    assert result.exit_code == 2, (result.exit_code, err, result.stdout, result.exception)
    assert "Traceback" not in err + result.stdout
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert needle in lines[0], lines[0]
    assert _listing(workdir) == before, "files were written"


# -- archives whose entries would escape or explode (built here, checked before extraction) --
def _zip_with(path: Path, name: str, data: bytes = b"x", symlink: bool = False) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", b"<fmiModelDescription/>")
        info = zipfile.ZipInfo(name)
        if symlink:
            info.create_system = 3
            info.external_attr = (0o120777 << 16)
        z.writestr(info, data)
    return path


@pytest.mark.parametrize(
    "entry, symlink, needle",
    [("/etc/evil", False, "absolute path"), ("../../evil", False, "leads out of the archive"),
     ("resources/link", True, "symbolic link")],
    ids=["absolute", "dotdot", "symlink"],
)
def test_validate_refuses_escaping_entries_before_extracting(entry, symlink, needle, workdir):
    _zip_with(workdir / "bad.fmu", entry, b"/etc/passwd" if symlink else b"x", symlink)
    before = _listing(workdir)
    result = CliRunner().invoke(cli, ["validate", "bad.fmu"])
    assert result.exit_code == 2, result.stderr
    assert result.stderr.startswith("error: ") and needle in result.stderr and "bad.fmu" in result.stderr
    assert _listing(workdir) == before


def test_an_archive_that_unpacks_beyond_the_limit_is_refused_unopened(tmp_path):
    from harness.archives import MAX_UNPACKED_BYTES, archive_problems

    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", b"0" * 200_000)  # 200 kB unpacked, ~200 bytes packed
    assert bomb.stat().st_size < 2_000
    assert archive_problems(bomb, "SystemStructure.ssd") == []
    (problem,) = archive_problems(bomb, "SystemStructure.ssd", limit=100_000)
    assert "more than the limit of 100000 bytes" in problem
    assert MAX_UNPACKED_BYTES == 1 << 30


def test_a_missing_engine_names_what_to_install(workdir, monkeypatch):
    from harness.engines import ecos

    monkeypatch.setattr(ecos, "available", lambda: "the ecos engine needs ecospy: pip install 'pmarm[engines]'")
    before = _listing(workdir)
    result = CliRunner().invoke(cli, ["run", "good.toml", "--engine", "ecos", "--out", "out"])
    assert result.exit_code == 2
    assert result.stderr == "error: the ecos engine needs ecospy: pip install 'pmarm[engines]'\n"
    assert _listing(workdir) == before


def test_too_many_workers_are_capped_with_a_warning(tmp_path):
    """cap_workers is a pure function; the command prints its note before anything starts
    (here the store is held by another sweep, so no worker ever starts)."""
    from harness.sweep.executors import MAX_WORKERS_PER_CORE, cap_workers, default_workers
    from harness.sweep.lock import StoreLock

    limit = MAX_WORKERS_PER_CORE * default_workers()
    assert cap_workers(1000) == (limit, f"--workers 1000 is more than 4 per core: using {limit}")
    assert cap_workers(limit) == (limit, None) and cap_workers(0) == (0, None) and cap_workers(None) == (None, None)
    (tmp_path / "o").mkdir()
    with StoreLock(tmp_path / "o" / "sweep.sqlite"):
        result = CliRunner().invoke(cli, ["sweep", "--samples", "2", "--workers", "1000", "--engine", "reference",
                                          "--no-plots", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.stderr
    warning, error = result.stderr.strip().splitlines()
    assert warning == f"warning: --workers 1000 is more than 4 per core: using {limit}"
    assert error.startswith("error: ") and "is in use by another sweep" in error
