"""Robustness sweeps at scale (Issue 6): random plants around the ideal muscle, on Dask.

The procedure of Section VI: the controller keeps its ideal model, the plant's F, K and B
coefficients (both groups, each of F0 F1 K0 K1 B0i B1i B0d B1d) are drawn uniformly
within ±spread of their nominal (ideal) values, and every plant tracks the path.

Reproducibility. Sample i draws 16 numbers u ~ U[−1, 1) from
``numpy.random.default_rng(numpy.random.SeedSequence([seed, i]))``: shoulder F0..B1d,
then elbow F0..B1d; coefficient = nominal · (1 + spread · u). Sample i is therefore the
same plant whatever the number of samples, the workers or the order of completion.

Rows. One row per (sample, path, mass): by default the scenario's path and its link
mass (m1 = m2), so N samples are N rows; ``paths`` and ``masses`` multiply them.

Execution. Each row is a full run of :func:`harness.run.run_scenario` (engine
"harness": the three FMUs under our fmpy master; "reference": the in-process closed
loop) in a Dask task. By default on a LocalCluster (W worker processes, one thread
each, bound to 127.0.0.1, no dashboard), or on the workers of an existing scheduler.
The FMUs (and a path CSV) travel to the workers as a worker plugin holding their bytes:
every worker, also one that joins or is restarted later, unpacks them into its own local
directory; no shared filesystem is assumed (the workers need the pmarm package, as
they run the harness). A simulation that fails (non-finite plant state, a path point
out of reach, an FMU error) is a result: its row is stored with the message and not
retried (``retry_failed`` / ``--retry-failed`` asks for it). A worker that dies has its tasks rescheduled by Dask
(``distributed.scheduler.allowed-failures``); a task that still cannot finish is stored
as "lost" and is computed again by the next run.

Store and resume: :mod:`harness.sweep_store` (DIR/sweep.sqlite). Each finished row is
committed at once; a run computes only the rows that the store lacks, and refuses a
store made with another seed, spread, engine or scenario.

Outputs: DIR/summary.json (:func:`analyze`: counts, fraction within the bound, claims,
worst samples, failures, the sensitivity ranking), DIR/sensitivity.csv (Spearman ρ of
each drawn coefficient with each joint's late error) and the figures of
:mod:`harness.sweep_plots`, all written atomically.
"""
from __future__ import annotations

import copy
import hashlib
import logging
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Callable, Iterator, Mapping, Sequence

import click
import numpy as np

from pmarm_models.muscle import IDEAL
from pmarm_models.paths import PATH_KINDS

from .scenario import Scenario, ScenarioError, scenario_from_dict
from .sweep_analysis import SUMMARY_NAME, analyze, spearman, write_outputs
from .sweep_store import (
    COEFFICIENT_COLUMNS,
    COEFFICIENTS,
    FLAG_COLUMNS,
    FORMAT,
    JOINTS,
    STORE_NAME,
    StoreMismatch,
    SweepStore,
)

__all__ = [
    "SWEEP_ENGINES",
    "SweepError",
    "RowSpec",
    "SweepPlan",
    "SweepReport",
    "draw_plant",
    "plan_sweep",
    "run_sweep",
    "default_workers",
    "analyze",
    "spearman",
    "sweep",
]

SWEEP_ENGINES = ("harness", "reference")
PATH_CSV = "path.csv"  # the scenario's path samples, as unpacked on a worker
TASK_RETRIES = 1  # re-runs of a task that raised (infrastructure, not simulation, errors)
CONNECT_TIMEOUT_S = 10.0

log = logging.getLogger(__name__)


class SweepError(ValueError):
    """A sweep cannot start: a bad parameter, an incompatible store, no scheduler."""


