"""Scoring a segmentation against a tool's known parts.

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
from collections.abc import Iterable

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_envs.objects import make_tool, tool_entries
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.segmentation.segmenter import segment_mesh
from toolanalogy_reasoner.segmentation.types import (
    ROLE_CLASSES,
    SegmentationError,
    SegmenterConfig,
    role_class,
)

__all__ = ["ObjectScore", "ground_truth_classes", "library_tools", "score_segmentation",
           "score_tool", "segmentation_accuracy"]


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

