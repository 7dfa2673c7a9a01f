"""Edit programs on part trees: the operations, the :class:`Feature` type and the edit pipeline.

A :class:`Feature` is one named, documented axis of variation of a tool: an *operation* (from
the grammar in :data:`OPERATIONS`) on one part, a slider ``s in [-1, 1]`` mapped piecewise
linearly onto a physical range ``[lo, hi]`` around the source value (``s = -1 -> lo``,
``s = 0 -> source``, ``s = +1 -> hi``), and a :meth:`Feature.measure` that reads the physical
value back from the geometry of any tool (part world transforms, shape parameters, mesh
extents, the collision geometry's centre of mass), never from a stored slider.

Edits act on the tool's :class:`~toolanalogy_envs.assembly.Assembly`. Children hang from
normalised anchors on their parents and keypoints are anchored on parts, so after any edit the
children stay attached (a blade stays on the end of a longer shaft) and keypoints ride with
their parts, with no bookkeeping here. Two optional, per-tool *constraints* keep relations that
the source builders impose (see :class:`Constraints`): children whose underside stays level
with their parent's, and a floor that stays put.

The grammar (the operations and the shapes that take them) is in :mod:`.grammar`, the measures
in :mod:`.measure` and the realisation of each operation on a part tree in :mod:`.realise`;
this module holds the :class:`Feature` type and the edit pipeline, and re-exports the grammar's
public names.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import trimesh

from toolanalogy_envs.assembly import Assembly
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.grammar import (
    GEOMETRIC_OPERATIONS,
    OPERATIONS,
    PHYSICAL_OPERATIONS,
    Constraints,
    EditError,
    check_operation,
    check_slider,
    supported_operations,
)
from toolanalogy_reasoner.editing.measure import (
    _section_axes,
    _vec3,
    matrix_to_rpy,
    measure_operation,
    part_frames,
    whole_tool_measure,
)
from toolanalogy_reasoner.editing.realise import (
    _apply_constraints,
    _realise,
    _whole_mesh,
    shell_com_range,
)

_NO_CONSTRAINTS = Constraints()

__all__ = [
    "GEOMETRIC_OPERATIONS",
    "OPERATIONS",
    "PHYSICAL_OPERATIONS",
    "Constraints",
    "EditError",
    "Feature",
    "apply_features",
    "check_operation",
    "check_slider",
    "edited_mesh",
    "matrix_to_rpy",
    "measure_operation",
    "part_frames",
    "shell_com_range",
    "supported_operations",
    "whole_tool_measure",
]

# Stage in the pipeline: part edits first (independent, each sets an absolute parameter), then
# whole-tool extents, then the top area (which rescales the footprint), then the constraints,
# then the mass redistribution (it needs the final outer shape), then the mass.
_STAGE = {"scale_length": 0, "scale_cross_section": 0, "scale_thickness": 0, "scale_width": 0,
          "rotate": 0, "bowl_depth": 0, "footprint_width": 1, "footprint_depth": 1, "height": 1,
          "top_area": 2, "center_of_mass": 4, "mass": 5}


@dataclasses.dataclass(frozen=True)
class Feature:
    """A named edit program: an operation on a part with a slider over a physical range.

    Build features with :func:`toolanalogy_reasoner.editing.features_for`,
    :func:`~toolanalogy_reasoner.editing.feature_from_request` or :meth:`bind`; they are bound
    to a source tool (``source`` is its measured value).

    Attributes:
        name: Feature name, e.g. ``"shaft_length"``.
        operation: One of :data:`OPERATIONS`.
        part: The part it edits (for whole-tool operations the part that carries the edit;
            None for ``mass``).
        lo: Physical value at slider -1 [unit].
        source: Physical value at slider 0, measured on the source tool [unit].
        hi: Physical value at slider +1 [unit].
        unit: ``"m"``, ``"rad"``, ``"m^2"`` or ``"kg"``.
        kind: ``"geometric"`` or ``"physical"`` (physical edits act in the simulator).
        description: One line for humans: what changes and what stays.
        axis: Local axis (0, 1, 2) a thickness or width edit changes, fixed when bound.
        hinge: Fallback rotation axis (3,) in the parent frame for ``rotate`` when the part is
            in line with its parent (the bend plane is then undefined).
        constraints: Relations the edit keeps (see :class:`Constraints`).
    """

    name: str
    operation: str
    part: str | None
    lo: float
    source: float
    hi: float
    unit: str
    kind: str
    description: str = ""
    axis: int | None = None
    hinge: tuple[float, float, float] = (0.0, 0.0, 1.0)
    constraints: Constraints = Constraints()

    def __post_init__(self) -> None:
        if self.operation not in OPERATIONS:
            raise EditError(f"feature {self.name!r}: unknown operation {self.operation!r}; "
                            f"valid operations are: {', '.join(OPERATIONS)}")
        values = (self.lo, self.source, self.hi)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            raise EditError(f"feature {self.name!r}: range [{self.lo}, {self.hi}] and source "
                            f"value {self.source} must be finite numbers")
        if not (self.lo <= self.source <= self.hi) or not self.lo < self.hi:
            raise EditError(
                f"feature {self.name!r}: the source value {self.source:.6g} {self.unit} must lie "
                f"in its range [{self.lo:.6g}, {self.hi:.6g}] with lo < hi; update the range in "
                "toolanalogy_reasoner/editing/programs.py to the source tool's dimensions")

    # ------------------------------------------------------------------ slider <-> value
    @property
    def range(self) -> tuple[float, float]:
        """The documented physical range ``(lo, hi)`` [unit]."""
        return (self.lo, self.hi)

    def value(self, slider: float) -> float:
        """Physical value [unit] of a slider in [-1, 1] (piecewise linear through the source)."""
        s = check_slider(self.name, slider)
        if s in (-1.0, 1.0):
            return self.lo if s < 0 else self.hi
        return self.source + s * ((self.source - self.lo) if s < 0 else (self.hi - self.source))

    def slider(self, value: float) -> float:
        """Slider in [-1, 1] giving a physical value; values outside the range are clipped."""
        v = float(value)
        if not math.isfinite(v):
            raise EditError(f"feature {self.name!r}: value {value!r} is not finite")
        if v < self.source:
            span = self.source - self.lo
            return max(-1.0, (v - self.source) / span) if span > 0 else 0.0
        span = self.hi - self.source
        return min(1.0, (v - self.source) / span) if span > 0 else 0.0

    # ------------------------------------------------------------------ apply / measure
    def apply(self, tool: Tool, slider: float) -> Tool:
        """A new tool with this feature set to ``value(slider)`` (see :func:`apply_features`)."""
        return apply_features(tool, [(self, slider)])

    def measure(self, tool: Tool) -> float:
        """The feature's physical value [unit] read from the tool's geometry (or its mass)."""
        return measure_operation(tool, self.operation, self.part, self.axis)

    def to_json(self) -> dict[str, object]:
        """JSON-ready description: name, kind, unit, part, operation, range, source value."""
        return {"name": self.name, "kind": self.kind, "unit": self.unit, "part": self.part,
                "operation": self.operation, "range": [self.lo, self.hi], "source": self.source,
                "description": self.description}

    @classmethod
    def bind(
        cls,
        tool: Tool,
        name: str,
        operation: str,
        part: str | None,
        *,
        lo: float,
        hi: float,
        description: str = "",
        hinge: Sequence[float] = (0.0, 0.0, 1.0),
        constraints: Constraints = _NO_CONSTRAINTS,
    ) -> Feature:
        """A feature on ``tool`` with the given physical range; checks the part can do it."""
        check_operation(tool, operation, part)
        axis = None
        if operation in ("scale_thickness", "scale_width") and part is not None:
            assert tool.assembly is not None  # check_operation made sure
            shape = tool.assembly.parts[part].shape
            thickness_axis, width_axis = _section_axes(shape)
            axis = thickness_axis if operation == "scale_thickness" else width_axis
        unit, kind = OPERATIONS[operation]
        source = measure_operation(tool, operation, part, axis)
        return cls(name=name, operation=operation, part=part, lo=float(lo), source=source,
                   hi=float(hi), unit=unit, kind=kind, description=description, axis=axis,
                   hinge=_vec3(hinge), constraints=constraints)


def _format_name(base: str, items: Sequence[tuple[Feature, float]]) -> str:
    return f"{base}[{','.join(f'{f.name}={s:+.2f}' for f, s in items)}]"


def _plan(tool: Tool, items: Sequence[tuple[Feature, float]]
          ) -> tuple[list[tuple[Feature, float, float]], list[tuple[Feature, float, float]], float]:
    """Checked ``(feature, slider, value)`` triples, the geometric ones in stage order, and
    the mass [kg] of the edit."""
    resolved = []
    for feature, slider in items:
        resolved.append((feature, check_slider(feature.name, slider), feature.value(slider)))
    names = [f.name for f, _, _ in resolved]
    if len(set(names)) != len(names):
        raise EditError(f"feature given twice in one edit: {names}")
    touched: dict[tuple[int, str, str], str] = {}
    for feature, _, _ in resolved:
        if feature.kind == "geometric" or feature.operation == "center_of_mass":
            check_operation(tool, feature.operation, feature.part)
        for param in _touches(feature):
            key = (_STAGE[feature.operation], feature.part or "", param)
            if key in touched:
                raise EditError(f"features {touched[key]!r} and {feature.name!r} both set "
                                f"{feature.part}.{param}; edit one of them")
            touched[key] = feature.name
    ordered = sorted(resolved, key=lambda r: _STAGE[r[0].operation])
    geometric = [r for r in ordered if r[0].operation != "mass"]
    masses = [value for f, _, value in ordered if f.operation == "mass"]
    mass = masses[-1] if masses else tool.mass
    if not (math.isfinite(mass) and mass > 0):
        raise EditError(f"mass must be a positive number of kilograms, got {mass!r}")
    return resolved, geometric, mass


def _edit_part_tree(tool: Tool, resolved: Sequence[tuple[Feature, float, float]],
                    geometric: Sequence[tuple[Feature, float, float]]) -> Assembly:
    """The tool's part tree with the geometric edits and the constraints applied."""
    assembly = tool.assembly
    assert assembly is not None
    reference = np.asarray(tool.mesh.bounds, dtype=float)
    floor = float(reference[0, 2])
    constraints = Constraints()
    for feature, _, _ in resolved:
        constraints = constraints.merge(feature.constraints)
    constrained = False
    for feature, _, value in geometric:
        if _STAGE[feature.operation] >= 3 and not constrained:
            assembly = _apply_constraints(assembly, constraints, reference)
            constrained = True
        assembly = _realise(assembly, feature, value, floor)
    if not constrained:
        assembly = _apply_constraints(assembly, constraints, reference)
    return assembly


