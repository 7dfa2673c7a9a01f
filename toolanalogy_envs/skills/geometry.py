"""What the skills read off a tool's mesh: its surface, its handle, and where it can catch things.

The keypoints say where to hold a tool and which part of it does the work; they are never
exact (a user clicks on a surface, a reasoner transfers them from another tool). The skills
therefore take the rest from the geometry:

* :func:`tool_surface_points`: even surface samples of any mesh (open scans included);
* :func:`handle_axis` and :func:`grasp_section`: the handle's local axis at the ``grasp``
  keypoint and the cross-section the fingers close on, centred on the axis whether the
  keypoint lies on the axis or on the surface;
* :func:`working_tip`: the far end of the working part near the ``contact`` keypoint;
* :func:`catch_targets`: where a pushed disc (a puck) comes to rest against the tool's
  footprint when the tool is dragged along a direction, and how far it could be off before it
  would slide off the tool.

All functions are pure geometry on point samples [m]; nothing here reads the simulator.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

__all__ = [
    "CatchTarget",
    "GraspSection",
    "catch_targets",
    "grasp_section",
    "handle_axis",
    "tool_surface_points",
    "working_tip",
]

_SURFACE_SAMPLES = 3000  # even surface samples per tool
_MAX_VERTICES = 3000  # mesh vertices added to them (corners of low-poly meshes); subsampled above
_POINTS_CACHE: dict[str, np.ndarray] = {}
_UP = np.array([0.0, 0.0, 1.0])
# [m] the Panda hand, as far as a grasp section needs it: how wide the fingers open, how far
# below the top of what they straddle their pads reach, and half a pad's width
_FINGER_OPENING = 0.08
_FINGER_LENGTH = 0.04
_PAD_HALF_WIDTH = 0.01


def tool_surface_points(tool) -> np.ndarray:
    """Deterministic surface samples (n, 3) [m] of a tool, tool frame (cached per tool).

    Even samples over the surface plus the mesh's vertices (which carry the corners of a
    low-poly mesh); a dense scan's vertices are thinned to every k-th so that n stays a few
    thousand.
    """
    points = _POINTS_CACHE.get(tool.content_hash)
    if points is None:
        # Even sampling may return a few points short of the count; trimesh logs that as a
        # warning, which is noise here.
        trimesh_log = logging.getLogger("trimesh")
        level = trimesh_log.level
        trimesh_log.setLevel(logging.ERROR)
        try:
            samples, _ = trimesh.sample.sample_surface_even(tool.mesh, _SURFACE_SAMPLES, seed=0)
        finally:
            trimesh_log.setLevel(level)
        vertices = np.asarray(tool.mesh.vertices)
        step = max(1, int(np.ceil(len(vertices) / _MAX_VERTICES)))
        points = np.vstack([samples, vertices[::step]])
        if len(_POINTS_CACHE) > 64:
            _POINTS_CACHE.clear()
        _POINTS_CACHE[tool.content_hash] = points
    return points


def handle_axis(points: np.ndarray, grasp: np.ndarray, min_radius: float = 0.05) -> np.ndarray:
    """Unit direction (3,) of the handle at ``grasp``: the principal axis of nearby surface.

    Args:
        points: Surface points (n, 3) [m], any frame.
        grasp: The grasp point (3,) [m], same frame.
        min_radius: Least neighbourhood radius [m]; it grows to three times the distance from
            ``grasp`` to the surface, so a thick handle still shows its length.
    """
    dist = np.linalg.norm(points - grasp, axis=1)
    radius = max(min_radius, 3.0 * float(dist.min()))
    near = points[dist <= radius]
    if len(near) < 3:
        return np.array([1.0, 0.0, 0.0])
    centred = near - near.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    return vecs[:, -1]


@dataclasses.dataclass(frozen=True)
class GraspSection:
    """The piece of handle the fingers close on, in the points' frame.

    Attributes:
        centre: Centre (3,) [m] of the cross-section nearest the keypoint: the point on the
            handle's axis to aim the fingers' centre at.
        axis: Unit handle direction (3,).
        width: Extent [m] of the section across the axis, horizontally (what the fingers
            straddle in a top-down grasp).
        height: Vertical extent [m] of the section.
        offset: Distance [m] from the given keypoint to ``centre``.
    """

    centre: np.ndarray
    axis: np.ndarray
    width: float
    height: float
    offset: float


def _slice_points(mesh: trimesh.Trimesh, origin: np.ndarray, normal: np.ndarray,
                  step: float = 0.001) -> np.ndarray:
    """Points (n, 3) [m] every ``step`` along the mesh's exact cross-section by a plane."""
    segments = trimesh.intersections.mesh_plane(mesh, plane_normal=normal, plane_origin=origin)
    if len(segments) == 0:
        return np.zeros((0, 3))
    start, end = segments[:, 0], segments[:, 1]
    counts = np.maximum(1, np.ceil(np.linalg.norm(end - start, axis=1) / step)).astype(int)
    t = np.concatenate([np.arange(c) / c for c in counts])
    index = np.repeat(np.arange(len(segments)), counts)
    return np.vstack([start[index] + t[:, None] * (end - start)[index], end])


