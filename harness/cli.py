"""The ``pmarm`` command line (ARCHITECTURE.md's contract).

User errors (bad scenario, bad flag, missing file, a run that stops) print one line
``error: ...`` and exit non-zero, with no traceback and no half-written results.
"""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import click

from pmarm_models.errors import ModelError
from pmarm_models.muscle import COEFFICIENT_SETS
from pmarm_models.paths import PATH_KINDS
from pmarm_models.reference import COUPLINGS

from .result import write_atomic
from .scenario import ENGINES, Scenario, ScenarioError, scenario_from_dict

__all__ = ["main", "cli", "scenario_with_flags", "write_json"]


class UserError(click.ClickException):
    """One line on stderr, exit 2."""

    exit_code = 2

    def show(self, file=None) -> None:
        click.echo(f"error: {self.message}", err=True)


def write_json(path: Path, data) -> None:
    write_atomic(Path(path), lambda f: json.dump(data, f, indent=2, default=float) or f.write("\n"))


def scenario_with_flags(
    scenario_file: Path | None,
    path: str | None = None,
    path_csv: Path | None = None,
    coefficients: str | None = None,
    mass: float | None = None,
    engine: str | None = None,
    length_unit: str | None = None,
    coupling: str | None = None,
) -> Scenario:
    """The scenario file (or defaults) with every given flag applied on top."""
    import tomllib

    data: dict = {}
    base = Path(".")
    if scenario_file is not None:
        try:
            data = tomllib.loads(Path(scenario_file).read_text())
        except OSError as exc:
            raise ScenarioError(f"cannot read scenario {scenario_file}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{scenario_file}: invalid TOML: {exc}") from None
        base = Path(scenario_file).parent
    sec = lambda name: data.setdefault(name, {})  # noqa: E731
    if path is not None:
        sec("path").pop("csv", None)
        sec("path")["kind"] = path
    if path_csv is not None:
        sec("path").pop("kind", None)
        sec("path")["csv"] = str(Path(path_csv).resolve())
    if coefficients is not None:
        for joint in ("shoulder", "elbow"):
            data[joint] = {"set": coefficients}
    if mass is not None:
        sec("arm")["m1"] = mass
        sec("arm")["m2"] = mass
    if engine is not None:
        sec("experiment")["engine"] = engine
    if coupling is not None:
        sec("experiment")["coupling"] = coupling
    if length_unit is not None:
        sec("actuator")["length_unit"] = length_unit
    return scenario_from_dict(data, str(scenario_file or "flags"), base)


def _progress_bar(total_label: str):
    """A tqdm progress callback that only shows on runs longer than a moment."""
    from tqdm import tqdm

    state: dict = {}

    def cb(k: int, n: int) -> None:
        if "bar" not in state:
            state["bar"] = tqdm(total=n, desc=total_label, unit="step", delay=1.0, leave=False, file=sys.stderr)
        state["bar"].update(k - state["bar"].n)

    def close() -> None:
        if "bar" in state:
            state["bar"].close()

    return cb, close


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="pmarm")
def cli() -> None:
    """pmarm: FMI 2.0 units for the Lilly & Quesada pneumatic-muscle arm, and their harness."""


@cli.command()
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("build/fmus"), show_default=True)
@click.option("--path-csv", type=click.Path(path_type=Path, exists=True, dir_okay=False), help="Embed these (t,x,y) samples in TrajectorySource.")
@click.option("--native-shim/--no-native-shim", default=True, show_default=True, help="Build the C shim that loads Python in non-Python hosts.")
def build(out: Path, path_csv: Path | None, native_shim: bool) -> None:
    """Build PMArmPlant.fmu, SlidingModeController.fmu, TrajectorySource.fmu."""
    from fmus.build import build_fmus

    try:
        paths = build_fmus(out, native_shim=native_shim, path_csv=path_csv)
    except (ModelError, OSError, RuntimeError) as exc:
        raise UserError(f"build failed: {exc}") from None
    for p in paths.values():
        click.echo(str(p))


def _run_options(f):
    for opt in reversed(
        [
            click.argument("scenario", required=False, type=click.Path(path_type=Path, dir_okay=False)),
            click.option("--path", type=click.Choice(PATH_KINDS), help="Paper path (6.2), (6.4), (6.5)."),
            click.option("--path-csv", type=click.Path(path_type=Path, dir_okay=False), help="A sampled path: CSV with t,x,y."),
            click.option("--coefficients", type=click.Choice(COEFFICIENT_SETS), help="Plant muscle coefficients (Table I)."),
            click.option("--mass", type=float, help="Plant link masses m1 = m2 [kg]."),
            click.option("--length-unit", type=click.Choice(["m", "cm"]), help="Length unit of the K and B coefficients."),
            click.option("--coupling", type=click.Choice(COUPLINGS), help="Master algorithm (harness engine)."),
        ]
    ):
        f = opt(f)
    return f


