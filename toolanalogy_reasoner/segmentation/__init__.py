"""Part segmentation of unlabelled meshes (SAMPart3D's role in the paper).

:func:`segment_mesh` splits one mesh into parts named by role (``shaft``/``blade``,
``handle``/``head``, ``top``, ``legs``, ``walls``, ``floor``, ``body``); :func:`segment_tool`
gives a tool those parts and an approximate part tree, so the editor can edit it.
:func:`segmentation_accuracy` scores the segmenter against tools with known parts.

Modules: :mod:`.types` (settings, result, role classes), :mod:`.sticks` and :mod:`.platforms`
(the two kinds of object), :mod:`.segmenter` (the entry points and the approximate part tree),
:mod:`.evaluation` (scores against known parts).
"""

from toolanalogy_reasoner.segmentation.evaluation import (
    ObjectScore,
    ground_truth_classes,
    library_tools,
    score_segmentation,
    score_tool,
    segmentation_accuracy,
)
from toolanalogy_reasoner.segmentation.segmenter import segment_mesh, segment_tool
from toolanalogy_reasoner.segmentation.types import (
    ROLE_CLASSES,
    Segmentation,
    SegmentationError,
    SegmenterConfig,
    role_class,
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
