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

Grammar (``operation``: what it changes; shapes that support it; what ``measure`` returns):

==================  ===========================================  =====================  =====
operation           changes                                      shapes                 unit
==================  ===========================================  =====================  =====
scale_length        the part's length along its local x          Box Cylinder Capsule   m
                                                                 BowlShell MeshShape
scale_cross_section both cross-section dimensions, uniformly     Box Cylinder Capsule   m
                    (measure: the smaller one, a diameter for    Sphere MeshShape
                    a round part)
scale_thickness     the smaller cross-section dimension (a       Box Cylinder Capsule   m
                    bowl's wall)                                 BowlShell MeshShape
scale_width         the larger cross-section dimension           Box Cylinder Capsule   m
                                                                 BowlShell MeshShape
rotate              the interior angle between the part's axis   any part with a parent rad
                    and its parent's (pi = in line), about the
                    attachment point
bowl_depth          a head's bowl depth, rim to bottom           BowlShell              m
footprint_width     y extent of the tool's base (lowest 2 cm)    Box MeshShape          m
footprint_depth     x extent of the tool's base (lowest 2 cm)    Box MeshShape          m
height              the tool's extent along tool z               Box MeshShape          m
top_area            x extent times y extent of the topmost 5 mm  Box MeshShape          m^2
center_of_mass      the centre of mass's height above the floor  Box (no children,      m
                    (the box becomes a closed shell of plates    vertical local z)
                    whose floor and lid thicknesses move mass)
mass                the total mass, applied in the simulator     (whole tool)           kg
==================  ===========================================  =====================  =====
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np
import trimesh

from toolanalogy_envs.assembly import (
    Assembly,
    BowlShell,
    Box,
    Capsule,
    Cylinder,
    MeshShape,
    Part,
    Shape,
    Sphere,
    rpy_to_matrix,
)
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "GEOMETRIC_OPERATIONS",
    "OPERATIONS",
    "PHYSICAL_OPERATIONS",
    "Constraints",
    "EditError",
    "Feature",
    "apply_features",
    "edited_mesh",
    "matrix_to_rpy",
    "part_frames",
    "whole_tool_measure",
]

_AXES = {"x": 0, "y": 1, "z": 2}
_BASE_BAND = 0.02  # [m] vertices this close to the floor form the footprint
_TOP_BAND = 0.005  # [m] vertices this close to the top form the top surface
_SHELL_WALL = 0.005  # [m] wall thickness of the shell a center_of_mass edit turns a box into
_FIT_ITERATIONS = 6  # fixed-point steps for whole-tool extent edits
_FIT_TOLERANCE = 1e-7  # [m] or [m^2]


class EditError(ReasonerError, ValueError):
    """An edit cannot be realised: a bad slider, feature, part, operation or value.

    The message names the problem and the valid choices.
    """


#: Operation name -> (unit, kind). ``kind`` is ``"geometric"`` or ``"physical"``.
OPERATIONS: dict[str, tuple[str, str]] = {
    "scale_length": ("m", "geometric"),
    "scale_cross_section": ("m", "geometric"),
    "scale_thickness": ("m", "geometric"),
    "scale_width": ("m", "geometric"),
    "rotate": ("rad", "geometric"),
    "bowl_depth": ("m", "geometric"),
    "footprint_width": ("m", "geometric"),
    "footprint_depth": ("m", "geometric"),
    "height": ("m", "geometric"),
    "top_area": ("m^2", "geometric"),
    "center_of_mass": ("m", "physical"),
    "mass": ("kg", "physical"),
}
GEOMETRIC_OPERATIONS = tuple(k for k, (_, kind) in OPERATIONS.items() if kind == "geometric")
PHYSICAL_OPERATIONS = tuple(k for k, (_, kind) in OPERATIONS.items() if kind == "physical")

# Stage in the pipeline: part edits first (independent, each sets an absolute parameter), then
# whole-tool extents, then the top area (which rescales the footprint), then the constraints,
# then the mass redistribution (it needs the final outer shape), then the mass.
_STAGE = {"scale_length": 0, "scale_cross_section": 0, "scale_thickness": 0, "scale_width": 0,
          "rotate": 0, "bowl_depth": 0, "footprint_width": 1, "footprint_depth": 1, "height": 1,
          "top_area": 2, "center_of_mass": 4, "mass": 5}
