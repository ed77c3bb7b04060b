"""The FMI 3.0 editions outside fmpy's comfort: a plain C host with no Python variables set
(the shim finds libpython), a host process that imported another pmarm_models, and the
memory kept per instantiate/free cycle."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, native_env, run_c_host, unpack

pytestmark = pytest.mark.integration

HOST3 = Path(__file__).resolve().parent / "host3.c"
PLANT_SETS = {"m1": 12.0, "theta1_0": -0.7, "dtheta2_0": 0.2, "dp_s": 20.0, "dp_e": -15.0}
PLANT_GETS = ["theta1", "theta2", "dtheta1", "dtheta2", "P_bs", "P_te", "tau_s"]


@pytest.fixture(scope="module")
def editions(tmp_path_factory) -> tuple[dict[str, Path], dict[str, Path]]:
    from fmus.build import build_fmus

    root = tmp_path_factory.mktemp("editions")
    return build_fmus(root / "fmi2"), build_fmus(root / "fmi3", fmi=3)


@pytest.fixture(scope="module")
def host3(cc, tmp_path_factory) -> Path:
    from fmus.native.shim import FMI3_HEADERS

    exe = tmp_path_factory.mktemp("host3") / "host3"
    proc = subprocess.run([cc, "-O2", "-Wall", "-Wextra", "-Werror", f"-I{FMI3_HEADERS}", str(HOST3), "-o", str(exe),
                           "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


def _run_host3(host3: Path, fmu: Path, workdir: Path, n: int, h: float, t0: float, sets: dict, gets: list[str]):
    import fmpy

    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cmd = [str(host3), str(unpack(fmu, workdir)), md.coSimulation.modelIdentifier, md.instantiationToken, str(n),
           repr(h), repr(t0), *(f"{vr[k]}={float(v)!r}" for k, v in sets.items()), *(str(vr[g]) for g in gets)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=native_env())
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    return np.array([[float(x) for x in line.split(",")] for line in lines[1:]]), proc.stderr


def test_the_c_host_runs_the_fmi3_plant_as_the_fmi2_one(host3, host_exe, editions, tmp_path):
    """No Python in the host, no Python variables: the shim embeds the recorded libpython;
    the FMI 3.0 plant's rows equal the FMI 2.0 plant's in harness/crosscheck/host.c."""
    two, three = editions
    rows3, log = _run_host3(host3, three["PMArmPlant"], tmp_path / "u3", 100, 0.01, 0.0, PLANT_SETS, PLANT_GETS)
    assert "fmi3GetVersion() = 3.0" in log
    rows2 = run_c_host(host_exe, two["PMArmPlant"], tmp_path / "u2", 100, 0.01, PLANT_SETS, PLANT_GETS)
    assert rows3.shape == (101, len(PLANT_GETS) + 1)
    assert np.array_equal(rows3, rows2)
    assert not np.array_equal(rows3[0], rows3[-1])  # the arm moved


def test_the_c_host_starts_the_trajectory_at_the_start_time(host3, editions, tmp_path):
    three = editions[1]["TrajectorySource"]
    late, _ = _run_host3(host3, three, tmp_path / "a", 10, 0.01, 1.5, {}, ["x_ref", "y_ref"])
    early, _ = _run_host3(host3, three, tmp_path / "b", 160, 0.01, 0.0, {}, ["x_ref", "y_ref"])
    assert late[0, 0] == 1.5
    assert np.allclose(late[0, 1:], early[150, 1:], rtol=0, atol=1e-12)  # x(1.5 s), not x(0)


_CONTAMINATED = r"""
import json, sys
if len(sys.argv) > 2:
    sys.path.insert(0, sys.argv[2])
    import pmarm_models.muscle, fmus._slave, pythonfmu  # the host's own (modified) copies
    assert pmarm_models.__file__.startswith(sys.argv[2])
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
md = read_model_description(sys.argv[1])
vr = {v.name: v.valueReference for v in md.modelVariables}
s = FMU3Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="PMArmPlant", instanceName="p")
s.instantiate()
s.setFloat64([vr[n] for n in ("dp_s", "dp_e", "theta1_0")], [20.0, -15.0, -0.7])
s.enterInitializationMode(startTime=0.0)
s.exitInitializationMode()
rows = []
for k in range(50):
    s.doStep(k * 0.01, 0.01)
    rows.append(s.getFloat64([vr["theta1"], vr["theta2"], vr["P_bs"]]))
