"""The semantic editor's entry points: features of a tool, edits, requests and checks.

Example:
    >>> from toolanalogy_envs import make_tool
    >>> from toolanalogy_reasoner.editing import edit, features_for
    >>> stick = make_tool("hockey_stick")
    >>> feats = features_for(stick)
    >>> longer = edit(stick, {"shaft_length": 0.5, "mass": -1.0})
    >>> round(feats["shaft_length"].measure(longer), 3)   # halfway from 0.42 m to 0.80 m
    0.61
"""

from __future__ import annotations

import typing
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import trimesh

from toolanalogy_envs.objects import make_tool
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.features import (
    EditError,
    Feature,
    apply_features,
    check_slider,
)
from toolanalogy_reasoner.editing.programs import (
    SOURCE_PROGRAMS,
    bind_spec,
    generic_specs,
    parse_request,
    program_for,
    spec_from_request,
)
from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "EditabilityReport",
    "contact_gaps",
    "edit",
    "editability_report",
    "feature_from_request",
    "feature_table",
    "features_for",
    "generic_features",
]


def features_for(tool: Tool) -> dict[str, Feature]:
    """The named features of a source tool (or of a tool edited from one), bound to ``tool``.

    Returns:
        ``{name: Feature}`` in table order (see :mod:`~toolanalogy_reasoner.editing.programs`).

    Raises:
        EditError: ``tool`` is not a source tool with a feature table; the message lists the
            tables and points to :func:`generic_features` and :func:`feature_from_request`.
    """
    program = program_for(tool)
    if program is None:
        raise EditError(f"no feature table for tool {tool.name!r}; tables exist for: "
                        f"{', '.join(SOURCE_PROGRAMS)}. Use generic_features(tool) or "
                        "feature_from_request(tool, {'part': ..., 'edit': ...})")
    return {spec.name: bind_spec(tool, spec, program.constraints) for spec in program.features}


def generic_features(tool: Tool) -> dict[str, Feature]:
    """Every feature the edit grammar allows on ``tool``'s part tree, with default ranges.

    For a source tool the table's own features (and ranges) are used where they match.
    """
    program = program_for(tool)
    constraints = program.constraints if program is not None else None
    out: dict[str, Feature] = {}
    for spec in generic_specs(tool):
        try:
            feature = (bind_spec(tool, spec, constraints) if constraints is not None
                       else bind_spec(tool, spec))
        except EditError:
            continue  # e.g. a centre-of-mass edit a multi-part tool cannot do
        out.setdefault(feature.name, feature)
    return out


def feature_table(tool: Tool, names: Iterable[str]) -> dict[str, Feature]:
    """The features of ``tool`` that a model names: its feature table (:func:`features_for`),
    completed with :func:`generic_features` when the table lacks one of ``names`` (or the tool
    has no table)."""
    try:
        table = dict(features_for(tool))
    except ReasonerError:
        table = {}
    if any(n not in table for n in names):
        table = {**generic_features(tool), **table}
    return table


def feature_from_request(tool: Tool, request: Mapping[str, object] | str) -> Feature:
    """Build the feature a suggester asks for, e.g. ``{"part": "blade", "edit": "scale_length"}``.

    Args:
        tool: The tool to edit.
        request: See :func:`~toolanalogy_reasoner.editing.programs.parse_request`.

    Returns:
        The bound feature: the tool's own table feature when one edits the same part the same
        way (so ``{"part": "blade", "edit": "length"}`` on the hockey stick *is*
        ``blade_length``), else a new one with the default range of its operation.

    Raises:
        EditError: The part does not exist, the operation is unknown or the shape cannot do it,
            or the range is invalid. The message lists the valid choices.
    """
    parsed = parse_request(tool, request)
    spec = spec_from_request(tool, parsed)
    program = program_for(tool)
    if program is not None:
        return bind_spec(tool, spec, program.constraints)
    return bind_spec(tool, spec)


def _resolve(tool: Tool, key: str | Feature, table: Mapping[str, Feature] | None) -> Feature:
    if isinstance(key, Feature):
        return key
    if table is not None and key in table:
        return table[key]
    valid = list(table) if table is not None else []
    raise EditError(f"tool {tool.name!r} has no feature {key!r}; valid features are: "
                    f"{', '.join(valid) or '(none: pass Feature objects)'}")


