"""Part segmentation of unlabelled meshes (SAMPart3D's role) and its evaluation.

:func:`segment_mesh` splits one triangle mesh with no parts into parts named by their role, from
the geometry alone (and the grasp keypoint when one is given):

* **Stick-like objects** (long and thin: sticks, canes, crowbars, spoons, spatulas). Surface
  samples are joined into a k-nearest-neighbour graph and every sample gets its geodesic
  distance ``t`` from the handle end (the end nearer the grasp keypoint, else the end whose
  straight run is longer). Slicing the samples by ``t`` gives a centre line and a cross-section
  radius profile that follow the object round its bends. The handle grows from its end while
  the centre line stays straight and the cross-section does not widen; where it bends (a
  blade, a hook, a crook) or widens (a spoon's bowl, a spatula's blade) the head begins. A bend
  names the parts ``shaft`` / ``blade``, a widening ``handle`` / ``head``; an object that never
  bends or widens is one ``handle`` (a rod).
* **Platforms and containers** (everything else). Horizontal surfaces (normals within 25 deg
  of vertical) that cover much of the footprint at one height are *plates*. The topmost plate
  is the ``top``; a plate on the floor is the ``floor``; a plate in between is a ``shelf``.
  Material between the plates is ``walls`` when it runs round the outline (a crate's sides,
  a stepper's risers) and ``legs`` when it stands in separate posts. A closed box (plates at
  the floor and the top, walls all round) is one ``body``, with a ``top`` (a lid) above an
  internal seam plate when there is one.

:func:`score_segmentation` compares a segmentation with a tool's known parts and
:func:`segmentation_accuracy` gives the fraction of objects segmented correctly. The rule
(see :func:`score_segmentation`): role names are mapped to role classes (:data:`ROLE_CLASSES`;
``shaft`` and ``handle`` are one class, ``blade``, ``hook`` and ``crook`` another), tiny
true parts (under 5% of the surface: ferrules, latches, end caps) count as part of the part
they are attached to, and an object is segmented correctly when the predicted class set equals
the true one and every class's surface-sample IoU exceeds 0.5.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree

from toolanalogy_envs.assembly import Assembly, BowlShell, Box, Cylinder, Part
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.objects import make_tool, tool_entries
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing.features import matrix_to_rpy
from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "ROLE_CLASSES",
    "SegmentationError",
    "ObjectScore",
    "Segmentation",
    "SegmenterConfig",
    "ground_truth_classes",
    "library_tools",
    "role_class",
    "score_segmentation",
    "score_tool",
    "segment_mesh",
    "segment_tool",
    "segmentation_accuracy",
]


class SegmentationError(ReasonerError, ValueError):
    """A mesh cannot be segmented (empty, degenerate) or a score cannot be computed."""


#: Role name -> role class used to compare segmentations. Unknown roles are their own class.
ROLE_CLASSES: dict[str, str] = {
    **dict.fromkeys(("handle", "shaft", "grip", "stick", "rod", "pole"), "handle"),
    **dict.fromkeys(("head", "blade", "hook", "crook", "claw", "bowl", "scoop", "tip", "clamp"),
                    "head"),
    **dict.fromkeys(("top", "lid", "seat", "deck", "apron", "tabletop"), "top"),
    **dict.fromkeys(("leg", "legs", "foot", "feet", "stretcher"), "legs"),
    **dict.fromkeys(("wall", "walls", "post", "rim", "upper", "side", "rib", "heel",
                     "riser"), "walls"),
    **dict.fromkeys(("floor", "sole", "base", "bottom"), "floor"),
    **dict.fromkeys(("body", "box", "platform", "case"), "body"),
    **dict.fromkeys(("shelf",), "shelf"),
}


def role_class(role: str) -> str:
    """The role class of a part role name, e.g. ``"shaft" -> "handle"``, ``"crook" -> "head"``."""
    key = role.strip().lower().rstrip("0123456789_")
    return ROLE_CLASSES.get(key, key)


@dataclasses.dataclass(frozen=True)
class SegmenterConfig:
    """Parameters of :func:`segment_mesh` (the counterpart of SAMPart3D's granularity).

    Attributes:
        n_points: Surface samples analysed.
        seed: Seed of the surface sampling (the result is deterministic).
        neighbours: k of the k-nearest-neighbour graph.
        n_bins: Slices along the geodesic axis of a stick-like object.
        min_elongation: Geodesic length over the median cross-section radius above which an
            object is treated as stick-like (unless its slices split into pieces, as a
            table's do at its legs).
        bend_tolerance: Centre-line deviation from the handle's line, in handle radii, that
            ends the handle (a bend).
        widen_ratio: Cross-section radius over the handle's that ends the handle (a head).
        min_part_fraction: Smallest share of the surface a part may have; smaller heads are
            merged into the handle.
        slab_coverage: Share of the convex hull (in plan) of a height level's solid material
            that the material must fill for the level to be part of a slab (a top, a floor,
            a shelf, a solid body).
        slab_share: Share of the object's whole plan outline a slab level must fill.
        grid_cells: Plan grid resolution (vertical rays along the longer side).
    """

    n_points: int = 4000
    seed: int = 0
    neighbours: int = 10
    n_bins: int = 80
    min_elongation: float = 12.0
    bend_tolerance: float = 1.5
    widen_ratio: float = 1.45
    min_part_fraction: float = 0.05
    slab_coverage: float = 0.5
    slab_share: float = 0.2
    grid_cells: int = 32


@dataclasses.dataclass(frozen=True, eq=False)
class Segmentation:
    """The result of :func:`segment_mesh`.

    Attributes:
        parts: ``{role name: sub-mesh}`` in the input mesh's frame.
        kind: ``"stick"``, ``"rod"``, ``"platform"``, ``"container"`` or ``"box"``.
        points: Surface samples (n, 3) [m] the analysis used.
        labels: Role name of every sample (n,).
        axis_t: Geodesic distance (n,) [m] of every sample from the handle end (stick-like
            objects), else None.
        boundary_t: Geodesic distance [m] where the head begins, else None.
        assembly: A primitive part tree approximating the object (see :meth:`to_assembly`).
    """

    parts: dict[str, trimesh.Trimesh]
    kind: str
    points: np.ndarray
    labels: np.ndarray
    axis_t: np.ndarray | None = None
    boundary_t: float | None = None
    assembly: Assembly | None = None

    @property
    def roles(self) -> list[str]:
        """Predicted role names."""
        return list(self.parts)

    def classes(self) -> set[str]:
        """Predicted role classes (see :data:`ROLE_CLASSES`)."""
        return {role_class(r) for r in self.parts}

    def label_points(self, points: np.ndarray) -> np.ndarray:
        """Role name (n,) of arbitrary points (n, 3): that of the nearest analysed sample."""
        _, idx = cKDTree(self.points).query(np.asarray(points, dtype=float))
        return self.labels[idx]


# ----------------------------------------------------------------------------- sampling, graph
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


# ----------------------------------------------------------------------------- stick-like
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


# ----------------------------------------------------------------------------- platforms
@dataclasses.dataclass
class _Columns:
    """Solid occupancy of a plan grid, from vertical rays cast down through the mesh."""

    lo: np.ndarray  # (2,) [m] grid corner
    cell: float  # [m]
    shape: tuple[int, int]
    z: np.ndarray  # (k,) [m] level centres
    inside: np.ndarray  # (cells, k) bool: the level is inside the solid in that column
    outline: np.ndarray  # (cells,) bool: the ray hit the object at all
    seam: np.ndarray  # (k,) share of the outline with an internal horizontal face there


def _vertical_hits(mesh: trimesh.Trimesh, xy: np.ndarray):
    """Every crossing of the vertical lines through ``xy`` (m, 2) with the mesh's faces.

    Unlike a general ray caster this keeps coincident faces (a lid resting on a body), which
    the inside/outside parity below needs.

    Returns:
        ``(line index (h,), z (h,) [m], face normal z (h,))``.
    """
    tri = mesh.triangles  # (f, 3, 3)
    normal_z = mesh.face_normals[:, 2]
    keep = np.abs(normal_z) > 0.05  # vertical faces are never crossed by a vertical line
    tri, normal_z = tri[keep], normal_z[keep]
    lo = xy.min(axis=0)
    xs, ys = np.unique(xy[:, 0]), np.unique(xy[:, 1])
    step = float(xs[1] - xs[0]) if len(xs) > 1 else (float(ys[1] - ys[0]) if len(ys) > 1
                                                        else 1.0)
    nx, ny = len(xs), len(ys)
    # Candidate (face, line) pairs: the lines inside each face's plan bounding box. Lines sit
    # on a regular grid, line (i, j) having index i * ny + j.
    i0 = np.clip(np.floor((tri[:, :, 0].min(axis=1) - lo[0]) / step).astype(int), 0, nx - 1)
    i1 = np.clip(np.ceil((tri[:, :, 0].max(axis=1) - lo[0]) / step).astype(int), 0, nx - 1)
    j0 = np.clip(np.floor((tri[:, :, 1].min(axis=1) - lo[1]) / step).astype(int), 0, ny - 1)
    j1 = np.clip(np.ceil((tri[:, :, 1].max(axis=1) - lo[1]) / step).astype(int), 0, ny - 1)
    span_i, span_j = i1 - i0 + 1, j1 - j0 + 1
    counts = span_i * span_j
    face = np.repeat(np.arange(len(tri)), counts)
    k = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    line = (i0[face] + k // span_j[face]) * ny + (j0[face] + k % span_j[face])
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    v0, v1, d = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2], xy[line] - a[:, :2]
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    ok = np.abs(det) > 1e-18
    det = np.where(ok, det, 1.0)
    u = (d[:, 0] * v1[:, 1] - d[:, 1] * v1[:, 0]) / det
    v = (v0[:, 0] * d[:, 1] - v0[:, 1] * d[:, 0]) / det
    hit = ok & (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12)
    z = a[hit, 2] + u[hit] * (b[hit, 2] - a[hit, 2]) + v[hit] * (c[hit, 2] - a[hit, 2])
    return line[hit], z, normal_z[face[hit]]


def _columns(mesh: trimesh.Trimesh, config: SegmenterConfig) -> _Columns:
    lo3, hi3 = mesh.bounds
    lo, hi = lo3[:2], hi3[:2]
    cell = float(max(hi - lo)) / config.grid_cells
    nx, ny = (int(v) for v in np.maximum(np.ceil((hi - lo) / cell), 1))
    shape = (nx, ny)
    # Offset the lines by an irrational fraction of a cell so they miss edges and vertices.
    ii, jj = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    xy = lo + (np.stack([ii.ravel(), jj.ravel()], axis=1) + 0.4142) * cell
    lines, hit_z, hit_n = _vertical_hits(mesh, xy)
    height = max(float(hi3[2] - lo3[2]), 1e-6)
    dz = max(height / 80, 0.002)
    z = np.arange(lo3[2] + dz / 2, hi3[2], dz)
    inside = np.zeros((len(xy), len(z)), dtype=bool)
    seam_hits = np.zeros(len(z))
    outline = np.zeros(len(xy), dtype=bool)
    order = np.lexsort((-hit_z, lines))
    lines, hit_z, hit_n = lines[order], hit_z[order], hit_n[order]
    bounds = np.flatnonzero(np.diff(lines)) + 1
    for sel in np.split(np.arange(len(lines)), bounds):
        if len(sel) == 0:
            continue
        line = int(lines[sel[0]])
        outline[line] = True
        events: list[tuple[float, float]] = []
        for zz, nz in zip(hit_z[sel], hit_n[sel], strict=True):
            sign = 1.0 if nz > 0 else -1.0
            if events and abs(events[-1][0] - zz) < 1e-7 and events[-1][1] == sign:
                continue  # the same crossing through a shared edge
            events.append((float(zz), sign))
        # Going down: an upward-facing face is entered, a downward-facing one left.
        count, entered = 0, 0.0
        for k, (zz, sign) in enumerate(events):
            if sign > 0:
                if count == 0:
                    entered = zz
                count += 1
            else:
                count = max(count - 1, 0)
                if count == 0:
                    inside[line, (z <= entered) & (z >= zz)] = True
            # An exit and an entry at one height inside material: two stacked parts' seam.
            if k + 1 < len(events) and events[k + 1][1] != sign and \
                    zz - events[k + 1][0] < 1e-3 and 0 < k + 1 < len(events) - 1:
                level = int(np.clip(np.searchsorted(z, zz), 0, len(z) - 1))
                seam_hits[level] += 1
    n_outline = max(int(outline.sum()), 1)
    return _Columns(lo, cell, shape, z, inside, outline, seam_hits / n_outline)


def _hull_coverage(cols: _Columns) -> np.ndarray:
    """Per level: solid cells over the cells inside the convex hull (in plan) of the solid."""
    out = np.zeros(len(cols.z))
    ij = np.argwhere(np.ones(cols.shape, dtype=bool))
    corners = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])
    for k in range(len(cols.z)):
        solid = cols.inside[:, k]
        n = int(solid.sum())
        if n == 0:
            continue
        pts = (ij[solid][:, None, :] + corners[None]).reshape(-1, 2).astype(float)
        try:
            hull_area = ConvexHull(pts).volume
        except QhullError:
            hull_area = float(n)
        out[k] = min(1.0, n / max(hull_area, 1.0))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [a, b) of the True runs of a boolean array."""
    runs, start = [], None
    for k, v in enumerate(mask):
        if v and start is None:
            start = k
        elif not v and start is not None:
            runs.append((start, k))
            start = None
    if start is not None:
        runs.append((start, len(mask)))
    return runs


def _level_kind(points: np.ndarray, cols: _Columns, z_lo: float, z_hi: float) -> str:
    """What stands between two heights: ``"legs"`` (3+ separate compact posts), ``"walls"``
    (material running along the outline) or ``"air"`` (nothing).

    Uses the surface samples in the band, which catch walls thinner than a grid cell.
    """
    band = points[(points[:, 2] >= z_lo) & (points[:, 2] < z_hi)]
    if len(band) < 4:
        return "air"
    ij = np.clip(np.floor((band[:, :2] - cols.lo) / cols.cell).astype(int), 0,
                 np.array(cols.shape) - 1)
    occ = np.zeros(cols.shape, dtype=bool)
    occ[ij[:, 0], ij[:, 1]] = True
    occ = ndimage.binary_dilation(occ, structure=np.ones((3, 3)))  # bridge sampling gaps
    labels, count = ndimage.label(occ, structure=np.ones((3, 3)))
    spans = [float(np.ptp(np.argwhere(labels == c), axis=0).max() + 1) for c in range(1, count + 1)]
    return "legs" if count >= 3 and max(spans) < 0.3 * max(cols.shape) else "walls"


def _platform_layers(mesh: trimesh.Trimesh, points: np.ndarray, config: SegmenterConfig):
    """Named height bands ``[(z_lo, z_hi, name)]`` bottom to top, and the object's kind."""
    cols = _columns(mesh, config)
    coverage = _hull_coverage(cols)
    share = cols.inside.sum(axis=0) / max(int(cols.outline.sum()), 1)
    slab = (coverage >= config.slab_coverage) & (share >= config.slab_share)
    k = len(cols.z)
    dz = float(cols.z[1] - cols.z[0]) if k > 1 else 1.0
    edges = np.concatenate([cols.z - dz / 2, [cols.z[-1] + dz / 2]])
    bands: list[list] = []  # [a, b, type]
    for a, b in _runs(slab):
        cuts = [a] + [j for j in range(a + 1, b) if cols.seam[j] >= 0.5] + [b]
        for lo_i, hi_i in zip(cuts, cuts[1:], strict=False):
            bands.append([lo_i, hi_i, "slab"])
    for a, b in _runs(~slab):  # sparse levels, split where their plan kind changes
        kinds = [_level_kind(points, cols, float(edges[max(j - 2, a)]),
                             float(edges[min(j + 3, b)])) for j in range(a, b)]
        start = a
        for j in range(a + 1, b + 1):
            if j == b or kinds[j - a] != kinds[start - a]:
                bands.append([start, j, kinds[start - a]])
                start = j
    bands.sort(key=lambda r: r[0])
    slabs = [r for r in bands if r[2] == "slab"]
    top_slab = slabs[-1] if slabs and slabs[-1][1] >= k - max(2, int(0.12 * k)) else None
    solid = [r for r in slabs if r[1] - r[0] >= 0.4 * k]
    names: list[str] = []
    for band in bands:
        a, b, typ = band
        if typ != "slab":
            names.append(typ)
        elif band is top_slab and not (solid and band is solid[0]):
            names.append("top")
        elif solid and band is solid[0]:
            names.append("body")
        elif a <= max(2, int(0.06 * k)):
            names.append("floor")
        else:
            names.append("shelf")
    if solid:
        kind = "box"
        body_i = bands.index(solid[0])
        names = ["top" if i > body_i and bands[i][2] == "slab" else "body"
                 for i in range(len(bands))]
    else:
        kind = "platform" if top_slab is not None else "container"
        # Levels the vertical lines found empty hold only thin, upright material (walls
        # thinner than a grid cell), or the gaps between legs.
        for i in range(len(bands)):
            if names[i] == "air":
                below = names[i - 1] if i else ""
                above = names[i + 1] if i + 1 < len(names) else ""
                names[i] = "legs" if "legs" in (below, above) else "walls"
        # A ring band right under the top, with posts below it, is an apron: part of the top.
        for i in range(2, len(bands)):
            if names[i] == "top" and names[i - 1] == "walls" and names[i - 2] == "legs" and \
                    bands[i - 1][1] - bands[i - 1][0] <= 0.25 * k:
                names[i - 1] = "top"
        # A ring band between post bands (stretchers) belongs to the legs.
        for i in range(1, len(bands) - 1):
            if names[i] == "walls" and names[i - 1] == "legs" and names[i + 1] == "legs":
                names[i] = "legs"
        if kind == "container":  # a container is floor and walls
            names = ["walls" if n in ("legs", "shelf") else n for n in names]
    layers: list[list[Any]] = []
    for (a, b, _), name in zip(bands, names, strict=True):
        if layers and layers[-1][2] == name:
            layers[-1][1] = float(edges[b])
        else:
            layers.append([float(edges[a]), float(edges[b]), name])
    return [tuple(layer) for layer in layers], kind


def _platform_split(mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray,
                    config: SegmenterConfig):
    layers, kind = _platform_layers(mesh, points, config)
    z = points[:, 2]
    labels = np.full(len(points), layers[-1][2], dtype=object)
    labels[z < layers[0][1]] = layers[0][2]
    for z_lo, z_hi, name in layers:
        labels[(z >= z_lo) & (z < z_hi)] = name
    # A slab's own top and bottom faces lie on its band's edges: give horizontal samples
    # within a level of a slab band to that slab.
    dz = max((layers[-1][1] - layers[0][0]) / 80, 0.002)
    horizontal = np.abs(normals[:, 2]) >= 0.9
    for z_lo, z_hi, name in layers:
        if name in ("top", "floor", "shelf", "body"):
            near = horizontal & (z >= z_lo - 1.5 * dz) & (z <= z_hi + 1.5 * dz)
            labels[near] = name
    return labels, kind


# ----------------------------------------------------------------------------- main entry
def segment_mesh(mesh: trimesh.Trimesh, *, grasp: Sequence[float] | np.ndarray | None = None,
                 config: SegmenterConfig | None = None) -> Segmentation:
    """Split an unlabelled mesh into parts named by role.

    Args:
        mesh: One triangle mesh [m] resting with z up (the tool frame convention).
        grasp: The grasp keypoint (3,) [m], if known: it marks the handle end of a stick.
        config: Segmenter parameters.

    Returns:
        The :class:`Segmentation`; its ``parts`` are sub-meshes of (a subdivided copy of)
        ``mesh``, and its ``assembly`` a primitive part tree approximating the object.

    Raises:
        SegmentationError: The mesh is empty or not finite.
    """
    config = config or SegmenterConfig()
    points, normals = _samples(mesh, config)
    grasp_arr = None if grasp is None else np.asarray(grasp, dtype=float).reshape(3)
    graph = _knn_graph(points, config.neighbours)
    labels, t, boundary, kind, elongation = _stick_split(points, graph, grasp_arr, config)
    if elongation < config.min_elongation:
        labels, kind = _platform_split(mesh, points, normals, config)
        t, boundary = None, None
    labels = _absorb_small(points, labels, config.min_part_fraction)
    # Canonical order: from the handle end (sticks) or from the floor up (the first is the root).
    key = t if t is not None else points[:, 2]
    order = sorted(set(labels), key=lambda name: float(np.mean(key[labels == name])))
    parts = _part_meshes(mesh, points, labels, order)
    seg = Segmentation(parts=parts, kind=kind, points=points, labels=labels, axis_t=t,
                       boundary_t=boundary)
    try:
        assembly = _approximate_assembly(seg)
    except ToolAnalogyError:  # a degenerate piece has no primitive: no approximation
        assembly = None
    return dataclasses.replace(seg, assembly=assembly)


def _absorb_small(points: np.ndarray, labels: np.ndarray, fraction: float) -> np.ndarray:
    labels = labels.copy()
    while True:
        names, counts = np.unique(labels, return_counts=True)
        if len(names) <= 1:
            return labels
        small = names[counts < fraction * len(labels)]
        if len(small) == 0:
            return labels
        victim = small[np.argmin(counts[np.isin(names, small)])]
        keep = labels != victim
        _, idx = cKDTree(points[keep]).query(points[~keep])
        labels[~keep] = labels[keep][idx]


def _part_meshes(mesh: trimesh.Trimesh, points: np.ndarray, labels: np.ndarray,
                 order: Sequence[str]) -> dict[str, trimesh.Trimesh]:
    # Split long faces (a rod's side) so the cut between two parts can fall inside them.
    max_edge = float(max(mesh.extents)) / 30
    try:
        verts, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge,
                                                        max_iter=6)
        work = trimesh.Trimesh(verts, faces, process=False)
    except ValueError:
        work = mesh
    _, idx = cKDTree(points).query(work.triangles_center)
    face_labels = labels[idx]
    out = {}
    for name in order:
        sel = np.flatnonzero(face_labels == name)
        if len(sel):
            piece = work.submesh([sel], append=True)
            assert isinstance(piece, trimesh.Trimesh)
            out[str(name)] = piece
    return out


# ----------------------------------------------------------------------------- approximation
def _approximate_assembly(seg: Segmentation) -> Assembly:
    """A coarse primitive part tree for the segmented parts (keypoints are added later).

    Sticks: the handle becomes a Cylinder along its centre line, the head a Box (a blade or a
    flat head) or a BowlShell (a concave head) hanging from the handle's end. Other objects:
    one axis-aligned Box per part, all hanging from the first (exact for a solid box).
    """
    if seg.kind in ("stick", "rod"):
        assert seg.axis_t is not None
        names = list(seg.parts)
        handle = names[0]
        mask = seg.labels == handle
        hpts, ht = seg.points[mask], seg.axis_t[mask]
        start = hpts[ht <= np.quantile(ht, 0.05)].mean(axis=0)
        end = hpts[ht >= np.quantile(ht, 0.95)].mean(axis=0)
        rot = _frame(end - start)
        local = (hpts - start) @ rot
        x0, x1 = float(local[:, 0].min()), float(local[:, 0].max())
        radius = max(float(np.median(np.linalg.norm(local[:, 1:], axis=1))), 1e-3)
        origin = start + x0 * rot[:, 0]
        length = max(x1 - x0, 2e-3)
        parts = [Part(handle, Cylinder(radius, length), rpy=_rpy(rot), offset=_vec3(origin))]
        if len(names) > 1:
            head = names[1]
            mask = seg.labels == head
            pts, tt = seg.points[mask], seg.axis_t[mask]
            joint = origin + length * rot[:, 0]
            tip = pts[tt >= np.quantile(tt, 0.95)].mean(axis=0)
            hrot = _frame(tip - joint)
            hl = (pts - joint) @ hrot
            lo, hi = hl.min(axis=0), hl.max(axis=0)
            ext = np.maximum(hi - lo, 2e-3)
            shape: BowlShell | Box
            if head == "head" and ext[2] > 0.2 * ext[1]:
                thickness = min(0.004, 0.5 * float(ext[2]))
                shape = BowlShell(float(ext[0]), float(ext[1]),
                                  depth=max(float(ext[2]) - thickness, 0.0), thickness=thickness)
                box_origin = np.array([lo[0], (lo[1] + hi[1]) / 2, hi[2]])  # the rim's start
            else:
                shape = Box(_vec3(ext))
                box_origin = np.array([lo[0], (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
            offset = rot.T @ (hrot @ box_origin)  # from the handle's end, in the handle frame
            parts.append(Part(head, shape, parent=handle, anchor=(1.0, 0.0, 0.0),
                              rpy=_rpy(rot.T @ hrot), offset=_vec3(offset)))
        return Assembly(parts, {})
    parts, root, root_origin = [], None, np.zeros(3)
    for name, mesh in seg.parts.items():
        lo, hi = mesh.bounds
        size = tuple(float(v) for v in np.maximum(hi - lo, 1e-3))
        origin = np.array([lo[0], (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2])
        if root is None:
            root, root_origin = name, origin
            parts.append(Part(name, Box(_vec3(size)), offset=_vec3(origin)))
        else:
            parts.append(Part(name, Box(_vec3(size)), parent=root, anchor=(0.0, 0.0, 0.0),
                              offset=_vec3(origin - root_origin)))
    return Assembly(parts, {})


def _anchor_keypoints(assembly: Assembly, seg: Segmentation,
                      keypoints) -> Assembly:
    """Re-anchor tool-frame keypoints on the parts of an approximate assembly."""
    poses = assembly.world_transforms()
    anchored = {}
    for name, point in keypoints.items():
        point = np.asarray(point, dtype=float)
        part = str(seg.label_points(point[None])[0])
        pose = poses[part]
        local = pose[:3, :3].T @ (point - pose[:3, 3])
        scales = np.maximum(np.asarray(assembly.parts[part].shape.half_widths, dtype=float), 1e-9)
        anchored[name] = (part, _vec3(local / scales))
    return Assembly(list(assembly.parts.values()), anchored)


def _frame(axis: np.ndarray) -> np.ndarray:
    x = axis / max(np.linalg.norm(axis), 1e-12)
    z = np.array([0.0, 0.0, 1.0]) - x[2] * x
    if np.linalg.norm(z) < 1e-6:
        z = np.array([0.0, 1.0, 0.0]) - x[1] * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def _vec3(values) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _rpy(rot: np.ndarray) -> tuple[float, float, float]:
    return matrix_to_rpy(rot)


def segment_tool(tool: Tool, *, use_grasp: bool = True,
                 config: SegmenterConfig | None = None) -> Tool:
    """The tool with its mesh segmented, ready for the editor.

    The result keeps the tool's mesh, mass, keypoints and friction; ``parts`` are the
    segmented pieces of its mesh, and ``assembly`` the coarse primitive tree of
    :attr:`Segmentation.assembly` with the tool's keypoints anchored on it, so features can be
    measured on the real pieces and edits produce the primitive approximation.
    ``metadata["segmentation"]`` records the kind of object and the roles found.
    """
    seg = segment_mesh(tool.mesh, grasp=tool.keypoints.get("grasp") if use_grasp else None,
                       config=config)
    assembly = None if seg.assembly is None else _anchor_keypoints(seg.assembly, seg,
                                                                   tool.keypoints)
    meta = dict(tool.metadata)
    meta["segmentation"] = {"kind": seg.kind, "roles": seg.roles}
    return dataclasses.replace(tool, parts=dict(seg.parts), assembly=assembly, metadata=meta)


# ----------------------------------------------------------------------------- evaluation
def _true_part_of_faces(tool: Tool) -> np.ndarray:
    """Part index of every face of ``tool.mesh`` (it is the concatenation of ``tool.parts``)."""
    counts = [len(m.faces) for m in tool.parts.values()]
    if sum(counts) != len(tool.mesh.faces):
        raise SegmentationError(f"tool {tool.name!r}: its mesh is not the concatenation of its "
                                "parts; cannot tell each face's true part")
    return np.repeat(np.arange(len(counts)), counts)


def ground_truth_classes(tool: Tool, points: np.ndarray | None = None, *,
                         min_fraction: float = 0.05, n_points: int = 4000,
                         seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Surface samples of a tool with known parts, and the role class of each.

    Roles come from ``tool.metadata["part_roles"]`` ({part: role}) when present, else from
    the part names. A class covering less than ``min_fraction`` of the samples is merged into
    the class of the part its parts hang from (the nearest ancestor in ``tool.assembly`` with a
    larger class), or else into the nearest other class.

    Returns:
        ``(points (n, 3) [m], classes (n,))``.
    """
    if not tool.parts:
        raise SegmentationError(f"tool {tool.name!r} has no known parts to score against")
    names = list(tool.parts)
    raw_roles = tool.metadata.get("part_roles") or {}
    roles = dict(raw_roles) if isinstance(raw_roles, dict) else {}
    part_class = {n: role_class(str(roles.get(n, n))) for n in names}
    if points is None:
        points, faces = trimesh.sample.sample_surface(tool.mesh, n_points, seed=seed)
        part_idx = _true_part_of_faces(tool)[faces]
    else:
        dists = np.stack([trimesh.proximity.closest_point(tool.parts[n], points)[1]
                          for n in names], axis=1)
        part_idx = np.argmin(dists, axis=1)
    point_part = np.array(names, dtype=object)[part_idx]
    classes = np.array([part_class[p] for p in point_part], dtype=object)
    known = set(ROLE_CLASSES.values())
    for _ in range(len(set(classes))):
        uniq, counts = np.unique(classes, return_counts=True)
        # Details (roles outside the taxonomy) always merge; known classes when tiny.
        small = [c for c, k in zip(uniq, counts, strict=True)
                 if c not in known or k < min_fraction * len(classes)]
        if not small or len(uniq) == 1:
            break
        victim = min(small, key=lambda c: (c in known, counts[list(uniq).index(c)]))
        for part in {p for p, c in zip(point_part, classes, strict=True) if c == victim}:
            target = _ancestor_class(tool, part, part_class, victim, classes, uniq, counts,
                                     min_fraction)
            mask = (point_part == part) & (classes == victim)
            if target is None:
                keep = classes != victim
                _, idx = cKDTree(points[keep]).query(points[mask])
                classes[mask] = classes[keep][idx]
            else:
                classes[mask] = target
    return np.asarray(points, dtype=float), classes


def _ancestor_class(tool, part, part_class, victim, classes, uniq, counts, min_fraction):
    if tool.assembly is None or part not in tool.assembly.parts:
        return None
    known = set(ROLE_CLASSES.values())
    big = {c for c, k in zip(uniq, counts, strict=True)
           if k >= min_fraction * len(classes) and c in known}
    node = tool.assembly.parts[part].parent
    while node is not None:
        if part_class[node] != victim and part_class[node] in big:
            return part_class[node]
        node = tool.assembly.parts[node].parent
    # The root is the tiny part: take the biggest class among its children instead.
    for child in tool.assembly.children(part):
        if part_class.get(child) in big:
            return part_class[child]
    return None


@dataclasses.dataclass(frozen=True)
class ObjectScore:
    """How one object was segmented.

    Attributes:
        name: Object name.
        correct: Predicted classes equal the true ones and every class's IoU > 0.5.
        true_classes: Role classes of the known parts (after merging tiny ones).
        predicted_classes: Role classes of the predicted parts.
        iou: ``{class: IoU}`` over the surface samples, for every true or predicted class.
        kind: What the segmenter took the object for.
    """

    name: str
    correct: bool
    true_classes: tuple[str, ...]
    predicted_classes: tuple[str, ...]
    iou: dict[str, float]
    kind: str = ""


def score_segmentation(true_classes: np.ndarray, predicted_classes: np.ndarray, *,
                       name: str = "", kind: str = "", threshold: float = 0.5) -> ObjectScore:
    """Score predicted against true role classes of the same surface samples.

    An object is segmented correctly when the two class sets are equal and every class's
    intersection over union (over samples) exceeds ``threshold``.

    Args:
        true_classes: True class (n,) of each sample.
        predicted_classes: Predicted class (n,) of each sample (already mapped to classes).
    """
    true_classes = np.asarray(true_classes, dtype=object)
    predicted_classes = np.asarray(predicted_classes, dtype=object)
    if true_classes.shape != predicted_classes.shape or true_classes.ndim != 1:
        raise SegmentationError(f"true and predicted labels must be two (n,) arrays, got "
                                f"{true_classes.shape} and {predicted_classes.shape}")
    true_set, pred_set = set(true_classes), set(predicted_classes)
    iou = {}
    for cls in sorted(true_set | pred_set):
        t, p = true_classes == cls, predicted_classes == cls
        union = int((t | p).sum())
        iou[cls] = float((t & p).sum()) / union if union else 0.0
    correct = true_set == pred_set and all(v > threshold for v in iou.values())
    return ObjectScore(name, bool(correct), tuple(sorted(true_set)), tuple(sorted(pred_set)),
                       iou, kind)


def score_tool(tool: Tool, *, use_grasp: bool = True, config: SegmenterConfig | None = None,
               min_fraction: float = 0.05) -> ObjectScore:
    """Segment ``tool.mesh`` as if unlabelled and score it against ``tool.parts``."""
    points, truth = ground_truth_classes(tool, min_fraction=min_fraction)
    seg = segment_mesh(tool.mesh, grasp=tool.keypoints.get("grasp") if use_grasp else None,
                       config=config)
    predicted = np.array([role_class(str(r)) for r in seg.label_points(points)], dtype=object)
    return score_segmentation(truth, predicted, name=tool.name, kind=seg.kind)


def segmentation_accuracy(tools: Iterable[Tool], **kwargs) -> tuple[float, list[ObjectScore]]:
    """Fraction of tools segmented correctly, and every tool's :class:`ObjectScore`.

    Keyword arguments go to :func:`score_tool`.
    """
    scores = [score_tool(tool, **kwargs) for tool in tools]
    if not scores:
        raise SegmentationError("no tools to score; pass at least one tool with known parts")
    return sum(s.correct for s in scores) / len(scores), scores


def library_tools(task: str | None = None) -> list[Tool]:
    """The object library's tools (role ``"library"``), optionally of one task."""
    return [make_tool(e.name) for e in tool_entries(task=task, role="library")]
