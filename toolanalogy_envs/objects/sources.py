"""The tasks' source tools (the tools the robot's skills were written for) and test variants.

Each builder returns a part-based :class:`~toolanalogy_envs.Tool` (see
:mod:`toolanalogy_envs.assembly`), so the semantic editor can change it part by part.
Variants (role ``"variant"``) are counterfactual tools that the physics tests use.
"""

from __future__ import annotations

from toolanalogy_envs.assembly import Assembly, BowlShell, Box, Capsule, Cylinder, Part  # noqa: F401
from toolanalogy_envs.objects.registry import register_tool  # noqa: F401
from toolanalogy_envs.tool import Tool  # noqa: F401

# --- pull: hockey_stick and variants (owned by the pull task) -------------------------------

_STICK_MASS = 0.33  # [kg] the toy hockey stick of the paper
_STICK_SHAFT = (0.42, 0.012)  # [m] shaft length and radius (a 2.4 cm round shaft)
_STICK_BLADE = (0.20, 0.012, 0.04)  # [m] blade length, thickness, height (standing on edge)
_STICK_BLADE_YAW = 1.92  # [rad] blade direction from the shaft's axis (110 deg: hooked back)
_STICK_GRASP_FROM_END = 0.05  # [m] grasp keypoint's distance from the shaft's free end


def hockey_stick_assembly(
    shaft_length: float = _STICK_SHAFT[0],
    shaft_radius: float = _STICK_SHAFT[1],
    blade_length: float = _STICK_BLADE[0],
    blade_thickness: float = _STICK_BLADE[1],
    blade_height: float = _STICK_BLADE[2],
    blade_yaw: float = _STICK_BLADE_YAW,
    grasp_from_end: float = _STICK_GRASP_FROM_END,
) -> Assembly:
    """The hockey stick's part tree, in its resting pose (tool frame z up, x along the shaft).

    The shaft is a round rod from the tool origin (its free end) along +x. The blade is a plate
    standing on its long edge, attached at the shaft's far end and turned about z by
    ``blade_yaw`` towards +y (pi/2 would be an L; larger values hook it back towards the grasp
    end, so a pulled puck slides into the heel instead of off the tip). Blade and shaft
    undersides are level, so the stick lies flat on both.

    Keypoints: ``grasp`` on the shaft axis, ``grasp_from_end`` from the free end; ``contact`` at
    the middle of the blade face that looks back along the shaft (the face that meets the puck).

    Args:
        shaft_length: Shaft length [m].
        shaft_radius: Shaft radius [m]; the gripper opens to 8 cm, so radii above 0.04 m
            cannot be grasped.
        blade_length: Blade length [m].
        blade_thickness: Blade thickness [m].
        blade_height: Blade height [m].
        blade_yaw: Blade direction relative to the shaft axis, about z [rad].
        grasp_from_end: Grasp keypoint's distance from the shaft's free end [m].
    """
    shaft = Part("shaft", Cylinder(radius=shaft_radius, length=shaft_length))
    blade = Part("blade", Box((blade_length, blade_thickness, blade_height)), parent="shaft",
                 anchor=(1.0, 0.0, 0.0), rpy=(0.0, 0.0, blade_yaw),
                 offset=(0.0, 0.0, blade_height / 2 - shaft_radius))
    return Assembly([shaft, blade], {"grasp": ("shaft", (grasp_from_end / shaft_length, 0.0, 0.0)),
                                     "contact": ("blade", (0.5, 1.0, 0.0))})


@register_tool("hockey_stick", tasks=("pull",), role="source")
def hockey_stick() -> Tool:
    """A toy hockey stick: a 42 cm shaft (2.4 cm thick) and a 20 cm hooked blade, 0.33 kg.

    Parts ``shaft`` (Cylinder) and ``blade`` (Box 20 x 1.2 x 4 cm, turned 110 deg from the
    shaft); keypoints ``grasp`` on the shaft 5 cm from its free end and ``contact`` on the
    blade's inner face. About 0.6 m of stick in all (shaft plus blade).
    """
    return Tool.from_assembly(hockey_stick_assembly(), mass=_STICK_MASS, name="hockey_stick")


@register_tool("pull_short_shaft_stick", tasks=("pull",), role="variant")
def pull_short_shaft_stick() -> Tool:
    """Test variant: the hockey stick with a 10 cm shaft, too short to reach behind the puck."""
    return Tool.from_assembly(hockey_stick_assembly(shaft_length=0.10), mass=_STICK_MASS,
                              name="pull_short_shaft_stick")


