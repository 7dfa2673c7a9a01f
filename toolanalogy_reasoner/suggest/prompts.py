"""Prompts of the VLM feature suggester and of the VLM boundary classifier (our own wording).

They carry the information the paper's prompts carry, written afresh:

* **Suggester, instruction prompt** (:func:`suggester_instructions`): the goal (numeric tool
  properties that decide success or failure, to be tested in simulation with edited copies of
  the source tool); the two kinds of property (shape, and mass as the only physical one the
  simulator edits); what makes a good generic feature (numeric, defined for any object, not
  redundant, not a combination of others); the editor's grammar, operation by operation,
  with the names the editor really accepts (read from
  :data:`toolanalogy_reasoner.editing.OPERATIONS`); how many candidates and final features to
  give; and the JSON to return.
* **Suggester, user prompt** (:func:`suggester_user_prompt`): the task and robot, how the
  keypoint controller works (grasp and contact keypoints, the skill's phases), the source
  tool's part tree as JSON (``tool.assembly.to_json()``, each part annotated with the
  operations the editor supports on it and the keypoints it carries), and a pointer to the
  attached image.
* **Boundary classifier** (:func:`boundary_instructions`): the colour code of the three point
  clouds (blue = smallest working tool, green = candidate, red = largest working tool), what
  each causal feature means, the rule (suitable only if every feature is within range), and
  the JSON to return.

The JSON formats are checked strictly by :data:`SUGGESTION_SCHEMA` and
:func:`boundary_schema`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "EDITOR_OPERATIONS",
    "FEATURE_DESCRIPTIONS",
    "OPERATION_DESCRIPTIONS",
    "TASK_PROMPTS",
    "TaskPrompt",
    "boundary_instructions",
    "boundary_schema",
    "boundary_user_parts",
    "editor_grammar",
    "part_tree_json",
    "suggestion_schema",
    "suggester_instructions",
    "suggester_user_prompt",
]

#: What each editor operation does, in words for the model. The keys mirror the editor's
#: grammar (``toolanalogy_reasoner.editing.OPERATIONS``); a test checks that they agree.
OPERATION_DESCRIPTIONS: dict[str, str] = {
    "scale_length": "stretch or shrink one part along its long axis; parts attached to its "
                    "far end move with it and stay attached",
    "scale_cross_section": "grow or shrink both cross-section dimensions of one part together "
                           "(the diameter of a round part)",
    "scale_thickness": "change only the thinner cross-section dimension of one part (the wall "
                       "of a bowl-shaped head)",
    "scale_width": "change only the wider cross-section dimension of one part",
    "rotate": "change the angle between a part's axis and its parent part's axis, turning it "
              "about the joint between them (180 degrees means the two are in line)",
    "bowl_depth": "make a bowl-shaped head deeper or shallower, measured from rim to bottom "
                  "(0 is flat)",
    "footprint_width": "the whole tool's side-to-side extent (tool y axis)",
    "footprint_depth": "the whole tool's front-to-back extent (tool x axis)",
    "height": "the whole tool's vertical extent (tool z axis)",
    "top_area": "the area of the tool's upward-facing top surface; width and depth scale "
                "together",
    "center_of_mass": "the height of the centre of mass above the floor, moved by shifting "
                      "material between the bottom and the top of a box-shaped tool while its "
                      "outside stays the same",
    "mass": "the tool's total mass, changed in the simulator without changing the shape",
}

#: Fallback copy of the grammar's operation names and units, used only if the editor cannot
#: be imported; normally the names come from the editor itself (:data:`EDITOR_OPERATIONS`).
_FALLBACK_UNITS: dict[str, str] = {
    "scale_length": "m", "scale_cross_section": "m", "scale_thickness": "m", "scale_width": "m",
    "rotate": "rad", "bowl_depth": "m", "footprint_width": "m", "footprint_depth": "m",
    "height": "m", "top_area": "m^2", "center_of_mass": "m", "mass": "kg",
}


def _editor_operations() -> dict[str, str]:
    """``{operation: unit}`` from the editor's grammar (the fallback copy if it is missing)."""
    try:
        from toolanalogy_reasoner.editing.grammar import OPERATIONS
    except ImportError:
        return dict(_FALLBACK_UNITS)
    return {name: unit for name, (unit, _kind) in OPERATIONS.items()}


