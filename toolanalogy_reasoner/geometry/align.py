"""Rigid alignment of point clouds: a PCA initial guess, then trimmed point-to-point ICP.

Every transform is a homogeneous (4, 4) matrix ``T`` that maps *source* points into the
*target* frame: ``target ~ R @ source + t``. In the classifier the source is a model of the
tool (tool frame) and the target the observed cloud (camera or world frame).

Two modes:

* ``"se3"``: a free rotation and translation.
* ``"se2z"``: for table-top objects. The source's tilt (the rotation part of the initial
  transform, the identity for a tool lying in its resting pose) stays fixed; ICP solves a yaw
  about the target's z axis and a full 3-D translation. The objects rest on the same table, so
  this removes the roll and pitch that a partial view cannot pin down. With ``fixed_z`` the
  vertical translation is pinned as well (the object rests on a surface of known height, so
  its lowest point is known to lie there): only the yaw and the horizontal translation are
  solved, which makes heights and thicknesses measurable from where the top of the object is.

ICP pairs points both ways, each direction with its own weight: every target point with its
nearest source point, and every source point (only those facing ``camera``, when one is
given) with its nearest target point. With a partial target and a camera this is the
visibility-aware Chamfer distance the classifier uses; trimming (keeping the closest
``trim`` fraction of each direction's pairs) makes it robust to clutter and to model parts
the view cannot see.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from toolanalogy_reasoner.geometry.chamfer import (
    GeometryError,
    as_cloud,
    facing_mask,
    foreshortened_mask,
)
from toolanalogy_reasoner.geometry.pca import pca_candidates, pca_frame
from toolanalogy_reasoner.geometry.transforms import (
    MODES,
    FixedZ,
    _check_mode,
    _fixed_z,
    _homogeneous,
    apply_transform,
    invert,
    rotation_z,
)

__all__ = [
    "MODES",
    "Alignment",
    "align",
    "apply_transform",
    "icp",
    "invert",
    "pca_candidates",
    "pca_frame",
    "rigid_fit",
    "rotation_z",
    "surfel_distances",
    "visible_source",
]


@dataclasses.dataclass(frozen=True)
class Alignment:
    """The result of an alignment.

    Attributes:
        transform: (4, 4) mapping source points into the target frame.
        residual: Weighted, trimmed mean nearest-neighbour distance [m] at the last iterate
            (what ICP minimised).
        chamfer: Weighted Chamfer distance [m] over all points (untrimmed), at ``transform``.
        iterations: ICP iterations run.
        converged: Whether the residual stopped improving by more than the tolerance.
        mode: ``"se3"`` or ``"se2z"``.
    """

    transform: np.ndarray
    residual: float
    chamfer: float
    iterations: int
    converged: bool
    mode: str

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map source-frame points (n, 3) into the target frame."""
        return apply_transform(self.transform, points)


def rigid_fit(p: np.ndarray, q: np.ndarray, w: np.ndarray | None = None, *, mode: str = "se3",
              tilt: np.ndarray | None = None, fixed_z: float | None = None) -> np.ndarray:
    """The rigid transform (4, 4) minimising ``sum w_i ||T p_i - q_i||^2`` (weighted Kabsch).

    In ``"se2z"`` mode the rotation is ``Rz(yaw) @ tilt`` (tilt fixed, identity by default) and
    only the yaw and the translation are solved; ``fixed_z`` [m] pins the translation's z
    (a yaw does not move points vertically, so the yaw and x, y stay optimal).
    """
    _check_mode(mode)
    w = np.ones(len(p)) if w is None else np.asarray(w, dtype=np.float64)
    wsum = float(w.sum())
    if len(p) == 0 or wsum <= 0:
        raise GeometryError("no point pairs to fit a transform to")
    base = np.eye(3) if tilt is None else np.asarray(tilt, dtype=np.float64)
    if mode == "se2z":
        p = p @ base.T
    p_bar = (w[:, None] * p).sum(axis=0) / wsum
    q_bar = (w[:, None] * q).sum(axis=0) / wsum
    pc, qc = p - p_bar, q - q_bar
    if mode == "se3":
        h = (w[:, None] * pc).T @ qc
        u, _, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
        rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    else:
        s = float((w * (pc[:, 0] * qc[:, 0] + pc[:, 1] * qc[:, 1])).sum())
        c = float((w * (pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0])).sum())
        rot = rotation_z(math.atan2(c, s))
    trans = q_bar - rot @ p_bar
    if mode == "se2z":
        rot = rot @ base
        pinned = _fixed_z(fixed_z, rot, mode)
        if pinned is not None:
            trans[2] = pinned
    elif fixed_z is not None:
        _fixed_z(fixed_z, rot, mode)  # raises: se3 has no vertical to pin
    return _homogeneous(rot, trans)


