"""Finding the candidate in a depth image without the simulator's mask (realistic sensing).

:func:`segment_candidate` turns one :class:`~toolanalogy_reasoner.perception.camera.DepthFrame`
into the candidate's pixels and the height of the surface it rests on, in four steps:

1. **Change detection** against the workspace map (the frame's ``reference`` depth: the static
   furniture and the robot, as a scan taken before the candidate was put down and the robot's
   own model give it, cf. Finman et al. 2013, "Toward lifelong object segmentation from change
   detection in dense RGB-D maps"): a pixel is *new* where the sensor saw something nearer than
   the map by more than three axial standard deviations of the depth model at the map's depth
   and incidence (divided by the square root of the frames a frame averages), and, where the
   map has no surface, wherever it saw something.
2. **Support plane** by RANSAC (Fischler & Bolles 1981) on the pixels that are not new, within
   25 cm (horizontally) of the new ones and no higher than their lowest point: planes within
   10 deg of horizontal (the robot knows which way gravity points), inliers within three
   standard deviations of the depth model, refined by least squares on the inliers. Its height
   under the new points is the support height.
3. **Clusters**: new pixels more than three standard deviations above the plane, in 5 mm voxels
   linked when within 1.5 cm of each other (single linkage: DBSCAN with one point per core,
   Ester et al. 1996); clusters of fewer than 30 points are dropped as speckle.
4. **The candidate's cluster** is the one with the largest footprint: the number of 1 cm cells
   its points cover seen from above. The candidate is the one new object the robot was asked
   to look at. With the default map (``Sensing.map_movables``: the workspace as seen just
   before the candidate was put down) the task's movable objects are in the map and are not
   new; with the furniture-only map they are clutter beside the candidate (the pull task's
   7.6 cm puck, the scoop task's candies, the reach task's bottle), as is speckle along the
   map's edges. A candidate with a smaller footprint than the clutter in view would be missed
   (none of the source tools or their edits is); the rule was fixed before it was run on any
   object.
5. **Parts hidden at a junction**: a thin part that passes behind a taller one (a thin shaft
   behind a blade) is seen only from where it comes out, centimetres behind the tall part's
   near face, so it forms a cluster of its own. A cluster is joined to the candidate when some
   of its pixels lie within 3 px of the candidate's silhouette and more than three standard
   deviations behind it there (it disappears behind the candidate), and its points come within
   10 cm of the candidate's. Only behind: a part in front of another is linked in 3D already.
   Clutter the map does not hold could be joined this way too (a puck behind a blade tip),
   which is why the rule needs the movable objects in the map.

Every threshold comes from the depth model (:class:`~toolanalogy_reasoner.perception.sensors.
DepthNoise`) or is a round geometric figure stated above; none was fitted to objects.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.ndimage
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

from toolanalogy_reasoner.perception.camera import DepthFrame, PerceptionError
from toolanalogy_reasoner.perception.sensors import DepthNoise, incidence

__all__ = ["Segmentation", "SupportPlane", "fit_support_plane", "segment_candidate"]

_SIGMAS = 3.0  # standard deviations of the depth model that separate surfaces
_WINDOW = 0.25  # [m] horizontal margin around the new points searched for the support
_MAX_TILT = np.radians(10.0)  # largest tilt of a support plane from the horizontal
_RANSAC_ITERATIONS = 200
_MAX_RANSAC_POINTS = 5000  # background points RANSAC scores (an even random subsample)
_VOXEL = 0.005  # [m] voxel edge for clustering
_LINK = 0.015  # [m] voxels this close belong to one cluster, and
_LINK_PIXELS = 4.0  # pixel footprints (a far view's dropouts and shadows leave gaps of a few)
_MIN_CLUSTER = 30  # points; smaller clusters are speckle
_FOOTPRINT_CELL = 0.01  # [m] cell edge of the footprint that ranks clusters
_MIN_SUPPORT_POINTS = 20  # background points a support plane needs
_OCCLUSION_PIXELS = 3  # [px] from the candidate's silhouette a part hidden behind it is seen
_OCCLUSION_REACH = 0.10  # [m] farthest a hidden part's seen points lie from the candidate's


@dataclasses.dataclass(frozen=True)
class SupportPlane:
    """A plane ``normal . p = offset`` (normal (3,) unit, pointing up) and its inliers."""

    normal: np.ndarray
    offset: float
    n_inliers: int

    def height(self, xy: np.ndarray) -> np.ndarray:
        """The plane's height [m] under horizontal positions (n, 2) [m]."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        n = self.normal
        return (self.offset - xy @ n[:2]) / n[2]

    def above(self, points: np.ndarray) -> np.ndarray:
        """Signed distances (n,) [m] of points (n, 3) above the plane."""
        return np.asarray(points, dtype=float) @ self.normal - self.offset