@register_tool("pull_straight_rod", tasks=("pull",), role="variant")
def pull_straight_rod() -> Tool:
    """Test variant: a straight 2.4 cm rod as long as the whole stick (62 cm), no blade, 0.33 kg."""
    length = _STICK_SHAFT[0] + _STICK_BLADE[0]
    rod = Part("shaft", Cylinder(radius=_STICK_SHAFT[1], length=length))
    assembly = Assembly([rod], {"grasp": ("shaft", (_STICK_GRASP_FROM_END / length, 0.0, 0.0)),
                                "contact": ("shaft", (1.0, 0.0, 0.0))})
    return Tool.from_assembly(assembly, mass=_STICK_MASS, name="pull_straight_rod")


@register_tool("pull_thick_handle_stick", tasks=("pull",), role="variant")
def pull_thick_handle_stick() -> Tool:
    """Test variant: the hockey stick with a 10 cm thick shaft, wider than the 8 cm gripper."""
    return Tool.from_assembly(hockey_stick_assembly(shaft_radius=0.05), mass=_STICK_MASS,
                              name="pull_thick_handle_stick")


@register_tool("pull_heavy_stick", tasks=("pull",), role="variant")
def pull_heavy_stick() -> Tool:
    """Test variant: the hockey stick's geometry at 6 kg (a steel replica)."""
    return hockey_stick().with_mass(6.0).with_name("pull_heavy_stick")


# --- scoop: wooden_spoon and variants (owned by the scoop task) ------------------------------

_SPOON_MASS = 0.05  # [kg] a beech-wood cooking spoon of this size
_SPOON_HANDLE = (0.18, 0.02, 0.012)  # [m] handle length, width (across the fingers), thickness
_SPOON_HEAD = (0.075, 0.05, 0.018, 0.004)  # [m] head length, width, bowl depth, shell thickness


def _spoon_assembly(handle: Part, head_length: float, head_width: float, depth: float,
                    thickness: float, grasp: float = 0.35) -> Assembly:
    """A handle with a bowl-shaped head at its far end, built in its resting pose.

    The handle is pitched up towards the head by the angle that puts the handle's free end and
    the underside of the head on the same plane, so the tool rests on both with its frame's z
    up (the tool frame convention) and does not rock when the env drops it on the table.

    Args:
        handle: The root part, named ``handle``, extending along +x (its shape's local frame).
        head_length, head_width, depth, thickness: :class:`BowlShell` dimensions [m].
        grasp: Where along the handle the ``grasp`` keypoint sits, as a fraction of its length.
    """
    import math

    length, _, half_z = handle.shape.half_widths
    drop = depth + thickness  # [m] head underside below the handle axis when level
    pitch = 0.0
    for _ in range(30):  # fixed point of sin(a) * length + cos(a) * half_z = drop
        pitch = math.asin(min(1.0, max(-1.0, (drop - math.cos(pitch) * half_z) / length)))
    root = Part(handle.name, handle.shape, None, rpy=(0.0, -pitch, 0.0))
    # 4 x 4 convex slabs keep the head's curvature and cost less per candy contact (and per
    # compile) than the default 6 x 6; the spoon scoops the same number of candies with both.
    head = Part("head", BowlShell(head_length, head_width, depth, thickness, cells=4), "handle",
                anchor=(1.0, 0.0, 0.0), rpy=(0.0, pitch, 0.0))
    return Assembly([root, head], {"grasp": ("handle", (grasp, 0.0, 0.0)),
                                   "contact": ("head", (1.0, 0.0, 0.0))})


@register_tool("wooden_spoon", tasks=("scoop",), role="source")
def wooden_spoon() -> Tool:
    """A wooden cooking spoon: an 18 cm flat handle and a 7.5 x 5 cm head 1.8 cm deep, 50 g.

    Parts ``handle`` (a box 2 cm across the fingers, 1.2 cm thick) and ``head`` (a
    :class:`BowlShell`); keypoints ``grasp`` on the handle, 6.3 cm from its end, and ``contact``
    at the head's tip. About 0.25 m long overall.
    """
    handle = Part("handle", Box(_SPOON_HANDLE))
    return Tool.from_assembly(_spoon_assembly(handle, *_SPOON_HEAD), mass=_SPOON_MASS,
                              name="wooden_spoon", friction=0.8)