def grasp_section(points: np.ndarray, grasp: np.ndarray, axis: np.ndarray,
                  up: np.ndarray = _UP, pad: float = 0.01,
                  reach: float = 0.1, link: float = 0.012,
                  max_depth: float = 0.015, min_depth: float = 0.005,
                  mesh: trimesh.Trimesh | None = None) -> GraspSection:
    """The handle's cross-section through ``grasp``, perpendicular to ``axis``.

    Takes the surface samples within ``pad`` of the plane through ``grasp`` normal to the
    axis that the fingers can reach (within their 8 cm opening, and 4 cm below the tool's top
    at the keypoint: a cup's floor and far wall are out of reach), keeps the piece of them
    connected (samples closer than ``link``, or three sample spacings) to the one nearest the
    keypoint, so another part of the tool crossing the plane nearby is ignored, and returns
    the point between the fingers' contacts: at the height where the piece is widest across
    the axis (a round handle's axis height; the middle of a flat handle's side), half way
    across. A keypoint on the handle's top face, on its side or on its axis gives the same
    centre. Where the piece is as wide near its top as further down (a cup's wall), the centre
    stays at the keypoint's height, but between ``min_depth`` and ``max_depth`` below the top,
    where a top-down pinch can reach it and the pads cover it.

    Args:
        points: Surface samples (n, 3) [m].
        grasp: The ``grasp`` keypoint (3,) [m], same frame.
        axis: Handle direction (3,) at the keypoint (e.g. from :func:`handle_axis`).
        up: The frame's vertical (3,): the section's height is measured along it.
        pad: Half thickness [m] of the slab of samples taken as the section.
        reach: Largest distance [m] of a section sample from the keypoint.
        link: Largest gap [m] between samples of one piece.
        max_depth: Deepest the centre may lie below a wall's top [m].
        min_depth: Least depth [m] of the centre below a wall's top.
        mesh: The tool's mesh, same frame: if given, its exact cross-section by the plane is
            used instead of the samples within ``pad`` of it (a large handle's samples can be
            too sparse to outline it).
    """
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    up = np.asarray(up, dtype=float)
    across = np.cross(up, axis)
    if np.linalg.norm(across) < 1e-6:  # an upright handle: any horizontal direction
        across = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    across /= np.linalg.norm(across)
    vertical = np.cross(axis, across)
    if mesh is not None:  # the exact cross-section, densely sampled
        points = _slice_points(mesh, np.asarray(grasp, dtype=float), axis)
    rel = points - grasp
    slab = (np.abs(rel @ axis) <= pad) & (np.linalg.norm(rel, axis=1) <= reach)
    if np.count_nonzero(slab) < 3:
        return GraspSection(np.asarray(grasp, dtype=float).copy(), axis, 0.0, 0.0, 0.0)
    flat = np.column_stack([rel[slab] @ across, rel[slab] @ vertical])
    spacing = float(np.median(cKDTree(flat).query(flat, k=2)[0][:, 1]))
    link = max(link, 3.0 * spacing)  # sparse samples on a large section still link up
    # What the fingers can reach: within their opening across, and their length below the
    # tool's top at the keypoint (a cup's floor, 5 cm under its rim, and its far wall are not).
    column = np.abs(flat[:, 0]) <= _PAD_HALF_WIDTH
    top = flat[column, 1].max() if column.any() else flat[:, 1].max()
    flat = flat[(np.abs(flat[:, 0]) <= _FINGER_OPENING) & (flat[:, 1] >= top - _FINGER_LENGTH)]
    piece = flat[_connected(flat, int(np.argmin(np.linalg.norm(flat, axis=1))), link)]
    a, v = piece[:, 0], piece[:, 1]
    # The height: where the piece is widest (a round handle's axis, a flat handle's middle).
    tol = max(0.0015, spacing)  # half height of a level: every level holds both sides
    levels = np.arange(v.min(), v.max() + 1e-9, 0.002)
    widths = np.array([np.ptp(a[np.abs(v - z) <= tol]) if np.any(np.abs(v - z) <= tol)
                       else 0.0 for z in levels])
    # The fingers come down from above: they cannot pass a level wider than their opening,
    # so only the levels above the first such level (from the top) can be straddled.
    full_width = float(widths.max())
    blocked = np.nonzero(widths > _FINGER_OPENING)[0]
    if len(blocked):
        reachable = np.arange(len(levels)) > blocked.max()
        if reachable.any():
            levels, widths = levels[reachable], widths[reachable]
    wide = levels[widths >= widths.max() - 0.003]  # the levels as wide as the widest
    band = v[np.min(np.abs(v[:, None] - wide[None, :]), axis=1) <= tol]
    mid_v = 0.5 * (band.min() + band.max())  # a flat handle's sides: their exact middle
    if mid_v < v.max() - max_depth <= band.max():
        # A wall, as wide at its top as below: hold it at the keypoint's own height, kept
        # between min_depth and max_depth below its top, where the pads cover it.
        mid_v = float(np.clip(0.0, v.max() - max_depth, v.max() - min_depth))
    level = np.abs(v - mid_v) <= 0.003
    mid_a = 0.5 * (a[level].min() + a[level].max()) if level.any() else 0.5 * (a.min() + a.max())
    centre = grasp + mid_a * across + mid_v * vertical
    return GraspSection(centre=centre, axis=axis, width=full_width,
                        height=float(np.ptp(v)), offset=float(np.hypot(mid_a, mid_v)))


