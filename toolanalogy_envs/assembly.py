"""Part trees: tools built from primitive or mesh parts attached at frames.

A :class:`Part` owns one :class:`Shape` and hangs from its parent at an *anchor*: a point given
in the parent's normalised shape coordinates. Keypoints are anchored the same way. Because every
attachment is normalised, editing a shape (a longer shaft, a wider head) moves its children and
its keypoints with it, with no bookkeeping by the editor.

Shape coordinates. Every shape starts at its own local origin and extends along its local +x:
it spans ``x in [0, length]``, and is centred in y and z. A normalised anchor ``(a, b, c)`` maps
to ``(a * length, b * half_width_y, c * half_width_z)``, so ``(1, 0, 0)`` is the far end on the
axis, ``(0.5, 0, 1)`` is the middle of the top face.

Example:
    >>> shaft = Part("shaft", Cylinder(radius=0.0125, length=0.4))
    >>> blade = Part("blade", Box((0.2, 0.06, 0.02)), parent="shaft", anchor=(1, 0, 0),
    ...              rpy=(0, 0, 1.9))
    >>> stick = Assembly([shaft, blade], {"grasp": ("shaft", (0.1, 0, 0)),
    ...                                   "contact": ("blade", (0.5, 1, 0))})
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import ClassVar

import numpy as np
import trimesh

from toolanalogy_envs.errors import ToolError, UnknownNameError

__all__ = [
    "Assembly",
    "BowlShell",
    "Box",
    "Capsule",
    "CollisionShape",
    "Cylinder",
    "MeshShape",
    "Part",
    "Shape",
    "Sphere",
    "rpy_to_matrix",
]

Vec3 = tuple[float, float, float]


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """Rotation matrix (3, 3) from roll, pitch, yaw [rad]: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) in MuJoCo's (w, x, y, z) order from a rotation matrix (3, 3)."""
    quat = trimesh.transformations.quaternion_from_matrix(_homogeneous(rot, np.zeros(3)))
    return quat / np.linalg.norm(quat)


def _homogeneous(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    mat = np.eye(4)
    mat[:3, :3] = rot
    mat[:3, 3] = pos
    return mat


@dataclasses.dataclass(frozen=True)
class CollisionShape:
    """One convex collision geom of a tool, in the tool frame.

    Attributes:
        kind: MuJoCo geom type: ``"box"``, ``"cylinder"``, ``"capsule"``, ``"sphere"`` or
            ``"mesh"`` (a convex hull given by ``vertices``).
        size: MuJoCo ``size`` (3,) [m]: half-lengths for a box; (radius, half-length, 0) for a
            cylinder or capsule along the geom's z; (radius, 0, 0) for a sphere; unused for mesh.
        pos: Geom centre (3,) [m] in the tool frame.
        quat: Geom orientation (4,), (w, x, y, z), in the tool frame.
        vertices: Hull vertices (n, 3) [m] in the tool frame, for ``kind == "mesh"``.
        part: Name of the part the shape belongs to ("" when the tool has no parts).
    """

    kind: str
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    vertices: np.ndarray | None = None
    part: str = ""

    def volume(self) -> float:
        """Volume of the shape [m^3]."""
        return float(self.to_trimesh().volume)

    def to_trimesh(self) -> trimesh.Trimesh:
        """The shape as a closed triangle mesh in the tool frame."""
        if self.kind == "mesh":
            assert self.vertices is not None
            return trimesh.convex.convex_hull(self.vertices)
        sx, sy, sz = self.size
        if self.kind == "box":
            mesh = trimesh.creation.box(extents=(2 * sx, 2 * sy, 2 * sz))
        elif self.kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=sx, height=2 * sy, sections=24)
        elif self.kind == "capsule":
            mesh = trimesh.creation.capsule(radius=sx, height=2 * sy, count=[12, 12])
        elif self.kind == "sphere":
            mesh = trimesh.creation.icosphere(subdivisions=2, radius=sx)
        else:
            raise ToolError(f"unknown collision shape kind {self.kind!r}")
        rot = trimesh.transformations.quaternion_matrix(self.quat)
        rot[:3, 3] = self.pos
        mesh.apply_transform(rot)
        return mesh


