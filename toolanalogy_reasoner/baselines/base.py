"""The one interface every tool-selection baseline implements, and its result type.

A baseline ranks the candidate objects of a task, given the task's source tool and a placement
seed, and says how long that took::

    ranking = baseline.rank("pull", candidates, source, seed=0)
    ranking.status   # "ok", or "not run" (with ranking.reason) when it cannot run here
    ranking.order    # candidate names, most suitable first
    ranking.scores   # {name: score}, higher is more suitable (absent when not run)
    ranking.label    # what actually ran, e.g. "DINOv2 (facebook/dinov2-small)"

Rules every implementation keeps (and :meth:`Baseline.rank` checks):

* **No made-up numbers.** A baseline that cannot run on this machine (no endpoint, no weights,
  no keypoints for the task) returns ``status="not run"`` with a ``reason`` and no scores.
* **Complete rankings.** An ``"ok"`` ranking scores every candidate, each exactly once.
* **Honest labels.** ``label`` names the model or the stand-in that produced the numbers, and
  a stand-in never reports itself under the name of the method it replaces.
"""

from __future__ import annotations

import abc
import dataclasses
import math
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from tqdm.auto import tqdm

from toolanalogy_envs import make_tool
from toolanalogy_reasoner.errors import BaselineError, ReasonerError
from toolanalogy_reasoner.jsonable import jsonable
from toolanalogy_reasoner.tasks import TaskSpec, lookup_task

__all__ = [
    "STATUS_NOT_RUN",
    "STATUS_OK",
    "Baseline",
    "BaselineError",
    "BaselineUnavailable",
    "Ranking",
    "SeedRankings",
    "baseline_task",
    "jsonable",
    "ranking_details",
    "resolve_candidates",
]

STATUS_OK = "ok"
STATUS_NOT_RUN = "not run"
_TASKS = ("pull", "scoop", "reach")


class BaselineUnavailable(ReasonerError, RuntimeError):
    """A baseline cannot run on this machine; :meth:`Baseline.rank` turns it into a
    ``"not run"`` ranking whose reason is this message.

    Attributes:
        label: What would have run, for the ranking's label (may be empty).
    """

    def __init__(self, message: str, label: str = "") -> None:
        super().__init__(message)
        self.label = label