# -- the plants -------------------------------------------------------------------------
def draw_plant(seed: int, sample_id: int, spread: float) -> dict[str, float]:
    """The drawn coefficients of sample ``sample_id``: column name → value.

    Names are ``shoulder_F0`` … ``elbow_B1d`` (:data:`harness.sweep_store.COEFFICIENT_COLUMNS`),
    each nominal · (1 + spread · u), u ~ U[−1, 1), nominal the ideal coefficients.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, sample_id]))
    u = rng.uniform(-1.0, 1.0, size=len(COEFFICIENT_COLUMNS))
    nominal = IDEAL.numbers()
    return {
        col: float(nominal[col.split("_", 1)[1]] * (1.0 + spread * ui)) for col, ui in zip(COEFFICIENT_COLUMNS, u)
    }


@dataclass(frozen=True)
class RowSpec:
    """One row to compute: the plant of ``sample_id`` on ``path`` with link mass ``mass``.

    coefficients: the 16 values in COEFFICIENT_COLUMNS order. fault: for tests only
    (``"unstable"`` multiplies shoulder F1 by 1e3 so the plant diverges;
    ``"exit-once:FILE"`` kills the worker process on the first attempt, FILE marking it;
    ``"exit-always"`` kills every worker that runs the row).
    """

    sample_id: int
    path: str
    mass: float
    coefficients: tuple[float, ...]
    fault: str | None = None

    @property
    def key(self) -> tuple[int, str, float]:
        return (self.sample_id, self.path, self.mass)

    def coefficient_map(self) -> dict[str, float]:
        return dict(zip(COEFFICIENT_COLUMNS, self.coefficients))


@dataclass(frozen=True)
class _Job:
    """What every task needs besides its row (small: sent with each task)."""

    scenario: dict  # the base scenario (TOML-shaped), without [shoulder]/[elbow]
    engine: str
    csv_label: str | None  # the row path label that means "the scenario's CSV"
    plugin: str | None  # name of the worker plugin holding the files, if any


def _scenario_data(job: _Job, spec: RowSpec) -> dict:
    """The TOML-shaped scenario of one row."""
    d = copy.deepcopy(job.scenario)
    c = spec.coefficient_map()
    for joint in JOINTS:
        d[joint] = {"set": "custom", **{k: c[f"{joint}_{k}"] for k in COEFFICIENTS}}
    path = d.setdefault("path", {})
    if job.csv_label is not None and spec.path == job.csv_label:
        path.pop("kind", None)
        path["csv"] = PATH_CSV
    else:
        path.pop("csv", None)
        path["kind"] = spec.path
    arm = d.setdefault("arm", {})
    arm["m1"] = arm["m2"] = spec.mass
    d.setdefault("experiment", {})["engine"] = job.engine
    return d


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: the scenario, the draws and the grid of rows."""

    scenario: Scenario
    samples: int
    spread: float
    seed: int
    paths: tuple[str, ...]
    masses: tuple[float, ...]
    engine: str
    base: dict = field(repr=False)  # the scenario, TOML-shaped, without [shoulder]/[elbow]
    csv_bytes: bytes | None = field(default=None, repr=False)
    csv_label: str | None = None

    def rows(self, faults: Mapping[int, str] | None = None) -> Iterator[RowSpec]:
        """Every row, sample by sample (then path, then mass)."""
        faults = faults or {}
        for i in range(self.samples):
            c = draw_plant(self.seed, i, self.spread)
            fault = faults.get(i)
            if fault == "unstable":
                c["shoulder_F1"] *= 1e3
            coeffs = tuple(c[k] for k in COEFFICIENT_COLUMNS)
            for p in self.paths:
                for m in self.masses:
                    yield RowSpec(i, p, m, coeffs, fault)

    @property
    def n_rows(self) -> int:
        return self.samples * len(self.paths) * len(self.masses)

    def keys(self) -> set[tuple[int, str, float]]:
        return {(i, p, m) for i in range(self.samples) for p in self.paths for m in self.masses}

    def identity(self) -> dict:
        """What a store must share with this plan to be resumed by it."""
        sc = {k: v for k, v in self.base.items() if k not in ("name", "description")}
        sc = copy.deepcopy(sc)
        sc.get("path", {}).pop("kind", None)
        if "csv" in sc.get("path", {}):
            sc["path"]["csv"] = "sha256:" + hashlib.sha256(self.csv_bytes or b"").hexdigest()
        for k in ("m1", "m2"):
            sc.get("arm", {}).pop(k, None)
        sc.get("experiment", {}).pop("engine", None)
        return {
            "format": FORMAT,
            "seed": self.seed,
            "spread": self.spread,
            "engine": self.engine,
            "nominal": "ideal",
            "scenario": sc,
        }


