"""The crosscheck matrix: every selected host × every experiment, each checked against its baseline.

:func:`plan` checks the input (scenarios, hosts, tolerance, FMU folder) before anything
runs and raises a :class:`harness.errors.UserError` for a bad one; :func:`run_crosscheck`
runs the plan and returns a :class:`Report` (written by :mod:`harness.crosscheck.report`).
"""
from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..errors import CrosscheckError, PmarmError
from .compare import Check, compare
from .hosts import HOST_NAMES, HOSTS, Host, HostSkipped, Trial, edition_rows

__all__ = ["Plan", "Report", "select_hosts", "parse_editions", "load_experiments", "plan", "run_crosscheck",
           "run_check"]


@dataclass(frozen=True)
class Plan:
    """What a crosscheck runs: (name, Scenario) pairs, the host rows (of each FMI edition
    in ``editions``), the tolerance override."""

    experiments: list
    hosts: list[Host]
    fmu_dir: Path | None = None
    tolerance: float | None = None
    ssps: tuple = ()  # SSP files (harness.crosscheck.anyssp), crosschecked instead of scenarios
    editions: tuple[int, ...] = (2,)  # the FMI editions of the units the scenarios run on


@dataclass
class Report:
    """The checks of a crosscheck, host rows × experiments."""

    experiments: list[str]
    hosts: list[Host]
    tolerance: float | None
    checks: list[Check] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)  # host row → why it is not available
    interrupted: str | None = None  # what stopped it early (Ctrl-C, SIGTERM): the checks are those done

    @property
    def passed(self) -> bool:
        return not any(c.failed for c in self.checks)

    def counts(self) -> dict[str, int]:
        out = {s: 0 for s in ("pass", "fail", "error", "skipped", "baseline")}
        for c in self.checks:
            out[c.status] += 1
        return out

    def check(self, label: str, experiment: str) -> Check | None:
        return next((c for c in self.checks if c.label == label and c.experiment == experiment), None)


def select_hosts(names: str | None, rows: list[Host] | None = None) -> list[Host]:
    """The host rows of a comma-separated list (None or "all": every host of ``rows``,
    default :data:`HOSTS`)."""
    rows = HOSTS if rows is None else rows
    if names is None or names.strip() == "all":
        return list(rows)
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in HOST_NAMES]
    if unknown or not wanted:
        raise CrosscheckError(f"--hosts: unknown host(s) {', '.join(unknown) or '(none given)'}: "
                              f"expected a comma-separated list of {', '.join(HOST_NAMES)}")
    return [h for h in rows if h.name in wanted]


def parse_editions(text: str | None) -> tuple[int, ...]:
    """The FMI editions of ``--fmi`` ("2", "3", "2,3"; None: 2)."""
    if text is None:
        return (2,)
    wanted = [n.strip() for n in str(text).split(",") if n.strip()]
    if not wanted or any(n not in ("2", "3") for n in wanted):
        raise CrosscheckError(f"--fmi {text!r}: expected 2, 3 or 2,3 (the FMI editions of the units)")
    return tuple(sorted({int(n) for n in wanted}))


def load_experiments(scenarios, examples=(), paper: bool = False) -> list:
    """(name, Scenario) of every SCENARIO file, --example and (paper) Section VI experiment;
    the default scenario when none is given. ScenarioError for a bad one."""
    from ..examples import example_path
    from ..experiments import PAPER_EXPERIMENTS
    from ..scenario import load_scenario

    paths = [Path(p) for p in scenarios] + [example_path(e) for e in examples]
    if paper:
        paths += [example_path(e[0]) for e in PAPER_EXPERIMENTS]
    out, seen = [], set()
    for p in paths or [None]:
        sc = load_scenario(p)
        name = p.stem if p is not None else sc.name
        base, k = name, 2
        while name in seen:
            name, k = f"{base}-{k}", k + 1
        seen.add(name)
        out.append((name, sc))
    return out


def plan(scenarios=(), examples=(), paper=False, hosts: str | None = None, fmu_dir: Path | None = None,
         tolerance: float | None = None, ssps=(), fmi: str | None = None) -> Plan:
    """A checked crosscheck: UserError (one line) for anything wrong, before any run."""
    from ..fmu_cache import ensure_fmus

    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise CrosscheckError(f"--tolerance must be a finite number >= 0, got {tolerance!r}")
    editions = parse_editions(fmi)
    if ssps:
        if fmi is not None:
            raise CrosscheckError("--ssp crosschecks the SSP's own units: --fmi cannot be combined with it")
        return _plan_ssps(ssps, scenarios or examples or paper or fmu_dir, hosts, tolerance)
    rows = edition_rows(select_hosts(hosts), editions)
    experiments = load_experiments(scenarios, examples, paper)
    if fmu_dir is not None:
        for edition in editions:
            ensure_fmus(Path(fmu_dir), fmi=edition)  # FmuError naming the missing FMUs
    return Plan(experiments, rows, Path(fmu_dir) if fmu_dir else None, tolerance, editions=editions)