def apply_features(tool: Tool, items: Sequence[tuple[Feature, float]]) -> Tool:
    """Apply several features at once and return a new Tool.

    Every feature sets its physical value absolutely (to ``feature.value(slider)``), so features
    on different parameters commute. They run in a fixed order: part edits, whole-tool extents
    (footprint, height), the top area (it rescales both footprint dimensions, so combined with
    a footprint edit the area wins and the width:depth ratio is kept), the constraints, the
    centre of mass, and last the mass. Two features that set the same shape parameter in the
    same stage are refused.

    Args:
        tool: The tool to edit; geometric features need its part tree (``tool.assembly``).
        items: ``(feature, slider)`` pairs, sliders in [-1, 1].

    Returns:
        A new tool named ``"<tool name>[feature=+0.50,...]"``, with ``metadata["edits"]``
        giving the sliders and ``metadata["edited_from"]`` the tool's name.

    Raises:
        EditError: A slider outside [-1, 1] or not finite, a part the tool lacks, an operation
            the part cannot do, conflicting features, or a value the shape cannot take.
    """
    resolved, geometric, mass = _plan(tool, items)
    name = _format_name(tool.name, [(f, s) for f, s, _ in resolved])
    metadata = dict(tool.metadata)
    metadata["edited_from"] = tool.name
    metadata["edits"] = {f.name: s for f, s, _ in resolved}
    if not geometric:  # a physical edit only: the simulator gets another mass
        return dataclasses.replace(tool.with_mass(mass), name=name, metadata=metadata)
    assembly = _edit_part_tree(tool, resolved, geometric)
    extras = {k: tuple(float(c) for c in v) for k, v in tool.keypoints.items()
              if k not in assembly.keypoints}
    try:
        return Tool.from_assembly(assembly, mass=mass, name=name, friction=tool.friction,
                                  extra_keypoints=extras, metadata=metadata)
    except ToolAnalogyError as exc:
        raise EditError(f"the edited tool is not valid: {exc}") from exc


def edited_mesh(tool: Tool, items: Sequence[tuple[Feature, float]]) -> trimesh.Trimesh:
    """The surface [m] of ``apply_features(tool, items)`` without building the Tool.

    The same vertices and faces as the edited tool's ``mesh`` (its parts' meshes concatenated
    in part order), for searches that score many edits by their geometry alone (the Chamfer
    fit): no collision geometry, inertia or keypoint checks, and part meshes are cached by
    shape, so a part an edit leaves unchanged is not rebuilt. Mass edits do not change it.

    Raises:
        EditError: As :func:`apply_features`.
    """
    resolved, geometric, _ = _plan(tool, items)
    if not geometric:
        return tool.mesh
    return _whole_mesh(_edit_part_tree(tool, resolved, geometric))


def _touches(feature: Feature) -> tuple[str, ...]:
    op = feature.operation
    if op == "scale_length":
        return ("length",)
    if op == "scale_cross_section":
        return ("section_y", "section_z")
    if op in ("scale_thickness", "scale_width"):
        return (f"section_{'xyz'[feature.axis or 0]}",)
    if op == "rotate":
        return ("rpy",)
    if op == "bowl_depth":
        return ("depth",)
    return (op,)

