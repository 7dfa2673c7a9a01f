"""Symmetry-based completion of a single-view point cloud (optional).

A depth camera sees one side of an object. Most man-made objects are mirror-symmetric, so the
hidden side can be guessed by reflecting the visible points through the object's symmetry
plane. :func:`complete_symmetric` estimates that plane and adds the reflected points.

Which planes are tried (``prior``):

- ``"table"`` (default): the object rests on a table or floor, so its symmetry plane that matters
  is *vertical* (a plane through the table would mirror the top onto the underside, below the
  support surface, where nothing can be). Normals are horizontal: a sweep of ``n_angles``
  directions over 180 deg, plus the two horizontal principal axes of the cloud and the
  horizontal part of the viewing direction.
- ``"none"``: any orientation: the cloud's three principal axes, the viewing direction, and
  ``4 * n_angles`` directions spread over a hemisphere.

How a plane is scored. For a plane with unit normal ``n`` through point ``c`` the reflection is
``p' = p - 2 ((p - c) . n) n``. With a camera (an
:class:`~toolanalogy_reasoner.perception.Observation` carries it, its depth image and the
object's pixel mask), a candidate is scored by

    score = mean_i min(d_i, r) / r + free_space_weight * violation

- ``d_i`` is the distance from reflected point i to the nearest observed point, truncated at
  ``match_radius`` r (1 cm): the first term is the fraction of the reflection that does *not*
  land on observed surface. A reflected point on the hidden side costs the same wherever it
  lands, so only the parts of the object seen from both sides of the plane (a box's top, a
  stick's upper surface) pull the plane; a plain Chamfer term would instead pull the plane
  towards the visible points' centroid, which is biased towards the camera.
- ``violation`` is the fraction of reflected points the view contradicts: a point that projects
  out of the image (the close-up camera frames the whole object, so the object ends inside the
  frame), in front of the observed depth (by more than ``depth_tolerance``; the camera would have
  seen it), or behind a pixel that is not the object's (the hidden side of an object is hidden by
  the object itself; points "hidden" inside a shelf or under the robot are not accepted).

Without a camera, planes pass through the centroid and the score is the plain Chamfer distance
between the cloud and its reflection (the paper appendix's mean nearest-neighbour distance; as a
reflection is an isometry both directions are equal), which is meaningful for complete,
symmetric clouds. The best plane of a coarse grid (with a camera: ``n_offsets`` offsets along
each normal over the cloud's extent) is refined on a finer grid around it. ``max_planes=2`` then
looks for a second plane, perpendicular to the first (still vertical with the table prior), and
reflects the completed cloud again: a box seen from one corner gets all four walls.

Asymmetric objects. The free-space test also tells when there is no good plane: a plane whose
reflection the view contradicts for more than ``max_violation`` (default 25 %) of the points is
rejected, and the cloud is returned without additions for it (the hockey stick's angled blade,
mirrored, would appear where the camera saw bare table: about a third of its points).
``SymmetryCompletion.accepted`` records the decision per plane.

Limitations: without a camera only the Chamfer term is available and an asymmetric object gets a
plausible but wrong back side; a view that sees almost nothing of the hidden half cannot place
the plane well (the free-space test then only bounds it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from toolanalogy_reasoner.perception.observe import CameraPose, Observation, PerceptionError

__all__ = ["SymmetryCompletion", "complete_symmetric", "reflect"]


@dataclasses.dataclass(frozen=True)
class SymmetryCompletion:
    """The result of :func:`complete_symmetric`.

    Attributes:
        points: (n + m, 3) [m], the input cloud followed by the added reflected points.
        observed: (n, 3) [m], the input cloud.
        reflected: (m, 3) [m], the points added by reflection.
        planes: One ``(normal (3,), point (3,))`` pair per best plane found, world frame.
        chamfer: Chamfer term of each plane's score [m].
        violation: Free-space violation fraction of each plane (0 without a camera).
        accepted: Whether each plane was used (its violation at most ``max_violation``); the
            search stops at the first rejected plane.
        prior: The plane prior used (``"table"`` or ``"none"``).
    """

    points: np.ndarray
    observed: np.ndarray
    reflected: np.ndarray
    planes: tuple[tuple[np.ndarray, np.ndarray], ...]
    chamfer: tuple[float, ...]
    violation: tuple[float, ...]
    accepted: tuple[bool, ...]
    prior: str

    @property
    def normal(self) -> np.ndarray:
        """Unit normal (3,) of the first (main) plane."""
        return self.planes[0][0]

    @property
    def symmetric(self) -> bool:
        """True if at least one mirror plane was accepted (points were added)."""
        return any(self.accepted)


def reflect(points: np.ndarray, normal: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Mirror points (n, 3) [m] through the plane with unit ``normal`` (3,) through ``point``."""
    normal = np.asarray(normal, dtype=float)
    normal = normal / np.linalg.norm(normal)
    offsets = (np.asarray(points, dtype=float) - point) @ normal
    return points - 2.0 * offsets[:, None] * normal


