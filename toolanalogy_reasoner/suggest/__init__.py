"""Feature suggesters: which features of the source tool might decide the task.

* :class:`OfflineSuggester` (``"offline"``, the default): deterministic, no model.
* :class:`VLMSuggester` (``"vlm:<model>"``): majority vote over 10 replies of a
  vision-language model at any OpenAI-compatible endpoint.

Both implement :class:`FeatureSuggester` and return a :class:`Suggestion` that names the
suggester that made it.

>>> from toolanalogy_reasoner.suggest import OfflineSuggester
>>> OfflineSuggester().suggest("pull", "hockey_stick").final[:3]     # doctest: +SKIP
('shaft_length', 'blade_shaft_angle', 'mass')
"""

from toolanalogy_reasoner.suggest.base import (
    CandidateFeature,
    EditRequest,
    FeatureSuggester,
    SuggestError,
    Suggestion,
    normalise_feature_name,
)
from toolanalogy_reasoner.suggest.offline import PRIORS, OfflineSuggester
from toolanalogy_reasoner.suggest.vlm import VLMSuggester, aggregate_votes, render_task_image

__all__ = [
    "PRIORS",
    "CandidateFeature",
    "EditRequest",
    "FeatureSuggester",
    "OfflineSuggester",
    "SuggestError",
    "Suggestion",
    "VLMSuggester",
    "aggregate_votes",
    "make_suggester",
    "normalise_feature_name",
    "render_task_image",
]


def make_suggester(kind: str = "offline", **kwargs: object) -> FeatureSuggester:
    """A suggester by name: ``"offline"`` (default) or ``"vlm"`` (endpoint from the environment).

    Raises:
        SuggestError: Unknown kind.
        EndpointNotConfiguredError: ``"vlm"`` without an endpoint configured.
    """
    if kind == "offline":
        return OfflineSuggester(**kwargs)  # type: ignore[arg-type]
    if kind == "vlm":
        return VLMSuggester(**kwargs)  # type: ignore[arg-type]
    raise SuggestError(f"unknown suggester {kind!r}; choose 'offline' or 'vlm'")
