"""``pmarm crosscheck``: every FMI host on the machine against its baseline → OUT/crosscheck.json, junit.xml, .md."""
from __future__ import annotations

import tempfile
from pathlib import Path

import click

from .common import OutPath

class _HostsHelp(click.Option):
    """An option whose help is written from harness.crosscheck.hosts when it is shown (so
    that ``pmarm --help`` imports no host): ``help`` is a format of HOST_NAMES, IN_PROCESS_TOL
    and BINARY_TOL."""

    def get_help_record(self, ctx):
        from ..crosscheck import hosts

        self.help = self.help.format(hosts=", ".join(hosts.HOST_NAMES), in_process=hosts.tolerance_text(hosts.IN_PROCESS_TOL),
                                     binary=hosts.tolerance_text(hosts.BINARY_TOL))
        return super().get_help_record(ctx)


@click.command("crosscheck")
@click.argument("scenarios", nargs=-1, type=click.Path(path_type=Path, dir_okay=False))
@click.option("--example", "examples", multiple=True, metavar="NAME",
              help="A scenario shipped with pmarm (repeatable; pmarm examples lists them).")
@click.option("--paper", is_flag=True, help="The twelve experiments of Section VI.")
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False), help="Use these built FMUs instead of the cache.")
@click.option("--hosts", metavar="LIST", cls=_HostsHelp, help="Comma-separated hosts (default: all): {hosts}.")
@click.option("--tolerance", type=float, metavar="T", help="One tolerance for every host and signal, times the signal's scale max(1, max |value|) "
              "(default per host: {in_process} in process, {binary} binary hosts, the printed precision for ecos-cli).",
              cls=_HostsHelp)
@click.option("--out", type=OutPath(path_type=Path, file_okay=False), required=True,
              help="Folder for crosscheck.json, junit.xml and crosscheck.md.")
@click.option("--ssp", "ssps", multiple=True, type=click.Path(path_type=Path, exists=True, dir_okay=False),
              help="Crosscheck the system of an SSP file (repeatable) instead of scenarios: any system of "
                   "FMI 2.0 / 3.0 co-simulation units, compared with the harness's runs.")
@click.option("--fmi", metavar="EDITIONS", help="The FMI editions of the units: 2 (default), 3 or 2,3; the hosts "
              "that cannot load an edition are reported as skipped for it.")
@click.option("--keep-work", is_flag=True, help="Keep the hosts' files (SSPs, CSVs) in OUT/work.")
def command(scenarios, examples, paper, fmu_dir, hosts, tolerance, out, ssps, fmi, keep_work) -> int:
    """Run the same system in every host and compare: exit 1 when a host fails, 0 otherwise.

    Hosts that are not installed are reported as skipped, with what to install."""
    from ..crosscheck import plan, run_crosscheck, write_report
    from ..errors import CrosscheckError

    from ..writable import check_out_dir, check_outputs

    names = ["crosscheck.json", "junit.xml", "crosscheck.md", *(["work"] if keep_work else [])]
    check_outputs({**{f"SCENARIO #{k + 1}": s for k, s in enumerate(scenarios)}, "--fmu-dir": (fmu_dir, "*.fmu")}, folders={"--out": (out, names)})
    if out.exists() and not out.is_dir():
        raise CrosscheckError(f"--out {out} is not a folder")
    check_out_dir(out)
    p = plan(scenarios, examples, paper, hosts=hosts, fmu_dir=fmu_dir, tolerance=tolerance, ssps=ssps, fmi=fmi)

    def show(check) -> None:
        theta = check.max_theta()
        detail = f"max|Δθ| {theta:.3g}" if theta is not None else ""
        tail = f"  {check.message}" if check.status in ("fail", "error", "skipped") else ""
        click.echo(f"{check.experiment:18s} {check.label:24s} {check.status:8s} {detail}{tail}")

    if keep_work:
        report = run_crosscheck(p, out / "work", on_check=show)
    else:
        with tempfile.TemporaryDirectory(prefix="pmarm-crosscheck-") as tmp:
            report = run_crosscheck(p, Path(tmp), on_check=show)
    paths = write_report(report, out)
    if report.interrupted is not None:
        from ..interrupts import Interrupted

        raise Interrupted(f"{report.interrupted} (partial results in {out})")
    counts = ", ".join(f"{n} {s}" for s, n in report.counts().items() if n)
    click.echo(f"{'passed' if report.passed else 'FAILED'}: {counts} → {paths['junit']}")
    return 0 if report.passed else 1
