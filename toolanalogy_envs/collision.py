"""Convex decomposition of tool meshes, with a content-addressed disk cache.

MuJoCo collides convex shapes only, so a concave mesh (a hook, a crate, a scan) is split into
convex hulls with CoACD. A mesh with more than ``max_faces`` faces (a dense scan) is first
simplified to that many with quadric decimation (fast-simplification), and an open mesh's holes
are patched (:func:`toolanalogy_envs.mesh_repair.close_holes`) so CoACD decomposes the solid as
it is instead of remeshing it on a coarse grid; only this collision input is changed, the tool
keeps its full mesh. Decomposition takes about a second; its
result depends only on the mesh, the settings and the two libraries' versions, so it is stored
under the SHA-256 of all of them and reused by every later build.

The cache folder is ``$TOOLANALOGY_CACHE_DIR/hulls`` when that variable is set, else
``~/.cache/toolanalogy/hulls``. Entries are written atomically (temp file + rename), so
concurrent workers never read a half-written file. The same folder keeps what an env build
derives from a tool's geometry (:func:`cached_arrays`: the mesh's convex hull, the collision
geometry's mass properties), keyed on the exact bytes they are computed from, so a warm build
of a tool seen before reads them back instead of recomputing them.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import os
import pathlib
import tempfile
from collections.abc import Callable, Mapping
from typing import TypeVar

import numpy as np
import trimesh

from toolanalogy_envs.errors import ToolError
from toolanalogy_envs.mesh_repair import close_holes

__all__ = [
    "DecompositionSettings",
    "cache_dir",
    "cache_key",
    "cached_arrays",
    "collision_input",
    "exact_digest",
    "convex_hulls",
    "mesh_digest",
]

_T = TypeVar("_T")
_CACHE_FORMAT = "hulls-v3"  # bump when what is stored, or how it is computed, changes


@dataclasses.dataclass(frozen=True)
class DecompositionSettings:
    """Settings that change the hulls (every field is part of the cache key).

    Attributes:
        threshold: CoACD concavity threshold (smaller: more, tighter hulls).
        max_hulls: Cap on the number of hulls (-1: no cap).
        max_hull_vertices: Cap on vertices per hull (MuJoCo collides small hulls faster).
        convex_tolerance: A mesh whose volume is within this fraction of its hull's is treated
            as convex and kept as one hull, skipping CoACD.
        max_faces: Decimation budget: a mesh with more faces is simplified to this many
            before CoACD (0: never). CoACD remeshes an open mesh on a grid of about 1/50 of
            its size anyway, so detail finer than that does not reach the hulls; what the
            budget removes is mostly scan noise, whose peaks would otherwise widen the hulls.
        mcts_iterations: CoACD's tree-search iterations per cut (its default is 150). Parts
            are cut until each is within ``threshold`` either way, so the search only picks
            where to cut; on the meshes tried, 30 to 60 gave the same hulls as each other.
        mcts_nodes: Candidate cutting planes per search node (CoACD's default is 20).
    """

    threshold: float = 0.04
    max_hulls: int = 24
    max_hull_vertices: int = 48
    convex_tolerance: float = 0.02
    max_faces: int = 5000
    mcts_iterations: int = 30
    mcts_nodes: int = 10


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
    h.update(np.ascontiguousarray(np.round(np.asarray(mesh.vertices, dtype=np.float64), 7)))
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64))
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _library_versions() -> str:
    versions = []
    for name in ("coacd", "fast-simplification"):
        try:
            versions.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:  # run from a source tree
            versions.append(f"{name}=unknown")
    return "|".join(versions)


def cache_key(mesh: trimesh.Trimesh, settings: DecompositionSettings) -> str:
    """The hull cache key: SHA-256 of the full mesh, the settings and the library versions."""
    text = f"{_CACHE_FORMAT}|{mesh_digest(mesh)}|{settings}|{_library_versions()}"
    return hashlib.sha256(text.encode()).hexdigest()


def collision_input(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """The mesh CoACD decomposes: ``mesh`` itself, or it simplified to ``max_faces`` faces.

    Quadric edge collapses (fast-simplification) keep the shape and smooth away vertex noise,
    and are deterministic: the same mesh always gives the same input. An open mesh is remeshed
    by CoACD anyway, so any simplification will do. A closed one is decomposed as it is, and
    a collapse that pinches it (two sheets meeting at an edge) would send it to that coarser
    remeshing: it gets 2 and 4 times the budget before it is decomposed unsimplified.
    """
    if max_faces <= 0 or len(mesh.faces) <= max_faces:
        return mesh
    import fast_simplification

    closed = mesh.is_watertight
    budget = max_faces
    while budget < len(mesh.faces):
        vertices, faces = fast_simplification.simplify(
            np.asarray(mesh.vertices, dtype=np.float64),
            np.asarray(mesh.faces, dtype=np.int32),
            target_count=budget,
        )
        simplified = trimesh.Trimesh(vertices, faces, process=False)
        if not closed or simplified.is_watertight:
            return simplified
        if budget >= 4 * max_faces:
            break
        budget *= 2
    return mesh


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
        mesh: The mesh [m]; it need not be watertight (its holes are patched, and if that
            fails CoACD's manifold preprocessing remeshes it).
            The cache key is taken from it in full; only on a miss is it decimated to
            ``settings.max_faces`` faces and decomposed.
        settings: Decomposition settings.

    Returns:
        A list of hull vertex arrays, each (n_i, 3) [m] with n_i <= settings.max_hull_vertices.
    """
    if len(mesh.faces) == 0:
        raise ToolError("cannot decompose an empty mesh; give a mesh with faces")
    def decompose() -> dict[str, np.ndarray]:
        source = collision_input(mesh, settings.max_faces)
        if not source.is_watertight:
            # A scan's holes patched, it is decomposed as the solid it is; else CoACD
            # remeshes it.
            source = close_holes(source) or source
        if _is_convex(source, settings.convex_tolerance):
            hulls = [_decimate(mesh.vertices, settings.max_hull_vertices)]
        else:
            hulls = _run_coacd(source, settings)
        return {"n": np.asarray(len(hulls)), **{f"h{i}": h for i, h in enumerate(hulls)}}

    return _cached_npz(cache_dir() / f"{cache_key(mesh, settings)}.npz", decompose,
                       lambda data: [data[f"h{i}"] for i in range(int(data["n"]))])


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
        mcts_iterations=settings.mcts_iterations,
        mcts_nodes=settings.mcts_nodes,
        seed=0,  # CoACD's random cuts come from this seed: the same input, the same hulls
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


def _atomic_savez(path: pathlib.Path, arrays: Mapping[str, np.ndarray]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def exact_digest(*parts: np.ndarray | str) -> str:
    """SHA-256 of arrays (their dtype, shape and exact bytes) and strings, in order: a key for
    data computed from them, which must not be shared by inputs that differ in any bit."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, str):
            h.update(b"s" + part.encode())
        else:
            arr = np.ascontiguousarray(part)
            h.update(f"a{arr.dtype.str}{arr.shape}".encode())
            h.update(arr.tobytes())
    return h.hexdigest()


def cached_arrays(kind: str, key: str,
                  compute: Callable[[], Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Named arrays derived from a tool's geometry, from the cache folder or from ``compute``.

    Args:
        kind: What they are (``"hull"``, ``"inertia"``; a file-name prefix).
        key: :func:`exact_digest` of everything they are computed from (and a version tag
            of how: change it when the computation changes).
        compute: Makes the arrays on a miss (they are then stored). Its errors propagate and
            nothing is stored.

    Returns:
        ``{name: array}``, the stored values exactly as computed.
    """
    return _cached_npz(cache_dir() / f"{kind}-{key}.npz",
                       lambda: {name: np.asarray(value) for name, value in compute().items()},
                       lambda data: {name: data[name] for name in data})


def _cached_npz(path: pathlib.Path, make: Callable[[], Mapping[str, np.ndarray]],
                read: Callable[[Mapping[str, np.ndarray]], _T]) -> _T:
    """``read`` of the arrays stored at ``path``, or of ``make()``'s, stored there first.

    An entry that does not load or lacks what ``read`` asks for is made again.
    """
    if path.exists():
        try:
            with np.load(path) as data:
                return read(data)
        except (OSError, ValueError, KeyError):
            path.unlink(missing_ok=True)  # a corrupt entry is made again below
    arrays = make()
    _atomic_savez(path, arrays)
    return read(arrays)
