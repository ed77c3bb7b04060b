"""``pmarm study``: the committed robustness study (harness.sweep.study) from a sweep's folder."""
from __future__ import annotations

from pathlib import Path

import click


@click.command("study")
@click.argument("sweep_dir", type=click.Path(path_type=Path, file_okay=False, exists=True))
@click.argument("docs", type=click.Path(path_type=Path, file_okay=False))
@click.option("--wall-s", type=float, help="The sweep's measured wall time [s], recorded in map.json.")
def command(sweep_dir: Path, docs: Path, wall_s: float | None) -> None:
    """From the output folder of a batch sweep over (path, mass, spread) (summary.json,
    sweep.sqlite, figures) to DOCS/map.json and the map's figures, with the headline
    spreads and Table I's sets ranked among the drawn plants."""
    from ..errors import SweepError
    from ..sweep.analysis import SUMMARY_NAME
    from ..sweep.store import STORE_NAME
    from ..sweep.study import MAP_NAME, write_study
    from ..writable import check_outputs

    for name in (SUMMARY_NAME, STORE_NAME):
        if not (sweep_dir / name).is_file():
            raise SweepError(f"{sweep_dir}: no {name} (give the --out folder of a finished pmarm sweep)")
    check_outputs({f"SWEEP_DIR's {n}": sweep_dir / n for n in (SUMMARY_NAME, STORE_NAME)}, folders={"DOCS": (docs, None)})
    study = write_study(sweep_dir, docs, wall_s)
    for h in study["headline"]:
        click.echo(f"{h['path']:>7} {h['mass_kg']:>5g} kg: keeps the bound with >= 95 % up to spread "
                   f"{h['largest_spread_estimate']} (Wilson lower bound: {h['largest_spread_wilson_lower']})")
    for p in study["paper_sets"]:
        if p["mass_kg"] == 10.0:
            click.echo(f"{p['set']} {p['path']:>7} 10 kg: effective spread {p['effective_spread']:.3f}, severity "
                       f"{p['severity']}, rank {p['rank']} among {p['of']} plants at spread {p['ranked_at_spread']}")
    click.echo(f"wrote {docs / MAP_NAME}")
