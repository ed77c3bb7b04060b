"""``pmarm export-ssp``: the scenario's system as an SSP 1.0 package."""
from __future__ import annotations

from pathlib import Path

import click

from .common import scenario_from_options, scenario_options


@click.command("export-ssp")
@scenario_options
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), default=Path("out/pmarm.ssp"), show_default=True)
@click.option("--fmi", type=click.Choice(["2", "3"]), default="2", show_default=True,
              help="The units' FMI edition (3: the FMI 3.0 editions).")
def command(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling, max_steps, fmu_dir, out,
            fmi) -> None:
    """Write the scenario's system as an SSP 1.0 package (FMUs inside).

    The coupling (--coupling or the scenario's) and the transient window go into the SSP
    as a pmarm annotation that `pmarm run --ssp` reads back; other tools skip it.
    """
    from ..fmu_cache import ensure_fmus
    from ..paper import paper_system
    from ..ssp import write_ssp

    sc = scenario_from_options(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling,
                               max_steps=max_steps)
    csv_path = sc.path_csv_file
    fmus = ensure_fmus(fmu_dir, path_csv=csv_path, fmi=int(fmi))
    loop = sc.closed_loop()
    system = paper_system(loop, fmus, sampled_path_file="path.csv" if csv_path else None)
    write_ssp(system, out, experiment={"coupling": loop.experiment.coupling, "transient": loop.experiment.transient})
    click.echo(str(out))
