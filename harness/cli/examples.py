"""``pmarm examples``: the scenarios shipped with pmarm (``pmarm run --example NAME``)."""
from __future__ import annotations

import click


@click.command("examples")
@click.option("--path", "show_path", is_flag=True, help="Print each example's file instead of its description.")
def command(show_path: bool) -> None:
    """List the example scenarios (the experiments of Section VI and a sampled path)."""
    from ..examples import example_path, examples

    for name, description in examples().items():
        click.echo(f"{name}\t{example_path(name)}" if show_path else f"{name:20s} {description}")
