"""One run into an output folder: the scenario's or an SSP's system, its summary and files.

:func:`run_ssp` runs an SSP's system with our master and reads back the closed loop it
describes (for the summary); :func:`write_run` writes OUT/results.csv, OUT/summary.json
and the figures, and raises RunStopped (after writing the partial results) when the run
stopped early.
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

from .errors import RunStopped
from .results import Result, summarize, write_json

__all__ = ["RUN_FILES", "check_out_dir", "run_ssp", "write_run"]

RUN_FILES = ("results.csv", "summary.json", "path.png", "effort.png", "errors.png")  # what a run owns in OUT


def check_out_dir(out: Path) -> None:
    """UserError unless ``out`` is be a folder we can write (checked before a run)."""
    import os

    from .errors import UserError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: {probe} is not a writable folder")


def run_ssp(ssp: Path, scenario, progress=None):
    """(result, loop, described) of the SSP's system run by our master.

    The coupling, the transient window and the record interval come from ``scenario``
    (the flags); everything else from the SSP.
    """
    from .engines.harness import run_system
    from .paper import loop_from_system
    from .ssp import read_ssp

    own = scenario.closed_loop().experiment
    with tempfile.TemporaryDirectory(prefix="pmarm-ssp-") as tmp:
        system = read_ssp(ssp, Path(tmp))
        loop = loop_from_system(system, Path(tmp))
        result = run_system(system, own.coupling, progress=progress, record_every=scenario.record_every)
    loop = dataclasses.replace(loop, experiment=dataclasses.replace(loop.experiment, transient=own.transient))
    return result, loop, {"ssp": str(ssp)}


def write_run(result: Result, loop, described: dict, title: str, out: Path, plots: bool,
              interrupted: bool = False) -> dict:
    """Write the run's files into ``out``; its summary. RunStopped when it stopped early
    (not when ``interrupted``: the caller goes on with the interruption)."""
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:  # a folder never mixes two runs: the files of an older one go first
        (out / name).unlink(missing_ok=True)
    result.to_csv(out / "results.csv")
    summary = summarize(result, loop, described)
    summary["interrupted"] = interrupted
    write_json(out / "summary.json", summary)
    if interrupted:
        return summary
    if result.error is None and plots:
        from .plots import save_run_figures

        save_run_figures(result, loop.controller.error_bound, title, out)
    if result.error is not None:
        raise RunStopped(f"run stopped: {result.error} (partial results in {out})")
    return summary