_WHOLE_TOOL = ("footprint_width", "footprint_depth", "height", "top_area")
_TOOL_AXIS = {"footprint_width": 1, "footprint_depth": 0, "height": 2}

# Which operations each shape supports (the grammar's type rules).
_SUPPORTS: dict[type, tuple[str, ...]] = {
    Box: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width",
          "footprint_width", "footprint_depth", "height", "top_area", "center_of_mass"),
    Cylinder: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width"),
    Capsule: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width"),
    Sphere: ("scale_cross_section",),
    BowlShell: ("scale_length", "scale_thickness", "scale_width", "bowl_depth"),
    MeshShape: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width",
                "footprint_width", "footprint_depth", "height", "top_area"),
}


def supported_operations(shape: Shape, has_parent: bool) -> tuple[str, ...]:
    """Operations a part with this shape supports (``rotate`` needs a parent; mass always)."""
    ops = _SUPPORTS.get(type(shape), ())
    return (*ops, *(("rotate",) if has_parent else ()), "mass")


@dataclasses.dataclass(frozen=True)
class Constraints:
    """Relations an edit keeps, set per source tool by its program table.

    Attributes:
        level: ``(child, parent)`` pairs: after every edit the child is moved along the tool's
            z so that its lowest point is level with the parent's lowest point (the hockey
            stick's blade stays on the table when the shaft gets thicker).
        keep_floor: After every edit, move the whole tool along z so its lowest point stays
            where it was in the edited tool (a taller box grows upwards).
        keep_centre: After every edit, move the whole tool in x and y so the centre of its
            bounding box in plan stays where it was (a deeper box grows both ways).
    """

    level: tuple[tuple[str, str], ...] = ()
    keep_floor: bool = False
    keep_centre: bool = False

    def merge(self, other: Constraints) -> Constraints:
        """The union of two constraint sets."""
        level = tuple(dict.fromkeys((*self.level, *other.level)))
        return Constraints(level, self.keep_floor or other.keep_floor,
                           self.keep_centre or other.keep_centre)


# ----------------------------------------------------------------------------- geometry helpers
def matrix_to_rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] with ``rpy_to_matrix(rpy) == rot`` (R = Rz Ry Rx)."""
    rot = np.asarray(rot, dtype=float)
    pitch = math.asin(float(np.clip(-rot[2, 0], -1.0, 1.0)))
    if abs(rot[2, 0]) < 1.0 - 1e-9:
        roll = math.atan2(rot[2, 1], rot[2, 2])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    else:  # gimbal lock: fold the roll into the yaw
        roll = 0.0
        yaw = math.atan2(-rot[0, 1], rot[1, 1])
    return (roll, pitch, yaw)


def _vec3(values: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]


def _pca_frame(points: np.ndarray) -> np.ndarray:
    """A pose (4, 4) whose x axis is the points' principal axis and origin their centroid."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    rot = vt.T.copy()
    if np.linalg.det(rot) < 0:
        rot[:, 2] *= -1
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = centre
    return pose


def part_frames(tool: Tool) -> dict[str, np.ndarray]:
    """Pose (4, 4) of every part in the tool frame, x along the part's axis.

    From the part tree when the tool has one; otherwise from a principal-axis fit of each
    part's mesh (``tool.parts``), so measures also work on tools given only as named meshes.
    """
    if tool.assembly is not None:
        return tool.assembly.world_transforms()
    if not tool.parts:
        raise EditError(f"tool {tool.name!r} has no parts; segment it first "
                        "(toolanalogy_reasoner.segmentation.segment_tool) or build it from an "
                        "Assembly")
    return {name: _pca_frame(np.asarray(mesh.vertices)) for name, mesh in tool.parts.items()}


def _local_vertices(mesh: trimesh.Trimesh, pose: np.ndarray) -> np.ndarray:
    return (np.asarray(mesh.vertices) - pose[:3, 3]) @ pose[:3, :3]


def _local_extents(mesh: trimesh.Trimesh, pose: np.ndarray) -> np.ndarray:
    return np.ptp(_local_vertices(mesh, pose), axis=0)


