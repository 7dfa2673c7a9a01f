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
from collections.abc import Mapping, Sequence

import numpy as np
import trimesh

from toolanalogy_envs.assembly import Assembly, CollisionShape
from toolanalogy_envs.collision import DecompositionSettings, convex_hulls, mesh_digest
from toolanalogy_envs.errors import ToolError

__all__ = ["REQUIRED_KEYPOINTS", "Tool"]

REQUIRED_KEYPOINTS = ("grasp", "contact")
SUPPORTED_FORMATS = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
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
    ) -> Tool:
        """A tool from a mesh [m] (after ``scale``); collision comes from CoACD hulls."""
        if not isinstance(mesh, trimesh.Trimesh):
            raise ToolError(
                f"expected a trimesh.Trimesh, got {type(mesh).__name__}; "
                "load scenes with trimesh.load(..., force='mesh')"
            )
        if not np.isfinite(scale) or scale <= 0:
            raise ToolError(f"scale must be a positive number, got {scale!r}")
        mesh = mesh.copy()
        if scale != 1.0:
            mesh.apply_scale(scale)
        kps = {k: np.asarray(v, dtype=float) * scale for k, v in keypoints.items()}
        scaled_parts = {}
        for part_name, part in (parts or {}).items():
            part = part.copy()
            part.apply_scale(scale)
            scaled_parts[part_name] = part
        return cls(
            name=name, mesh=mesh, mass=mass, keypoints=kps, parts=scaled_parts, friction=friction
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
    ) -> Tool:
        """Load a tool mesh from an obj, stl, ply, glb/gltf or off file.

        Args:
            path: Mesh file. Its coordinates times ``scale`` must be metres in the tool frame.
            mass: Total mass [kg].
            keypoints: At least ``grasp`` and ``contact`` (3,) in the file's units times scale.
            scale: Factor to metres, e.g. 0.001 for a file in millimetres.
            name: Tool name; defaults to the file's stem.
            friction: Sliding friction coefficient.
        """
        path = pathlib.Path(path)
        if not path.exists():
            raise ToolError(f"mesh file {str(path)!r} does not exist; check the path")
        if path.suffix.lower() not in SUPPORTED_FORMATS:
            raise ToolError(
                f"unsupported mesh format {path.suffix!r} for {str(path)!r}; "
                f"use one of {', '.join(SUPPORTED_FORMATS)}"
            )
        try:
            mesh = trimesh.load(path, force="mesh", process=True)
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise ToolError(f"could not read mesh {str(path)!r}: {exc}; check the file") from exc
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ToolError(f"mesh file {str(path)!r} holds no triangles; export a triangle mesh")
        return cls.from_trimesh(
            mesh,
            mass=mass,
            keypoints=keypoints,
            name=name or path.stem,
            friction=friction,
            scale=scale,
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
        for key in ("_collision", "_unit_inertia"):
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
        that is not watertight still gets a well-defined one.
        """
        cached = self.__dict__.get("_unit_inertia")
        if cached is None:
            solids = [s.to_trimesh() for s in self.collision_shapes()]
            volumes = np.array([abs(s.volume) for s in solids])
            total = volumes.sum()
            if total <= 0:
                raise ToolError(f"tool {self.name!r} has no collision volume")
            com = sum(v * s.center_mass for v, s in zip(volumes, solids, strict=True)) / total
            tensor = np.zeros((3, 3))
            for volume, solid in zip(volumes, solids, strict=True):
                # Inertia per unit mass about the solid's own centre, shifted to the common com.
                local = solid.moment_inertia / max(solid.mass, 1e-12)
                r = solid.center_mass - com
                tensor += (volume / total) * (local + (r @ r) * np.eye(3) - np.outer(r, r))
            cached = (com, tensor)
            self.__dict__["_unit_inertia"] = cached
        com, unit = cached
        return com.copy(), unit * self.mass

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
    points = np.array([keypoints[k] for k in names])
    _, distance, _ = trimesh.proximity.closest_point(mesh, points)
    inside = mesh.contains(points) if mesh.is_watertight else np.zeros(len(points), dtype=bool)
    tolerance = max(_KEYPOINT_TOLERANCE, 0.02 * float(np.max(mesh.extents)))
    for kp, dist, is_inside in zip(names, distance, inside, strict=True):
        if not is_inside and dist > tolerance:
            raise ToolError(
                f"tool {name!r}: keypoint {kp!r} at {np.round(keypoints[kp], 3).tolist()} m lies "
                f"{dist * 100:.1f} cm from the mesh surface (allowed: {tolerance * 100:.1f} cm); "
                "give keypoints on the tool, in the mesh's frame and units"
            )
