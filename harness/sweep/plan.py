"""Planning a robustness sweep: the drawn plants and the grid of rows (no execution).

The procedure of Section VI: the controller keeps its ideal model, the plant's F, K and B
coefficients (both groups, each of F0 F1 K0 K1 B0i B1i B0d B1d) are drawn uniformly
within ±spread of their nominal (ideal) values, and every plant tracks the path.

Reproducibility. Sample i draws 16 numbers u ~ U[−1, 1) from
``numpy.random.default_rng(numpy.random.SeedSequence([seed, i]))``: shoulder F0..B1d,
then elbow F0..B1d; coefficient = nominal · (1 + spread · u). Sample i is therefore the
same plant whatever the number of samples, the workers or the order of completion.

Rows. One row per (sample, path, mass, spread): by default the scenario's path and its
link mass (m1 = m2) and one spread, so N samples are N rows; ``paths``, ``masses`` and
``spreads`` multiply them. Sample i at spread s is the plant draw_plant(seed, i, s): the
same u for every spread, scaled by s.

Closed loops. The plan builds the closed loop of each path once (from the scenario, its
path replaced); a row's loop is that loop with the row's plant
(:func:`row_loop`: the batch engine's own statement of sample i's plant), so no row
goes through a scenario again.
"""
from __future__ import annotations

import copy
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Mapping, Sequence

import numpy as np

from pmarm_models.errors import ModelError
from pmarm_models.muscle import IDEAL
from pmarm_models.paths import PATH_KINDS
from pmarm_models.reference import ClosedLoop

from ..errors import ScenarioError, SweepError
from ..scenario import Scenario, scenario_from_dict
from . import DEFAULT_SPREAD, SWEEP_ENGINES, sweep_engine
from .store import COEFFICIENT_COLUMNS, FORMAT

__all__ = ["SWEEP_ENGINES", "PATH_CSV", "RowSpec", "Faults", "Task", "SweepPlan", "draw_plant", "plan_sweep", "row_loop"]

PATH_CSV = "path.csv"  # the scenario's path samples, as unpacked on a worker
MAX_ROWS = 1_000_000  # the most rows one sweep plans (samples × paths × masses × spreads)
MAX_SEED = 2**63 - 1  # the store keeps the seed as an SQLite INTEGER