#: ``{operation: unit}`` of the editor's grammar, read from the editor at import time.
EDITOR_OPERATIONS: dict[str, str] = _editor_operations()

#: What the features of the paper's source tools mean, for the boundary classifier's prompt.
FEATURE_DESCRIPTIONS: dict[str, str] = {
    "shaft_length": "how long the shaft (the long part that is held) is",
    "shaft_diameter": "how thick the shaft is across",
    "blade_length": "how long the blade (the hook at the shaft's end) is",
    "blade_shaft_angle": "the bend between blade and shaft at the heel",
    "blade_thickness": "how thin the blade is, its smallest dimension",
    "blade_width": "how tall the blade stands on its edge",
    "handle_length": "how long the handle is",
    "handle_cross_section_thickness": "how thick the handle is across",
    "handle_to_head_angle": "how far the head is bent out of the handle's line",
    "head_bowl_curvature": "how deep the hollow of the head is, rim to bottom",
    "head_length": "how long the head is along the tool",
    "head_width": "how wide the head is, side to side",
    "footprint_width": "how wide the base is, side to side",
    "footprint_depth": "how deep the base is, front to back",
    "overall_height": "how tall the object stands, floor to top",
    "top_surface_area": "how much flat room the top offers to stand on",
    "center_of_mass": "how high the centre of mass sits above the floor",
    "mass": "how heavy the object is",
}


class TaskPrompt:
    """The task-specific words of the suggester's user prompt.

    Attributes:
        robot: The robot, e.g. "a Franka Emika Panda arm".
        goal: What the robot must achieve, one or two sentences.
        tool_role: How the source tool appears in the image.
        controller: How the keypoint skill uses the tool, phase by phase.
        keypoints: ``{keypoint name: what it marks}``.
        kind: ``"tool"`` or ``"platform"`` (the noun used for the object).
    """

    def __init__(self, robot: str, goal: str, tool_role: str, controller: str,
                 keypoints: Mapping[str, str], kind: str = "tool") -> None:
        self.robot = robot
        self.goal = goal
        self.tool_role = tool_role
        self.controller = controller
        self.keypoints = dict(keypoints)
        self.kind = kind


#: The three tasks, described in our own words from the envs and skills of this project.
TASK_PROMPTS: dict[str, TaskPrompt] = {
    "pull": TaskPrompt(
        robot="a Franka Emika Panda arm with a parallel-jaw gripper, mounted at a table",
        goal="A puck lies on the table farther away than the arm can reach. The robot must "
             "use a tool to drag the puck back until it is within reach.",
        tool_role="The image shows the scene with the source tool (a hockey stick) lying on "
                  "the table.",
        controller="The skill works from two keypoints on the tool. The gripper picks the tool "
                   "up from above at the grasp keypoint and lifts it. The arm then carries "
                   "the tool out and sets it down so that the contact keypoint ends up just "
                   "behind the puck, on the side away from the robot. Finally the arm draws "
                   "the tool straight back towards its base, so the part around the contact "
                   "keypoint sweeps the puck along with it.",
        keypoints={"grasp": "where the gripper holds the tool",
                   "contact": "the point placed behind the puck to drag it"},
    ),
    "scoop": TaskPrompt(
        robot="a Franka Emika Panda arm with a parallel-jaw gripper, mounted at a table",
        goal="A bowl on the table holds small candies. The robot must use a tool to lift "
             "candies out of the bowl.",
        tool_role="The image shows the scene with the source tool (a wooden spoon) lying on "
                  "the table next to the bowl.",
        controller="The skill works from two keypoints on the tool. The gripper picks the tool "
                   "up from above at the grasp keypoint and carries it over the bowl. It then "
                   "tilts the tool so that the contact keypoint points down, lowers it into the "
                   "bowl until the end with the contact keypoint meets the candies, goes a "
                   "little deeper, and lifts the tool out again while tilting it back to "
                   "level. The task succeeds if candies are still on the tool once it is "
                   "above the bowl's rim.",
        keypoints={"grasp": "where the gripper holds the tool",
                   "contact": "the end that is dipped into the candies"},
    ),
    "reach": TaskPrompt(
        robot="a Boston Dynamics Spot quadruped with an arm",
        goal="A bottle stands on a high shelf, higher than Spot's arm can reach from the "
             "floor. The object is pushed along the floor into a gap between two obstacles "
             "at the foot of the shelf; Spot must climb onto it to reach the bottle.",
        tool_role="The image shows the scene with the source platform (a box) on the floor in "
                  "front of the shelf.",
        controller="The skill walks Spot forward to the shelf and steps its front legs up onto "
                   "the object's top surface. Standing there, Spot raises its arm towards the "
                   "bottle and closes its gripper around it. The task succeeds if the "
                   "gripper reaches the bottle while Spot stays upright with its front feet on "
                   "the object.",
        keypoints={"top": "centre of the top surface Spot steps on",
                   "contact": "where Spot's front feet go (the centre of the top)",
                   "footprint": "centre of the object's base",
                   "grasp": "middle of the near side, where the object is pushed from"},
        kind="platform",
    ),
}