def _trimmed(dist: np.ndarray, trim: float) -> np.ndarray:
    if trim >= 1.0 or len(dist) < 4:
        return np.ones(len(dist), dtype=bool)
    return dist <= np.quantile(dist, trim)


def icp(
    source: np.ndarray,
    target: np.ndarray,
    init: np.ndarray | None = None,
    *,
    mode: str = "se3",
    max_iterations: int = 30,
    tolerance: float = 1e-6,
    trim: float = 0.9,
    target_to_source: float = 1.0,
    source_to_target: float = 1.0,
    source_normals: np.ndarray | None = None,
    camera: np.ndarray | None = None,
    source_tree: cKDTree | None = None,
    target_tree: cKDTree | None = None,
    evaluate_final: bool = True,
    metric: str = "point",
    point_weight: float = 0.1,
    reverse_points: int | None = None,
    visibility: Callable[[np.ndarray], np.ndarray] | None = None,
    fixed_z: FixedZ = None,
    surfel_radius: float | None = None,
    foreshorten: bool = False,
) -> Alignment:
    """Trimmed, two-way ICP from ``init``, point-to-point or point-to-plane.

    Each iteration pairs every target point with its nearest (transformed) source point and,
    if ``source_to_target > 0``, every source point (those whose normals face ``camera``, when
    given) with its nearest target point, and keeps the closest ``trim`` fraction of each set.
    ``metric="point"`` then solves the weighted rigid fit in closed form (:func:`rigid_fit`);
    ``metric="plane"`` takes one Gauss-Newton step on the distances along the source normals
    plus ``point_weight`` times the point distances (the small point term keeps sliding along
    flat or cylindrical faces determined). Point-to-plane converges in a few iterations where
    point-to-point needs tens, which matters when every candidate of a search is re-aligned.
    Both KD-trees stay fixed: the query points are moved instead. The best transform seen (by
    the weighted mean nearest-neighbour distance) is returned.

    Args:
        source: (n, 3) [m], e.g. the model in the tool frame.
        target: (m, 3) [m], e.g. the observed cloud.
        init: Initial transform (4, 4); identity by default. In ``"se2z"`` mode its rotation is
            the fixed tilt and only the yaw about z changes.
        mode: ``"se3"`` or ``"se2z"``.
        max_iterations: Iteration cap.
        tolerance: Stop when the residual improves by less than this [m].
        trim: Fraction (0, 1] of each direction's pairs kept.
        target_to_source: Weight of the target-to-source pairs (a partial target lies on the
            source surface, so this direction is always trustworthy).
        source_to_target: Weight of the source-to-target pairs (0 disables them).
        source_normals: (n, 3) normals of ``source``, needed with ``camera``.
        camera: Camera position (3,) [m] in the target frame; source points facing away from
            it are left out of the source-to-target pairs.
        source_tree, target_tree: Optional prebuilt trees of the two clouds. ``target_tree``
            may index a denser sample of the target's surface than ``target`` (its points are
            the partners of the source-to-target pairs).
        evaluate_final: When the iteration cap is reached, score the last update (two more
            tree queries). With False the result is the best transform whose cost is already
            known, at most one update behind; cheaper when ICP only polishes a candidate.
        metric: ``"point"`` or ``"plane"`` (needs ``source_normals``).
        point_weight: Weight of the point-to-point term in ``"plane"`` mode.
        reverse_points: Use at most this many (visible) source points for the source-to-target
            pairs; with a shuffled source (a random surface sample) they are a random subset,
            so a dense source can serve the other direction at no extra cost here.
        visibility: Optional occlusion test, ``visibility(points) -> (m,) bool`` for points
            (m, 3) in the target frame: whether the camera could see them (e.g. a
            :class:`~toolanalogy_reasoner.geometry.DepthVisibility` on the observed depth
            image, which also knows about other objects in front). Applied after the
            back-face test; needs ``camera``.
        fixed_z: ``"se2z"`` only: pin the translation's z [m] (a number, or a function of
            the fixed rotation ``init[:3, :3]``), e.g. so that the model's lowest point lies
            on the support surface the object rests on. None leaves it free.
        surfel_radius: With ``source_normals``, score each target point by its distance to
            the nearest source sample taken as a small disc of this radius [m] (the patch of
            surface the sample stands for: ``sqrt(area / (pi n))``) instead of as a point: the
            distance along the sample's normal, plus whatever of the distance along the surface
            exceeds the radius. A sparse model then no longer puts a floor of about half its
            sample spacing under the cost, which would hide the few-millimetre differences
            between slider settings; a point beyond a part's edge still counts in full.
        foreshorten: With ``camera``, thin the facing source points by foreshortening
            (:func:`~toolanalogy_reasoner.geometry.foreshortened_mask`, keep-probability
            ``cos`` of the angle to the line of sight) before the source-to-target pairs, so
            faces seen edge-on weigh as little as the few pixels a camera gives them.

    Returns:
        The :class:`Alignment`.

    Raises:
        GeometryError: Bad clouds, weights or options (``fixed_z`` outside ``"se2z"``).
    """
    _check_mode(mode)
    src = as_cloud(source, "source cloud")
    tgt = as_cloud(target, "target cloud")
    if not 0.0 < trim <= 1.0:
        raise GeometryError(f"trim must be in (0, 1], got {trim}")
    if target_to_source < 0 or source_to_target < 0 or target_to_source + source_to_target <= 0:
        raise GeometryError("ICP weights must be >= 0 and not both 0")
    if metric not in ("point", "plane"):
        raise GeometryError(f"unknown ICP metric {metric!r}; use 'point' or 'plane'")
    normals = None if source_normals is None else np.asarray(source_normals, dtype=np.float64)
    if normals is not None and normals.shape != src.shape:
        raise GeometryError(f"source_normals must have the source's shape {src.shape}, got "
                            f"{normals.shape}")
    if camera is not None and normals is None:
        raise GeometryError("camera given without source_normals; pass the source's normals "
                            "(n, 3) so its hidden side can be left out")
    if visibility is not None and camera is None:
        raise GeometryError("visibility given without camera; pass the camera position (3,)")
    if metric == "plane" and normals is None:
        raise GeometryError("point-to-plane ICP needs source_normals (n, 3); pass them or use "
                            "metric='point'")
    transform = np.eye(4) if init is None else np.asarray(init, dtype=np.float64).copy()
    tilt = transform[:3, :3].copy()
    pinned = _fixed_z(fixed_z, tilt, mode)
    if pinned is not None:
        transform[2, 3] = pinned
    s_tree = source_tree or cKDTree(src)
    t_tree = target_tree if target_tree is not None or source_to_target == 0 else cKDTree(tgt)
    cam = None if camera is None else _View(np.asarray(camera, dtype=np.float64).reshape(3),
                                            visibility, foreshorten)
    best_residual, best_transform = np.inf, transform
    previous = np.inf
    converged = False
    iterations = 0
    cap = max(1, int(max_iterations))
    for it in range(cap):
        iterations += 1
        # The last update is only used when it is scored (evaluate_final): otherwise neither
        # it nor the pairs it is solved from are made.
        updates = evaluate_final or it + 1 < cap
        residual, p, q, w, idx = _pairs(transform, src, tgt, s_tree, t_tree, trim,
                                        target_to_source, source_to_target, normals, cam,
                                        reverse_points, surfel_radius, assemble=updates)
        if residual < best_residual:
            best_residual, best_transform = residual, transform
        if previous - residual < tolerance:
            converged = True
            break
        previous = residual
        if not updates:
            break
        if metric == "plane":
            assert normals is not None  # checked above
            transform = _plane_step(transform, p, normals[idx], q, w, mode, point_weight,
                                    pinned)
        else:
            # In se2z mode the tilt of the initial transform stays; only the yaw is solved.
            transform = rigid_fit(p, q, w, mode=mode, tilt=tilt if mode == "se2z" else None,
                                  fixed_z=pinned)
    if not converged and evaluate_final:
        residual, *_ = _pairs(transform, src, tgt, s_tree, t_tree, trim, target_to_source,
                              source_to_target, normals, cam, reverse_points, surfel_radius,
                              assemble=False)
        if residual < best_residual:
            best_residual, best_transform = residual, transform
    chamfer = best_residual if trim >= 1.0 else _full_cost(
        best_transform, src, tgt, s_tree, t_tree, target_to_source, source_to_target,
        normals, cam, reverse_points, surfel_radius)
    return Alignment(best_transform, float(best_residual), float(chamfer), iterations,
                     converged, mode)


