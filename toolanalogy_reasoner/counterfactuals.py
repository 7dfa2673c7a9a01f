"""Counterfactual tools: the source tool edited along each suggested feature, one at a time.

For every feature a suggester proposes, the semantic editor builds the feature (its part, its
operation and its documented physical range) and makes ``n_values`` edited copies of the
source tool spread over the feature's slider range. Geometric edits change the part tree (the
keypoints ride with their parts); mass edits go through :meth:`toolanalogy_envs.Tool.with_mass`,
so they act in the simulator only, as the paper's physical edits do.

Slider values
-------------
The default ``n_values = 10`` sliders are ``-1.0, -0.8, ..., -0.2, +0.2, ..., +1.0``: five on
each side of the source, with both ends of the range included. The slider maps piecewise
linearly onto the physical range (``-1 -> lo``, ``0 -> source``, ``+1 -> hi``), so each side
of the source is sampled evenly however asymmetric the range is. The source tool itself
(slider 0) is not one of the ten: it is the shared reference every feature's curve passes
through, run once (see :attr:`CounterfactualSet.source`).

What cannot be edited
---------------------
A feature is *uneditable* when the editor refuses its request (no such part, an operation the
part's shape cannot do, a name without a request) or when it cannot realise any of its values.
A single value it cannot realise (the edited tool would be invalid, or its measured value is
off the requested one by more than ``tolerance`` of the half-range) is dropped and listed in
:attr:`FeatureEdits.refused`. :attr:`CounterfactualSet.uneditable_rate` is the fraction of
suggested features that were uneditable (the paper reports 14% for ParSEL).

Example::

    from toolanalogy_reasoner.suggest import OfflineSuggester
    from toolanalogy_reasoner.counterfactuals import generate_counterfactuals

    suggestion = OfflineSuggester().suggest("pull", "hockey_stick")
    cfs = generate_counterfactuals("hockey_stick", suggestion)
    print(cfs.n_tools, cfs.uneditable_rate)   # 70 0.0
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.editing import EditError, edit, feature_from_request, features_for
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.suggest.base import resolve_tool

__all__ = [
    "DEFAULT_N_VALUES",
    "Counterfactual",
    "CounterfactualSet",
    "FeatureEdits",
    "UneditableFeature",
    "default_sliders",
    "generate_counterfactuals",
    "make_counterfactual",
]

DEFAULT_N_VALUES = 10  # edit values per feature (the paper's 10)
_TOLERANCE = 0.05  # fraction of the half-range a realised edit may be off its target


class CounterfactualError(ReasonerError, ValueError):
    """Counterfactual generation was called wrongly (bad n_values, sliders or inputs)."""


def default_sliders(n_values: int = DEFAULT_N_VALUES) -> tuple[float, ...]:
    """``n_values`` sliders in [-1, 1] spread evenly over the range, the source (0) excluded.

    The sliders are ``linspace(-1, 1, n_values + 1)`` without the point nearest 0. For an even
    ``n_values`` that point is 0 itself, so half the values lie below the source and half above
    it, both ends of the range included (10 -> -1.0, -0.8, ..., -0.2, +0.2, ..., +1.0).

    Raises:
        CounterfactualError: ``n_values`` < 2.
    """
    if isinstance(n_values, bool) or not isinstance(n_values, int) or n_values < 2:
        raise CounterfactualError(f"n_values must be an integer >= 2, got {n_values!r}")
    grid = np.linspace(-1.0, 1.0, n_values + 1)
    grid = np.delete(grid, int(np.argmin(np.abs(grid))))
    return tuple(float(round(s, 12)) for s in grid)


@dataclasses.dataclass(frozen=True)
class Counterfactual:
    """One edited tool.

    Attributes:
        feature: Name of the edited feature (``"source"`` for the unedited reference).
        slider: Slider in [-1, 1] (0 for the source).
        value: The feature's requested physical value [unit].
        measured: The value ``Feature.measure`` reads back from the edited tool [unit].
        tool: The edited :class:`~toolanalogy_envs.Tool`.
        role: ``"sweep"`` (one of the ``n_values``), ``"refine"`` (a later boundary
            refinement), ``"joint"`` (a joint-grid setting), ``"space"`` (a space-filling
            design point), ``"active"`` (an active sample) or ``"source"``.
        sliders: Every slider of the edit, ``{feature: slider}`` (several for joint settings).
    """

    feature: str
    slider: float
    value: float
    measured: float
    tool: Any
    role: str = "sweep"
    sliders: Mapping[str, float] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready description (the tool by name and content hash)."""
        return {"feature": self.feature, "slider": self.slider, "value": self.value,
                "measured": self.measured, "role": self.role, "sliders": dict(self.sliders),
                "tool": self.tool.name, "tool_hash": self.tool.content_hash}