def _parse_list(text: str | Sequence | None) -> list[str] | None:
    if text is None:
        return None
    items = text.split(",") if isinstance(text, str) else list(text)
    out = [str(x).strip() for x in items]
    if not out or any(not x for x in out):
        raise SweepError(f"expected a comma-separated list, got {text!r}")
    return out


def plan_sweep(
    scenario: Scenario,
    samples: int,
    spread: float = 0.5,
    seed: int = 0,
    paths: str | Sequence[str] | None = None,
    masses: str | Sequence[float] | None = None,
    engine: str | None = None,
) -> SweepPlan:
    """Validate the sweep's parameters; raises SweepError naming the bad one."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepError(f"--samples must be a whole number >= 1, got {samples!r}")
    if not (isinstance(spread, (int, float)) and 0.0 < spread < 1.0):
        raise SweepError(f"--spread must lie in (0, 1) (a fraction of each nominal coefficient), got {spread!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"--seed must be a whole number >= 0, got {seed!r}")
    engine = engine or scenario.engine
    if engine not in SWEEP_ENGINES:
        raise SweepError(f"a sweep runs on the engine harness or reference, got {engine!r}")

    base = scenario.model_dump(exclude_none=True, exclude={"base_dir", "shoulder", "elbow"})
    csv_bytes = csv_label = None
    if scenario.path.csv:
        csv_file = Path(scenario.base_dir) / scenario.path.csv
        try:
            csv_bytes = csv_file.read_bytes()
        except OSError as exc:
            raise SweepError(f"cannot read the path CSV {csv_file}: {exc.strerror}") from None
        csv_label = "csv:" + csv_file.name

    path_list = _parse_list(paths)
    if path_list is None:
        path_list = [csv_label or scenario.path.kind or "spline"]
    else:
        bad = [p for p in path_list if p not in PATH_KINDS]
        if bad:
            raise SweepError(f"unknown path {bad[0]!r} in --paths: expected {', '.join(PATH_KINDS)}")
    mass_list = _parse_list(masses)
    if mass_list is None:
        arm = scenario.closed_loop().plant.arm
        if arm.m1 != arm.m2:
            raise SweepError(f"the scenario's link masses differ (m1 = {arm.m1}, m2 = {arm.m2}): give --masses")
        mass_values = [float(arm.m1)]
    else:
        mass_values = []
        for m in mass_list:
            try:
                v = float(m)
            except ValueError:
                raise SweepError(f"--masses: {m!r} is not a number") from None
            if not (math.isfinite(v) and v > 0):
                raise SweepError(f"--masses: link masses must be positive [kg], got {m}")
            mass_values.append(v)
    plan = SweepPlan(
        scenario=scenario,
        samples=samples,
        spread=float(spread),
        seed=seed,
        paths=tuple(dict.fromkeys(path_list)),
        masses=tuple(dict.fromkeys(mass_values)),
        engine=engine,
        base=base,
        csv_bytes=csv_bytes,
        csv_label=csv_label,
    )
    # validate every (path, mass) once now, with the ideal plant, not mid-sweep
    job = _Job(base, engine, csv_label, None)
    nominal = tuple(IDEAL.numbers()[k.split("_", 1)[1]] for k in COEFFICIENT_COLUMNS)
    with tempfile.TemporaryDirectory(prefix="pmarm-sweep-check-") as tmp:
        if csv_bytes is not None:
            (Path(tmp) / PATH_CSV).write_bytes(csv_bytes)
        for p in plan.paths:
            for m in plan.masses:
                data = _scenario_data(job, RowSpec(0, p, m, nominal))
                try:
                    scenario_from_dict(data, f"sweep ({p}, {m:g} kg)", tmp)
                except ScenarioError as exc:
                    raise SweepError(str(exc)) from None
    return plan


# -- one row ----------------------------------------------------------------------------
def _materialize(files: Mapping[str, bytes], dest: Path) -> Path:
    """Write ``files`` into ``dest`` (atomically: a complete folder or none)."""
    dest = Path(dest)
    if dest.is_dir():
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".unpack-", dir=dest.parent))
    try:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        os.replace(tmp, dest)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not dest.is_dir():
            raise
    return dest


def _apply_test_fault(spec: RowSpec) -> None:
    """The test-only faults that kill the process running the row (see RowSpec)."""
    if spec.fault == "exit-always":
        os._exit(70)  # a worker dying mid-task, as a crash or the OOM killer would
    if spec.fault and spec.fault.startswith("exit-once:"):
        marker = Path(spec.fault.split(":", 1)[1])
        if not marker.exists():
            marker.write_text(f"sample {spec.sample_id} killed its worker (pid {os.getpid()})\n")
            os._exit(70)


def _simulate_row(job: _Job, spec: RowSpec, fmu_dir: Path | None, base_dir: Path | None) -> dict:
    """Run one row; the outcome columns (status, metrics or error, elapsed_s)."""
    from .run import run_scenario, summarize

    _apply_test_fault(spec)
    t0 = time.perf_counter()
    out: dict = {"status": "ok", "error": None}
    try:
        sc = scenario_from_dict(_scenario_data(job, spec), f"sample {spec.sample_id}", base_dir or ".")
        result = run_scenario(sc, engine=job.engine, fmu_dir=fmu_dir)
        if result.error is not None:
            out = {"status": "failed", "error": result.error}
        else:
            m = summarize(result, sc)
            late, peak = m["max_error_after_transient_rad"], m["max_error_rad"]
            out.update(
                late_error_shoulder_rad=float(late[0]),
                late_error_elbow_rad=float(late[1]),
                max_error_shoulder_rad=float(peak[0]),
                max_error_elbow_rad=float(peak[1]),
                pressure_min_kPa=float(m["pressure_min_kPa"]),
                pressure_max_kPa=float(m["pressure_max_kPa"]),
                **{k: int(bool(m[k])) for k in FLAG_COLUMNS},
            )
    except Exception as exc:  # a sample's failure, of whatever kind, is data: record it
        out = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def _run_on_worker(job: _Job, spec: RowSpec) -> dict:
    """The Dask task: one row on a worker, with the files its plugin unpacked."""
    from distributed import get_worker

    worker = get_worker()
    fmu_dir = base_dir = None
    if job.plugin is not None:
        plugin = worker.plugins.get(job.plugin)
        if plugin is None or getattr(plugin, "dir", None) is None:
            raise RuntimeError(f"worker {worker.address} lacks the sweep's files (plugin {job.plugin})")
        base_dir = plugin.dir
        fmu_dir = plugin.dir if job.engine == "harness" else None
    out = _simulate_row(job, spec, fmu_dir, base_dir)
    out["worker"] = worker.address
    return out


def _files_plugin(name: str, files: dict[str, bytes]):
    from distributed.diagnostics.plugin import WorkerPlugin

    class SweepFiles(WorkerPlugin):
        """Unpacks the sweep's FMUs (and path CSV) into each worker's local directory."""

        def __init__(self):
            self.name, self.files, self.dir = name, files, None

        def setup(self, worker) -> None:
            self.dir = _materialize(self.files, Path(worker.local_directory) / self.name)

        def teardown(self, worker) -> None:
            if self.dir is not None:
                shutil.rmtree(self.dir, ignore_errors=True)

    return SweepFiles()


def _warm_up() -> None:
    """Import the harness on a worker before the clock starts (startup, not compute)."""
    import harness.run  # noqa: F401
    import harness.scenario  # noqa: F401

    try:
        import harness.fmu_slave  # noqa: F401  (fmpy)
    except ImportError:
        pass


# -- the sweep --------------------------------------------------------------------------
@dataclass
class SweepReport:
    """What one call of :func:`run_sweep` did.

    summary: DIR/summary.json's content. computed: rows computed by this run (stored,
    whatever their status); skipped: rows the store already had; workers: the number
    of worker threads (0: in process); startup_s: cluster start, file upload and
    warm-up [s]; compute_s: from the first submission to the last stored row [s].
    """

    out: Path
    summary: dict
    computed: int = 0
    skipped: int = 0
    workers: int = 0
    startup_s: float = 0.0
    compute_s: float = 0.0

    @property
    def rate(self) -> float:
        """Rows per second of compute time."""
        return self.computed / self.compute_s if self.compute_s > 0 else float("nan")

    @property
    def missing(self) -> int:
        return int(self.summary.get("missing", 0))


def default_workers() -> int:
    """The core count available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# A worker's event loop wakes for the statistical profiler (every 10 ms), its tick (20 ms)
