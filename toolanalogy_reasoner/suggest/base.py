"""The feature-suggester interface and the records it returns.

A suggester (the paper's phi) proposes the tool features that might decide a task:
``FeatureSuggester.suggest(task, source_tool, image=None) -> Suggestion``. Two ship:

* :class:`~toolanalogy_reasoner.suggest.offline.OfflineSuggester` (``"offline"``, the
  default): deterministic, no model; candidates from the part tree, ranked by a documented
  prior.
* :class:`~toolanalogy_reasoner.suggest.vlm.VLMSuggester` (``"vlm:<model>"``): asks an
  OpenAI-compatible vision-language model 10 times and keeps the majority.

Every :class:`Suggestion` carries the name of the suggester that made it, so a result made
without a model always says ``"offline"``.
"""

from __future__ import annotations

import abc
import dataclasses
import re
from collections.abc import Mapping
from typing import Any

from toolanalogy_envs import Tool, make_tool
from toolanalogy_reasoner.errors import SuggestError
from toolanalogy_reasoner.tasks import TaskSpec, lookup_task

__all__ = [
    "CandidateFeature",
    "EditRequest",
    "FeatureSuggester",
    "SuggestError",
    "Suggestion",
    "check_editable",
    "normalise_feature_name",
    "resolve_tool",
    "suggest_task",
]

def suggest_task(task: str) -> TaskSpec:
    """The spec of a task name or env id, as the suggesters report an unknown one.

    Raises:
        UnknownTaskError: An unknown task (a :class:`SuggestError`; lists the valid names).
    """
    return lookup_task(task, lead="valid tasks")


def resolve_tool(tool: Tool | str | None, task: str | None = None) -> Tool:
    """A :class:`~toolanalogy_envs.Tool` from a Tool, a registered name, or None (the task's
    source tool)."""
    if tool is None:
        if task is None:
            raise SuggestError("no source tool given; pass a Tool or a registered tool name")
        tool = suggest_task(task).source_tool
    if isinstance(tool, str):
        return make_tool(tool)
    if not isinstance(tool, Tool):
        raise SuggestError(f"source_tool must be a Tool or a registered tool name, got "
                           f"{type(tool).__name__}")
    return tool


def normalise_feature_name(name: str) -> str:
    """A feature name in canonical form, used to count votes.

    Lower case; every run of characters other than letters and digits becomes one
    underscore; leading and trailing underscores go; the British spelling ``centre`` becomes
    ``center``. Nothing else is changed: ``shaft_len`` and ``shaft_length`` stay different.

    >>> normalise_feature_name("Blade-Shaft Angle")
    'blade_shaft_angle'
    """
    key = re.sub(r"[^0-9a-z]+", "_", str(name).strip().lower()).strip("_")
    return re.sub(r"(^|_)centre(_|$)", r"\1center\2", key)


