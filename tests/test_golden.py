"""The reference closed loop against golden results (tests/golden/section_vi.json.gz).

The golden file holds what ``pmarm_models.reference.simulate`` — the reference engine —
computed for the 12 Section VI experiments (harness.experiments.PAPER_EXPERIMENTS) and for
variants the examples do not reach (Jacobi coupling, (5.9) gains, N/cm coefficients,
clamping, substeps, a start off the path, a time-shifted path, a sampled path, a 20 kg
controller model), and the messages of two blow-ups. Per case and column: the values at
a few rows, at full precision (``repr``), and three sums over every row (Σx, Σ(k/n)x,
Σx²), so that a change anywhere in a run shows. Regenerate (only for an intended change
of the physics, and say so in the commit) with

    .venv/bin/python tests/test_golden.py --write
"""
from __future__ import annotations

import gzip
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from pmarm_models.errors import NonFiniteStateError
from pmarm_models.paths import OffsetPath, SampledPath
from pmarm_models.reference import Experiment, paper_loop, simulate
from pmarm_models.sliding_mode import SlidingModeParameters

GOLDEN = Path(__file__).resolve().parent / "golden" / "section_vi.json.gz"  # gzip, mtime 0
SAMPLED_ROWS = 5  # rows 0, n/4, n/2, 3n/4, n of each run
TOLERANCE = 1e-12  # relative to the column's scale (max(1, max |x|), or Σ|x| for the sums)
TRANSIENT = 1.0  # [s] the late error is max |e| for t >= TRANSIENT
BLOW_UPS = [((0.0, 1.0, 0.0, 0.0), (1e308, 0.0)), ((0.0, 1.0, float("inf"), 0.0), (0.0, 0.0))]


def section_vi_loops() -> dict:
    from harness.experiments import PAPER_EXPERIMENTS, experiment_data
    from harness.scenario import scenario_from_dict

    return {name: scenario_from_dict(experiment_data(name)).closed_loop() for name, *_ in PAPER_EXPERIMENTS}


def variant_loops(loops: dict) -> dict:
    base, heavy = loops["spline_set2"], loops["spline_set1_20kg"]
    short = Experiment(stop_time=2.0)
    sampled = SampledPath([0.0, 0.5, 1.0, 1.5, 2.0], [0.30, 0.35, 0.45, 0.50, 0.48], [0.30, 0.40, 0.35, 0.25, 0.30])
    return {
        "jacobi": replace(base, experiment=replace(base.experiment, coupling="jacobi")),
        "bound_gains": replace(base, controller=SlidingModeParameters(gain_mode="bound")),
        "cm_units": paper_loop("line", "set3", length_unit="cm", experiment=short),
        "clamped": replace(heavy, plant=replace(heavy.plant, clamp=True)),  # P_bs leaves the band
        "substeps": replace(base, experiment=replace(base.experiment, substeps=3)),
        "off_the_path": replace(base, initial_state=(-0.2, 1.9, 0.3, -0.1)),
        "time_offset": replace(base, path=OffsetPath(base.path, 0.37)),
        "sampled_path": paper_loop(sampled, "set1", experiment=short),
        "heavy_model": paper_loop("circle", "set3", mass=20.0, controller_mass=20.0, experiment=short),
    }


LOOPS = section_vi_loops()
CASES = {**LOOPS, **variant_loops(LOOPS)}


def digest(columns: dict[str, list[float]]) -> dict:
    """What the golden file keeps of one run."""
    n = len(columns["time"]) - 1
    rows = sorted({round(k * n / (SAMPLED_ROWS - 1)) for k in range(SAMPLED_ROWS)})
    late = [k for k, t in enumerate(columns["time"]) if t >= TRANSIENT]
    return {
        "n_rows": n + 1,
        "rows": rows,
        "late_error_rad": [max(abs(columns[e][k]) for k in late) for e in ("e1", "e2")] if late else None,
        "columns": {name: {"at_rows": [v[k] for k in rows],
                           "sums": [math.fsum(v), math.fsum(k / n * x for k, x in enumerate(v)),
                                    math.fsum(x * x for x in v)]}
                    for name, v in columns.items()},
    }


