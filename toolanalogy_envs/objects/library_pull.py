"""The pull task's candidate objects (the paper's seven): crowbars, canes, sticks and a rod.

Every object is a part tree of exact primitives (cylinders, capsules, boxes, spheres) in its
resting pose on a table: z up, x along the stick from its grasp end (the tool origin) to its
working end. Hooks, crooks and heads bend towards +y in the table plane, like the hockey
stick's blade, and their undersides are level with the shaft's, so each object lies flat.

Keypoints: ``grasp`` on the shaft axis, 10 cm from the grasp end; ``contact`` on the surface
that meets the puck when the object is pulled back: the inside of a hook or crook at its apex,
the back face of a head, or the far tip of a straight stick.

Ground truth (``tool.metadata["ground_truth"]``) gives the hockey stick's seven features, as
defined in :data:`toolanalogy_envs.objects._builders.FEATURE_NOTES`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from toolanalogy_envs.assembly import Sphere
from toolanalogy_envs.objects._builders import (
    Arc,
    PartBuilder,
    angle_between,
    finish_tool,
    frame_from_axes,
    yaw_matrix,
)
from toolanalogy_envs.objects.registry import register_tool
from toolanalogy_envs.tool import Tool

__all__ = [
    "BentStick",
    "black_iron_crowbar",
    "blue_iron_crowbar",
    "curtain_rod",
    "curtain_rod_parts",
    "selfie_stick",
    "shepherd_cane",
    "shepherd_cane_parts",
    "walking_cane",
    "yoga_stick",
]

_GRASP_FROM_END = 0.10  # [m] grasp keypoint's distance from the grasp-end tip
_X = np.array([1.0, 0.0, 0.0])


@dataclasses.dataclass
class BentStick:
    """A stick-like object under construction, with the geometry its ground truth needs.

    Attributes:
        builder: Its parts and keypoints.
        bend: Where the shaft ends and the blade (hook, crook, head) begins (3,) [m]; the far
            end of the stick for a straight one.
        tip: The blade's far end on its centre line (3,) [m]; equal to ``bend`` when straight.
        blade_length: Centre-line length of the blade [m] (0 when straight).
        blade_thickness: Blade cross-section in the table plane [m] (0 when straight).
        blade_width: Blade cross-section along z [m] (0 when straight).
        shaft_diameter: Shaft diameter at the grasp keypoint [m].
        crook: The bent tube, if the blade is one.
        blade_parts: Names of the parts that form the blade.
    """

    builder: PartBuilder
    bend: np.ndarray
    tip: np.ndarray
    blade_length: float
    blade_thickness: float
    blade_width: float
    shaft_diameter: float
    crook: Arc | None = None
    blade_parts: tuple[str, ...] = ()

    def pull_ground_truth(self) -> dict[str, float]:
        """The hockey stick's features (less mass) for this object; the grasp end is x = 0."""
        straight = self.blade_length == 0.0
        return {
            "shaft_length": float(self.bend[0]),
            "shaft_diameter": self.shaft_diameter,
            "blade_length": self.blade_length,
            "blade_shaft_angle": math.pi if straight else angle_between(-_X, self.tip - self.bend),
            "blade_thickness": self.blade_thickness,
            "blade_width": self.blade_width,
        }


def _crook_stick(*, shaft_radius: float, shaft_length: float, bend_radius: float, sweep: float,
                 segments: int, tail: tuple[tuple[float, float], ...] = (),
                 end_cap: tuple[float, float] | None = None,
                 crook_role: str = "crook") -> BentStick:
    """A round stick whose far end bends into a crook (a cane's handle, a crowbar's gooseneck).

    Args:
        shaft_radius: Radius of the shaft and of the bent tube [m].
        shaft_length: From the grasp-end tip (x = 0) to the start of the bend [m].
        bend_radius: Centre-line radius of the bend [m].
        sweep: Angle the bend turns through [rad].
        segments: Capsules in the bend.
        tail: Straight pieces after the bend, each ``(length [m], turn [rad])``: the turn is
            relative to the previous piece's direction, positive to the left.
        end_cap: ``(length, radius)`` [m] of a cap (a rubber ferrule) on the grasp end, or None.
        crook_role: Role name of the bend's parts.
    """
    b = PartBuilder()
    cap_length = end_cap[0] if end_cap else 0.0
    b.add_rod("shaft", shaft_radius, (cap_length, 0, 0), (shaft_length, 0, 0), role="shaft",
              parent=None)
    if end_cap:
        b.add_rod("ferrule", end_cap[1], (0, 0, 0), (cap_length + 0.005, 0, 0), role="ferrule",
                  parent="shaft")
    bend = np.array([shaft_length, 0.0, 0.0])
    arc = b.add_arc(crook_role, role=crook_role, parent="shaft", start=bend, direction=_X,
                    bend_radius=bend_radius, sweep=sweep, tube_radius=shaft_radius,
                    segments=segments)
    tip, direction, prev, length = arc.end, arc.end_tangent, arc.names[-1], arc.length
    names = list(arc.names)
    for k, (piece, turn) in enumerate(tail):
        direction = yaw_matrix(turn) @ direction
        end = tip + piece * direction
        prev = b.add_rod(f"{crook_role}_tip_{k}" if len(tail) > 1 else f"{crook_role}_tip",
                         shaft_radius, tip, end, role=crook_role, parent=prev, capsule=True)
        names.append(prev)
        tip, length = end, length + piece
    return BentStick(b, bend, tip, length, 2 * shaft_radius, 2 * shaft_radius, 2 * shaft_radius,
                     crook=arc, blade_parts=tuple(names))


