"""The Chamfer classifier: morph the source tool onto an observed object, then check ranges.

Given a single-view point cloud of a novel object, the classifier edits the source tool's
causal geometric features (through the semantic editor's sliders) until the edited tool's
surface best matches the cloud by Chamfer distance, reads each causal feature's physical value
off the fitted tool with ``Feature.measure``, and calls the object suitable only if every
causal value lies inside the working range that causal discovery found. With
``FitConfig(nuisance=True)`` (the pipeline's default) the source tool's non-causal geometric
features are fitted too, so that what the object does differently there (a wider head) is not
absorbed by the causal sliders; their values are never judged. Mass is not visible
in a point cloud: it comes in separately (an estimate in kg, e.g. from lifting the object and
reading joint torques) and is checked against the mass working range.

One module per stage:

* :mod:`.config`: :class:`FitConfig`, every setting of the fit.
* :mod:`.objective`: the visibility-aware Chamfer distance both optimisers minimise, and the
  candidates (edited surfaces) it scores.
* :mod:`.sequential`: the paper's per-feature grid search, multi-started, with a continuous
  refinement (``method="sequential"``).
* :mod:`.fast`: the same kind of search on a lattice precomputed once per classifier
  (``method="fast"``).
* :mod:`.joint`: Gauss-Newton over the pose and the sliders at once, on surface samples that
  move with the edit (``method="joint"``).
* :mod:`.classifier`: :class:`ChamferClassifier`, which fits, measures and hands the values to
  the decision rule (:mod:`toolanalogy_reasoner.classify.decision`).

Fitting starts from a PCA + ICP alignment of the source tool's surface cloud against the
observation, with every sign / quarter-turn ambiguity scored by Chamfer distance, then ICP from
the best starts (:func:`toolanalogy_reasoner.geometry.align`). Table-top objects use the
``"se2z"`` mode (yaw about the vertical and a translation).

Example:
    >>> from toolanalogy_envs import make_tool
    >>> from toolanalogy_reasoner.editing import features_for
    >>> stick = make_tool("hockey_stick")
    >>> clf = ChamferClassifier(stick, features_for(stick),
    ...                         {"shaft_length": (0.3, 0.7), "mass": (0.1, 2.0)})
    >>> result = clf.classify(cloud, camera=camera_xyz, mass=0.4)    # doctest: +SKIP
    >>> result.explanation                                           # doctest: +SKIP
    'suitable: 2 causal features within the working ranges; closest to a tested bound: ...'
"""

from toolanalogy_reasoner.classify.chamfer.classifier import (
    ChamferClassifier,
    Classification,
    FitResult,
)
from toolanalogy_reasoner.classify.chamfer.config import METHODS, FitConfig
from toolanalogy_reasoner.classify.decision import Violation, format_range, format_value
from toolanalogy_reasoner.errors import ClassificationError

__all__ = [
    "METHODS",
    "ChamferClassifier",
    "Classification",
    "ClassificationError",
    "FitConfig",
    "FitResult",
    "Violation",
    "format_range",
    "format_value",
]
