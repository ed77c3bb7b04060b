"""``pmarm build``: the three FMUs."""
from __future__ import annotations

from pathlib import Path

import click


@click.command("build")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("build/fmus"), show_default=True)
@click.option("--path-csv", type=click.Path(path_type=Path, exists=True, dir_okay=False), help="Embed these (t,x,y) samples in TrajectorySource.")
@click.option("--native-shim/--no-native-shim", default=True, show_default=True, help="Build the C shim that loads Python in non-Python hosts.")
def command(out: Path, path_csv: Path | None, native_shim: bool) -> None:
    """Build PMArmPlant.fmu, SlidingModeController.fmu, TrajectorySource.fmu."""
    import hashlib

    from fmus.build import BuildError, build_fmus
    from pmarm_models.errors import ModelError

    from ..errors import FmuError

    from fmus.path_csv import read_path_csv

    from ..run import check_out_dir

    try:
        if path_csv is not None:
            read_path_csv(path_csv)  # a bad CSV is refused before anything is written
        check_out_dir(out)
        paths = build_fmus(out, native_shim=native_shim, path_csv=path_csv)
    except (BuildError, ModelError, OSError) as exc:
        raise FmuError(f"build failed: {exc}") from None
    for p in paths.values():
        digest = hashlib.sha256(Path(p).read_bytes()).hexdigest()
        click.echo(f"{p}  sha256:{digest}")
