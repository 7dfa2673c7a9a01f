"""The tool model: a mesh [m], a mass [kg], named keypoints, optional parts and friction.

A :class:`Tool` is immutable and validated on construction: bad input raises
:class:`~toolanalogy_envs.errors.ToolError` with a message that names the problem and the fix.

Tool frame convention (every env relies on it, so any mesh in this convention works):
    * z points up when the tool rests in its natural pose on a flat surface; the env places the
      tool at an (x, y) and a yaw it draws, and lowers it until its lowest point touches the
      surface.
    * For stick-like tools x runs along the long axis, from the grasp end to the working end.
    * Keypoints are points on or inside the tool, in the same frame: at least ``grasp`` (where the
      gripper closes) and ``contact`` (where the tool meets the task object).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import pathlib
import re
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import trimesh

from toolanalogy_envs.assembly import Assembly, CollisionShape
from toolanalogy_envs.collision import (
    DecompositionSettings,
    cached_arrays,
    convex_hulls,
    exact_digest,
    mesh_digest,
)
from toolanalogy_envs.errors import ToolError

__all__ = ["REQUIRED_KEYPOINTS", "Tool"]

REQUIRED_KEYPOINTS = ("grasp", "contact")
SUPPORTED_FORMATS = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
# A file's up axis -> the rotation (3, 3) that takes its coordinates to the tool frame (z up).
# Y-up files (Blender, glTF, many scanners) turn +90 deg about x: (x, y, z) -> (x, -z, y).
UP_AXES = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}
_MAX_EXTENT = 5.0  # [m] larger than any tool a Panda or a Spot can use: probably millimetres
_MIN_EXTENT = 0.005  # [m]
_KEYPOINT_TOLERANCE = 0.02  # [m] how far off the surface a keypoint may lie (outside the mesh)


def _as_point(name: str, value: Sequence[float]) -> np.ndarray:
    point = np.asarray(value, dtype=np.float64).reshape(-1)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ToolError(f"keypoint {name!r} must be 3 finite numbers [m], got {value!r}")
    point.setflags(write=False)
    return point


def _check_mass(mass: float) -> float:
    try:
        value = float(mass)
    except (TypeError, ValueError):
        raise ToolError(f"mass must be a number in kg, got {mass!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise ToolError(
            f"mass must be a positive, finite number of kilograms, got {mass!r}; pass e.g. mass=0.3"
        )
    return value


@dataclasses.dataclass(frozen=True, eq=False)
class Tool:
    """A rigid tool: geometry [m], mass [kg], keypoints and optional named parts.

    Use the constructors (:meth:`from_file`, :meth:`from_trimesh`, :meth:`from_assembly`)
    rather than the dataclass fields directly; they validate and normalise input.

    Attributes:
        name: Human-readable name.
        mesh: The whole tool's triangle mesh [m] in the tool frame.
        mass: Total mass [kg].
        keypoints: ``{name: (3,) point [m]}`` in the tool frame; always has grasp and contact.
        parts: ``{part name: sub-mesh [m]}`` in the tool frame (empty for an unsegmented mesh).
        friction: Sliding friction coefficient of the tool's surface.
        primitives: Exact convex collision pieces, or None to decompose ``mesh`` with CoACD.
        assembly: The part tree the tool was built from, if any.
        metadata: Free-form facts about the object (its library entry, its source).
    """

    name: str
    mesh: trimesh.Trimesh
    mass: float
    keypoints: Mapping[str, np.ndarray]
    parts: Mapping[str, trimesh.Trimesh] = dataclasses.field(default_factory=dict)
    friction: float = 1.0
    primitives: tuple[CollisionShape, ...] | None = None
    assembly: Assembly | None = None
    metadata: Mapping[str, object] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _check_mass(self.mass))
        _validate_mesh(self.mesh, self.name)
        if not np.isfinite(self.friction) or self.friction <= 0:
            raise ToolError(f"friction must be a positive coefficient, got {self.friction!r}")
        points = {k: _as_point(k, v) for k, v in self.keypoints.items()}
        missing = [k for k in REQUIRED_KEYPOINTS if k not in points]
        if missing:
            raise ToolError(
                f"tool {self.name!r} lacks keypoints {missing}; pass keypoints="
                "{'grasp': (x, y, z), 'contact': (x, y, z)} in metres, tool frame"
            )
        object.__setattr__(self, "keypoints", points)
        _check_keypoints_on_mesh(self.mesh, points, self.name)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_trimesh(
        cls,
        mesh: trimesh.Trimesh,
        *,
        mass: float,
        keypoints: Mapping[str, Sequence[float]],
        name: str = "tool",
        parts: Mapping[str, trimesh.Trimesh] | None = None,
        friction: float = 1.0,
        scale: float = 1.0,
        up: str = "z",
    ) -> Tool:
        """A tool from a mesh; collision comes from CoACD hulls.

        The mesh, its parts and the keypoints are all given in the same coordinates: metres
        after ``scale``, and z up unless ``up="y"`` (then they are turned to z up).
        """
        if not isinstance(mesh, trimesh.Trimesh):
            raise ToolError(
                f"expected a trimesh.Trimesh, got {type(mesh).__name__}; "
                "load scenes with trimesh.load(..., force='mesh')"
            )
        if not np.isfinite(scale) or scale <= 0:
            raise ToolError(f"scale must be a positive number, got {scale!r}")
        to_tool = _up_rotation(up) * scale  # exact for finite input: entries are 0 and +-scale
        kps = {k: _as_point(k, v) @ to_tool.T for k, v in keypoints.items()}
        return cls(
            name=name,
            mesh=_transformed(mesh, to_tool),
            mass=mass,
            keypoints=kps,
            parts={k: _transformed(p, to_tool) for k, p in (parts or {}).items()},
            friction=friction,
        )

    @classmethod
    def from_file(
        cls,
        path: str | pathlib.Path,
        *,
        mass: float,
        keypoints: Mapping[str, Sequence[float]],
        scale: float = 1.0,
        name: str | None = None,
        friction: float = 1.0,
        up: str = "z",
    ) -> Tool:
        """Load a tool mesh from an obj, stl, ply, glb/gltf or off file.

        Vertices at the same position are merged (an STL stores each triangle's corners
        apart), and vertices that are not finite are dropped with their faces.

        Args:
            path: Mesh file. Its coordinates times ``scale`` are metres.
            mass: Total mass [kg].
            keypoints: At least ``grasp`` and ``contact`` (3,), in the file's coordinates and
                units (they get the same ``scale`` and ``up`` turn as the mesh).
            scale: Factor to metres, e.g. 0.001 for a file in millimetres.
            name: Tool name; defaults to the file's stem.
            friction: Sliding friction coefficient.
            up: The file's up axis: ``"z"`` (the tool frame's own) or ``"y"`` (Blender, glTF
                and many scanners), which is turned +90 deg about x: (x, y, z) -> (x, -z, y).
        """
        _up_rotation(up)  # a bad value fails before the file is read
        path = pathlib.Path(path)
        if not path.exists():
            raise ToolError(f"mesh file {str(path)!r} does not exist; check the path")
        if path.suffix.lower() not in SUPPORTED_FORMATS:
            raise ToolError(
                f"unsupported mesh format {path.suffix!r} for {str(path)!r}; "
                f"use one of {', '.join(SUPPORTED_FORMATS)}"
            )
        try:
            mesh = load_mesh(path)
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise ToolError(f"could not read mesh {str(path)!r}: {exc}; check the file") from exc
        if len(mesh.faces) == 0:
            raise ToolError(f"mesh file {str(path)!r} holds no triangles; export a triangle mesh")
        return cls.from_trimesh(
            mesh,
            mass=mass,
            keypoints=keypoints,
            name=name or path.stem,
            friction=friction,
            scale=scale,
            up=up,
        )

    @classmethod
    def from_assembly(
        cls,
        assembly: Assembly,
        *,
        mass: float,
        name: str,
        friction: float = 1.0,
        extra_keypoints: Mapping[str, Sequence[float]] | None = None,
        metadata: Mapping[str, object] | None = None,
    ) -> Tool:
        """A tool from a part tree; primitive parts collide as exact MuJoCo primitives."""
        parts = assembly.to_meshes()
        mesh = trimesh.util.concatenate(list(parts.values()))
        keypoints = dict(assembly.keypoints_in_tool_frame())
        keypoints.update(
            {k: np.asarray(v, dtype=float) for k, v in (extra_keypoints or {}).items()}
        )
        shapes = assembly.collision_shapes()
        return cls(
            name=name,
            mesh=mesh,
            mass=mass,
            keypoints=keypoints,
            parts=parts,
            friction=friction,
            primitives=None if shapes is None else tuple(shapes),
            assembly=assembly,
            metadata=dict(metadata or {}),
        )

    # ----------------------------------------------------------------- variants
    def with_mass(self, kg: float) -> Tool:
        """The same tool with another total mass [kg] (geometry caches are shared)."""
        tool = dataclasses.replace(self, mass=_check_mass(kg))
        for key in ("_collision", "_unit_inertia", "_hull_vertices"):
            if key in self.__dict__:
                tool.__dict__[key] = self.__dict__[key]
        return tool

    def with_name(self, name: str) -> Tool:
        """The same tool under another name (the content hash ignores names)."""
        return dataclasses.replace(self, name=name)

    # ----------------------------------------------------------------- derived data
    @property
    def extent(self) -> np.ndarray:
        """Axis-aligned bounding-box size (3,) [m] in the tool frame."""
        return np.asarray(self.mesh.extents, dtype=float)

    @functools.cached_property
    def content_hash(self) -> str:
        """SHA-256 over everything that changes a rollout: geometry, mass, keypoints, friction."""
        h = hashlib.sha256(mesh_digest(self.mesh).encode())
        h.update(np.float64(self.mass).tobytes())
        h.update(np.float64(self.friction).tobytes())
        for key in sorted(self.keypoints):
            h.update(key.encode())
            h.update(np.round(self.keypoints[key], 7).tobytes())
        for shape in self.collision_shapes():
            h.update(json.dumps([shape.kind, shape.size, shape.pos, shape.quat]).encode())
            if shape.vertices is not None:
                h.update(np.round(shape.vertices, 7).tobytes())
        return h.hexdigest()

    def collision_shapes(self) -> tuple[CollisionShape, ...]:
        """Convex collision pieces in the tool frame: the primitives, else cached CoACD hulls."""
        cached = self.__dict__.get("_collision")
        if cached is None:
            if self.primitives is not None:
                cached = tuple(self.primitives)
            else:
                cached = tuple(
                    CollisionShape(
                        "mesh", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), hull
                    )
                    for hull in convex_hulls(self.mesh, DecompositionSettings())
                )
            self.__dict__["_collision"] = cached
        return cached

    def inertia(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre of mass (3,) [m] and inertia tensor about it (3, 3) [kg m^2], tool frame.

        Computed from the collision geometry at uniform density and scaled to :attr:`mass`, so a
        hollow object (hollow in its collision hulls) gets a hollow object's inertia and a mesh
        that is not watertight still gets a well-defined one. The unit-mass values are kept in
        the disk cache under the collision shapes' exact bytes (:func:`cached_arrays`).
        """
        cached = self.__dict__.get("_unit_inertia")
        if cached is None:
            shapes = self.collision_shapes()
            key = exact_digest(_INERTIA_VERSION, *(
                part for shape in shapes for part in (
                    json.dumps([shape.kind, shape.size, shape.pos, shape.quat]),
                    np.empty(0) if shape.vertices is None
                    else np.asarray(shape.vertices, dtype=np.float64))))
            arrays = cached_arrays("inertia", key, lambda: _unit_inertia(self.name, shapes))
            cached = (arrays["com"], arrays["tensor"])
            self.__dict__["_unit_inertia"] = cached
        com, unit = cached
        return com.copy(), unit * self.mass

    def hull_vertices(self) -> np.ndarray:
        """Vertices (n, 3) [m] of the convex hull of :attr:`mesh`, tool frame (read only).

        Kept in the disk cache under the mesh's exact bytes (:func:`cached_arrays`)."""
        cached = self.__dict__.get("_hull_vertices")
        if cached is None:
            mesh = self.mesh
            key = exact_digest(_HULL_VERSION, np.asarray(mesh.vertices, dtype=np.float64),
                               np.asarray(mesh.faces, dtype=np.int64))
            cached = cached_arrays("hull", key, lambda: {
                "vertices": np.asarray(mesh.convex_hull.vertices, dtype=np.float64)})["vertices"]
            cached.flags.writeable = False
            self.__dict__["_hull_vertices"] = cached
        return cached

    def rest_height(self) -> float:
        """Height [m] of the tool-frame origin above a surface the tool rests on (= -min z)."""
        return float(-self.mesh.bounds[0, 2])

    def describe(self) -> dict[str, object]:
        """A JSON-ready summary: name, mass [kg], extent [m], keypoints [m], parts."""
        return {
            "name": self.name,
            "mass": self.mass,
            "extent": self.extent.round(4).tolist(),
            "keypoints": {k: v.round(4).tolist() for k, v in self.keypoints.items()},
            "parts": sorted(self.parts),
            "friction": self.friction,
        }

    def __getstate__(self) -> dict:
        # Meshes travel as plain geometry: a pickled trimesh carries caches (a spatial index)
        # that do not survive the round trip.
        state = dict(self.__dict__)
        state["mesh"] = _mesh_state(self.mesh)
        state["parts"] = {k: _mesh_state(v) for k, v in self.parts.items()}
        return state

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        state["mesh"] = _mesh_from_state(state["mesh"])
        state["parts"] = {k: _mesh_from_state(v) for k, v in state["parts"].items()}
        self.__dict__.update(state)

    def __repr__(self) -> str:
        ext = "x".join(f"{e:.3f}" for e in self.extent)
        parts = sorted(self.parts)
        return f"Tool({self.name!r}, mass={self.mass:.3f} kg, extent={ext} m, parts={parts})"


