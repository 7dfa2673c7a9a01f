"""The offline feature suggester: candidates from the part tree, ranked by a documented prior.

No model is involved and the result is a pure function of the task and the tool's part tree,
so it is deterministic and every :class:`~toolanalogy_reasoner.suggest.base.Suggestion` it
makes is stamped ``"offline"``.

Candidates
----------
Every part of the tool's :class:`~toolanalogy_envs.Assembly` proposes the features the editor
can vary on it, grouped in *families*:

=================  =============================================  ==========================
family             feature                                        editor operation
=================  =============================================  ==========================
grasp_length       length of the part carrying the grasp keypoint scale_length
grasp_section      its cross-section (the gripper closes across   scale_cross_section
                   it, so both dimensions matter together)
work_length        length of every other part (blade, head)       scale_length
work_section       cross-section of other round parts             scale_cross_section
work_thickness     thinner cross-section side of other flat       scale_thickness
                   parts (a blade, a bowl's wall)
work_width         wider cross-section side of other flat parts   scale_width
joint_angle        angle between every part and its parent        rotate
head_concavity     depth of a bowl-shaped (concave) head          bowl_depth
footprint_width    the whole object's side-to-side extent         footprint_width
footprint_depth    its front-to-back extent                       footprint_depth
height             its height                                     height
top_area           area of its upward-facing top                  top_area
center_of_mass     height of its centre of mass (single box)      center_of_mass
mass               the total mass                                 mass
=================  =============================================  ==========================

For the stick tasks (pull, scoop) the per-part families are proposed; for the platform task
(reach) the whole-object families are, plus the per-part ones when the platform has more
than one part (a one-part box's length and width *are* its footprint).

Names
-----
Features of the paper's source tools get the paper's names (:data:`PAPER_NAMES`): for pull
``shaft_length, shaft_diameter, blade_length, blade_shaft_angle, blade_thickness,
blade_width, mass``; for scoop ``handle_length, handle_cross_section_thickness,
handle_to_head_angle, head_bowl_curvature, head_length, head_width, mass``; for reach
``footprint_width, footprint_depth, overall_height, top_surface_area, center_of_mass, mass``.
Other tools get generic names (``<part>_length``, ``<part>_cross_section``,
``<part>_thickness``, ``<part>_width``, ``<parent>_to_<part>_angle``, ``<part>_bowl_depth``,
``overall_height``, ...), the same ones the editor gives features built from requests.

The prior
---------
Each family has a relevance weight in [0, 1] per task (:data:`PRIORS`), read from how the
task's skill uses the tool; candidates are ranked by weight, then by name. In short:

* **pull**: the held part's length first (it sets how far beyond the arm's reach the contact
  point gets), then the angle between the parts (the hook must face the puck to catch it),
  then the mass (the arm lifts and carries the tool in a pinch grasp), then the hook's
  length (how wide it sweeps), the handle's cross-section (the gripper must close across
  it), the hook's width (its height must cover the puck's edge) and thickness.
* **scoop**: the head's concavity first (it must hold candy when lifted), then the head's
  width and length (how much it carries, whether it fits the bowl), the head-to-handle
  angle (how the head meets the pile when tilted down), the handle's length (reaching into
  the bowl from above), its cross-section (the grasp), the mass, and the head's wall.
* **reach**: the height first (how far it lifts Spot, and whether Spot can step up), then
  the footprint width (it must fit the gap between the obstacles and hold the feet), the
  footprint depth, the top area (room to stand), the mass (whether it stays put under
  Spot) and the centre of mass (tipping).

The prior encodes what the controller description implies, not what simulation found; it
is the hypothesis that causal discovery then tests. By default every candidate the editor
can realise is kept (``top_k=None``), because discovery tests each of them and a missed
feature cannot be recovered later; pass ``top_k`` to keep only the best ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from toolanalogy_reasoner.suggest.base import (
    CandidateFeature,
    EditRequest,
    FeatureSuggester,
    SuggestError,
    Suggestion,
    check_editable,
    resolve_tool,
    suggest_task,
)

__all__ = ["FAMILY_OPERATIONS", "PAPER_NAMES", "PRIORS", "OfflineSuggester"]

#: Family -> editor operation.
FAMILY_OPERATIONS: dict[str, str] = {
    "grasp_length": "scale_length", "grasp_section": "scale_cross_section",
    "work_length": "scale_length", "work_section": "scale_cross_section",
    "work_thickness": "scale_thickness", "work_width": "scale_width",
    "joint_angle": "rotate", "head_concavity": "bowl_depth",
    "footprint_width": "footprint_width", "footprint_depth": "footprint_depth",
    "height": "height", "top_area": "top_area", "center_of_mass": "center_of_mass",
    "mass": "mass",
}

#: Task -> family -> relevance weight in [0, 1] (see the module docstring for the reasons).
PRIORS: dict[str, dict[str, float]] = {
    "pull": {"grasp_length": 1.00, "joint_angle": 0.95, "mass": 0.90, "work_length": 0.80,
             "grasp_section": 0.70, "work_width": 0.60, "work_section": 0.55,
             "work_thickness": 0.50, "head_concavity": 0.30},
    "scoop": {"head_concavity": 1.00, "work_width": 0.90, "work_length": 0.85,
              "joint_angle": 0.80, "grasp_length": 0.75, "grasp_section": 0.70, "mass": 0.65,
              "work_section": 0.50, "work_thickness": 0.40},
    "reach": {"height": 1.00, "footprint_width": 0.90, "footprint_depth": 0.85,
              "top_area": 0.80, "mass": 0.70, "center_of_mass": 0.60, "grasp_length": 0.40,
              "work_length": 0.40, "grasp_section": 0.35, "work_section": 0.35,
              "work_width": 0.35, "work_thickness": 0.30, "joint_angle": 0.30,
              "head_concavity": 0.10},
}

#: Why each family may matter, per task: the rationale of the edit requests.
_RATIONALE: dict[str, dict[str, str]] = {
    "pull": {
        "grasp_length": "the held part's length sets how far past the arm's reach the contact "
                        "point can be placed behind the puck",
        "joint_angle": "the hook must face the puck to catch it while the tool is drawn back",
        "mass": "the arm must lift and carry the tool in a pinch grasp without it slipping or "
                "overloading the joints",
        "work_length": "the hook's length sets how wide it sweeps and whether the puck is "
                       "caught",
        "grasp_section": "the gripper closes across the handle, so it must fit the fingers "
                         "and be held firmly",
        "work_width": "the hook's height must cover the puck's edge so the puck does not "
                      "slide under or over it",
        "work_section": "the working part's thickness changes how it meets the puck",
        "work_thickness": "a thin hook may flex or slip past the puck; a thick one may not "
                          "fit behind it",
        "head_concavity": "a hollow head may cradle the puck",
    },
    "scoop": {
        "head_concavity": "the head must be hollow enough to keep candy on it when lifted",
        "work_width": "the head's width sets how much candy it takes and whether it fits the "
                      "bowl",
        "work_length": "the head's length sets how much candy it takes and whether it fits "
                       "the bowl",
        "joint_angle": "the head-to-handle angle sets how the head meets the pile when the "
                       "tool is tilted down",
        "grasp_length": "the handle must reach into the bowl from above without the hand "
                        "hitting the rim",
        "grasp_section": "the gripper closes across the handle, so it must fit the fingers",
        "mass": "the arm must hold and tilt the tool without it turning in the grasp",
        "work_section": "the working part's girth sets how it enters the pile",
        "work_thickness": "the head's wall thickness changes how it cuts into the pile",
    },
    "reach": {
        "height": "the height sets how far Spot is lifted towards the shelf and whether it "
                  "can step up",
        "footprint_width": "the base must fit the gap between the obstacles and still hold "
                           "Spot's feet",
        "footprint_depth": "the front feet must land on the top; depth also resists tipping",
        "top_area": "Spot needs room on the top surface to stand",
        "mass": "a light object may slide or tip when Spot steps on it",
        "center_of_mass": "a high centre of mass makes the object tip more easily",
        "grasp_length": "a part's size changes the standing surface or the stance",
        "work_length": "a part's size changes the standing surface or the stance",
        "grasp_section": "a part's girth changes how stable the object stands",
        "work_section": "a part's girth changes how stable the object stands",
        "work_width": "a part's width changes the standing surface",
        "work_thickness": "a thin part may give way under Spot",
        "joint_angle": "tilted parts change the standing surface",
        "head_concavity": "a hollow top is a poor step",
    },
}

#: (source tool, part, operation) -> the paper's feature name; ``mass`` has part None.
PAPER_NAMES: dict[tuple[str, str | None, str], str] = {
    ("hockey_stick", "shaft", "scale_length"): "shaft_length",
    ("hockey_stick", "shaft", "scale_cross_section"): "shaft_diameter",
    ("hockey_stick", "blade", "scale_length"): "blade_length",
    ("hockey_stick", "blade", "rotate"): "blade_shaft_angle",
    ("hockey_stick", "blade", "scale_thickness"): "blade_thickness",
    ("hockey_stick", "blade", "scale_width"): "blade_width",
    ("wooden_spoon", "handle", "scale_length"): "handle_length",
    ("wooden_spoon", "handle", "scale_cross_section"): "handle_cross_section_thickness",
    ("wooden_spoon", "head", "rotate"): "handle_to_head_angle",
    ("wooden_spoon", "head", "bowl_depth"): "head_bowl_curvature",
    ("wooden_spoon", "head", "scale_length"): "head_length",
    ("wooden_spoon", "head", "scale_width"): "head_width",
    ("step_box", "box", "footprint_width"): "footprint_width",
    ("step_box", "box", "footprint_depth"): "footprint_depth",
    ("step_box", "box", "height"): "overall_height",
    ("step_box", "box", "top_area"): "top_surface_area",
    ("step_box", "box", "center_of_mass"): "center_of_mass",
}

_WHOLE_NAMES = {"footprint_width": "footprint_width", "footprint_depth": "footprint_depth",
                "height": "overall_height", "top_area": "top_surface_area",
                "center_of_mass": "center_of_mass", "mass": "mass"}
_PART_SUFFIX = {"scale_length": "length", "scale_cross_section": "cross_section",
                "scale_thickness": "thickness", "scale_width": "width",
                "bowl_depth": "bowl_depth"}
_PLATFORM_TASKS = ("reach",)


def _shape_kind(shape: Any) -> str:
    return type(shape).__name__


def _feature_name(tool_name: str, assembly: Any, part: str | None, operation: str) -> str:
    base = tool_name.split("[", 1)[0]
    if (base, part, operation) in PAPER_NAMES:
        return PAPER_NAMES[(base, part, operation)]
    if operation in _WHOLE_NAMES:
        return _WHOLE_NAMES[operation]
    if operation == "rotate":
        return f"{assembly.parts[part].parent}_to_{part}_angle"
    return f"{part}_{_PART_SUFFIX[operation]}"


def _part_families(assembly: Any, grasp_part: str) -> list[tuple[str, str]]:
    """``(family, part)`` pairs the parts propose, in part-tree order."""
    out: list[tuple[str, str]] = []
    for name, node in assembly.parts.items():
        kind = _shape_kind(node.shape)
        held = name == grasp_part
        if kind in ("Box", "Cylinder", "Capsule", "BowlShell", "MeshShape"):
            out.append(("grasp_length" if held else "work_length", name))
        if held and kind != "BowlShell":
            out.append(("grasp_section", name))
        elif kind in ("Cylinder", "Capsule", "Sphere"):
            out.append(("work_section", name))
        elif kind in ("Box", "MeshShape", "BowlShell"):
            out += [("work_thickness", name), ("work_width", name)]
        if kind == "BowlShell":
            out.append(("head_concavity", name))
        if node.parent is not None:
            out.append(("joint_angle", name))
    return out


def _platform_families(assembly: Any) -> list[tuple[str, str]]:
    """Whole-object families, each on the part that should carry the edit."""
    root = assembly.root
    top_part = assembly.keypoints.get("top", assembly.keypoints.get("contact", (root,)))[0]
    out = [("footprint_width", top_part), ("footprint_depth", top_part), ("height", root),
           ("top_area", top_part)]
    if len(assembly.parts) == 1 and _shape_kind(assembly.parts[root].shape) == "Box":
        out.append(("center_of_mass", root))
    return out


class OfflineSuggester(FeatureSuggester):
    """Deterministic feature suggestions from the part tree and a per-task prior.

    See the module docstring for the candidates, names and prior.

    Args:
        top_k: Number of features to select; None (default) selects every candidate the
            editor can realise, ranked.
        priors: Override of :data:`PRIORS` (task -> family -> weight).
        check_edits: Ask the editor whether each candidate can be realised (candidates it
            refuses are ranked but never selected).
    """

    def __init__(self, top_k: int | None = None, *,
                 priors: Mapping[str, Mapping[str, float]] | None = None,
                 check_edits: bool = True) -> None:
        if top_k is not None and (isinstance(top_k, bool) or not isinstance(top_k, int)
                                  or top_k < 1):
            raise SuggestError(f"top_k must be a positive integer or None (all editable "
                               f"candidates), got {top_k!r}")
        self.top_k = top_k
        self.priors = {t: dict(w) for t, w in (priors or PRIORS).items()}
        self.check_edits = check_edits

    @property
    def name(self) -> str:
        return "offline"

    def suggest(self, task: str, source_tool: Any = None, image: bytes | None = None
                ) -> Suggestion:
        """Rank the part tree's candidate features for ``task`` (``image`` is ignored).

        Raises:
            SuggestError: Unknown task, or a tool without a part tree.
        """
        task = suggest_task(task).name
        tool = resolve_tool(source_tool, task)
        assembly = tool.assembly
        if assembly is None:
            raise SuggestError(f"tool {tool.name!r} has no part tree; the offline suggester "
                               "proposes features from parts: build the tool with "
                               "Tool.from_assembly or segment its mesh first")
        weights = self.priors.get(task)
        if weights is None:
            raise SuggestError(f"no prior for task {task!r}; priors exist for "
                               f"{', '.join(self.priors)}")
        grasp_part = assembly.keypoints.get("grasp", (assembly.root,))[0]
        pairs: list[tuple[str, str | None]] = []
        if task in _PLATFORM_TASKS:
            pairs += _platform_families(assembly)
            if len(assembly.parts) > 1:
                pairs += _part_families(assembly, grasp_part)
        else:
            pairs += _part_families(assembly, grasp_part)
        pairs.append(("mass", None))

        rows = []
        seen: set[str] = set()
        for family, part in pairs:
            operation = FAMILY_OPERATIONS[family]
            name = _feature_name(tool.name, assembly, part, operation)
            if name in seen:
                continue
            seen.add(name)
            kind = "physical" if operation in ("mass", "center_of_mass") else "geometric"
            rows.append((-float(weights.get(family, 0.0)), name, family, part, operation, kind))
        rows.sort(key=lambda r: (r[0], r[1]))

        candidates, requests, notes = [], [], []
        rationales = _RATIONALE.get(task, {})
        for rank, (neg_w, name, family, part, operation, kind) in enumerate(rows, start=1):
            candidates.append(CandidateFeature(name=name, rank=rank, kind=kind, score=-neg_w,
                                               part=part, operation=operation, family=family))
            editable, problem = (check_editable(tool, name, part, operation)
                                 if self.check_edits else (None, None))
            requests.append(EditRequest(feature=name, part=part, operation=operation,
                                        rationale=rationales.get(family, family),
                                        editable=editable, problem=problem))
        usable = [r for r in requests if r.editable is not False]
        refused = [r.feature for r in requests if r.editable is False]
        if refused:
            notes.append(f"the editor cannot realise {', '.join(refused)} on {tool.name}; "
                         "they are ranked but not selected")
        if any(r.editable is None for r in requests) and self.check_edits:
            notes.append("the editor could not be imported, so editability was not checked")
        selected = usable if self.top_k is None else usable[:self.top_k]
        return Suggestion(task=task, source_tool=tool.name, suggester=self.name,
                          candidates=tuple(candidates), final=tuple(r.feature for r in selected),
                          edit_requests=tuple(selected), raw_replies=(), uses_model=False,
                          notes=tuple(notes))