def whole_tool_measure(mesh: trimesh.Trimesh, operation: str) -> float:
    """A whole-tool quantity of a mesh resting with z up (the library's ground-truth rules).

    ``footprint_width`` / ``footprint_depth``: y / x extent [m] of the base, the vertices in
    the lowest 2 cm; ``height``: z extent [m]; ``top_area``: x extent times y extent [m^2] of
    the vertices in the topmost 5 mm (an open container's opening counts).
    """
    vertices = np.asarray(mesh.vertices)
    z_min, z_max = vertices[:, 2].min(), vertices[:, 2].max()
    if operation == "height":
        return float(z_max - z_min)
    if operation in ("footprint_width", "footprint_depth"):
        base = vertices[vertices[:, 2] <= z_min + _BASE_BAND]
        return float(np.ptp(base[:, _TOOL_AXIS[operation]]))
    if operation == "top_area":
        top = vertices[vertices[:, 2] >= z_max - _TOP_BAND]
        return float(np.ptp(top[:, 0]) * np.ptp(top[:, 1]))
    raise EditError(f"{operation!r} is not a whole-tool measure")


def _whole_mesh(assembly: Assembly) -> trimesh.Trimesh:
    """The tool's surface [m]: its parts' meshes concatenated in part order (the vertices and
    faces ``Tool.from_assembly`` gives), built from the shape cache."""
    vertices, faces, offset = [], [], 0
    for name, moved in _part_vertices(assembly).items():
        vertices.append(moved)
        faces.append(_shape_mesh(assembly.parts[name].shape)[1] + offset)
        offset += len(moved)
    return trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)


def _interior_angle(parent_pose: np.ndarray, child_pose: np.ndarray) -> float:
    u, d = parent_pose[:3, 0], child_pose[:3, 0]
    return float(np.arccos(np.clip(np.dot(-u, d) / (np.linalg.norm(u) * np.linalg.norm(d)),
                                   -1.0, 1.0)))


def _section_axes(shape: Shape, extents: np.ndarray | None = None) -> tuple[int, int]:
    """(thickness axis, width axis) of a part: the smaller and larger of local y and z."""
    if isinstance(shape, Box):
        ey, ez = shape.size[1], shape.size[2]
    elif extents is not None:
        ey, ez = float(extents[1]), float(extents[2])
    elif isinstance(shape, MeshShape):
        ey, ez = (float(e) for e in shape.trimesh_mesh.extents[1:])
    else:
        return (2, 1)
    return (1, 2) if ey < ez else (2, 1)


# ----------------------------------------------------------------------------- the Feature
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
        constraints: Constraints = Constraints(),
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


def check_slider(name: str, slider: object) -> float:
    """The slider as a float, or EditError if it is not a finite number in [-1, 1]."""
    if isinstance(slider, bool) or not isinstance(slider, (int, float, np.floating, np.integer)):
        raise EditError(f"feature {name!r}: slider must be a number in [-1, 1], got {slider!r}")
    s = float(slider)
    if not math.isfinite(s):
        raise EditError(f"feature {name!r}: slider {slider!r} is not finite; pass a number in "
                        "[-1, 1] (-1 -> range low end, 0 -> source value, +1 -> high end)")
    if not -1.0 <= s <= 1.0:
        raise EditError(f"feature {name!r}: slider {s:g} is outside [-1, 1]; sliders map -1 to "
                        "the low end of the feature's range and +1 to its high end")
    return s