def _plane_step(transform: np.ndarray, p: np.ndarray, n: np.ndarray, q: np.ndarray,
                w: np.ndarray, mode: str, point_weight: float,
                pinned: float | None = None) -> np.ndarray:
    """One Gauss-Newton step of weighted point-to-plane (+ point-to-point) alignment.

    With ``pinned`` (se2z) the z translation is held at that value: its row and column are
    left out of the normal equations.
    """
    rot, trans = transform[:3, :3], transform[:3, 3]
    x = p @ rot.T + trans
    nw = n @ rot.T
    wsum = float(w.sum())
    c = (w[:, None] * x).sum(axis=0) / wsum
    d = x - c
    e = x - q
    r = np.einsum("ij,ij->i", nw, e)
    lam = max(point_weight, 0.0)
    # Normal equations of the plane rows n.(J dx) plus lam times the point rows J dx, with
    # J = [omega x d, I]. Because d is centred on the weighted centroid, the point rows'
    # rotation-translation blocks vanish, leaving sums of |d|^2 I - d d^T and of d x e.
    wd = d * w[:, None]
    if mode == "se2z":
        # Only the yaw's column: the z components of d x nw and d x e (np.cross's own
        # arithmetic, without its axis handling, which cost more than the products).
        plane = np.column_stack([nw[:, 1] * d[:, 0] - nw[:, 0] * d[:, 1], nw])
        h_point = np.diag([float((wd[:, 0] * d[:, 0] + wd[:, 1] * d[:, 1]).sum()),
                           wsum, wsum, wsum])
        cross_z = d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]
        g_point = np.concatenate([[float((w * cross_z).sum())], (w[:, None] * e).sum(0)])
    else:
        cross = np.cross(d, e)
        plane = np.column_stack([np.cross(d, nw), nw])
        h_point = np.zeros((6, 6))
        h_point[:3, :3] = float((wd * d).sum()) * np.eye(3) - wd.T @ d
        h_point[3:, 3:] = wsum * np.eye(3)
        g_point = np.concatenate([(w[:, None] * cross).sum(0), (w[:, None] * e).sum(0)])
    wp = plane * w[:, None]
    hess = wp.T @ plane + lam * h_point
    grad = wp.T @ r + lam * g_point
    hess += 1e-9 * np.trace(hess) * np.eye(len(hess))
    if mode == "se2z" and pinned is not None:
        free = [0, 1, 2]  # yaw, x, y: a yaw about the vertical moves no point up or down
        delta = np.zeros(4)
        delta[free] = -np.linalg.solve(hess[np.ix_(free, free)], grad[free])
    else:
        delta = -np.linalg.solve(hess, grad)
    if mode == "se2z":
        step_rot = rotation_z(float(delta[0]))
        step_t = delta[1:4]
        if pinned is not None:
            out = _homogeneous(step_rot @ rot, step_rot @ (trans - c) + c + step_t)
            out[2, 3] = pinned
            return out
    else:
        omega = delta[:3]
        angle = float(np.linalg.norm(omega))
        if angle < 1e-12:
            step_rot = np.eye(3)
        else:
            k = omega / angle
            kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
            step_rot = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
        step_t = delta[3:6]
    return _homogeneous(step_rot @ rot, step_rot @ (trans - c) + c + step_t)