# and monitors; each wake takes the GIL from the simulation. A sweep needs none of them
# often (on this 2-core machine rows ran up to ~20 % slower in a worker with the
# defaults; noisy, but never faster).
_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextmanager
def _dask_client(workers: int, scheduler: str | None):
    """A Client on a fresh LocalCluster (closed on every path), or on ``scheduler``."""
    import distributed  # before dask.config.set: distributed's defaults must be loaded
    import dask

    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        with client:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except TimeoutError:
                raise SweepError(f"the Dask scheduler at {scheduler} has no workers") from None
            yield client
        return
    with dask.config.set(_QUIET_WORKERS), distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        # the scheduler's plain HTTP endpoint (health, metrics; no dashboard): loopback, any port
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        # CRITICAL: a simultaneous shutdown makes workers log heartbeat errors (dask/distributed
        # #7105, #9032); every failure that matters reaches us through the futures
        silence_logs=logging.CRITICAL,
    ) as cluster, distributed.Client(cluster, set_as_default=False) as client:
        yield client


def _payload_files(plan: SweepPlan, fmu_dir: Path | None) -> dict[str, bytes]:
    """The bytes the workers need: the three FMUs (harness engine) and the path CSV."""
    files: dict[str, bytes] = {}
    if plan.csv_bytes is not None:
        files[PATH_CSV] = plan.csv_bytes
    if plan.engine == "harness":
        from .run import ensure_fmus

        csv_path = Path(plan.scenario.base_dir) / plan.scenario.path.csv if plan.scenario.path.csv else None
        for p in ensure_fmus(fmu_dir, path_csv=csv_path).values():
            files[Path(p).name] = Path(p).read_bytes()
    return files


