"""``pmarm export-ssp``: the scenario's system as an SSP 1.0 package."""
from __future__ import annotations

from pathlib import Path

import click

from .common import OutPath, scenario_from_options, scenario_input, scenario_options


@click.command("export-ssp")
@scenario_options
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--out", type=OutPath(path_type=Path, dir_okay=False), default=Path("out/pmarm.ssp"), show_default=True)
def command(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling, max_steps, fmu_dir, out) -> None:
    """Write the scenario's system as an SSP 1.0 package (FMUs inside).

    The coupling (--coupling or the scenario's) and the transient window go into the SSP
    as a pmarm annotation that `pmarm run --ssp` reads back; other tools skip it.
    """
    from ..engines import RunRequest
    from ..ssp import write_ssp
    from ..writable import check_out_file, check_outputs

    inputs = {"SCENARIO": scenario_input(scenario, example), "--path-csv": path_csv, "--fmu-dir": (fmu_dir, "*.fmu")}
    check_outputs(inputs, files={"--out": out})
    sc = scenario_from_options(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling,
                               max_steps=max_steps)
    check_outputs({"the scenario's path_csv": sc.path_csv_file}, files={"--out": out})
    check_out_file(out, "--out")
    loop = sc.closed_loop()
    system = RunRequest(loop=loop, path_csv=sc.path_csv_file, fmu_dir=fmu_dir).paper_system()
    write_ssp(system, out, experiment={"coupling": loop.experiment.coupling, "transient": loop.experiment.transient})
    click.echo(str(out))