def check_operation(tool: Tool, operation: str, part: str | None) -> None:
    """Raise EditError unless ``tool`` has ``part`` and the part's shape supports ``operation``."""
    if operation not in OPERATIONS:
        raise EditError(f"unknown edit operation {operation!r}; valid operations are: "
                        f"{', '.join(OPERATIONS)}")
    if operation == "mass":
        return
    if tool.assembly is None:
        raise EditError(f"tool {tool.name!r} has no part tree, so {operation!r} cannot be edited;"
                        " segment the mesh first (toolanalogy_reasoner.segmentation.segment_tool)"
                        " or build the tool with Tool.from_assembly")
    parts = tool.assembly.parts
    if part is None or part not in parts:
        raise EditError(f"tool {tool.name!r} has no part {part!r}; its parts are: "
                        f"{', '.join(parts)}")
    has_parent = parts[part].parent is not None
    shape = parts[part].shape
    valid = supported_operations(shape, has_parent)
    if operation not in valid:
        why = " (it has no parent to rotate about)" if operation == "rotate" else ""
        raise EditError(f"part {part!r} of {tool.name!r} is a {type(shape).__name__}, which "
                        f"cannot do {operation!r}{why}; operations it supports: "
                        f"{', '.join(valid)}")
    if operation in _WHOLE_TOOL or operation == "center_of_mass":
        rot = tool.assembly.world_transforms()[part][:3, :3]
        if not np.allclose(np.abs(rot), np.round(np.abs(rot)), atol=1e-6):
            raise EditError(f"{operation!r} needs part {part!r} to be aligned with the tool axes "
                            "(rotated by multiples of 90 deg); it is not")
    if operation in _WHOLE_TOOL and f"{part}_lid" in parts:
        raise EditError(f"part {part!r} of {tool.name!r} was split into plates by a "
                        f"center_of_mass edit; apply {operation!r} to the unedited tool "
                        "(edit() applies the centre of mass last for you)")
    if operation == "center_of_mass":
        rot = tool.assembly.world_transforms()[part][:3, :3]
        if abs(rot[2, 2]) < 0.99 or tool.assembly.children(part):
            raise EditError(f"'center_of_mass' needs a Box part whose local z is vertical and "
                            f"that has no children; {part!r} is not one")


# ----------------------------------------------------------------------------- measures
def measure_operation(tool: Tool, operation: str, part: str | None, axis: int | None) -> float:
    """Physical value [unit] of ``operation`` on ``part``, read back from the tool's geometry."""
    if operation == "mass":
        return float(tool.mass)
    if operation in _WHOLE_TOOL:
        return whole_tool_measure(tool.mesh, operation)
    if operation == "center_of_mass":
        com, _ = tool.inertia()
        return float(com[2] - tool.mesh.bounds[0, 2])
    if part is None or part not in tool.parts:
        raise EditError(f"tool {tool.name!r} has no part {part!r} to measure {operation!r} on; "
                        f"its parts are: {', '.join(tool.parts) or '(none)'}")
    frames = part_frames(tool)
    mesh = tool.parts[part]
    if operation == "rotate":
        return _measure_angle(tool, part, frames)
    ext = _local_extents(mesh, frames[part])
    shape = tool.assembly.parts[part].shape if tool.assembly is not None else None
    if operation == "scale_length":
        return float(ext[0])
    if operation == "scale_cross_section":
        return float(min(ext[1], ext[2]))
    if operation in ("scale_thickness", "scale_width"):
        if isinstance(shape, BowlShell) and operation == "scale_thickness":
            return float(shape.thickness)
        if isinstance(shape, BowlShell):
            return float(ext[1])
        if shape is None or axis is None:
            thick, wide = (1, 2) if ext[1] < ext[2] else (2, 1)
            axis = thick if operation == "scale_thickness" else wide
        return float(ext[axis])
    if operation == "bowl_depth":
        if not isinstance(shape, BowlShell):
            raise EditError(f"part {part!r} of {tool.name!r} is not a BowlShell, so it has no "
                            "bowl depth to measure")
        return float(ext[2] - shape.thickness)
    raise EditError(f"cannot measure operation {operation!r}")


def _measure_angle(tool: Tool, part: str, frames: Mapping[str, np.ndarray]) -> float:
    if tool.assembly is not None:
        parent = tool.assembly.parts[part].parent
        if parent is None:
            raise EditError(f"part {part!r} of {tool.name!r} is the root: it has no parent, so "
                            "there is no angle to measure")
        return _interior_angle(frames[parent], frames[part])
    # Named meshes without a tree: the parent is the other part closest to this one; axes are
    # principal axes oriented away from the joint (where the two meshes touch).
    child = tool.parts[part]
    others = [n for n in tool.parts if n != part]
    if not others:
        raise EditError(f"tool {tool.name!r} has only one part; there is no angle to measure")
    gaps = {n: float(trimesh.proximity.closest_point(tool.parts[n], child.vertices)[1].min())
            for n in others}
    parent = min(gaps, key=lambda n: gaps[n])
    dist = trimesh.proximity.closest_point(tool.parts[parent], child.vertices)[1]
    joint = child.vertices[dist <= dist.min() + 0.005].mean(axis=0)
    u = frames[parent][:3, 0] * np.sign(np.dot(frames[parent][:3, 0],
                                               joint - tool.parts[parent].vertices.mean(axis=0)))
    d = frames[part][:3, 0] * np.sign(np.dot(frames[part][:3, 0],
                                             child.vertices.mean(axis=0) - joint))
    return float(np.arccos(np.clip(np.dot(-u, d), -1.0, 1.0)))


