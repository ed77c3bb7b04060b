"""``pmarm run``: one scenario (or SSP) on one engine into OUT."""
from __future__ import annotations

from pathlib import Path

import click

from ..engines import ENGINES
from .common import progress_bar, scenario_from_options, scenario_options


@click.command("run")
@scenario_options
@click.option("--engine", type=click.Choice(list(ENGINES)), help="Who runs the system (default: the scenario's, else harness).")
@click.option("--ssp", type=click.Path(path_type=Path, exists=True, dir_okay=False), help="Run the system of an SSP file.")
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False), help="Use these built FMUs instead of the cache.")
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=Path("out/run"), show_default=True)
def command(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling, max_steps, engine, ssp, fmu_dir, no_plots, out) -> None:
    """Run one scenario: OUT/results.csv, OUT/summary.json, OUT/*.png."""
    from ..engines import run_scenario
    from ..interrupts import Interrupted
    from ..run import check_out_dir, run_ssp, write_run

    sc = scenario_from_options(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling, engine,
                               max_steps)
    check_out_dir(out)
    loop, described = sc.closed_loop(), sc.model_dump(exclude={"base_dir"})
    cb, close = progress_bar("run")
    try:
        if ssp is not None:
            result, loop, described = run_ssp(ssp, sc, cb)
            label = f"{ssp.name}, m = {loop.plant.arm.m1:g} kg"
        else:
            result = run_scenario(sc, fmu_dir=fmu_dir, progress=cb)
            label = f"{sc.path_label}, {sc.shoulder.set}/{sc.elbow.set}, m = {loop.plant.arm.m1:g} kg"
    except Interrupted as exc:
        if exc.result is not None:
            write_run(exc.result, loop, described, "", out, plots=False, interrupted=True)
            exc.args = (f"{exc.args[0]} (partial results in {out})",)
        raise
    finally:
        close()
    summary = write_run(result, loop, described, f"{label}, {result.engine}", out, plots=not no_plots)
    e = summary["max_error_after_transient_rad"]
    click.echo(
        f"{out}: late error shoulder {e[0]:.4f} rad, elbow {e[1]:.4f} rad "
        f"(bound {summary['error_bound_rad'][0]:g}), pressures {summary['pressure_min_kPa']:.1f}–"
        f"{summary['pressure_max_kPa']:.1f} kPa, within bound: {summary['within_bound']}"
    )