@dataclasses.dataclass(frozen=True)
class Ranking:
    """What a baseline says about a task's candidates.

    Attributes:
        method: Machine name of the method that ran, e.g. ``"vlm_rgb"``, ``"dino"``,
            ``"visual_stand_in"``.
        scores: ``{candidate name: score}``, higher meaning more suitable; empty when not run.
            Scales differ between methods (similarities, Borda points, success rates).
        order: Candidate names, most suitable first (a permutation of ``scores``); empty when
            not run.
        seconds: Wall-clock time of the whole :meth:`Baseline.rank` call, renders and model
            calls included [s].
        status: ``"ok"`` or ``"not run"``.
        reason: Why it did not run (empty when it did).
        label: What actually ran, in words.
        details: Method-specific extras, JSON-ready (votes, transferred keypoints, ...).
    """

    method: str
    scores: Mapping[str, float]
    order: tuple[str, ...]
    seconds: float = 0.0
    status: str = STATUS_OK
    reason: str = ""
    label: str = ""
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scores", {str(k): float(v) for k, v in self.scores.items()})
        object.__setattr__(self, "order", tuple(str(n) for n in self.order))
        if self.status not in (STATUS_OK, STATUS_NOT_RUN):
            raise BaselineError(f"ranking status must be {STATUS_OK!r} or {STATUS_NOT_RUN!r}, "
                                f"got {self.status!r}")
        if not (math.isfinite(self.seconds) and self.seconds >= 0):
            raise BaselineError(f"ranking seconds must be finite and >= 0, got {self.seconds!r}")
        if self.status == STATUS_NOT_RUN:
            if self.scores or self.order:
                raise BaselineError(f"a 'not run' ranking of {self.method!r} carries no "
                                    "scores and no order")
            if not self.reason.strip():
                raise BaselineError(f"a 'not run' ranking of {self.method!r} needs a reason")
            return
        bad = {k: v for k, v in self.scores.items() if not math.isfinite(v)}
        if bad:
            raise BaselineError(f"ranking of {self.method!r} has non-finite scores {bad}")
        if sorted(self.order) != sorted(self.scores) or len(set(self.order)) != len(self.order):
            raise BaselineError(f"ranking order {list(self.order)} of {self.method!r} is not a "
                                f"permutation of the scored names {sorted(self.scores)}")
        values = [self.scores[n] for n in self.order]
        if any(b > a for a, b in zip(values, values[1:], strict=False)):
            raise BaselineError(f"ranking order of {self.method!r} does not follow its scores")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_scores(
        cls,
        method: str,
        scores: Mapping[str, float],
        *,
        label: str,
        details: Mapping[str, Any] | None = None,
        tie_break: Callable[[str], Any] | None = None,
        seconds: float = 0.0,
    ) -> Ranking:
        """A ranking ordered by score (highest first).

        Args:
            method: Method name.
            scores: ``{name: score}``.
            label: What ran.
            details: Extras.
            tie_break: Key of a name used to order equal scores (smaller first); ties left
                after it are ordered by name.
            seconds: Elapsed time [s] (usually filled in by :meth:`Baseline.rank`).
        """
        key = tie_break or (lambda _name: 0)
        order = sorted(scores, key=lambda n: (-float(scores[n]), key(n), n))
        return cls(method=method, scores=dict(scores), order=tuple(order), seconds=seconds,
                   label=label, details=dict(details or {}))

    @classmethod
    def not_run(cls, method: str, reason: str, *, label: str = "",
                seconds: float = 0.0, details: Mapping[str, Any] | None = None) -> Ranking:
        """A ``"not run"`` ranking: no scores, no order, a reason."""
        return cls(method=method, scores={}, order=(), seconds=seconds, status=STATUS_NOT_RUN,
                   reason=reason, label=label, details=dict(details or {}))

    # ------------------------------------------------------------------ use
    @property
    def ok(self) -> bool:
        """The baseline ran and scored every candidate."""
        return self.status == STATUS_OK

    def top(self, n: int) -> tuple[str, ...]:
        """The ``n`` best-ranked names (empty when not run)."""
        return self.order[:max(int(n), 0)]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (details included)."""
        return jsonable({"method": self.method, "status": self.status,
                         "scores": dict(self.scores) if self.ok else None,
                         "order": list(self.order), "seconds": self.seconds,
                         "reason": self.reason, "label": self.label,
                         "details": dict(self.details)})


@dataclasses.dataclass(frozen=True)
class SeedRankings:
    """A method's rankings of one task's candidates on several placement seeds.

    Attributes:
        rankings: One ranking per seed, in seed order; a ``"not run"`` ranking ends it early.
        seconds_per_object: Classification time per object [s]: the method's own measure, or
            each ranking's time divided by the number of candidates (empty when not run).
        details: What the benchmark records beside the rows (JSON-ready): the orders and
            scores per seed, or why the method stopped.
    """

    rankings: tuple[Ranking, ...]
    seconds_per_object: tuple[float, ...] = ()
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every seed was ranked."""
        return bool(self.rankings) and self.rankings[-1].ok


def ranking_details(rankings: Sequence[Ranking]) -> dict[str, Any]:
    """The benchmark's record of ``"ok"`` rankings: orders and scores per seed, the reason."""
    return {"orders": [list(r.order) for r in rankings],
            "scores": [dict(r.scores) for r in rankings],
            "reason": rankings[0].reason}


# ----------------------------------------------------------------------------- inputs
def baseline_task(task: str) -> TaskSpec:
    """The spec of a task name (``"pull"``) or env id (``"ToolPull-v0"``), as baselines look it up.

    Raises:
        UnknownTaskError: The task is unknown (a :class:`BaselineError`; lists the valid names).
    """
    return lookup_task(task, lead="valid")


def _resolve_tool(tool: Any) -> Any:
    if isinstance(tool, str):
        return make_tool(tool)
    if not all(hasattr(tool, a) for a in ("name", "mesh", "mass", "keypoints", "content_hash")):
        raise BaselineError(f"expected a toolanalogy_envs.Tool or a tool name, got "
                            f"{type(tool).__name__}")
    return tool


def resolve_candidates(candidates: Sequence[Any]) -> list[Any]:
    """Candidates as Tools (names are built with ``make_tool``), checked for unique names.

    Raises:
        BaselineError: No candidates, something that is not a tool, or two candidates with
            the same name (rankings are keyed by name).
    """
    if isinstance(candidates, (str, bytes)) or not isinstance(candidates, Sequence):
        raise BaselineError("candidates must be a list of Tools or tool names, got "
                            f"{type(candidates).__name__}")
    tools = [_resolve_tool(c) for c in candidates]
    if not tools:
        raise BaselineError("no candidates to rank; pass at least one Tool")
    names = [t.name for t in tools]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise BaselineError(f"candidate names must be unique, {dupes} repeat; rename them with "
                            "tool.with_name(...)")
    return tools


