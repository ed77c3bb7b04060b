"""``pmarm validate``: every checker's verdict on FMUs (harness.validation)."""
from __future__ import annotations

from pathlib import Path

import click


@click.command("validate")
@click.argument("fmus", nargs=-1, type=click.Path(path_type=Path, exists=True, dir_okay=False))
@click.option("--fmi", "fmi", default="2", show_default=True, metavar="2|3|2,3",
              help="Without FMUS: the built units of these FMI editions.")
def command(fmus: tuple[Path, ...], fmi: str) -> None:
    """Validate the given FMUs (default: the built ones) with fmpy and fmu-manipulation-toolbox.

    An .ssp file: its SSD and .ssv files against the SSP 1.0 schemas, every FMU inside
    with both checkers, and the checks ``pmarm run --ssp`` makes before simulating.
    """
    from ..archives import check_archive
    from ..errors import FmuError, RunStopped, UserError
    from ..fmu_cache import ensure_fmus
    from ..validation import validate
    from .build import editions

    ssps = [p for p in fmus if p.suffix.lower() == ".ssp"]
    if ssps:
        return _validate_ssps(ssps, [p for p in fmus if p not in ssps])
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
        _echo_results(results, "  ")
    if bad:
        raise RunStopped(f"{bad} of {len(paths)} FMU(s) failed validation")


def _validate_ssps(ssps: list[Path], others: list[Path]) -> None:
    from ..errors import RunStopped, UserError
    from ..ssp.validate import validate_ssp

    if others:
        raise UserError(f"{others[0]}: give SSP files or FMUs, not both")
    bad = 0
    for p in ssps:
        report = validate_ssp(p)
        bad += report.problems > 0
        click.echo(f"{p}: {report.problems} problem(s)" if report.problems else f"{p}: valid")
        click.echo(f"  SSP 1.0 schema: {len(report.schema)} problem(s)" if report.schema else "  SSP 1.0 schema: valid")
        for msg in report.schema:
            click.echo(f"    - {msg}")
        for inst, results in report.fmus.items():
            click.echo(f"  component {inst}:")
            _echo_results(results, "    ")
        click.echo(f"  before simulating: {report.system}" if report.system else "  before simulating: runs")
    if bad:
        raise RunStopped(f"{bad} of {len(ssps)} SSP(s) failed validation")


def _echo_results(results, indent: str) -> None:
    for r in results:
        checks = f" ({', '.join(r.checks)})" if r.checks else ""
        if r.status == "invalid":
            click.echo(f"{indent}{r.checker}: {len(r.messages)} problem(s){checks}")
            for msg in r.messages:
                click.echo(f"{indent}  - {msg}")
        elif r.status == "skipped":
            click.echo(f"{indent}{r.checker}: skipped, {'; '.join(r.messages)}")
        else:
            click.echo(f"{indent}{r.checker}: valid{checks}")
