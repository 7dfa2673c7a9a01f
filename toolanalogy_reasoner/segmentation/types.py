"""The segmenter's types: its settings, its result, the role names and their classes."""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_envs.assembly import Assembly
from toolanalogy_reasoner.errors import ReasonerError

__all__ = ["ROLE_CLASSES", "Segmentation", "SegmentationError", "SegmenterConfig", "role_class"]


class SegmentationError(ReasonerError, ValueError):
    """A mesh cannot be segmented (empty, degenerate) or a score cannot be computed."""


#: Role name -> role class used to compare segmentations. Unknown roles are their own class.
ROLE_CLASSES: dict[str, str] = {
    **dict.fromkeys(("handle", "shaft", "grip", "stick", "rod", "pole"), "handle"),
    **dict.fromkeys(("head", "blade", "hook", "crook", "claw", "bowl", "scoop", "tip", "clamp"),
                    "head"),
    **dict.fromkeys(("top", "lid", "seat", "deck", "apron", "tabletop"), "top"),
    **dict.fromkeys(("leg", "legs", "foot", "feet", "stretcher"), "legs"),
    **dict.fromkeys(("wall", "walls", "post", "rim", "upper", "side", "rib", "heel",
                     "riser"), "walls"),
    **dict.fromkeys(("floor", "sole", "base", "bottom"), "floor"),
    **dict.fromkeys(("body", "box", "platform", "case"), "body"),
    **dict.fromkeys(("shelf",), "shelf"),
}


def role_class(role: str) -> str:
    """The role class of a part role name, e.g. ``"shaft" -> "handle"``, ``"crook" -> "head"``."""
    key = role.strip().lower().rstrip("0123456789_")
    return ROLE_CLASSES.get(key, key)


@dataclasses.dataclass(frozen=True)
class SegmenterConfig:
    """Parameters of :func:`segment_mesh` (the counterpart of SAMPart3D's granularity).

    Attributes:
        n_points: Surface samples analysed.
        seed: Seed of the surface sampling (the result is deterministic).
        neighbours: k of the k-nearest-neighbour graph.
        n_bins: Slices along the geodesic axis of a stick-like object.
        min_elongation: Geodesic length over the median cross-section radius above which an
            object is treated as stick-like (unless its slices split into pieces, as a
            table's do at its legs).
        bend_tolerance: Centre-line deviation from the handle's line, in handle radii, that
            ends the handle (a bend).
        widen_ratio: Cross-section radius over the handle's that ends the handle (a head).
        min_part_fraction: Smallest share of the surface a part may have; smaller heads are
            merged into the handle.
        slab_coverage: Share of the convex hull (in plan) of a height level's solid material
            that the material must fill for the level to be part of a slab (a top, a floor,
            a shelf, a solid body).
        slab_share: Share of the object's whole plan outline a slab level must fill.
        grid_cells: Plan grid resolution (vertical rays along the longer side).
    """

    n_points: int = 4000
    seed: int = 0
    neighbours: int = 10
    n_bins: int = 80
    min_elongation: float = 12.0
    bend_tolerance: float = 1.5
    widen_ratio: float = 1.45
    min_part_fraction: float = 0.05
    slab_coverage: float = 0.5
    slab_share: float = 0.2
    grid_cells: int = 32


@dataclasses.dataclass(frozen=True, eq=False)
class Segmentation:
    """The result of :func:`segment_mesh`.

    Attributes:
        parts: ``{role name: sub-mesh}`` in the input mesh's frame.
        kind: ``"stick"``, ``"rod"``, ``"platform"``, ``"container"`` or ``"box"``.
        points: Surface samples (n, 3) [m] the analysis used.
        labels: Role name of every sample (n,).
        axis_t: Geodesic distance (n,) [m] of every sample from the handle end (stick-like
            objects), else None.
        boundary_t: Geodesic distance [m] where the head begins, else None.
        assembly: A primitive part tree approximating the object (see :meth:`to_assembly`).
    """

    parts: dict[str, trimesh.Trimesh]
    kind: str
    points: np.ndarray
    labels: np.ndarray
    axis_t: np.ndarray | None = None
    boundary_t: float | None = None
    assembly: Assembly | None = None

    @property
    def roles(self) -> list[str]:
        """Predicted role names."""
        return list(self.parts)

    def classes(self) -> set[str]:
        """Predicted role classes (see :data:`ROLE_CLASSES`)."""
        return {role_class(r) for r in self.parts}

    def label_points(self, points: np.ndarray) -> np.ndarray:
        """Role name (n,) of arbitrary points (n, 3): that of the nearest analysed sample."""
        _, idx = cKDTree(self.points).query(np.asarray(points, dtype=float))
        return self.labels[idx]