# ----------------------------------------------------------------------------- realisation
def _set_shape(assembly: Assembly, part: str, shape_factory) -> Assembly:
    old = assembly.parts[part].shape
    try:
        shape = shape_factory(old)
    except ToolAnalogyError as exc:
        raise EditError(f"cannot realise the edit on part {part!r}: {exc}") from exc
    return assembly.replace_part(part, shape=shape)


def _scale_mesh_shape(shape: MeshShape, factors: Sequence[float], about: str) -> MeshShape:
    mesh = shape.trimesh_mesh.copy()
    lo, hi = mesh.bounds
    centre = (lo + hi) / 2
    pivot = np.array([lo[0] if about == "start" else centre[0], centre[1], centre[2]])
    mesh.vertices = (mesh.vertices - pivot) * np.asarray(factors, dtype=float) + pivot
    return MeshShape(mesh)


def _with_length(shape: Shape, value: float) -> Shape:
    if isinstance(shape, Box):
        return shape.replace(lx=value)
    if isinstance(shape, (Cylinder, Capsule, BowlShell)):
        return dataclasses.replace(shape, length=value)
    if isinstance(shape, MeshShape):
        return _scale_mesh_shape(shape, (value / shape.trimesh_mesh.extents[0], 1, 1), "start")
    raise EditError(f"a {type(shape).__name__} has no length to scale")


def _with_section(shape: Shape, value: float) -> Shape:
    if isinstance(shape, Box):
        k = value / min(shape.size[1], shape.size[2])
        return shape.replace(ly=shape.size[1] * k, lz=shape.size[2] * k)
    if isinstance(shape, (Cylinder, Capsule, Sphere)):
        return dataclasses.replace(shape, radius=value / 2)
    if isinstance(shape, MeshShape):
        k = value / float(min(shape.trimesh_mesh.extents[1:]))
        return _scale_mesh_shape(shape, (1, k, k), "centre")
    raise EditError(f"a {type(shape).__name__} has no cross-section to scale")


def _with_axis_extent(shape: Shape, axis: int, value: float, operation: str) -> Shape:
    if isinstance(shape, Box):
        return shape.replace(**{"lx ly lz".split()[axis]: value})
    if isinstance(shape, (Cylinder, Capsule)):
        return dataclasses.replace(shape, radius=value / 2)
    if isinstance(shape, BowlShell):
        if operation == "scale_thickness":
            return dataclasses.replace(shape, thickness=value)
        return dataclasses.replace(shape, width=value)
    if isinstance(shape, MeshShape):
        factors = [1.0, 1.0, 1.0]
        factors[axis] = value / float(shape.trimesh_mesh.extents[axis])
        return _scale_mesh_shape(shape, factors, "centre")
    raise EditError(f"a {type(shape).__name__} cannot do {operation!r}")