class _View(NamedTuple):
    """The camera: its position (3,) in the target frame, an optional occlusion test, and
    whether facing points are thinned by foreshortening (:func:`foreshortened_mask`)."""

    position: np.ndarray
    test: Callable[[np.ndarray], np.ndarray] | None = None
    foreshorten: bool = False


def _visible(transform: np.ndarray, src: np.ndarray, normals: np.ndarray | None,
             cam: _View | None) -> np.ndarray:
    if cam is None or normals is None:
        return np.ones(len(src), dtype=bool)
    cam_src = (cam.position - transform[:3, 3]) @ transform[:3, :3]
    mask = (foreshortened_mask if cam.foreshorten else facing_mask)(src, normals, cam_src)
    if cam.test is not None and mask.any():
        where = np.flatnonzero(mask)
        mask[where] = np.asarray(cam.test(src[where] @ transform[:3, :3].T + transform[:3, 3]),
                                 dtype=bool)
    return mask


def visible_source(transform: np.ndarray, source: np.ndarray, normals: np.ndarray,
                   camera: np.ndarray, *,
                   visibility: Callable[[np.ndarray], np.ndarray] | None = None,
                   foreshorten: bool = False) -> np.ndarray:
    """(n,) bool: the source points (n, 3) the camera could see once ``transform`` (4, 4)
    moves them into the camera's frame, as the source-to-target pairs of :func:`icp` count
    them: facing the camera (thinned by foreshortening with ``foreshorten``), then passing
    ``visibility`` if given."""
    return _visible(transform, source, normals,
                    _View(np.asarray(camera, dtype=np.float64).reshape(3), visibility,
                          foreshorten))


