"""Point clouds: validation, seeded surface sampling, Chamfer distances and visibility.

The Chamfer distance here is the one in the paper's appendix: the mean nearest-neighbour
distance from each cloud to the other, each direction weighted 1/2::

    chamfer(P, Q) = 1/(2n) sum_i ||p_i - NN_Q(p_i)|| + 1/(2m) sum_j ||q_j - NN_P(q_j)||

(plain Euclidean distances [m], not squared). Nearest neighbours come from
:class:`scipy.spatial.cKDTree`. :class:`CloudBatch` holds many candidate clouds with their trees
built once, and scores one target against all of them with one batched tree query for the
candidate-to-target direction.

A single depth view sees only part of an object. :func:`facing_mask` and :func:`visible_mask`
give a render-free estimate of which model points a camera would see (normals that face the
camera, optionally followed by a point-splat z-buffer for occlusion between parts);
:func:`foreshortened_mask` thins the facing points the way a camera's pixels sample a surface,
and :func:`synthetic_view` uses them to make a partial cloud of a mesh for tests and benchmarks.
With the observed depth image at hand, :class:`DepthVisibility` tests visibility against it,
which also covers occlusion by other objects.

All randomness comes from an explicit :class:`numpy.random.Generator`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "CloudBatch",
    "DepthVisibility",
    "EmptyCloudError",
    "GeometryError",
    "NonFiniteCloudError",
    "as_cloud",
    "batch_chamfer",
    "chamfer_distance",
    "directed_distances",
    "facing_mask",
    "facing_weights",
    "foreshortened_mask",
    "sample_surface",
    "surface_samples",
    "subsample",
    "synthetic_view",
    "visible_mask",
    "weighted_chamfer",
]


class GeometryError(ReasonerError, ValueError):
    """Bad geometric input: a malformed array, a bad generator or an impossible request."""


class EmptyCloudError(GeometryError):
    """A point cloud has no points."""


class NonFiniteCloudError(GeometryError):
    """A point cloud contains NaN or infinite coordinates."""


# ----------------------------------------------------------------------------- validation
def as_cloud(points: object, name: str = "point cloud") -> np.ndarray:
    """Validate a point cloud and return it as a C-contiguous float64 array (n, 3) [m].

    Args:
        points: Array-like of shape (n, 3).
        name: What the cloud is, for error messages.

    Raises:
        GeometryError: The array is not (n, 3).
        EmptyCloudError: n == 0.
        NonFiniteCloudError: Some coordinate is NaN or infinite.
    """
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise GeometryError(f"{name} must be a numeric array of shape (n, 3) [m], got "
                            f"{type(points).__name__}") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise GeometryError(f"{name} must have shape (n, 3) [m], got {arr.shape}; reshape it "
                            "with points.reshape(-1, 3)")
    if arr.shape[0] == 0:
        raise EmptyCloudError(f"{name} is empty (0 points): the object is probably outside the "
                              "camera's view or masked out; check the camera pose and the "
                              "segmentation mask, or move the object into view")
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        bad = int((~finite).sum())
        raise NonFiniteCloudError(
            f"{name} has {bad} of {len(arr)} points with NaN or infinite coordinates (depth "
            "pixels without a return back-project to inf); drop them first with "
            "points[np.isfinite(points).all(axis=1)]")
    return np.ascontiguousarray(arr)


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise GeometryError(f"rng must be a numpy Generator, got {type(rng).__name__}; pass "
                            "np.random.default_rng(seed) so the result is reproducible")
    return rng


# ----------------------------------------------------------------------------- sampling
def sample_surface(mesh: trimesh.Trimesh, n: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Sample n points uniformly by area on a mesh's surface.

    Faces are drawn with probability proportional to their area, then a point uniformly inside
    each drawn triangle (square-root barycentric trick).

    Args:
        mesh: The mesh [m].
        n: Number of points (>= 1).
        rng: The only source of randomness.

    Returns:
        ``(points, normals)``: (n, 3) points [m] and (n, 3) unit face normals.

    Raises:
        GeometryError: n < 1, a mesh without area, or ``rng`` not a Generator.
    """
    points, normals, _ = surface_samples(mesh, n, rng)
    return points, normals