@dataclasses.dataclass(frozen=True)
class EditRequest:
    """What the editor should do to test one feature.

    Attributes:
        feature: The feature name (normalised).
        part: The part to edit; None for whole-tool edits such as ``mass``.
        operation: An operation of the editor's grammar (as proposed; see ``editable``).
        rationale: Why this edit tests the feature, in words.
        editable: The editor accepted the request on the source tool; None if not checked.
        problem: The editor's message when it refused the request.
        votes: Replies that proposed this exact (part, operation) for the feature (VLM).
    """

    feature: str
    part: str | None
    operation: str
    rationale: str = ""
    editable: bool | None = None
    problem: str | None = None
    votes: int = 0

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CandidateFeature:
    """One ranked candidate feature.

    Attributes:
        name: Normalised feature name.
        rank: 1-based position in the ranking.
        votes: Replies whose final list contains it (VLM); 0 for the offline suggester.
        mentions: Replies whose candidate list contains it (VLM); 0 offline.
        mean_rank: Mean 1-based position in the final lists that contain it (VLM); None if
            no reply selected it, and None offline.
        kind: ``"geometric"`` or ``"physical"`` (the majority kind for the VLM).
        score: The offline prior's relevance weight in [0, 1]; None for the VLM.
        part: Part the feature lives on, where known.
        operation: Editor operation that tests it, where known.
        family: The offline prior's feature family (e.g. ``"grasp_length"``); None for the VLM.
    """

    name: str
    rank: int
    votes: int = 0
    mentions: int = 0
    mean_rank: float | None = None
    kind: str | None = None
    score: float | None = None
    part: str | None = None
    operation: str | None = None
    family: str | None = None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Suggestion:
    """The result of a feature suggester.

    Attributes:
        task: ``"pull"``, ``"scoop"`` or ``"reach"``.
        source_tool: Name of the source tool.
        suggester: Who made it: ``"offline"`` or ``"vlm:<model>"``.
        candidates: The ranked candidates (12 for the VLM).
        final: Names of the selected features, best first (6 for the VLM).
        edit_requests: One edit request per selected feature (where one was proposed).
        raw_replies: Raw text of every model reply, rejected ones included (empty offline).
        uses_model: A model produced it (False for the offline suggester).
        notes: Remarks a reader should see (e.g. fewer than 6 features got votes).
    """

    task: str
    source_tool: str
    suggester: str
    candidates: tuple[CandidateFeature, ...]
    final: tuple[str, ...]
    edit_requests: tuple[EditRequest, ...]
    raw_replies: tuple[str, ...] = ()
    uses_model: bool = False
    notes: tuple[str, ...] = ()

    def request_for(self, feature: str) -> EditRequest | None:
        """The edit request of a selected feature, or None."""
        key = normalise_feature_name(feature)
        return next((r for r in self.edit_requests if r.feature == key), None)

    @property
    def uneditable(self) -> tuple[EditRequest, ...]:
        """Edit requests the editor refused."""
        return tuple(r for r in self.edit_requests if r.editable is False)

    @property
    def uneditable_rate(self) -> float | None:
        """Fraction of checked edit requests the editor refused (None if none was checked)."""
        checked = [r for r in self.edit_requests if r.editable is not None]
        if not checked:
            return None
        return sum(1 for r in checked if r.editable is False) / len(checked)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict of everything, raw replies included."""
        return {"task": self.task, "source_tool": self.source_tool, "suggester": self.suggester,
                "uses_model": self.uses_model,
                "candidates": [c.to_json() for c in self.candidates],
                "final": list(self.final),
                "edit_requests": [r.to_json() for r in self.edit_requests],
                "uneditable_rate": self.uneditable_rate,
                "notes": list(self.notes), "raw_replies": list(self.raw_replies)}


class FeatureSuggester(abc.ABC):
    """Proposes the features of a source tool that may decide a task."""

    @property
    @abc.abstractmethod
    def name(self) -> str:
        """The suggester's name, stamped into every :class:`Suggestion` (e.g. ``"offline"``)."""

    @abc.abstractmethod
    def suggest(self, task: str, source_tool: Any, image: bytes | None = None) -> Suggestion:
        """Suggest features.

        Args:
            task: ``"pull"``, ``"scoop"``, ``"reach"`` or their env ids.
            source_tool: The source :class:`~toolanalogy_envs.Tool` or its registered name.
            image: A PNG of the task scene with the source tool; suggesters that need one
                render it when None, the others ignore it.
        """


def check_editable(tool: Any, feature: str, part: str | None,
                   operation: str) -> tuple[bool | None, str | None]:
    """Ask the editor whether it can realise a request on ``tool``.

    Returns:
        ``(True, None)`` when it can, ``(False, message)`` when it refuses, and
        ``(None, why)`` when the editor is not available.
    """
    try:
        from toolanalogy_reasoner.editing import EditError, feature_from_request
    except ImportError as exc:  # the editor is optional for the suggester
        return None, f"editor not importable: {exc}"
    request: Mapping[str, object] = {"part": part, "edit": operation, "name": feature}
    try:
        feature_from_request(tool, request)
    except EditError as exc:
        return False, str(exc)
    return True, None