@dataclasses.dataclass(frozen=True)
class Segmentation:
    """The candidate found in one frame.

    Attributes:
        mask: (h, w) bool, the candidate's pixels.
        support_height: Height [m] of the support plane under the candidate's centroid.
        plane: The support plane (None when too little background was seen to fit one; the
            support height is then the candidate's lowest point).
    """

    mask: np.ndarray
    support_height: float
    plane: SupportPlane | None


def fit_support_plane(points: np.ndarray, tolerance: np.ndarray, rng: np.random.Generator,
                      *, iterations: int = _RANSAC_ITERATIONS) -> SupportPlane | None:
    """RANSAC for the near-horizontal plane with the most inliers.

    Args:
        points: Background points (n, 3) [m].
        tolerance: Per-point inlier distance (n,) [m].
        rng: The generator of the samples.
        iterations: Hypotheses tried.

    Returns:
        The plane (least squares on the best hypothesis' inliers), or None with fewer than
        :data:`_MIN_SUPPORT_POINTS` points or no near-horizontal hypothesis.
    """
    pts = np.asarray(points, dtype=float)
    if len(pts) < _MIN_SUPPORT_POINTS:
        return None
    best, best_count = None, 0
    picks = rng.integers(0, len(pts), size=(iterations, 3))
    for i, j, k in picks:
        normal = np.cross(pts[j] - pts[i], pts[k] - pts[i])
        norm = np.linalg.norm(normal)
        if norm < 1e-12:
            continue
        normal = normal / norm * np.sign(normal[2] or 1.0)
        if np.arccos(min(1.0, normal[2])) > _MAX_TILT:
            continue
        inliers = np.abs(pts @ normal - normal @ pts[i]) <= tolerance
        count = int(inliers.sum())
        if count > best_count:
            best, best_count = inliers, count
    if best is None or best_count < 3:
        return None
    inl = pts[best]
    centre = inl.mean(axis=0)
    _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
    normal = vt[-1] * np.sign(vt[-1][2] or 1.0)
    if np.arccos(min(1.0, normal[2])) > _MAX_TILT:
        normal = np.array([0.0, 0.0, 1.0])
    return SupportPlane(normal, float(normal @ centre), best_count)


def segment_candidate(frame: DepthFrame, model: DepthNoise, rng: np.random.Generator,
                      *, join_hidden: bool = True) -> Segmentation:
    """The candidate's pixels in a realistic frame (module docstring).

    Args:
        frame: A frame with a ``reference`` (the workspace map's depth).
        model: The depth model whose standard deviations set the thresholds.
        rng: The generator of RANSAC's samples.
        join_hidden: Join the clusters the candidate hides in part (step 5).

    Raises:
        PerceptionError: The frame has no map depth, or nothing new is in view.
    """
    if frame.reference is None:
        raise PerceptionError("segmenting without the simulator's mask needs the frame's map "
                              "depth (frame.reference); capture it with realistic sensing")
    cam, depth, ref = frame.camera, np.asarray(frame.depth), np.asarray(frame.reference)
    seen = depth > 0
    ref_theta = incidence(ref, cam.focal, ref > 0)
    averaged = np.sqrt(max(1, frame.frames))  # the noise of a mean of frames
    ref_sigma = model.axial_sigma(ref, ref_theta) / averaged
    new = seen & ((ref <= 0) | (depth < ref - _SIGMAS * ref_sigma))
    if not new.any():
        raise PerceptionError("nothing in view differs from the workspace map: the candidate is "
                              "not in the picture; use another camera or pose")
    rows, cols = np.nonzero(new)
    pts = cam.back_project(depth, new)
    z = depth[new]
    link = np.maximum(_LINK, _LINK_PIXELS * z / cam.focal)
    margin = _SIGMAS * model.axial_sigma(z) / averaged  # (n,) [m] what separates two surfaces
    chosen, _ = _largest_footprint(pts, link)
    if chosen is None:
        raise PerceptionError("nothing object-sized in view differs from the workspace map; "
                              "use another camera or pose")
    plane = _support(cam, depth, seen & ~new, ref_sigma, pts[chosen], rng)
    if plane is not None:  # drop the support's own noise that the change test let through
        above = plane.above(pts) > margin
        rows, cols, pts, link, z, margin = (a[above] for a in (rows, cols, pts, link, z, margin))
        chosen, labels = _largest_footprint(pts, link)
        if chosen is None:
            raise PerceptionError("no object-sized cluster stands above the support surface; "
                                  "use another camera or pose")
        if join_hidden:
            chosen = _join_hidden(rows, cols, z, pts, labels, chosen, depth.shape, margin)
    mask = np.zeros(depth.shape, dtype=bool)
    mask[rows[chosen], cols[chosen]] = True
    obj = pts[chosen]
    support = float(obj[:, 2].min()) if plane is None else float(
        plane.height(obj[:, :2].mean(axis=0))[0])
    return Segmentation(mask, support, plane)


