"""The semantic part editor (ParSEL's role): named edit programs on a tool's parts.

A :class:`Feature` edits one part (or the whole tool) along a documented physical range with a
slider in [-1, 1], and measures its value back from the edited geometry. Edits propagate
through the part tree: children stay attached and keypoints ride with their parts.

* :func:`features_for` gives a source tool's features under the paper's names;
* :func:`edit` applies several features at once;
* :func:`feature_from_request` turns a suggester's request into a feature, and
  :func:`editability_report` counts the requests the editor must refuse;
* :func:`contact_gaps` checks that parts still touch their parents.

Modules: :mod:`.grammar` (the operations and the shapes that take them), :mod:`.measure`
(values read back from geometry), :mod:`.realise` (an operation on a part tree),
:mod:`.features` (:class:`Feature` and the edit pipeline), :mod:`.programs` (the source tools'
feature tables and request parsing), :mod:`.editor` (the entry points above).
"""

from toolanalogy_reasoner.editing.editor import (
    EditabilityReport,
    contact_gaps,
    edit,
    editability_report,
    feature_from_request,
    feature_table,
    features_for,
    generic_features,
)
from toolanalogy_reasoner.editing.features import (
    GEOMETRIC_OPERATIONS,
    OPERATIONS,
    PHYSICAL_OPERATIONS,
    Constraints,
    EditError,
    Feature,
    apply_features,
    edited_mesh,
    part_frames,
)
from toolanalogy_reasoner.editing.programs import (
    EDIT_SYNONYMS,
    SOURCE_PROGRAMS,
    FeatureSpec,
    ToolProgram,
    parse_request,
)

__all__ = [
    "EDIT_SYNONYMS",
    "GEOMETRIC_OPERATIONS",
    "OPERATIONS",
    "PHYSICAL_OPERATIONS",
    "SOURCE_PROGRAMS",
    "Constraints",
    "EditError",
    "EditabilityReport",
    "Feature",
    "FeatureSpec",
    "ToolProgram",
    "apply_features",
    "edited_mesh",
    "contact_gaps",
    "edit",
    "editability_report",
    "feature_from_request",
    "feature_table",
    "features_for",
    "generic_features",
    "parse_request",
    "part_frames",
]