def edit(
    tool: Tool,
    sliders: Mapping[str | Feature, float],
    *,
    features: Mapping[str, Feature] | Iterable[Feature] | None = None,
) -> Tool:
    """Apply several features at once; a new Tool named ``"<name>[feat=+0.50,...]"``.

    Args:
        tool: The tool to edit.
        sliders: ``{feature name or Feature: slider in [-1, 1]}``.
        features: Features to look names up in; default :func:`features_for` ``(tool)``, then
            :func:`generic_features` for tools without a table.

    Raises:
        EditError: An unknown feature name, a slider outside [-1, 1] or not finite, or an edit
            the tool's parts cannot realise.
    """
    if not isinstance(sliders, Mapping):
        raise EditError(f"sliders must be a mapping {{feature: slider}}, got "
                        f"{type(sliders).__name__}")
    table: Mapping[str, Feature] | None
    if features is None:
        needs_lookup = any(not isinstance(k, Feature) for k in sliders)
        if not needs_lookup:
            table = None
        elif program_for(tool) is not None:
            table = features_for(tool)
        else:
            table = generic_features(tool)
    elif isinstance(features, Mapping):
        table = features
    else:
        table = {f.name: f for f in features}
    items = []
    for key, slider in sliders.items():
        feature = _resolve(tool, key, table)
        items.append((feature, check_slider(feature.name, slider)))
    if not items:
        return tool
    return apply_features(tool, items)


# ----------------------------------------------------------------------------- checks
class EditabilityReport(typing.NamedTuple):
    """How many proposed features the editor can realise.

    Attributes:
        n_ok: Requests that became working features.
        n_refused: Requests the editor refused.
        rate: Refused fraction ``n_refused / (n_ok + n_refused)`` (the paper's "uneditable"
            rate, 14% for ParSEL); 0 for no requests.
        reasons: ``(request, message)`` for every refused request.
    """

    n_ok: int
    n_refused: int
    rate: float
    reasons: list[tuple[object, str]]


def editability_report(
    requests: Sequence[Mapping[str, object] | str],
    tool: Tool | None = None,
    *,
    dry_run: bool = True,
    tolerance: float = 0.05,
) -> EditabilityReport:
    """Try to turn each request into a feature and count the refusals.

    Args:
        requests: Requests as for :func:`feature_from_request`. A request may carry its own
            ``"tool"`` (a Tool or a registered name); otherwise ``tool`` is used.
        tool: The default tool.
        dry_run: Also apply each feature at sliders -1 and +1 and check that ``measure``
            lands within ``tolerance`` of the requested change; a feature that does not is
            refused (its edit cannot be realised as asked).
        tolerance: Relative tolerance of the dry run, as a fraction of each half-range.
    """
    n_ok, reasons = 0, []  # type: int, list[tuple[object, str]]
    for request in requests:
        target = tool
        if isinstance(request, Mapping) and request.get("tool") is not None:
            given = request["tool"]
            if isinstance(given, str):
                given = make_tool(given)
            if not isinstance(given, Tool):
                raise EditError(f"a request's 'tool' must be a Tool or a registered tool name, "
                                f"got {type(given).__name__}")
            target = given
            request = {k: v for k, v in request.items() if k != "tool"}
        if target is None:
            raise EditError("editability_report needs a tool: pass tool= or give each request "
                            "a 'tool'")
        try:
            feature = feature_from_request(target, request)
            if dry_run:
                _dry_run(target, feature, tolerance)
        except EditError as exc:
            reasons.append((request, str(exc)))
            continue
        n_ok += 1
    total = n_ok + len(reasons)
    return EditabilityReport(n_ok, len(reasons), len(reasons) / total if total else 0.0, reasons)


def _dry_run(tool: Tool, feature: Feature, tolerance: float) -> None:
    for slider in (-1.0, 1.0):
        target = feature.value(slider)
        span = abs(target - feature.source)
        if span == 0:
            continue
        measured = feature.measure(feature.apply(tool, slider))
        if abs(measured - target) > tolerance * span:
            raise EditError(f"feature {feature.name!r}: asked for {target:.4g} {feature.unit} at "
                            f"slider {slider:+g} but the edited shape measures {measured:.4g}")


def contact_gaps(tool: Tool, *, samples: int = 1500) -> dict[tuple[str, str], float]:
    """Gap [m] between every part and its parent (0 where they touch or overlap).

    The gap is the smallest distance from points on either surface (its vertices and
    ``samples`` deterministic surface samples) to the other mesh, counting points inside the
    other (watertight) mesh as 0.

    Returns:
        ``{(child, parent): gap}`` for every non-root part.
    """
    if tool.assembly is None:
        raise EditError(f"tool {tool.name!r} has no part tree; contact is defined between parts "
                        "and their parents")
    out = {}
    for name, node in tool.assembly.parts.items():
        if node.parent is None:
            continue
        child, parent = tool.parts[name], tool.parts[node.parent]
        out[(name, node.parent)] = min(_one_way_gap(child, parent, samples),
                                       _one_way_gap(parent, child, samples))
    return out


def _one_way_gap(source: trimesh.Trimesh, target: trimesh.Trimesh, samples: int) -> float:
    points, _ = trimesh.sample.sample_surface(source, samples, seed=0)
    points = np.vstack([np.asarray(source.vertices), points])
    if target.is_watertight and bool(np.any(target.contains(points))):
        return 0.0
    _, distance, _ = trimesh.proximity.closest_point(target, points)
    return float(distance.min())
