"""Nothing a user has is lost: an output that is an input of the same command (the same path,
through a symlink, a hard link, or inside an input folder), or an empty one, is refused up
front (one ``error:`` line naming both, exit 2, every file as it was); a run's results appear
whole or not at all, and a failed write (a full disk) keeps the previous ones byte-identical.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import cli

SHORT = '[path]\nkind = "circle"\n[experiment]\nstop_time = 0.2\ntransient = 0.1\n'
PATH_CSV = "t,x,y\n" + "".join(f"{k / 10},0.35,0.3\n" for k in range(11))
RUN = ["run", "--engine", "reference", "--no-plots"]

# id, the command's arguments (in the test's folder: sc.toml, p.csv, fm/ with the three FMUs,
# o/results.csv of an earlier run, sweep/ a sweep's folder), the output flag, the input flag
CASES = [
    ("run-log-is-scenario", [*RUN, "sc.toml", "--out", "o", "--log-file", "sc.toml"], "--log-file", "SCENARIO"),
    ("run-log-hardlink-scenario", [*RUN, "sc.toml", "--out", "o", "--log-file", "hard.log"], "--log-file", "SCENARIO"),
    ("run-log-symlink-scenario", [*RUN, "sc.toml", "--out", "o", "--log-file", "sym.log"], "--log-file", "SCENARIO"),
    ("run-log-is-path-csv", [*RUN, "sc.toml", "--path-csv", "p.csv", "--out", "o", "--log-file", "p.csv"],
     "--log-file", "--path-csv"),
    ("run-log-is-fmu", [*RUN, "sc.toml", "--fmu-dir", "fm", "--out", "o", "--log-file", "fm/PMArmPlant.fmu"],
     "--log-file", "--fmu-dir"),
    ("run-log-is-ssp", ["run", "--ssp", "s.ssp", "--out", "o", "--log-file", "s.ssp"], "--log-file", "--ssp"),
    ("run-log-is-scenario-path-csv", [*RUN, "withcsv.toml", "--out", "o", "--log-file", "p.csv"],
     "--log-file", "path_csv"),
    ("run-path-csv-in-out", [*RUN, "sc.toml", "--path-csv", "o/results.csv", "--out", "o"], "--out", "--path-csv"),
    ("run-log-hardlink-fmu", [*RUN, "sc.toml", "--fmu-dir", "fm", "--out", "o", "--log-file", "fmu.log"],
     "--log-file", "--fmu-dir"),
    ("run-log-is-results", [*RUN, "sc.toml", "--out", "o", "--log-file", "o/results.csv"], "--log-file", "--out"),
    ("run-out-empty", [*RUN, "sc.toml", "--out", ""], "--out", None),
    ("run-log-empty", [*RUN, "sc.toml", "--out", "o", "--log-file", ""], "--log-file", None),
    ("export-ssp-onto-fmu", ["export-ssp", "sc.toml", "--fmu-dir", "fm", "--out", "fm/PMArmPlant.fmu"], "--out", "--fmu-dir"),
    ("export-ssp-onto-scenario", ["export-ssp", "sc.toml", "--fmu-dir", "fm", "--out", "sc.toml"], "--out", "SCENARIO"),
    ("export-ssp-onto-path-csv", ["export-ssp", "sc.toml", "--path-csv", "p.csv", "--fmu-dir", "fm", "--out", "p.csv"],
     "--out", "--path-csv"),
    ("export-ssp-out-empty", ["export-ssp", "sc.toml", "--fmu-dir", "fm", "--out", ""], "--out", None),
    ("reproduce-out-is-fmu-dir", ["reproduce", "--fmu-dir", "fm", "--out", "fm"], "--out", "--fmu-dir"),
    ("reproduce-log-is-fmu", ["reproduce", "--fmu-dir", "fm", "--out", "r", "--log-file", "fm/PMArmPlant.fmu"],
     "--log-file", "--fmu-dir"),
    ("reproduce-out-empty", ["reproduce", "--out", ""], "--out", None),
    ("sweep-log-is-scenario", ["sweep", "sc.toml", "-n", "1", "--workers", "0", "--engine", "reference", "--no-plots",
                               "--out", "w", "--log-file", "sc.toml"], "--log-file", "SCENARIO"),
    ("sweep-out-is-fmu-dir", ["sweep", "sc.toml", "-n", "1", "--workers", "0", "--fmu-dir", "fm", "--no-plots",
                              "--out", "fm"], "--out", "--fmu-dir"),
    ("sweep-out-empty", ["sweep", "sc.toml", "-n", "1", "--workers", "0", "--out", ""], "--out", None),
    ("crosscheck-scenario-in-out", ["crosscheck", "o/crosscheck.json", "--hosts", "harness", "--out", "o"],
     "--out", "SCENARIO"),
    ("crosscheck-work-holds-scenario", ["crosscheck", "o/work/sc.toml", "--hosts", "harness", "--keep-work", "--out", "o"],
     "--out", "SCENARIO"),
    ("crosscheck-out-empty", ["crosscheck", "sc.toml", "--hosts", "harness", "--out", ""], "--out", None),
    ("build-path-csv-in-out", ["build", "--path-csv", "fm/p.csv", "--out", "fm"], "--out", "--path-csv"),
    ("build-closed-loop-scenario-in-out", ["build", "--closed-loop", "fm/sc.toml", "--out", "fm"], "--out", "SCENARIO"),
    ("build-out-empty", ["build", "--out", ""], "--out", None),
    ("study-docs-is-sweep-dir", ["study", "sweep", "sweep"], "DOCS", "SWEEP_DIR"),
    ("study-docs-empty", ["study", "sweep", ""], "DOCS", None),
]


@pytest.fixture(scope="module")
def inputs_folder(tmp_path_factory, built_fmus) -> Path:
    """A folder with every input the rows name, built once (copied per row)."""
    root = tmp_path_factory.mktemp("inputs")
    (root / "sc.toml").write_text(SHORT)
    (root / "p.csv").write_text(PATH_CSV)
    (root / "withcsv.toml").write_text('[path]\ncsv = "p.csv"\n[experiment]\nstop_time = 0.2\ntransient = 0.1\n')
    os.link(root / "sc.toml", root / "hard.log")
    os.symlink("sc.toml", root / "sym.log")
    (root / "fm").mkdir()
    for path in built_fmus.values():
        shutil.copyfile(path, root / "fm" / path.name)
    shutil.copyfile(root / "p.csv", root / "fm" / "p.csv")
    shutil.copyfile(root / "sc.toml", root / "fm" / "sc.toml")
    (root / "o").mkdir()
    (root / "o" / "results.csv").write_text(PATH_CSV)
    (root / "o" / "work").mkdir()
    (root / "o" / "work" / "sc.toml").write_text(SHORT)
    (root / "o" / "crosscheck.json").write_text(SHORT)  # a scenario named as a crosscheck's file
    (root / "sweep").mkdir()
    for name in ("summary.json", "sweep.sqlite"):
        (root / "sweep" / name).write_text("{}\n")
    (root / "s.ssp").write_bytes(b"PK\x05\x06" + bytes(18))  # an SSP the command must not reach
    return root


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (os.readlink(p).encode() if p.is_symlink() else p.read_bytes())
            for p in sorted(root.rglob("*")) if p.is_symlink() or p.is_file()}


@pytest.mark.parametrize("case, args, out_flag, in_flag", CASES, ids=[c[0] for c in CASES])
def test_an_output_that_is_an_input_is_refused(inputs_folder, tmp_path, monkeypatch, case, args, out_flag, in_flag):
    work = tmp_path / "w"
    shutil.copytree(inputs_folder, work, symlinks=True)
    (work / "hard.log").unlink()  # copytree copies a hard link as a file of its own
    os.link(work / "sc.toml", work / "hard.log")
    os.link(work / "fm" / "PMArmPlant.fmu", work / "fmu.log")
    monkeypatch.chdir(work)
    before = _tree(work)
    res = CliRunner().invoke(cli, args)
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2, (res.exit_code, res.output)
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    assert out_flag in lines[0] and (in_flag is None or in_flag in lines[0]), lines[0]
    assert "Traceback" not in res.output
    assert _tree(work) == before  # nothing written, nothing replaced


# -- a failed write keeps the previous results ---------------------------------------------

FAIL_ON_SECOND_WRITE = textwrap.dedent("""
    import errno, os
    import harness.results as r
    _write, calls = r.write_atomic, []
    def write_atomic(path, writer, mode="w", **kw):
        calls.append(path)
        if len(calls) == int(os.environ["PMARM_FAIL_AT"]):
            with open(path, "w") as f:
                f.write("half")  # what a full disk leaves: a part of the file
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return _write(path, writer, mode, **kw)
    r.write_atomic = write_atomic
    import harness.plots as p
    p.write_atomic = write_atomic