def draw_plant(seed: int, sample_id: int, spread: float) -> dict[str, float]:
    """The drawn coefficients of sample ``sample_id``: column name → value.

    Names are ``shoulder_F0`` … ``elbow_B1d`` (:data:`harness.sweep.store.COEFFICIENT_COLUMNS`),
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
    """One row to compute: the plant of ``sample_id`` drawn at ``spread`` on ``path`` with
    link mass ``mass``.

    coefficients: the 16 values in COEFFICIENT_COLUMNS order.
    """

    sample_id: int
    path: str
    mass: float
    coefficients: tuple[float, ...]
    spread: float = DEFAULT_SPREAD

    @property
    def key(self) -> tuple[int, str, float, float]:
        return (self.sample_id, self.path, self.mass, self.spread)

    def coefficient_map(self) -> dict[str, float]:
        return dict(zip(COEFFICIENT_COLUMNS, self.coefficients))


def row_loop(base: ClosedLoop, spec: RowSpec) -> ClosedLoop:
    """``base`` with the plant of ``spec`` (its coefficients, in the base's length unit,
    and m1 = m2 = its mass); ValueError or ModelError for a plant that cannot be."""
    from ..batch.loop import BatchLoop

    return BatchLoop(base, np.array([spec.coefficients], dtype=float), np.array([spec.mass])).scalar_loop(0)


@dataclass(frozen=True)
class Faults:
    """Perturbations that only tests make (plan_sweep never does): ``rows(spec) -> spec``
    is applied on the worker before a row (or a chunk's row) runs, ``checks`` after it to
    the cross-check runs only. Tests perturb a plant or kill the worker with them
    (tests/sweep_faults.py)."""

    rows: Callable[[RowSpec], RowSpec] | None = None
    checks: Callable[[RowSpec], RowSpec] | None = None

    def row(self, spec: RowSpec) -> RowSpec:
        return self.rows(spec) if self.rows is not None else spec

    def check(self, spec: RowSpec) -> RowSpec:
        return self.checks(self.row(spec)) if self.checks is not None else self.row(spec)


@dataclass(frozen=True)
class Task:
    """What every work unit needs besides its rows (sent with each task).

    loops: path label → the closed loop of that path; engine: the run engine of a row
    (a chunk: whose loop it computes); checker: the run engine of the cross-check runs;
    csv_label: the path label that means "the scenario's CSV" (a row on it gives the
    engine the unpacked PATH_CSV); plugin: the worker plugin holding the files, if any.
    """

    loops: Mapping[str, ClosedLoop]
    engine: str
    record_every: int
    csv_label: str | None = None
    checker: str | None = None
    plugin: str | None = None
    faults: Faults = Faults()


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: the scenario, the draws, the grid of rows and each path's loop."""

    scenario: Scenario
    samples: int
    spreads: tuple[float, ...]
    seed: int
    paths: tuple[str, ...]
    masses: tuple[float, ...]
    engine: str
    base: dict = field(repr=False)  # the scenario, TOML-shaped, without [shoulder]/[elbow]
    loops: Mapping[str, ClosedLoop] = field(default_factory=dict, repr=False)
    csv_bytes: bytes | None = field(default=None, repr=False)
    csv_label: str | None = None
    faults: Faults = Faults()

    @property
    def spread(self) -> float | None:
        """The sweep's one spread (None for a grid of spreads)."""
        return self.spreads[0] if len(self.spreads) == 1 else None

    @property
    def error_bound(self) -> tuple[float, float]:
        """The controller's bound on the late error [rad] (the same on every path)."""
        return tuple(next(iter(self.loops.values())).controller.error_bound)

    def rows(self) -> Iterator[RowSpec]:
        """Every row, spread by spread, then sample by sample (then path, then mass)."""
        for s in self.spreads:
            for i in range(self.samples):
                c = draw_plant(self.seed, i, s)
                coeffs = tuple(c[k] for k in COEFFICIENT_COLUMNS)
                for p in self.paths:
                    for m in self.masses:
                        yield RowSpec(i, p, m, coeffs, s)

    @property
    def n_rows(self) -> int:
        return self.samples * len(self.paths) * len(self.masses) * len(self.spreads)

    def keys(self) -> set[tuple[int, str, float, float]]:
        return {(i, p, m, s) for s in self.spreads for i in range(self.samples) for p in self.paths for m in self.masses}

    def task(self, plugin: str | None = None) -> Task:
        """The Task of this plan's units (``plugin``: where a worker finds the files)."""
        e = sweep_engine(self.engine)
        return Task(self.loops, e.computes, self.scenario.record_every, self.csv_label, e.checked_by, plugin, self.faults)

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
            "spreads": list(self.spreads),
            "engine": self.engine,
            "nominal": "ideal",
            "scenario": sc,
        }


def _parse_list(text: str | Sequence | None, flag: str) -> list[str] | None:
    if text is None:
        return None
    items = text.split(",") if isinstance(text, str) else list(text)
    out = [str(x).strip() for x in items]
    if not out or any(not x for x in out):
        raise SweepError(f"{flag}: expected a comma-separated list, got {text!r}")
    return out


def _parse_spreads(text: str | Sequence[float]) -> list[float]:
    values = []
    for item in _parse_list(text, "--spreads"):
        try:
            v = float(item)
        except ValueError:
            raise SweepError(f"--spreads: {item!r} is not a number") from None
        if not (math.isfinite(v) and 0.0 < v < 1.0):
            raise SweepError(f"--spreads: each spread must lie in (0, 1) (a fraction of each nominal coefficient), got {item}")
        values.append(v)
    return values