class _Scorer:
    def __init__(self, cloud: np.ndarray, camera: CameraPose | None, depth: np.ndarray | None,
                 mask: np.ndarray | None, tolerance: float, weight: float,
                 match_radius: float) -> None:
        self.cloud = cloud
        self.tree = cKDTree(cloud)
        self.camera, self.depth, self.mask = camera, depth, mask
        self.tolerance, self.weight = tolerance, weight
        self.radius = match_radius

    def violation(self, reflected: np.ndarray) -> float:
        if self.camera is None or self.depth is None:
            return 0.0
        uv, z = self.camera.project(reflected)
        h, w = self.depth.shape
        u, v = np.rint(uv[:, 0]), np.rint(uv[:, 1])
        inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        rows, cols = v[inside].astype(int), u[inside].astype(int)
        seen, z_in = self.depth[rows, cols], z[inside]
        bad = z_in < seen - self.tolerance  # the camera would have seen it
        if self.mask is not None:  # hidden points must be hidden by the object itself
            on_surface = np.abs(z_in - seen) <= self.tolerance
            bad |= ~self.mask[rows, cols] & ~on_surface
        return float(np.count_nonzero(~inside) + np.count_nonzero(bad)) / len(reflected)

    def score(self, normal: np.ndarray, point: np.ndarray) -> tuple[float, float, float]:
        reflected = reflect(self.cloud, normal, point)
        dist = self.tree.query(reflected)[0]
        chamfer = float(dist.mean())
        if self.camera is None:
            return chamfer, chamfer, 0.0
        violation = self.violation(reflected)
        unmatched = float(np.minimum(dist, self.radius).mean()) / self.radius
        return unmatched + self.weight * violation, chamfer, violation


def _horizontal(v: np.ndarray) -> np.ndarray | None:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return None if n < 1e-6 else h / n


def _candidate_normals(cloud: np.ndarray, camera: CameraPose | None, prior: str,
                       n_angles: int, within: np.ndarray | None) -> list[np.ndarray]:
    centred = cloud - cloud.mean(axis=0)
    normals: list[np.ndarray] = []
    if prior == "table":
        if within is not None:  # a second plane: horizontal and perpendicular to the first
            side = np.cross([0.0, 0.0, 1.0], within)
            return [side / np.linalg.norm(side)]
        _, vecs = np.linalg.eigh(centred[:, :2].T @ centred[:, :2])
        normals += [np.array([vecs[0, i], vecs[1, i], 0.0]) for i in range(2)]
        if camera is not None and (h := _horizontal(camera.forward)) is not None:
            normals.append(h)
        angles = np.arange(n_angles) * np.pi / n_angles
        normals += [np.array([np.cos(a), np.sin(a), 0.0]) for a in angles]
    else:
        _, vecs = np.linalg.eigh(centred.T @ centred)
        normals += [vecs[:, i] for i in range(3)]
        if camera is not None:
            normals.append(camera.forward.copy())
        k = 4 * n_angles  # Fibonacci points on the upper hemisphere (a plane's normal sign is free)
        i = np.arange(k) + 0.5
        z = i / k
        phi = np.pi * (1 + 5**0.5) * i
        r = np.sqrt(1 - z**2)
        normals += list(np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1))
        if within is not None:
            normals = [n - (n @ within) * within for n in normals]
            normals = [n / np.linalg.norm(n) for n in normals if np.linalg.norm(n) > 1e-3]
    return normals


