"""``pmarm validate``: every checker's verdict on FMUs (harness.validation)."""
from __future__ import annotations

from pathlib import Path

import click


@click.command("validate")
@click.argument("fmus", nargs=-1, type=click.Path(path_type=Path, exists=True, dir_okay=False))
@click.option("--fmi", "fmi", default="2", show_default=True, metavar="2|3|2,3",
              help="Without FMUS: the built units of these FMI editions.")
def command(fmus: tuple[Path, ...], fmi: str) -> None:
    """Validate the given FMUs (default: the built ones) with fmpy and fmu-manipulation-toolbox."""
    from ..archives import check_archive
    from ..errors import FmuError, RunStopped, UserError
    from ..fmu_cache import ensure_fmus
    from ..validation import validate
    from .build import editions

    wanted = editions(fmi)
    if wanted is None:
        raise UserError(f"--fmi {fmi!r}: expected 2, 3 or 2,3")
    paths = list(fmus) or [p for e in wanted for p in ensure_fmus(fmi=e).values()]
    for p in paths:  # a file that is no FMU archive at all is a user error (exit 2), before any report;
        check_archive(p, "modelDescription.xml", error=FmuError)  # what is wrong inside one is the report
    bad = 0
    for p in paths:
        results = validate(p)
        problems = sum(len(r.messages) for r in results if not r.ok)
        bad += problems > 0
        click.echo(f"{p}: {problems} problem(s)" if problems else f"{p}: valid")
        for r in results:
            checks = f" ({', '.join(r.checks)})" if r.checks else ""
            if r.status == "invalid":
                click.echo(f"  {r.checker}: {len(r.messages)} problem(s){checks}")
                for msg in r.messages:
                    click.echo(f"    - {msg}")
            elif r.status == "skipped":
                click.echo(f"  {r.checker}: skipped, {'; '.join(r.messages)}")
            else:
                click.echo(f"  {r.checker}: valid{checks}")
    if bad:
        raise RunStopped(f"{bad} of {len(paths)} FMU(s) failed validation")
