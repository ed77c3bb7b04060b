"""``pmarm build``: the three FMUs, or (``--closed-loop``) the closed loop as one FMU."""
from __future__ import annotations

from pathlib import Path

import click

from .common import OutPath


@click.command("build")
@click.argument("scenario", required=False, type=click.Path(path_type=Path, dir_okay=False))
@click.option("--out", "out", type=OutPath(path_type=Path), default=Path("build/fmus"), show_default=True)
@click.option("--path-csv", type=click.Path(path_type=Path, exists=True, dir_okay=False), help="Embed these (t,x,y) samples in TrajectorySource.")
@click.option("--native-shim/--no-native-shim", default=True, show_default=True, help="Build the C shim that loads Python in non-Python hosts.")
@click.option("--closed-loop", is_flag=True, help="Write PMArmClosedLoop.fmu: the three units of SCENARIO (or --example) in one FMU container.")
@click.option("--example", metavar="NAME", help="With --closed-loop: a scenario shipped with pmarm (pmarm examples lists them).")
def command(scenario: Path | None, out: Path, path_csv: Path | None, native_shim: bool, closed_loop: bool,
            example: str | None) -> None:
    """Build PMArmPlant.fmu, SlidingModeController.fmu, TrajectorySource.fmu."""
    from fmus.build import BuildError, build_fmus, sha256_of
    from pmarm_models.errors import ModelError

    from ..errors import FmuError, ScenarioError
    from ..writable import check_outputs
    from .common import scenario_input

    check_outputs({"SCENARIO": scenario_input(scenario, example), "--path-csv": path_csv}, folders={"--out": (out, None)})
    if closed_loop:
        return _closed_loop(scenario, example, path_csv, out)
    if scenario is not None or example is not None:
        raise ScenarioError("SCENARIO and --example need --closed-loop")

    from fmus.path_csv import read_path_csv

    from ..run import check_out_dir
    from ..scenario import check_text_file

    try:
        if path_csv is not None:
            check_text_file(path_csv, "--path-csv")
            read_path_csv(path_csv)  # a bad CSV is refused before anything is written
        check_out_dir(out)
        paths = build_fmus(out, native_shim=native_shim, path_csv=path_csv)
    except (BuildError, ModelError, OSError) as exc:
        raise FmuError(f"build failed: {exc}") from None
    for p in paths.values():
        click.echo(f"{p}  sha256:{sha256_of(p)}")


def _closed_loop(scenario: Path | None, example: str | None, path_csv: Path | None, out: Path) -> None:
    from ..container import build_closed_loop
    from .common import scenario_from_options

    sc = scenario_from_options(scenario, example=example, path_csv=path_csv)
    loop = sc.closed_loop()
    built = build_closed_loop(loop, out, path_csv=sc.path_csv_file)
    for line in built.warnings:
        click.echo(f"fmucontainer {line}", err=True)
    click.echo(f"{built.path}  {built.size} bytes, coupling {built.coupling}, step {built.step:g} s")
    if loop.experiment.coupling != built.coupling:
        click.echo(f"note: the scenario asks for {loop.experiment.coupling}; the container steps its units "
                   f"{built.coupling} (docs/EXCHANGE.md)", err=True)
