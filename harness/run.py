"""One run: :func:`execute` a scenario or an SSP on an engine into an :class:`Outcome`,
and :func:`write_run` it into an output folder.

Every caller that runs the system once — ``pmarm run`` (with or without ``--ssp``), the
reproduction, the crosscheck — goes through :func:`execute`; a run that stops or is
interrupted is an outcome too (its rows until then and why), never an exception
carrying data.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .errors import RunStopped
from .results import RUN_FIGURES, Result, replacing_set, summarize, write_json
from .writable import check_out_dir

__all__ = ["RUN_FILES", "STOPS", "Outcome", "check_out_dir", "execute", "write_run"]

RUN_FILES = ("results.csv", "summary.json", *RUN_FIGURES)  # what a run owns in OUT
STOPS = ("completed", "stopped", "interrupted")  # why a run ended


@dataclass(frozen=True)
class Outcome:
    """What one run gave.

    result: the recorded rows (every record_every-th step, and the last) until the end;
    loop: the closed loop that ran (pmarm_models.reference.ClosedLoop);
    described: what ran, for summary.json (the scenario's data, or ``{"ssp": path}``);
    metrics: the pmarm_models.metrics.StepMetrics of every communication step.
    """

    result: Result
    loop: object
    described: dict
    metrics: object

    @property
    def stop(self) -> str:
        """Why it ended: one of :data:`STOPS`."""
        if self.result.interrupted:
            return "interrupted"
        return "stopped" if self.result.error is not None else "completed"

    @property
    def error(self) -> str | None:
        """What stopped it (None when it completed)."""
        return self.result.error

    def summary(self) -> dict:
        """summary.json of the run (of any SSP system: :func:`harness.anyrun.summarize_any`)."""
        if self.loop is None:
            from .anyrun import summarize_any

            summary = summarize_any(self.result, self.described, self.metrics)
        else:
            summary = summarize(self.result, self.loop, self.described, self.metrics)
        summary["interrupted"] = self.stop == "interrupted"
        return summary


def execute(source, engine: str | None = None, *, loop=None, fmu_dir: Path | None = None,
            progress: Callable[[int, int], None] | None = None, record_every: int | None = None,
            step: float | None = None, stop_time: float | None = None, coupling: str | None = None,
            max_steps: int | None = None, fmi: int = 2) -> Outcome:
    """Run ``source`` — a :class:`harness.scenario.Scenario` or the path of an SSP file —
    on ``engine`` (default: the scenario's, for an SSP harness).

    loop: the scenario's closed loop when the caller built it already (a sweep's path);
    fmu_dir: prebuilt FMUs (scenarios only; default the build cache); fmi: the FMI edition
    of the units a scenario runs on (2 or 3; an engine that cannot load it is refused); record_every: steps
    between recorded rows (default: the scenario's record_interval; an SSP's: 1). What the engine
    cannot do (an SSP, a coupling the user gave) is refused before anything runs.

    For an SSP everything comes from the file: the units' start values (the closed loop,
    for the summary), the time grid, and — from its pmarm annotation (``export-ssp``) —
    the coupling our master uses and the summary's transient window; an engine that
    couples otherwise runs its own coupling (logged). An SSP whose plant would take more
    than ``max_steps`` RK4 steps (default :data:`harness.scenario.MAX_STEPS`) is refused
    before it runs, as a scenario is when it is loaded. An SSP of any other system runs
    through :func:`harness.anyrun.execute_any` (``step``, ``stop_time``, ``coupling``
    override the SSD's; the Outcome's ``loop`` is None).
    """
    from .engines import RunRequest, check_coupling, check_fmi, run_engine

    if isinstance(source, (str, Path)):
        from .anyrun import execute_any

        given = {"step": step, "stop_time": stop_time, "coupling": coupling}
        ran = execute_any(Path(source), engine or "harness", progress, record_every or 1, **given)
        if ran is not None:
            result, described, metrics = ran
            return Outcome(result, None, described, metrics)
        return _execute_ssp(Path(source), engine or "harness", progress, record_every or 1, max_steps)
    engine = engine or source.engine
    check_coupling(engine, source.experiment.coupling)
    check_fmi(engine, fmi)
    loop = loop or source.closed_loop()
    request = RunRequest(loop=loop, path_csv=source.path_csv_file, fmu_dir=fmu_dir,
                         record_every=record_every or source.record_every, progress=progress, fmi=fmi)
    result, metrics = run_engine(engine, request)
    return Outcome(result, loop, source.model_dump(exclude={"base_dir"}), metrics)


def _execute_ssp(ssp: Path, engine: str, progress, record_every: int, max_steps: int | None) -> Outcome:
    import logging

    from .engines import CAPABILITIES, RunRequest, capabilities, engine_module, run_engine
    from .errors import ScenarioError
    from .ssp.loop import read_loop

    caps = capabilities(engine)
    if not caps.runs_ssp:
        can = [name for name, (_, c) in CAPABILITIES.items() if c.runs_ssp]
        raise ScenarioError(f"--ssp: the {engine} engine runs scenarios, not SSPs (use {', '.join(can[:-1])} or {can[-1]})")
    engine_module(engine)  # EngineUnavailable before the SSP is unpacked
    given, ssp = str(ssp), ssp.resolve()  # the foreign engines run it from their own folder
    with tempfile.TemporaryDirectory(prefix="pmarm-ssp-") as tmp:
        system, loop = read_loop(ssp, Path(tmp))
        _check_ssp_work(system, loop, ssp, max_steps)
        if loop.experiment.coupling not in caps.couplings:
            logging.getLogger("pmarm.run").info("%s couples %s: the SSP's coupling %r is the harness's", engine,
                                                "/".join(caps.couplings), loop.experiment.coupling)
        request = RunRequest(loop=loop, progress=progress, ssp=ssp, system=system, record_every=record_every)
        result, metrics = run_engine(engine, request)
    return Outcome(result, loop, {"ssp": given}, metrics)


def _check_ssp_work(system, loop, ssp: Path, max_steps: int | None) -> None:
    """ScenarioError when the SSP's plant would take more than ``max_steps`` RK4 steps."""
    from fmus import parameters as fp

    from .scenario import MAX_STEPS, check_work

    plant = {**fp.defaults(fp.PLANT_PARAMETERS), **system.component("plant").start_values}
    check_work(loop.experiment, MAX_STEPS if max_steps is None else max_steps, float(plant["max_internal_step"]),
               origin=f"--ssp {ssp.name}")


def write_run(outcome: Outcome, title: str, out: Path, plots: bool) -> dict:
    """Write the run's files into ``out`` as a whole (:func:`harness.results.replacing_set`:
    the previous run's stay until every new one is complete, then are replaced; a folder
    never mixes two runs); its summary. RunStopped when it stopped early (not when it was
    interrupted: the caller goes on with the interruption)."""
    result = outcome.result
    summary = outcome.summary()
    with replacing_set(out, RUN_FILES) as stage:
        result.to_csv(stage / "results.csv")
        write_json(stage / "summary.json", summary)
        if outcome.stop == "completed" and plots:
            from .plots import save_run_figures

            save_run_figures(result, outcome.loop.controller.error_bound, title, stage)
    if outcome.stop == "stopped":
        raise RunStopped(f"run stopped: {result.error} (partial results in {out})")
    return summary
