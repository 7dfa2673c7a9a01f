"""GT-object: the privileged upper bound, which simulates every candidate as it really is.

Each candidate runs the task's keypoint skill with its true mesh, mass and keypoints on a set
of seeds, and its score is its success rate. This is the paper's "GT Obj." ablation: it needs
a simulation-ready model of every candidate, which a deployed robot does not have, so it is
flagged ``privileged`` and is not a competitor of the other methods.

Library objects of the task go through :func:`toolanalogy_reasoner.ground_truth.ground_truth`
(the same function as ``toolanalogy gt``), other tools (user meshes, the source tool) through
the sweep runner with the same code version, so all results share the resumable store
(default ``~/.cache/toolanalogy/sweeps.sqlite``): a repeated ranking, or one after
``toolanalogy gt``, runs no rollout again.

The score does not depend on the ranking's ``seed``: it is the success rate over the
baseline's own ``seeds`` (default 0-9), the same for every call, like the deterministic
baselines of the paper's table.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from toolanalogy_envs.objects import make_tool, tool_names
from toolanalogy_reasoner.baselines.base import (
    Baseline,
    BaselineError,
    Ranking,
    SeedRankings,
    ranking_details,
)
from toolanalogy_reasoner.ground_truth import DEFAULT_STORE, ground_truth
from toolanalogy_reasoner.sweeps import grid, run_sweep
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["GTObjectBaseline"]


class GTObjectBaseline(Baseline):
    """Score each candidate by its simulated success rate (see the module docstring).

    Args:
        seeds: A count N (seeds 0..N-1) or the seeds to simulate.
        store: A :class:`~toolanalogy_reasoner.sweeps.ResultStore` or a path; default the
            ground-truth store (``~/.cache/toolanalogy/sweeps.sqlite``).
        executor: A sweep executor; default a local process pool over all CPUs.
        progress: Show the sweep's progress bar.
        rollout_fn: Rollout function for tests (default ``toolanalogy_envs.rollout``).
    """

    method = "gt_object"
    title = "GT Obj."
    privileged = True

    def __init__(self, seeds: int | Iterable[int] = 10, *, store: Any = None,
                 executor: Any = None, progress: bool = False,
                 rollout_fn: Callable[..., Any] | None = None) -> None:
        if isinstance(seeds, bool):
            raise BaselineError(f"seeds must be a count or a list of seeds, got {seeds!r}")
        if isinstance(seeds, int):
            if seeds < 1:
                raise BaselineError(f"the number of seeds must be >= 1, got {seeds}")
            seed_list = list(range(seeds))
        else:
            seed_list = sorted({int(s) for s in seeds})
            if not seed_list or min(seed_list) < 0:
                raise BaselineError(f"seeds must be ints >= 0, got {seeds!r}")
        self.seeds = tuple(seed_list)
        self.store = store
        self.executor = executor
        self.progress = bool(progress)
        self.rollout_fn = rollout_fn

    def _store(self) -> Any:
        if self.store is not None:
            return self.store if not isinstance(self.store, (str, os.PathLike)) else str(self.store)
        DEFAULT_STORE.parent.mkdir(parents=True, exist_ok=True)
        return DEFAULT_STORE

    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        library = set(tool_names(task=task, role="library"))
        in_library = [t for t in candidates if t.name in library
                      and make_tool(t.name).content_hash == t.content_hash]
        others = [t for t in candidates if t not in in_library]
        store = self._store()
        rates: dict[str, float] = {}
        per_seed: dict[str, list[bool]] = {}
        seconds: dict[str, float] = {}
        n_run = n_skipped = 0
        if in_library:
            gt = ground_truth(task, seeds=list(self.seeds), objects=[t.name for t in in_library],
                              store=store, executor=self.executor, progress=self.progress,
                              rollout_fn=self.rollout_fn)
            for name, truth in gt.objects.items():
                rates[name] = truth.success_rate
                per_seed[name] = list(truth.successes)
                seconds[name] = truth.seconds
            n_run, n_skipped = gt.n_run, gt.n_skipped
        if others:
            jobs = grid([lookup_task(task).env_id], others, seeds=list(self.seeds))
            result = run_sweep(jobs, store, self.executor, rollout_fn=self.rollout_fn,
                               progress=self.progress)
            rows: dict[str, list[Any]] = {}
            for row in result.rows:
                rows.setdefault(row.tool_hash, []).append(row)
            for tool in others:
                mine = sorted((r for r in rows.get(tool.content_hash, [])
                               if r.seed in self.seeds), key=lambda r: r.seed)
                if not mine:
                    raise BaselineError(f"the sweep returned no rollout of {tool.name!r}")
                per_seed[tool.name] = [bool(r.success) for r in mine]
                rates[tool.name] = sum(per_seed[tool.name]) / len(mine)
                seconds[tool.name] = float(sum((r.wall_time or 0.0) for r in mine))
            n_run += result.n_run
            n_skipped += result.n_skipped
        seed_text = (f"seeds {self.seeds[0]}-{self.seeds[-1]}" if len(self.seeds) > 1
                     else f"seed {self.seeds[0]}")
        label = (f"GT-object (privileged: true mesh, mass and keypoints simulated, success rate "
                 f"over {len(self.seeds)} {seed_text})")
        details = {"privileged": True, "seeds": list(self.seeds), "successes": per_seed,
                   "rollouts_run": n_run, "rollouts_from_store": n_skipped,
                   "store": str(getattr(store, "path", store)), "simulation_seconds": seconds}
        return Ranking.from_scores(self.method, rates, label=label, details=details)

    def rank_seeds(self, task: str, candidates: Sequence[Any], source: Any, *,
                   seeds: Iterable[int], progress: bool = False) -> SeedRankings:
        """Rank once and score that ranking on every seed (the score ignores the seed).

        The time per object is the simulation time of its rollouts, summed over its seeds.
        """
        seeds = list(seeds)
        once = super().rank_seeds(task, candidates, source, seeds=seeds[:1], progress=progress)
        if not once.ok:
            return once
        ranking = once.rankings[0]
        simulated = ranking.details["simulation_seconds"]
        names = [c if isinstance(c, str) else c.name for c in candidates]
        rankings = (ranking,) * len(seeds)
        return SeedRankings(rankings, tuple(simulated[n] for n in names),
                            ranking_details(rankings))
