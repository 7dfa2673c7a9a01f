"""The pipeline's result types: a candidate's report, a ranked selection, an execution attempt
and what a training run produced."""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping
from typing import Any

import numpy as np

from toolanalogy_reasoner.classify.chamfer import Classification
from toolanalogy_reasoner.counterfactuals import Counterfactual, CounterfactualSet
from toolanalogy_reasoner.discovery import CausalModel
from toolanalogy_reasoner.jsonable import finite_or_none
from toolanalogy_reasoner.suggest import Suggestion

__all__ = ["NOT_OBSERVED", "CandidateReport", "ExecutionAttempt", "Selection", "TrainResult"]

#: How the explanation of a candidate starts when its scene's camera did not see it
#: (:class:`~toolanalogy_reasoner.perception.ObjectNotObservedError`): a rejection, ranked last.
NOT_OBSERVED = "not observed (rejected)"


@dataclasses.dataclass(frozen=True)
class CandidateReport:
    """The reasoner's verdict on one candidate object.

    Attributes:
        name: The object's name (for display only; the reasoner reads nothing else of it).
        suitable: Every causal value lies in its working range (and the VLM second opinion,
            where one was asked, agreed).
        score: Ranking score: the smallest margin of a checked causal value to the nearest
            bound of its working range, as a fraction of the range's width (negative when
            outside). Higher is better.
        explanation: One line naming the feature that decided.
        inferred: ``{feature: value}`` [feature unit]: geometric values measured on the fitted
            source tool, the mass estimated from joint torques.
        deciding_feature: The feature that decided (None if nothing could be checked).
        chamfer: Chamfer distance [m] of the fit.
        hollow_fraction: Share of observed points that lie inside the fitted solid (the camera
            sees into space the fit claims is filled); above
            :data:`~toolanalogy_reasoner.pipeline.select.HOLLOW_FRACTION` the object looks
            hollow.
        second_opinion: The VLM boundary classifier's verdict (JSON), ``{"skipped": why}``, or
            None when the object did not look hollow.
        mass: The torque-based mass estimate [kg] and its flags (JSON), or None.
        keypoints: Transferred keypoints ``{name: (3,)}`` [m] in the observation's (world)
            frame.
        classification: The Chamfer classifier's full result (None when not observed).
        observation_seed: Seed of the scene the object was observed in.
        seconds: Wall time per stage [s] (``observe``, ``classify``, ``weigh``, ``vlm``).
        observed: False when the scene's camera did not see the object: it is then rejected
            with the score ``-inf`` (ranked last), nothing was inferred and its explanation
            starts with :data:`NOT_OBSERVED`.
    """

    name: str
    suitable: bool
    score: float
    explanation: str
    inferred: Mapping[str, float]
    deciding_feature: str | None
    chamfer: float
    hollow_fraction: float
    second_opinion: Mapping[str, Any] | None
    mass: Mapping[str, Any] | None
    keypoints: Mapping[str, np.ndarray]
    classification: Classification | None
    observation_seed: int
    seconds: Mapping[str, float]
    observed: bool = True

    @classmethod
    def not_observed(cls, name: str, why: str, *, seed: int,
                     seconds: Mapping[str, float]) -> CandidateReport:
        """The report of a candidate the scene's camera did not see: rejected, ranked last.

        Args:
            name: The candidate's display name.
            why: What the observation said (the error's message).
            seed: The scene seed it was looked for in.
            seconds: Wall time per stage [s] spent on it.
        """
        return cls(name=name, suitable=False, score=float("-inf"),
                   explanation=f"{NOT_OBSERVED}: {why}", inferred={}, deciding_feature=None,
                   chamfer=float("nan"), hollow_fraction=0.0, second_opinion=None, mass=None,
                   keypoints={}, classification=None, observation_seed=int(seed),
                   seconds=dict(seconds), observed=False)

    def to_json(self, *, full: bool = False) -> dict[str, Any]:
        """``{name, suitable, score, explanation, inferred}``; ``full`` adds the details."""
        out: dict[str, Any] = {"name": self.name, "suitable": self.suitable,
                               "score": finite_or_none(self.score),
                               "explanation": self.explanation,
                               "inferred": {k: float(v) for k, v in self.inferred.items()}}
        if full:
            out.update({"observed": self.observed, "deciding_feature": self.deciding_feature,
                        "chamfer": finite_or_none(self.chamfer),
                        "hollow_fraction": self.hollow_fraction,
                        "second_opinion": self.second_opinion, "mass": self.mass,
                        "keypoints": {k: np.asarray(v).round(4).tolist()
                                      for k, v in self.keypoints.items()},
                        "observation_seed": self.observation_seed,
                        "seconds": dict(self.seconds)})
        return out


