"""What the commands share: the scenario options and the progress bar (tqdm)."""
from __future__ import annotations

import sys
from pathlib import Path

import click

from pmarm_models.muscle import COEFFICIENT_SETS
from pmarm_models.paths import PATH_KINDS
from pmarm_models.reference import COUPLINGS

__all__ = ["scenario_options", "scenario_from_options", "progress_bar"]


def scenario_options(f):
    """SCENARIO and the flags that override it (see harness.scenario.load_scenario)."""
    for opt in reversed(
        [
            click.argument("scenario", required=False, type=click.Path(path_type=Path, dir_okay=False)),
            click.option("--example", metavar="NAME", help="A scenario shipped with pmarm (pmarm examples lists them)."),
            click.option("--path", "path_kind", type=click.Choice(PATH_KINDS), help="Paper path (6.2), (6.4), (6.5)."),
            click.option("--path-csv", type=click.Path(path_type=Path, dir_okay=False), help="A sampled path: CSV with t,x,y."),
            click.option("--coefficients", type=click.Choice(COEFFICIENT_SETS), help="Plant muscle coefficients (Table I)."),
            click.option("--mass", type=float, help="Plant link masses m1 = m2 [kg]."),
            click.option("--length-unit", type=click.Choice(["m", "cm"]), help="Length unit of the K and B coefficients."),
            click.option("--coupling", type=click.Choice(COUPLINGS), help="Master algorithm (harness engine)."),
            click.option("--max-steps", type=click.IntRange(min=1), help="Refuse runs of more RK4 steps (default 10^6)."),
        ]
    ):
        f = opt(f)
    return f


def scenario_from_options(scenario, example=None, path_kind=None, path_csv=None, coefficients=None, mass=None,
                          length_unit=None, coupling=None, engine=None, max_steps=None):
    """The validated Scenario of SCENARIO and the flags."""
    from ..errors import ScenarioError
    from ..paper import example_path
    from ..scenario import load_scenario

    if example is not None:
        if scenario is not None:
            raise ScenarioError("give either SCENARIO or --example, not both")
        scenario = example_path(example)
    return load_scenario(
        scenario, path_kind=path_kind, path_csv=path_csv, coefficients=coefficients, mass=mass,
        engine=engine, length_unit=length_unit, coupling=coupling, max_steps=max_steps,
    )


def progress_bar(label: str):
    """(callback(k, n), close()): a tqdm bar that only shows on runs longer than a moment."""
    from tqdm import tqdm

    state: dict = {}

    def cb(k: int, n: int) -> None:
        if "bar" not in state:
            state["bar"] = tqdm(total=n, desc=label, unit="step", delay=1.0, leave=False, file=sys.stderr)
        state["bar"].update(k - state["bar"].n)

    def close() -> None:
        if "bar" in state:
            state["bar"].close()

    return cb, close
