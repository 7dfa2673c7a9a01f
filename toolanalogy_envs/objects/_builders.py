"""Shared helpers of the object library: placing parts in the tool frame, ground truth, metadata.

The library objects (``library_pull``, ``library_scoop``, ``library_reach``) are designed in
the tool frame, in metres: "a 2 cm rod from here to there", "a 6 mm wall panel centred here".
:class:`PartBuilder` turns such placements into an :class:`~toolanalogy_envs.assembly.Assembly`:
each part hangs from its parent at a normalised anchor and a relative roll-pitch-yaw, exactly as
if it had been written by hand, so the part tree stays editable (scaling a parent moves the
children attached to it).

Ground truth. Every library object stores, in ``tool.metadata["ground_truth"]``, the value of
every feature of its task's source tool (names in :data:`TASK_FEATURES`, SI units: m, rad, kg).
Conventions where a feature has no obvious meaning are listed in :data:`FEATURE_NOTES`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

from toolanalogy_envs.assembly import Assembly, Box, Capsule, Cylinder, Part, Shape, rpy_to_matrix
from toolanalogy_envs.errors import ToolError
from toolanalogy_envs.tool import Tool

__all__ = [
    "Arc",
    "FEATURE_NOTES",
    "MATERIALS",
    "PULL_FEATURES",
    "PartBuilder",
    "REACH_FEATURES",
    "SCOOP_FEATURES",
    "TASK_FEATURES",
    "Material",
    "angle_between",
    "finish_tool",
    "frame_from_axes",
    "matrix_to_rpy",
    "reach_ground_truth",
    "yaw_matrix",
]

PULL_FEATURES = ("shaft_length", "shaft_diameter", "blade_length", "blade_shaft_angle",
                 "blade_thickness", "blade_width", "mass")
SCOOP_FEATURES = ("handle_length", "handle_cross_section_thickness", "handle_to_head_angle",
                  "head_bowl_curvature", "head_length", "head_width", "mass")
REACH_FEATURES = ("footprint_width", "footprint_depth", "overall_height", "top_surface_area",
                  "center_of_mass", "mass")
TASK_FEATURES: dict[str, tuple[str, ...]] = {
    "pull": PULL_FEATURES, "scoop": SCOOP_FEATURES, "reach": REACH_FEATURES}

FEATURE_NOTES: dict[str, str] = {
    "shaft_length": "from the grasp-end tip of the object to the bend where the blade starts [m]",
    "shaft_diameter": "diameter of the shaft cross-section at the grasp keypoint [m]",
    "blade_length": "centre-line length of the hook, crook or blade beyond the bend; 0 when "
                    "the object is straight [m]",
    "blade_shaft_angle": "angle between the direction from the bend back to the grasp end and "
                         "the direction from the bend to the blade's tip: pi for a straight "
                         "object, pi/2 for a right-angle hook, less for a hook that curls back "
                         "[rad]",
    "blade_thickness": "blade cross-section in the table plane, across the blade; 0 without a "
                       "blade [m]",
    "blade_width": "blade cross-section along z (its height on the table); 0 without a blade [m]",
    "handle_length": "length of the handle from its free end to the head; 0 for objects "
                     "without a handle (cups, bowls, trays, the shoe) [m]",
    "handle_cross_section_thickness": "smaller cross-section dimension of what the gripper "
                                      "closes on: the handle, or the wall or rim for objects "
                                      "without a handle [m]",
    "handle_to_head_angle": "angle between the handle axis and the head's axis: pi in line; pi "
                            "for objects without a handle [rad]",
    "head_bowl_curvature": "depth of the head's cavity, rim to inner bottom; 0 when flat [m]",
    "head_length": "extent of the head along the handle axis (the object's x) [m]",
    "head_width": "extent of the head across the handle axis (the object's y) [m]; head "
                  "length and width are 0 for a rod without a head",
    "footprint_width": "y extent of the base (the lowest 2 cm of the object) [m]",
    "footprint_depth": "x extent of the base (the lowest 2 cm of the object) [m]",
    "overall_height": "z extent of the object at rest [m]",
    "top_surface_area": "area of the top outline, x extent times y extent of the topmost 5 mm; "
                        "for an open container it includes the opening [m^2]",
    "center_of_mass": "height of the centre of mass above the floor, as simulated (uniform "
                      "density over the collision geometry) [m]",
    "mass": "total mass [kg]",
}


@dataclasses.dataclass(frozen=True)
class Material:
    """A surface material.

    Attributes:
        name: Human-readable material name.
        friction: Sliding friction coefficient of the material on a dry table or floor.
    """

    name: str
    friction: float


MATERIALS: dict[str, Material] = {
    "steel": Material("painted steel", 0.40),
    "stainless_steel": Material("stainless steel", 0.30),
    "wood": Material("wood", 0.50),
    "lacquered_wood": Material("lacquered particle board", 0.40),
    "hard_plastic": Material("hard plastic (ABS, PP)", 0.35),
    "soft_plastic": Material("soft plastic (PE, TPE)", 0.50),
    "foam": Material("foam grip", 0.80),
    "rubber": Material("rubber", 0.90),
    "cardboard": Material("cardboard, moulded pulp", 0.55),
    "aluminium": Material("anodised aluminium", 0.35),
}


def matrix_to_rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] with ``rpy_to_matrix(rpy) == rot`` for a rotation matrix (3, 3)."""
    rot = np.asarray(rot, dtype=float)
    pitch = -math.asin(float(np.clip(rot[2, 0], -1.0, 1.0)))
    if abs(math.cos(pitch)) < 1e-9:  # gimbal lock: roll and yaw share one axis; put it in yaw
        roll = 0.0
        yaw = math.atan2(-rot[0, 1], rot[1, 1])
    else:
        roll = math.atan2(rot[2, 1], rot[2, 2])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
    rpy = (roll, pitch, yaw)
    if not np.allclose(rpy_to_matrix(rpy), rot, atol=1e-9):
        raise ToolError(f"rotation {rot.tolist()} is not a proper rotation matrix")
    return rpy


