"""The sweep store: one SQLite file (stdlib sqlite3, WAL mode) that a sweep fills row by row.

Tables
------
``meta(key, value)``
    The sweep's identity (format, seed, spread, engine, the scenario as canonical JSON)
    as JSON values. A store is only ever resumed by a sweep with the same identity.
``creator(token, pid, created_at)``
    The sweep that created the file (a random token), written in the transaction that
    creates the tables: only that sweep may remove the store again, and only while it
    holds the store's lock (:mod:`harness.sweep.lock`) and the store has no row.
``samples``
    One row per (``sample_id``, ``path``, ``mass``, ``spread``), the primary key: the
    seed, the sixteen drawn coefficients (``shoulder_F0`` … ``elbow_B1d``), the metrics of
    summary.json, ``status`` (``ok``: metrics stored; ``failed``: the simulation failed,
    ``error`` says why, final; ``lost``: the infrastructure failed, e.g. a worker died
    more often than allowed, retried by the next run), ``error``, ``engine``,
    ``worker``, ``elapsed_s`` (the sample's wall time on its worker [s]) and
    ``finished_at`` (UTC ISO 8601, when the row was committed), and ``check_delta_rad``
    (batch engine, the rows cross-checked by the harness engine over the FMUs: the
    largest |Δ| of the two late errors; NULL for rows not checked).

Every row is committed as soon as it is put (:meth:`SweepStore.put`), or a batch
chunk's rows together in one transaction (:meth:`SweepStore.put_many`), so an
interrupted sweep keeps every finished sample or chunk; a single writer (the sweep's
client process, holding the lock) owns the connection. Format 2 (``pmarm-sweep/2``) added the spread
to the key and ``check_delta_rad``.
"""
from __future__ import annotations

import json
import os
import sqlite3
import uuid
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence

from pmarm_models.muscle import IDEAL
from pmarm_models.actuation import JOINTS

from ..errors import RunStopped, StoreMismatch, SweepError
from .lock import StoreLock

__all__ = [
    "STORE_NAME",
    "FORMAT",
    "JOINTS",
    "COEFFICIENTS",
    "COEFFICIENT_COLUMNS",
    "METRIC_COLUMNS",
    "FLAG_COLUMNS",
    "STATUSES",
    "KEY_COLUMNS",
    "StoreMismatch",
    "StoreWriteError",
    "SweepStore",
    "owned_store",
    "remove_store",
    "metric_columns",
    "outcome_rows",
]

STORE_NAME = "sweep.sqlite"
FORMAT = "pmarm-sweep/2"
COEFFICIENTS = tuple(IDEAL.numbers())  # F0 F1 K0 K1 B0i B1i B0d B1d (MuscleCoefficients)
COEFFICIENT_COLUMNS = tuple(f"{j}_{c}" for j in JOINTS for c in COEFFICIENTS)
# metrics of summary.json, one column each (lists split per joint)
METRIC_COLUMNS = (
    "late_error_shoulder_rad",
    "late_error_elbow_rad",
    "max_error_shoulder_rad",
    "max_error_elbow_rad",
    "pressure_min_kPa",
    "pressure_max_kPa",
)
FLAG_COLUMNS = ("within_bound", "elbow_error_exceeds_shoulder", "pressures_in_band")
STATUSES = ("ok", "failed", "lost")
FINAL_STATUSES = ("ok", "failed")

_COLUMNS = (
    ("sample_id", "INTEGER NOT NULL"),
    ("path", "TEXT NOT NULL"),
    ("mass", "REAL NOT NULL"),
    ("spread", "REAL NOT NULL"),
    ("seed", "INTEGER NOT NULL"),
    *((c, "REAL NOT NULL") for c in COEFFICIENT_COLUMNS),
    ("status", "TEXT NOT NULL CHECK (status IN ('ok', 'failed', 'lost'))"),
    *((c, "REAL") for c in METRIC_COLUMNS),
    *((c, "INTEGER") for c in FLAG_COLUMNS),
    ("error", "TEXT"),
    ("engine", "TEXT NOT NULL"),
    ("worker", "TEXT"),
    ("elapsed_s", "REAL"),
    ("finished_at", "TEXT NOT NULL"),
    ("check_delta_rad", "REAL"),
)
KEY_COLUMNS = ("sample_id", "path", "mass", "spread")
COLUMN_NAMES = tuple(n for n, _ in _COLUMNS)


class _Probed(Exception):
    """Rolls back a probing write."""


class StoreWriteError(RunStopped):
    """Rows could not be committed during a sweep (a full disk); the earlier rows are kept."""


def remove_store(path: Path) -> None:
    """Remove a store file and its WAL companions (a store this run created and never used)."""
    for suffix in ("", "-wal", "-shm"):
        Path(f"{path}{suffix}").unlink(missing_ok=True)


