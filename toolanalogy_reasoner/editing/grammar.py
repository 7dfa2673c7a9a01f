"""The edit grammar: which operations exist, what each changes, which shapes take it.

Grammar (``operation``: what it changes; shapes that support it; what ``measure`` returns):

==================  ===========================================  =====================  =====
operation           changes                                      shapes                 unit
==================  ===========================================  =====================  =====
scale_length        the part's length along its local x          Box Cylinder Capsule   m
                                                                 BowlShell MeshShape
scale_cross_section both cross-section dimensions, uniformly     Box Cylinder Capsule   m
                    (measure: the smaller one, a diameter for    Sphere MeshShape
                    a round part)
scale_thickness     the smaller cross-section dimension (a       Box Cylinder Capsule   m
                    bowl's wall)                                 BowlShell MeshShape
scale_width         the larger cross-section dimension           Box Cylinder Capsule   m
                                                                 BowlShell MeshShape
rotate              the interior angle between the part's axis   any part with a parent rad
                    and its parent's (pi = in line), about the
                    attachment point
bowl_depth          a head's bowl depth, rim to bottom           BowlShell              m
footprint_width     y extent of the tool's base (lowest 2 cm)    Box MeshShape          m
footprint_depth     x extent of the tool's base (lowest 2 cm)    Box MeshShape          m
height              the tool's extent along tool z               Box MeshShape          m
top_area            x extent times y extent of the topmost 5 mm  Box MeshShape          m^2
center_of_mass      the centre of mass's height above the floor  Box (no children,      m
                    (the box becomes a closed shell of plates    vertical local z)
                    whose floor and lid thicknesses move mass)
mass                the total mass, applied in the simulator     (whole tool)           kg
==================  ===========================================  =====================  =====
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from toolanalogy_envs.assembly import (
    BowlShell,
    Box,
    Capsule,
    Cylinder,
    MeshShape,
    Shape,
    Sphere,
)
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.errors import ReasonerError

__all__ = ["GEOMETRIC_OPERATIONS", "OPERATIONS", "PHYSICAL_OPERATIONS", "Constraints", "EditError",
           "check_operation", "check_slider", "supported_operations"]


class EditError(ReasonerError, ValueError):
    """An edit cannot be realised: a bad slider, feature, part, operation or value.

    The message names the problem and the valid choices.
    """


#: Operation name -> (unit, kind). ``kind`` is ``"geometric"`` or ``"physical"``.
OPERATIONS: dict[str, tuple[str, str]] = {
    "scale_length": ("m", "geometric"),
    "scale_cross_section": ("m", "geometric"),
    "scale_thickness": ("m", "geometric"),
    "scale_width": ("m", "geometric"),
    "rotate": ("rad", "geometric"),
    "bowl_depth": ("m", "geometric"),
    "footprint_width": ("m", "geometric"),
    "footprint_depth": ("m", "geometric"),
    "height": ("m", "geometric"),
    "top_area": ("m^2", "geometric"),
    "center_of_mass": ("m", "physical"),
    "mass": ("kg", "physical"),
}


GEOMETRIC_OPERATIONS = tuple(k for k, (_, kind) in OPERATIONS.items() if kind == "geometric")


PHYSICAL_OPERATIONS = tuple(k for k, (_, kind) in OPERATIONS.items() if kind == "physical")


_WHOLE_TOOL = ("footprint_width", "footprint_depth", "height", "top_area")


_TOOL_AXIS = {"footprint_width": 1, "footprint_depth": 0, "height": 2}


# Which operations each shape supports (the grammar's type rules).
_SUPPORTS: dict[type, tuple[str, ...]] = {
    Box: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width",
          "footprint_width", "footprint_depth", "height", "top_area", "center_of_mass"),
    Cylinder: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width"),
    Capsule: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width"),
    Sphere: ("scale_cross_section",),
    BowlShell: ("scale_length", "scale_thickness", "scale_width", "bowl_depth"),
    MeshShape: ("scale_length", "scale_cross_section", "scale_thickness", "scale_width",
                "footprint_width", "footprint_depth", "height", "top_area"),
}


def supported_operations(shape: Shape, has_parent: bool) -> tuple[str, ...]:
    """Operations a part with this shape supports (``rotate`` needs a parent; mass always)."""
    ops = _SUPPORTS.get(type(shape), ())
    return (*ops, *(("rotate",) if has_parent else ()), "mass")


@dataclasses.dataclass(frozen=True)
class Constraints:
    """Relations an edit keeps, set per source tool by its program table.

    Attributes:
        level: ``(child, parent)`` pairs: after every edit the child is moved along the tool's
            z so that its lowest point is level with the parent's lowest point (the hockey
            stick's blade stays on the table when the shaft gets thicker).
        keep_floor: After every edit, move the whole tool along z so its lowest point stays
            where it was in the edited tool (a taller box grows upwards).
        keep_centre: After every edit, move the whole tool in x and y so the centre of its
            bounding box in plan stays where it was (a deeper box grows both ways).
    """

    level: tuple[tuple[str, str], ...] = ()
    keep_floor: bool = False
    keep_centre: bool = False

    def merge(self, other: Constraints) -> Constraints:
        """The union of two constraint sets."""
        level = tuple(dict.fromkeys((*self.level, *other.level)))
        return Constraints(level, self.keep_floor or other.keep_floor,
                           self.keep_centre or other.keep_centre)


def check_slider(name: str, slider: object) -> float:
    """The slider as a float, or EditError if it is not a finite number in [-1, 1]."""
    if isinstance(slider, bool) or not isinstance(slider, (int, float, np.floating, np.integer)):
        raise EditError(f"feature {name!r}: slider must be a number in [-1, 1], got {slider!r}")
    s = float(slider)
    if not math.isfinite(s):
        raise EditError(f"feature {name!r}: slider {slider!r} is not finite; pass a number in "
                        "[-1, 1] (-1 -> range low end, 0 -> source value, +1 -> high end)")
    if not -1.0 <= s <= 1.0:
        raise EditError(f"feature {name!r}: slider {s:g} is outside [-1, 1]; sliders map -1 to "
                        "the low end of the feature's range and +1 to its high end")
    return s


def check_operation(tool: Tool, operation: str, part: str | None) -> None:
    """Raise EditError unless ``tool`` has ``part`` and the part's shape supports ``operation``."""
    if operation not in OPERATIONS:
        raise EditError(f"unknown edit operation {operation!r}; valid operations are: "
                        f"{', '.join(OPERATIONS)}")
    if operation == "mass":
        return
    if tool.assembly is None:
        raise EditError(f"tool {tool.name!r} has no part tree, so {operation!r} cannot be edited;"
                        " segment the mesh first (toolanalogy_reasoner.segmentation.segment_tool)"
                        " or build the tool with Tool.from_assembly")
    parts = tool.assembly.parts
    if part is None or part not in parts:
        raise EditError(f"tool {tool.name!r} has no part {part!r}; its parts are: "
                        f"{', '.join(parts)}")
    has_parent = parts[part].parent is not None
    shape = parts[part].shape
    valid = supported_operations(shape, has_parent)
    if operation not in valid:
        why = " (it has no parent to rotate about)" if operation == "rotate" else ""
        raise EditError(f"part {part!r} of {tool.name!r} is a {type(shape).__name__}, which "
                        f"cannot do {operation!r}{why}; operations it supports: "
                        f"{', '.join(valid)}")
    if operation in _WHOLE_TOOL or operation == "center_of_mass":
        rot = tool.assembly.world_transforms()[part][:3, :3]
        if not np.allclose(np.abs(rot), np.round(np.abs(rot)), atol=1e-6):
            raise EditError(f"{operation!r} needs part {part!r} to be aligned with the tool axes "
                            "(rotated by multiples of 90 deg); it is not")
    if operation in _WHOLE_TOOL and f"{part}_lid" in parts:
        raise EditError(f"part {part!r} of {tool.name!r} was split into plates by a "
                        f"center_of_mass edit; apply {operation!r} to the unedited tool "
                        "(edit() applies the centre of mass last for you)")
    if operation == "center_of_mass":
        rot = tool.assembly.world_transforms()[part][:3, :3]
        if abs(rot[2, 2]) < 0.99 or tool.assembly.children(part):
            raise EditError(f"'center_of_mass' needs a Box part whose local z is vertical and "
                            f"that has no children; {part!r} is not one")