def _store_row(store: SweepStore, plan: SweepPlan, spec: RowSpec, outcome: Mapping) -> None:
    store.put(
        {
            "sample_id": spec.sample_id,
            "path": spec.path,
            "mass": spec.mass,
            "seed": plan.seed,
            **spec.coefficient_map(),
            "engine": plan.engine,
            **outcome,
        }
    )


class _Progress:
    """done / total, rate and ETA on stderr (tqdm), with the count of failed rows."""

    def __init__(self, total: int, done: int, enabled: bool):
        from tqdm import tqdm

        self.failed = 0
        self.bar = tqdm(
            total=total,
            initial=done,
            desc="sweep",
            unit="row",
            file=sys.stderr,
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.05,
        )

    def update(self, status: str) -> None:
        if status != "ok":
            self.failed += 1
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def run_sweep(
    plan: SweepPlan,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    fmu_dir: Path | None = None,
    progress: bool = False,
    plots: bool = True,
    on_row: Callable[[RowSpec, dict], None] | None = None,
    faults: Mapping[int, str] | None = None,
    retry_failed: bool = False,
) -> SweepReport:
    """Compute the rows of ``plan`` that ``out``/sweep.sqlite lacks; write the summary.

    workers: LocalCluster worker processes (default: the core count; 0: run the rows in
    this process, without Dask). scheduler: address of a running Dask scheduler
    (instead of a LocalCluster). fmu_dir: prebuilt FMUs (default: the build cache).
    on_row(spec, outcome): called after each row is committed (tests use it to
    interrupt). faults: sample id → test-only fault (see :class:`RowSpec`).
    retry_failed: compute the rows stored as failed again (e.g. after fixing an FMU).

    Raises SweepError before any work (bad store, no scheduler); KeyboardInterrupt
    propagates after the cluster and the store are closed, every finished row stored.
    """
    out = Path(out)
    if workers is not None and scheduler:
        raise SweepError("give either --workers or --scheduler, not both")
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise SweepError(f"--workers must be a whole number >= 0, got {workers!r}")
    report = SweepReport(out=out, summary={})
    with SweepStore(out / STORE_NAME) as store:
        try:
            store.claim(plan.identity())
        except StoreMismatch as exc:
            raise SweepError(str(exc)) from None
        finished = store.finished_keys(("ok",) if retry_failed else ("ok", "failed"))
        todo = [s for s in plan.rows(faults) if s.key not in finished]
        report.skipped = plan.n_rows - len(todo)
        if todo:
            _execute(plan, todo, store, report, workers, scheduler, fmu_dir, on_row, progress)
        rows = store.rows(plan.keys())
    report.summary = analyze(rows, plan)
    write_outputs(out, report.summary, rows, plan, plots)
    return report