""")


def _run_pmarm(args, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, **(env or {})})


@pytest.mark.parametrize("fail_at", [1, 2, 3])
def test_a_full_disk_keeps_the_previous_run_byte_identical(tmp_path, fail_at):
    """The second run fails writing its 1st, 2nd or 3rd file (results.csv, summary.json,
    the first figure): one line, exit 1, and OUT holds the first run's files as they were,
    the user's file beside them, nothing half-written."""
    (tmp_path / "sc.toml").write_text(SHORT)
    first = _run_pmarm(["run", "sc.toml", "--engine", "reference", "--out", "o"], tmp_path)
    assert first.returncode == 0, first.stderr
    (tmp_path / "o" / "notes.txt").write_text("mine\n")
    before = _tree(tmp_path / "o")
    assert {"results.csv", "summary.json", "path.png", "notes.txt"} <= set(before)
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(FAIL_ON_SECOND_WRITE)
    (tmp_path / "sc.toml").write_text(SHORT.replace("0.2", "0.3"))  # other results
    env = {"PYTHONPATH": os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])]),
           "PMARM_FAIL_AT": str(fail_at)}
    second = _run_pmarm(["run", "sc.toml", "--engine", "reference", "--out", "o"], tmp_path, env)
    assert second.returncode == 1, (second.returncode, second.stderr)
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "No space left on device" in lines[0], second.stderr
    assert _tree(tmp_path / "o") == before
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == sorted(before)  # no staging folder left