# ----------------------------------------------------------------------------- suggester
def editor_grammar(operations: Mapping[str, str] | None = None) -> str:
    """The editor's operations as a bulleted list ``- name [unit]: what it does``."""
    ops = EDITOR_OPERATIONS if operations is None else operations
    lines = []
    for name, unit in ops.items():
        what = OPERATION_DESCRIPTIONS.get(name, "an edit operation of the shape editor")
        lines.append(f"- {name} [{unit}]: {what}")
    return "\n".join(lines)


def _supported(tool: Any, part: str) -> list[str] | None:
    """Operations the editor accepts on ``part`` of ``tool`` (None if there is no editor).

    The shape's grammar rules (:func:`~toolanalogy_reasoner.editing.grammar.supported_operations`)
    filtered by the editor's own check on this tool (whole-tool extents need a part aligned
    with the tool axes, a centre-of-mass edit a single box). ``mass`` is left out: it
    applies to the whole tool (part null).
    """
    try:
        from toolanalogy_reasoner.editing.grammar import (
            EditError,
            check_operation,
            supported_operations,
        )
    except ImportError:
        return None
    node = tool.assembly.parts[part]
    out = []
    for operation in supported_operations(node.shape, node.parent is not None):
        if operation == "mass":
            continue
        try:
            check_operation(tool, operation, part)
        except EditError:
            continue
        out.append(operation)
    return out


def part_tree_json(tool: Any) -> list[dict[str, Any]]:
    """The tool's part tree as JSON nodes, each with its editable operations and keypoints.

    Each node is ``tool.assembly.to_json()``'s ``{name, shape, params, parent, children}``
    plus ``operations`` (what the editor accepts on that part of this tool; ``mass`` is not
    listed, it applies to the whole tool) and ``keypoints`` (the keypoints anchored on it).

    Raises:
        ValueError: The tool has no part tree.
    """
    assembly = getattr(tool, "assembly", None)
    if assembly is None:
        raise ValueError(f"tool {getattr(tool, 'name', tool)!r} has no part tree (assembly); "
                         "the suggester needs one: build it with Tool.from_assembly or segment "
                         "the mesh first")
    nodes = assembly.to_json()
    on_part: dict[str, list[str]] = {}
    for key, (part, _anchor) in assembly.keypoints.items():
        on_part.setdefault(part, []).append(key)
    for node in nodes:
        ops = _supported(tool, node["name"])
        if ops is not None:
            node["operations"] = ops
        node["keypoints"] = sorted(on_part.get(node["name"], []))
    return nodes