@cli.command()
@_run_options
@click.option("--engine", type=click.Choice(ENGINES), help="Who runs the system (default: the scenario's, else harness).")
@click.option("--ssp", type=click.Path(path_type=Path, exists=True, dir_okay=False), help="Run the system of an SSP file.")
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False), help="Use these built FMUs instead of the cache.")
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=Path("out/run"), show_default=True)
def run(scenario, path, path_csv, coefficients, mass, length_unit, coupling, engine, ssp, fmu_dir, no_plots, out) -> None:
    """Run one scenario: OUT/results.csv, OUT/summary.json, OUT/*.png."""
    from .run import RunError, run_scenario

    from .checks import SystemCheckError

    cb, close = _progress_bar("run")
    try:
        sc = scenario_with_flags(scenario, path, path_csv, coefficients, mass, engine, length_unit, coupling)
        if ssp is not None:
            result, loop, described = _run_ssp(ssp, sc, cb)
            label = f"{ssp.name}, m = {loop.plant.arm.m1:g} kg"
        else:
            result = run_scenario(sc, fmu_dir=fmu_dir, progress=cb)
            loop, described = sc.closed_loop(), sc.model_dump(exclude={"base_dir"})
            label = f"{sc.path_label}, {sc.shoulder.set}/{sc.elbow.set}, m = {loop.plant.arm.m1:g} kg"
    except (ScenarioError, RunError, ModelError, SystemCheckError) as exc:
        raise UserError(str(exc)) from None
    finally:
        close()
    _write_run(result, loop, described, f"{label}, {result.engine}", out, plots=not no_plots)


def _run_ssp(ssp: Path, sc: Scenario, progress):
    """Run an SSP's system with our master; the loop it describes from its start values."""
    import tempfile

    from .run import loop_from_system, run_system
    from .ssp import read_ssp

    with tempfile.TemporaryDirectory(prefix="pmarm-ssp-") as tmp:
        system = read_ssp(ssp, Path(tmp))
        loop = loop_from_system(system, Path(tmp))
        result = run_system(system, sc.closed_loop().experiment.coupling, progress=progress, record_every=sc.record_every)
    # what ran is the SSP: the transient window and the coupling come from the flags/scenario
    loop = dataclasses.replace(loop, experiment=dataclasses.replace(loop.experiment, transient=sc.closed_loop().experiment.transient))
    return result, loop, {"ssp": str(ssp)}


def _write_run(result, loop, described: dict, title: str, out: Path, plots: bool) -> None:
    from .run import summarize_loop

    out.mkdir(parents=True, exist_ok=True)
    result.to_csv(out / "results.csv")
    try:
        summary = summarize_loop(result, loop, described)
    except ModelError as exc:  # a run that stopped before the transient ended
        summary = {"completed": False, "error": result.error or str(exc), "engine": result.engine}
    write_json(out / "summary.json", summary)
    if result.error is None and plots:
        from .plots import save_run_figures

        save_run_figures(result, loop.controller.error_bound, title, out)
    if result.error is not None:
        raise click.ClickException(f"run stopped: {result.error} (partial results in {out})")
    e = summary["max_error_after_transient_rad"]
    click.echo(
        f"{out}: late error shoulder {e[0]:.4f} rad, elbow {e[1]:.4f} rad "
        f"(bound {summary['error_bound_rad'][0]:g}), pressures {summary['pressure_min_kPa']:.1f}–"
        f"{summary['pressure_max_kPa']:.1f} kPa, within bound: {summary['within_bound']}"
    )


@cli.command()
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=Path("out/reproduction"), show_default=True)
@click.option("--engine", type=click.Choice(["harness", "reference"]), default="harness", show_default=True)
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False))
def reproduce(out: Path, engine: str, fmu_dir: Path | None) -> None:
    """Every experiment of Section VI: OUT/report.md, OUT/reproduction.json, figures."""
    from .report import reproduce as do_reproduce
    from .run import RunError

    try:
        do_reproduce(out, engine=engine, fmu_dir=fmu_dir, echo=click.echo)
    except (ScenarioError, RunError, ModelError) as exc:
        raise UserError(str(exc)) from None


@cli.command()
@click.argument("fmus", nargs=-1, type=click.Path(path_type=Path, exists=True, dir_okay=False))
def validate(fmus: tuple[Path, ...]) -> None:
    """fmpy validation of the given FMUs (default: the built ones)."""
    from fmpy.validation import validate_fmu

    from .run import RunError, ensure_fmus

    try:
        paths = list(fmus) or list(ensure_fmus().values())
    except RunError as exc:
        raise UserError(str(exc)) from None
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
        raise click.ClickException(f"{bad} of {len(paths)} FMU(s) failed validation")


@cli.command("export-ssp")
@_run_options
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False))
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), default=Path("out/pmarm.ssp"), show_default=True)
def export_ssp(scenario, path, path_csv, coefficients, mass, length_unit, coupling, fmu_dir, out) -> None:
    """Write the scenario's system as an SSP 1.0 package (FMUs inside)."""
    from .run import RunError, ensure_fmus, paper_system
    from .ssp import write_ssp

    try:
        sc = scenario_with_flags(scenario, path, path_csv, coefficients, mass, None, length_unit, coupling)
        csv_path = Path(sc.base_dir) / sc.path.csv if sc.path.csv else None
        fmus = ensure_fmus(fmu_dir, path_csv=csv_path)
        system = paper_system(sc.closed_loop(), fmus, sampled_path_file="path.csv" if csv_path else None)
        write_ssp(system, out)
    except (ScenarioError, RunError, ModelError) as exc:
        raise UserError(str(exc)) from None
    click.echo(str(out))


from .sweep import sweep  # noqa: E402  (the command module imports cli lazily)

cli.add_command(sweep)


def main() -> None:
    try:
        cli(standalone_mode=True)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