def _connected(points: np.ndarray, seed: int, link: float) -> np.ndarray:
    """Indices of the points reachable from ``points[seed]`` in hops shorter than ``link``."""
    tree = cKDTree(points)
    reached = np.zeros(len(points), dtype=bool)
    reached[seed] = True
    frontier = [seed]
    while frontier:
        found = tree.query_ball_point(points[frontier], link)
        new = {j for group in found for j in group if not reached[j]}
        reached[list(new)] = True
        frontier = list(new)
    return np.flatnonzero(reached)


def working_tip(points: np.ndarray, grasp: np.ndarray, contact: np.ndarray,
                radius: float = 0.06, tie: float = 0.002) -> np.ndarray:
    """The far end (3,) [m] of the working part: of the surface samples within ``radius`` of
    the ``contact`` keypoint, the one furthest from ``grasp`` along grasp->contact.

    A user may put the contact keypoint anywhere on a spoon's bowl, its middle or its rim; the
    tip the bowl is dipped with is the same.

    Args:
        points: Surface samples (n, 3) [m].
        grasp: Grasp point (3,) [m].
        contact: Contact keypoint (3,) [m].
        radius: Neighbourhood [m] of the contact keypoint searched.
        tie: Samples this close [m] to the furthest one, along grasp->contact, count as
            equally far.
    """
    direction = contact - grasp
    direction = direction / max(float(np.linalg.norm(direction)), 1e-9)
    near = points[np.linalg.norm(points - contact, axis=1) <= radius]
    if len(near) == 0:
        return np.asarray(contact, dtype=float).copy()
    reach = (near - grasp) @ direction
    # A flat end face gives many points equally far out; of those (within ``tie``), the one
    # nearest the keypoint, so the tip does not slide sideways along the face.
    ties = near[reach >= reach.max() - tie]
    far = ties[np.argmin(np.linalg.norm(ties - contact, axis=1))]
    return far if (far - grasp) @ direction > (contact - grasp) @ direction else contact.copy()