def suggester_instructions(n_candidates: int = 12, n_final: int = 6,
                           operations: Mapping[str, str] | None = None) -> str:
    """The suggester's instruction (system/developer) prompt.

    Args:
        n_candidates: How many candidate features to ask for.
        n_final: How many of them to keep as the final, ranked selection.
        operations: ``{operation: unit}`` of the editor's grammar; default the editor's own.
    """
    example = {
        "candidate_features": [
            {"name": "first_feature_name", "kind": "geometric",
             "why": "one sentence on how it helps or hurts the task"},
            {"name": "mass", "kind": "physical", "why": "..."},
        ],
        "final_features": ["most_decisive_feature", "second_feature"],
        "shape_edit_requests": [
            {"feature": "most_decisive_feature", "part": "a part name from the tree",
             "operation": "one operation from the grammar",
             "rationale": "what to change on that part and why it tests the feature"},
        ],
    }
    return f"""\
You advise a robot that has to pick substitute tools for a task it already knows how to do \
with one particular object, the source tool. The robot will test your advice in a physics \
simulator: it edits copies of the source tool along each property you name, runs its skill \
with every copy, and keeps the properties whose changes really turn success into failure. \
It later uses those properties to judge objects it has never seen.

Your job: look at the image of the task (the source tool is in it), read how the robot's skill \
uses the tool, and name numeric properties of the tool that plausibly decide whether the task \
succeeds, meaning that making them larger or smaller would help or hurt the robot.

Two kinds of property can be simulated:
- physical: only the total mass can be changed in the simulator at present (no friction, no \
inertia edits);
- geometric: properties of the shape.

Good properties are real-valued numbers that can be measured on any object, not only on the \
source tool: prefer "length of the part that is held" to a name that only fits one object. \
Avoid near-duplicates, and avoid properties that follow from others you already listed (no \
aspect ratio next to a length and a width). Only propose properties that the shape editor \
below can produce on the source tool's parts, and that could be estimated on another object \
from its 3D shape.

The shape editor acts on the parts of the source tool listed in the user message. It knows \
these operations (name [unit]: effect):
{editor_grammar(operations)}

Steps:
1. Think of exactly {n_candidates} distinct candidate properties. Use snake_case names.
2. Order them by how likely each one is to decide between success and failure, and copy the best \
{n_final} into a final list, most decisive first.
3. For every final property write one shape edit request for the editor: the part of the \
source tool to edit (a name from the part tree; null for mass), one operation from the \
grammar above, and a short rationale that tells the editor what to vary on that part. Give \
exactly one request per final property, with the same name.

Reply with one JSON object inside a single ```json fenced block, shaped like this example \
(the values are placeholders):
```json
{json.dumps(example, indent=2)}
```
Rules for the JSON: "candidate_features" holds {n_candidates} objects with "name", "kind" \
("geometric" or "physical") and "why"; "final_features" holds {n_final} names taken from the \
candidates, best first, without repeats; "shape_edit_requests" holds one object per final \
feature. After the fenced block you may add a few sentences explaining your choices."""


def suggester_user_prompt(task: str, tool: Any) -> str:
    """The suggester's user prompt for a task and its source tool.

    Args:
        task: ``"pull"``, ``"scoop"`` or ``"reach"``.
        tool: The source :class:`~toolanalogy_envs.Tool` (it needs a part tree).

    Raises:
        KeyError: Unknown task.
        ValueError: The tool has no part tree.
    """
    if task not in TASK_PROMPTS:
        raise KeyError(f"no prompt for task {task!r}; tasks: {', '.join(TASK_PROMPTS)}")
    tp = TASK_PROMPTS[task]
    tree = json.dumps(part_tree_json(tool), indent=1)
    keypoints = "\n".join(f"- {name}: {what}" for name, what in tp.keypoints.items()
                          if name in getattr(tool, "keypoints", tp.keypoints))
    return f"""\
Task: help {tp.robot}. {tp.goal}
{tp.tool_role} The source {tp.kind} is called "{tool.name}" and has a mass of \
{float(tool.mass):.3g} kg.

How the robot's skill works: {tp.controller}

Keypoints on the source {tp.kind}:
{keypoints}

The part tree of the source {tp.kind}, which is what the shape editor can edit. Sizes are in \
metres; "operations" lists the editor operations each part accepts (mass is edited on the \
whole {tp.kind}, with part null), and "keypoints" the keypoints attached to it:
```json
{tree}
```"""


def suggestion_schema(n_candidates: int = 12, n_final: int = 6) -> dict[str, Any]:
    """Schema of one suggester reply (see :mod:`~toolanalogy_reasoner.vlm.json_extract`).

    Candidates: between ``n_final`` and ``n_candidates`` objects with a non-empty ``name``,
    ``kind`` in {geometric, physical} and ``why``; final: 1 to ``n_final`` distinct names;
    edit requests: objects with ``feature``, ``part`` (string or null), ``operation`` and
    ``rationale``. Extra keys are allowed; missing or mistyped ones are not.
    """
    text = {"type": "string", "min_length": 1}
    return {
        "type": "object",
        "required": ["candidate_features", "final_features", "shape_edit_requests"],
        "properties": {
            "candidate_features": {
                "type": "array", "min_items": n_final, "max_items": n_candidates,
                "items": {"type": "object", "required": ["name", "kind", "why"],
                          "properties": {"name": text,
                                         "kind": {"type": "string",
                                                  "enum": ["geometric", "physical"]},
                                         "why": {"type": "string"}}},
            },
            "final_features": {"type": "array", "min_items": 1, "max_items": n_final,
                               "unique": True, "items": text},
            "shape_edit_requests": {
                "type": "array", "min_items": 1,
                "items": {"type": "object",
                          "required": ["feature", "part", "operation", "rationale"],
                          "properties": {"feature": text, "part": {"type": ["string", "null"]},
                                         "operation": text, "rationale": {"type": "string"}}},
            },
        },
    }


