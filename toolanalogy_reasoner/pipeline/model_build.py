"""Assembling the causal model of a training run, and the joint grid's success table."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.counterfactuals import Counterfactual, CounterfactualSet
from toolanalogy_reasoner.discovery import (
    TEST_NAME,
    CausalModel,
    FeatureRecord,
    WorkingRange,
    feature_record,
)
from toolanalogy_reasoner.editing import Feature
from toolanalogy_reasoner.pipeline.run_state import Discovery, JointRun, Runner
from toolanalogy_reasoner.pipeline.sequential_discovery import SequentialRun
from toolanalogy_reasoner.suggest import Suggestion
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["build_model"]


def build_model(task: str, source: Tool, suggestion: Suggestion, cfs: CounterfactualSet,
                found: Discovery, refined: Sequence[Counterfactual], joint: JointRun,
                timings: Mapping[str, float], searched: SequentialRun | None = None
                ) -> CausalModel:
    """The :class:`~toolanalogy_reasoner.discovery.CausalModel` of a training run: one record
    per feature (with its boundary tools named) and the run's metadata (``searched``: what the
    sequential search did; None for the exhaustive procedure)."""
    records = [_record(name, found, cfs, source) for name in found.data]
    joint_json: dict[str, Any] | None = None
    if joint.grid is not None:
        g = joint.grid
        joint_json = {"features": list(g.features), "full_size": g.full_size,
                      "sampled": g.sampled, "n_settings": len(joint.counterfactuals),
                      "cap": joint.cap, "n_infeasible": joint.n_infeasible,
                      **_joint_table(joint.counterfactuals, found.runner, found.ranges,
                                     found.table, found.threshold)}
    meta = _meta(task, source, suggestion, cfs, found, refined, joint, joint_json, timings)
    meta["procedure"] = {"name": "exhaustive"} if searched is None else {
        "name": "sequential", "test": dataclasses.asdict(searched.test), **searched.to_json()}
    return CausalModel(task=task, source_tool=source.name, suggester=suggestion.suggester,
                       features=tuple(records), meta=meta)


def _record(name: str, found: Discovery, cfs: CounterfactualSet, source: Tool) -> FeatureRecord:
    """One feature's record: its curve, test, range and edit settings."""
    d = found.data[name]
    f, test, wrange, curve = d.feature, found.tests[name], found.ranges[name], found.curves[name]
    extra = {"part": f.part, "operation": f.operation, "description": f.description,
             "edit_range": [f.lo, f.hi], "sliders": [float(s) for s in curve.sliders],
             "n_seeds": len(found.runner.seeds), "noise_floor": test.noise_floor,
             "alpha": test.alpha, "max_drop": test.max_drop, "max_rise": test.max_rise,
             "source_success_rate": test.source_rate,
             "suggested_as": cfs.feature(name).suggested_as,
             "refined_sliders": sorted(c.slider for c in d.points
                                       if c.role in ("refine", "bisect"))}
    rec = feature_record(curve, test, wrange, extra=extra)
    if not rec.boundary_tools:
        return rec
    by_slider = {round(c.slider, 9): c for c in d.points}
    tools = {}
    for side, bound in rec.boundary_tools.items():
        cf = by_slider.get(round(float(bound["slider"]), 9))
        tools[side] = {**bound, "tool": cf.tool.name if cf is not None else source.name}
    return dataclasses.replace(rec, boundary_tools=tools)


