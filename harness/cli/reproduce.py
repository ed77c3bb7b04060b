"""``pmarm reproduce``: every experiment of Section VI."""
from __future__ import annotations

from pathlib import Path

import click

from pmarm_models.reference import Experiment

from ..engines import CAPABILITIES
from .common import OutPath, Output, output_options

# the engines that run the paper's experiments coupled as the paper's are (the default coupling)
REPRODUCING = [name for name, (_, caps) in CAPABILITIES.items() if Experiment().coupling in caps.couplings]


@click.command("reproduce")
@click.option("--out", type=OutPath(path_type=Path, file_okay=False), default=Path("out/reproduction"), show_default=True)
@click.option("--engine", type=click.Choice(REPRODUCING), default="harness", show_default=True)
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--refine", is_flag=True,
              help="Also the step study: every experiment at h = 0.02 … 0.001 s and 1/4/16 substeps (OUT/refine.json).")
@output_options
def command(out: Path, engine: str, fmu_dir: Path | None, refine: bool, log_level, log_file, quiet, progress) -> None:
    """Every experiment of Section VI: OUT/report.md, OUT/reproduction.json, figures;
    with --refine, how the verdicts depend on the step (integration and sampling)."""
    from ..reproduce.run import reproduce
    from ..writable import check_out_dir, check_outputs

    check_outputs({"--fmu-dir": (fmu_dir, "*.fmu")}, files={"--log-file": log_file}, folders={"--out": (out, None)})
    check_out_dir(out)
    with Output(log_level, log_file, quiet, progress) as output:
        reproduce(out, engine=engine, fmu_dir=fmu_dir, echo=output.echo, refine=refine)
