"""``pmarm export-ssp``: the scenario's system as an SSP 1.0 package."""
from __future__ import annotations

from pathlib import Path

import click

from .common import OutPath, scenario_from_options, scenario_input, scenario_options


@click.command("export-ssp")
@scenario_options
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--own-controller", type=click.Choice(["2", "3"]),
              help="Put the example of a user's own controller (JointPID, C, FMI 2.0 or 3.0) in place of the "
                   "sliding-mode controller (docs/OWN_CONTROLLER.md).")
@click.option("--out", type=OutPath(path_type=Path, dir_okay=False), default=Path("out/pmarm.ssp"), show_default=True)
@click.option("--fmi", type=click.Choice(["2", "3"]), default="2", show_default=True,
              help="The units' FMI edition (3: the FMI 3.0 editions).")
def command(scenario, example, path_kind, path_csv, coefficients, mass, length_unit, coupling, max_steps, fmu_dir,
            own_controller, out, fmi) -> None:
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
    system = RunRequest(loop=loop, path_csv=sc.path_csv_file, fmu_dir=fmu_dir, fmi=int(fmi)).paper_system()
    if own_controller is not None:
        system = _with_own_controller(system, int(own_controller))
    write_ssp(system, out, experiment={"coupling": loop.experiment.coupling, "transient": loop.experiment.transient})
    click.echo(str(out))


def _with_own_controller(paper, version: int):
    """The paper's system with JointPID (harness/examples/own_controller, built with ``cc``,
    FMI ``version``) as its controller instance: the instance names and connections stay
    the paper's, JointPID keeps its own start values (the gains of its model.toml)."""
    from dataclasses import replace

    from ..cfmu import OWN_CONTROLLER, build_fmu
    from ..cosim.system import Component

    fmu = build_fmu(OWN_CONTROLLER, version)
    return replace(paper, components=tuple(Component(c.name, fmu, {}) if c.name == "controller" else c
                                           for c in paper.components))
