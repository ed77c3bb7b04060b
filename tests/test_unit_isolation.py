"""Units of one build, one after another in one process, each from a folder the host
deletes after use (fmpy.simulate_fmu extracts every run into a temporary folder and
removes it): every order of the three units, and the closed-loop FMU (which carries the
same units inside) after each unit and before the other two. Each order runs in a fresh interpreter, so that
the first unit is really the first to import the build's private packages.
"""
from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

MODELS = ("PMArmPlant", "SlidingModeController", "TrajectorySource")
# Each FMU through fmpy.simulate_fmu; the folder it was unpacked into must be gone after
_SCRIPT = """
import sys, tempfile, pathlib, fmpy
before = set(pathlib.Path(tempfile.gettempdir()).iterdir())
for fmu in sys.argv[1:]:
    result = fmpy.simulate_fmu(fmu, stop_time=0.05, output_interval=0.01)
    assert len(result) == 6, (fmu, len(result))
    print("ran", pathlib.Path(fmu).stem, flush=True)
left = [p for p in set(pathlib.Path(tempfile.gettempdir()).iterdir()) - before if p.is_dir()]
print("left", len(left))
"""
ORDERS = [list(p) for p in itertools.permutations(MODELS)]


def _run(fmus: list[Path], tmp_path: Path) -> subprocess.CompletedProcess:
    env_tmp = tmp_path / "tmp"
    env_tmp.mkdir(exist_ok=True)
    return subprocess.run([sys.executable, "-c", _SCRIPT, *map(str, fmus)], capture_output=True, text=True,
                          timeout=300, env={"PATH": "/usr/bin:/bin", "TMPDIR": str(env_tmp)})


@pytest.mark.parametrize("order", ORDERS, ids=["-".join(m[:4] for m in o) for o in ORDERS])
def test_units_one_after_another_in_every_order(built_fmus, tmp_path, order):
    proc = _run([built_fmus[m] for m in order], tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("ran")] == order
    assert "ModuleNotFoundError" not in proc.stderr
    assert proc.stdout.splitlines()[-1] == "left 0"  # the host deleted each folder


@pytest.fixture(scope="module")
def closed_loop(built_fmus, tmp_path_factory) -> Path:
    from harness import container

    if container.available():
        pytest.skip(container.available())
    from harness.scenario import load_scenario

    loop = load_scenario(path_kind="circle", coefficients="set1").closed_loop()
    out = tmp_path_factory.mktemp("closed_loop")
    return container.build_closed_loop(loop, out, fmu_dir=Path(built_fmus["PMArmPlant"]).parent).path


@pytest.mark.parametrize("model", MODELS)
def test_the_closed_loop_fmu_between_units(built_fmus, closed_loop, tmp_path, model):
    """One unit, then the closed loop (the three units inside), then the other two units."""
    order = [built_fmus[model], closed_loop, *(built_fmus[m] for m in MODELS if m != model)]
    proc = _run(order, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ModuleNotFoundError" not in proc.stderr
    assert [line.split()[1] for line in proc.stdout.splitlines() if line.startswith("ran")] == [
        Path(p).stem for p in order]
    assert proc.stdout.splitlines()[-1] == "left 0"