def _mesh_state(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return (np.asarray(mesh.vertices).copy(), np.asarray(mesh.faces).copy())


def _mesh_from_state(state: tuple[np.ndarray, np.ndarray]) -> trimesh.Trimesh:
    vertices, faces = state
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _validate_mesh(mesh: trimesh.Trimesh, name: str) -> None:
    if not isinstance(mesh, trimesh.Trimesh):
        raise ToolError(f"tool {name!r}: mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        raise ToolError(
            f"tool {name!r}: the mesh is empty (no vertices or faces); give a mesh with triangles"
        )
    if not np.all(np.isfinite(mesh.vertices)):
        bad = int((~np.isfinite(mesh.vertices)).any(axis=1).sum())
        raise ToolError(
            f"tool {name!r}: {bad} mesh vertices are NaN or infinite; repair or re-export the mesh"
        )
    extent = float(np.max(mesh.extents))
    if extent > _MAX_EXTENT:
        raise ToolError(
            f"tool {name!r} is {extent:.1f} units across, which as metres is larger than any tool "
            f"a robot here can carry; the mesh is probably in millimetres (pass scale=0.001) or "
            f"centimetres (scale=0.01)"
        )
    if extent < _MIN_EXTENT:
        raise ToolError(
            f"tool {name!r} is only {extent * 1000:.2f} mm across; the mesh is "
            "probably in other units: pass scale= to convert it to metres"
        )


def _check_keypoints_on_mesh(
    mesh: trimesh.Trimesh, keypoints: Mapping[str, np.ndarray], name: str
) -> None:
    names = list(keypoints)
    distances = surface_distances(mesh, np.array([keypoints[k] for k in names]))
    tolerance = max(_KEYPOINT_TOLERANCE, 0.02 * float(np.max(mesh.extents)))
    for kp, dist in zip(names, distances, strict=True):
        # Inside a closed mesh is fine at any depth. Asked only when the distance fails: the
        # ray test builds a spatial index, which takes seconds on a large scan.
        point = keypoints[kp]
        if dist > tolerance and not (mesh.is_watertight and mesh.contains(point[None])[0]):
            raise ToolError(
                f"tool {name!r}: keypoint {kp!r} at {np.round(point, 3).tolist()} m lies "
                f"{dist * 100:.1f} cm from the mesh surface (allowed: {tolerance * 100:.1f} cm); "
                "give keypoints on the tool, in the mesh's frame and units"
            )


def surface_distances(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Exact distances (k,) [m] from points (k, 3) to a mesh's surface.

    The same as a brute-force search (trimesh's r-tree query, seconds to build on a 250k-face
    scan, can miss the nearest face by a few microns): the nearest vertex bounds a point's
    distance, so only faces with a corner within that bound plus the longest edge from that
    corner can hold the closest point, and only those are measured exactly.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    first = vertices[faces[:, 0]]
    reach = np.sqrt(
        max(
            float(np.max(np.sum((vertices[faces[:, 1]] - first) ** 2, axis=1))),
            float(np.max(np.sum((vertices[faces[:, 2]] - first) ** 2, axis=1))),
        )
    )
    on_surface = np.zeros(len(vertices), dtype=bool)  # a vertex no face uses bounds nothing
    on_surface[faces] = True
    out = np.empty(len(points))
    for i, point in enumerate(np.asarray(points, dtype=np.float64).reshape(-1, 3)):
        squared = np.sum((vertices - point) ** 2, axis=1)
        radius = np.sqrt(np.min(squared[on_surface])) + reach
        near = np.flatnonzero(squared[faces[:, 0]] <= radius**2 * (1.0 + 1e-9))
        corners = vertices[faces[near]]
        closest = trimesh.triangles.closest_point(corners, np.tile(point, (len(near), 1)))
        out[i] = np.sqrt(np.min(np.sum((closest - point) ** 2, axis=1)))
    return out


def load_mesh(path: str | pathlib.Path) -> trimesh.Trimesh:
    """A mesh file's triangles as one mesh [file units], vertices merged by position.

    Equal to ``trimesh.load(path, force="mesh", process=True)`` for files without per-vertex
    normals or texture coordinates (at whose seams trimesh keeps vertices apart), and several
    times faster on large scans: PLY and STL go straight to trimesh's format readers, simple
    OBJ files (``v`` and triangle ``f`` lines) to a vectorised reader, and only the cleaning
    collision needs follows (non-finite vertices dropped with their faces, coincident
    vertices merged). A mesh without triangles comes back empty.
    """
    path = pathlib.Path(path)
    arrays = _read_arrays(path)
    if arrays is None:  # other formats, and files the fast readers leave to trimesh
        loaded = trimesh.load(path, force="mesh", process=False)
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            return trimesh.Trimesh()  # a point cloud or an empty scene: no triangles
        arrays = (loaded.vertices, loaded.faces)
    vertices = np.asarray(arrays[0], dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(arrays[1], dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return trimesh.Trimesh()
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        faces = faces[finite[faces].all(axis=1)]
    vertices, faces = merge_vertices(vertices, faces)
    return trimesh.Trimesh(vertices, faces, process=False)


def _read_arrays(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices (n, 3) and triangles (m, 3) of a PLY, STL or simple OBJ file, else None."""
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return _read_simple_obj(path)
    if suffix not in (".ply", ".stl"):
        return None
    from trimesh.exchange import ply, stl

    with open(path, "rb") as file:
        kwargs = (ply.load_ply if suffix == ".ply" else stl.load_stl)(file)
    vertices, faces = kwargs.get("vertices"), kwargs.get("faces")
    if vertices is None or faces is None or np.shape(faces)[1:] != (3,):
        return None  # a point cloud, polygons, several solids: trimesh.load handles those
    return vertices, faces


_OBJ_IGNORED = (b"#", b"o ", b"g ", b"s ", b"mtllib", b"usemtl")  # no effect on geometry


def _read_simple_obj(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray] | None:
    """An OBJ of ``v x y z`` and ``f a b c`` lines (``a/t/n`` allowed) read with numpy.

    None for anything else (texture or normal records, polygons, negative indices, several
    objects), which trimesh's reader then handles; on the files it reads, the result is the
    same as trimesh's.
    """
    lines = path.read_bytes().splitlines()
    v_lines = [line[2:] for line in lines if line[:2] == b"v "]
    f_lines = [line[2:] for line in lines if line[:2] == b"f "]
    rest = [line.strip() for line in lines if line[:2] not in (b"v ", b"f ")]
    objects = sum(line[:2] in (b"o ", b"g ") for line in rest)
    if objects > 1 or any(line and not line.startswith(_OBJ_IGNORED) for line in rest):
        return None
    joined = b" ".join(f_lines)
    if b"/" in joined:
        joined = re.sub(rb"/\S*", b"", joined)
    with warnings.catch_warnings():
        # fromstring stops at the first token that is not a number, with a warning; the
        # length checks below see that.
        warnings.simplefilter("ignore")
        coords = np.fromstring(b" ".join(v_lines), dtype=np.float64, sep=" ")
        index = np.fromstring(joined, dtype=np.int64, sep=" ")
    if len(coords) != 3 * len(v_lines) or len(index) != 3 * len(f_lines):
        return None  # colours after x y z, polygons, comments at line ends
    if len(index) and (index.min() < 1 or index.max() > len(v_lines)):
        return None
    return coords.reshape(-1, 3), index.reshape(-1, 3) - 1


def merge_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices (n, 3) at the same position (to 1e-8 units) and drop unreferenced ones.

    The same result as trimesh's ``merge_vertices`` (first occurrences kept, in their order),
    with a hash sort of one integer per vertex instead of a sort of 24-byte rows.
    """
    used = np.zeros(len(vertices), dtype=bool)
    used[faces] = True
    index = np.flatnonzero(used)
    digits = trimesh.util.decimal_to_digits(trimesh.tol.merge)
    rows = np.round(vertices[index] * 10.0**digits).astype(np.int64)
    keys = _row_hash(rows)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    new_key = np.r_[True, sorted_keys[1:] != sorted_keys[:-1]]
    starts = np.flatnonzero(new_key)
    group = np.cumsum(new_key) - 1  # group of each sorted row
    ordered = rows[order]
    if np.any(np.any(ordered[1:] != ordered[:-1], axis=1) & ~new_key[1:]):
        # Two positions share a hash (improbable): fall back to trimesh's exact row sort.
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        mesh.merge_vertices()
        return np.asarray(mesh.vertices), np.asarray(mesh.faces)
    first = np.minimum.reduceat(order, starts)  # each position's first occurrence
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    new_index = np.zeros(len(vertices), dtype=np.int64)
    new_index[index[order]] = rank[group]
    return vertices[index[np.sort(first)]], new_index[faces]


def _row_hash(rows: np.ndarray) -> np.ndarray:
    """A 64-bit hash (n,) of integer rows (n, 3): multiply-xorshift per column, wrapping."""
    h = np.full(len(rows), 0x9E3779B97F4A7C15, dtype=np.uint64)
    for column, odd in zip(rows.T, _ROW_MIX, strict=True):
        h = (h ^ column.astype(np.uint64)) * np.uint64(odd)
        h ^= h >> np.uint64(31)
    return h


_ROW_MIX = (0xBF58476D1CE4E5B9, 0x94D049BB133111EB, 0xC2B2AE3D27D4EB4F)  # odd 64-bit constants


def _up_rotation(up: str) -> np.ndarray:
    key = up.lower() if isinstance(up, str) else up
    if key not in UP_AXES:
        raise ToolError(
            f"up must be one of {', '.join(repr(k) for k in UP_AXES)} (the file's up axis), "
            f"got {up!r}"
        )
    return UP_AXES[key]


def _transformed(mesh: trimesh.Trimesh, matrix: np.ndarray) -> trimesh.Trimesh:
    """A copy of a mesh's geometry with its vertices multiplied by ``matrix`` (3, 3)."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.array_equal(matrix, np.eye(3)):
        vertices = vertices @ matrix.T
    return trimesh.Trimesh(vertices.copy(), np.asarray(mesh.faces).copy(), process=False)


_INERTIA_VERSION = "unit-inertia-v1"  # change when _unit_inertia computes otherwise
_HULL_VERSION = "trimesh-hull-v1"  # change when hull_vertices computes otherwise


def _unit_inertia(name: str, shapes: Sequence[CollisionShape]) -> dict[str, np.ndarray]:
    """Centre of mass (3,) [m] and inertia per unit mass about it (3, 3) [m^2] of convex
    shapes of uniform density."""
    solids = [s.to_trimesh() for s in shapes]
    volumes = np.array([abs(s.volume) for s in solids])
    total = volumes.sum()
    if total <= 0:
        raise ToolError(f"tool {name!r} has no collision volume")
    com = sum(v * s.center_mass for v, s in zip(volumes, solids, strict=True)) / total
    tensor = np.zeros((3, 3))
    for volume, solid in zip(volumes, solids, strict=True):
        # Inertia per unit mass about the solid's own centre, shifted to the common com.
        local = solid.moment_inertia / max(solid.mass, 1e-12)
        r = solid.center_mass - com
        tensor += (volume / total) * (local + (r @ r) * np.eye(3) - np.outer(r, r))
    return {"com": com, "tensor": tensor}
