"""Today's kernel against the frozen copy of the kernel before its speed-up (issue 11 item 3).

``benchmarks.baseline_kernel`` is pmarm_models at commit 5f6725f, imported under another
name; each closed loop is rebuilt from its own classes (benchmarks.kernel_bench.to_baseline)
and simulated by its own ``reference.simulate``: an independent computation with the
old arithmetic. Every recorded column of every Section VI experiment (the 12 scenarios
of examples/, sampled_path aside) must agree to 1e-12, and so must variants that the
examples do not reach (Jacobi coupling, (5.9) gains, N/cm coefficients, clamping,
substeps, a start off the path, a time-shifted path), and the errors of a blow-up.
"""
from __future__ import annotations

from dataclasses import replace

import pytest

from benchmarks.baseline_kernel import errors as baseline_errors
from benchmarks.baseline_kernel import reference as baseline_reference
from benchmarks.kernel_bench import max_difference, section_vi_loops, to_baseline
from pmarm_models.errors import NonFiniteStateError
from pmarm_models.paths import OffsetPath, SampledPath
from pmarm_models.reference import Experiment, paper_loop, simulate
from pmarm_models.sliding_mode import SlidingModeParameters

TOLERANCE = 1e-12
LOOPS = section_vi_loops()


def test_there_are_the_twelve_section_vi_experiments():
    assert len(LOOPS) == 12
    assert {lp.path.kind for lp in LOOPS.values()} == {"spline", "line", "circle"}
    assert sorted({lp.plant.arm.m1 for lp in LOOPS.values()}) == [10.0, 20.0]


def test_the_baseline_is_its_own_code():
    base = to_baseline(LOOPS["circle_set1"])
    assert type(base.plant).__module__ == "benchmarks.baseline_kernel.plant"
    assert type(base.plant.act.shoulder).__module__ == "benchmarks.baseline_kernel.muscle"
    assert type(base.path).__module__ == "benchmarks.baseline_kernel.paths"
    assert baseline_reference.simulate.__module__ == "benchmarks.baseline_kernel.reference"


@pytest.mark.parametrize("name", sorted(LOOPS))
def test_section_vi_experiment_equals_the_baseline(name):
    loop = LOOPS[name]
    new, old = simulate(loop), baseline_reference.simulate(to_baseline(loop))
    d, column = max_difference(new, old)
    assert d <= TOLERANCE, f"{name}: |new - baseline| = {d:.3g} in column {column}"
    assert len(new["time"]) == loop.experiment.n_steps + 1


def _variants():
    base, heavy = LOOPS["spline_set2"], LOOPS["spline_set1_20kg"]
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


@pytest.mark.parametrize("name", sorted(_variants()))
def test_variant_equals_the_baseline(name):
    loop = _variants()[name]
    if name == "clamped":
        assert min(simulate(replace(loop, plant=replace(loop.plant, clamp=False)))["P_bs"]) < 206.844
    d, column = max_difference(simulate(loop), baseline_reference.simulate(to_baseline(loop)))
    assert d <= TOLERANCE, f"{name}: |new - baseline| = {d:.3g} in column {column}"


@pytest.mark.parametrize("s, dp", [((0.0, 1.0, 0.0, 0.0), (1e308, 0.0)), ((0.0, 1.0, float("inf"), 0.0), (0.0, 0.0))])
def test_a_blow_up_fails_with_the_baseline_message(s, dp):
    plant = LOOPS["circle_set1"].plant
    with pytest.raises(NonFiniteStateError) as new:
        plant.step(s, dp, (1, 1), 0.01, 2)
    with pytest.raises(baseline_errors.NonFiniteStateError) as old:
        to_baseline(plant).step(s, dp, (1, 1), 0.01, 2)
    assert str(new.value) == str(old.value)