class Shape:
    """A part's geometry in its own frame: it spans x in [0, length] and is centred in y, z."""

    kind: ClassVar[str] = "shape"

    @property
    def half_widths(self) -> tuple[float, float, float]:
        """(length, half-width in y, half-width in z) [m]: the scales of normalised anchors."""
        raise NotImplementedError

    def point(self, anchor: Sequence[float]) -> np.ndarray:
        """Local position (3,) [m] of a normalised anchor (a, b, c); see the module docstring."""
        length, hy, hz = self.half_widths
        a, b, c = (float(v) for v in anchor)
        return np.array([a * length, b * hy, c * hz])

    def mesh(self) -> trimesh.Trimesh:
        """A closed (where possible) triangle mesh in the part frame."""
        raise NotImplementedError

    def convex_pieces(self) -> list[CollisionShape] | None:
        """Exact convex collision pieces in the part frame, or None to decompose the mesh."""
        return None

    def params(self) -> dict[str, float]:
        """Named scalar parameters [m], the quantities an editor may change."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def replace(self, **changes: float) -> Shape:
        """A copy with some parameters changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def _check_positive(self, **dims: float) -> None:
        for name, value in dims.items():
            if not np.isfinite(value) or value <= 0:
                raise ToolError(
                    f"{type(self).__name__}.{name} must be a positive length in metres, got "
                    f"{value!r}; pass a value > 0"
                )


@dataclasses.dataclass(frozen=True)
class Box(Shape):
    """A cuboid of full extents ``size = (lx, ly, lz)`` [m]; x from 0 to lx."""

    size: Vec3
    kind: ClassVar[str] = "box"

    def __post_init__(self) -> None:
        self._check_positive(lx=self.size[0], ly=self.size[1], lz=self.size[2])

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return (self.size[0], self.size[1] / 2, self.size[2] / 2)

    def params(self) -> dict[str, float]:
        return {"lx": self.size[0], "ly": self.size[1], "lz": self.size[2]}

    def replace(self, **changes: float) -> Box:
        size = [
            changes.pop("lx", self.size[0]),
            changes.pop("ly", self.size[1]),
            changes.pop("lz", self.size[2]),
        ]
        if changes:
            raise ToolError(f"Box has no parameters {sorted(changes)}; valid: lx, ly, lz")
        return Box(tuple(float(s) for s in size))  # type: ignore[arg-type]

    def mesh(self) -> trimesh.Trimesh:
        mesh = trimesh.creation.box(extents=self.size)
        mesh.apply_translation((self.size[0] / 2, 0, 0))
        return mesh

    def convex_pieces(self) -> list[CollisionShape]:
        half = tuple(s / 2 for s in self.size)
        return [CollisionShape("box", half, (half[0], 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))]


_X_TO_Z = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)  # rotates a geom's z axis onto the part's x


@dataclasses.dataclass(frozen=True)
class Cylinder(Shape):
    """A round rod of ``radius`` and ``length`` [m] along local x."""

    radius: float
    length: float
    kind: ClassVar[str] = "cylinder"

    def __post_init__(self) -> None:
        self._check_positive(radius=self.radius, length=self.length)

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return (self.length, self.radius, self.radius)

    def mesh(self) -> trimesh.Trimesh:
        mesh = trimesh.creation.cylinder(radius=self.radius, height=self.length, sections=24)
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
        mesh.apply_translation((self.length / 2, 0, 0))
        return mesh

    def convex_pieces(self) -> list[CollisionShape]:
        return [
            CollisionShape(
                "cylinder",
                (self.radius, self.length / 2, 0.0),
                (self.length / 2, 0.0, 0.0),
                _X_TO_Z,
            )
        ]


@dataclasses.dataclass(frozen=True)
class Capsule(Shape):
    """A rod with hemispherical ends; ``length`` [m] is the full length including the caps."""

    radius: float
    length: float
    kind: ClassVar[str] = "capsule"

    def __post_init__(self) -> None:
        self._check_positive(radius=self.radius, length=self.length)
        if self.length < 2 * self.radius:
            raise ToolError(
                f"Capsule length {self.length} m is shorter than its diameter "
                f"{2 * self.radius} m; use a Sphere or a longer length"
            )

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return (self.length, self.radius, self.radius)

    def mesh(self) -> trimesh.Trimesh:
        mesh = trimesh.creation.capsule(
            radius=self.radius, height=self.length - 2 * self.radius, count=[16, 16]
        )
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
        mesh.apply_translation((self.length / 2, 0, 0))
        return mesh

    def convex_pieces(self) -> list[CollisionShape]:
        half = self.length / 2 - self.radius
        return [
            CollisionShape(
                "capsule", (self.radius, max(half, 1e-6), 0.0), (self.length / 2, 0.0, 0.0), _X_TO_Z
            )
        ]


