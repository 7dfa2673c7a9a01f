"""Convex decomposition of tool meshes, with a content-addressed disk cache.

MuJoCo collides convex shapes only, so a concave mesh (a hook, a crate, a scan) is split into
convex hulls with CoACD. Decomposition takes seconds; its result depends only on the mesh and
the settings, so it is stored under the SHA-256 of both and reused by every later build.

The cache folder is ``$TOOLANALOGY_CACHE_DIR/hulls`` when that variable is set, else
``~/.cache/toolanalogy/hulls``. Entries are written atomically (temp file + rename), so
concurrent workers never read a half-written file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import tempfile

import numpy as np
import trimesh

from toolanalogy_envs.errors import ToolError

__all__ = ["DecompositionSettings", "cache_dir", "convex_hulls", "mesh_digest"]


@dataclasses.dataclass(frozen=True)
class DecompositionSettings:
    """CoACD settings that change the result (they are part of the cache key).

    Attributes:
        threshold: CoACD concavity threshold (smaller: more, tighter hulls).
        max_hulls: Cap on the number of hulls (-1: no cap).
        max_hull_vertices: Cap on vertices per hull (MuJoCo collides small hulls faster).
        convex_tolerance: A mesh whose volume is within this fraction of its hull's is treated
            as convex and kept as one hull, skipping CoACD.
    """

    threshold: float = 0.04
    max_hulls: int = 24
    max_hull_vertices: int = 48
    convex_tolerance: float = 0.02


def cache_dir() -> pathlib.Path:
    """The hull cache folder (created on demand)."""
    root = os.environ.get("TOOLANALOGY_CACHE_DIR")
    base = pathlib.Path(root) if root else pathlib.Path.home() / ".cache" / "toolanalogy"
    path = base / "hulls"
    path.mkdir(parents=True, exist_ok=True)
    return path


def mesh_digest(mesh: trimesh.Trimesh) -> str:
    """SHA-256 of a mesh's geometry (vertices rounded to 1e-7 m, and faces)."""
    h = hashlib.sha256()
    h.update(np.round(np.asarray(mesh.vertices, dtype=np.float64), 7).tobytes())
    h.update(np.asarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def _is_convex(mesh: trimesh.Trimesh, tolerance: float) -> bool:
    if not mesh.is_watertight:
        return False
    hull_volume = mesh.convex_hull.volume
    return hull_volume > 0 and abs(hull_volume - abs(mesh.volume)) <= tolerance * hull_volume


def _decimate(vertices: np.ndarray, max_vertices: int) -> np.ndarray:
    """Keep at most ``max_vertices`` hull vertices, chosen by farthest-point sampling."""
    hull = trimesh.convex.convex_hull(vertices)
    verts = np.asarray(hull.vertices)
    if len(verts) <= max_vertices:
        return verts
    chosen = [int(np.argmax(np.linalg.norm(verts - verts.mean(0), axis=1)))]
    dist = np.linalg.norm(verts - verts[chosen[0]], axis=1)
    while len(chosen) < max_vertices:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(verts - verts[nxt], axis=1))
    return verts[chosen]


def convex_hulls(
    mesh: trimesh.Trimesh, settings: DecompositionSettings = DecompositionSettings()
) -> list[np.ndarray]:
    """Convex hulls covering a mesh, from the cache or from CoACD.

    Args:
        mesh: The mesh [m]; it need not be watertight (CoACD's manifold preprocessing repairs it).
        settings: Decomposition settings.

    Returns:
        A list of hull vertex arrays, each (n_i, 3) [m] with n_i <= settings.max_hull_vertices.
    """
    if len(mesh.faces) == 0:
        raise ToolError("cannot decompose an empty mesh; give a mesh with faces")
    key = hashlib.sha256(f"{mesh_digest(mesh)}|{settings}".encode()).hexdigest()
    path = cache_dir() / f"{key}.npz"
    if path.exists():
        try:
            with np.load(path) as data:
                return [data[f"h{i}"] for i in range(int(data["n"]))]
        except (OSError, ValueError, KeyError):
            path.unlink(missing_ok=True)  # a corrupt entry is rebuilt below
    if _is_convex(mesh, settings.convex_tolerance):
        hulls = [_decimate(mesh.vertices, settings.max_hull_vertices)]
    else:
        hulls = _run_coacd(mesh, settings)
    _atomic_save(path, hulls)
    return hulls


def _run_coacd(mesh: trimesh.Trimesh, settings: DecompositionSettings) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    preprocess = "auto" if mesh.is_watertight else "on"
    parts = coacd.run_coacd(
        coacd.Mesh(
            np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)
        ),
        threshold=settings.threshold,
        max_convex_hull=settings.max_hulls,
        preprocess_mode=preprocess,
        max_ch_vertex=settings.max_hull_vertices,
        seed=0,
    )
    hulls = []
    for verts, _faces in parts:
        verts = np.asarray(verts, dtype=np.float64)
        if len(verts) >= 4 and np.ptp(verts, axis=0).min() > 1e-6:
            hulls.append(_decimate(verts, settings.max_hull_vertices))
    if not hulls:
        raise ToolError(
            "convex decomposition produced no usable hull; check that the mesh has volume"
        )
    return hulls


def _atomic_save(path: pathlib.Path, hulls: list[np.ndarray]) -> None:
    arrays = {f"h{i}": h for i, h in enumerate(hulls)}
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, n=len(hulls), **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