def _best_plane(
    scorer: _Scorer, cloud: np.ndarray, normals: list[np.ndarray], n_offsets: int,
    search_offsets: bool,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    centroid = cloud.mean(axis=0)
    best = (np.inf, 0.0, 0.0, normals[0], centroid)

    def consider(normal: np.ndarray, offsets: np.ndarray) -> None:
        nonlocal best
        for s in offsets:
            point = centroid + s * normal
            total, chamfer, violation = scorer.score(normal, point)
            if total < best[0]:
                best = (total, chamfer, violation, normal, point)

    def offsets_for(normal: np.ndarray) -> np.ndarray:
        if not search_offsets:
            return np.zeros(1)
        along = (cloud - centroid) @ normal
        return np.linspace(along.min(), along.max(), n_offsets)

    for normal in normals:
        consider(normal, offsets_for(normal))
    # Refine: turn the best normal by up to 4 deg about the vertical, with finer offsets.
    _, _, _, normal, point = best
    s0 = float((point - centroid) @ normal)
    span = (np.ptp((cloud - centroid) @ normal) / max(n_offsets - 1, 1)) if search_offsets else 0.0
    for angle in np.radians(np.linspace(-4.0, 4.0, 9)):
        c, s = np.cos(angle), np.sin(angle)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        turned = rot @ normal
        if search_offsets:
            consider(turned, s0 + np.linspace(-span, span, 9))
        else:
            consider(turned, np.zeros(1))
    if search_offsets:  # then the offset alone, on a grid four times finer
        _, _, _, normal, point = best
        s0 = float((point - centroid) @ normal)
        consider(normal, s0 + np.linspace(-span / 4, span / 4, 9))
    _, chamfer, violation, normal, point = best
    return normal, point, chamfer, violation


def complete_symmetric(
    cloud: Observation | np.ndarray,
    *,
    prior: str = "table",
    camera: CameraPose | None = None,
    depth: np.ndarray | None = None,
    support_height: float | None = None,
    max_planes: int = 1,
    n_angles: int = 36,
    n_offsets: int = 21,
    score_points: int = 512,
    free_space_weight: float = 2.0,
    match_radius: float = 0.01,
    depth_tolerance: float = 0.01,
    max_violation: float = 0.25,
    seed: int = 0,
) -> SymmetryCompletion:
    """Complete a partial cloud by reflection through its estimated symmetry plane(s).

    Args:
        cloud: An :class:`Observation` (its camera, depth image and support height are used),
            or points (n, 3) [m].
        prior: ``"table"`` (vertical planes only; default) or ``"none"`` (any plane).
        camera: The camera that saw a bare point array (ignored for an Observation).
        depth: That camera's depth image (h, w) [m] (ignored for an Observation).
        support_height: Height [m] of the support surface; reflected points below it are
            dropped (default: the Observation's, or none).
        max_planes: 1, or 2 to add a second, perpendicular plane.
        n_angles: Normals in the coarse sweep (over 180 deg with the table prior).
        n_offsets: Plane offsets tried along each normal (with a camera).
        score_points: Points used for scoring (a seeded subsample; all points are reflected).
        free_space_weight: Weight of the free-space violation fraction (see module).
        match_radius: Truncation radius of the matching term [m] (see module).
        depth_tolerance: A reflected point counts as seen if it lies this much in front of the
            observed depth [m].
        max_violation: Largest free-space violation fraction of an accepted plane.
        seed: Seed of the scoring subsample.

    Returns:
        A :class:`SymmetryCompletion`.

    Raises:
        PerceptionError: On an empty cloud or bad arguments.
    """
    mask = None
    if isinstance(cloud, Observation):
        camera, depth, mask = cloud.camera, np.asarray(cloud.depth), np.asarray(cloud.mask)
        if support_height is None:
            support_height = cloud.support_height
        points = np.asarray(cloud.points, dtype=float)
    else:
        points = np.asarray(cloud, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PerceptionError(f"the cloud must have shape (n, 3) [m], got {points.shape}")
    if len(points) < 3 or not np.isfinite(points).all():
        raise PerceptionError(
            f"the cloud needs at least 3 finite points to find a symmetry plane, got "
            f"{len(points)}{'' if np.isfinite(points).all() else ' with NaN/inf values'}"
        )
    if prior not in ("table", "none"):
        raise PerceptionError(f"prior must be 'table' or 'none', got {prior!r}")
    if max_planes not in (1, 2):
        raise PerceptionError(f"max_planes must be 1 or 2, got {max_planes}")
    if (camera is None) != (depth is None):
        raise PerceptionError("give both camera and depth, or neither")
    rng = np.random.default_rng(seed)
    current = points
    added: list[np.ndarray] = []
    planes: list[tuple[np.ndarray, np.ndarray]] = []
    chamfers: list[float] = []
    violations: list[float] = []
    accepted: list[bool] = []
    for _ in range(max_planes):
        sample = current if len(current) <= score_points else current[
            np.sort(rng.choice(len(current), score_points, replace=False))]
        scorer = _Scorer(sample, camera, depth, mask, depth_tolerance, free_space_weight,
                         match_radius)
        within = planes[0][0] if planes else None
        normals = _candidate_normals(sample, camera, prior, n_angles, within)
        normal, point, chamfer, violation = _best_plane(
            scorer, sample, normals, n_offsets, search_offsets=camera is not None)
        planes.append((normal, point))
        chamfers.append(chamfer)
        violations.append(violation)
        accepted.append(violation <= max_violation)
        if not accepted[-1]:
            break
        mirrored = reflect(current, normal, point)
        if support_height is not None:
            mirrored = mirrored[mirrored[:, 2] >= support_height - depth_tolerance]
        added.append(mirrored)
        current = np.vstack([current, mirrored])
    reflected = np.vstack(added) if added else np.zeros((0, 3))
    return SymmetryCompletion(
        points=np.vstack([points, reflected]),
        observed=points,
        reflected=reflected,
        planes=tuple(planes),
        chamfer=tuple(chamfers),
        violation=tuple(violations),
        accepted=tuple(accepted),
        prior=prior,
    )