# ----------------------------------------------------------------------------- interface
class Baseline(abc.ABC):
    """Base class of the tool-selection baselines.

    Subclasses set :attr:`method` and :attr:`title` and implement :meth:`_rank`, which
    returns a :class:`Ranking` (its ``seconds`` is filled in here) or raises
    :class:`BaselineUnavailable` when the method cannot run on this machine.

    Attributes:
        method: Machine name, the key of the method in benchmark results.
        title: Column title, e.g. ``"GPT (RGB)"``.
        privileged: Uses information a deployed robot does not have (GT-object).
        deterministic: The same inputs give the same ranking (the VLM votes are sampled).
    """

    method: ClassVar[str] = ""
    title: ClassVar[str] = ""
    privileged: ClassVar[bool] = False
    deterministic: ClassVar[bool] = True

    def rank(self, task: str, candidates: Sequence[Any], source: Any, *, seed: int) -> Ranking:
        """Rank ``candidates`` for ``task``.

        Args:
            task: Task name (``"pull"``, ``"scoop"``, ``"reach"``) or env id.
            candidates: The objects to rank: Tools (or registered tool names), unique names.
            source: The task's source tool (the one the skill was written for).
            seed: Placement seed of the scene the candidates are shown (or simulated) in.

        Returns:
            A ranking with every candidate scored, or a ``"not run"`` one with a reason.

        Raises:
            BaselineError: Bad arguments, or the implementation broke the contract.
        """
        started = time.perf_counter()
        task_name = baseline_task(task).name
        tools = resolve_candidates(candidates)
        source_tool = _resolve_tool(source)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise BaselineError(f"seed must be an int >= 0, got {seed!r}")
        try:
            result = self._rank(task_name, tools, source_tool, seed=int(seed))
        except BaselineUnavailable as exc:
            return Ranking.not_run(self.method, str(exc), label=exc.label,
                                   seconds=time.perf_counter() - started)
        if not isinstance(result, Ranking):
            raise BaselineError(f"{type(self).__name__}._rank returned "
                                f"{type(result).__name__}, not a Ranking")
        names = {t.name for t in tools}
        if result.ok and set(result.scores) != names:
            raise BaselineError(f"{type(self).__name__} scored {sorted(result.scores)} but the "
                                f"candidates are {sorted(names)}")
        return dataclasses.replace(result, seconds=time.perf_counter() - started)

    def rank_seeds(self, task: str, candidates: Sequence[Any], source: Any, *,
                   seeds: Iterable[int], progress: bool = False) -> SeedRankings:
        """Rank ``candidates`` on every placement seed (the benchmark's one ranking loop).

        Stops at the first seed where the method cannot run (the last ranking is then
        ``"not run"``, its reason naming the seed) or raises (the reason names the exception;
        ``details["traceback"]`` holds it). A method that ranks all seeds at once, or whose
        ranking does not depend on the seed, overrides this.

        Args:
            task: Task name or env id.
            candidates: The objects to rank (see :meth:`rank`).
            source: The task's source tool.
            seeds: The placement seeds, in order.
            progress: Show a progress bar over the seeds.
        """
        rankings: list[Ranking] = []
        for index, seed in enumerate(tqdm(list(seeds), desc=f"{self.method} {task}",
                                          unit="seed", disable=not progress,
                                          dynamic_ncols=True)):
            try:
                ranking = self.rank(task, candidates, source, seed=seed)
            except Exception as exc:  # noqa: BLE001 - a broken method is a "not run" row
                failed = Ranking.not_run(self.method, f"failed at seed {seed}: "
                                         f"{type(exc).__name__}: {exc}")
                return SeedRankings((*rankings, failed),
                                    details={"traceback": traceback.format_exc()})
            if not ranking.ok:  # e.g. no endpoint, or one that stopped answering
                if index:
                    ranking = dataclasses.replace(
                        ranking, reason=f"stopped at seed {seed}: {ranking.reason}")
                return SeedRankings((*rankings, ranking))
            rankings.append(ranking)
        n = len(candidates)
        return SeedRankings(tuple(rankings), tuple(r.seconds / n for r in rankings),
                            ranking_details(rankings))

    @abc.abstractmethod
    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        """Rank resolved candidates for a canonical task name (see :meth:`rank`)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(method={self.method!r})"