def _finish(stick: BentStick, *, name: str, paper_name: str, mass: float, material: str,
            contact: str = "crook_inner", grasp_part: str = "shaft",
            extra: dict | None = None) -> Tool:
    """Add the keypoints and build the tool with the pull ground truth.

    ``grasp`` goes on ``grasp_part``'s axis, :data:`_GRASP_FROM_END` from the grasp end;
    ``contact`` on the inside of the crook's apex, or nowhere (``contact="given"``: the caller
    placed it).
    """
    b = stick.builder
    b.keypoint("grasp", grasp_part, (_GRASP_FROM_END, 0.0, 0.0))
    if contact == "crook_inner":
        assert stick.crook is not None
        part, point = stick.crook.surface_point(_X, inner=True)
        b.keypoint("contact", part, point)
    gt = stick.pull_ground_truth()
    meta = {"blade_parts": list(stick.blade_parts)}
    meta.update(extra or {})
    return finish_tool(b, name=name, task="pull", paper_name=paper_name, mass=mass,
                       material=material, hollow=False, ground_truth=gt, extra=meta)


# ----------------------------------------------------------------------------- crowbars


def _crowbar(*, bar_radius: float, shaft_length: float, chisel: tuple[float, float, float],
             bend_radius: float, sweep: float, claw: tuple[float, float, float]) -> BentStick:
    """A gooseneck wrecking bar lying flat: a flat chisel, a round shaft, a J bend and a claw.

    Args:
        bar_radius: Radius of the (round-approximated hexagonal) bar stock [m].
        shaft_length: From the chisel tip (x = 0) to the start of the bend [m].
        chisel: ``(length, width, thickness)`` [m] of the flat chisel end (lying flat).
        bend_radius: Centre-line radius of the gooseneck [m].
        sweep: Angle the gooseneck turns through [rad].
        claw: ``(length, thickness, height)`` [m] of the forked claw, standing on edge as the
            bar lies on its side; its height exceeds the bar's diameter (the claw is flared).
    """
    b = PartBuilder()
    chisel_length, chisel_width, chisel_thickness = chisel
    b.add_rod("shaft", bar_radius, (chisel_length, 0, 0), (shaft_length, 0, 0), role="shaft",
              parent=None)
    overlap = 0.01  # [m] the chisel runs into the shaft: they are one forged bar
    b.add_box("chisel", (chisel_length + overlap, chisel_width, chisel_thickness), role="chisel",
              parent="shaft",
              center=((chisel_length + overlap) / 2, 0, -bar_radius + chisel_thickness / 2))
    bend = np.array([shaft_length, 0.0, 0.0])
    arc = b.add_arc("gooseneck", role="hook", parent="shaft", start=bend, direction=_X,
                    bend_radius=bend_radius, sweep=sweep, tube_radius=bar_radius, segments=8)
    claw_length, claw_thickness, claw_height = claw
    t = arc.end_tangent
    start = arc.end - t * bar_radius / 2
    center = start + t * claw_length / 2 + np.array([0.0, 0.0, -bar_radius + claw_height / 2])
    b.add_box("claw", claw, role="claw", parent=arc.names[-1], center=center,
              rot=frame_from_axes(t))
    tip = start + t * claw_length
    length = arc.length + claw_length - bar_radius / 2
    return BentStick(b, bend, tip, length, claw_thickness, claw_height, 2 * bar_radius,
                     crook=arc, blade_parts=(*arc.names, "claw"))


