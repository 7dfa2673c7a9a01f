"""One ``results.json`` from several benchmark runs, in the issue's results format.

A full result takes more than one ``toolanalogy bench`` run: Table 1 on the library, Table 1 on
the held-out set (``--set heldout``), the ablation, the same tables with ``--ideal-sensing``,
and sometimes a rerun of one row. :func:`merge_runs` reads their output folders and writes::

    {task: {method: row,                      # Table 1 on the library
            "ablation": {ceiling, measured, inferred, rule, commit},
            "held_out": {method: {top_n_accuracy, std, status, seconds, commit}},
            "ideal_sensing": {"library": {method: {...}}, "held_out": {method: {...}}}}}

Every row keeps the commit it ran on: the row's own ``commit`` (written by the benchmark since
it records one), else the run's ``details.json`` ``machine.commit``, else the commit given for
that run (``commits``), else None. Nothing is computed anew: the numbers are copied from the
runs' ``results.json`` files, so merging by hand is never needed.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Mapping
from typing import Any

from toolanalogy_reasoner.benchmark.report import NON_METHOD_KEYS
from toolanalogy_reasoner.errors import BenchError

__all__ = ["ROLES", "merge_runs"]

#: The runs :func:`merge_runs` reads, and where each one's rows go.
ROLES = ("library", "heldout", "ablation", "ideal_library", "ideal_heldout")
_SUMMARY_KEYS = ("top_n_accuracy", "std", "status", "seconds")


def _read_run(folder: pathlib.Path) -> tuple[dict[str, Any], str | None, dict[str, Any]]:
    """``(results.json, the run's commit, its config)`` of a benchmark output folder."""
    path = folder / "results.json"
    if not path.is_file():
        raise BenchError(f"{path} does not exist; pass the --out folder of a finished "
                         "`toolanalogy bench` run")
    results = json.loads(path.read_text())
    details_path = folder / "details.json"
    details = json.loads(details_path.read_text()) if details_path.is_file() else {}
    return results, (details.get("machine") or {}).get("commit"), details.get("config") or {}


def _commit(row: Mapping[str, Any], run_commit: str | None, given: str | None) -> str | None:
    return row.get("commit") or run_commit or given


def _summary(row: Mapping[str, Any], commit: str | None) -> dict[str, Any]:
    return {**{k: row.get(k) for k in _SUMMARY_KEYS}, "commit": commit}


def merge_runs(runs: Mapping[str, str | pathlib.Path], *,
               commits: Mapping[str, str] | None = None,
               replace: Mapping[str, str | pathlib.Path] | None = None) -> dict[str, Any]:
    """Merge benchmark output folders into the issue's ``results.json`` format.

    Args:
        runs: ``{role: folder}``; roles are :data:`ROLES`. ``library`` is required; a
            ``library`` run with an ablation provides it unless an ``ablation`` run is given.
        commits: ``{role: commit}`` or ``{"role/task/method": commit}`` for rows whose run
            recorded none (runs made before the benchmark recorded commits); the more specific
            key wins.
        replace: ``{"role/task/method": folder}``: take that row from another run's
            ``results.json`` (a row rerun on its own), with that run's commit.

    Returns:
        The merged ``{task: {...}}`` (module docstring).

    Raises:
        BenchError: An unknown role or replacement key, a missing folder or row, or a run
            whose object set is not the one its role says.
    """
    commits = dict(commits or {})
    unknown = sorted(set(runs) - set(ROLES)) + sorted(
        {k.split("/")[0] for k in commits} - set(ROLES))
    if unknown:
        raise BenchError(f"unknown run roles {unknown}; use {list(ROLES)}")
    if "library" not in runs:
        raise BenchError("the library run (Table 1 on the library objects) is required")
    read = {role: _read_run(pathlib.Path(folder)) for role, folder in runs.items()}
    for role, (*_, config) in read.items():
        want = "heldout" if role.endswith("heldout") else "library"
        if role != "ablation" and config.get("object_set", want) != want:
            raise BenchError(f"the {role} run used --set {config.get('object_set')}, "
                             f"expected --set {want}")
        if role.startswith("ideal") != bool(config.get("ideal_sensing", role.startswith("ideal"))):
            raise BenchError(f"the {role} run was {'not ' if role.startswith('ideal') else ''}"
                             "made with --ideal-sensing")
    rows_of: dict[str, dict[str, Any]] = {role: dict(res) for role, (res, _c, _cfg) in
                                          read.items()}
    commit_of = {role: read[role][1] for role in read}
    row_commits: dict[tuple[str, str, str], str | None] = {}
    for key, folder in (replace or {}).items():
        parts = key.split("/")
        if len(parts) != 3 or parts[0] not in read:
            raise BenchError(f"replacement {key!r} must be ROLE/TASK/METHOD with ROLE one of "
                             f"the runs given ({sorted(read)})")
        role, task, method = parts
        other, other_commit, _cfg = _read_run(pathlib.Path(folder))
        if method not in other.get(task, {}):
            raise BenchError(f"{folder} has no {task}/{method} row to take")
        rows_of[role].setdefault(task, {})[method] = other[task][method]
        row_commits[(role, task, method)] = _commit(other[task][method], other_commit, None)

    def commit_for(role: str, task: str, method: str, row: Mapping[str, Any]) -> str | None:
        if (role, task, method) in row_commits:
            return row_commits[(role, task, method)]
        given = commits.get(f"{role}/{task}/{method}", commits.get(role))
        return _commit(row, commit_of[role], given)

    merged: dict[str, Any] = {}
    for task, rows in rows_of["library"].items():
        entry = {m: {**row, "commit": commit_for("library", task, m, row)}
                 for m, row in rows.items() if m not in NON_METHOD_KEYS}
        source = "ablation" if "ablation" in rows_of else "library"
        ablation = rows_of[source].get(task, {}).get("ablation")
        if ablation is not None:
            entry["ablation"] = {**ablation,
                                 "commit": commit_for(source, task, "ablation", ablation)}
        if "heldout" in rows_of:
            entry["held_out"] = {
                m: _summary(row, commit_for("heldout", task, m, row))
                for m, row in rows_of["heldout"].get(task, {}).items()
                if m not in NON_METHOD_KEYS}
        ideal = {}
        for role, name in (("ideal_library", "library"), ("ideal_heldout", "held_out")):
            if role in rows_of:
                ideal[name] = {m: _summary(row, commit_for(role, task, m, row))
                               for m, row in rows_of[role].get(task, {}).items()
                               if m not in NON_METHOD_KEYS}
        if ideal:
            entry["ideal_sensing"] = ideal
        merged[task] = entry
    return merged