@register_tool("scoop_flat_rod", tasks=("scoop",), role="variant")
def scoop_flat_rod() -> Tool:
    """Test variant: a plain 1.6 cm wooden rod as long as the spoon (no head at all), 50 g."""
    rod = Part("handle", Cylinder(radius=0.008, length=0.255))
    assembly = Assembly([rod], {"grasp": ("handle", (0.25, 0.0, 0.0)),
                                "contact": ("handle", (1.0, 0.0, 0.0))})
    return Tool.from_assembly(assembly, mass=_SPOON_MASS, name="scoop_flat_rod", friction=0.8)


@register_tool("scoop_flat_scraper", tasks=("scoop",), role="variant")
def scoop_flat_scraper() -> Tool:
    """Test variant: the wooden spoon with a flat head (BowlShell depth 0), same outline, 50 g."""
    handle = Part("handle", Box(_SPOON_HANDLE))
    length, width, _, thickness = _SPOON_HEAD
    return Tool.from_assembly(_spoon_assembly(handle, length, width, 0.0, thickness),
                              mass=_SPOON_MASS, name="scoop_flat_scraper", friction=0.8)


@register_tool("scoop_thick_handle_spoon", tasks=("scoop",), role="variant")
def scoop_thick_handle_spoon() -> Tool:
    """Test variant: the wooden spoon with a 9 cm wide, 3 cm thick handle (the gripper opens
    8 cm), 50 g."""
    handle = Part("handle", Box((_SPOON_HANDLE[0], 0.09, 0.03)))
    return Tool.from_assembly(_spoon_assembly(handle, *_SPOON_HEAD), mass=_SPOON_MASS,
                              name="scoop_thick_handle_spoon", friction=0.8)


@register_tool("scoop_heavy_spoon", tasks=("scoop",), role="variant")
def scoop_heavy_spoon() -> Tool:
    """Test variant: the wooden spoon's geometry at 5 kg, beyond the Panda wrist's 12 N m."""
    return wooden_spoon().with_mass(5.0).with_name("scoop_heavy_spoon")

# --- reach: step_box and variants (owned by the reach task) ----------------------------------

_STEP_BOX_SIZE = (0.40, 0.40, 0.20)  # [m] depth (x, towards the shelf), width (y), height (z)
_STEP_BOX_MASS = 3.0  # [kg] a moulded-plastic aerobic step / step stool of this size


def _platform_keypoints(part: str) -> dict[str, tuple[str, tuple[float, float, float]]]:
    """Platform keypoints on a part whose top face is the standing surface.

    ``top`` is the centre of the top face, ``footprint`` the centre of the bottom face;
    ``contact`` (where the robot meets the tool: its feet) is the top centre and ``grasp``
    (where a person or a pusher handles it) the middle of the near face.
    """
    return {"top": (part, (0.5, 0.0, 1.0)), "contact": (part, (0.5, 0.0, 1.0)),
            "footprint": (part, (0.5, 0.0, -1.0)), "grasp": (part, (0.0, 0.0, 0.0))}


def step_box_assembly(depth: float = _STEP_BOX_SIZE[0], width: float = _STEP_BOX_SIZE[1],
                      height: float = _STEP_BOX_SIZE[2]) -> Assembly:
    """A solid box platform, built in its resting pose with its footprint centred on the origin.

    Tool frame: z up, the bottom face at z = 0; x is the depth direction (the env pushes the
    platform along +x towards the shelf), y the width across the gap.

    Parts: ``box`` (one Box). Keypoints: ``top`` (top face centre), ``footprint`` (bottom
    face centre), ``contact`` (= top), ``grasp`` (near face centre).

    Args:
        depth: Extent along x [m].
        width: Extent along y [m] (must be below the gap between the obstacles to fit in).
        height: Extent along z [m]: how far it lifts Spot's front feet.
    """
    box = Part("box", Box((depth, width, height)), offset=(-depth / 2, 0.0, height / 2))
    return Assembly([box], _platform_keypoints("box"))


@register_tool("step_box", tasks=("reach",), role="source")
def step_box() -> Tool:
    """A step box 40 x 40 cm in plan and 20 cm high (the authors' cube), 3 kg.

    Part ``box``; keypoints ``top`` (top face centre), ``footprint`` (bottom face centre),
    ``contact`` (= top, where the feet go) and ``grasp`` (near face centre).
    """
    return Tool.from_assembly(step_box_assembly(), mass=_STEP_BOX_MASS, name="step_box",
                              friction=0.8)