def _reverse_subset(transform: np.ndarray, src: np.ndarray, normals: np.ndarray | None,
                    cam: _View | None, reverse_points: int | None) -> np.ndarray:
    """Indices of the source points used for source-to-target pairs.

    The visible ones; with a cap, the first ``reverse_points`` visible ones, found by testing
    only a prefix of the (shuffled) source four times the cap long.
    """
    pool = len(src) if reverse_points is None else min(len(src), 4 * int(reverse_points))
    vis = np.flatnonzero(_visible(transform, src[:pool],
                                  None if normals is None else normals[:pool], cam))
    return vis if reverse_points is None else vis[:int(reverse_points)]


def surfel_distances(points: np.ndarray, samples: np.ndarray, normals: np.ndarray,
                     idx: np.ndarray, dist: np.ndarray, radius: float) -> np.ndarray:
    """Distances (n,) [m] of points (n, 3) to discs of ``radius`` at their nearest samples.

    ``idx``/``dist`` are the nearest-sample indices and point distances (a KD-tree query);
    each sample ``samples[idx]`` with unit normal ``normals[idx]`` stands for a disc of
    surface: the distance is ``sqrt(along_normal^2 + max(0, across - radius)^2)``.
    """
    offset = points - samples[idx]
    along = np.abs(np.einsum("ij,ij->i", offset, normals[idx]))
    across = np.sqrt(np.maximum(dist * dist - along * along, 0.0))
    return np.sqrt(along * along + np.maximum(across - radius, 0.0) ** 2)


def _pairs(transform, src, tgt, s_tree, t_tree, trim, w_ts, w_st, normals, cam,
           reverse_points=None, surfel_radius=None, assemble=True):
    """Trimmed pairs both ways: (residual, source pts, target pts, weights, source indices);
    with ``assemble=False`` the residual alone (the other four None)."""
    rot, trans = transform[:3, :3], transform[:3, 3]
    tgt_in_src = (tgt - trans) @ rot
    p_idx, q_parts, w_parts = [], [], []
    residual = 0.0
    if w_ts > 0:
        dist, idx = s_tree.query(tgt_in_src, k=1)
        if surfel_radius is not None and normals is not None:
            dist = surfel_distances(tgt_in_src, src, normals, idx, dist, surfel_radius)
        if trim < 1.0:
            keep = _trimmed(dist, trim)
            idx, dist, q = idx[keep], dist[keep], tgt[keep]
        else:
            q = tgt
        if assemble:
            p_idx.append(idx)
            q_parts.append(q)
            w_parts.append(np.full(len(idx), w_ts / max(len(idx), 1)))
        residual += w_ts * float(dist.mean())
    if w_st > 0:
        vis = _reverse_subset(transform, src, normals, cam, reverse_points)
        if len(vis):
            dist, idx = t_tree.query(src[vis] @ rot.T + trans, k=1)
            if trim < 1.0:
                keep = _trimmed(dist, trim)
                vis, idx, dist = vis[keep], idx[keep], dist[keep]
            if assemble:
                p_idx.append(vis)
                q_parts.append(t_tree.data[idx])
                w_parts.append(np.full(len(vis), w_st / max(len(vis), 1)))
            residual += w_st * float(dist.mean())
        else:
            residual += w_st * 1e3
    if not assemble:
        return residual / (w_ts + w_st), None, None, None, None
    idx_all = np.concatenate(p_idx)
    return (residual / (w_ts + w_st), src[idx_all], np.concatenate(q_parts),
            np.concatenate(w_parts), idx_all)


