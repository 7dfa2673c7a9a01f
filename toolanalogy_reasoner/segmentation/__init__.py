"""Part segmentation of unlabelled meshes (SAMPart3D's role in the paper).

:func:`segment_mesh` splits one mesh into parts named by role (``shaft``/``blade``,
``handle``/``head``, ``top``, ``legs``, ``walls``, ``floor``, ``body``); :func:`segment_tool`
gives a tool those parts and an approximate part tree, so the editor can edit it.
:func:`segmentation_accuracy` scores the segmenter against tools with known parts.
"""

from toolanalogy_reasoner.segmentation.segmenter import (
    ROLE_CLASSES,
    ObjectScore,
    Segmentation,
    SegmentationError,
    SegmenterConfig,
    ground_truth_classes,
    library_tools,
    role_class,
    score_segmentation,
    score_tool,
    segment_mesh,
    segment_tool,
    segmentation_accuracy,
)

__all__ = [
    "ROLE_CLASSES",
    "ObjectScore",
    "Segmentation",
    "SegmentationError",
    "SegmenterConfig",
    "ground_truth_classes",
    "library_tools",
    "role_class",
    "score_segmentation",
    "score_tool",
    "segment_mesh",
    "segment_tool",
    "segmentation_accuracy",
]
