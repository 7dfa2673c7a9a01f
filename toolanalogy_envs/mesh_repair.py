"""Closing the holes of an open mesh (a scan) so it can be decomposed as the solid it is.

CoACD decomposes a closed mesh as it is, but remeshes an open one on a voxel grid of about 1/50
of its size first, which widens thin parts by up to a voxel and splits thin walls into many
pieces (a scanned crate took two minutes and gave hulls 5-7 mm proud of its walls). A scan's
holes and its missing underside are small, nearly flat openings in an otherwise closed surface:
:func:`close_holes` patches each boundary loop with a triangulation of its outline in the loop's
own plane (manifold3d's, no new vertices; or ear clipping that avoids the mesh's own edges; or,
for a hole up to 5 cm across that folds over a corner, a fan from its centroid), after dropping
the small islands a scan's holes cut loose. If the result is not a closed, consistently wound
solid, it gives up and the caller falls back on CoACD's remeshing.
"""

from __future__ import annotations

import manifold3d
import numpy as np
import trimesh

__all__ = ["boundary_loops", "close_holes"]

_ISLAND_FRACTION = 0.05  # a piece with fewer faces than this share of the largest is dropped


def boundary_loops(faces: np.ndarray) -> list[list[int]]:
    """Closed loops of boundary edges (edges of one face only), as vertex index lists.

    Each loop follows its faces' winding (vertex ``i`` to ``i + 1`` is a face's edge) and
    visits a vertex once: where an outline touches itself (two holes meeting at a vertex), it
    is split there.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return []
    half = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = int(faces.max()) + 1
    lone = half[~np.isin(half[:, 0] * n + half[:, 1], half[:, 1] * n + half[:, 0])]
    outgoing: dict[int, list[int]] = {}
    for a, b in lone.tolist():
        outgoing.setdefault(a, []).append(b)
    loops, used = [], set()
    for a, b in lone.tolist():
        if (a, b) in used:
            continue
        used.add((a, b))
        loop, current = [a], b
        while current != a:
            if current in loop:  # the outline touches itself here: that part is a loop
                k = loop.index(current)
                if len(loop) - k >= 3:
                    loops.append(loop[k:])
                del loop[k + 1:]
            else:
                loop.append(current)
            options = [c for c in outgoing.get(current, []) if (current, c) not in used]
            if not options:
                break
            used.add((current, options[0]))
            current = options[0]
        if current == a and len(loop) >= 3:
            loops.append(loop)
    return loops


def _triangulate(points: np.ndarray) -> np.ndarray:
    """Triangles (m, 3) over a closed ring of points (k, 2), running along the ring's edges in
    its own direction (manifold3d's triangulator, robust to the near-collinear runs of a noisy
    outline)."""
    x, y = points[:, 0], points[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:  # manifold3d wants it anticlockwise
        points = points * (1.0, -1.0)
    return np.asarray(manifold3d.triangulate([np.ascontiguousarray(points)]), dtype=np.int64)


def _ear_clip(points: np.ndarray, forbidden) -> list[tuple[int, int, int]] | None:
    """Triangles (index triples into ``points`` (k, 2)) of the polygon, in its own winding,
    never adding a diagonal ``forbidden(i, j)`` refuses; None if no ear is left."""
    remaining = list(range(len(points)))
    x, y = points[:, 0], points[:, 1]
    sense = 1.0 if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) >= 0 else -1.0
    triangles = []
    while len(remaining) > 3:
        m = len(remaining)
        for k in range(m):
            a, b, c = remaining[k - 1], remaining[k], remaining[(k + 1) % m]
            pa, pb, pc = points[a], points[b], points[c]
            turn = (pb[0] - pa[0]) * (pc[1] - pb[1]) - (pb[1] - pa[1]) * (pc[0] - pb[0])
            if turn * sense <= 0 or forbidden(a, c):
                continue  # a reflex or flat corner, or a diagonal the mesh already has
            others = points[[j for j in remaining if j not in (a, b, c)]]
            inside = np.ones(len(others), dtype=bool)
            for u, v in ((pa, pb), (pb, pc), (pc, pa)):
                inside &= ((v[0] - u[0]) * (others[:, 1] - u[1])
                           - (v[1] - u[1]) * (others[:, 0] - u[0])) * sense >= 0
            if inside.any():
                continue
            triangles.append((a, b, c))
            remaining.pop(k)
            break
        else:
            return None
    triangles.append(tuple(remaining))
    return triangles


_FAN_SIZE = 0.05  # [m] a hole up to this wide may be fanned from a new vertex at its centroid


def _valid(patch: np.ndarray, ring: np.ndarray, edges: set) -> bool:
    """Whether ``patch`` (m, 3) closes the ring exactly once: each ring edge once, each new
    diagonal twice, none of them an edge the mesh already has."""
    half = patch[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    ring_edges = {(int(a), int(b)) for a, b in zip(ring, np.roll(ring, -1), strict=True)}
    counts: dict[tuple[int, int], int] = {}
    for a, b in half.tolist():
        if (a, b) in ring_edges:
            ring_edges.discard((a, b))
            continue
        key = (min(a, b), max(a, b))
        if key in edges:
            return False
        counts[key] = counts.get(key, 0) + 1
    return not ring_edges and all(c == 2 for c in counts.values())


def _patch(vertices: np.ndarray, ring: np.ndarray, edges: set, centre: int) -> np.ndarray | None:
    """Faces (m, 3) closing one hole whose outline is ``ring``, or None: a triangulation of the
    outline in its plane, else ears that avoid the mesh's edges, else (a small hole) a fan from
    vertex index ``centre``, the outline's centroid, which the caller adds."""
    points = vertices[ring]
    centred = points - points.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    flat = centred @ axes[:2].T
    patch = ring[_triangulate(flat)]
    if _valid(patch, ring, edges):
        return patch
    triangles = _ear_clip(flat, lambda i, j: tuple(sorted((ring[i], ring[j]))) in edges)
    if triangles is not None:
        patch = ring[np.array(triangles)]
        if _valid(patch, ring, edges):
            return patch
    if np.ptp(points, axis=0).max() <= _FAN_SIZE:
        return np.column_stack([ring, np.roll(ring, -1), np.full(len(ring), centre)])
    return None


