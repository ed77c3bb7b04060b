"""``pmarm validate``: fmpy's validation of FMUs."""
from __future__ import annotations

from pathlib import Path

import click


@click.command("validate")
@click.argument("fmus", nargs=-1, type=click.Path(path_type=Path, exists=True, dir_okay=False))
def command(fmus: tuple[Path, ...]) -> None:
    """fmpy validation of the given FMUs (default: the built ones)."""
    from fmpy.validation import validate_fmu

    from ..archives import check_archive
    from ..errors import FmuError, RunStopped
    from ..fmu_cache import ensure_fmus

    paths = list(fmus) or list(ensure_fmus().values())
    for p in paths:  # a file that is no FMU archive at all is a user error (exit 2), before any report;
        check_archive(p, "modelDescription.xml", error=FmuError)  # what is wrong inside one is the report
    bad = 0
    for p in paths:
        problems = validate_fmu(str(p))
        if problems:
            bad += 1
            click.echo(f"{p}: {len(problems)} problem(s)")
            for msg in problems:
                click.echo(f"  - {msg}")
        else:
            click.echo(f"{p}: valid")
    if bad:
        raise RunStopped(f"{bad} of {len(paths)} FMU(s) failed validation")