def _full_cost(transform, src, tgt, s_tree, t_tree, w_ts, w_st, normals, cam,
               reverse_points=None, surfel_radius=None) -> float:
    total = 0.0
    if w_ts > 0:
        inv = invert(transform)
        local = tgt @ inv[:3, :3].T + inv[:3, 3]
        dist, idx = s_tree.query(local, k=1)
        if surfel_radius is not None and normals is not None:
            dist = surfel_distances(local, src, normals, idx, dist, surfel_radius)
        total += w_ts * float(dist.mean())
    if w_st > 0:
        vis = _reverse_subset(transform, src, normals, cam, reverse_points)
        if not len(vis):
            return math.inf
        moved = src[vis] @ transform[:3, :3].T + transform[:3, 3]
        total += w_st * float(t_tree.query(moved, k=1)[0].mean())
    return total / (w_ts + w_st)


def align(
    source: np.ndarray,
    target: np.ndarray,
    *,
    mode: str = "se3",
    tilts: tuple[np.ndarray, ...] = (np.eye(3),),
    starts: int = 3,
    max_iterations: int = 30,
    trim: float = 0.9,
    target_to_source: float = 1.0,
    source_to_target: float = 1.0,
    source_normals: np.ndarray | None = None,
    camera: np.ndarray | None = None,
    source_tree: cKDTree | None = None,
    target_tree: cKDTree | None = None,
    metric: str = "point",
    point_weight: float = 0.1,
    reverse_points: int | None = None,
    evaluate_final: bool = True,
    visibility: Callable[[np.ndarray], np.ndarray] | None = None,
    fixed_z: FixedZ = None,
    surfel_radius: float | None = None,
    foreshorten: bool = False,
) -> Alignment:
    """PCA initial alignment, then ICP from the best few starts; the best result by Chamfer.

    Every :func:`pca_candidates` transform is scored by the weighted Chamfer distance without
    iterating; ICP then runs from the ``starts`` best ones, and the alignment with the lowest
    final Chamfer distance wins. Arguments are as in :func:`icp`; ``tilts`` are the fixed
    source tilts tried in ``"se2z"`` mode (add a roll of pi to allow an upside-down object).
    """
    _check_mode(mode)
    src = as_cloud(source, "source cloud")
    tgt = as_cloud(target, "target cloud")
    s_tree = source_tree or cKDTree(src)
    t_tree = target_tree or cKDTree(tgt)
    cam = None if camera is None else _View(np.asarray(camera, dtype=np.float64).reshape(3),
                                            visibility, foreshorten)
    candidates = pca_candidates(src, tgt, mode=mode, tilts=tilts, fixed_z=fixed_z)
    scored: list[tuple[float, int, np.ndarray]] = []
    for init in candidates:
        cost = _full_cost(init, src, tgt, s_tree, t_tree, target_to_source, source_to_target,
                          source_normals, cam, reverse_points, surfel_radius)
        scored.append((cost, len(scored), init))
    scored.sort(key=lambda item: (item[0], item[1]))
    best: Alignment | None = None
    for _, _, init in scored[:max(1, int(starts))]:
        result = icp(src, tgt, init, mode=mode, max_iterations=max_iterations, trim=trim,
                     target_to_source=target_to_source, source_to_target=source_to_target,
                     source_normals=source_normals, camera=camera, source_tree=s_tree,
                     target_tree=t_tree, metric=metric, point_weight=point_weight,
                     reverse_points=reverse_points, evaluate_final=evaluate_final,
                     visibility=visibility, fixed_z=fixed_z, surfel_radius=surfel_radius,
                     foreshorten=foreshorten)
        if best is None or result.chamfer < best.chamfer:
            best = result
    assert best is not None
    return best

