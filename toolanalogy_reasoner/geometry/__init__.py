"""Point-cloud geometry for the classifier: Chamfer distances, surface sampling, alignment.

* :mod:`~toolanalogy_reasoner.geometry.chamfer`: cloud validation, seeded area-uniform surface
  sampling, the paper's symmetric Chamfer distance, batched scoring of one cloud against many
  (:class:`CloudBatch`), render-free visibility (:func:`visible_mask`,
  :func:`synthetic_view`) and an occlusion test against an observed depth image
  (:class:`DepthVisibility`).
* :mod:`~toolanalogy_reasoner.geometry.pca`: PCA initial alignments with their sign and axis
  ambiguities; :mod:`~toolanalogy_reasoner.geometry.transforms`: rigid transforms and modes.
* :mod:`~toolanalogy_reasoner.geometry.align`: trimmed two-way ICP (point-to-point or
  point-to-plane), free (``"se3"``) or yaw-only for table-top objects (``"se2z"``), and the
  model points a camera can see.
"""

from toolanalogy_reasoner.geometry.align import (
    MODES,
    Alignment,
    align,
    apply_transform,
    icp,
    invert,
    pca_candidates,
    pca_frame,
    rigid_fit,
    rotation_z,
)
from toolanalogy_reasoner.geometry.chamfer import (
    CloudBatch,
    DepthVisibility,
    EmptyCloudError,
    GeometryError,
    NonFiniteCloudError,
    as_cloud,
    batch_chamfer,
    chamfer_distance,
    directed_distances,
    facing_mask,
    facing_weights,
    foreshortened_mask,
    sample_surface,
    subsample,
    surface_samples,
    synthetic_view,
    visible_mask,
    weighted_chamfer,
)
from toolanalogy_reasoner.geometry.surface import FixedSampler, Surface

__all__ = [
    "MODES",
    "Alignment",
    "CloudBatch",
    "DepthVisibility",
    "EmptyCloudError",
    "FixedSampler",
    "GeometryError",
    "NonFiniteCloudError",
    "Surface",
    "align",
    "apply_transform",
    "as_cloud",
    "batch_chamfer",
    "chamfer_distance",
    "directed_distances",
    "facing_mask",
    "facing_weights",
    "foreshortened_mask",
    "icp",
    "invert",
    "pca_candidates",
    "pca_frame",
    "rigid_fit",
    "rotation_z",
    "sample_surface",
    "surface_samples",
    "subsample",
    "synthetic_view",
    "visible_mask",
    "weighted_chamfer",
]
