"""MAGIC-style keypoint matching (after Liu et al. 2024), written from the method's description.

MAGIC transfers a manipulation skill to a new object by finding, on the new object, the points
that correspond to the demonstrated contact and grasp points: it matches visual patch features
around those points and refines the contact point with the local curvature of the object's
outline. Used for tool selection, its match quality is a confidence per candidate. Steps here:

1. **Top-down renders** of the source and of each candidate, where the task's env places them
   at the seed (:func:`~toolanalogy_reasoner.baselines.render.render_tool_views`): RGB (each
   tool in its own colours, :mod:`toolanalogy_envs.objects.appearance`), segmentation mask and
   depth. The source's keypoints are projected into its image. By default the source and the
   candidate are rendered at one metric scale (metres per pixel), so size is kept; the paper
   photographed each object separately, which loses it (``scale="fit"``).
2. **Rotation search.** The candidate's image is turned about its mask centroid in 12 steps of
   30 degrees, and optionally mirrored (24 poses), and laid over the source's (centroids on top
   of each other).
3. **Patch-feature matching.** For each pose, every tool pixel of the turned candidate (on a
   regular subsample) is compared with the source's features at its contact and grasp points
   (cosine similarity, less a small penalty for lying far from where the point sits on the
   source). The pose's confidence is ``0.5 * IoU + 0.5 * mean keypoint match``, where IoU is
   the overlap of the two silhouettes (each grown by 3 px per 224, so thin shafts that lie a
   pixel apart still overlap); the best pose wins. Features are DINO patch tokens when
   DINO weights are on the machine, else the stand-in local descriptor (the label says which).
4. **Curvature refinement.** The matched contact point is moved along the candidate's outline,
   within a small radius, to the point whose signed curvature best matches the curvature of
   the source's outline at its contact point (a hook's inner bend, a blade's corner, a rim).

Output per candidate: the confidence (the candidate's score), the winning pose, and the
transferred keypoints in pixels, in the world [m] (through the depth map) and in the tool
frame [m].

The paper leaves keypoint baselines out of the quadruped reaching task (stepping has no
keypoints to transfer); :class:`MagicBaseline` reports ``"not run"`` there unless asked.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import contourpy
import numpy as np
from scipy.ndimage import affine_transform, binary_dilation, gaussian_filter, gaussian_filter1d

from toolanalogy_reasoner.baselines.base import (
    Baseline,
    BaselineError,
    BaselineUnavailable,
    Ranking,
)
from toolanalogy_reasoner.baselines.dino import feature_extractor
from toolanalogy_reasoner.baselines.render import render_tool_views
from toolanalogy_reasoner.jsonable import jsonable

__all__ = [
    "KeypointTransfer",
    "MagicBaseline",
    "SCALES",
    "TopView",
    "contour_curvature",
    "refine_contact",
    "transfer_keypoints",
    "warp_view",
]

_KEYPOINTS = ("contact", "grasp")


@dataclasses.dataclass(frozen=True, eq=False)
class TopView:
    """What the matcher needs from a top-down image of one tool.

    Attributes:
        rgb: (h, w, 3) uint8, the tool on a white background.
        mask: (h, w) bool tool pixels.
        keypoints_px: ``{name: (2,) (u, v) pixel}``; the source needs ``contact`` and ``grasp``.
        view: The render it came from (:class:`~toolanalogy_reasoner.baselines.render.ToolView`),
            used to lift pixels to 3-D; None for synthetic images.
    """

    rgb: np.ndarray
    mask: np.ndarray
    keypoints_px: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    view: Any = None

    def __post_init__(self) -> None:
        mask = np.asarray(self.mask, dtype=bool)
        rgb = np.asarray(self.rgb)
        if rgb.shape[:2] != mask.shape or rgb.ndim != 3:
            raise BaselineError(f"rgb {rgb.shape} and mask {mask.shape} must be (h, w, 3) and "
                                "(h, w)")
        if not mask.any():
            raise BaselineError("the mask has no tool pixel; nothing to match")
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "rgb", rgb.astype(np.uint8))
        object.__setattr__(self, "keypoints_px", {k: np.asarray(v, dtype=np.float64).reshape(2)
                                                  for k, v in self.keypoints_px.items()})

    @classmethod
    def from_tool_view(cls, view: Any) -> TopView:
        """A TopView of a rendered :class:`~toolanalogy_reasoner.baselines.render.ToolView`."""
        return cls(rgb=view.rgb, mask=view.mask, keypoints_px=dict(view.keypoints_px),
                   view=view)

    @property
    def centroid(self) -> np.ndarray:
        """Mask centroid (2,) (u, v) [px]."""
        v, u = np.nonzero(self.mask)
        return np.array([u.mean(), v.mean()])


@dataclasses.dataclass(frozen=True)
class KeypointTransfer:
    """The best match of a source's keypoints onto one candidate.

    Attributes:
        confidence: ``0.5 * iou + 0.5 * mean(keypoint_scores)``; the candidate's score.
        rotation_deg: Turn applied to the candidate's image to lay it on the source's,
            counter-clockwise as the image is displayed [deg].
        mirrored: The candidate's image was mirrored (left-right) before turning.
        iou: Silhouette overlap (IoU, silhouettes grown by a few pixels) of the laid-over
            candidate and the source, in [0, 1].
        keypoint_scores: ``{name: similarity less distance penalty}`` of the best match.
        keypoint_similarity: ``{name: feature cosine similarity}`` of the best match.
        keypoints_px: ``{name: (2,) pixel}`` in the candidate's own image (contact refined).
        contact_unrefined_px: The matched contact pixel before curvature refinement.
        source_curvature: Curvature of the source's outline at its contact (times the
            smoothing scale, so dimensionless; positive is convex).
        contact_curvature: The same on the candidate, at the refined contact.
        keypoints_world: ``{name: (3,) [m]}`` world points, when the view has depth.
        keypoints_tool: ``{name: (3,) [m]}`` in the candidate's tool frame, when it has depth.
    """

    confidence: float
    rotation_deg: float
    mirrored: bool
    iou: float
    keypoint_scores: Mapping[str, float]
    keypoint_similarity: Mapping[str, float]
    keypoints_px: Mapping[str, np.ndarray]
    contact_unrefined_px: np.ndarray
    source_curvature: float
    contact_curvature: float
    keypoints_world: Mapping[str, np.ndarray] | None = None
    keypoints_tool: Mapping[str, np.ndarray] | None = None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return jsonable(dataclasses.asdict(self))


# ----------------------------------------------------------------------------- geometry
def _rotation(angle_deg: float, mirrored: bool) -> np.ndarray:
    """(2, 2) map of (u, v) offsets: mirror left-right, then turn counter-clockwise as
    displayed (v grows downwards)."""
    a = math.radians(angle_deg)
    turn = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    flip = np.diag([-1.0, 1.0]) if mirrored else np.eye(2)
    return turn @ flip


def warp_view(view: TopView, shape: tuple[int, int], angle_deg: float, mirrored: bool,
              target_center: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn (and mirror) ``view`` about its centroid and move the centroid to ``target_center``.

    Args:
        view: The image to move.
        shape: (h, w) of the output [px].
        angle_deg: Counter-clockwise turn as displayed [deg].
        mirrored: Mirror left-right first.
        target_center: (u, v) [px] where the centroid lands.

    Returns:
        ``(rgb (h, w, 3) uint8, mask (h, w) bool, A (2, 2))``; a pixel p of ``view`` lands at
        ``A @ (p - centroid) + target_center``.
    """
    a = _rotation(angle_deg, mirrored)
    inv = np.linalg.inv(a)
    swap = np.array([[0.0, 1.0], [1.0, 0.0]])
    matrix = swap @ inv @ swap  # in (row, col) = (v, u) index order
    offset = swap @ view.centroid - matrix @ (swap @ np.asarray(target_center, dtype=float))
    mask = affine_transform(view.mask.astype(np.float64), matrix, offset, output_shape=shape,
                            order=1, cval=0.0) >= 0.5
    rgb = np.stack([affine_transform(view.rgb[..., c].astype(np.float64), matrix, offset,
                                     output_shape=shape, order=1, cval=255.0)
                    for c in range(3)], axis=-1)
    rgb = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
    rgb[~mask] = 255
    return rgb, mask, a


