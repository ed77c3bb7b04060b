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
@click.option("--fmi", "fmi", default="2", show_default=True, metavar="2|3|2,3",
              help="The FMI editions: 2 (FMI 2.0), 3 (FMI 3.0, written to OUT/fmi3/) or both (2,3); with --closed-loop, the container's and its units' edition.")
@click.option("--closed-loop", is_flag=True, help="Write PMArmClosedLoop.fmu: the three units of SCENARIO (or --example) in one FMU container.")
@click.option("--example", metavar="NAME", help="With --closed-loop: a scenario shipped with pmarm (pmarm examples lists them).")
def command(scenario: Path | None, out: Path, path_csv: Path | None, native_shim: bool, fmi: str, closed_loop: bool,
            example: str | None) -> None:
    """Build PMArmPlant.fmu, SlidingModeController.fmu, TrajectorySource.fmu."""
    from fmus.build import BuildError, build_fmus, sha256_of
    from fmus.build3 import FMI3_SUBDIR
    from pmarm_models.errors import ModelError

    from ..errors import FmuError, ScenarioError, UserError
    from ..writable import check_outputs
    from .common import scenario_input

    wanted = editions(fmi)
    if wanted is None:
        raise UserError(f"--fmi {fmi!r}: expected 2, 3 or 2,3")

    check_outputs({"SCENARIO": scenario_input(scenario, example), "--path-csv": path_csv}, folders={"--out": (out, None)})
    if closed_loop:
        if len(wanted) != 1:
            raise UserError(f"--closed-loop builds one edition: --fmi 2 or --fmi 3, not {fmi!r}")
        return _closed_loop(scenario, example, path_csv, out, wanted[0])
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
        paths = []
        for edition in wanted:
            folder = out if edition == 2 else out / FMI3_SUBDIR
            paths += build_fmus(folder, native_shim=native_shim, path_csv=path_csv, fmi=edition).values()
    except (BuildError, ModelError, OSError) as exc:
        raise FmuError(f"build failed: {exc}") from None
    for p in paths:
        click.echo(f"{p}  sha256:{sha256_of(p)}")


def editions(text: str) -> tuple[int, ...] | None:
    """(2,), (3,) or (2, 3) from --fmi; None when it is none of these."""
    parts = [p.strip() for p in text.split(",")]
    if not parts or any(p not in ("2", "3") for p in parts) or len(set(parts)) != len(parts):
        return None
    return tuple(sorted(int(p) for p in parts))


def _closed_loop(scenario: Path | None, example: str | None, path_csv: Path | None, out: Path, fmi: int) -> None:
    from ..container import build_closed_loop
    from .common import scenario_from_options

    sc = scenario_from_options(scenario, example=example, path_csv=path_csv)
    loop = sc.closed_loop()
    built = build_closed_loop(loop, out, path_csv=sc.path_csv_file, fmi=fmi)
    for line in built.warnings:
        click.echo(f"fmucontainer {line}", err=True)
    click.echo(f"{built.path}  {built.size} bytes, coupling {built.coupling}, step {built.step:g} s")
    if loop.experiment.coupling != built.coupling:
        click.echo(f"note: the scenario asks for {loop.experiment.coupling}; the container steps its units "
                   f"{built.coupling} (docs/EXCHANGE.md)", err=True)
