"""A persistent, resumable store of rollout results (SQLite in WAL mode).

One row per rollout, keyed by :func:`result_key`: a SHA-256 over the task, the tool's content
hash, the mass [kg], the seed and a code version. The same key never holds two results, so a
rerun of a sweep skips every key already present.

Durability and concurrency:

- Only the process that runs the sweep writes; worker processes return results to it.
- Each :meth:`ResultStore.put` is its own committed transaction with ``synchronous=FULL``, so a
  process killed at any moment (SIGKILL included) loses no result it had stored.
- WAL mode lets any number of readers (other processes, a notebook) read while a sweep writes.
  Several writer processes on one store are safe too: SQLite serialises their transactions and
  ``INSERT OR IGNORE`` keeps the first result of a key.
- SQLite's locking needs a local file system; do not put a store on NFS.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import math
import sqlite3
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolanalogy_reasoner.errors import StoreError, SweepError
from toolanalogy_reasoner.jsonable import jsonable

__all__ = [
    "ROLLOUT_SCHEMA_VERSION",
    "STORE_SCHEMA_VERSION",
    "ResultRow",
    "ResultStore",
    "canonical_mass",
    "result_key",
]

ROLLOUT_SCHEMA_VERSION = 1  # bump when the meaning or the fields of a stored rollout change
STORE_SCHEMA_VERSION = 1  # bump when the SQLite tables change
_IN_CHUNK = 500  # keys per ``IN (...)`` query, well under SQLite's variable limit

_SCHEMA = """
CREATE TABLE IF NOT EXISTS results (
    key          TEXT PRIMARY KEY,
    task         TEXT    NOT NULL,
    tool_name    TEXT    NOT NULL,
    tool_hash    TEXT    NOT NULL,
    mass         REAL    NOT NULL,
    seed         INTEGER NOT NULL,
    code_version TEXT    NOT NULL,
    success      INTEGER NOT NULL,
    unstable     INTEGER NOT NULL,
    sim_time     REAL,
    wall_time    REAL    NOT NULL,
    metrics      TEXT    NOT NULL,
    created_at   TEXT    NOT NULL
);
CREATE INDEX IF NOT EXISTS results_by_tool ON results (task, tool_hash, mass);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
"""
_COLUMNS = (
    "key",
    "task",
    "tool_name",
    "tool_hash",
    "mass",
    "seed",
    "code_version",
    "success",
    "unstable",
    "sim_time",
    "wall_time",
    "metrics",
    "created_at",
)


def canonical_mass(mass: float) -> str:
    """Return the canonical text of a mass used inside result keys.

    Args:
        mass: Tool mass [kg]; finite and > 0.

    Returns:
        ``repr(float(mass))``: the shortest text that round-trips, so ``1``, ``1.0`` and
        ``np.float32(1.0)`` give the same key.

    Raises:
        SweepError: If the mass is not a finite positive number.
    """
    if isinstance(mass, bool) or not isinstance(mass, (int, float, np.integer, np.floating)):
        raise SweepError(f"mass must be a number [kg] or None, got {mass!r}")
    value = float(mass)
    if not math.isfinite(value) or value <= 0.0:
        raise SweepError(f"mass must be finite and > 0 [kg], got {value!r}")
    return repr(value)


def result_key(task: str, tool_hash: str, mass: float, seed: int, code_version: str) -> str:
    """Return the store key of one rollout.

    Args:
        task: Task or env id, e.g. ``"ToolPull-v0"``.
        tool_hash: The tool's ``content_hash``.
        mass: Tool mass [kg] actually simulated (never None here: resolve it first).
        seed: Rollout seed.
        code_version: Version of the code that produces results (see
            :func:`toolanalogy_reasoner.sweeps.default_code_version`).

    Returns:
        A 64-character hex SHA-256 digest.
    """
    payload = json.dumps(
        {
            "task": task,
            "tool": tool_hash,
            "mass": canonical_mass(mass),
            "seed": int(seed),
            "code": code_version,
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def _dump_metrics(metrics: Mapping[str, Any]) -> str:
    try:
        return json.dumps(jsonable(metrics, strict=True), sort_keys=True, separators=(",", ":"))
    except TypeError as exc:
        raise StoreError(
            f"rollout metrics cannot be stored: {exc}; make the rollout return metrics of "
            "numbers, strings, bools, lists or dicts of those"
        ) from exc


@dataclass(frozen=True)
class ResultRow:
    """One stored rollout.

    Attributes:
        key: The :func:`result_key` of the rollout.
        task: Task or env id.
        tool_name: The tool's name (for people; the hash identifies it).
        tool_hash: The tool's ``content_hash``.
        mass: Mass simulated [kg].
        seed: Rollout seed.
        code_version: Code version the result was produced with.
        success: Whether the task succeeded.
        unstable: Whether the simulation went unstable (never a success then).
        sim_time: Simulated time [s], or None if the rollout did not report it.
        wall_time: Wall-clock time of the rollout in its worker [s].
        metrics: The rollout's metrics (JSON types).
        created_at: UTC time the result was stored, ISO 8601.
    """

    key: str
    task: str
    tool_name: str
    tool_hash: str
    mass: float
    seed: int
    code_version: str
    success: bool
    unstable: bool
    sim_time: float | None
    wall_time: float
    metrics: dict[str, Any] = field(default_factory=dict)
    created_at: str = ""

    def sort_key(self) -> tuple:
        """Deterministic order of rows: task, tool name, tool hash, mass, seed."""
        return (self.task, self.tool_name, self.tool_hash, self.mass, self.seed, self.key)

    def outcome(self) -> tuple:
        """The fields a rerun must reproduce exactly (everything but timings and timestamps)."""
        metrics = json.dumps(self.metrics, sort_keys=True)
        return (
            self.key,
            self.task,
            self.tool_hash,
            self.mass,
            self.seed,
            self.success,
            self.unstable,
            self.sim_time,
            metrics,
        )


def _row_from_sql(values: tuple) -> ResultRow:
    rec = dict(zip(_COLUMNS, values, strict=True))
    rec["success"] = bool(rec["success"])
    rec["unstable"] = bool(rec["unstable"])
    rec["metrics"] = json.loads(rec["metrics"])
    return ResultRow(**rec)


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


class ResultStore:
    """SQLite result store, one row per rollout key.

    Use one instance per thread. Open the same file from as many processes as you like.

    Args:
        path: Database file; parent folders are created. Created with the schema if missing.
        readonly: Open for reading only (a dashboard next to a running sweep). The file must
            exist.
        timeout: How long to wait for another process's write lock [s].

    Raises:
        StoreError: If the file cannot be opened, is not a result store, or has another
            schema version.

    Example::

        with ResultStore("results/pull.sqlite", readonly=True) as store:
            rows = store.rows(task="ToolPull-v0")
    """

    def __init__(self, path: str | Path, *, readonly: bool = False, timeout: float = 60.0):
        self.path = Path(path)
        self.readonly = readonly
        if readonly and not self.path.is_file():
            raise StoreError(f"result store {self.path} does not exist; run a sweep first")
        try:
            if readonly:
                uri = f"{self.path.resolve().as_uri()}?mode=ro"
                self._conn = sqlite3.connect(uri, uri=True, timeout=timeout, isolation_level=None)
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._conn = sqlite3.connect(self.path, timeout=timeout, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open result store {self.path}: {exc}") from exc
        try:
            if not readonly:
                self._create()
            self._check_schema()
        except BaseException as exc:
            self._conn.close()
            if isinstance(exc, sqlite3.DatabaseError):
                raise StoreError(
                    f"cannot open result store {self.path}: {exc}; is it a ToolAnalogy result "
                    "store?"
                ) from exc
            raise

    # -- housekeeping -------------------------------------------------------------------------
    def _create(self) -> None:
        """Switch to WAL mode and create the tables if they are missing."""
        mode = self._conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
        if mode.lower() != "wal":
            raise StoreError(
                f"cannot switch {self.path} to WAL mode (got {mode!r}); put the store on a "
                "local file system"
            )
        self._conn.execute("PRAGMA synchronous=FULL")  # a commit survives even a power cut
        with self._transaction():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._conn.execute(statement)
            self._conn.execute(
                "INSERT OR IGNORE INTO meta (name, value) VALUES ('schema_version', ?)",
                (str(STORE_SCHEMA_VERSION),),
            )

    def _check_schema(self) -> None:
        row = self._conn.execute("SELECT value FROM meta WHERE name='schema_version'").fetchone()
        if row is None or row[0] != str(STORE_SCHEMA_VERSION):
            found = None if row is None else row[0]
            raise StoreError(
                f"result store {self.path} has schema version {found}, this code reads version "
                f"{STORE_SCHEMA_VERSION}; use a new store file"
            )

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[None]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on an exception)."""
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    def close(self) -> None:
        """Close the connection. Every stored row is already committed."""
        self._conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ResultStore({str(self.path)!r}, readonly={self.readonly})"

    # -- writing ------------------------------------------------------------------------------
    def put(self, row: ResultRow) -> bool:
        """Store one result and commit it.

        Args:
            row: The result. ``created_at`` is filled in when empty.

        Returns:
            True if stored, False if its key was already present (the old row is kept).

        Raises:
            StoreError: If the store is read-only, or the metrics are not JSON-serialisable.
        """
        return self.put_many([row]) == 1

    def put_many(self, rows: Iterable[ResultRow]) -> int:
        """Store several results in one committed transaction.

        Returns:
            How many rows were new.
        """
        if self.readonly:
            raise StoreError(f"{self!r} is read-only; open it with readonly=False to write")
        records = []
        for r in rows:
            records.append(
                (
                    r.key,
                    r.task,
                    r.tool_name,
                    r.tool_hash,
                    float(r.mass),
                    int(r.seed),
                    r.code_version,
                    int(bool(r.success)),
                    int(bool(r.unstable)),
                    None if r.sim_time is None else float(r.sim_time),
                    float(r.wall_time),
                    _dump_metrics(r.metrics),
                    r.created_at or _utc_now(),
                )
            )
        placeholders = ", ".join("?" * len(_COLUMNS))
        sql = f"INSERT OR IGNORE INTO results ({', '.join(_COLUMNS)}) VALUES ({placeholders})"
        before = self._conn.total_changes
        with self._transaction():
            self._conn.executemany(sql, records)
        return self._conn.total_changes - before

    # -- reading ------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]

    def __contains__(self, key: object) -> bool:
        return (
            self._conn.execute("SELECT 1 FROM results WHERE key=?", (key,)).fetchone() is not None
        )

    def get(self, key: str) -> ResultRow | None:
        """Return the row stored under ``key``, or None."""
        cur = self._conn.execute(f"SELECT {', '.join(_COLUMNS)} FROM results WHERE key=?", (key,))
        values = cur.fetchone()
        return None if values is None else _row_from_sql(values)

    def _select(
        self, columns: str, keys: Iterable[str] | None, filters: Mapping[str, Any]
    ) -> Iterator[tuple]:
        """SELECT ``columns`` of the rows whose ``filters`` columns equal their values (None
        matches anything), restricted to ``keys`` unless it is None."""
        conditions = [f"{name} = ?" for name, value in filters.items() if value is not None]
        params = [value for value in filters.values() if value is not None]

        def query(extra: list[str], extra_params: list[Any]) -> Iterable[tuple]:
            where = " AND ".join(conditions + extra)
            sql = f"SELECT {columns} FROM results" + (f" WHERE {where}" if where else "")
            return self._conn.execute(sql, params + extra_params)

        if keys is None:
            yield from query([], [])
            return
        keys = list(dict.fromkeys(keys))
        for start in range(0, len(keys), _IN_CHUNK):
            chunk = keys[start : start + _IN_CHUNK]
            yield from query([f"key IN ({', '.join('?' * len(chunk))})"], chunk)

    def done_keys(self, keys: Iterable[str]) -> set[str]:
        """Return the subset of ``keys`` that already have a stored result."""
        return {values[0] for values in self._select("key", keys, {})}

    def rows(
        self,
        keys: Iterable[str] | None = None,
        *,
        task: str | None = None,
        code_version: str | None = None,
    ) -> list[ResultRow]:
        """Return stored rows, sorted by task, tool name, tool hash, mass and seed.

        Args:
            keys: Only these keys (missing keys are skipped). None: every row.
            task: Only rows of this task.
            code_version: Only rows produced by this code version.
        """
        filters = {"task": task, "code_version": code_version}
        values = self._select(", ".join(_COLUMNS), keys, filters)
        return sorted((_row_from_sql(v) for v in values), key=ResultRow.sort_key)

    def integrity_check(self) -> str:
        """Run SQLite's ``PRAGMA integrity_check``; returns ``"ok"`` for a healthy file."""
        return self._conn.execute("PRAGMA integrity_check").fetchone()[0]