def _parse_masses(masses, loop: ClosedLoop) -> list[float]:
    """The link masses of the grid (default: the scenario's, ``loop``'s plant's)."""
    mass_list = _parse_list(masses, "--masses")
    if mass_list is None:
        arm = loop.plant.arm
        if arm.m1 != arm.m2:
            raise SweepError(f"the scenario's link masses differ (m1 = {arm.m1}, m2 = {arm.m2}): give --masses")
        return [float(arm.m1)]
    mass_values = []
    for m in mass_list:
        try:
            v = float(m)
        except ValueError:
            raise SweepError(f"--masses: {m!r} is not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise SweepError(f"--masses: link masses must be positive [kg], got {m}")
        mass_values.append(v)
    return mass_values


def _path_loops(scenario: Scenario, labels: Sequence[str], csv_label: str | None) -> dict[str, ClosedLoop]:
    """Each path label's closed loop, built once: the scenario's own (its path, a CSV or a
    kind; the loop it built when validated), or a scenario with its path's kind replaced."""
    own = csv_label or scenario.path.kind or "spline"
    loops = {}
    for label in labels:
        try:
            if label == own:
                loops[label] = scenario.closed_loop()
                continue
            data = scenario.model_dump(exclude_none=True)
            data["path"] = {**{k: v for k, v in data.get("path", {}).items() if k != "csv"}, "kind": label}
            loops[label] = scenario_from_dict(data, f"sweep ({label})", scenario.base_dir).closed_loop()
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None
    return loops


def plan_sweep(
    scenario: Scenario,
    samples: int,
    spread: float = DEFAULT_SPREAD,
    seed: int = 0,
    paths: str | Sequence[str] | None = None,
    masses: str | Sequence[float] | None = None,
    engine: str | None = None,
    spreads: str | Sequence[float] | None = None,
) -> SweepPlan:
    """Validate the sweep's parameters; raises SweepError naming the bad one.

    spreads: a list of spreads (a grid: every sample at every spread), instead of ``spread``.
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepError(f"--samples must be a whole number >= 1, got {samples!r}")
    spread_values = _parse_spreads(spreads) if spreads is not None else [spread]
    if spreads is None and not (isinstance(spread, (int, float)) and 0.0 < spread < 1.0):
        raise SweepError(f"--spread must lie in (0, 1) (a fraction of each nominal coefficient), got {spread!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise SweepError(f"--seed must be a whole number in [0, 2**63 - 1], got {seed!r}")
    engine = engine or scenario.engine
    if engine not in SWEEP_ENGINES:
        raise SweepError(f"a sweep runs on the engine {', '.join(SWEEP_ENGINES[:-1])} or {SWEEP_ENGINES[-1]}, got {engine!r}")

    base = scenario.model_dump(exclude_none=True, exclude={"base_dir", "shoulder", "elbow"})
    csv_bytes = csv_label = None
    if scenario.path.csv:
        csv_file = Path(scenario.base_dir) / scenario.path.csv
        try:
            csv_bytes = csv_file.read_bytes()
        except OSError as exc:
            raise SweepError(f"cannot read the path CSV {csv_file}: {exc.strerror}") from None
        csv_label = "csv:" + csv_file.name

    path_list = _parse_list(paths, "--paths")
    if path_list is None:
        path_list = [csv_label or scenario.path.kind or "spline"]
    else:
        bad = [p for p in path_list if p not in PATH_KINDS]
        if bad:
            raise SweepError(f"unknown path {bad[0]!r} in --paths: expected {', '.join(PATH_KINDS)}")
    path_list = list(dict.fromkeys(path_list))
    _refuse_too_many_rows(samples, len(spread_values), len(path_list), masses)
    loops = _path_loops(scenario, path_list, csv_label)
    mass_values = _parse_masses(masses, loops[path_list[0]])
    plan = SweepPlan(
        scenario=scenario,
        samples=samples,
        spreads=tuple(dict.fromkeys(float(v) for v in spread_values)),
        seed=seed,
        paths=tuple(path_list),
        masses=tuple(dict.fromkeys(mass_values)),
        engine=engine,
        base=base,
        loops=loops,
        csv_bytes=csv_bytes,
        csv_label=csv_label,
    )
    # validate every (path, mass) once now, with the ideal plant, not mid-sweep
    nominal = tuple(IDEAL.numbers()[k.split("_", 1)[1]] for k in COEFFICIENT_COLUMNS)
    for p in plan.paths:
        for m in plan.masses:
            try:
                row_loop(loops[p], RowSpec(0, p, m, nominal))
            except (ValueError, ModelError) as exc:
                raise SweepError(f"sweep ({p}, {m:g} kg): {exc}") from None
        _refuse_certain_failure(p, loops[p])  # the path and the window are the same for every mass
    return plan


def _refuse_too_many_rows(samples: int, n_spreads: int, n_paths: int, masses) -> None:
    """SweepError for a grid of more than MAX_ROWS rows, before anything is built or written."""
    n_masses = len(_parse_list(masses, "--masses") or [None])
    rows = samples * n_spreads * n_paths * n_masses
    if rows > MAX_ROWS:
        raise SweepError(f"--samples {samples}: {rows} rows ({samples} samples × {n_spreads} spread(s) × {n_paths} "
                         f"path(s) × {n_masses} mass(es)) exceed the limit of {MAX_ROWS} rows per sweep")


def _refuse_certain_failure(path_label: str, loop) -> None:
    """SweepError when every sample must fail: no row after the transient, or a path that
    leaves the arm's reach (the reference is the same for every plant)."""
    from pmarm_models.paths import joint_reference

    e = loop.experiment
    if e.stop_time <= e.transient + 1e-12:
        raise SweepError(f"stop_time {e.stop_time:g} s ends within the transient ({e.transient:g} s): "
                         "no sample would have a late error")
    for k in range(e.n_steps + 1):
        try:
            joint_reference(loop.path, e.time(k), loop.plant.arm)
        except ModelError as exc:
            raise SweepError(f"path {path_label}: {exc}; every sample would fail") from None