@dataclasses.dataclass(frozen=True)
class Sphere(Shape):
    """A ball of ``radius`` [m]; it spans x in [0, 2 radius]."""

    radius: float
    kind: ClassVar[str] = "sphere"

    def __post_init__(self) -> None:
        self._check_positive(radius=self.radius)

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return (2 * self.radius, self.radius, self.radius)

    def mesh(self) -> trimesh.Trimesh:
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=self.radius)
        mesh.apply_translation((self.radius, 0, 0))
        return mesh

    def convex_pieces(self) -> list[CollisionShape]:
        return [
            CollisionShape(
                "sphere", (self.radius, 0.0, 0.0), (self.radius, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
            )
        ]


@dataclasses.dataclass(frozen=True)
class BowlShell(Shape):
    """A concave shell: a spoon head, a scoop or a bowl, opening towards +z.

    The inner surface is the paraboloid ``z = depth * (r^2 - 1)`` over an ellipse of full
    extents ``length`` (x) by ``width`` (y), where r is the normalised elliptical radius: the rim
    lies at z = 0 and the lowest point at z = -depth. The shell is ``thickness`` thick below it.
    ``depth = 0`` gives a flat plate. Collision uses exact convex slabs, one per grid cell,
    so the concavity is kept (no convex hull fills the bowl).

    Attributes:
        length: Extent along x [m].
        width: Extent along y [m].
        depth: Bowl depth, rim to bottom [m] (>= 0).
        thickness: Wall thickness [m].
        cells: Grid resolution (along x and y) of the collision slabs.
    """

    length: float
    width: float
    depth: float
    thickness: float = 0.004
    cells: int = 6
    kind: ClassVar[str] = "bowl"

    def __post_init__(self) -> None:
        self._check_positive(length=self.length, width=self.width, thickness=self.thickness)
        if not np.isfinite(self.depth) or self.depth < 0:
            raise ToolError(f"BowlShell.depth must be >= 0 [m], got {self.depth!r}")

    @property
    def half_widths(self) -> tuple[float, float, float]:
        return (self.length, self.width / 2, max(self.depth, self.thickness))

    def params(self) -> dict[str, float]:
        return {
            "length": self.length,
            "width": self.width,
            "depth": self.depth,
            "thickness": self.thickness,
        }

    def surface_z(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Inner-surface height [m] at local (x, y) [m]; clipped to the rim outside the ellipse."""
        u = (x - self.length / 2) / (self.length / 2)
        v = y / (self.width / 2)
        r2 = np.clip(u**2 + v**2, 0.0, 1.0)
        return self.depth * (r2 - 1.0)

    def _grid(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Grid (n+1, n+1) of points covering the ellipse, squeezed radially onto it."""
        s = np.linspace(-1.0, 1.0, n + 1)
        uu, vv = np.meshgrid(s, s, indexing="ij")
        # Map the square onto the disc (Shirley-like elliptical squeeze) so the rim is exact.
        du = uu * np.sqrt(np.clip(1 - vv**2 / 2, 0, 1))
        dv = vv * np.sqrt(np.clip(1 - uu**2 / 2, 0, 1))
        return (du + 1) * self.length / 2, dv * self.width / 2

    def mesh(self) -> trimesh.Trimesh:
        """The closed surface: the inner paraboloid on a (17, 17) grid, the same grid lowered
        by ``thickness`` underneath, and the rim's side wall; every face wound outwards by
        construction (so no winding repair is needed)."""
        n = 16
        x, y = self._grid(n)
        top = np.stack([x, y, self.surface_z(x, y)], axis=-1).reshape(-1, 3)
        bottom = top - np.array([0, 0, self.thickness])
        off = (n + 1) ** 2  # index of the first bottom vertex
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        a = (i * (n + 1) + j).ravel()  # each cell's corners a (i, j), b (i+1, j), c, d (i, j+1)
        b, c, d = a + n + 1, a + n + 2, a + 1
        cells = np.stack([a, b, c, a, c, d, off + a, off + c, off + b, off + a, off + d, off + c],
                         axis=-1).reshape(-1, 3)  # two top, two bottom triangles per cell
        ring = np.concatenate([np.arange(n) * (n + 1), n * (n + 1) + np.arange(n),
                               np.arange(n, 0, -1) * (n + 1) + n, np.arange(n, 0, -1)])
        after = np.roll(ring, -1)
        sides = np.stack([ring, off + after, after, ring, off + ring, off + after],
                         axis=-1).reshape(-1, 3)
        return trimesh.Trimesh(np.vstack([top, bottom]), np.concatenate([cells, sides]),
                               process=True)

    def convex_pieces(self) -> list[CollisionShape]:
        n = self.cells
        x, y = self._grid(n)
        z = self.surface_z(x, y)
        pieces = []
        for i in range(n):
            for j in range(n):
                corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
                top = np.array([[x[c], y[c], z[c]] for c in corners])
                # The slab's top is the cell's four surface corners; it is convex because each
                # cell is planar-ish and the slab below it is extruded by the wall thickness.
                bottom = top - np.array([0.0, 0.0, self.thickness])
                pieces.append(
                    CollisionShape(
                        "mesh",
                        (0.0, 0.0, 0.0),
                        (0.0, 0.0, 0.0),
                        (1.0, 0.0, 0.0, 0.0),
                        np.vstack([top, bottom]),
                    )
                )
        return pieces


@dataclasses.dataclass(frozen=True, eq=False)
class MeshShape(Shape):
    """An arbitrary mesh [m] given in the part frame; it is decomposed with CoACD for collision.

    Anchors scale by the mesh's bounding box: ``a`` runs from its min x to its max x.
    """

    trimesh_mesh: trimesh.Trimesh
    kind: ClassVar[str] = "mesh"

    @property
    def half_widths(self) -> tuple[float, float, float]:
        ext = self.trimesh_mesh.extents
        return (float(ext[0]), float(ext[1] / 2), float(ext[2] / 2))

    def point(self, anchor: Sequence[float]) -> np.ndarray:
        lo, hi = self.trimesh_mesh.bounds
        a, b, c = (float(v) for v in anchor)
        mid = (lo + hi) / 2
        return np.array(
            [
                lo[0] + a * (hi[0] - lo[0]),
                mid[1] + b * (hi[1] - lo[1]) / 2,
                mid[2] + c * (hi[2] - lo[2]) / 2,
            ]
        )

    def params(self) -> dict[str, float]:
        return {}

    def mesh(self) -> trimesh.Trimesh:
        return self.trimesh_mesh.copy()


@dataclasses.dataclass(frozen=True)
class Part:
    """One node of a part tree.

    Attributes:
        name: Unique part name, e.g. ``"shaft"``.
        shape: The part's geometry in its own frame.
        parent: Name of the parent part, or None for the root.
        anchor: Attachment point on the parent, in the parent's normalised shape coordinates.
        rpy: Orientation of this part relative to its parent (roll, pitch, yaw) [rad].
        offset: Extra translation (3,) [m] in the parent frame, added to the anchor point.
    """

    name: str
    shape: Shape
    parent: str | None = None
    anchor: Vec3 = (1.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    offset: Vec3 = (0.0, 0.0, 0.0)


class Assembly:
    """A tree of parts plus keypoints anchored on parts.

    Args:
        parts: Parts in any order; exactly one has ``parent=None``.
        keypoints: ``{name: (part name, normalised anchor (3,))}``.
    """

    def __init__(self, parts: Iterable[Part], keypoints: Mapping[str, tuple[str, Sequence[float]]]):
        self.parts: dict[str, Part] = {}
        for part in parts:
            if part.name in self.parts:
                raise ToolError(f"duplicate part name {part.name!r}; part names must be unique")
            self.parts[part.name] = part
        roots = [p.name for p in self.parts.values() if p.parent is None]
        if len(roots) != 1:
            raise ToolError(f"an assembly needs exactly one root part (parent=None), found {roots}")
        self.root = roots[0]
        for part in self.parts.values():
            if part.parent is not None and part.parent not in self.parts:
                raise UnknownNameError("parent part", part.parent, list(self.parts))
        self.keypoints: dict[str, tuple[str, tuple[float, float, float]]] = {}
        for name, (part_name, anchor) in keypoints.items():
            if part_name not in self.parts:
                raise UnknownNameError("part", part_name, list(self.parts))
            self.keypoints[name] = (part_name, tuple(float(a) for a in anchor))  # type: ignore[assignment]
        self._order = self._topological_order()

    def _topological_order(self) -> list[str]:
        order, seen = [], set()

        def visit(name: str, stack: tuple[str, ...]) -> None:
            if name in stack:
                raise ToolError(f"the part tree has a cycle through {name!r}")
            if name in seen:
                return
            parent = self.parts[name].parent
            if parent is not None:
                visit(parent, (*stack, name))
            seen.add(name)
            order.append(name)

        for name in self.parts:
            visit(name, ())
        return order

    def children(self, name: str) -> list[str]:
        """Names of the parts attached directly to ``name``."""
        return [p.name for p in self.parts.values() if p.parent == name]

    def replace_part(self, name: str, **changes: object) -> Assembly:
        """A new assembly with one part's fields (shape, anchor, rpy, offset) replaced."""
        if name not in self.parts:
            raise UnknownNameError("part", name, list(self.parts))
        parts = [
            dataclasses.replace(p, **changes) if p.name == name else p  # type: ignore[arg-type]
            for p in self.parts.values()
        ]
        return Assembly(parts, self.keypoints)

    def world_transforms(self) -> dict[str, np.ndarray]:
        """Pose (4, 4) of every part frame in the tool frame."""
        poses: dict[str, np.ndarray] = {}
        for name in self._order:
            part = self.parts[name]
            local = _homogeneous(rpy_to_matrix(part.rpy), np.zeros(3))
            if part.parent is None:
                local[:3, 3] = np.asarray(part.offset, dtype=float)
                poses[name] = local
            else:
                parent = self.parts[part.parent]
                attach = parent.shape.point(part.anchor) + np.asarray(part.offset, dtype=float)
                local[:3, 3] = attach
                poses[name] = poses[part.parent] @ local
        return poses

    def to_meshes(self) -> dict[str, trimesh.Trimesh]:
        """Every part's mesh [m] in the tool frame."""
        poses = self.world_transforms()
        meshes = {}
        for name in self._order:
            mesh = self.parts[name].shape.mesh()
            mesh.apply_transform(poses[name])
            meshes[name] = mesh
        return meshes

    def collision_shapes(self) -> list[CollisionShape] | None:
        """Exact convex pieces of every part in the tool frame, or None if a part has none."""
        poses = self.world_transforms()
        shapes: list[CollisionShape] = []
        for name in self._order:
            pieces = self.parts[name].shape.convex_pieces()
            if pieces is None:
                return None
            pose = poses[name]
            for piece in pieces:
                rot = pose[:3, :3]
                geom_rot = trimesh.transformations.quaternion_matrix(piece.quat)[:3, :3]
                verts = None if piece.vertices is None else piece.vertices @ rot.T + pose[:3, 3]
                shapes.append(
                    CollisionShape(
                        piece.kind,
                        piece.size,
                        tuple(rot @ np.asarray(piece.pos) + pose[:3, 3]),
                        tuple(_matrix_to_quat(rot @ geom_rot)),
                        verts,
                        name,
                    )
                )
        return shapes

    def keypoints_in_tool_frame(self) -> dict[str, np.ndarray]:
        """Every keypoint (3,) [m] in the tool frame."""
        poses = self.world_transforms()
        out = {}
        for name, (part_name, anchor) in self.keypoints.items():
            local = self.parts[part_name].shape.point(anchor)
            out[name] = poses[part_name][:3, :3] @ local + poses[part_name][:3, 3]
        return out

    def to_json(self) -> list[dict]:
        """The part tree as JSON-ready nodes ``{name, shape, params, parent, children}``."""
        return [
            {
                "name": p.name,
                "shape": p.shape.kind,
                "params": p.shape.params(),
                "parent": p.parent,
                "children": self.children(p.name),
            }
            for p in (self.parts[n] for n in self._order)
        ]
