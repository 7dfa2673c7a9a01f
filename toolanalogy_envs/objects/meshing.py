"""Mesh making for real-style tools: swept tubes, fused solids and scan-like degradation.

These helpers build single fused triangle meshes the way a CAD export or a scanner delivers
them, with none of the library's part trees or exact primitives: tubes swept along curves,
shells, boxes with rounded edges, all united into one surface by boolean union (manifold3d).
:func:`scan` then turns a clean mesh into what a scanner gives: a dense, noisy surface with
holes and, optionally, no underside. The zoo (:mod:`toolanalogy_envs.objects.zoo`) builds its
tools with them.

All lengths are metres; every random choice comes from an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

import pathlib
from collections.abc import Mapping, Sequence

import manifold3d
import numpy as np
import trimesh

__all__ = [
    "arc",
    "box",
    "cylinder_shell",
    "ellipsoid_shell",
    "export_tool_file",
    "fuse",
    "polyline",
    "rounded_box",
    "scan",
    "subtract",
    "tube",
]


# ----------------------------------------------------------------------------- conversions
def _to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    m = manifold3d.Manifold(manifold3d.Mesh(
        vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float32),
        tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32)))
    if m.status() != manifold3d.Error.NoError:
        raise ValueError(f"mesh is not a closed 2-manifold ({m.status()}); cannot fuse it")
    return m


def _from_manifold(m: manifold3d.Manifold) -> trimesh.Trimesh:
    out = m.to_mesh64()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts),
                           process=True)


def fuse(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    """Boolean union of closed meshes [m] into one closed surface (no internal faces)."""
    parts = [_to_manifold(m) for m in meshes]
    return _from_manifold(manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add))


def subtract(mesh: trimesh.Trimesh, *cutters: trimesh.Trimesh) -> trimesh.Trimesh:
    """Boolean difference: ``mesh`` minus every cutter (all closed meshes [m])."""
    result = _to_manifold(mesh)
    for cutter in cutters:
        result = result - _to_manifold(cutter)
    return _from_manifold(result)


# ----------------------------------------------------------------------------- curves
def polyline(*points: Sequence[float], spacing: float = 0.01) -> np.ndarray:
    """Points (n, 3) [m] along straight segments through ``points``, about ``spacing`` apart."""
    corners = np.asarray(points, dtype=float)
    out = [corners[:1]]
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.vstack(out)


def arc(center: Sequence[float], radius: float, start: float, stop: float,
        spacing: float = 0.005) -> np.ndarray:
    """Points (n, 3) [m] on a horizontal circular arc from angle ``start`` to ``stop`` [rad]."""
    n = max(2, int(np.ceil(abs(stop - start) * radius / spacing)) + 1)
    t = np.linspace(start, stop, n)
    c = np.asarray(center, dtype=float)
    return np.column_stack([c[0] + radius * np.cos(t), c[1] + radius * np.sin(t),
                            np.full(n, c[2])])


# ----------------------------------------------------------------------------- solids
def _section(shape: str | np.ndarray, size: float | tuple[float, float],
             segments: int) -> np.ndarray:
    """Closed cross-section (k, 2) [m], counter-clockwise: a circle, a rectangle or given."""
    if not isinstance(shape, str):
        return np.asarray(shape, dtype=float)
    if shape == "circle":
        t = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
        r = float(size) if np.isscalar(size) else float(size[0])
        return np.column_stack([r * np.cos(t), r * np.sin(t)])
    if shape == "rect":
        w, h = (size, size) if np.isscalar(size) else size
        per_side = max(1, segments // 4)
        s = np.linspace(-1.0, 1.0, per_side, endpoint=False)
        sides = [np.column_stack([np.ones_like(s), s]), np.column_stack([-s, np.ones_like(s)]),
                 np.column_stack([-np.ones_like(s), -s]), np.column_stack([s, -np.ones_like(s)])]
        return np.vstack(sides) * (w / 2, h / 2)
    raise ValueError(f"unknown section {shape!r}; use 'circle', 'rect' or a (k, 2) array")


def tube(path: np.ndarray, section: str | np.ndarray = "circle",
         size: float | tuple[float, float] = 0.01, segments: int = 24,
         up: Sequence[float] = (0.0, 0.0, 1.0)) -> trimesh.Trimesh:
    """A closed tube [m]: a cross-section swept along ``path`` (n, 3), capped at both ends.

    The section's second coordinate points along ``up`` where the path allows (a flat handle
    stays flat along a horizontal curve); frames are carried along the path without twist.

    Args:
        path: Centre line (n, 3) [m], n >= 2.
        section: ``"circle"`` (``size`` = radius), ``"rect"`` (``size`` = (width, height),
            width across the path in the horizontal, height along ``up``) or a (k, 2) polygon.
        size: Section size [m].
        segments: Points around the section.
        up: Preferred direction of the section's second axis.
    """
    path = np.asarray(path, dtype=float)
    sec = _section(section, size, segments)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    up_v = np.asarray(up, dtype=float)
    normal = np.cross(up_v, tangents[0])
    if np.linalg.norm(normal) < 1e-6:
        normal = np.cross([1.0, 0.0, 0.0], tangents[0])
    normal /= np.linalg.norm(normal)
    rings = []
    for i, t in enumerate(tangents):
        if i:  # parallel transport: remove the component along the new tangent
            normal = normal - (normal @ t) * t
            normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        rings.append(path[i] + sec[:, :1] * normal + sec[:, 1:] * binormal)
    k, n = len(sec), len(path)
    vertices = np.vstack([*rings, path[:1], path[-1:]])
    faces = []
    idx = np.arange(k)
    for i in range(n - 1):
        a, b = i * k + idx, i * k + (idx + 1) % k
        c, d = a + k, b + k
        faces.append(np.column_stack([a, b, d]))
        faces.append(np.column_stack([a, d, c]))
    start, end = n * k, n * k + 1
    faces.append(np.column_stack([np.full(k, start), (idx + 1) % k, idx]))
    faces.append(np.column_stack([np.full(k, end), (n - 1) * k + idx, (n - 1) * k + (idx + 1) % k]))
    mesh = trimesh.Trimesh(vertices, np.vstack(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def box(size: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """A closed box [m] of extents ``size`` (3,) centred at ``center``."""
    mesh = trimesh.creation.box(extents=np.asarray(size, dtype=float))
    mesh.apply_translation(center)
    return mesh


def rounded_box(size: Sequence[float], radius: float,
                center: Sequence[float] = (0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """A box [m] of extents ``size`` (3,) with its edges and corners rounded by ``radius``."""
    half = np.asarray(size, dtype=float) / 2 - radius
    ball = manifold3d.Manifold.sphere(radius, 16)
    corners = [ball.translate(tuple(float(v) for v in half * s))
               for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)]
    mesh = _from_manifold(manifold3d.Manifold.batch_hull(corners))
    mesh.apply_translation(center)
    return mesh


def ellipsoid_shell(radii: Sequence[float], thickness: float, cut_z: float,
                    segments: int = 48) -> trimesh.Trimesh:
    """A bowl [m]: the part below ``cut_z`` of an ellipsoid shell, open at the top.

    Args:
        radii: Outer semi-axes (3,) [m]; the shell is centred at the origin.
        thickness: Wall thickness [m] (the inner surface is the outer one shrunk by it).
        cut_z: Height of the rim plane [m] (0 gives a half shell).
        segments: Resolution of the spheres.
    """
    r = np.asarray(radii, dtype=float)
    outer = manifold3d.Manifold.sphere(1.0, segments).scale(tuple(float(v) for v in r))
    inner = manifold3d.Manifold.sphere(1.0, segments).scale(
        tuple(float(v) for v in np.maximum(r - thickness, 1e-4)))
    shell = (outer - inner).trim_by_plane((0.0, 0.0, -1.0), -cut_z)
    return _from_manifold(shell)


def cylinder_shell(radius: float, height: float, wall: float, bottom: float,
                   segments: int = 48) -> trimesh.Trimesh:
    """A cup [m]: an open-topped cylinder standing on z = 0, walls ``wall`` thick and a floor
    ``bottom`` thick."""
    outer = manifold3d.Manifold.cylinder(height, radius, radius, segments)
    inner = manifold3d.Manifold.cylinder(height, radius - wall, radius - wall,
                                         segments).translate((0.0, 0.0, bottom))
    return _from_manifold(outer - inner)


# ----------------------------------------------------------------------------- scanning
def _refine(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """The same closed surface with every edge split evenly, to at least ``faces`` triangles."""
    if len(mesh.faces) >= faces:
        return mesh
    splits = int(np.ceil(np.sqrt(faces / len(mesh.faces))))
    return _from_manifold(_to_manifold(mesh).refine(splits))


def scan(mesh: trimesh.Trimesh, rng: np.random.Generator, *, faces: int = 20000,
         noise: float = 0.001, holes: int = 0, hole_radius: float = 0.008,
         keep: Sequence[Sequence[float]] = (), keep_radius: float = 0.03,
         open_bottom: bool = False) -> trimesh.Trimesh:
    """What a scanner would give of ``mesh`` [m]: dense, noisy, with holes.

    Args:
        mesh: A clean surface [m].
        rng: Source of every random choice.
        faces: Least face count after refinement (scans are dense).
        noise: Standard deviation [m] of the vertex displacement along the vertex normals.
        holes: How many holes to cut (faces within ``hole_radius`` of random surface points).
        hole_radius: Hole radius [m].
        keep: Points (k, 3) [m] that holes stay ``keep_radius`` away from (keypoints).
        keep_radius: [m].
        open_bottom: Drop the faces of the underside that rests on the table (a scanner on a
            turntable never sees it).

    Returns:
        A new mesh; not watertight when ``holes`` or ``open_bottom`` is set.
    """
    dense = _refine(mesh, faces)
    vertices = dense.vertices + rng.normal(0.0, noise, size=(len(dense.vertices), 1)) \
        * dense.vertex_normals
    keep_face = np.ones(len(dense.faces), dtype=bool)
    centres = vertices[dense.faces].mean(axis=1)
    if holes:
        keep_pts = np.asarray(keep, dtype=float).reshape(-1, 3)
        candidates = centres
        if len(keep_pts):
            d = np.min(np.linalg.norm(centres[:, None] - keep_pts[None], axis=2), axis=1)
            candidates = centres[d > keep_radius + hole_radius]
        for c in candidates[rng.choice(len(candidates), size=holes, replace=False)]:
            keep_face &= np.linalg.norm(centres - c, axis=1) > hole_radius
    if open_bottom:
        bottom = float(mesh.bounds[0, 2])
        down = dense.face_normals[:, 2] < -0.9
        keep_face &= ~(down & (centres[:, 2] < bottom + 0.003))
    out = trimesh.Trimesh(vertices, dense.faces[keep_face], process=False)
    out.remove_unreferenced_vertices()
    return out


def export_tool_file(mesh: trimesh.Trimesh, keypoints: Mapping[str, Sequence[float]],
                     path: str | pathlib.Path, *, units: str = "m",
                     up: str = "z") -> dict[str, list[float]]:
    """Write ``mesh`` [m, tool frame] to a mesh file in other units and up axis.

    Args:
        mesh: Tool mesh [m], z up.
        keypoints: Keypoints [m] in the same frame.
        path: File to write (its suffix picks the format: .stl, .ply, .obj, ...).
        units: ``"m"`` or ``"mm"``.
        up: ``"z"`` or ``"y"`` (the file's up axis; Y-up files store (x, z, -y)).

    Returns:
        The keypoints in the file's coordinates and units, as a user would read them off it.
    """
    scale = {"m": 1.0, "mm": 1000.0}[units]
    to_file = np.eye(3) if up == "z" else np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    out = mesh.copy()
    out.vertices = (np.asarray(mesh.vertices) @ to_file.T) * scale
    out.export(pathlib.Path(path))
    return {k: ((np.asarray(v, dtype=float) @ to_file.T) * scale).tolist()
            for k, v in keypoints.items()}