# ----------------------------------------------------------------------------- boundary
def _describe(feature: str) -> str:
    return FEATURE_DESCRIPTIONS.get(feature, feature.replace("_", " "))


def boundary_instructions(task: str | None, features: Sequence[str],
                          ranges: Mapping[str, tuple[float, float, str]] | None = None) -> str:
    """The boundary classifier's instruction prompt.

    Args:
        task: ``"pull"``, ``"scoop"``, ``"reach"`` or None (a generic wording).
        features: The causal features, one image each.
        ranges: Optional ``{feature: (lo, hi, unit)}`` working ranges found in simulation,
            quoted to the model as numbers.
    """
    kind = TASK_PROMPTS[task].kind if task in TASK_PROMPTS else "tool"
    goal = TASK_PROMPTS[task].goal if task in TASK_PROMPTS else "The robot has a task to do."
    lines = []
    for f in features:
        line = f"- {f}: {_describe(f)}"
        if ranges and f in ranges:
            lo, hi, unit = ranges[f]
            if unit == "rad":  # people and models read angles in degrees
                lo, hi, unit = math.degrees(lo), math.degrees(hi), "degrees"
            line += f" (worked in simulation from {lo:.4g} to {hi:.4g} {unit})"
        lines.append(line)
    # A consistent placeholder: the first feature within range, a second one (if any) not.
    shown = list(features[:2])
    example = {"feature_judgements": {f: {"within_range": i == 0, "reason": "short reason"}
                                      for i, f in enumerate(shown)},
               "overall_suitable": len(shown) == 1, "explanation": "short overall reason"}
    return f"""\
You help a robot decide whether an object it has never used can replace its {kind}. {goal}
Experiments in simulation with edited copies of the source {kind} found the features below to \
decide success, each within a range of values that worked:
{chr(10).join(lines)}

For each feature you get one image with three point clouds, drawn at the same scale, each \
centred in its own panel and seen from the same viewpoint:
- LEFT, BLUE: the working {kind} with the smallest value of that feature;
- MIDDLE, GREEN: the candidate object;
- RIGHT, RED: the working {kind} with the largest value of that feature.
Decide from the geometry whether the green object's value of the feature lies between the \
blue one's and the red one's (limits included). Look at the feature each image is about, \
not at overall similarity. The candidate is suitable only if every feature lies within its \
range.

Reply with one JSON object inside a single ```json fenced block, with one entry per feature \
listed above (exactly these names), shaped like this example:
```json
{json.dumps(example, indent=2)}
```
"within_range" and "overall_suitable" are true or false; "reason" and "explanation" are \
short texts."""


def boundary_user_parts(features: Sequence[str], images: Sequence[bytes]) -> list[str | bytes]:
    """The user message: a caption before each feature's image (text and PNG parts in order)."""
    parts: list[str | bytes] = [f"There are {len(features)} images, one per feature."]
    for i, (feature, png) in enumerate(zip(features, images, strict=True)):
        parts.append(f"Image {i + 1}: feature {feature} ({_describe(feature)}).")
        parts.append(png)
    return parts


def boundary_schema(features: Sequence[str]) -> dict[str, Any]:
    """Schema of one boundary-classifier vote: every feature judged, no others."""
    judgement = {"type": "object", "required": ["within_range", "reason"],
                 "properties": {"within_range": {"type": "boolean"},
                                "reason": {"type": "string"}}}
    return {
        "type": "object",
        "required": ["feature_judgements", "overall_suitable", "explanation"],
        "properties": {
            "feature_judgements": {"type": "object", "required": list(features),
                                   "properties": {f: judgement for f in features},
                                   "additional": False},
            "overall_suitable": {"type": "boolean"},
            "explanation": {"type": "string"},
        },
    }
