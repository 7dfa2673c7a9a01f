"""Stick-like objects: a geodesic centre line from the handle end, split where it bends or
widens."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_reasoner.segmentation.types import SegmentationError, SegmenterConfig

__all__ = []


def _samples(mesh: trimesh.Trimesh, config: SegmenterConfig) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or mesh.area <= 0:
        raise SegmentationError("cannot segment an empty mesh; pass a trimesh.Trimesh with "
                                "triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise SegmentationError("the mesh has NaN or infinite vertices; repair it first")
    points, faces = trimesh.sample.sample_surface(mesh, config.n_points, seed=config.seed)
    return np.asarray(points, dtype=float), np.asarray(mesh.face_normals[faces], dtype=float)


def _knn_graph(points: np.ndarray, k: int) -> scipy.sparse.csr_matrix:
    """Symmetric k-NN distance graph, with its components chained by their closest pairs."""
    tree = cKDTree(points)
    dist, idx = tree.query(points, k=k + 1)
    n = len(points)
    rows = np.repeat(np.arange(n), k)
    graph = scipy.sparse.coo_matrix((np.maximum(dist[:, 1:].ravel(), 1e-9),
                                     (rows, idx[:, 1:].ravel())), shape=(n, n)).tocsr()
    graph = graph.maximum(graph.T)
    count, comp = scipy.sparse.csgraph.connected_components(graph, directed=False)
    if count > 1:  # separate pieces (parts that only touch): bridge each to the largest
        extra_r, extra_c, extra_d = [], [], []
        main = np.bincount(comp).argmax()
        main_tree = cKDTree(points[comp == main])
        main_idx = np.flatnonzero(comp == main)
        for c in range(count):
            if c == main:
                continue
            members = np.flatnonzero(comp == c)
            d, j = main_tree.query(points[members])
            best = int(np.argmin(d))
            extra_r.append(members[best])
            extra_c.append(main_idx[j[best]])
            extra_d.append(max(float(d[best]), 1e-9))
        bridge = scipy.sparse.coo_matrix((extra_d, (extra_r, extra_c)), shape=(n, n)).tocsr()
        graph = graph.maximum(bridge).maximum(bridge.T)
    return graph


def _geodesic(graph: scipy.sparse.csr_matrix, source: int) -> np.ndarray:
    return scipy.sparse.csgraph.dijkstra(graph, directed=False, indices=source)


@dataclasses.dataclass
class _Profile:
    t: np.ndarray  # (n,) geodesic distance of every sample from the handle end
    edges: np.ndarray  # (n_bins + 1,)
    centroids: np.ndarray  # (n_bins, 3)
    radii: np.ndarray  # (n_bins,)
    counts: np.ndarray  # (n_bins,)


def _profile(points: np.ndarray, t: np.ndarray, n_bins: int) -> _Profile:
    edges = np.linspace(0.0, float(t.max()) + 1e-9, n_bins + 1)
    which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_bins - 1)
    centroids = np.full((n_bins, 3), np.nan)
    radii = np.full(n_bins, np.nan)
    counts = np.bincount(which, minlength=n_bins)
    for b in range(n_bins):
        members = points[which == b]
        if len(members) >= 3:
            centroids[b] = members.mean(axis=0)
            radii[b] = math.sqrt(float(((members - centroids[b]) ** 2).sum(axis=1).mean()))
    return _Profile(t, edges, centroids, radii, counts)


def _line_deviation(centroids: np.ndarray, upto: int, at: int) -> float:
    pts = centroids[:upto]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 2 or not np.all(np.isfinite(centroids[at])):
        return 0.0
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    d = centroids[at] - centre
    return float(np.linalg.norm(d - (d @ vt[0]) * vt[0]))


def _grow_handle(prof: _Profile, config: SegmenterConfig) -> tuple[int, str]:
    """Index of the first head bin and why the handle ended (``"bend"``, ``"widen"``, ``""``)."""
    n = len(prof.radii)
    ref_end = max(3, int(0.12 * n))
    r0 = float(np.nanmedian(prof.radii[:ref_end]))
    tol = config.bend_tolerance * max(r0, 1e-4)
    stop, reason, strikes = n, "", 0
    for b in range(ref_end, n):
        if not np.isfinite(prof.radii[b]):
            continue
        dev = _line_deviation(prof.centroids, b, b)
        ratio = prof.radii[b] / max(r0, 1e-9)
        if dev > tol or ratio > config.widen_ratio:
            strikes += 1
            if strikes >= 2:
                stop, reason = b - 1, "bend" if dev > tol else "widen"
                break
        else:
            strikes = 0
    if stop >= n:
        return n, ""
    # Step back to where the departure started.
    for b in range(stop, ref_end - 1, -1):
        dev = _line_deviation(prof.centroids, b, b)
        ratio = prof.radii[b] / max(r0, 1e-9) if np.isfinite(prof.radii[b]) else 1.0
        if dev <= tol / 4 and ratio <= 1 + (config.widen_ratio - 1) / 4:
            return b + 1, reason
    return ref_end, reason


def _stick_split(points: np.ndarray, graph, grasp: np.ndarray | None,
                 config: SegmenterConfig):
    """(labels, t, boundary_t, kind, elongation) of a stick-like reading of the samples."""
    start = 0 if grasp is None else int(np.argmin(np.linalg.norm(points - grasp, axis=1)))
    d0 = _geodesic(graph, start)
    end_a = int(np.argmax(d0))
    da = _geodesic(graph, end_a)
    end_b = int(np.argmax(da))
    db = _geodesic(graph, end_b)
    candidates = []
    for handle_end, t in ((end_b, db), (end_a, da)):
        prof = _profile(points, t, config.n_bins)
        first_head, reason = _grow_handle(prof, config)
        boundary = float(prof.edges[first_head]) if first_head < config.n_bins else math.inf
        candidates.append((handle_end, t, prof, boundary, reason))
    if grasp is not None:
        # The handle end is the extremity geodesically nearer the grasp keypoint.
        order = sorted(candidates, key=lambda c: c[1][start])
    else:  # the end with the longer straight run
        order = sorted(candidates, key=lambda c: -min(c[3], float(c[1].max())))
    _, t, prof, boundary, reason = order[0]
    elongation = _elongation(points, graph, prof)
    head = t >= boundary
    if head.mean() < config.min_part_fraction or (~head).mean() < config.min_part_fraction \
            or (reason == "widen" and _end_caps(prof, boundary, config)):
        return np.full(len(points), "handle", dtype=object), t, None, "rod", elongation
    names = ("shaft", "blade") if reason == "bend" else ("handle", "head")
    labels = np.where(head, names[1], names[0]).astype(object)
    return labels, t, boundary, "stick", elongation


def _elongation(points: np.ndarray, graph, prof: _Profile) -> float:
    """Geodesic length over the median slice radius; 0 if slices split in pieces.

    A stick's slices (samples at one geodesic distance from its end) are single compact rings.
    A table's or a stool's split into several pieces (one per leg), a crate's are wide.
    """
    which = np.clip(np.searchsorted(prof.edges, prof.t, side="right") - 1, 0,
                    len(prof.radii) - 1) // 2  # pairs of slices: thick enough to hold a ring
    spacing = float(np.median(graph.max(axis=1).toarray()))
    split = 0
    for b in range(int(which.max()) + 1):
        members = np.flatnonzero(which == b)
        if len(members) < 6:
            continue
        sub = cKDTree(points[members]).sparse_distance_matrix(
            cKDTree(points[members]), 2.0 * spacing, output_type="coo_matrix")
        count, comp = scipy.sparse.csgraph.connected_components(sub, directed=False)
        sizes = np.bincount(comp)
        if count > 1 and np.sort(sizes)[-2] >= max(3, 0.1 * len(members)):
            split += 1
    if split > 0.1 * (int(which.max()) + 1):
        return 0.0
    radius = float(np.nanmedian(prof.radii))
    return float(prof.t.max()) / max(radius, 1e-9)


def _end_caps(prof: _Profile, boundary: float, config: SegmenterConfig) -> bool:
    """Whether a short widened "head" is matched by the same widening at the handle end.

    Knobs on both ends of a rod (finials, end caps) are decoration, not a head.
    """
    total = float(prof.t.max())
    head_len = total - boundary
    if head_len > 0.15 * total:
        return False
    mids = 0.5 * (prof.edges[:-1] + prof.edges[1:])
    start = prof.radii[(mids <= head_len) & np.isfinite(prof.radii)]
    middle = prof.radii[(mids > head_len) & (mids < boundary) & np.isfinite(prof.radii)]
    head = prof.radii[(mids >= boundary) & np.isfinite(prof.radii)]
    if not (len(start) and len(middle) and len(head)):
        return False
    r_start, r_mid, r_head = (float(np.median(v)) for v in (start, middle, head))
    return r_start >= config.widen_ratio * r_mid and 0.75 <= r_start / r_head <= 1.33