def _plan_ssps(ssps, others, hosts, tolerance) -> Plan:
    """The plan of ``--ssp`` files, each checked as ``pmarm run --ssp`` checks it."""
    from ..archives import check_archive
    from ..errors import SspError
    from ..ssp.common import SSD_NAME
    from .anyssp import SSP_HOSTS

    if others:
        raise CrosscheckError("--ssp crosschecks the SSP's own system: scenarios, --example, --paper and "
                              "--fmu-dir cannot be combined with it")
    for ssp in ssps:
        check_archive(ssp, SSD_NAME, error=SspError)
    return Plan([], select_hosts(hosts, SSP_HOSTS), None, tolerance, tuple(Path(s) for s in ssps))


def run_check(host: Host, trial: Trial, tolerance: float | None) -> Check:
    """One host × one experiment; never raises for a host's failure (status "error")."""
    check = Check(host.name, host.label, trial.name, host.baseline_label)
    start = time.perf_counter()
    try:
        observed = host.run(trial)
        if host.baseline is None:  # the reference: the baseline of the in-process hosts
            check.status, check.rows = "baseline", len(observed.result.time)
            check.message = "the baseline of the harness rows"
            return check
        base = observed.baseline or host.baseline
        check.baseline = f"{base[0]} ({base[1]})"
        try:
            baseline = trial.run(*base)
        except PmarmError as exc:
            check.status, check.message = "error", f"the baseline {check.baseline} failed: {exc}"
            return check
        per_signal = None if tolerance is not None else observed.tolerances
        default = tolerance if tolerance is not None else (host.tolerance or 0.0)
        compare(check, observed.result, baseline, default, per_signal, getattr(trial, "compared", None))
    except HostSkipped as exc:
        check.status, check.message = "skipped", str(exc)
    except PmarmError as exc:
        check.status, check.message = "error", str(exc)
    except Exception as exc:  # a host's library failing in an unforeseen way is a failed check
        where = traceback.extract_tb(exc.__traceback__)[-1]
        check.status = "error"
        check.message = f"{type(exc).__name__}: {exc} ({Path(where.filename).name}:{where.lineno})"
    finally:
        check.seconds = time.perf_counter() - start
    return check


def run_crosscheck(p: Plan, workdir: Path, on_check: Callable[[Check], None] | None = None) -> Report:
    """Every host row of ``p`` on every experiment (files of the runs in ``workdir``).
    Ctrl-C or SIGTERM ends it early: the report of the checks done, ``interrupted`` set."""
    names = [name for name, _ in p.experiments] + [Path(s).stem for s in p.ssps]
    report = Report(names, p.hosts, p.tolerance)
    try:
        _run_checks(p, workdir, report, on_check)
    except KeyboardInterrupt as exc:
        report.interrupted = str(exc) if str(exc) not in ("", "interrupted") else "interrupted"
    return report


def _run_checks(p: Plan, workdir: Path, report: Report, on_check) -> None:
    for host in p.hosts:
        reason = host.available() or (host.edition_skip(host.fmi) if host.fmi else None)
        if reason:
            report.skipped[host.label] = reason
    tools: dict = {}
    for name, trials in _trials(p, Path(workdir), tools):
        for host in p.hosts:
            trial = trials.get(host.fmi) or next(iter(trials.values()))
            if host.label in report.skipped:
                check = Check(host.name, host.label, name, host.baseline_label, "skipped",
                              message=report.skipped[host.label])
            else:
                check = run_check(host, trial, p.tolerance)
            report.checks.append(check)
            if on_check is not None:
                on_check(check)


def _trials(p: Plan, workdir: Path, tools: dict):
    """(name, {FMI version: Trial}) of every experiment of ``p``: scenarios (a trial per
    edition, sharing the runs), then SSP files (one trial, under None)."""
    for name, scenario in p.experiments:
        runs: dict = {}
        yield name, {f"{fmi}.0": Trial(name, scenario, p.fmu_dir, workdir / (name if fmi == 2 else f"{name}-fmi{fmi}"),
                                       tools, fmi, runs) for fmi in p.editions}
    if p.ssps:
        from .anyssp import SspTrial

        for ssp in p.ssps:
            yield Path(ssp).stem, {None: SspTrial(ssp, workdir / Path(ssp).stem, tools)}
