"""The state of one training run: rollouts by tool, counterfactuals by feature, the analysis.

:class:`Runner` simulates tools through the sweep runner and remembers their outcomes;
:class:`Discovery` holds each feature's counterfactuals and recomputes the success curves,
causal tests and working ranges as rollouts come in; :class:`JointRun` is what the joint-grid
stage simulated.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.counterfactuals import Counterfactual, CounterfactualSet
from toolanalogy_reasoner.discovery import (
    CausalTest,
    JointGrid,
    SuccessCurve,
    WorkingRange,
    discover,
    working_range,
)
from toolanalogy_reasoner.editing import Feature
from toolanalogy_reasoner.sweeps import Executor, Job, ResultStore, run_sweep

__all__ = ["Discovery", "FeatureData", "JointRun", "Runner"]


class Runner:
    """Runs tools on every seed through the sweep runner and keeps their success counts."""

    def __init__(self, env_id: str, seeds: Sequence[int], store: ResultStore | str | Path,
                 executor: Executor, rollout_fn: Callable[..., Any] | None,
                 code_version: str | None, progress: bool) -> None:
        self.env_id, self.seeds, self.store, self.executor = env_id, list(seeds), store, executor
        self.rollout_fn, self.code_version, self.progress = rollout_fn, code_version, progress
        self.outcomes: dict[str, dict[int, bool]] = {}  # tool hash -> {seed: success}
        self.n_run = self.n_skipped = 0
        self.seconds = 0.0

    def run(self, tools: Iterable[Tool]) -> None:
        """Simulate every tool on every seed (seeds already known or stored are skipped)."""
        self.run_seeds((t, self.seeds) for t in tools)

    def run_seeds(self, requests: Iterable[tuple[Tool, Sequence[int]]]) -> None:
        """Simulate each tool on the given seeds, every request in one sweep (one pool for all
        the features' edits); seeds already known are skipped."""
        todo: dict[tuple[str, int], tuple[Tool, int]] = {}
        for tool, seeds in requests:
            known = self.outcomes.get(tool.content_hash, {})
            for seed in seeds:
                if int(seed) not in known:
                    todo[(tool.content_hash, int(seed))] = (tool, int(seed))
        if not todo:
            return
        start = time.perf_counter()
        jobs = [Job(self.env_id, tool, None, seed) for tool, seed in todo.values()]
        result = run_sweep(jobs, self.store, self.executor, rollout_fn=self.rollout_fn,
                           code_version=self.code_version, progress=self.progress)
        for row in result.rows:
            self.outcomes.setdefault(row.tool_hash, {})[int(row.seed)] = bool(row.success)
        self.n_run += result.n_run
        self.n_skipped += result.n_skipped
        self.seconds += time.perf_counter() - start

    def row(self, tool: Tool) -> np.ndarray:
        """Outcomes (s,) of a tool on the seeds: 1 success, 0 failure, NaN not run."""
        got = self.outcomes.get(tool.content_hash, {})
        return np.array([float(got[s]) if s in got else np.nan for s in self.seeds])


@dataclasses.dataclass
class FeatureData:
    """One feature's counterfactuals so far (sweep and refinement)."""

    feature: Feature
    points: list[Counterfactual]

    def sorted_points(self) -> list[Counterfactual]:
        """The counterfactuals by slider."""
        return sorted(self.points, key=lambda c: c.slider)

    def tested_sliders(self) -> list[float]:
        """Every slider tested, the source's 0 included, ascending."""
        return sorted({0.0, *(float(c.slider) for c in self.points)})

    def curve(self, runner: Runner, source: Tool) -> SuccessCurve:
        """The success curve over the tested values, the source's outcomes beside it."""
        pts = self.sorted_points()
        f = self.feature
        return SuccessCurve(
            feature=f.name, values=np.array([c.value for c in pts]),
            outcomes=np.array([runner.row(c.tool) for c in pts]), source_value=f.source,
            source_outcomes=runner.row(source), sliders=np.array([c.slider for c in pts]),
            unit=f.unit, kind=f.kind)


class Discovery:
    """The causal analysis of a training run, redone as rollouts come in.

    Attributes:
        data: ``{feature: FeatureData}`` in suggestion order.
        curves, tests, ranges: The latest success curves, causal tests and working ranges
            (None where a feature has none), by feature.
        seconds: Time spent analysing [s].
    """

    def __init__(self, runner: Runner, source: Tool, cfs: CounterfactualSet, *,
                 alpha: float, threshold: float, seed: int) -> None:
        self.runner, self.source = runner, source
        self.alpha, self.threshold, self.seed = alpha, threshold, int(seed)
        self.data = {f.name: FeatureData(f.feature, list(f.counterfactuals))
                     for f in cfs.features}
        self.curves: dict[str, SuccessCurve] = {}
        self.tests: dict[str, CausalTest] = {}
        self.ranges: dict[str, WorkingRange | None] = {}
        self.seconds = 0.0

    @property
    def table(self) -> dict[str, Feature]:
        """``{name: Feature}`` of the edited features."""
        return {name: d.feature for name, d in self.data.items()}

    def analyse(self) -> None:
        """Recompute the curves, the permutation tests (Holm-corrected) and the ranges."""
        t0 = time.perf_counter()
        self.curves = {n: d.curve(self.runner, self.source) for n, d in self.data.items()}
        self.tests = discover(self.curves, alpha=self.alpha,
                              rng=np.random.default_rng(self.seed))
        self.ranges = {n: working_range(c, threshold=self.threshold)
                       for n, c in self.curves.items()}
        self.seconds += time.perf_counter() - t0

    def causal(self) -> list[str]:
        """The causal features with a working range, in suggestion order."""
        return [n for n in self.data if self.tests[n].causal and self.ranges[n] is not None]


@dataclasses.dataclass(frozen=True)
class JointRun:
    """What the joint-grid stage simulated.

    Attributes:
        counterfactuals: The joint settings run (two or more features moved).
        grid: The sampled design (None when no grid was drawn).
        cap: Most settings asked for.
        n_infeasible: Combinations the editor could not realise.
    """

    counterfactuals: tuple[Counterfactual, ...]
    grid: JointGrid | None
    cap: int
    n_infeasible: int