def surface_samples(mesh: trimesh.Trimesh, n: int,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`sample_surface`'s points (n, 3) [m] and normals (n, 3), and the mesh's surface
    area [m^2].

    The face areas and normals are trimesh's own formulas applied to the arrays directly: the
    same numbers as ``mesh.area_faces`` and ``mesh.face_normals``, without the mesh's cache,
    whose bookkeeping (hashing the arrays on each access) costs more than the arithmetic on a
    freshly edited surface of about a thousand faces.
    """
    rng = _check_rng(rng)
    if int(n) < 1:
        raise GeometryError(f"cannot sample {n} points; ask for at least 1")
    triangles = np.asarray(mesh.vertices, dtype=np.float64).view(np.ndarray)[
        np.asarray(mesh.faces).view(np.ndarray)]
    crosses = trimesh.triangles.cross(triangles)
    areas = trimesh.triangles.area(crosses=crosses)
    total = float(areas.sum())
    if not np.isfinite(total) or total <= 0.0:
        raise GeometryError("the mesh has no surface area to sample (no faces or degenerate "
                            "faces); check that the tool's mesh is valid")
    faces = rng.choice(len(areas), size=int(n), p=areas / total)
    r1 = np.sqrt(rng.random(int(n)))
    r2 = rng.random(int(n))
    tri = triangles[faces]
    points = ((1.0 - r1)[:, None] * tri[:, 0] + (r1 * (1.0 - r2))[:, None] * tri[:, 1]
              + (r1 * r2)[:, None] * tri[:, 2])
    unit, valid = trimesh.triangles.normals(crosses=crosses)  # (valid faces, 3)
    face_normals = unit
    if not valid.all():  # a degenerate face's normal is zero, as trimesh gives it
        face_normals = np.zeros((len(crosses), 3))
        face_normals[valid] = unit
    return np.ascontiguousarray(points), np.ascontiguousarray(face_normals[faces]), total


def subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """At most n points of a cloud, drawn without replacement (all of them if it has fewer).

    The kept points stay in their original order.
    """
    rng = _check_rng(rng)
    points = as_cloud(points)
    if len(points) <= n:
        return points
    idx = np.sort(rng.choice(len(points), size=int(n), replace=False))
    return points[idx]


# ----------------------------------------------------------------------------- distances
def directed_distances(points: np.ndarray, tree: cKDTree) -> np.ndarray:
    """Distance [m] (n,) from each point to its nearest neighbour in ``tree``."""
    dist, _ = tree.query(points, k=1)
    return dist


def weighted_chamfer(a: np.ndarray, b: np.ndarray, *, a_to_b: float = 1.0, b_to_a: float = 1.0,
                     a_tree: cKDTree | None = None, b_tree: cKDTree | None = None) -> float:
    """Weighted Chamfer distance [m]: (wa * mean d(a->b) + wb * mean d(b->a)) / (wa + wb).

    With both weights equal it is :func:`chamfer_distance`. ``a_tree``/``b_tree`` are optional
    prebuilt trees of ``a`` and ``b``.
    """
    if a_to_b < 0 or b_to_a < 0 or a_to_b + b_to_a <= 0:
        raise GeometryError(f"Chamfer weights must be >= 0 and not both 0, got {a_to_b}, "
                            f"{b_to_a}")
    a = as_cloud(a, "first cloud")
    b = as_cloud(b, "second cloud")
    total = 0.0
    if a_to_b > 0:
        total += a_to_b * float(directed_distances(a, b_tree or cKDTree(b)).mean())
    if b_to_a > 0:
        total += b_to_a * float(directed_distances(b, a_tree or cKDTree(a)).mean())
    return total / (a_to_b + b_to_a)


def chamfer_distance(a: np.ndarray, b: np.ndarray, *, a_tree: cKDTree | None = None,
                     b_tree: cKDTree | None = None) -> float:
    """Symmetric Chamfer distance [m] between clouds (n, 3) and (m, 3) (the paper's definition).

    Zero for identical clouds, symmetric in its arguments; for a cloud and a copy shifted by a
    distance smaller than the cloud's nearest-neighbour spacing it equals the shift.
    """
    return weighted_chamfer(a, b, a_tree=a_tree, b_tree=b_tree)


class CloudBatch:
    """Candidate clouds with their KD-trees built once, for scoring many targets against them.

    Args:
        clouds: Candidate clouds, each (m_i, 3) [m].
        normals: Optional unit normals for each cloud, each (m_i, 3); needed for visibility.

    Attributes:
        clouds: The validated clouds.
        normals: The normals, or None.
        trees: One :class:`cKDTree` per cloud.
    """

    def __init__(self, clouds: Sequence[np.ndarray],
                 normals: Sequence[np.ndarray] | None = None) -> None:
        if len(clouds) == 0:
            raise GeometryError("a CloudBatch needs at least one candidate cloud")
        self.clouds = [as_cloud(c, f"candidate cloud {i}") for i, c in enumerate(clouds)]
        if normals is not None:
            if len(normals) != len(self.clouds):
                raise GeometryError(f"{len(normals)} normal arrays for {len(self.clouds)} clouds; "
                                    "pass one per cloud")
            self.normals: list[np.ndarray] | None = []
            for i, (c, nrm) in enumerate(zip(self.clouds, normals, strict=True)):
                nrm = np.asarray(nrm, dtype=np.float64)
                if nrm.shape != c.shape:
                    raise GeometryError(f"normals of candidate {i} have shape {nrm.shape}, "
                                        f"expected {c.shape}")
                self.normals.append(nrm)
        else:
            self.normals = None
        self.trees = [cKDTree(c) for c in self.clouds]
        self._stacked = np.concatenate(self.clouds, axis=0)
        self._stacked_normals = (np.concatenate(self.normals, axis=0)
                                 if self.normals is not None else None)
        self._owner = np.repeat(np.arange(len(self.clouds)), [len(c) for c in self.clouds])

    def __len__(self) -> int:
        return len(self.clouds)

    def score(self, target: np.ndarray, *, target_to_candidate: float = 1.0,
              candidate_to_target: float = 1.0, target_tree: cKDTree | None = None,
              camera: np.ndarray | None = None, indices: Sequence[int] | None = None,
              ) -> np.ndarray:
        """Weighted Chamfer distance [m] of ``target`` to each candidate, shape (k,).

        ``score[i] = (wt * mean_t d(t -> cand_i) + wc * mean_c d(c -> target)) / (wt + wc)``,
        where the second mean runs over the candidate's points that face ``camera`` when a
        camera position (3,) is given (in the candidates' frame), else over all of them. A
        candidate with no facing point scores inf.

        Args:
            target: (n, 3) [m], in the candidates' frame.
            target_to_candidate, candidate_to_target: The two directions' weights (>= 0).
            target_tree: Optional prebuilt tree of ``target``.
            camera: Optional camera position (3,) [m] in the candidates' frame.
            indices: Score only these candidates (default all).
        """
        wt, wc = float(target_to_candidate), float(candidate_to_target)
        if wt < 0 or wc < 0 or wt + wc <= 0:
            raise GeometryError(f"Chamfer weights must be >= 0 and not both 0, got {wt}, {wc}")
        target = as_cloud(target, "target cloud")
        idx = np.arange(len(self.clouds)) if indices is None else np.asarray(indices, dtype=int)
        out = np.zeros(len(idx))
        if wt > 0:
            for j, i in enumerate(idx):
                out[j] += wt * float(self.trees[i].query(target, k=1)[0].mean())
        if wc > 0:
            tree = target_tree or cKDTree(target)
            select = np.isin(self._owner, idx) if indices is not None else np.ones(
                len(self._owner), dtype=bool)
            if camera is not None:
                if self._stacked_normals is None:
                    raise GeometryError("visibility needs normals; build the CloudBatch with "
                                        "normals=...")
                select &= facing_mask(self._stacked, self._stacked_normals, camera)
            pts = self._stacked[select]
            owner = self._owner[select]
            sums = np.zeros(len(self.clouds))
            counts = np.zeros(len(self.clouds))
            if len(pts):
                dist = tree.query(pts, k=1)[0]
                np.add.at(sums, owner, dist)
                np.add.at(counts, owner, 1.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean_c = np.where(counts[idx] > 0, sums[idx] / np.maximum(counts[idx], 1), np.inf)
            out += wc * mean_c
        return out / (wt + wc)


def batch_chamfer(target: np.ndarray, candidates: Sequence[np.ndarray], *,
                  target_to_candidate: float = 1.0, candidate_to_target: float = 1.0,
                  ) -> np.ndarray:
    """Chamfer distance [m] of one target (n, 3) to many candidate clouds, shape (k,).

    Builds a :class:`CloudBatch`; keep one yourself to reuse the candidates' trees.
    """
    return CloudBatch(candidates).score(target, target_to_candidate=target_to_candidate,
                                        candidate_to_target=candidate_to_target)


# ----------------------------------------------------------------------------- visibility
def facing_mask(points: np.ndarray, normals: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Boolean mask (n,) of points whose outward normal faces the camera (back-face culling).

    For a convex part this is exactly its visible side; occlusion by other parts is ignored
    (see :func:`visible_mask`).
    """
    cam = np.asarray(camera, dtype=np.float64).reshape(3)
    return np.einsum("ij,ij->i", normals, cam[None, :] - points) > 0.0


_GOLDEN = 0.6180339887498949  # 1/phi: the most evenly spread additive sequence mod 1


def foreshortened_mask(points: np.ndarray, normals: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Facing points (n,) bool, thinned so that they sample the surface as a camera does.

    A camera's pixels cover a surface patch in proportion to ``cos(theta)``, the cosine between
    the patch's normal and the line of sight: a face seen at a grazing angle gets few pixels, so
    few observed points. Surface samples spread evenly over the area would over-count such a
    face against a single view (measured on the pull held-out sticks: the blade's side faces,
    4 cm tall and seen edge-on, pulled the fitted blade up to 1.3 sweep steps short). Here
    sample ``i`` is kept when ``u_i < cos(theta_i)``, with ``u_i = frac(i / phi)`` a fixed,
    evenly spread sequence over the sample index: deterministic, no Generator needed, and a
    random surface sample's index carries no position, so the kept points are an unbiased
    ``cos``-weighted subset. The ``1/d^2`` pixel-density factor of distance is left out: with
    it the held-out errors were larger (max 1.07 and 1.0 steps for ``1/d^2`` and ``1/d``
    against 0.68 without), as the close-up camera keeps distances within a small range.

    Args:
        points: (n, 3) [m], in the camera's frame of reference (any frame ``camera`` is in).
        normals: (n, 3) unit outward normals.
        camera: Camera position (3,) [m].
    """
    cam = np.asarray(camera, dtype=np.float64).reshape(3)
    ray = cam[None, :] - points
    dist = np.linalg.norm(ray, axis=1)
    cos = np.einsum("ij,ij->i", normals, ray) / np.maximum(dist, 1e-12)
    return (cos > 0.0) & (_golden_thresholds(len(points)) < cos)


@functools.lru_cache(maxsize=16)
def _golden_thresholds(n: int) -> np.ndarray:
    """``frac(i / phi)`` for i < n (read-only; the searches ask for the same few lengths)."""
    out = (np.arange(n) * _GOLDEN) % 1.0
    out.flags.writeable = False
    return out


def facing_weights(points: np.ndarray, normals: np.ndarray, camera: np.ndarray, *,
                   foreshorten: bool = True) -> np.ndarray:
    """Weights (n,) of points as a camera samples them: ``cos`` of the angle between each
    outward normal and the line of sight where it faces the camera, 0 where it faces away.

    The expected value of :func:`foreshortened_mask` (which keeps a point with probability
    ``cos``): a mean weighted by it changes smoothly as the camera or the points move, where
    the thinned mean jumps as points cross their thresholds. With ``foreshorten=False`` the
    weights are :func:`facing_mask` as 0 / 1.

    Args:
        points: (n, 3) [m], in the camera's frame of reference.
        normals: (n, 3) unit outward normals.
        camera: Camera position (3,) [m].
    """
    cam = np.asarray(camera, dtype=np.float64).reshape(3)
    ray = cam[None, :] - points
    cos = np.einsum("ij,ij->i", normals, ray)
    if not foreshorten:
        return (cos > 0.0).astype(np.float64)
    dist = np.sqrt(np.einsum("ij,ij->i", ray, ray))
    return np.maximum(cos, 0.0) / np.maximum(dist, 1e-12)


def visible_mask(points: np.ndarray, normals: np.ndarray, camera: np.ndarray, *,
                 pixel: float | None = None) -> np.ndarray:
    """Points a pinhole camera at ``camera`` would see: facing it and, optionally, unoccluded.

    With ``pixel`` set, the facing points are splatted into an image whose pixels are
    ``pixel`` metres wide at the cloud's mean distance, and only the points within one pixel
    of each pixel's nearest depth are kept (a point-based z-buffer). ``pixel`` must be larger
    than the sample spacing, or points seen through the gaps between samples leak through.

    Args:
        points: (n, 3) [m].
        normals: (n, 3) unit outward normals.
        camera: Camera position (3,) [m], in the points' frame.
        pixel: Pixel footprint [m] at the cloud's mean distance, or None for back-face culling
            only.

    Returns:
        (n,) bool.
    """
    cam = np.asarray(camera, dtype=np.float64).reshape(3)
    mask = facing_mask(points, normals, cam)
    if pixel is None or not mask.any():
        return mask
    if pixel <= 0:
        raise GeometryError(f"pixel must be a positive size in metres, got {pixel}")
    rays = points[mask] - cam
    depth = np.linalg.norm(rays, axis=1)
    forward = rays.mean(axis=0)
    forward /= np.linalg.norm(forward)
    helper = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, helper)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    along = rays @ forward
    angular = pixel / float(depth.mean())
    u = np.floor((rays @ right) / along / angular).astype(np.int64)
    v = np.floor((rays @ up) / along / angular).astype(np.int64)
    key = (u - u.min()) * (int(v.max() - v.min()) + 1) + (v - v.min())
    nearest = np.full(int(key.max()) + 1, np.inf)
    np.minimum.at(nearest, key, depth)
    keep = depth <= nearest[key] + pixel
    out = np.zeros(len(points), dtype=bool)
    out[np.flatnonzero(mask)[keep]] = True
    return out


class DepthVisibility:
    """Occlusion test against an observed depth image: could the camera see these points?

    A point is visible when it lies in front of the camera, inside the image, and not behind
    what the depth image shows at its pixel (by more than ``tolerance``). The depth image is
    the scene the camera actually rendered, so this accounts for the object hiding itself and
    for other objects in front of it (a shelf, the robot), which back-face culling cannot.
    Pixels with no return (depth beyond the scene) show nothing in front.

    Camera convention (MuJoCo's, as in :func:`toolanalogy_envs.camera.depth_to_points`): the
    camera looks along its local -z with y up; ``rotation`` maps camera axes to the world.

    Args:
        depth: (h, w) depth along the optical axis [m].
        intrinsics: (3, 3) pinhole matrix K [pixels].
        position: Camera position (3,) [m] in the cloud's frame.
        rotation: Camera orientation (3, 3) (columns: camera x, y, z in that frame).
        tolerance: Depth slack [m] for noise and the object's own surface.
    """

    def __init__(self, depth: np.ndarray, intrinsics: np.ndarray, position: np.ndarray,
                 rotation: np.ndarray, *, tolerance: float = 0.01) -> None:
        self.depth = np.asarray(depth, dtype=np.float64)
        if self.depth.ndim != 2:
            raise GeometryError(f"depth must be an (h, w) image, got shape {self.depth.shape}")
        self.intrinsics = np.asarray(intrinsics, dtype=np.float64).reshape(3, 3)
        self.position = np.asarray(position, dtype=np.float64).reshape(3)
        self.rotation = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        self.tolerance = float(tolerance)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(m,) bool: which points (m, 3) the camera could see."""
        local = (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation
        z = -local[:, 2]
        k = self.intrinsics
        h, w = self.depth.shape
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.round(local[:, 0] * k[0, 0] / z + k[0, 2])
            v = np.round(-local[:, 1] * k[1, 1] / z + k[1, 2])
        inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        out = np.zeros(len(local), dtype=bool)
        idx = np.flatnonzero(inside)
        seen = self.depth[v[idx].astype(np.int64), u[idx].astype(np.int64)]
        out[idx] = z[idx] <= seen + self.tolerance
        return out


def synthetic_view(mesh: trimesh.Trimesh, camera: np.ndarray, n: int,
                   rng: np.random.Generator, *, pixel: float = 0.004, density: int = 30000,
                   noise: float = 0.0) -> np.ndarray:
    """A render-free single-view partial cloud of a mesh, for tests and benchmarks.

    Samples ``density`` surface points, keeps those :func:`visible_mask` says the camera sees,
    draws n of them and adds isotropic Gaussian noise. The real observation comes from a
    MuJoCo depth render (the perception module); this is a cheap stand-in with the same kind
    of missing surface.

    Args:
        mesh: The object [m], already in the frame of ``camera``.
        camera: Camera position (3,) [m].
        n: Points to return (fewer if fewer are visible).
        rng: The only source of randomness.
        pixel: Z-buffer pixel size [m] (see :func:`visible_mask`).
        density: Surface samples drawn before the visibility test.
        noise: Standard deviation of the added noise [m].

    Returns:
        (k, 3) points [m], k <= n.

    Raises:
        EmptyCloudError: The camera sees none of the mesh.
    """
    points, normals = sample_surface(mesh, density, rng)
    seen = visible_mask(points, normals, camera, pixel=pixel)
    cloud = points[seen]
    if len(cloud) == 0:
        raise EmptyCloudError("the camera sees no part of the mesh; move the camera or the "
                              "object")
    cloud = subsample(cloud, n, rng)
    if noise > 0:
        cloud = cloud + rng.normal(0.0, noise, size=cloud.shape)
    return cloud
