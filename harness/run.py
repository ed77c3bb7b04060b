"""One run into an output folder: the scenario's or an SSP's system, its summary and files.

:func:`run_ssp` runs an SSP's system on an engine and reads back the closed loop it
describes (for the summary); :func:`write_run` writes OUT/results.csv, OUT/summary.json
and the figures, and raises RunStopped (after writing the partial results) when the run
stopped early.
"""
from __future__ import annotations

import dataclasses

import logging
import tempfile
from pathlib import Path

from .errors import RunStopped
from .results import RUN_FIGURES, Result, summarize, write_json
from .writable import check_out_dir

__all__ = ["RUN_FILES", "check_out_dir", "run_ssp", "write_run"]

RUN_FILES = ("results.csv", "summary.json", *RUN_FIGURES)  # what a run owns in OUT


_log = logging.getLogger("pmarm.run")


def run_ssp(ssp: Path, engine: str = "harness", progress=None, record_every: int = 1, max_steps: int | None = None):
    """(result, loop, described) of the SSP's system run by ``engine``.

    Everything comes from the SSP: the units' start values (the closed loop, for the
    summary), the time grid, and — from its pmarm annotation (``export-ssp``) — the
    coupling our master uses and the summary's transient window. ``harness`` runs it with
    our master; ``libcosim`` and ``ecos`` run the file itself (their ``run_ssp``), and every
    output of the three units is in the result as with a scenario
    (:func:`harness.paper.with_all_outputs`). The reference engine runs no SSPs. A system
    whose plant would take more than ``max_steps`` RK4 steps (default
    :data:`harness.scenario.MAX_STEPS`) is refused before it runs.
    """
    from .engines import CAPABILITIES, capabilities, engine_module
    from .engines.harness import run_system
    from .archives import check_archive
    from .errors import EngineError, ScenarioError, SspError
    from .paper import loop_from_system, recording_plan, with_all_outputs
    from .interrupts import Interrupted
    from .results import first_non_finite, subsample
    from .ssp import SSD_NAME, read_pmarm_experiment, read_ssp

    caps = capabilities(engine)
    if not caps.runs_ssp:
        can = [name for name, (_, c) in CAPABILITIES.items() if c.runs_ssp]
        raise ScenarioError(f"--ssp: the {engine} engine runs scenarios, not SSPs (use {', '.join(can[:-1])} or {can[-1]})")
    module = engine_module(engine)
    if not Path(ssp).is_dir():
        check_archive(ssp, SSD_NAME, error=SspError)  # a file that is no SSP: a user error before anything runs
    settings = read_pmarm_experiment(ssp)
    given, ssp = str(ssp), Path(ssp).resolve()  # the foreign engines run it from their own folder
    with tempfile.TemporaryDirectory(prefix="pmarm-ssp-") as tmp:
        system = read_ssp(ssp, Path(tmp))
        loop = loop_from_system(system, Path(tmp), **settings)
        _check_ssp_work(system, loop, ssp, max_steps)
        if caps.in_process:
            try:
                result = run_system(system, loop.experiment.coupling, progress=progress, record_every=record_every)
            except Interrupted as exc:
                exc.loop, exc.described = loop, {"ssp": given}  # for the caller's partial results
                raise
        else:
            if loop.experiment.coupling not in caps.couplings:
                _log.info("%s couples %s: the SSP's coupling %r is the harness's", engine, "/".join(caps.couplings),
                          loop.experiment.coupling)
            try:
                result = module.run_ssp(Path(ssp), recording_plan(caps.record_types))
            except EngineError as exc:
                if exc.result is None:
                    raise
                result = exc.result  # partial, with .error set
            result = subsample(with_all_outputs(result, loop), record_every)
    bad = first_non_finite(result) if result.error is None else None
    if bad is not None:  # an engine that ignores a failed or diverging unit (Ecos does)
        result = dataclasses.replace(result, error=bad)
    return result, loop, {"ssp": given}


def _check_ssp_work(system, loop, ssp: Path, max_steps: int | None) -> None:
    """ScenarioError when the SSP's plant would take more than ``max_steps`` RK4 steps."""
    from fmus import parameters as fp

    from .scenario import MAX_STEPS, check_work

    plant = {**fp.defaults(fp.PLANT_PARAMETERS), **system.component("plant").start_values}
    check_work(loop.experiment, MAX_STEPS if max_steps is None else max_steps, float(plant["max_internal_step"]),
               origin=f"--ssp {ssp.name}")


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