def blow_up_messages() -> list[str]:
    plant = LOOPS["circle_set1"].plant
    out = []
    for s, dp in BLOW_UPS:
        with pytest.raises(NonFiniteStateError) as exc:
            plant.step(s, dp, (1, 1), 0.01, 2)
        out.append(str(exc.value))
    return out


def write_golden() -> None:
    data = {"cases": {name: digest(simulate(loop)) for name, loop in CASES.items()}, "blow_ups": blow_up_messages()}
    text = "{\n" + ",\n".join(f'"{k}": ' + json.dumps(v, separators=(",", ":")) for k, v in data["cases"].items())
    text = '{"cases": ' + text + '\n},\n"blow_ups": ' + json.dumps(data["blow_ups"]) + "}\n"
    GOLDEN.write_bytes(gzip.compress(text.encode(), compresslevel=9, mtime=0))


GOLD = json.loads(gzip.decompress(GOLDEN.read_bytes())) if GOLDEN.is_file() else {"cases": {}, "blow_ups": []}


def test_the_golden_file_has_the_twelve_section_vi_experiments_and_the_variants():
    from harness.experiments import PAPER_EXPERIMENTS

    assert len(LOOPS) == 12 and set(LOOPS) == {e[0] for e in PAPER_EXPERIMENTS}
    assert set(GOLD["cases"]) == set(CASES)
    assert GOLDEN.stat().st_size < 50_000


def differences(got: dict, gold: dict) -> list[str]:
    """Where the digest ``got`` of a run differs from ``gold`` by more than TOLERANCE."""
    if (got["n_rows"], got["rows"], list(got["columns"])) != (gold["n_rows"], gold["rows"], list(gold["columns"])):
        return [f"rows {got['n_rows']} {got['rows']} columns {list(got['columns'])}"]
    out = []
    if gold["late_error_rad"] is not None and got["late_error_rad"] != pytest.approx(
            gold["late_error_rad"], rel=TOLERANCE, abs=TOLERANCE):
        out.append(f"late error {got['late_error_rad']}, golden {gold['late_error_rad']}")
    for column, g in gold["columns"].items():
        c = got["columns"][column]
        scale = max(1.0, *(abs(x) for x in g["at_rows"]))
        worst = max(abs(a - b) for a, b in zip(c["at_rows"], g["at_rows"]))
        if worst > TOLERANCE * scale:
            out.append(f"{column}: |Δ| = {worst:.3g} at a sampled row")
        # Σ|x| <= sqrt(n Σx²): the scale of the two linear sums
        linear = TOLERANCE * max(1.0, (gold["n_rows"] * g["sums"][2]) ** 0.5)
        for what, a, b, tol in zip(("Σx", "Σ(k/n)x", "Σx²"), c["sums"], g["sums"],
                                   (linear, linear, TOLERANCE * max(1.0, g["sums"][2]))):
            if not abs(a - b) <= tol:
                out.append(f"{column}: {what} = {a!r}, golden {b!r}")
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_the_reference_equals_its_golden_result(name):
    assert differences(digest(simulate(CASES[name])), GOLD["cases"][name]) == [], name


def test_the_clamped_variant_reaches_the_clamp():
    loop = CASES["clamped"]
    assert min(simulate(replace(loop, plant=replace(loop.plant, clamp=False)))["P_bs"]) < 206.844


def test_a_blow_up_fails_with_the_golden_message():
    assert blow_up_messages() == GOLD["blow_ups"]


@pytest.mark.parametrize("row, delta", [(317, 1e-9), (0, 2e-11), (500, -1e-10)])
def test_a_changed_result_fails_the_comparison(row, delta):
    columns = simulate(CASES["circle_set1"])
    columns["theta2"][row] += delta
    assert differences(digest(columns), GOLD["cases"]["circle_set1"])


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write_golden()
        print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