@dataclasses.dataclass(frozen=True)
class ExecutionAttempt:
    """One candidate run with its transferred keypoints.

    Attributes:
        name: The candidate.
        success: The rollout(s) succeeded (a majority of ``seeds``).
        seeds: Seeds run.
        successes: Outcome per seed.
        keypoints: The transferred keypoints in the object's own frame [m].
        metrics: The first rollout's metrics.
    """

    name: str
    success: bool
    seeds: tuple[int, ...]
    successes: tuple[bool, ...]
    keypoints: Mapping[str, list[float]]
    metrics: Mapping[str, Any]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"name": self.name, "success": self.success, "seeds": list(self.seeds),
                "successes": list(self.successes), "keypoints": dict(self.keypoints),
                "metrics": dict(self.metrics)}


@dataclasses.dataclass(frozen=True)
class Selection:
    """Every candidate of a task, ranked, and what execution found.

    Attributes:
        task: Task name.
        source_tool: The model's source tool.
        candidates: Reports, best first: suitable ones by score, then the rejected ones.
        executions: Execution attempts in order (empty unless executed).
        notes: Remarks (the sensing; the VLM second opinion was skipped, and why).
        scenes: ``{name: scene handle}`` of the candidates, for execution (not serialised).
    """

    task: str
    source_tool: str
    candidates: tuple[CandidateReport, ...]
    executions: tuple[ExecutionAttempt, ...] = ()
    notes: tuple[str, ...] = ()
    scenes: Mapping[str, Any] = dataclasses.field(default_factory=dict, repr=False)

    @property
    def suitable(self) -> tuple[CandidateReport, ...]:
        """The candidates classified suitable, best first."""
        return tuple(c for c in self.candidates if c.suitable)

    @property
    def chosen(self) -> str | None:
        """The first candidate whose execution succeeded (None if none did or none ran)."""
        return next((e.name for e in self.executions if e.success), None)

    def to_json(self, *, full: bool = False) -> list[dict[str, Any]]:
        """``[{name, suitable, score, explanation, inferred}]`` in rank order."""
        return [c.to_json(full=full) for c in self.candidates]

    def to_text(self) -> str:
        """The ranked list, one line per object, then the execution attempts."""
        width = max((len(c.name) for c in self.candidates), default=4)
        lines = [f"{self.task}: {len(self.suitable)} of {len(self.candidates)} candidates "
                 f"suitable (source tool {self.source_tool})"]
        for rank, c in enumerate(self.candidates, start=1):
            lines.append(f"{rank:2d}. {c.name:<{width}s}  {c.explanation}")
        for note in self.notes:
            lines.append(f"note: {note}")
        for e in self.executions:
            outcome = "success" if e.success else "failure"
            lines.append(f"execute {e.name}: {outcome} ({sum(e.successes)}/{len(e.seeds)} "
                         f"seeds {', '.join(map(str, e.seeds))})")
        if self.executions:
            lines.append(f"chosen: {self.chosen}" if self.chosen else
                         "no candidate succeeded in execution")
        return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced.

    Attributes:
        model: The :class:`~toolanalogy_reasoner.discovery.CausalModel`.
        model_path: Where ``model.json`` was written (None if not written).
        plot_path: Where the sensitivity plot was written (None if not written).
        suggestion: The suggester's :class:`~toolanalogy_reasoner.suggest.Suggestion`.
        counterfactuals: The one-feature-at-a-time counterfactual tools.
        refined: Counterfactuals added by the boundary refinement.
        joint: The joint-grid counterfactuals.
        n_run: Rollouts simulated by this call.
        n_skipped: Rollouts found in the store.
        timings: Wall time per stage [s] (``suggest``, ``counterfactuals``, ``sweep``,
            ``refine``, ``joint``, ``discovery``, ``write``, ``total``).
    """

    model: CausalModel
    model_path: pathlib.Path | None
    plot_path: pathlib.Path | None
    suggestion: Suggestion
    counterfactuals: CounterfactualSet
    refined: tuple[Counterfactual, ...]
    joint: tuple[Counterfactual, ...]
    n_run: int
    n_skipped: int
    timings: Mapping[str, float]

    @property
    def n_tools(self) -> int:
        """Counterfactual tools simulated (source, sweep, refinement and joint settings)."""
        return 1 + self.counterfactuals.n_tools + len(self.refined) + len(self.joint)
