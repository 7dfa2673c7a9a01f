"""Feature tables of the source tools, and the grammar that maps edit requests to programs.

Each source tool has a :class:`ToolProgram`: its features (with the paper's names), each a
:class:`FeatureSpec` naming the part, the operation and the documented physical range, plus
the :class:`~toolanalogy_reasoner.editing.grammar.Constraints` its edits keep. The tables are
plain data: when a source tool's parts or dimensions change, update one line here.

A *request* (what a feature suggester proposes) is a mapping such as
``{"part": "blade", "edit": "scale_length"}``. :func:`parse_request` resolves its operation from
the grammar (:data:`EDIT_SYNONYMS`, or keywords of a free-text ``"edit_request"``) and its part
from the tool's part names.

Source feature table (s = -1 / 0 / +1 give lo / source / hi):

=============================== ====== =================== ========================= =====
feature                         part   operation           range [lo, hi]            unit
=============================== ====== =================== ========================= =====
hockey_stick.shaft_length       shaft  scale_length        [0.10, 0.80]              m
hockey_stick.shaft_diameter     shaft  scale_cross_section [0.008, 0.10]             m
hockey_stick.blade_length       blade  scale_length        [0.04, 0.40]              m
hockey_stick.blade_shaft_angle  blade  rotate              [0.35, pi]                rad
hockey_stick.blade_thickness    blade  scale_thickness     [0.004, 0.04]             m
hockey_stick.blade_width        blade  scale_width         [0.015, 0.10]             m
hockey_stick.mass               -      mass                [0.05, 6.0]               kg
wooden_spoon.handle_length      handle scale_length        [0.06, 0.40]              m
wooden_spoon.handle_cross_section_thickness
                                handle scale_cross_section [0.004, 0.06]             m
wooden_spoon.handle_to_head_angle
                                head   rotate              [2.0, pi]                 rad
wooden_spoon.head_bowl_curvature head  bowl_depth          [0.0, 0.04]               m
wooden_spoon.head_length        head   scale_length        [0.03, 0.15]              m
wooden_spoon.head_width         head   scale_width         [0.02, 0.10]              m
wooden_spoon.mass               -      mass                [0.01, 4.0]               kg
step_box.footprint_width        box    footprint_width     [0.15, 0.80]              m
step_box.footprint_depth        box    footprint_depth     [0.15, 0.80]              m
step_box.overall_height         box    height              [0.03, 0.50]              m
step_box.top_surface_area       box    top_area            [0.03, 0.48]              m^2
step_box.center_of_mass         box    center_of_mass      80% of the reachable span m
                                                           (0.069-0.131 for 20 cm)
step_box.mass                   -      mass                [0.3, 30.0]               kg
=============================== ====== =================== ========================= =====
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from toolanalogy_envs.assembly import Capsule
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.features import Feature
from toolanalogy_reasoner.editing.grammar import (
    OPERATIONS,
    Constraints,
    EditError,
    check_operation,
    supported_operations,
)
from toolanalogy_reasoner.editing.measure import _section_axes, measure_operation
from toolanalogy_reasoner.editing.realise import shell_com_range

__all__ = [
    "DEFAULT_RANGES",
    "EDIT_SYNONYMS",
    "SOURCE_PROGRAMS",
    "FeatureSpec",
    "ToolProgram",
    "bind_spec",
    "parse_request",
    "program_for",
]


@dataclasses.dataclass(frozen=True)
class FeatureSpec:
    """One row of a feature table.

    Exactly one range rule applies: ``lo``/``hi`` (absolute, in the feature's unit), ``scale``
    (factors of the source value), ``delta`` (offsets from it), or ``reach`` (a fraction of
    the span a ``center_of_mass`` edit can reach on each side of the source).

    Attributes:
        name: Feature name, e.g. ``"shaft_length"``.
        part: The part edited (None for ``mass``).
        operation: A grammar operation (see :data:`~toolanalogy_reasoner.editing.OPERATIONS`).
        lo, hi: Absolute range [unit].
        scale: ``(f_lo, f_hi)``: range = factors times the source value.
        delta: ``(d_lo, d_hi)``: range = source value plus offsets [unit].
        reach: Fraction (0, 1] of the reachable span, for ``center_of_mass``.
        description: One line: what the edit changes and what it keeps.
        hinge: Fallback bend axis (3,) in the parent frame for ``rotate``.
    """

    name: str
    part: str | None
    operation: str
    lo: float | None = None
    hi: float | None = None
    scale: tuple[float, float] | None = None
    delta: tuple[float, float] | None = None
    reach: float | None = None
    description: str = ""
    hinge: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class ToolProgram:
    """A source tool's feature table and the constraints every edit of it keeps."""

    features: tuple[FeatureSpec, ...]
    constraints: Constraints = Constraints()

    def names(self) -> list[str]:
        """Feature names in table order."""
        return [f.name for f in self.features]


_PI = math.pi

SOURCE_PROGRAMS: dict[str, ToolProgram] = {
    "hockey_stick": ToolProgram(
        constraints=Constraints(level=(("blade", "shaft"),)),
        features=(
            FeatureSpec("shaft_length", "shaft", "scale_length", lo=0.10, hi=0.80,
                        description="shaft length; the blade rides on the shaft's far end"),
            FeatureSpec("shaft_diameter", "shaft", "scale_cross_section", lo=0.008, hi=0.10,
                        description="shaft diameter; the blade stays level with its underside"),
            FeatureSpec("blade_length", "blade", "scale_length", lo=0.04, hi=0.40,
                        description="blade length from the heel"),
            FeatureSpec("blade_shaft_angle", "blade", "rotate", lo=0.35, hi=_PI,
                        description="angle between shaft and blade about the heel (pi = "
                                    "straight)"),
            FeatureSpec("blade_thickness", "blade", "scale_thickness", lo=0.004, hi=0.04,
                        description="blade thickness (its thinnest dimension)"),
            FeatureSpec("blade_width", "blade", "scale_width", lo=0.015, hi=0.10,
                        description="blade width (its height as it stands on edge), growing "
                                    "upwards from the table"),
            FeatureSpec("mass", None, "mass", lo=0.05, hi=6.0, description="total mass"),
        ),
    ),
    "wooden_spoon": ToolProgram(
        features=(
            FeatureSpec("handle_length", "handle", "scale_length", lo=0.06, hi=0.40,
                        description="handle length; the head rides on the handle's end"),
            FeatureSpec("handle_cross_section_thickness", "handle", "scale_cross_section",
                        lo=0.004, hi=0.06,
                        description="handle cross-section scaled uniformly; measured as its "
                                    "thickness (the thinner side)"),
            FeatureSpec("handle_to_head_angle", "head", "rotate", lo=2.0, hi=_PI,
                        hinge=(0.0, 1.0, 0.0),
                        description="angle between handle and head about the neck (pi = in "
                                    "line); bends in the spoon's vertical plane"),
            FeatureSpec("head_bowl_curvature", "head", "bowl_depth", lo=0.0, hi=0.04,
                        description="bowl depth from rim to bottom (0 = flat)"),
            FeatureSpec("head_length", "head", "scale_length", lo=0.03, hi=0.15,
                        description="head length from the neck to the tip"),
            FeatureSpec("head_width", "head", "scale_width", lo=0.02, hi=0.10,
                        description="head width across the bowl"),
            FeatureSpec("mass", None, "mass", lo=0.01, hi=4.0, description="total mass"),
        ),
    ),
    "step_box": ToolProgram(
        constraints=Constraints(keep_floor=True, keep_centre=True),
        features=(
            FeatureSpec("footprint_width", "box", "footprint_width", lo=0.15, hi=0.80,
                        description="extent across the gap (tool y), centred"),
            FeatureSpec("footprint_depth", "box", "footprint_depth", lo=0.15, hi=0.80,
                        description="extent towards the shelf (tool x), centred"),
            FeatureSpec("overall_height", "box", "height", lo=0.03, hi=0.50,
                        description="height; the box grows upwards from the floor"),
            FeatureSpec("top_surface_area", "box", "top_area", lo=0.03, hi=0.48,
                        description="top area, width and depth scaled by the same factor"),
            FeatureSpec("center_of_mass", "box", "center_of_mass", reach=0.8,
                        description="centre-of-mass height above the floor, moved by making "
                                    "the box a closed shell with a thick floor or lid; the "
                                    "outside is unchanged"),
            FeatureSpec("mass", None, "mass", lo=0.3, hi=30.0, description="total mass"),
        ),
    ),
}

#: Default ranges of features built from requests, as factors of the source value (``scale``),
#: offsets from it (``delta``), or a ``reach`` fraction. Angles are clipped to [0.1, pi], bowl
#: depths to >= 0, and a Capsule's range stops where it would get shorter than its diameter.
DEFAULT_RANGES: dict[str, dict[str, Any]] = {
    "scale_length": {"scale": (0.3, 2.0)},
    "scale_cross_section": {"scale": (0.4, 2.5)},
    "scale_thickness": {"scale": (0.4, 2.5)},
    "scale_width": {"scale": (0.4, 2.5)},
    "rotate": {"delta": (-1.2, 1.2)},
    "bowl_depth": {"delta": (-0.02, 0.02)},
    "footprint_width": {"scale": (0.4, 2.0)},
    "footprint_depth": {"scale": (0.4, 2.0)},
    "height": {"scale": (0.3, 2.5)},
    "top_area": {"scale": (0.25, 3.0)},
    "center_of_mass": {"reach": 0.8},
    "mass": {"scale": (0.2, 10.0)},
}

#: Words a request may use for each grammar operation (lower case, spaces or underscores).
EDIT_SYNONYMS: dict[str, tuple[str, ...]] = {
    "scale_length": ("scale_length", "length", "lengthen", "shorten", "elongate", "stretch",
                     "extend", "scale_along_axis"),
    "scale_cross_section": ("scale_cross_section", "cross_section", "diameter", "scale_diameter",
                            "girth", "radius", "cross_section_thickness",
                            "scale_cross_section_thickness"),
    "scale_thickness": ("scale_thickness", "thickness", "thicken", "thin"),
    "scale_width": ("scale_width", "width", "widen", "narrow", "broaden"),
    "rotate": ("rotate", "angle", "bend", "tilt", "rotate_about_attachment", "change_angle"),
    "bowl_depth": ("bowl_depth", "curvature", "bowl_curvature", "depth", "concavity",
                   "deepen"),
    "footprint_width": ("footprint_width",),
    "footprint_depth": ("footprint_depth",),
    "height": ("height", "overall_height", "taller", "shorter_height"),
    "top_area": ("top_area", "top_surface_area", "surface_area"),
    "center_of_mass": ("center_of_mass", "centre_of_mass", "com", "shift_mass",
                       "mass_distribution"),
    "mass": ("mass", "weight", "heavier", "lighter", "scale_mass"),
}

# Keywords of free-text requests, tried in order (the first operation whose pattern matches).
_TEXT_PATTERNS: tuple[tuple[str, str], ...] = (
    ("center_of_mass", r"cent(er|re) of (mass|gravity)|mass distribution|ballast"),
    ("mass", r"\b(mass|weight|heavier|lighter)\b"),
    ("top_area", r"\b(top|surface) (surface )?area\b"),
    ("footprint_width", r"footprint width|wider footprint"),
    ("footprint_depth", r"footprint depth|deeper footprint"),
    ("bowl_depth", r"\b(bowl|curvature|concav|deeper bowl|depth of the (bowl|head))"),
    ("rotate", r"\b(angle|rotat|bend|tilt)"),
    ("scale_cross_section", r"\b(diameter|cross[- ]section|girth|radius)"),
    ("scale_thickness", r"\b(thick|thin)"),
    ("scale_width", r"\b(width|wide|narrow)"),
    ("scale_length", r"\b(length|long|short|elongat|stretch|extend)"),
    ("height", r"\b(height|tall)"),
)


def program_for(tool: Tool) -> ToolProgram | None:
    """The feature table of a source tool (or of a tool edited from one), else None."""
    base = tool.name.split("[", 1)[0]
    return SOURCE_PROGRAMS.get(base)


def _resolve_range(tool: Tool, operation: str, part: str | None, source: float,
                   rule: Mapping[str, Any]) -> tuple[float, float]:
    if rule.get("lo") is not None and rule.get("hi") is not None:
        return float(rule["lo"]), float(rule["hi"])
    if rule.get("scale") is not None:
        f_lo, f_hi = rule["scale"]
        lo, hi = source * float(f_lo), source * float(f_hi)
    elif rule.get("delta") is not None:
        d_lo, d_hi = rule["delta"]
        lo, hi = source + float(d_lo), source + float(d_hi)
    elif rule.get("reach") is not None:
        if operation != "center_of_mass" or part is None:
            raise EditError("a 'reach' range applies to center_of_mass features only")
        c_lo, c_hi = shell_com_range(tool, part)
        frac = float(rule["reach"])
        lo, hi = source - frac * (source - c_lo), source + frac * (c_hi - source)
    else:
        raise EditError(f"feature on {part!r} ({operation}) has no range rule; give lo/hi, "
                        "scale, delta or reach")
    if operation == "rotate":
        lo, hi = max(lo, 0.1), min(hi, math.pi)
    shape = tool.assembly.parts[part].shape if tool.assembly and part in tool.assembly.parts \
        else None
    if isinstance(shape, Capsule):  # a capsule stays longer than its diameter
        if operation == "scale_length":
            lo = max(lo, 2 * shape.radius * 1.01)
        elif operation in ("scale_cross_section", "scale_thickness", "scale_width"):
            hi = min(hi, shape.length / 1.01)
    if operation == "bowl_depth":
        lo = max(lo, 0.0)
    if source == 0.0 and operation != "rotate" and hi <= lo:
        hi = lo + 0.02  # a zero source (a flat head): give it room to grow
    return lo, hi


def bind_spec(tool: Tool, spec: FeatureSpec, constraints: Constraints | None = None) -> Feature:
    """Bind a table row to a tool: measure the source value and resolve the range."""
    rule = {"lo": spec.lo, "hi": spec.hi, "scale": spec.scale, "delta": spec.delta,
            "reach": spec.reach}
    check_operation(tool, spec.operation, spec.part)
    axis = _axis_for(tool, spec.operation, spec.part)
    source = measure_operation(tool, spec.operation, spec.part, axis)
    lo, hi = _resolve_range(tool, spec.operation, spec.part, source, rule)
    unit, kind = OPERATIONS[spec.operation]
    return Feature(name=spec.name, operation=spec.operation, part=spec.part, lo=lo,
                   source=source, hi=hi, unit=unit, kind=kind, description=spec.description,
                   axis=axis, hinge=spec.hinge, constraints=constraints or Constraints())


def _axis_for(tool: Tool, operation: str, part: str | None) -> int | None:
    if operation not in ("scale_thickness", "scale_width") or part is None:
        return None
    assert tool.assembly is not None
    thickness_axis, width_axis = _section_axes(tool.assembly.parts[part].shape)
    return thickness_axis if operation == "scale_thickness" else width_axis


# ----------------------------------------------------------------------------- requests
def _normalise(word: str) -> str:
    return re.sub(r"[\s\-]+", "_", word.strip().lower())


def _operation_from_word(word: str) -> str | None:
    key = _normalise(word)
    for operation, words in EDIT_SYNONYMS.items():
        if key in words:
            return operation
    return None


def _operation_from_text(text: str) -> str | None:
    lowered = text.lower()
    for operation, pattern in _TEXT_PATTERNS:
        if re.search(pattern, lowered):
            return operation
    return None


def _resolve_part(tool: Tool, requested: object, operation: str) -> str | None:
    if operation == "mass":
        return None
    if tool.assembly is None and OPERATIONS[operation][1] == "geometric":
        check_operation(tool, operation, None)  # raises: no part tree, segment first
    parts = list(tool.assembly.parts) if tool.assembly is not None else list(tool.parts)
    if requested is None or requested == "" or _normalise(str(requested)) in ("object", "tool"):
        if operation in ("footprint_width", "footprint_depth", "height", "top_area",
                         "center_of_mass") and tool.assembly is not None:
            return tool.assembly.root
        raise EditError(f"the request names no part for {operation!r}; name one of the tool's "
                        f"parts: {', '.join(parts)}")
    name = _normalise(str(requested))
    if name in parts:
        return name
    # Part names from a segmenter or a VLM often carry the object's name ("hockeystick_blade").
    matches = [p for p in parts if re.search(rf"(^|_){re.escape(p)}($|_)", name)]
    if len(matches) == 1:
        return matches[0]
    raise EditError(f"tool {tool.name!r} has no part {requested!r}; its parts are: "
                    f"{', '.join(parts)}")


def parse_request(tool: Tool, request: Mapping[str, Any] | str) -> dict[str, Any]:
    """Resolve a request into ``{name, part, operation, range?, hinge?}``, or raise EditError.

    Args:
        tool: The tool the request is for.
        request: A mapping with ``"part"`` and either ``"edit"`` (a grammar operation or a
            synonym from :data:`EDIT_SYNONYMS`) or ``"edit_request"`` (free text, matched by
            keywords); optionally ``"name"``, ``"range"`` ([lo, hi] in the feature's unit) and
            ``"hinge"``. A string ``"part.edit"`` is accepted too.
    """
    if isinstance(request, str):
        part_word, _, edit_word = request.partition(".")
        request = {"part": part_word, "edit": edit_word} if edit_word else {"edit": part_word}
    if not isinstance(request, Mapping):
        raise EditError(f"a request must be a mapping like {{'part': 'blade', 'edit': "
                        f"'scale_length'}}, got {type(request).__name__}")
    edit_word = request.get("edit", request.get("operation"))
    if edit_word is not None:
        operation = _operation_from_word(str(edit_word))
        if operation is None:
            raise EditError(f"unknown edit {edit_word!r}; valid edits are: "
                            f"{', '.join(OPERATIONS)} (or their synonyms)")
    elif request.get("edit_request") is not None:
        operation = _operation_from_text(str(request["edit_request"]))
        if operation is None:
            raise EditError(f"cannot map the edit request {request['edit_request']!r} to an "
                            f"operation; the editor supports: {', '.join(OPERATIONS)}")
    else:
        raise EditError("a request needs 'edit' (an operation) or 'edit_request' (text); "
                        f"valid operations are: {', '.join(OPERATIONS)}")
    part = _resolve_part(tool, request.get("part"), operation)
    out: dict[str, Any] = {"operation": operation, "part": part}
    if request.get("name"):
        out["name"] = _normalise(str(request["name"]))
    if request.get("range") is not None:
        rng = request["range"]
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            raise EditError(f"range must be [lo, hi], got {rng!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise EditError(f"range {rng!r} is not finite; give finite [lo, hi]")
        out["range"] = (lo, hi)
    if request.get("hinge") is not None:
        out["hinge"] = tuple(float(v) for v in request["hinge"])
    if part is not None and tool.assembly is not None:
        node = tool.assembly.parts[part]
        valid = supported_operations(node.shape, node.parent is not None)
        if operation not in valid:
            raise EditError(f"part {part!r} of {tool.name!r} is a {type(node.shape).__name__}, "
                            f"which cannot do {operation!r}; operations it supports: "
                            f"{', '.join(valid)}")
    return out


def default_name(tool: Tool, operation: str, part: str | None) -> str:
    """The generic name of a feature: ``<part>_<quantity>`` or the whole-tool quantity."""
    whole = {"footprint_width": "footprint_width", "footprint_depth": "footprint_depth",
             "height": "overall_height", "top_area": "top_surface_area",
             "center_of_mass": "center_of_mass", "mass": "mass"}
    if operation in whole:
        return whole[operation]
    suffix = {"scale_length": "length", "scale_cross_section": "cross_section",
              "scale_thickness": "thickness", "scale_width": "width", "bowl_depth": "bowl_depth",
              "rotate": "angle"}[operation]
    if operation == "rotate" and tool.assembly is not None and part is not None:
        parent = tool.assembly.parts[part].parent
        return f"{parent}_to_{part}_angle"
    return f"{part}_{suffix}"


def spec_from_request(tool: Tool, parsed: Mapping[str, Any]) -> FeatureSpec:
    """A table row for a parsed request: the tool's own row when one matches, else a default."""
    operation, part = str(parsed["operation"]), parsed["part"]
    program = program_for(tool)
    if program is not None and "range" not in parsed:
        for spec in program.features:
            if spec.operation == operation and spec.part == part:
                return spec
    rule: dict[str, Any] = dict(DEFAULT_RANGES[operation])
    if "range" in parsed:
        lo, hi = parsed["range"]
        rule = {"lo": lo, "hi": hi}
    name = str(parsed.get("name") or default_name(tool, operation, part))
    return FeatureSpec(name=name, part=part, operation=operation,
                       hinge=parsed.get("hinge", (0.0, 0.0, 1.0)),
                       description=f"{operation} of {part or 'the tool'} (from a request)",
                       **rule)


def generic_specs(tool: Tool) -> list[FeatureSpec]:
    """Every feature the grammar allows on the tool's part tree, with default ranges.

    Lengths, cross-sections, thickness and width of every part, the angle of every child to
    its parent, bowl depths, the root's footprint, height, top area and centre of mass (for a
    single Box), and the mass. This is what an offline suggester proposes from.
    """
    specs: list[FeatureSpec] = []
    if tool.assembly is not None:
        for name, node in tool.assembly.parts.items():
            ops = supported_operations(node.shape, node.parent is not None)
            for operation in ("scale_length", "scale_cross_section", "scale_thickness",
                              "scale_width", "rotate", "bowl_depth"):
                if operation in ops:
                    specs.append(spec_from_request(tool, {"operation": operation, "part": name}))
        root = tool.assembly.root
        root_ops = supported_operations(tool.assembly.parts[root].shape, False)
        for operation in ("footprint_width", "footprint_depth", "height", "top_area",
                          "center_of_mass"):
            if operation in root_ops:
                specs.append(spec_from_request(tool, {"operation": operation, "part": root}))
    specs.append(spec_from_request(tool, {"operation": "mass", "part": None}))
    return specs