def _outline(mask: np.ndarray) -> np.ndarray:
    """The longest closed outline of a mask, resampled every pixel, counter-clockwise in (u, v)
    (positive shoelace area), as (n, 2) (u, v) points. The mask is blurred a little (0.7 px per
    224 px) first, so the outline is sub-pixel and not a staircase."""
    z = np.pad(np.asarray(mask, dtype=np.float64), 4)
    z = gaussian_filter(z, 0.7 * mask.shape[0] / 224)
    lines = contourpy.contour_generator(z=z, line_type=contourpy.LineType.Separate).lines(0.5)
    if not lines:
        raise BaselineError("the mask has no outline")
    lengths = [np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1)) for line in lines]
    pts = np.asarray(lines[int(np.argmax(lengths))], dtype=np.float64) - 4.0  # (x=u, y=v)
    if np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    closed = np.vstack([pts, pts[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    n = max(8, int(round(arc[-1])))
    t = np.arange(n) * arc[-1] / n
    out = np.stack([np.interp(t, arc, closed[:, 0]), np.interp(t, arc, closed[:, 1])], axis=1)
    area = 0.5 * np.sum(out[:, 0] * np.roll(out[:, 1], -1) - np.roll(out[:, 0], -1) * out[:, 1])
    return out if area > 0 else out[::-1].copy()


def contour_curvature(mask: np.ndarray, *, sigma: float | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Signed curvature along the outline of a mask.

    Args:
        mask: (h, w) bool.
        sigma: Gaussian smoothing along the outline [px]; default 3 px per 224 px of image.

    Returns:
        ``(points (n, 2) (u, v) [px], curvature (n,))``; curvature is multiplied by ``sigma``
        (dimensionless, so it does not depend on the image scale), positive where the outline
        is convex, negative in concave bends (orientation- and mirror-independent).
    """
    sigma = float(sigma) if sigma is not None else max(1.5, 3.0 * mask.shape[0] / 224)
    pts = _outline(mask)
    u = gaussian_filter1d(pts[:, 0], sigma, mode="wrap")
    v = gaussian_filter1d(pts[:, 1], sigma, mode="wrap")
    du, dv = 0.5 * (np.roll(u, -1) - np.roll(u, 1)), 0.5 * (np.roll(v, -1) - np.roll(v, 1))
    ddu, ddv = np.roll(u, -1) - 2 * u + np.roll(u, 1), np.roll(v, -1) - 2 * v + np.roll(v, 1)
    speed = np.maximum((du * du + dv * dv) ** 1.5, 1e-12)
    return pts, (du * ddv - dv * ddu) / speed * sigma


def _curvature_at(mask: np.ndarray, point: np.ndarray, sigma: float | None) -> float:
    pts, kappa = contour_curvature(mask, sigma=sigma)
    return float(kappa[int(np.argmin(np.linalg.norm(pts - point, axis=1)))])


def refine_contact(mask: np.ndarray, point: np.ndarray, target_curvature: float, *,
                   radius: float | None = None, sigma: float | None = None,
                   distance_weight: float = 0.2) -> tuple[np.ndarray, float]:
    """Move a contact point along the outline to where the curvature matches a target.

    Among outline points within ``radius`` of ``point`` (or the nearest one if none is), pick
    the one minimising ``|curvature - target_curvature| + distance_weight * distance / radius``.

    Args:
        mask: (h, w) bool tool mask.
        point: (2,) (u, v) [px], the matched contact.
        target_curvature: Dimensionless curvature to match (see :func:`contour_curvature`).
        radius: Search radius [px]; default 8 % of the image height.
        sigma: Outline smoothing [px] (see :func:`contour_curvature`).
        distance_weight: How much moving away from ``point`` costs.

    Returns:
        ``(refined point (2,) [px], its curvature)``.
    """
    point = np.asarray(point, dtype=np.float64).reshape(2)
    radius = float(radius) if radius is not None else 0.08 * mask.shape[0]
    pts, kappa = contour_curvature(mask, sigma=sigma)
    dist = np.linalg.norm(pts - point, axis=1)
    near = dist <= radius
    if not near.any():
        near = dist <= dist.min() + 1e-9
    cost = np.abs(kappa - target_curvature) + distance_weight * dist / radius
    cost[~near] = np.inf
    best = int(np.argmin(cost))
    return pts[best].copy(), float(kappa[best])


def _disk(radius: float) -> np.ndarray | None:
    r = int(round(max(float(radius), 0.0)))
    if r == 0:
        return None
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= r * r + 0.25


def _dilate(mask: np.ndarray, disk: np.ndarray | None) -> np.ndarray:
    if disk is None:
        return mask
    return binary_dilation(mask, structure=disk)


def _nearest_on(mask: np.ndarray, uv: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(mask)
    i = int(np.argmin((u - uv[0]) ** 2 + (v - uv[1]) ** 2))
    return np.array([u[i], v[i]], dtype=np.float64)


# ----------------------------------------------------------------------------- matching
def transfer_keypoints(
    source: TopView,
    candidate: TopView,
    features: Any,
    *,
    rotations: int = 12,
    mirror: bool = True,
    keypoints: Sequence[str] = _KEYPOINTS,
    refine: bool = True,
    distance_weight: float = 0.5,
    max_points: int = 1500,
    sigma: float | None = None,
    refine_radius: float | None = None,
    overlap_tolerance: float | None = None,
) -> KeypointTransfer:
    """Find the source's keypoints on a candidate (steps 2 to 4 of the module docstring).

    Args:
        source: The source's top view, with ``keypoints_px``.
        candidate: The candidate's top view (the same image size).
        features: An extractor with ``point_features(rgb, mask, points) -> (m, d)`` unit rows
            (:class:`~toolanalogy_reasoner.baselines.dino.DinoBackbone` or
            :class:`~toolanalogy_reasoner.baselines.dino.StandInDescriptor`).
        rotations: Number of evenly spaced turns tried.
        mirror: Also try the mirrored image.
        keypoints: Source keypoints to transfer; ``contact`` is the one refined.
        refine: Apply the curvature refinement to ``contact``.
        distance_weight: Penalty per image diagonal of distance between a match and the
            keypoint's place on the source.
        max_points: Candidate pixels compared per pose (a regular subsample).
        sigma: Outline smoothing for the curvature [px].
        refine_radius: Curvature search radius [px].
        overlap_tolerance: Both silhouettes are grown by this many pixels before their IoU is
            taken, so thin shafts a pixel or two apart still count as overlapping; default
            3 px per 224 px of image.

    Returns:
        The best :class:`KeypointTransfer`.
    """
    if rotations < 1:
        raise BaselineError(f"rotations must be >= 1, got {rotations}")
    if source.mask.shape != candidate.mask.shape:
        raise BaselineError(f"source {source.mask.shape} and candidate {candidate.mask.shape} "
                            "images must have the same size")
    missing = [k for k in keypoints if k not in source.keypoints_px]
    if missing:
        raise BaselineError(f"the source view lacks keypoints {missing}; it has "
                            f"{sorted(source.keypoints_px)}")
    shape = source.mask.shape
    diag = float(np.hypot(*shape))
    grow = _disk(overlap_tolerance if overlap_tolerance is not None else 3.0 * shape[0] / 224)
    src_grown = _dilate(source.mask, grow)
    anchors = np.stack([_nearest_on(source.mask, source.keypoints_px[k]) for k in keypoints])
    src_feat = features.point_features(source.rgb, source.mask, anchors)  # (k, d)
    center = source.centroid
    best: dict[str, Any] | None = None
    poses = [(360.0 * i / rotations, m) for m in ((False, True) if mirror else (False,))
             for i in range(rotations)]
    laid: list[tuple[float, bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for angle, mirrored in poses:
        rgb, mask, a = warp_view(candidate, shape, angle, mirrored, center)
        if not mask.any():
            continue
        v, u = np.nonzero(mask)
        step = max(1, int(math.ceil(len(u) / max_points)))
        points = np.stack([u[::step], v[::step]], axis=1).astype(np.float64)
        laid.append((angle, mirrored, rgb, mask, a, points))
    if hasattr(features, "point_features_many"):  # one batched forward pass (DINO)
        all_feats = features.point_features_many([x[2] for x in laid], [x[3] for x in laid],
                                                 [x[5] for x in laid])
    else:
        all_feats = [features.point_features(x[2], x[3], x[5]) for x in laid]
    for (angle, mirrored, _rgb, mask, a, points), feats in zip(laid, all_feats, strict=True):
        sims = feats @ src_feat.T  # (m, k)
        dist = np.linalg.norm(points[:, None, :] - anchors[None, :, :], axis=2) / diag
        score = sims - distance_weight * dist
        idx = np.argmax(score, axis=0)
        local = score[idx, np.arange(len(keypoints))]
        grown = _dilate(mask, grow)
        union = np.count_nonzero(grown | src_grown)
        iou = float(np.count_nonzero(grown & src_grown) / union) if union else 0.0
        confidence = 0.5 * iou + 0.5 * float(np.mean(local))
        if best is None or confidence > best["confidence"] + 1e-12:
            best = {"confidence": confidence, "angle": angle, "mirrored": mirrored, "iou": iou,
                    "a": a, "matched": points[idx], "local": local,
                    "sims": sims[idx, np.arange(len(keypoints))]}
    if best is None:
        raise BaselineError("no pose of the candidate stays in the image; render it with a "
                            "wider view")
    # Back from the laid-over frame to the candidate's own image.
    back = (np.linalg.inv(best["a"]) @ (best["matched"] - center).T).T + candidate.centroid
    px = {k: back[i] for i, k in enumerate(keypoints)}
    unrefined = px.get("contact", np.full(2, np.nan)).copy()
    kappa_src = kappa_cand = float("nan")
    if refine and "contact" in px:
        kappa_src = _curvature_at(source.mask, anchors[list(keypoints).index("contact")], sigma)
        px["contact"], kappa_cand = refine_contact(candidate.mask, px["contact"], kappa_src,
                                                   radius=refine_radius, sigma=sigma)
    world = tool = None
    if candidate.view is not None and getattr(candidate.view, "depth", None) is not None:
        world = {k: candidate.view.pixel_to_world(p) for k, p in px.items()}
        tool = {k: candidate.view.world_to_tool(p) for k, p in world.items()}
    return KeypointTransfer(
        confidence=float(best["confidence"]), rotation_deg=float(best["angle"]),
        mirrored=bool(best["mirrored"]), iou=float(best["iou"]),
        keypoint_scores={k: float(best["local"][i]) for i, k in enumerate(keypoints)},
        keypoint_similarity={k: float(best["sims"][i]) for i, k in enumerate(keypoints)},
        keypoints_px=px, contact_unrefined_px=unrefined, source_curvature=kappa_src,
        contact_curvature=kappa_cand, keypoints_world=world, keypoints_tool=tool)


# ----------------------------------------------------------------------------- baseline
#: How MAGIC's images are scaled: ``"pair"`` renders the source and each candidate at one
#: metric scale (metres per pixel set by the larger of the two), ``"set"`` renders every tool of
#: a ranking at one scale (set by the widest), ``"fit"`` fits each tool to its own image (as when
#: each object is photographed separately, the paper's setting; size is then lost).
SCALES = ("pair", "set", "fit")
_SPAN_MARGIN = 2.3  # view width / the tool's horizontal radius: turned copies still fit


def _xy_radius(tool: Any) -> float:
    """Largest horizontal distance [m] of the tool's vertices from its bounding box's centre."""
    v = np.asarray(tool.mesh.vertices)[:, :2]
    return float(np.max(np.linalg.norm(v - 0.5 * (v.min(axis=0) + v.max(axis=0)), axis=1)))


class MagicBaseline(Baseline):
    """MAGIC-style confidence of keypoint transfer as a tool-selection score.

    By default the source and each candidate are rendered at one metric scale (``scale="pair"``),
    so a 30 cm spoon and a 1 m rod do not look the same size: the silhouette overlap then
    carries size, as a robot's calibrated camera would. Method names say what ran:
    ``"magic"`` with DINO patch features, ``"magic_stand_in"`` with the stand-in local
    descriptor (no DINO weights here); ``"_fit"`` is appended when each image is fitted to its
    tool (``scale="fit"``).

    Args:
        model: DINO weights for the patch features (see
            :func:`~toolanalogy_reasoner.baselines.dino.load_dino`).
        features: A ready feature extractor (overrides ``model``).
        allow_stand_in: Without DINO weights use the stand-in local descriptor (the method name
            and the label say so); False reports ``"not run"``.
        rotations: Turns tried (12 = every 30 degrees).
        mirror: Also try mirrored candidates.
        size: Render side [px].
        scale: One of :data:`SCALES`.
        run_on_reach: Run on the reaching task too (the paper does not: stepping has no
            keypoints to transfer).
    """

    method = "magic"
    title = "MAGIC"

    def __init__(self, model: str | os.PathLike | None = None, *, features: Any = None,
                 allow_stand_in: bool = True, rotations: int = 12, mirror: bool = True,
                 size: int = 224, scale: str = "pair", run_on_reach: bool = False) -> None:
        if rotations < 1:
            raise BaselineError(f"rotations must be >= 1, got {rotations}")
        if scale not in SCALES:
            raise BaselineError(f"scale must be one of {', '.join(SCALES)}, got {scale!r}")
        self.model = model
        self._features = features
        self._note = ""
        self.allow_stand_in = bool(allow_stand_in)
        self.rotations = int(rotations)
        self.mirror = bool(mirror)
        self.size = int(size)
        self.scale = scale
        self.run_on_reach = bool(run_on_reach)

    def features(self) -> Any:
        """The patch-feature extractor (loaded once)."""
        if self._features is None:
            self._features, self._note = feature_extractor(self.model,
                                                           allow_stand_in=self.allow_stand_in)
        return self._features

    def method_name(self, features: Any) -> str:
        """The name results are reported under, given the features that ran (class doc)."""
        name = "magic" if getattr(features, "is_dino", False) else "magic_stand_in"
        return name + ("_fit" if self.scale == "fit" else "")

    def _top(self, task: str, tool: Any, seed: int, span: float | None) -> Any:
        return render_tool_views(task, tool, seed=seed, views=("top",), size=self.size,
                                 span=span)["top"]

    def _rank(self, task: str, candidates: list[Any], source: Any, *, seed: int) -> Ranking:
        if task == "reach" and not self.run_on_reach:
            raise BaselineUnavailable(
                "keypoint matching is not applicable to the reaching task: the stepping skill "
                "has no grasp or contact point to transfer (the paper reports N/A); pass "
                "run_on_reach=True to run it anyway", label="MAGIC-style")
        features = self.features()
        radius = {t.name: _xy_radius(t) for t in [source, *candidates]}
        widest = max(radius.values())
        scores: dict[str, float] = {}
        transfers: dict[str, Any] = {}
        spans: dict[str, float | None] = {}
        for tool in candidates:
            span = {"fit": None, "set": _SPAN_MARGIN * widest,
                    "pair": _SPAN_MARGIN * max(radius[source.name], radius[tool.name])}[self.scale]
            src = TopView.from_tool_view(self._top(task, source, seed, span))
            result = transfer_keypoints(src, TopView.from_tool_view(self._top(task, tool, seed,
                                                                               span)),
                                        features, rotations=self.rotations, mirror=self.mirror)
            scores[tool.name] = result.confidence
            transfers[tool.name] = result.to_json()
            spans[tool.name] = span
        feat_label = getattr(features, "local_label", features.label)
        scale_text = {"pair": "metric scale, source and candidate at one m/px",
                      "set": "metric scale, one m/px for all", "fit": "each image fitted to "
                      "its tool (no scale)"}[self.scale]
        label = (f"MAGIC-style (local features: {feat_label}; {self.rotations} rotations"
                 f"{' + mirror' if self.mirror else ''}; curvature refinement; {scale_text})")
        details: dict[str, Any] = {"transfers": transfers, "size": self.size,
                                   "scale": self.scale, "spans_m": spans,
                                   "features": "dino" if getattr(features, "is_dino", False)
                                   else "stand-in"}
        if self._note:
            details["why_stand_in"] = self._note
        return Ranking.from_scores(self.method_name(features), scores, label=label,
                                   details=details)