def _support(cam, depth: np.ndarray, background: np.ndarray, sigma: np.ndarray,
             new_pts: np.ndarray, rng: np.random.Generator) -> SupportPlane | None:
    """The support plane from background pixels near and below the new points."""
    bg = cam.back_project(depth, background)
    tol = _SIGMAS * sigma[background]
    lo = new_pts[:, :2].min(axis=0) - _WINDOW
    hi = new_pts[:, :2].max(axis=0) + _WINDOW
    near = np.all((bg[:, :2] >= lo) & (bg[:, :2] <= hi), axis=1)
    near &= bg[:, 2] <= np.percentile(new_pts[:, 2], 2) + 0.01
    idx = np.flatnonzero(near)
    if len(idx) > _MAX_RANSAC_POINTS:
        idx = np.sort(rng.choice(idx, _MAX_RANSAC_POINTS, replace=False))
    return fit_support_plane(bg[idx], tol[idx], rng)


def _largest_footprint(points: np.ndarray, link: np.ndarray,
                       ) -> tuple[np.ndarray | None, np.ndarray]:
    """Indices of the cluster (see :func:`_clusters`) with the largest footprint among those of
    at least :data:`_MIN_CLUSTER` points (None when there is none), and every point's cluster
    label (n,)."""
    labels = _clusters(points, link)
    if len(labels) == 0:
        return None, labels
    sizes = np.bincount(labels)
    big = np.flatnonzero(sizes >= _MIN_CLUSTER)
    if len(big) == 0:
        return None, labels
    best = int(big[int(np.argmax([_footprint(points[labels == c]) for c in big]))])
    return np.flatnonzero(labels == best), labels


def _join_hidden(rows: np.ndarray, cols: np.ndarray, z: np.ndarray, points: np.ndarray,
                 labels: np.ndarray, chosen: np.ndarray, shape: tuple[int, ...],
                 margin: np.ndarray) -> np.ndarray:
    """``chosen`` (indices into the new points) with the clusters it hides in part (module
    docstring, step 5): clusters of at least :data:`_MIN_CLUSTER` points with a pixel within
    :data:`_OCCLUSION_PIXELS` of a chosen pixel and deeper than it by more than its ``margin``
    (n,) [m], whose points come within :data:`_OCCLUSION_REACH` of the chosen points.

    Args:
        rows, cols: Pixel (n,) of each new point; z: its depth (n,) [m]; points: (n, 3) [m].
        labels: Cluster (n,) of each point; shape: the image's (h, w).
    """
    nearest = np.full(shape, np.inf)
    nearest[rows[chosen], cols[chosen]] = z[chosen]
    nearest = scipy.ndimage.minimum_filter(nearest, size=2 * _OCCLUSION_PIXELS + 1,
                                           mode="constant", cval=np.inf)
    own = labels[chosen[0]]
    behind = (labels != own) & (z > nearest[rows, cols] + margin)
    if not behind.any():
        return chosen
    tree = cKDTree(points[chosen])
    joined = [chosen]
    sizes = np.bincount(labels)
    for label in np.unique(labels[behind]):
        members = np.flatnonzero(labels == label)
        if sizes[label] < _MIN_CLUSTER:
            continue
        gap, _ = tree.query(points[members], k=1, distance_upper_bound=_OCCLUSION_REACH)
        if np.isfinite(gap).any():
            joined.append(members)
    return np.sort(np.concatenate(joined))


def _clusters(points: np.ndarray, link: np.ndarray) -> np.ndarray:
    """Cluster label (n,) of each point: connected components of 5 mm voxels, two voxels linked
    when closer than the larger of their points' link distances (n,) [m]."""
    if len(points) == 0:
        return np.zeros(0, dtype=int)
    keys = np.floor(points / _VOXEL).astype(np.int64)
    voxels, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = np.asarray(inverse).ravel()
    reach = np.zeros(len(voxels))
    np.maximum.at(reach, inverse, link)
    centres = (voxels + 0.5) * _VOXEL
    pairs = cKDTree(centres).query_pairs(float(reach.max()), output_type="ndarray")
    if len(pairs):
        gap = np.linalg.norm(centres[pairs[:, 0]] - centres[pairs[:, 1]], axis=1)
        pairs = pairs[gap <= np.maximum(reach[pairs[:, 0]], reach[pairs[:, 1]])]
    n = len(voxels)
    graph = scipy.sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                                    shape=(n, n))
    _, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    return labels[inverse]


def _footprint(points: np.ndarray) -> int:
    """Number of 1 cm cells the points cover seen from above."""
    return len(np.unique(np.floor(points[:, :2] / _FOOTPRINT_CELL).astype(np.int64), axis=0))