def test_a_run_without_figures_removes_the_previous_figures_only(tmp_path):
    """A folder never mixes two runs: --no-plots after a run with figures removes its
    figures once the new files are in place; a file of the user's stays."""
    (tmp_path / "sc.toml").write_text(SHORT)
    assert _run_pmarm(["run", "sc.toml", "--engine", "reference", "--out", "o"], tmp_path).returncode == 0
    (tmp_path / "o" / "notes.txt").write_text("mine\n")
    assert _run_pmarm([*RUN, "sc.toml", "--out", "o"], tmp_path).returncode == 0
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["notes.txt", "results.csv", "summary.json"]



@pytest.mark.parametrize("inputs, files, folders", [
    ({"SCENARIO": "sc.toml"}, {"--log-file": "run.log"}, {"--out": (".", ("results.csv", "summary.json"))}),
    ({"--fmu-dir": ("fm", "*.fmu")}, {"--log-file": "fm/run.log"}, {"--out": ("fm", ("results.csv",))}),
    ({"--path-csv": "o/mine.csv"}, {}, {"--out": ("o", ("results.csv", "summary.json"))}),
    ({"SCENARIO": "sc.toml"}, {"--log-file": "o/run.log"}, {"--out": ("o", ("results.csv",))}),
], ids=["out-beside-scenario", "log-beside-fmus", "own-csv-in-out", "log-in-out"])
def test_outputs_beside_inputs_are_accepted(inputs_folder, monkeypatch, inputs, files, folders):
    """Only what would replace an input is refused: a file beside it, or a folder that holds
    inputs the command does not write over, is fine."""
    from harness.writable import check_outputs

    monkeypatch.chdir(inputs_folder)
    check_outputs({k: (Path(v[0]), v[1]) if isinstance(v, tuple) else Path(v) for k, v in inputs.items()},
                  {k: Path(v) for k, v in files.items()}, {k: (Path(p), n) for k, (p, n) in folders.items()})