@dataclasses.dataclass(frozen=True)
class CatchTarget:
    """Where a dragged tool catches a disc, in the footprint's frame.

    Attributes:
        position: Disc centre (2,) [m] when it rests against the tool's face.
        margin: How far [m] the disc could land beside ``position``, to either side, and
            still be carried instead of sliding off the tool (capped).
        clearance: Free room [m] beside the disc at ``position``, to the nearer side wall of
            the tool (capped): room for the tool to be lowered around it.
        score: Ranking value: ``margin`` plus ``clearance``, less a penalty on the distance
            from the keypoint.
    """

    position: np.ndarray
    margin: float
    clearance: float
    score: float


def catch_targets(footprint: np.ndarray, radius: float, keypoint: np.ndarray, *,
                  cell: float = 0.004, friction: float = 0.5, window: float = 0.012,
                  max_margin: float = 0.05, max_clearance: float = 0.015, standoff: float = 0.015,
                  keypoint_weight: float = 0.2, max_offset: float = 0.25) -> list[CatchTarget]:
    """Places where a disc of ``radius`` ends up caught by a tool dragged along -x.

    The footprint is the tool's outline at the disc's height, in a frame whose +x points away
    from where the tool is dragged: the tool moves along -x, so relative to it a disc in its
    way moves along +x until it meets a face. On a grid of ``cell`` [m], the disc's free space
    is the complement of the footprint grown by the radius. A disc put down in free space is
    pushed onto the first face ahead of it (+x). It then slides sideways wherever the face
    recedes, over the next ``window`` [m] to that side, by more than ``friction`` times that
    run (the face is inclined beyond the friction angle), and it slides off the tool where a
    column ahead holds no face at all. A landing whose slide ends on a face is *stable*. A
    target is a resting place; its margin is its distance to the nearest unstable landing on
    either side at the same depth (a wall of the tool on a side counts as stable), capped at
    ``max_margin``; its clearance is the free room to the nearer side wall ``standoff`` short
    of the face (where the disc is put down), capped at ``max_clearance``, so that in a crook
    the disc is aimed at the middle and beside a shaft a little away from it.

    Args:
        footprint: Points (n, 2) [m] of the tool's outline at the disc's height.
        radius: Disc radius [m].
        keypoint: The ``contact`` keypoint (2,) [m] in the same frame: the working part the
            user meant; targets further than ``max_offset`` from it are not returned.
        cell: Grid resolution [m].
        friction: Face slope (lateral run per unit of recession) the disc stays put on.
        window: Lateral run [m] over which a face's slope is judged.
        max_margin: Cap [m] on the margin: beyond it, closeness to the keypoint decides.
        max_clearance: Cap [m] on the clearance.
        standoff: How far short of the face [m] the clearance is measured.
        keypoint_weight: Score lost per metre of distance from the keypoint.
        max_offset: Largest distance [m] of a target from the keypoint.

    Returns:
        Stable resting places, best first; empty if the tool can catch nothing (a straight
        rod: every face recedes off the tool).
    """
    footprint = np.asarray(footprint, dtype=float)
    keypoint = np.asarray(keypoint, dtype=float)
    pad = radius + max_margin + window + 2 * cell
    lo = footprint.min(axis=0) - pad
    hi = footprint.max(axis=0) + pad
    nx, ny = (np.ceil((hi - lo) / cell).astype(int) + 1).tolist()
    occupied = np.zeros((nx, ny), dtype=bool)
    idx = np.floor((footprint - lo) / cell).astype(int)
    occupied[idx[:, 0], idx[:, 1]] = True
    occupied |= ndimage.binary_closing(occupied, iterations=2)  # fill gaps between samples
    free = ndimage.distance_transform_edt(~occupied) * cell > radius
    # ahead[i, j]: x index of the first blocked cell at or after row i in column j (nx: none,
    # the column is open to the end of the grid).
    ahead = np.full((nx, ny), nx, dtype=int)
    for i in range(nx - 2, -1, -1):
        ahead[i] = np.where(free[i + 1], ahead[i + 1], i + 1)
    k = max(1, int(round(window / cell)))

    def slide(i: int, j: int, sense: int) -> int | None:
        """Face recession [cells] over the window to one side, None if the disc would leave
        the tool that way, -1 if a wall (or the grid's edge) is in the way."""
        jj = j + sense * k
        if not (0 <= jj < ny) or not free[i, j + sense:jj + sense:sense].all():
            return -1
        if ahead[i, jj] >= nx:
            return None
        return int(ahead[i, jj] - 1 - i)

    def settle(i: int, j: int) -> tuple[int, int] | None:
        """Resting cell of a disc landed at free cell (i, j), or None if it slides off."""
        if ahead[i, j] >= nx:
            return None
        i = ahead[i, j] - 1
        sense = 0
        for _ in range(ny):
            options = []
            for s in ((sense,) if sense else (-1, 1)):
                run = slide(i, j, s)
                if run is None:
                    return None
                if run > friction * k:
                    options.append((run, s))
            if not options:
                return i, j
            sense = max(options)[1]
            j += sense
            i = ahead[i, j] - 1 if free[i, j] else i
        return i, j

    stable = np.zeros((nx, ny), dtype=bool)
    resting: set[tuple[int, int]] = set()
    for j in range(ny):
        column = free[:, j]
        starts = np.flatnonzero(column & ~np.r_[False, column[:-1]])
        for s in starts:
            end = settle(int(s), j)
            if end is not None:
                stable[s:ahead[s, j], j] = True
                resting.add(end)
    out = []
    steps = int(np.ceil(max_margin / cell))
    back = int(round(standoff / cell))
    for i, j in resting:
        sides, room = [], []
        for sense in (-1, 1):
            margin = max_margin
            for step in range(1, steps + 1):
                jj = j + sense * step
                if not (0 <= jj < ny) or not free[i, jj]:
                    break  # a wall: the disc cannot land further that way
                if not stable[i, jj]:
                    margin = (step - 1) * cell
                    break
            sides.append(margin)
            wall, row = max_clearance, max(0, i - back)
            for step in range(1, int(np.ceil(max_clearance / cell)) + 1):
                jj = j + sense * step
                if not (0 <= jj < ny) or not free[row, jj]:
                    wall = (step - 1) * cell
                    break
            room.append(wall)
        position = np.array([lo[0] + cell * i, lo[1] + cell * j])
        distance = float(np.linalg.norm(position - keypoint))
        if distance > max_offset:
            continue
        margin, clearance = min(sides), min(room)
        out.append(CatchTarget(position, margin, clearance,
                               margin + clearance - keypoint_weight * distance))
    out.sort(key=lambda t: (-t.score, t.position[0], t.position[1]))
    return out