def _first_difference(stored, given, where: str = "") -> str | None:
    """Where two JSON-like values first differ ("experiment.stop_time: 5.0 vs 3.0")."""
    if isinstance(stored, dict) and isinstance(given, dict):
        for k in sorted(set(stored) | set(given)):
            sub = f"{where}.{k}" if where else str(k)
            if k not in stored:
                return f"{sub}: absent in the store, {given[k]!r} now"
            if k not in given:
                return f"{sub}: {stored[k]!r} in the store, absent now"
            d = _first_difference(stored[k], given[k], sub)
            if d:
                return d
        return None
    if stored != given:
        return f"{where}: {stored!r} in the store, {given!r} now"
    return None


class SweepStore:
    """DIR/sweep.sqlite (a context manager). ``creator``: the token of the sweep that
    creates the file now (recorded with the tables; see :func:`owned_store`)."""

    def __init__(self, path: Path, creator: str | None = None):
        self.path = Path(path)
        if self.path.exists() and not self.path.is_file():
            raise SweepError(f"{self.path}: not a file (a sweep store was expected)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(str(self.path), timeout=30.0)
        try:
            self._db.row_factory = sqlite3.Row
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")  # WAL: durable at each checkpoint, never corrupt
            cols = ", ".join(f"{n} {t}" for n, t in _COLUMNS)
            with self._db:
                self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                self._db.execute(f"CREATE TABLE IF NOT EXISTS samples ({cols}, PRIMARY KEY (sample_id, path, mass, spread))")
                self._db.execute("CREATE TABLE IF NOT EXISTS creator (token TEXT NOT NULL, pid INTEGER, created_at TEXT)")
                if creator is not None:
                    now = datetime.now(timezone.utc).isoformat(timespec="seconds")
                    self._db.execute("INSERT INTO creator VALUES (?, ?, ?)", (creator, os.getpid(), now))
            self.meta()
        except (sqlite3.DatabaseError, ValueError) as exc:  # not a database, or not ours
            self._db.close()
            raise SweepError(f"{self.path}: not a readable pmarm sweep store ({type(exc).__name__}); "
                             "give another --out or remove the file") from None

    # -- lifecycle -----------------------------------------------------------------
    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "SweepStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- identity ------------------------------------------------------------------
    def creator(self) -> str | None:
        """The token of the sweep that created this file (None: made before tokens)."""
        row = self._db.execute("SELECT token FROM creator LIMIT 1").fetchone()
        return None if row is None else row[0]

    def meta(self) -> dict:
        return {r["key"]: json.loads(r["value"]) for r in self._db.execute("SELECT key, value FROM meta")}

    def claim(self, identity: Mapping) -> None:
        """Record ``identity`` in a new store, or check that it is the stored one.

        Raises StoreMismatch naming the first differing key (seed, spread, engine, the
        scenario key).
        """
        stored = self.meta()
        if not stored:
            with self._db:
                self._db.executemany(
                    "INSERT INTO meta (key, value) VALUES (?, ?)",
                    [(k, json.dumps(v, sort_keys=True)) for k, v in identity.items()],
                )
            return
        given = json.loads(json.dumps(dict(identity), sort_keys=True))
        for key in sorted(set(stored) | set(given), key=lambda k: (k != "format", k)):  # the format first
            if stored.get(key) != given.get(key):
                if isinstance(stored.get(key), dict) and isinstance(given.get(key), dict):
                    what = f"its {key} differs at {_first_difference(stored[key], given[key])}"
                else:
                    what = f"{key} {stored.get(key)!r}, not {given.get(key)!r}"
                raise StoreMismatch(
                    f"{self.path} was made by another sweep ({what}): use the same parameters to resume, or another --out"
                )

    def check_writable(self) -> None:
        """SweepError when rows cannot be stored (a read-only file or folder), found by a
        write that is rolled back."""
        try:
            with self._db:
                self._db.execute("DELETE FROM meta WHERE 0")
                raise _Probed
        except _Probed:
            return
        except sqlite3.OperationalError as exc:
            raise SweepError(f"{self.path}: rows cannot be stored ({exc}); give another --out") from None

    # -- rows ----------------------------------------------------------------------
    def put(self, row: Mapping) -> None:
        """Insert or replace one row and commit it (``finished_at`` is set now)."""
        self.put_many([row])

    def put_many(self, rows: Iterable[Mapping]) -> None:
        """Insert or replace ``rows`` in one transaction (``executemany``): all of them
        are committed, or none; a column a row lacks is NULL. ``finished_at`` is set now."""
        rows = [dict(r) for r in rows]
        if not rows:
            return
        now = datetime.now(timezone.utc).isoformat(timespec="microseconds")
        present = set().union(*rows) | {"finished_at"}
        names = [n for n in COLUMN_NAMES if n in present]
        for values in rows:
            values["finished_at"] = now
            unknown = set(values) - set(COLUMN_NAMES)
            if unknown:
                raise KeyError(f"unknown sample column(s): {', '.join(sorted(unknown))}")
        sql = f"INSERT OR REPLACE INTO samples ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})"
        try:
            with self._db:
                self._db.executemany(sql, [[values.get(n) for n in names] for values in rows])
        except sqlite3.OperationalError as exc:  # a full disk, a store made read-only meanwhile
            raise StoreWriteError(f"{self.path}: cannot store rows ({exc}); the committed rows are kept") from None

    def finished_keys(self, statuses: tuple[str, ...] = FINAL_STATUSES) -> set[tuple[int, str, float, float]]:
        """(sample_id, path, mass, spread) of the rows whose status is one of ``statuses``
        (default: ok and failed, the rows that need no computing again)."""
        q = f"SELECT sample_id, path, mass, spread FROM samples WHERE status IN ({', '.join('?' * len(statuses))})"
        return {(r[0], r[1], r[2], r[3]) for r in self._db.execute(q, statuses)}

    def count(self) -> int:
        """The number of stored rows."""
        return int(self._db.execute("SELECT count(*) FROM samples").fetchone()[0])

    def rows(self, keys: Iterable[tuple[int, str, float, float]] | None = None) -> list[dict]:
        """Rows as dicts, ordered by (spread, sample_id, path, mass); only ``keys`` if given."""
        rows = [dict(r) for r in self._db.execute("SELECT * FROM samples ORDER BY spread, sample_id, path, mass")]
        if keys is None:
            return rows
        wanted = set(keys)
        return [r for r in rows if (r["sample_id"], r["path"], r["mass"], r["spread"]) in wanted]

    def cell_outcomes(self, path: str, mass: float, spread: float) -> list[tuple[str, float | None, float | None]]:
        """(status, late error shoulder, elbow) of the final rows of one cell of the map."""
        q = ("SELECT status, late_error_shoulder_rad, late_error_elbow_rad FROM samples "
             "WHERE path = ? AND mass = ? AND spread = ? AND status IN ('ok', 'failed')")
        return [tuple(r) for r in self._db.execute(q, (path, mass, spread))]

    def commit_span_s(self) -> float | None:
        """Seconds from the first to the last committed row (None: no row)."""
        lo, hi = self._db.execute("SELECT min(finished_at), max(finished_at) FROM samples").fetchone()
        if lo is None:
            return None
        return (datetime.fromisoformat(hi) - datetime.fromisoformat(lo)).total_seconds()


@contextmanager
def owned_store(path: Path) -> Iterator[SweepStore]:
    """The store at ``path`` opened by its one writer: its lock held throughout (SweepError
    at once when another sweep holds it). A store this call created (its creator token
    is this call's) and left without a row is removed on the way out, on every path."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise SweepError(f"{path}: not a file (a sweep store was expected)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"{path.parent}: cannot create the folder ({exc.strerror})") from None
    with StoreLock(path):
        token = None if path.exists() else uuid.uuid4().hex
        store = SweepStore(path, creator=token)
        try:
            yield store
        finally:
            unused = token is not None and store.creator() == token and store.count() == 0
            store.close()
            if unused:
                remove_store(path)


def metric_columns(late: Sequence[float], peak: Sequence[float], p_min: float, p_max: float,
                   flags: Mapping[str, object]) -> dict:
    """A row's metric and flag columns: late and peak errors (shoulder, elbow) [rad], the
    pressure range [kPa], the flags of :data:`FLAG_COLUMNS` as 0/1."""
    values = (late[0], late[1], peak[0], peak[1], p_min, p_max)
    return {**{c: float(v) for c, v in zip(METRIC_COLUMNS, values)}, **{k: int(bool(flags[k])) for k in FLAG_COLUMNS}}


def outcome_rows(chunk) -> list[dict]:
    """The outcome columns of each row of a batch chunk (:class:`harness.batch.ChunkOutcome`):
    status, error, elapsed_s, and for an ok row its metrics and flags."""
    rows = []
    for i in range(len(chunk.ok)):
        ok = bool(chunk.ok[i])
        row = {"status": "ok" if ok else "failed", "error": chunk.error[i]}
        if ok:
            row.update(metric_columns(chunk.late_error[i], chunk.max_error[i], chunk.pressure_min[i],
                                      chunk.pressure_max[i], {k: chunk.flags[k][i] for k in FLAG_COLUMNS}))
        row["elapsed_s"] = float(chunk.elapsed_s[i])
        rows.append(row)
    return rows
