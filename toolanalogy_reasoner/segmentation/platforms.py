"""Platforms and containers: horizontal plates by height, walls and legs between them."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

from toolanalogy_reasoner.segmentation.types import SegmenterConfig

__all__ = []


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