def _execute(plan, todo, store, report, workers, scheduler, fmu_dir, on_row, progress) -> None:
    """Compute ``todo``: in process (workers == 0) or on Dask; store each row as it ends."""
    files = _payload_files(plan, fmu_dir)
    t0 = time.perf_counter()
    bar: _Progress | None = None

    @contextmanager
    def computing():
        nonlocal bar
        report.startup_s = time.perf_counter() - t0
        bar = _Progress(plan.n_rows, report.skipped, progress)
        t1 = time.perf_counter()
        try:
            yield
        finally:
            report.compute_s = time.perf_counter() - t1
            bar.close()

    def done(spec: RowSpec, outcome: dict) -> None:
        _store_row(store, plan, spec, outcome)
        report.computed += 1
        bar.update(outcome["status"])
        if on_row is not None:
            on_row(spec, outcome)

    if workers == 0 and not scheduler:
        with tempfile.TemporaryDirectory(prefix="pmarm-sweep-") as tmp:
            base_dir = _materialize(files, Path(tmp) / "files") if files else None
            fmu = base_dir if plan.engine == "harness" else None
            job = _Job(plan.base, plan.engine, plan.csv_label, None)
            with computing():
                for spec in todo:
                    outcome = _simulate_row(job, spec, fmu, base_dir)
                    outcome["worker"] = "in-process"
                    done(spec, outcome)
        return

    token = uuid.uuid4().hex[:8]  # this run's: task keys and plugin never meet another sweep's
    plugin = f"pmarm-sweep-{hashlib.sha256(b''.join(files.values())).hexdigest()[:12]}-{token}" if files else None
    with _dask_client(workers, scheduler) as client:
        registered = False
        try:
            if plugin is not None:
                client.register_plugin(_files_plugin(plugin, files), name=plugin)
                registered = True
            client.run(_warm_up)
            report.workers = sum(client.nthreads().values())
            job = _Job(plan.base, plan.engine, plan.csv_label, plugin)
            with computing():
                _run_futures(client, job, todo, token, 4 * report.workers + 4, done)
        finally:
            if registered and scheduler:  # a shared cluster keeps no trace of this sweep
                try:
                    client.unregister_worker_plugin(plugin)
                except (OSError, RuntimeError, ValueError, TimeoutError) as exc:
                    log.warning("could not unregister the worker plugin %s: %s", plugin, exc)


def _run_futures(client, job: _Job, todo: list[RowSpec], token: str, window: int, done) -> None:
    """Keep ``window`` row tasks in flight; store each row as it completes.

    Results come with the completions (gathered in the background, in batches), and
    each batch is replaced by as many new tasks with one call: a few Dask messages per
    row, not a round trip each.
    """
    from concurrent.futures import CancelledError

    from distributed import as_completed

    pending = iter(todo)
    spec_of: dict[str, RowSpec] = {}
    ac = as_completed(loop=client.loop, with_results=True, raise_errors=False)

    def submit(n: int) -> None:
        specs = list(islice(pending, n))
        if not specs:
            return
        keys = [f"pmarm-row-{s.sample_id}-{s.path}-{s.mass:g}-{token}" for s in specs]
        futures = client.map(_run_on_worker, [job] * len(specs), specs, key=keys, retries=TASK_RETRIES, pure=False)
        for f, spec in zip(futures, specs):
            spec_of[f.key] = spec
        ac.update(futures)

    submit(window)
    for batch in ac.batches():
        for fut, result in batch:
            spec = spec_of.pop(fut.key)
            if isinstance(result, CancelledError) or fut.status == "cancelled":
                outcome = {"status": "lost", "error": f"the task was cancelled: {result}"}
            elif fut.status == "error":  # the task broke, not the simulation (KilledWorker, ...)
                exc = result[1]
                outcome = {"status": "lost", "error": f"{type(exc).__name__}: {exc}"}
            else:
                outcome = result
            fut.release()
            done(spec, outcome)
        submit(len(batch))


