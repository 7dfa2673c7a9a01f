"""Feature sensitivity: each suggested feature's largest effect on the success rate, with its
spread over bootstrap resamples of the training seeds."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.benchmark.config import BenchConfig
from toolanalogy_reasoner.counterfactuals import Counterfactual
from toolanalogy_reasoner.pipeline import TrainResult
from toolanalogy_reasoner.sweeps import Executor, ResultRow, grid, run_sweep, task_code_version
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["sensitivity"]

_BOOTSTRAP = 500  # resamples of the seeds for the sensitivity error bars


def _one_feature_tools(trained: TrainResult) -> dict[str, list[Counterfactual]]:
    """Every one-feature counterfactual of a training run (sweep and refinement), by feature."""
    out: dict[str, list[Counterfactual]] = {}
    for edits in trained.counterfactuals.features:
        out[edits.name] = list(edits.counterfactuals)
    for c in trained.refined:
        out.setdefault(c.feature, []).append(c)
    return {k: sorted(v, key=lambda c: c.slider) for k, v in out.items()}


def _outcome_rows(env_id: str, tools: Sequence[Tool], seeds: Sequence[int], store: str,
                  executor: Executor, code_version: str) -> dict[str, dict[int, ResultRow]]:
    """Stored rollout rows ``{tool hash: {seed: row}}`` (rollouts missing from the store run)."""
    result = run_sweep(grid([env_id], list(tools), seeds=list(seeds)), store, executor,
                       code_version=code_version, progress=False)
    rows: dict[str, dict[int, ResultRow]] = {}
    for row in result.rows:
        rows.setdefault(row.tool_hash, {})[int(row.seed)] = row
    return rows


def sensitivity(task: str, trained: TrainResult, config: BenchConfig, store: str,
                executor: Executor) -> list[dict[str, Any]]:
    """Per feature: the discovery effect and its spread over bootstrap resamples of the seeds."""
    model = trained.model
    seeds = [int(s) for s in model.meta.get("seeds", range(config.train_seeds))]
    per_feature = _one_feature_tools(trained)
    source = trained.counterfactuals.source_tool
    tools = [source, *(c.tool for cs in per_feature.values() for c in cs)]
    # The rollouts of the training itself: keyed by the code version it ran under (a file
    # edited since would otherwise make every one of them run again).
    code_version = (model.meta.get("rollouts") or {}).get("code_version") or \
        task_code_version(task)
    rows = _outcome_rows(lookup_task(task).env_id, tools, seeds, store, executor, code_version)

    def outcomes(tool: Tool) -> np.ndarray:
        got = rows.get(tool.content_hash, {})
        return np.array([float(got[s].success) if s in got else np.nan for s in seeds])

    src = outcomes(source)
    rng = np.random.default_rng(config.ablation_seed)
    picks = rng.integers(0, len(seeds), size=(_BOOTSTRAP, len(seeds)))
    out = []
    for rec in model.features:
        mat = np.array([outcomes(c.tool) for c in per_feature.get(rec.name, [])])
        if mat.size == 0:
            continue
        with warnings.catch_warnings():  # all-NaN resamples (refused edits) stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            boot_src = np.nanmean(src[picks], axis=1)  # (B,) source rate per resample
            boot_vals = np.nanmean(mat[:, picks], axis=2)  # (v, B) rate per value
            boot = np.nanmax(np.abs(boot_vals - boot_src[None, :]), axis=0)  # (B,)
        out.append({"feature": rec.name, "kind": rec.kind, "unit": rec.unit,
                    "causal": bool(rec.causal), "effect": rec.effect,
                    "effect_std": float(np.nanstd(boot)) if np.isfinite(boot).any() else None,
                    "noise_floor": rec.extra.get("noise_floor"), "p_value": rec.p_value,
                    "working_range": None if rec.working_range is None else
                    list(rec.working_range), "n_values": int(mat.shape[0]),
                    "n_seeds": len(seeds)})
    return out
