"""Finished assessments of Ours, kept so that a killed or repeated benchmark does not redo them.

An assessment (observe, weigh, fit and decide one candidate on one seed) costs seconds, and a
benchmark makes about 2000 of them: most of a run once its rollouts are in the sweep store.
:class:`AssessmentStore` keeps each finished one in a table of the sweep store's SQLite file,
keyed by :func:`assessment_key`: the task, the candidate's content hash, the seed, the
optimiser, the sensing, a digest of what the Selector reads from the model file
(:func:`model_digest`) and a digest of the code of both packages (:func:`package_code_version`).
Any change to any of them makes a new key, so a stored assessment is only replayed where the
same code would compute it again from the same inputs. Assessments that failed, and all of them
while a VLM endpoint is configured (an outside model's answers), are never stored.

Each :meth:`AssessmentStore.put` is its own committed transaction, as in the rollout store
(:class:`~toolanalogy_reasoner.sweeps.ResultStore`): a run killed at any moment keeps every
assessment it had finished.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import pathlib
import sqlite3
from collections.abc import Iterable, Mapping
from typing import Any

import toolanalogy_envs
import toolanalogy_reasoner
from toolanalogy_reasoner.discovery.model_file import read_model
from toolanalogy_reasoner.errors import StoreError
from toolanalogy_reasoner.jsonable import jsonable
from toolanalogy_reasoner.sweeps.code_version import _code_fingerprint

__all__ = ["ASSESSMENT_SCHEMA_VERSION", "AssessmentStore", "assessment_key", "model_digest",
           "package_code_version"]

ASSESSMENT_SCHEMA_VERSION = 1  # bump when the stored fields or their meaning change
_IN_CHUNK = 500

_SCHEMA = """
CREATE TABLE IF NOT EXISTS assessments (
    key          TEXT PRIMARY KEY,
    task         TEXT    NOT NULL,
    object_hash  TEXT    NOT NULL,
    seed         INTEGER NOT NULL,
    fields       TEXT    NOT NULL,
    created_at   TEXT    NOT NULL
);
"""


@functools.cache
def package_code_version() -> str:
    """A digest (16 hex digits) of the code of every module of ``toolanalogy_envs`` and
    ``toolanalogy_reasoner``, read as syntax trees without docstrings (as the rollout store's
    :func:`~toolanalogy_reasoner.sweeps.task_code_version`): any change to what the code does
    retires every stored assessment."""
    digest = hashlib.sha256(f"schema={ASSESSMENT_SCHEMA_VERSION}".encode())
    for package in (toolanalogy_envs, toolanalogy_reasoner):
        root = pathlib.Path(package.__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{package.__name__}/{path.relative_to(root).as_posix()}".encode())
            digest.update(_code_fingerprint(path).encode())
    return digest.hexdigest()[:16]


def model_digest(path: str | pathlib.Path) -> str:
    """A digest (16 hex digits) of what a Selector reads from a model file: the task, the
    source tool, every feature record, the success model and the default decision rule.

    The file's timings and rollout counts are left out, so a model retrained from a warm store
    (same rollouts, same fit) has the same digest as the one trained cold.
    """
    model = read_model(path)
    payload = {"task": model.task, "source_tool": model.source_tool,
               "features": [f.to_json() for f in model.features],
               "success_model": model.meta.get("success_model"),
               "decision": model.meta.get("decision")}
    text = json.dumps(jsonable(payload), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def assessment_key(task: str, object_hash: str, label: str, seed: int, *, method: str,
                   ideal_sensing: bool, model: str, code: str) -> str:
    """The store key (64 hex digits) of one assessment.

    Args:
        task: Task name.
        object_hash: The candidate Tool's ``content_hash`` (its geometry, mass and parts).
        label: The candidate's name, as its scene handle shows it (the report carries it).
        seed: The assessment's scene seed.
        method: The Chamfer optimiser.
        ideal_sensing: Whether the simulator's exact signals stood in for the sensors.
        model: :func:`model_digest` of the model file.
        code: :func:`package_code_version`.
    """
    payload = json.dumps({"task": task, "object": object_hash, "label": label, "seed": int(seed),
                          "method": method, "ideal": bool(ideal_sensing), "model": model,
                          "code": code}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode()).hexdigest()


class AssessmentStore:
    """The ``assessments`` table of a sweep store's SQLite file (WAL mode).

    Args:
        path: The sweep store's file (created if missing).

    Raises:
        StoreError: The file cannot be opened as an SQLite database.
    """

    def __init__(self, path: str | pathlib.Path) -> None:
        self.path = pathlib.Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), timeout=60.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(_SCHEMA)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the assessment table in {self.path}: {exc}; pass a "
                             "writable SQLite file (the sweep store) on a local disk") from exc

    def get_many(self, keys: Iterable[str]) -> dict[str, dict[str, Any]]:
        """The stored fields of every key present (keys not stored are absent)."""
        keys = list(dict.fromkeys(keys))
        out: dict[str, dict[str, Any]] = {}
        for i in range(0, len(keys), _IN_CHUNK):
            chunk = keys[i:i + _IN_CHUNK]
            rows = self._db.execute(
                f"SELECT key, fields FROM assessments WHERE key IN ({','.join('?' * len(chunk))})",
                chunk).fetchall()
            out.update((key, json.loads(fields)) for key, fields in rows)
        return out

    def put(self, key: str, task: str, object_hash: str, seed: int,
            fields: Mapping[str, Any]) -> None:
        """Store one finished assessment (its own committed transaction; a key stored
        before keeps its first fields)."""
        text = json.dumps(jsonable(dict(fields), strict=True), sort_keys=True,
                          separators=(",", ":"))
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        with self._db:
            self._db.execute("INSERT OR IGNORE INTO assessments VALUES (?, ?, ?, ?, ?, ?)",
                             (key, task, object_hash, int(seed), text, now))

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM assessments").fetchone()[0])

    def close(self) -> None:
        """Close the connection."""
        self._db.close()

    def __enter__(self) -> AssessmentStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