s.terminate()
s.freeInstance()
print(json.dumps({"rows": rows, "host_muscle": sys.modules.get("pmarm_models.muscle").__file__
                  if "pmarm_models.muscle" in sys.modules else None}))
"""


def test_a_host_that_imported_another_pmarm_models_still_gets_our_physics(editions, tmp_path):
    """The host imports a pmarm_models whose muscle force gain is doubled (and fmus, pythonfmu):
    the FMI 3.0 plant runs its own bundled copy, the rows equal those of a clean process."""
    other = tmp_path / "other"
    shutil.copytree(REPO / "pmarm_models", other / "pmarm_models")
    shutil.copytree(REPO / "fmus", other / "fmus", ignore=shutil.ignore_patterns("native", "__pycache__"))
    muscle = other / "pmarm_models" / "muscle.py"
    text = muscle.read_text()
    assert "self.F0 + self.F1 * P" in text
    muscle.write_text(text.replace("self.F0 + self.F1 * P", "self.F0 + 2 * self.F1 * P"))
    plant = str(editions[1]["PMArmPlant"])

    def run(*extra: str) -> dict:
        proc = subprocess.run([sys.executable, "-c", _CONTAMINATED, plant, *extra], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    clean, contaminated = run(), run(str(other))
    assert contaminated["host_muscle"].startswith(str(other))
    assert contaminated["rows"] == clean["rows"]


_LEAK = r"""
import json, sys
sys.path.insert(0, sys.argv[2])
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave
from tests.memory import rss_growth_per_call
md = read_model_description(sys.argv[1])
fmu = FMU3Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="leak")
path = len(sys.path)
def cycle():
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.01)
    fmu.terminate()
    fmu.freeInstance()
per_cycle = rss_growth_per_call(cycle, n=1000, warmup=300)
print(json.dumps({"per_cycle": per_cycle, "sys_path_growth": len(sys.path) - path - 1}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("model", ["PMArmPlant", "SlidingModeController", "TrajectorySource"])
def test_a_thousand_fmi3_life_cycles_keep_the_memory_flat(editions, model):
    proc = subprocess.run([sys.executable, "-c", _LEAK, str(editions[1][model]), str(REPO)], capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["sys_path_growth"] <= 0  # pythonfmu3 inserts the resources at every instantiation: removed again
    assert out["per_cycle"] <= 1024, f"{model}: {out['per_cycle'] / 1024:.2f} KiB per life cycle"


def test_the_ecos_cli_runs_the_fmi3_paper_system_as_the_fmi2_one(editions, tmp_path):
    """`pmarm export-ssp --fmi 3`'s system (harness.ssp.write_ssp of the FMI 3.0 editions) in the
    ecos command line, no Python variables set: the printed columns equal those of the FMI 2.0
    editions, and Ecos in process (ecospy) within the printed digits."""
    from harness.crosscheck.native import ecos_cli, read_ecos_csv_columns, run_ecos_cli
    from harness.paper import paper_system
    from harness.ssp import write_ssp
    from tests.fmi3_hosts import fmu_paths, paper_loop, run_ecos

    loop = paper_loop("circle_set1")
    ecos = ecos_cli(tmp_path / "bin")
    cols = ["time", "plant::theta1[REAL]", "plant::theta2[REAL]", "plant::P_bs[REAL]", "controller::dp_s[REAL]",
            "controller::dp_e[REAL]", "trajectory::x_ref[REAL]"]
    printed, precision = {}, {}
    for edition, fmus in zip((2, 3), editions):
        ssp = tmp_path / f"paper{edition}.ssp"
        write_ssp(paper_system(loop, fmu_paths(fmus["PMArmPlant"].parent)), ssp)
        proc = run_ecos_cli(ecos, ssp, tmp_path / f"run{edition}", 0.01, 1.0, parameter_set="start_values")
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        printed[edition] = read_ecos_csv_columns(tmp_path / f"run{edition}" / f"paper{edition}.csv", cols, precision)
    for c in cols:
        assert np.array_equal(printed[2][c], printed[3][c]), c
    assert len(printed[3]["time"]) == 101
    exact = run_ecos(fmu_paths(editions[1]["PMArmPlant"].parent), "circle_set1", 100)
    for c in cols[1:]:
        inst, _, rest = c.partition("::")
        ours = np.array(exact[f"{inst}.{rest.split('[')[0]}"])
        assert np.max(np.abs(ours - printed[3][c])) <= precision[c] * 1.0001, c