def _meta(task: str, source: Tool, suggestion: Suggestion, cfs: CounterfactualSet,
          found: Discovery, refined: Sequence[Counterfactual], joint: JointRun,
          joint_json: dict[str, Any] | None, timings: Mapping[str, float]) -> dict[str, Any]:
    """The model's metadata: settings, counts, the joint grid and the timings."""
    runner, tests = found.runner, found.tests
    n_joint = len(joint.counterfactuals)
    return {
        "env_id": lookup_task(task).env_id,
        "source_success_rate": float(np.nanmean(runner.row(source))),
        "seeds": list(runner.seeds), "threshold": found.threshold,
        "test": TEST_NAME, "correction": "holm",
        "n_permutations": next(iter(tests.values())).n_permutations if tests else None,
        "suggestion": {"suggester": suggestion.suggester, "final": list(suggestion.final),
                       "uses_model": suggestion.uses_model, "notes": list(suggestion.notes)},
        "counterfactuals": {
            "n_values": len(cfs.sliders), "sliders": list(cfs.sliders),
            "n_suggested": cfs.n_suggested, "n_editable": len(cfs.features),
            "n_uneditable": len(cfs.uneditable), "uneditable_rate": cfs.uneditable_rate,
            "uneditable": [u.to_json() for u in cfs.uneditable],
            "n_refused_values": cfs.n_refused_values,
            "n_sweep_tools": cfs.n_tools, "n_refine_tools": len(refined),
            "n_joint_tools": n_joint,
            "n_tools": 1 + cfs.n_tools + len(refined) + n_joint},
        "joint_grid": joint_json,
        "rollouts": {"run": runner.n_run, "from_store": runner.n_skipped,
                     "code_version": runner.code_version},
        "timings": dict(timings),
    }


def _joint_table(joint: Sequence[Counterfactual], runner: Runner,
                 ranges: Mapping[str, WorkingRange | None], table: Mapping[str, Feature],
                 threshold: float) -> dict[str, Any]:
    """The joint grid's conditional success table and how well the range rule predicts it.

    Returns a JSON-ready dict:

    * ``rows``: per setting its sliders, values [unit], successes, rate, whether every value
      lies in its working range (the classifier's rule) and whether the setting worked;
    * ``conditional``: per causal feature and level, the success rate over the settings at
      that level (``P(success | feature = level)``), and over those whose other features lie
      in their working ranges (``P(success | feature = level, others in range)``), which is
      where interactions show;
    * ``rule``: counts of agreement between the rule and the simulated outcome.
    """
    rows = []
    for cf in joint:
        outcomes = runner.row(cf.tool)
        valid = outcomes[~np.isnan(outcomes)]
        rate = float(valid.mean()) if len(valid) else math.nan
        values = {f: float(table[f].value(s)) for f, s in cf.sliders.items()}
        inside = {f: bool(ranges.get(f) is not None and ranges[f].contains(v))
                  for f, v in values.items()}
        rows.append({"sliders": dict(cf.sliders), "values": values, "tool": cf.tool.name,
                     "n": int(len(valid)), "n_success": int(valid.sum()), "success_rate": rate,
                     "in_range": inside, "predicted_working": all(inside.values()),
                     "working": bool(rate >= threshold)})
    conditional: dict[str, list[dict[str, Any]]] = {}
    features = sorted({f for r in rows for f in r["sliders"]})
    for f in features:
        levels = sorted({r["sliders"][f] for r in rows if f in r["sliders"]})
        entries = []
        for level in levels:
            at = [r for r in rows if f in r["sliders"] and math.isclose(r["sliders"][f], level)]
            others = [r for r in at if all(v for g, v in r["in_range"].items() if g != f)]
            entries.append({
                "slider": level, "value": float(table[f].value(level)),
                "in_range": bool(at[0]["in_range"][f]), "n_settings": len(at),
                "success_rate": _pooled(at), "n_settings_others_in_range": len(others),
                "success_rate_others_in_range": _pooled(others)})
        conditional[f] = entries
    agree = sum(r["predicted_working"] == r["working"] for r in rows)
    rule = {"n_settings": len(rows), "agree": agree,
            "agreement": agree / len(rows) if rows else None,
            "false_accepts": sum(r["predicted_working"] and not r["working"] for r in rows),
            "false_rejects": sum(r["working"] and not r["predicted_working"] for r in rows)}
    return {"rows": rows, "conditional": conditional, "rule": rule}


def _pooled(rows: Sequence[Mapping[str, Any]]) -> float | None:
    n = sum(r["n"] for r in rows)
    return sum(r["n_success"] for r in rows) / n if n else None