@dataclasses.dataclass(frozen=True)
class FeatureEdits:
    """The counterfactuals of one feature.

    Attributes:
        feature: The editor's :class:`~toolanalogy_reasoner.editing.Feature`.
        suggested_as: The name the suggester gave (may differ from ``feature.name`` when the
            editor mapped the request onto a table feature).
        counterfactuals: The edited tools, by slider.
        refused: ``(slider, reason)`` for values the editor could not realise.
    """

    feature: Any
    suggested_as: str
    counterfactuals: tuple[Counterfactual, ...]
    refused: tuple[tuple[float, str], ...] = ()

    @property
    def name(self) -> str:
        """The feature's name."""
        return str(self.feature.name)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"name": self.name, "suggested_as": self.suggested_as,
                "feature": self.feature.to_json(),
                "counterfactuals": [c.to_json() for c in self.counterfactuals],
                "refused": [[s, r] for s, r in self.refused]}


@dataclasses.dataclass(frozen=True)
class UneditableFeature:
    """A suggested feature the editor could not realise.

    Attributes:
        name: The suggested name.
        part: The part the request named (None for whole-tool requests or none given).
        operation: The requested operation (None when no request was proposed).
        reason: The editor's message.
    """

    name: str
    part: str | None
    operation: str | None
    reason: str

    def to_json(self) -> dict[str, Any]:
        """JSON-ready description."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CounterfactualSet:
    """Every one-feature-at-a-time counterfactual of a source tool.

    Attributes:
        task: Task name (``"pull"``, ``"scoop"``, ``"reach"``).
        source: The unedited source tool as a :class:`Counterfactual` (role ``"source"``).
        suggester: Name of the suggester whose features were edited.
        features: The editable features with their edited tools, in suggestion order.
        uneditable: The suggested features the editor refused.
        sliders: The slider values used for every feature.
        seconds: Wall time of the generation [s].
    """

    task: str
    source: Counterfactual
    suggester: str
    features: tuple[FeatureEdits, ...]
    uneditable: tuple[UneditableFeature, ...]
    sliders: tuple[float, ...]
    seconds: float = 0.0

    @property
    def source_tool(self) -> Any:
        """The unedited source tool."""
        return self.source.tool

    @property
    def n_suggested(self) -> int:
        """Features the suggester proposed (editable or not)."""
        return len(self.features) + len(self.uneditable)

    @property
    def uneditable_rate(self) -> float:
        """Fraction of suggested features the editor could not realise (0 when none)."""
        return len(self.uneditable) / self.n_suggested if self.n_suggested else 0.0

    @property
    def n_tools(self) -> int:
        """Edited tools over all features (the source not counted)."""
        return sum(len(f.counterfactuals) for f in self.features)

    @property
    def n_refused_values(self) -> int:
        """Edit values the editor could not realise on editable features."""
        return sum(len(f.refused) for f in self.features)

    def feature(self, name: str) -> FeatureEdits:
        """The edits of one feature by name.

        Raises:
            CounterfactualError: Unknown name (the message lists the known ones).
        """
        for edits in self.features:
            if edits.name == name:
                return edits
        raise CounterfactualError(f"no counterfactuals for feature {name!r}; features are: "
                                  f"{', '.join(f.name for f in self.features)}")

    def tools(self) -> list[Any]:
        """The source tool followed by every edited tool (each once, by content hash)."""
        out, seen = [], set()
        for cf in (self.source, *(c for f in self.features for c in f.counterfactuals)):
            if cf.tool.content_hash not in seen:
                seen.add(cf.tool.content_hash)
                out.append(cf.tool)
        return out

    def to_json(self) -> dict[str, Any]:
        """JSON-ready summary: counts, the uneditable features and every counterfactual."""
        return {"task": self.task, "source_tool": self.source_tool.name,
                "suggester": self.suggester, "sliders": list(self.sliders),
                "n_suggested": self.n_suggested, "n_editable": len(self.features),
                "n_tools": self.n_tools, "n_refused_values": self.n_refused_values,
                "uneditable_rate": self.uneditable_rate,
                "uneditable": [u.to_json() for u in self.uneditable],
                "features": [f.to_json() for f in self.features], "seconds": self.seconds}


# ----------------------------------------------------------------------------- building
def make_counterfactual(source_tool: Any, sliders: Mapping[Any, float], *,
                        features: Mapping[str, Any], role: str,
                        tolerance: float = _TOLERANCE) -> Counterfactual:
    """Edit ``source_tool`` with several features and check every realised value.

    Args:
        source_tool: The tool to edit.
        sliders: ``{feature name: slider}``; names are looked up in ``features``.
        features: ``{name: Feature}`` bound to ``source_tool``.
        role: The counterfactual's role (see :class:`Counterfactual`).
        tolerance: Largest allowed gap between the measured and the requested value, as a
            fraction of the feature's half-range on the requested side.

    Returns:
        The counterfactual; for one feature ``feature``/``slider``/``value`` describe it, for
        several ``feature`` is ``"+"``-joined and ``value`` is NaN (see ``sliders``).

    Raises:
        EditError: The editor cannot realise the setting, or a value lands off target.
    """
    items = {features[n]: float(s) for n, s in sliders.items()}
    tool = edit(source_tool, items)
    measured = {}
    for feat, slider in items.items():
        target = feat.value(slider)
        got = float(feat.measure(tool))
        span = abs((feat.hi if slider > 0 else feat.lo) - feat.source)
        if span > 0 and abs(got - target) > tolerance * span:
            raise EditError(f"feature {feat.name!r}: asked for {target:.4g} {feat.unit} at "
                            f"slider {slider:+.2f} but the edited tool measures {got:.4g}")
        measured[feat.name] = got
    if len(items) == 1:
        (feat, slider), = items.items()
        return Counterfactual(feat.name, slider, float(feat.value(slider)), measured[feat.name],
                              tool, role, {feat.name: slider})
    names = [f.name for f in items]
    return Counterfactual("+".join(names), math.nan, math.nan, math.nan, tool, role,
                          {f.name: s for f, s in items.items()})


def _feature_for_request(tool: Any, name: str, request: Any,
                         table: Mapping[str, Any]) -> Any:
    """The editor's feature for one suggested name (and its request, if any)."""
    if request is not None:
        if getattr(request, "editable", None) is False:
            raise EditError(request.problem or "the editor refused the request")
        return feature_from_request(tool, {"part": request.part, "edit": request.operation,
                                           "name": name})
    if name in table:
        return table[name]
    raise EditError(f"no edit request was proposed for {name!r} and it is not in the source "
                    f"tool's feature table ({', '.join(table) or 'none'})")


