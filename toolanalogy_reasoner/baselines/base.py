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
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from toolanalogy_envs import make_tool
from toolanalogy_reasoner.errors import BaselineError, ReasonerError
from toolanalogy_reasoner.tasks import TaskSpec, lookup_task

__all__ = [
    "STATUS_NOT_RUN",
    "STATUS_OK",
    "Baseline",
    "BaselineError",
    "BaselineUnavailable",
    "Ranking",
    "baseline_task",
    "jsonable",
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


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars turned into lists and Python numbers."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(dataclasses.asdict(value))
    return value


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

    @abc.abstractmethod
    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        """Rank resolved candidates for a canonical task name (see :meth:`rank`)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(method={self.method!r})"