def close_holes(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """The mesh with every hole patched, or None if it could not be made closed.

    Args:
        mesh: A surface [m]; closed meshes come back unchanged.

    Returns:
        A watertight, consistently wound mesh with the same vertices (small islands dropped,
        a centroid added per fanned hole) and extra faces over the holes, or None.
    """
    if mesh.is_watertight:
        return mesh
    pieces = mesh.split(only_watertight=False)
    if len(pieces) > 1:
        largest = max(len(p.faces) for p in pieces)
        mesh = trimesh.util.concatenate(
            [p for p in pieces if len(p.faces) >= _ISLAND_FRACTION * largest])
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    edges = {tuple(e) for e in np.sort(mesh.edges_unique, axis=1).tolist()}
    patches, extra = [], []
    for loop in boundary_loops(faces):
        ring = np.array(loop[::-1])  # a patch runs its boundary the other way round
        patch = _patch(vertices, ring, edges, len(vertices) + len(extra))
        if patch is None:
            return None
        if patch.max() >= len(vertices) + len(extra):  # a fan round a new centroid vertex
            extra.append(vertices[ring].mean(axis=0))
        edges.update(tuple(e) for e in np.sort(patch[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2),
                                                axis=1).tolist())
        patches.append(patch)
    if extra:
        vertices = np.vstack([vertices, np.array(extra)])
    closed = trimesh.Trimesh(vertices, np.vstack([faces, *patches]), process=False)
    if not (closed.is_watertight and closed.is_winding_consistent):
        return None
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat "solid" has no centroid
        if not closed.volume > 0:
            return None
    return closed