def generate_counterfactuals(
    source_tool: Any,
    suggestion: Any,
    *,
    n_values: int = DEFAULT_N_VALUES,
    sliders: Sequence[float] | None = None,
    features: Iterable[str] | None = None,
    tolerance: float = _TOLERANCE,
    task: str | None = None,
) -> CounterfactualSet:
    """Make ``n_values`` edited copies of the source tool for every suggested feature.

    Args:
        source_tool: The source :class:`~toolanalogy_envs.Tool` or its registered name.
        suggestion: A :class:`~toolanalogy_reasoner.suggest.Suggestion`; its ``final``
            features are edited, each through its edit request.
        n_values: Edit values per feature (see :func:`default_sliders`).
        sliders: Explicit slider values in [-1, 1] instead (0, the source, is skipped).
        features: Only these of the suggested features (default: all of ``final``).
        tolerance: See :func:`make_counterfactual`.
        task: Task name; default the suggestion's.

    Returns:
        The :class:`CounterfactualSet`, with the uneditable features and their rate.

    Raises:
        CounterfactualError: Bad ``n_values`` or ``sliders``, or a feature name that was not
            suggested.
    """
    start = time.perf_counter()
    tool = resolve_tool(source_tool, task or suggestion.task)
    if sliders is None:
        values = default_sliders(n_values)
    else:
        values = tuple(float(s) for s in sliders if abs(float(s)) > 1e-12)
        bad = [s for s in values if not (math.isfinite(s) and -1.0 <= s <= 1.0)]
        if bad or not values:
            raise CounterfactualError(f"sliders must be finite numbers in [-1, 1] other than 0, "
                                      f"got {list(sliders)!r}")
    names = list(suggestion.final)
    if features is not None:
        wanted = list(features)
        unknown = [n for n in wanted if n not in names]
        if unknown:
            raise CounterfactualError(f"features {unknown} were not suggested; suggested: "
                                      f"{', '.join(names)}")
        names = wanted
    try:
        table = features_for(tool)
    except EditError:
        table = {}

    edits: list[FeatureEdits] = []
    uneditable: list[UneditableFeature] = []
    seen: set[str] = set()
    for name in names:
        request = suggestion.request_for(name)
        part = getattr(request, "part", None)
        operation = getattr(request, "operation", None)
        try:
            feature = _feature_for_request(tool, name, request, table)
        except EditError as exc:
            uneditable.append(UneditableFeature(name, part, operation, str(exc)))
            continue
        if feature.name in seen:  # two suggestions mapped onto one editor feature
            continue
        seen.add(feature.name)
        made, refused = [], []
        lookup = {feature.name: feature}
        for slider in values:
            try:
                made.append(make_counterfactual(tool, {feature.name: slider}, features=lookup,
                                                role="sweep", tolerance=tolerance))
            except (EditError, ReasonerError) as exc:
                refused.append((slider, str(exc)))
        if not made:
            reason = refused[0][1] if refused else "no values to edit"
            uneditable.append(UneditableFeature(name, part, operation,
                                                f"none of its {len(values)} values could be "
                                                f"realised: {reason}"))
            continue
        edits.append(FeatureEdits(feature, name, tuple(made), tuple(refused)))
    source = Counterfactual("source", 0.0, math.nan, math.nan, tool, "source", {})
    return CounterfactualSet(task=task or suggestion.task, source=source,
                             suggester=suggestion.suggester, features=tuple(edits),
                             uneditable=tuple(uneditable), sliders=values,
                             seconds=time.perf_counter() - start)