@register_tool("blue_iron_crowbar", tasks=("pull",), role="library")
def blue_iron_crowbar() -> Tool:
    """Blue iron crowbar: a 36-inch (0.90 m) gooseneck wrecking bar of 22 mm steel, 3.0 kg.

    A flat 6 cm chisel at the grasp end, a 0.78 m round shaft, a 5 cm-radius J bend through
    170 deg and a 6 cm claw (9 mm thick, 32 mm tall) pointing back at the shaft. Steel of this
    size weighs 2.9-3.2 kg: the paper's example of a tool too heavy for the Panda.
    """
    stick = _crowbar(bar_radius=0.011, shaft_length=0.84, chisel=(0.06, 0.026, 0.008),
                     bend_radius=0.05, sweep=math.radians(170), claw=(0.06, 0.009, 0.032))
    return _finish(stick, name="blue_iron_crowbar", paper_name="blue iron crowbar", mass=3.0,
                   material="steel")


@register_tool("black_iron_crowbar", tasks=("pull",), role="library")
def black_iron_crowbar() -> Tool:
    """Black iron crowbar: a 24-inch (0.60 m) gooseneck wrecking bar of 19 mm steel, 1.5 kg.

    A flat 4.5 cm chisel, a 0.51 m round shaft, a 4 cm-radius J bend through 170 deg and a
    4.5 cm claw (8 mm thick, 26 mm tall).
    """
    stick = _crowbar(bar_radius=0.0095, shaft_length=0.55, chisel=(0.045, 0.022, 0.007),
                     bend_radius=0.04, sweep=math.radians(170), claw=(0.045, 0.008, 0.026))
    return _finish(stick, name="black_iron_crowbar", paper_name="black iron crowbar", mass=1.5,
                   material="steel")


# ----------------------------------------------------------------------------- canes


@register_tool("walking_cane", tasks=("pull",), role="library")
def walking_cane() -> Tool:
    """Walking cane: a 0.91 m ash-wood crook cane, 23 mm thick, with a rubber ferrule, 0.38 kg.

    A 0.85 m shaft (a 3.5 cm ferrule of 27 mm on its grasp end), then a J crook of 5 cm
    centre-line radius through 180 deg and a 5 cm straight tail pointing back at the shaft.
    """
    stick = _crook_stick(shaft_radius=0.0115, shaft_length=0.85, bend_radius=0.05,
                         sweep=math.pi, segments=8, tail=((0.05, 0.0),), end_cap=(0.035, 0.0135))
    return _finish(stick, name="walking_cane", paper_name="walking cane", mass=0.38,
                   material="wood")


def shepherd_cane_parts() -> BentStick:
    """The pink plastic shepherd's crook (a costume cane), shared by the pull and scoop tasks.

    1.0 m tall: a 0.90 m hollow PVC tube 22 mm across with a rubber end cap, a wide crook of
    7.5 cm centre-line radius curling through 200 deg, and a 4 cm tip flared 45 deg outwards.
    Keypoints are left to the caller.
    """
    return _crook_stick(shaft_radius=0.011, shaft_length=0.90, bend_radius=0.075,
                        sweep=math.radians(200), segments=10,
                        tail=((0.04, -math.radians(45)),), end_cap=(0.02, 0.012))


@register_tool("shepherd_cane", tasks=("pull",), role="library")
def shepherd_cane() -> Tool:
    """Shepherd cane: a 1.0 m pink plastic shepherd's crook with a wide 200-deg crook, 0.28 kg."""
    return _finish(shepherd_cane_parts(), name="shepherd_cane", paper_name="shepherd cane",
                   mass=0.28, material="hard_plastic",
                   extra={"same_object_as": "pink_shepherd_cane"})


# ----------------------------------------------------------------------------- sticks, rod


