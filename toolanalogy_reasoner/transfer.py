"""Keypoint transfer: put the skill's keypoints on a novel object.

The classifier morphs the source tool onto the object (:mod:`toolanalogy_reasoner.classify`),
so the fitted, edited source tool carries the skill's keypoints (``grasp``, ``contact``, ...)
where its causal features put them: a longer shaft moves the contact point with the blade.
Mapping those keypoints through the fit's rigid transform puts them next to the object; each
is then moved to the closest point of the object's observed cloud or mesh, as the paper does.

Example:
    >>> result = classifier.classify(cloud, camera=cam, mass=0.4)       # doctest: +SKIP
    >>> moved = transfer_keypoints(result.fitted_tool, result.transform, cloud)  # doctest: +SKIP
    >>> moved.keypoints["grasp"], moved.distances["grasp"]              # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.geometry.align import apply_transform
from toolanalogy_reasoner.geometry.chamfer import as_cloud

__all__ = ["KeypointTransfer", "TransferError", "place_keypoints", "transfer_keypoints"]

# [m] gap between a mapped keypoint and the observed points that still counts as the fit
# agreeing with the observation: a single view sees one side of each part, so a keypoint on the
# hidden side of a part up to 1.5 cm thick (a blade) is that far from every observed point.
KEEP_SLACK = 0.015


class TransferError(ReasonerError, ValueError):
    """Keypoints cannot be transferred: unknown names, a bad transform or a bad target."""


@dataclasses.dataclass(frozen=True)
class KeypointTransfer:
    """Keypoints moved onto a novel object, in the target's frame.

    Attributes:
        keypoints: ``{name: (3,) point [m]}`` on the object (a cloud point or a mesh surface
            point).
        distances: ``{name: distance [m]}`` from the mapped source keypoint to that point: how
            far the fitted tool's keypoint was from the object's observed surface.
        mapped: ``{name: (3,) point [m]}``: the fitted tool's keypoints after the rigid
            transform, before snapping to the object.
        indices: ``{name: index}`` of the chosen cloud point (``-1`` for a mesh target).
    """

    keypoints: dict[str, np.ndarray]
    distances: dict[str, float]
    mapped: dict[str, np.ndarray]
    indices: dict[str, int]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready ``{name: {"point": [x, y, z], "distance": d}}``."""
        return {n: {"point": [float(v) for v in p], "distance": self.distances[n]}
                for n, p in self.keypoints.items()}


def _check_transform(transform: object) -> np.ndarray:
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4) or not np.isfinite(t).all():
        raise TransferError(f"transform must be a finite (4, 4) matrix (tool frame -> target "
                            f"frame), got shape {t.shape}; pass Classification.transform")
    rot = t[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) <= 0:
        raise TransferError("transform's rotation part is not a proper rotation; pass the "
                            "rigid transform the fit returned (Classification.transform)")
    return t


def transfer_keypoints(
    tool: Any,
    transform: np.ndarray,
    target: np.ndarray | trimesh.Trimesh,
    *,
    names: Sequence[str] | None = None,
) -> KeypointTransfer:
    """Map the fitted tool's keypoints onto the closest points of the object.

    Args:
        tool: The fitted, edited source tool (its ``keypoints`` are in the tool frame).
        transform: (4, 4) from the tool frame to the target's frame (the fit's transform).
        target: The object's observed cloud (n, 3) [m] or its mesh, in that frame.
        names: Keypoints to transfer (default all of the tool's).

    Returns:
        The :class:`KeypointTransfer`.

    Raises:
        TransferError: Unknown keypoint names or a bad transform.
        GeometryError: An empty or non-finite target cloud.
    """
    t = _check_transform(transform)
    available = dict(getattr(tool, "keypoints", {}) or {})
    if not available:
        raise TransferError("the tool has no keypoints to transfer; pass the fitted source "
                            "tool (Classification.fitted_tool)")
    chosen = list(available) if names is None else list(names)
    missing = [n for n in chosen if n not in available]
    if missing:
        raise TransferError(f"the tool has no keypoint(s) {missing}; it has: "
                            f"{', '.join(available)}")
    mapped_arr = apply_transform(t, np.stack([np.asarray(available[n], dtype=np.float64)
                                              for n in chosen]))
    if isinstance(target, trimesh.Trimesh):
        if len(target.faces) == 0:
            raise TransferError("the target mesh has no faces; pass the object's mesh or its "
                                "observed cloud")
        closest, dist, _ = trimesh.proximity.closest_point(target, mapped_arr)
        idx = np.full(len(chosen), -1)
    else:
        cloud = as_cloud(target, "target point cloud")
        dist, idx = cKDTree(cloud).query(mapped_arr, k=1)
        closest = cloud[idx]
    return KeypointTransfer(
        keypoints={n: np.asarray(closest[i], dtype=np.float64) for i, n in enumerate(chosen)},
        distances={n: float(dist[i]) for i, n in enumerate(chosen)},
        mapped={n: mapped_arr[i] for i, n in enumerate(chosen)},
        indices={n: int(idx[i]) for i, n in enumerate(chosen)},
    )


def place_keypoints(tool: Any, transform: np.ndarray, points: np.ndarray) -> dict[str, np.ndarray]:
    """Where the skill should use each keypoint on the observed object (target frame) [m].

    Each keypoint is mapped through the fit (:func:`transfer_keypoints`). Where the fit agrees
    with the observation there, the mapped point is kept: its distance to the nearest observed
    point is at most its own depth inside the fitted tool, plus the cloud's point spacing
    (median nearest-neighbour distance), plus :data:`KEEP_SLACK` (the far side of a thin part,
    which one view never sees). Otherwise the keypoint goes to the closest observed point, as
    in the paper. Snapping every keypoint would put a grasp point on a shaft's axis onto its
    visible side (the fingers then close off-centre) and a contact point onto whichever sample
    is nearest (a blade's corner, where the pull skill then plans a pull that misses the puck:
    measured on the hockey stick itself).

    Args:
        tool: The fitted, edited source tool.
        transform: (4, 4) from the tool frame to the cloud's frame (the fit's transform).
        points: The object's observed cloud (n, 3) [m].

    Returns:
        ``{keypoint name: (3,) position [m]}`` in the cloud's frame.

    Raises:
        TransferError, GeometryError: As :func:`transfer_keypoints`.
    """
    moved = transfer_keypoints(tool, transform, points)
    names = list(moved.keypoints)
    local = np.array([np.asarray(tool.keypoints[n], dtype=float) for n in names])
    depth = np.maximum(trimesh.proximity.signed_distance(tool.mesh, local), 0.0)
    cloud = as_cloud(points, "target point cloud")
    spacing = float(np.median(cKDTree(cloud).query(cloud, k=2)[0][:, 1])) if len(cloud) > 1 else 0.0
    out = {}
    for name, d in zip(names, depth, strict=True):
        keep = moved.distances[name] <= float(d) + spacing + KEEP_SLACK
        out[name] = np.asarray(moved.mapped[name] if keep else moved.keypoints[name], dtype=float)
    return out
