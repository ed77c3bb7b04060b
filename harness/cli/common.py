"""What the commands share: the scenario options, the output options (log level, log
file, quiet, progress) and the progress bar (tqdm)."""
from __future__ import annotations

import logging
import sys
from pathlib import Path

import click

from pmarm_models.muscle import COEFFICIENT_SETS
from pmarm_models.paths import PATH_KINDS
from pmarm_models.reference import COUPLINGS

__all__ = ["scenario_options", "scenario_from_options", "scenario_input", "SCENARIO_FLAGS", "output_options", "Output",
           "OutPath", "progress_bar"]

# the flags of scenario_options, as click names them (SCENARIO is "scenario")
SCENARIO_FLAGS = {"scenario": "SCENARIO", "example": "--example", "path_kind": "--path", "path_csv": "--path-csv",
                  "coefficients": "--coefficients", "mass": "--mass", "length_unit": "--length-unit",
                  "coupling": "--coupling", "max_steps": "--max-steps"}
LOG_LEVELS = ("error", "warning", "info", "debug")


class OutPath(click.Path):
    """click.Path of an output, refusing an empty one (``''`` would be the current folder)."""

    def convert(self, value, param, ctx):
        if isinstance(value, str) and not value.strip():
            self.fail("an empty path names no file (give a folder or file name)", param, ctx)
        return super().convert(value, param, ctx)


def scenario_input(scenario, example) -> Path | None:
    """The scenario file SCENARIO or --example names (None: none, or an unknown example: loading says so)."""
    from ..errors import ScenarioError
    from ..examples import example_path

    if example is None or scenario is not None:
        return scenario
    try:
        return example_path(example)
    except ScenarioError:
        return None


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
    from ..examples import example_path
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


def output_options(f):
    """--log-level, --log-file, -q/--quiet, --progress/--no-progress (see :class:`Output`)."""
    for opt in reversed(
        [
            click.option("--log-level", type=click.Choice(LOG_LEVELS), default="warning", show_default=True,
                         help="The units' and pmarm's messages shown on stderr (FMI ok → info)."),
            click.option("--log-file", type=OutPath(path_type=Path, dir_okay=False),
                         help="Also write the messages (at --log-level, with the wall time) to this file."),
            click.option("-q", "--quiet", is_flag=True, help="Only errors on stderr; no progress, no summary line."),
            click.option("--progress/--no-progress", default=None, help="Progress bar (default: when stderr is a terminal)."),
        ]
    ):
        f = opt(f)
    return f


class _Format(logging.Formatter):
    """``warning: plant at t = 1.03 s: message`` (instance and simulation time when the record has them)."""

    def __init__(self, wall_time: bool = False):
        super().__init__("%(asctime)s " if wall_time else "")
        self.wall_time = wall_time

    def format(self, record: logging.LogRecord) -> str:
        head = f"{record.levelname.lower()}: "
        instance, t = getattr(record, "instance", None), getattr(record, "sim_time", None)
        if instance:
            head += f"{instance}{'' if t is None else f' at t = {t:.6g} s'}: "
        text = head + record.getMessage()
        return f"{self.formatTime(record)} {text}" if self.wall_time else text


class _StderrHandler(logging.Handler):
    """Writes to the current sys.stderr, above a running progress bar (tqdm.write)."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm

        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:
            self.handleError(record)


class _FileHandler(logging.FileHandler):
    """A log file created (with its folder) at the first message, so a refused command writes nothing."""

    def _open(self):
        Path(self.baseFilename).parent.mkdir(parents=True, exist_ok=True)
        return super()._open()


class Output:
    """How a command talks: the log handlers on the ``pmarm`` logger, the progress bar,
    the summary line. A context manager; leaving it removes its handlers."""

    def __init__(self, log_level: str = "warning", log_file: Path | None = None, quiet: bool = False,
                 progress: bool | None = None):
        self.quiet = quiet
        self.progress = (not quiet) and (sys.stderr.isatty() if progress is None else progress)
        level = getattr(logging, log_level.upper())
        self._handlers: list[logging.Handler] = []
        stderr = _StderrHandler(logging.ERROR if quiet else level)
        stderr.setFormatter(_Format())
        self._handlers.append(stderr)
        if log_file is not None:
            from ..writable import check_out_file

            check_out_file(log_file, "--log-file")
            file = _FileHandler(log_file, mode="w", encoding="utf-8", delay=True)
            file.setLevel(level)
            file.setFormatter(_Format(wall_time=True))
            self._handlers.append(file)
        self._logger = logging.getLogger("pmarm")
        self._old_level = self._logger.level

    def __enter__(self) -> "Output":
        for h in self._handlers:
            self._logger.addHandler(h)
        self._logger.setLevel(min(h.level for h in self._handlers))
        return self

    def __exit__(self, *exc) -> None:
        for h in self._handlers:
            self._logger.removeHandler(h)
            h.close()
        self._logger.setLevel(self._old_level)

    def note(self, message: str) -> None:
        """A note or warning line on stderr (not with --quiet)."""
        if not self.quiet:
            click.echo(message, err=True)

    def echo(self, message: str) -> None:
        """A result line on stdout (not with --quiet)."""
        if not self.quiet:
            click.echo(message)

    def progress_bar(self, label: str):
        """(callback(k, n), close()) of :func:`progress_bar`, or (None, no-op) without progress."""
        if not self.progress:
            return None, lambda: None
        return progress_bar(label)