@register_tool("selfie_stick", tasks=("pull",), role="library")
def selfie_stick() -> Tool:
    """Selfie stick, extended: a foam grip, four telescopic sections and a phone clamp, 0.17 kg.

    0.87 m of stick: a 16 cm grip 30 mm thick, aluminium sections of 19, 16, 13 and 10 mm
    (0.71 m), a 3 cm tilt hinge, and a phone clamp (8.5 x 5.5 x 2 cm) folded at 90 deg to the
    stick and lying flat, its underside level with the grip's.
    """
    b = PartBuilder()
    grip_radius = 0.015
    b.add_rod("handle", grip_radius, (0, 0, 0), (0.16, 0, 0), role="handle", parent=None)
    x, prev = 0.16, "handle"
    for k, (length, radius) in enumerate(((0.20, 0.0095), (0.20, 0.008), (0.19, 0.0065),
                                          (0.12, 0.005))):
        prev = b.add_rod(f"shaft_{k}", radius, (x - 0.01, 0, 0), (x + length, 0, 0),
                         role="shaft", parent=prev)
        x += length
    b.add_box("hinge", (0.03, 0.018, 0.018), role="hinge", parent=prev, center=(x + 0.015, 0, 0))
    clamp_length, clamp_thickness, clamp_height = 0.085, 0.055, 0.02
    bend = np.array([x + 0.02, 0.0, 0.0])
    z = -grip_radius + clamp_height / 2
    b.add_box("clamp", (clamp_length, clamp_thickness, clamp_height), role="head",
              parent="hinge", center=bend + np.array([0.0, clamp_length / 2, z]),
              rot=yaw_matrix(math.pi / 2))
    b.keypoint("contact", "clamp", bend + np.array([-clamp_thickness / 2, clamp_length / 2, z]))
    stick = BentStick(b, bend, bend + np.array([0.0, clamp_length, 0.0]), clamp_length,
                      clamp_thickness, clamp_height, 2 * grip_radius, blade_parts=("clamp",))
    return _finish(stick, name="selfie_stick", paper_name="selfie stick", mass=0.17,
                   material="foam", contact="given", grasp_part="handle")


@register_tool("yoga_stick", tasks=("pull",), role="library")
def yoga_stick() -> Tool:
    """Yoga stick: a straight 1.0 m foam-covered aluminium stretching bar, 25 mm, 0.35 kg.

    A 0.97 m bar with a 1.5 cm rubber cap on each end; no hook, so its ``contact`` is the far
    end.
    """
    b = PartBuilder()
    radius, cap = 0.0125, 0.015
    b.add_rod("shaft", radius, (cap, 0, 0), (1.0 - cap, 0, 0), role="shaft", parent=None)
    b.add_rod("cap_grasp_end", radius + 0.0005, (0, 0, 0), (cap + 0.002, 0, 0), role="end_cap",
              parent="shaft")
    b.add_rod("cap_far_end", radius + 0.0005, (1.0 - cap - 0.002, 0, 0), (1.0, 0, 0),
              role="end_cap", parent="shaft")
    b.keypoint("contact", "cap_far_end", (1.0, 0, 0))
    far = np.array([1.0, 0.0, 0.0])
    stick = BentStick(b, far, far, 0.0, 0.0, 0.0, 2 * radius)
    return _finish(stick, name="yoga_stick", paper_name="yoga stick", mass=0.35,
                   material="foam", contact="given")


def curtain_rod_parts() -> tuple[BentStick, float]:
    """The black telescopic curtain rod with ball finials, shared by the pull and scoop tasks.

    1.08 m overall: a 4 cm ball finial, a 0.56 m outer steel tube 19 mm across, a 0.45 m inner
    tube 16 mm across, and a second finial. It rests on its finials. Only ``contact`` (the far
    finial's tip) is placed; the caller adds ``grasp``.

    Returns:
        The stick and its overall length [m].
    """
    b = PartBuilder()
    finial = 0.02  # [m] finial radius
    outer_start, outer_end, inner_end = 0.035, 0.595, 1.045
    b.add_rod("rod_outer", 0.0095, (outer_start, 0, 0), (outer_end, 0, 0), role="shaft",
              parent=None)
    b.add_rod("rod_inner", 0.008, (outer_end - 0.05, 0, 0), (inner_end, 0, 0), role="shaft",
              parent="rod_outer")
    b.add("finial_grasp_end", Sphere(finial), role="finial", parent="rod_outer")
    b.add("finial_far_end", Sphere(finial), role="finial", parent="rod_inner",
          origin=(inner_end - 0.005, 0, 0))
    length = inner_end - 0.005 + 2 * finial
    far = np.array([length, 0.0, 0.0])
    b.keypoint("contact", "finial_far_end", far)
    return BentStick(b, far, far, 0.0, 0.0, 0.0, 0.019), length


@register_tool("curtain_rod", tasks=("pull",), role="library")
def curtain_rod() -> Tool:
    """Curtain rod: a black 1.08 m telescopic steel rod (19/16 mm) with ball finials, 0.45 kg."""
    stick, _ = curtain_rod_parts()
    stick.builder.keypoint("grasp", "rod_outer", (_GRASP_FROM_END, 0.0, 0.0))
    return finish_tool(stick.builder, name="curtain_rod", task="pull", paper_name="curtain rod",
                       mass=0.45, material="steel", hollow=False,
                       ground_truth=stick.pull_ground_truth(),
                       extra={"blade_parts": [], "same_object_as": "black_curtain_rod"})