def _rotate(assembly: Assembly, part: str, target: float, hinge: Sequence[float]) -> Assembly:
    node = assembly.parts[part]
    rel = rpy_to_matrix(node.rpy)
    d = rel[:, 0]
    minus_u = np.array([-1.0, 0.0, 0.0])
    current = float(np.arccos(np.clip(np.dot(minus_u, d), -1.0, 1.0)))
    normal = np.cross(minus_u, d)
    if np.linalg.norm(normal) > 1e-6:
        axis, angle = normal / np.linalg.norm(normal), target - current
    else:  # in line with (or folded onto) the parent: bend about the fallback hinge
        axis = np.asarray(hinge, dtype=float)
        axis = axis - axis[0] * np.array([1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-9:
            raise EditError(f"the hinge {tuple(hinge)} of part {part!r} is along its parent's "
                            "axis; give a hinge perpendicular to it")
        axis = axis / np.linalg.norm(axis)
        angle = (current - target) if current > np.pi / 2 else (target - current)
    new = _axis_rotation(axis, angle) @ rel
    return assembly.replace_part(part, rpy=matrix_to_rpy(new))


def _fit_whole(assembly: Assembly, part: str, operation: str, target: float) -> Assembly:
    """Change ``part`` until the whole tool's footprint, height or top area equals ``target``."""
    for _ in range(_FIT_ITERATIONS):
        current = whole_tool_measure(_whole_mesh(assembly), operation)
        if abs(current - target) <= _FIT_TOLERANCE * max(abs(target), 1.0):
            return assembly
        pose = assembly.world_transforms()[part]
        shape = assembly.parts[part].shape
        factors = [1.0, 1.0, 1.0]
        if operation == "top_area":
            if current <= 0:
                raise EditError(f"the tool has no top surface to scale (part {part!r})")
            for tool_axis in (0, 1):
                factors[int(np.argmax(np.abs(pose[tool_axis, :3])))] = math.sqrt(target / current)
        else:
            local = int(np.argmax(np.abs(pose[_TOOL_AXIS[operation], :3])))
            size = float(_shape_extents(shape)[local])
            new_size = size + (target - current)
            if new_size <= 0:
                raise EditError(f"{operation!r} = {target:.4g} m would give part {part!r} a "
                                "non-positive size; choose a larger value")
            factors[local] = new_size / size
        assembly = assembly.replace_part(part, shape=_scaled_axes(shape, factors, part))
    final = whole_tool_measure(_whole_mesh(assembly), operation)
    if abs(final - target) > 1e-4 * max(abs(target), 1e-3):
        raise EditError(f"editing part {part!r} cannot set the tool's {operation!r} to "
                        f"{target:.4g}: another part defines it; edit that part instead")
    return assembly


def _shape_extents(shape: Shape) -> np.ndarray:
    if isinstance(shape, Box):
        return np.asarray(shape.size, dtype=float)
    if isinstance(shape, MeshShape):
        return np.asarray(shape.trimesh_mesh.extents, dtype=float)
    raise EditError(f"a {type(shape).__name__} cannot do whole-tool extent edits")


def _scaled_axes(shape: Shape, factors: Sequence[float], part: str) -> Shape:
    if isinstance(shape, Box):
        return Box(_vec3([s * f for s, f in zip(shape.size, factors, strict=True)]))
    if isinstance(shape, MeshShape):
        return _scale_mesh_shape(shape, factors, "centre")
    raise EditError(f"part {part!r} is a {type(shape).__name__}; footprint, height and top-area "
                    "edits need a Box or MeshShape")


_SHAPE_MESHES: dict[Shape, tuple[np.ndarray, np.ndarray]] = {}  # shape -> (vertices, faces)
_SHAPE_MESH_CAP = 4096


def _shape_mesh(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """A shape's mesh in its part frame, ``(vertices (v, 3) [m], faces (f, 3))``, cached by
    shape (shapes are frozen dataclasses; one that cannot be hashed is not cached)."""
    try:
        hit = _SHAPE_MESHES.get(shape)
    except TypeError:  # a field that does not hash (an array)
        mesh = shape.mesh()
        return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
    if hit is None:
        mesh = shape.mesh()
        hit = (np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces))
        if len(_SHAPE_MESHES) >= _SHAPE_MESH_CAP:
            _SHAPE_MESHES.clear()
        _SHAPE_MESHES[shape] = hit
    return hit


def _part_vertices(assembly: Assembly) -> dict[str, np.ndarray]:
    """Every part's mesh vertices (v, 3) [m] in the tool frame, in part order: the vertices
    of ``assembly.to_meshes()``, from the shape cache."""
    out = {}
    for name, pose in assembly.world_transforms().items():
        local, _ = _shape_mesh(assembly.parts[name].shape)
        out[name] = local @ pose[:3, :3].T + pose[:3, 3]
    return out


def _lowest(vertices: np.ndarray) -> float:
    return float(vertices[:, 2].min())


def _apply_constraints(assembly: Assembly, constraints: Constraints,
                       reference: np.ndarray) -> Assembly:
    """Apply the constraints; ``reference`` is the unedited tool's bounds (2, 3) [m]."""
    for child, parent in constraints.level:
        if child not in assembly.parts or parent not in assembly.parts:
            continue
        vertices = _part_vertices(assembly)
        dz = _lowest(vertices[parent]) - _lowest(vertices[child])
        if abs(dz) < 1e-12:
            continue
        parent_rot = assembly.world_transforms()[parent][:3, :3]
        shift = parent_rot.T @ np.array([0.0, 0.0, dz])
        node = assembly.parts[child]
        assembly = assembly.replace_part(child, offset=tuple(np.asarray(node.offset) + shift))
    if constraints.keep_floor or constraints.keep_centre:
        stacked = np.concatenate(list(_part_vertices(assembly).values()))
        bounds = np.stack([stacked.min(axis=0), stacked.max(axis=0)])
        shift = np.zeros(3)
        if constraints.keep_floor:
            shift[2] = reference[0, 2] - bounds[0, 2]
        if constraints.keep_centre:
            shift[:2] = ((reference[0, :2] + reference[1, :2])
                         - (bounds[0, :2] + bounds[1, :2])) / 2
        if np.abs(shift).max() > 1e-12:
            root = assembly.parts[assembly.root]
            assembly = assembly.replace_part(assembly.root,
                                             offset=tuple(np.asarray(root.offset) + shift))
    return assembly


# --- center of mass: a closed shell of plates with a thick floor or a thick lid ------------
def _shell_plates(size: Sequence[float], q: float) -> list[tuple[str, tuple, tuple]]:
    """Plates ``(suffix, size (3,), centre (3,))`` in the box's local frame for shell parameter q.

    q < 0 thins the lid (mass moves down), q > 0 thins the floor (mass moves up); q = 0 is the
    solid box. The plates tile the box's outer volume without overlapping.
    """
    lx, ly, lz = (float(s) for s in size)
    wall = min(_SHELL_WALL, lx / 8, ly / 8, lz / 8)
    floor_t, lid_t = lz / 2, lz / 2
    if q < 0:
        lid_t = lz / 2 + q * (lz / 2 - wall)
    else:
        floor_t = lz / 2 - q * (lz / 2 - wall)
    plates = [("floor", (lx, ly, floor_t), (lx / 2, 0.0, -lz / 2 + floor_t / 2)),
              ("lid", (lx, ly, lid_t), (lx / 2, 0.0, lz / 2 - lid_t / 2))]
    gap = lz - floor_t - lid_t
    if gap > 1e-9:
        zc = -lz / 2 + floor_t + gap / 2
        plates += [("wall_py", (lx, wall, gap), (lx / 2, ly / 2 - wall / 2, zc)),
                   ("wall_ny", (lx, wall, gap), (lx / 2, -ly / 2 + wall / 2, zc)),
                   ("wall_px", (wall, ly - 2 * wall, gap), (lx - wall / 2, 0.0, zc)),
                   ("wall_nx", (wall, ly - 2 * wall, gap), (wall / 2, 0.0, zc))]
    return plates


def _shell_com(size: Sequence[float], q: float, sign: float) -> float:
    """COM height [m] above the box's bottom face for shell parameter q (uniform density)."""
    lz = float(size[2])
    plates = _shell_plates(size, q)
    vol = np.array([np.prod(s) for _, s, _ in plates])
    z = np.array([c[2] for _, _, c in plates]) * sign
    return float((vol * z).sum() / vol.sum() + lz / 2)


def _shell_q(size: Sequence[float], target: float, sign: float) -> float:
    lo, hi = -1.0, 1.0
    if not _shell_com(size, lo, sign) - 1e-9 <= target <= _shell_com(size, hi, sign) + 1e-9:
        raise EditError(
            f"a centre of mass {target:.4g} m above the floor is out of reach for this box: it "
            f"can go from {_shell_com(size, lo, sign):.4g} to {_shell_com(size, hi, sign):.4g} m")
    for _ in range(60):
        mid = (lo + hi) / 2
        if _shell_com(size, mid, sign) < target:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def shell_com_range(tool: Tool, part: str) -> tuple[float, float]:
    """Reachable COM heights [m] above the floor for a ``center_of_mass`` edit of ``part``."""
    assembly = tool.assembly
    assert assembly is not None
    pose = assembly.world_transforms()[part]
    shape = assembly.parts[part].shape
    sign = float(np.sign(pose[2, 2]))
    bottom = _lowest(_part_vertices(assembly)[part])
    floor = float(tool.mesh.bounds[0, 2])
    if len(assembly.parts) != 1 or not isinstance(shape, Box):
        raise EditError("center_of_mass edits support single-Box tools only; this tool has "
                        f"parts {list(assembly.parts)}")
    low, high = (_shell_com(shape.size, q, sign) + bottom - floor for q in (-1.0, 1.0))
    return low, high


def _realise_com(assembly: Assembly, part: str, target: float, floor: float) -> Assembly:
    if len(assembly.parts) != 1:
        raise EditError("center_of_mass edits support single-part tools only; this tool has "
                        f"parts {list(assembly.parts)}")
    node = assembly.parts[part]
    shape = node.shape
    assert isinstance(shape, Box)
    pose = assembly.world_transforms()[part]
    sign = float(np.sign(pose[2, 2]))
    bottom = _lowest(_part_vertices(assembly)[part])
    q = _shell_q(shape.size, target - (bottom - floor), sign)
    if abs(q) < 1e-12:
        return assembly
    plates = _shell_plates(shape.size, q)
    rel = rpy_to_matrix(node.rpy)

    def origin(size: Sequence[float], centre: Sequence[float]) -> np.ndarray:
        """A plate's frame origin (the centre of its x = 0 face) in the box's local frame."""
        return np.array([centre[0] - size[0] / 2, centre[1], centre[2]])

    origins = {suffix: origin(size, centre) for suffix, size, centre in plates}
    # The floor keeps the part's name and joint; the walls stand on it and the lid rests on a
    # wall, so every plate touches its parent.
    offset = np.asarray(node.offset, dtype=float) + rel @ origins["floor"]
    parts = [dataclasses.replace(node, shape=Box(plates[0][1]), offset=tuple(offset))]
    for suffix, size, _ in plates[1:]:
        parent_suffix = "wall_py" if suffix == "lid" else "floor"
        parent = part if parent_suffix == "floor" else f"{part}_{parent_suffix}"
        local = origins[suffix] - origins[parent_suffix]
        parts.append(Part(f"{part}_{suffix}", Box(size), parent=parent, anchor=(0.0, 0.0, 0.0),
                          offset=tuple(local)))
    # Keypoints: re-anchor each on the plate that holds it, at the same tool-frame position.
    old_points = assembly.keypoints_in_tool_frame()
    draft = Assembly(parts, {})
    poses, shapes = draft.world_transforms(), {p.name: p.shape for p in parts}
    keypoints = {}
    for name, point in old_points.items():
        best, best_d, best_anchor = part, np.inf, (0.0, 0.0, 0.0)
        for pname, pose_p in poses.items():
            local = pose_p[:3, :3].T @ (point - pose_p[:3, 3])
            length, hy, hz = shapes[pname].half_widths
            clamped = np.clip(local, [0, -hy, -hz], [length, hy, hz])
            d = float(np.linalg.norm(local - clamped))
            if d < best_d - 1e-12:
                best, best_d = pname, d
                best_anchor = (float(local[0] / length), float(local[1] / hy),
                               float(local[2] / hz))
        keypoints[name] = (best, best_anchor)
    return Assembly(parts, keypoints)


# ----------------------------------------------------------------------------- the pipeline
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


def _realise(assembly: Assembly, feature: Feature, value: float, floor: float) -> Assembly:
    op, part = feature.operation, feature.part
    assert part is not None
    if op == "scale_length":
        return _set_shape(assembly, part, lambda s: _with_length(s, value))
    if op == "scale_cross_section":
        return _set_shape(assembly, part, lambda s: _with_section(s, value))
    if op in ("scale_thickness", "scale_width"):
        axis = feature.axis if feature.axis is not None else 2
        return _set_shape(assembly, part, lambda s: _with_axis_extent(s, axis, value, op))
    if op == "bowl_depth":
        return _set_shape(assembly, part, lambda s: dataclasses.replace(s, depth=value))
    if op == "rotate":
        return _rotate(assembly, part, value, feature.hinge)
    if op in _WHOLE_TOOL:
        if value <= 0:
            raise EditError(f"feature {feature.name!r}: {op} must be positive, got {value:.4g}")
        return _fit_whole(assembly, part, op, value)
    if op == "center_of_mass":
        return _realise_com(assembly, part, value, floor)
    raise EditError(f"operation {op!r} cannot be realised on a part tree")
