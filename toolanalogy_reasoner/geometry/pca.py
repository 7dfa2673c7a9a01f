"""Principal-axis initial alignments: every sign and axis ambiguity as a candidate."""

from __future__ import annotations

import itertools
import math

import numpy as np

from toolanalogy_reasoner.geometry.chamfer import GeometryError, as_cloud
from toolanalogy_reasoner.geometry.transforms import (
    FixedZ,
    _check_mode,
    _fixed_z,
    _homogeneous,
    rotation_z,
)

__all__ = ["pca_candidates", "pca_frame", "xy_axis_angle", "yaw_candidates"]


def pca_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid (3,), principal axes (3, 3) as columns (a proper rotation, largest variance
    first) and the variances (3,) along them, of a cloud (n, 3)."""
    pts = as_cloud(points)
    centre = pts.mean(axis=0)
    cov = np.cov((pts - centre).T) if len(pts) > 1 else np.zeros((3, 3))
    values, vectors = np.linalg.eigh(cov)
    order = np.argsort(values)[::-1]
    axes = vectors[:, order]
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    return centre, axes, values[order]


def _signed_permutations() -> list[np.ndarray]:
    """The 24 proper rotations that permute and flip the coordinate axes."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, sign) in enumerate(zip(perm, signs, strict=True)):
                m[row, col] = sign
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


_PERMUTATIONS = _signed_permutations()


def xy_axis_angle(points: np.ndarray) -> float:
    """Angle [rad] of a cloud's (n, 3) major principal axis in the xy plane, about z."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    cov = xy.T @ xy / max(len(xy) - 1, 1)
    values, vectors = np.linalg.eigh(cov)
    major = vectors[:, int(np.argmax(values))]
    return math.atan2(major[1], major[0])


def pca_candidates(source: np.ndarray, target: np.ndarray, *, mode: str = "se3",
                   tilts: tuple[np.ndarray, ...] = (np.eye(3),),
                   fixed_z: FixedZ = None) -> list[np.ndarray]:
    """Initial transforms (4, 4) that put the source's principal axes on the target's.

    A principal axis has no sign, and axes with similar variances can swap, so all the
    ambiguous choices are returned and the caller keeps the best by Chamfer distance.

    * ``"se3"``: the 24 proper signed permutations of the axes, with centroids matched.
    * ``"se2z"``: for each fixed ``tilt`` (3, 3) of the source, the 4 yaws that align the
      major axes in the xy plane (sign, and a quarter turn for square footprints); xy from the
      centroids, z from the top (the highest points are the ones a camera above sees), or
      ``fixed_z`` (see :func:`icp`) when given.
    """
    _check_mode(mode)
    src = as_cloud(source, "source cloud")
    tgt = as_cloud(target, "target cloud")
    out = []
    if mode == "se3":
        c_s, a_s, _ = pca_frame(src)
        c_t, a_t, _ = pca_frame(tgt)
        for perm in _PERMUTATIONS:
            rot = a_t @ perm @ a_s.T
            out.append(_homogeneous(rot, c_t - rot @ c_s))
        return out
    theta_t = xy_axis_angle(tgt)
    for tilt in tilts:
        tilted = src @ np.asarray(tilt, dtype=np.float64).T
        theta_s = xy_axis_angle(tilted)
        for k in range(4):
            rot = rotation_z(theta_t - theta_s + k * math.pi / 2) @ tilt
            moved = src @ rot.T
            trans = np.empty(3)
            trans[:2] = tgt[:, :2].mean(axis=0) - moved[:, :2].mean(axis=0)
            pinned = _fixed_z(fixed_z, rot, mode)
            trans[2] = tgt[:, 2].max() - moved[:, 2].max() if pinned is None else pinned
            out.append(_homogeneous(rot, trans))
    return out


def yaw_candidates(target: np.ndarray, *, source_angle: float, source_centroid: np.ndarray,
                   tilt: np.ndarray, source_top: float | None = None,
                   fixed_z: float | None = None) -> list[np.ndarray]:
    """The ``"se2z"`` starts of :func:`pca_candidates` from a summary of the source.

    For a source scored against many targets (the classifier's start surfaces): its tilted
    cloud's xy axis angle [rad] (:func:`xy_axis_angle`), its centroid (3,) [m] before the
    tilt, and either the top of the tilted cloud [m] (the height is matched at the top) or a
    pinned height ``fixed_z`` [m].

    Args:
        target: The target cloud (n, 3) [m].
        source_angle: See above.
        source_centroid: See above.
        tilt: The source's fixed tilt (3, 3).
        source_top: See above; needed without ``fixed_z``.
        fixed_z: See above.

    Returns:
        Four transforms (4, 4): the yaws that align the major axes, and their quarter turns.
    """
    tgt = as_cloud(target, "target cloud")
    if fixed_z is None and source_top is None:
        raise GeometryError("yaw_candidates needs source_top or fixed_z to set the height")
    theta_t = xy_axis_angle(tgt)
    centre = tgt[:, :2].mean(axis=0)
    out = []
    for k in range(4):
        rot = rotation_z(theta_t - source_angle + k * math.pi / 2) @ np.asarray(tilt, float)
        trans = np.empty(3)
        trans[:2] = centre - (rot @ np.asarray(source_centroid, float))[:2]
        trans[2] = tgt[:, 2].max() - float(source_top) if fixed_z is None else float(fixed_z)
        out.append(_homogeneous(rot, trans))
    return out