@register_tool("reach_low_box", tasks=("reach",), role="variant")
def reach_low_box() -> Tool:
    """Test variant: the step box only 5 cm high (a doormat-like slab), 3 kg."""
    return Tool.from_assembly(step_box_assembly(height=0.05), mass=_STEP_BOX_MASS,
                              name="reach_low_box", friction=0.8)


@register_tool("reach_wide_box", tasks=("reach",), role="variant")
def reach_wide_box() -> Tool:
    """Test variant: the step box 65 cm wide, more than the 52 cm gap between the obstacles."""
    return Tool.from_assembly(step_box_assembly(width=0.65), mass=_STEP_BOX_MASS,
                              name="reach_wide_box", friction=0.8)


def frustum_assembly(base: float = 0.40, top: float = 0.14, height: float = 0.20) -> Assembly:
    """A square frustum (a pyramid stand with a flat top), footprint centred on the origin.

    Parts: ``stand`` (a convex mesh). Keypoints as for the step box, but ``grasp`` lies in the
    middle of the sloped near face.

    Args:
        base: Side of the square footprint [m].
        top: Side of the square top face [m].
        height: Height [m].
    """
    import numpy as np
    import trimesh

    from toolanalogy_envs.assembly import MeshShape

    b, t = base / 2, top / 2
    corners = [(b, b, 0.0), (b, -b, 0.0), (-b, -b, 0.0), (-b, b, 0.0),
               (t, t, height), (t, -t, height), (-t, -t, height), (-t, t, height)]
    mesh = trimesh.convex.convex_hull(np.array(corners))
    stand = Part("stand", MeshShape(mesh))
    keypoints = _platform_keypoints("stand")
    keypoints["grasp"] = ("stand", ((b - t) / (4 * b), 0.0, 0.0))  # middle of the sloped near face
    return Assembly([stand], keypoints)


@register_tool("reach_small_top_stand", tasks=("reach",), role="variant")
def reach_small_top_stand() -> Tool:
    """Test variant: a 20 cm frustum stand, 40 cm square at its foot but only 14 cm at its top
    (narrower than Spot's 33 cm front stance), 3 kg."""
    return Tool.from_assembly(frustum_assembly(), mass=_STEP_BOX_MASS,
                              name="reach_small_top_stand", friction=0.8)


def pedestal_assembly(top: float = 0.40, top_thickness: float = 0.03, post: float = 0.04,
                      height: float = 0.20) -> Assembly:
    """A pedestal stand: a square top plate on one narrow square post, footprint at the origin.

    Parts: ``post`` (root, a Box standing on the floor) and ``top`` (a Box plate centred on
    the post's top). Keypoints ``top``, ``contact`` (top face centre), ``footprint`` (the
    post's bottom centre) and ``grasp`` (the post's near face).

    Args:
        top: Side of the square top plate [m].
        top_thickness: Plate thickness [m].
        post: Side of the square post [m], i.e. of the footprint.
        height: Overall height [m].
    """
    post_height = height - top_thickness
    post_part = Part("post", Box((post, post, post_height)),
                     offset=(-post / 2, 0.0, post_height / 2))
    top_part = Part("top", Box((top, top, top_thickness)), parent="post", anchor=(0.5, 0.0, 1.0),
                    offset=(-top / 2, 0.0, top_thickness / 2))
    return Assembly([post_part, top_part],
                    {"top": ("top", (0.5, 0.0, 1.0)), "contact": ("top", (0.5, 0.0, 1.0)),
                     "footprint": ("post", (0.5, 0.0, -1.0)), "grasp": ("post", (0.0, 0.0, 0.0))})


@register_tool("reach_tipping_stand", tasks=("reach",), role="variant")
def reach_tipping_stand() -> Tool:
    """Test variant: a narrow-footprint pedestal stand as high as the step box (20 cm): the same
    40 x 40 cm top, but on one 4 x 4 cm post, 3 kg. It stands on its own; Spot's front feet land
    8 cm behind the post's axis and tip it over."""
    return Tool.from_assembly(pedestal_assembly(), mass=_STEP_BOX_MASS,
                              name="reach_tipping_stand", friction=0.8)