# -- the command line -------------------------------------------------------------------
@contextmanager
def _sigterm_as_interrupt():
    """SIGTERM stops the sweep as Ctrl-C does (cluster closed, rows kept)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _echo_summary(out: Path, summary: dict) -> None:
    f = summary["fraction_within_bound"]
    late = summary["late_error_rad"]
    line = (
        f"{out}: {summary['count']} of {summary['planned']} rows ({summary['completed']} completed, "
        f"{summary['failed']} failed), within bound: {'n/a' if f is None else f'{100 * f:.1f} %'}"
    )
    if late["shoulder"]:
        line += f", worst late error shoulder {late['shoulder']['max']:.4f} rad, elbow {late['elbow']['max']:.4f} rad"
    click.echo(line)
    if summary["failures"]:
        first = summary["failures"][0]
        click.echo(f"  {summary['failed']} failed, e.g. sample {first['sample_id']} ({first['path']}, {first['mass_kg']:g} kg): {first['error']}")
    sens = summary.get("sensitivity")
    if sens:
        for joint in JOINTS:
            top = ", ".join(
                f"{d['coefficient']} ({d['rho']:+.2f})" for d in sens[joint][:3] if d["rho"] is not None
            )
            click.echo(f"  {joint} late error, most influential: {top}")


@click.command("sweep")
@click.argument("scenario", required=False, type=click.Path(path_type=Path, dir_okay=False))
@click.option("--samples", "-n", type=int, default=100, show_default=True, help="Random plants to draw.")
@click.option("--spread", type=float, default=0.5, show_default=True, help="Each coefficient uniform within ±spread of its ideal value, in (0, 1).")
@click.option("--seed", type=int, default=0, show_default=True, help="Sample i is the plant of (seed, i).")
@click.option("--paths", help="Comma-separated paths, of spline,line,circle (default: the scenario's).")
@click.option("--masses", help="Comma-separated link masses m1 = m2 [kg] (default: the scenario's).")
@click.option("--workers", type=int, help="LocalCluster worker processes (default: the core count; 0: in this process, without Dask).")
@click.option("--scheduler", metavar="ADDRESS", help="Run on an existing Dask scheduler, e.g. tcp://HOST:8786.")
@click.option("--engine", type=click.Choice(SWEEP_ENGINES), help="Who runs each sample (default: the scenario's, else harness).")
@click.option("--fmu-dir", type=click.Path(path_type=Path, file_okay=False), help="Use these built FMUs instead of the cache.")
@click.option("--retry-failed", is_flag=True, help="Compute the rows stored as failed again.")
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=Path("out/sweep"), show_default=True)
def sweep(scenario, samples, spread, seed, paths, masses, workers, scheduler, engine, fmu_dir, retry_failed, no_plots, out) -> None:
    """Robustness sweep: random plants around the ideal muscle, each a full co-simulation.

    Rows are stored in OUT/sweep.sqlite as they finish; the same command resumes an
    interrupted sweep. Ends with OUT/summary.json and figures.
    """
    from pmarm_models.errors import ModelError

    from .cli import UserError, scenario_with_flags
    from .run import RunError

    try:
        sc = scenario_with_flags(scenario)
        if sc.shoulder.set != "ideal" or sc.elbow.set != "ideal":
            click.echo("note: the sweep draws the plant around the ideal coefficients; [shoulder]/[elbow] are ignored", err=True)
        plan = plan_sweep(sc, samples, spread, seed, paths, masses, engine)
        with _sigterm_as_interrupt():
            report = run_sweep(
                plan,
                out,
                workers=workers,
                scheduler=scheduler,
                fmu_dir=fmu_dir,
                progress=True,
                plots=not no_plots,
                retry_failed=retry_failed,
            )
    except KeyboardInterrupt:
        click.echo(f"interrupted: finished rows are kept in {out / STORE_NAME}; run the same command to resume", err=True)
        raise SystemExit(130) from None
    except (SweepError, ScenarioError, RunError, ModelError) as exc:
        raise UserError(str(exc)) from None
    _echo_summary(out, report.summary)
    if report.missing:
        raise click.ClickException(
            f"{report.missing} row(s) could not be computed (see lost_rows in {out / SUMMARY_NAME}); run the same command to retry them"
        )


if __name__ == "__main__":  # python -m harness.sweep (run through the module, so tasks pickle by name)
    from harness.sweep import sweep as _command

    _command()
