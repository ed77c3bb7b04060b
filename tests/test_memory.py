"""A sweep worker's memory stays flat: the rows it runs (each a full co-simulation over the
three FMUs) leave nothing behind — at most 50 MB over 1000 rows (50 KiB a row), measured as
the RSS slope over many rows after a warm-up, in a fresh interpreter."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BUDGET_PER_ROW = 50 * 1024  # bytes: 50 MB per 1000 rows

_WORKER = """
import sys
sys.path.insert(0, {tests!r})
from memory import rss_growth_per_call
from harness.fmu_cache import ensure_fmus
from harness.scenario import scenario_from_dict
from harness.sweep.plan import plan_sweep
from harness.sweep.worker import simulate_row

plan = plan_sweep(scenario_from_dict({{"path": {{"kind": "circle"}}}}), 1000, 0.3, 3, engine="harness")
fmus = ensure_fmus()
fmu_dir = next(iter(fmus.values())).parent
task = plan.task()
rows = iter(plan.rows())

def one_row():
    out = simulate_row(task, next(rows), fmu_dir)
    assert out["status"] == "ok", out

print(rss_growth_per_call(one_row, {n}, warmup={warmup}))
"""


@pytest.mark.timeout(1200)  # its child may take 900 s on a loaded machine
@pytest.mark.slow
@pytest.mark.integration
def test_a_sweep_worker_keeps_its_memory_flat(built_fmus):
    code = _WORKER.format(tests=str(REPO / "tests"), n=150, warmup=30)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    growth = float(p.stdout.strip().splitlines()[-1])
    assert growth <= BUDGET_PER_ROW, f"{growth / 1024:.1f} KiB per row"