def yaw_matrix(yaw: float) -> np.ndarray:
    """Rotation (3, 3) by ``yaw`` [rad] about z."""
    return rpy_to_matrix((0.0, 0.0, yaw))


def frame_from_axes(x_axis: Sequence[float],
                    z_hint: Sequence[float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Rotation (3, 3) whose x axis is ``x_axis`` and whose z axis is as close to ``z_hint``.

    Args:
        x_axis: Direction (3,) of the part's local x (its length).
        z_hint: Preferred direction (3,) of the part's local z; ignored if parallel to x.
    """
    x = np.asarray(x_axis, dtype=float)
    x = x / np.linalg.norm(x)
    z = np.asarray(z_hint, dtype=float)
    z = z - (z @ x) * x
    if np.linalg.norm(z) < 1e-9:
        z = np.array([0.0, 1.0, 0.0]) - x[1] * x
        if np.linalg.norm(z) < 1e-9:
            z = np.array([1.0, 0.0, 0.0]) - x[0] * x
    z = z / np.linalg.norm(z)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def angle_between(u: Sequence[float], v: Sequence[float]) -> float:
    """Angle [rad] in [0, pi] between two vectors (3,)."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    cos = float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)))
    return math.acos(float(np.clip(cos, -1.0, 1.0)))


def _homogeneous(rot: np.ndarray, pos: Sequence[float]) -> np.ndarray:
    mat = np.eye(4)
    mat[:3, :3] = rot
    mat[:3, 3] = np.asarray(pos, dtype=float)
    return mat


@dataclasses.dataclass(frozen=True)
class Arc:
    """A bent tube made by :meth:`PartBuilder.add_arc`.

    Attributes:
        names: Segment part names, from the start of the arc.
        points: Centre-line polygon (segments + 1, 3) [m], tool frame.
        center: Centre (3,) [m] of the bend.
        tube_radius: Tube radius [m].
        end_tangent: Unit tangent (3,) at the arc's end.
    """

    names: tuple[str, ...]
    points: np.ndarray
    center: np.ndarray
    tube_radius: float
    end_tangent: np.ndarray

    @property
    def end(self) -> np.ndarray:
        """The arc's end point (3,) [m]."""
        return self.points[-1].copy()

    @property
    def length(self) -> float:
        """Centre-line length of the polygon [m]."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def surface_point(self, direction: Sequence[float], *, inner: bool) -> tuple[str, np.ndarray]:
        """Where the ray from the centre along ``direction`` meets the tube's surface.

        Args:
            direction: Horizontal direction (3,) from the bend centre.
            inner: The inner surface (facing the centre) or the outer one.

        Returns:
            The segment's name and the surface point (3,) [m].
        """
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        for k, name in enumerate(self.names):
            a, b = self.points[k] - self.center, self.points[k + 1] - self.center
            # Solve a + s (b - a) = t d for s in [0, 1], t > 0 (2-D, in the xy plane).
            mat = np.array([[b[0] - a[0], -d[0]], [b[1] - a[1], -d[1]]])
            if abs(np.linalg.det(mat)) < 1e-12:
                continue
            s, t = np.linalg.solve(mat, -a[:2])
            if -1e-9 <= s <= 1 + 1e-9 and t > 0:
                spine = self.center + a + s * (b - a)
                chord = (b - a) / np.linalg.norm(b - a)
                normal = np.array([chord[1], -chord[0], 0.0])  # points away from the centre
                if normal @ (spine - self.center) < 0:
                    normal = -normal
                sign = -1.0 if inner else 1.0
                return name, spine + sign * self.tube_radius * normal
        raise ToolError(f"direction {d.tolist()} does not cross the arc")


class PartBuilder:
    """Builds a part tree from placements given in the tool frame.

    Each ``add*`` method takes the part's pose in the tool frame and stores it as a normalised
    anchor on its parent plus a relative rotation, the form :class:`Assembly` uses. Keypoints
    are given as tool-frame points and stored as anchors on a part.
    """

    def __init__(self) -> None:
        self._parts: list[Part] = []
        self._poses: dict[str, np.ndarray] = {}
        self._shapes: dict[str, Shape] = {}
        self._keypoints: dict[str, tuple[str, tuple[float, float, float]]] = {}
        self._targets: dict[str, np.ndarray] = {}
        self.roles: dict[str, str] = {}

    # ----------------------------------------------------------------- parts
    def add(self, name: str, shape: Shape, *, role: str, parent: str | None = None,
            origin: Sequence[float] = (0.0, 0.0, 0.0), rot: np.ndarray | None = None) -> str:
        """Add a part whose local origin is at ``origin`` (3,) [m] with orientation ``rot``.

        Args:
            name: Unique part name.
            shape: The part's shape (it spans its local x from 0 to its length).
            role: The part's functional role (``"shaft"``, ``"crook"``, ``"wall"``...).
            parent: Parent part; None for the root (exactly one).
            origin: Position (3,) [m] of the part's local origin in the tool frame.
            rot: Orientation (3, 3) of the part in the tool frame (identity by default).

        Returns:
            The part's name.
        """
        if name in self._poses:
            raise ToolError(f"duplicate part name {name!r} in a library object")
        rot = np.eye(3) if rot is None else np.asarray(rot, dtype=float)
        pose = _homogeneous(rot, origin)
        if parent is None:
            if any(p.parent is None for p in self._parts):
                raise ToolError(f"part {name!r} has no parent, but the object already has a root")
            part = Part(name, shape, None, rpy=matrix_to_rpy(rot),
                        offset=tuple(float(v) for v in origin))  # type: ignore[arg-type]
        else:
            relative = np.linalg.inv(self._poses[parent]) @ pose
            anchor = self._anchor(parent, relative[:3, 3])
            part = Part(name, shape, parent, anchor=anchor, rpy=matrix_to_rpy(relative[:3, :3]))
        self._parts.append(part)
        self._poses[name] = pose
        self._shapes[name] = shape
        self.roles[name] = role
        return name

    def add_box(self, name: str, size: Sequence[float], *, role: str, parent: str | None,
                center: Sequence[float], rot: np.ndarray | None = None) -> str:
        """Add a :class:`Box` of full extents ``size`` (3,) [m] centred at ``center`` (3,) [m]."""
        rot = np.eye(3) if rot is None else np.asarray(rot, dtype=float)
        size = tuple(float(s) for s in size)
        origin = np.asarray(center, dtype=float) - rot[:, 0] * size[0] / 2
        return self.add(name, Box(size), role=role, parent=parent, origin=origin,  # type: ignore[arg-type]
                        rot=rot)

    def add_rod(self, name: str, radius: float, start: Sequence[float], end: Sequence[float], *,
                role: str, parent: str | None, capsule: bool = False) -> str:
        """Add a round rod whose axis runs from ``start`` to ``end`` (3,) [m].

        A capsule's caps extend ``radius`` beyond both axis points, so chained capsules that
        share axis points join without gaps.
        """
        start = np.asarray(start, dtype=float)
        end = np.asarray(end, dtype=float)
        axis = end - start
        length = float(np.linalg.norm(axis))
        rot = frame_from_axes(axis)
        if capsule:
            shape: Shape = Capsule(radius=radius, length=length + 2 * radius)
            origin = start - rot[:, 0] * radius
        else:
            shape = Cylinder(radius=radius, length=length)
            origin = start
        return self.add(name, shape, role=role, parent=parent, origin=origin, rot=rot)

    def add_bar(self, name: str, cross: Sequence[float], start: Sequence[float],
                end: Sequence[float], *, role: str, parent: str | None,
                z_hint: Sequence[float] = (0.0, 0.0, 1.0)) -> str:
        """Add a box bar of cross-section ``cross = (ly, lz)`` [m] from ``start`` to ``end``."""
        start = np.asarray(start, dtype=float)
        end = np.asarray(end, dtype=float)
        rot = frame_from_axes(end - start, z_hint)
        length = float(np.linalg.norm(end - start))
        return self.add(name, Box((length, float(cross[0]), float(cross[1]))), role=role,
                        parent=parent, origin=start, rot=rot)

    def add_arc(self, prefix: str, *, role: str, parent: str, start: Sequence[float],
                direction: Sequence[float], bend_radius: float, sweep: float, tube_radius: float,
                segments: int) -> Arc:
        """Add a bent round tube in the horizontal plane, as a chain of capsules.

        The tube leaves ``start`` along ``direction`` and turns left (counter-clockwise seen from
        +z) about a centre ``bend_radius`` away, through ``sweep`` [rad]. Capsule ``k`` spans
        the chord between arc points k and k+1, so the chain is the inscribed polygon of the arc.

        Args:
            prefix: Part names are ``f"{prefix}_{k}"``.
            role: Role of every segment.
            parent: Part the first segment hangs from.
            start: Arc start (3,) [m] (the bend point).
            direction: Tangent (3,) at the start, horizontal.
            bend_radius: Centre-line radius [m].
            sweep: Turned angle [rad] (pi: a U turn).
            tube_radius: Tube radius [m].
            segments: Number of capsules.

        Returns:
            The arc's geometry (:class:`Arc`).
        """
        start = np.asarray(start, dtype=float)
        d0 = np.asarray(direction, dtype=float)
        d0 = d0 / np.linalg.norm(d0)
        left = np.array([-d0[1], d0[0], 0.0])
        center = start + bend_radius * left
        phis = np.linspace(0.0, sweep, segments + 1)
        points = np.array([center + bend_radius * (math.sin(p) * d0 - math.cos(p) * left)
                           for p in phis])
        names = []
        prev = parent
        for k in range(segments):
            prev = self.add_rod(f"{prefix}_{k}", tube_radius, points[k], points[k + 1], role=role,
                                parent=prev, capsule=True)
            names.append(prev)
        tangent = math.cos(sweep) * d0 + math.sin(sweep) * left
        return Arc(tuple(names), points, center, tube_radius, tangent)

    def panel(self, prefix: str, rects: Sequence[tuple[float, float, float, float]], *,
              role: str, parent: str, origin: Sequence[float], u_axis: Sequence[float],
              v_axis: Sequence[float], thickness: float) -> list[str]:
        """Add a flat wall as box pieces, one per rectangle of solid material.

        The wall's plane is spanned by ``u_axis`` (along the wall) and ``v_axis`` (up the wall)
        from ``origin`` (the middle of its bottom edge); it is ``thickness`` thick, centred on
        the plane. A rectangle ``(u0, u1, v0, v1)`` [m] is a piece of wall; openings (slots,
        handle holes) are the gaps between rectangles.

        Returns:
            The piece names, ``f"{prefix}_{k}"``.
        """
        origin = np.asarray(origin, dtype=float)
        u = np.asarray(u_axis, dtype=float)
        v = np.asarray(v_axis, dtype=float)
        rot = np.column_stack([u, np.cross(v, u), v])
        names = []
        for k, (u0, u1, v0, v1) in enumerate(rects):
            center = origin + u * (u0 + u1) / 2 + v * (v0 + v1) / 2
            names.append(self.add_box(f"{prefix}_{k}", (u1 - u0, thickness, v1 - v0), role=role,
                                      parent=parent, center=center, rot=rot))
        return names

    # ----------------------------------------------------------------- queries
    def pose(self, name: str) -> np.ndarray:
        """Pose (4, 4) of a part's frame in the tool frame."""
        return self._poses[name].copy()

    def point(self, name: str, local: Sequence[float]) -> np.ndarray:
        """Tool-frame position (3,) [m] of a point given in a part's frame [m]."""
        pose = self._poses[name]
        return pose[:3, :3] @ np.asarray(local, dtype=float) + pose[:3, 3]

    def _anchor(self, name: str, local: np.ndarray) -> tuple[float, float, float]:
        shape = self._shapes[name]
        scales = np.asarray(shape.half_widths, dtype=float)
        anchor = tuple(float(v) for v in np.asarray(local, dtype=float) / scales)
        if not np.allclose(shape.point(anchor), local, atol=1e-9):
            raise ToolError(f"cannot express point {local} as an anchor on part {name!r}")
        return anchor  # type: ignore[return-value]

    # ----------------------------------------------------------------- keypoints, result
    def keypoint(self, name: str, part: str, point: Sequence[float]) -> None:
        """Anchor keypoint ``name`` on ``part`` at the tool-frame ``point`` (3,) [m]."""
        point = np.asarray(point, dtype=float)
        pose = self._poses[part]
        local = pose[:3, :3].T @ (point - pose[:3, 3])
        self._keypoints[name] = (part, self._anchor(part, local))
        self._targets[name] = point

    def assembly(self) -> Assembly:
        """The part tree; checks that it reproduces every placement and keypoint."""
        assembly = Assembly(self._parts, self._keypoints)
        poses = assembly.world_transforms()
        for name, pose in self._poses.items():
            if not np.allclose(poses[name], pose, atol=1e-9):
                raise ToolError(f"part {name!r} did not land where it was placed")
        for name, point in assembly.keypoints_in_tool_frame().items():
            if not np.allclose(point, self._targets[name], atol=1e-9):
                raise ToolError(f"keypoint {name!r} did not land where it was placed")
        return assembly


def finish_tool(builder: PartBuilder, *, name: str, task: str, paper_name: str, mass: float,
                material: str, hollow: bool, ground_truth: Mapping[str, float] | None = None,
                extra: Mapping[str, object] | None = None) -> Tool:
    """Build the Tool of a library object and attach its metadata.

    Args:
        builder: The object's parts and keypoints.
        name: Registry name (snake_case).
        task: ``"pull"``, ``"scoop"`` or ``"reach"``.
        paper_name: The object's name in the paper, e.g. ``"blue iron crowbar"``.
        mass: Total mass [kg].
        material: Key of :data:`MATERIALS`; it sets the friction coefficient.
        hollow: Whether the object encloses an open cavity or an open underside that its
            collision geometry keeps empty.
        ground_truth: Feature values of the task's source-tool features, less ``mass`` (added
            here). For ``"reach"`` leave it None: the values are measured from the built tool.
        extra: More metadata entries.

    Returns:
        The tool, with ``metadata`` holding ``ground_truth``, ``material``, ``hollow``,
        ``paper_name``, ``task``, ``part_roles`` and ``extra``'s entries.
    """
    mat = MATERIALS[material]
    meta: dict[str, object] = {"paper_name": paper_name, "task": task, "material": mat.name,
                               "hollow": bool(hollow), "part_roles": dict(builder.roles)}
    meta.update(extra or {})
    tool = Tool.from_assembly(builder.assembly(), mass=mass, name=name, friction=mat.friction,
                              metadata=meta)
    values = dict(reach_ground_truth(tool) if ground_truth is None else ground_truth)
    values["mass"] = float(mass)
    expected = TASK_FEATURES[task]
    if set(values) != set(expected):
        raise ToolError(f"{name}: ground truth has features {sorted(values)}, expected "
                        f"{sorted(expected)}")
    bad = [k for k, v in values.items() if not np.isfinite(v)]
    if bad:
        raise ToolError(f"{name}: ground-truth features {bad} are not finite")
    meta["ground_truth"] = {k: float(values[k]) for k in expected}
    final = dataclasses.replace(tool, metadata=meta)
    for key in ("_collision", "_unit_inertia"):  # geometry caches stay valid
        if key in tool.__dict__:
            final.__dict__[key] = tool.__dict__[key]
    return final


def reach_ground_truth(tool: Tool) -> dict[str, float]:
    """The reach features of a platform, measured from its mesh and its simulated inertia.

    See :data:`FEATURE_NOTES` for the definitions. ``mass`` is not included.
    """
    vertices = np.asarray(tool.mesh.vertices)
    z_min, z_max = vertices[:, 2].min(), vertices[:, 2].max()
    base = vertices[vertices[:, 2] <= z_min + 0.02]
    top = vertices[vertices[:, 2] >= z_max - 0.005]
    base_extent = base.max(axis=0) - base.min(axis=0)
    top_extent = top.max(axis=0) - top.min(axis=0)
    com, _ = tool.inertia()
    return {"footprint_width": float(base_extent[1]), "footprint_depth": float(base_extent[0]),
            "overall_height": float(z_max - z_min),
            "top_surface_area": float(top_extent[0] * top_extent[1]),
            "center_of_mass": float(com[2] - z_min)}
