"""The scoop task's candidate objects (the paper's nine): spoons, flat tools, containers, a shoe.

Objects rest in their natural pose on a table, z up. Handled objects run along x from the
handle's free end (the tool origin) to the head, like the wooden spoon; containers (the bowl,
the cup, the egg-bite tray, the shoe) stand upright with their opening up, x from the side the
gripper holds to the side that dips first. Containers are hollow in their collision geometry:
floors and walls are separate thin boxes, or :class:`~toolanalogy_envs.assembly.BowlShell`
slabs, never a solid block.

Keypoints: ``grasp`` on the handle (35-40% along it) or on the near wall's rim; ``contact`` at
the head's tip or the far rim.

Ground truth (``tool.metadata["ground_truth"]``) gives the wooden spoon's seven features, as
defined in :data:`toolanalogy_envs.objects._builders.FEATURE_NOTES`.
"""

from __future__ import annotations

import math

import numpy as np

from toolanalogy_envs.assembly import BowlShell, rpy_to_matrix
from toolanalogy_envs.objects._builders import PartBuilder, angle_between, finish_tool
from toolanalogy_envs.objects.library_pull import curtain_rod_parts, shepherd_cane_parts
from toolanalogy_envs.objects.registry import register_tool
from toolanalogy_envs.tool import Tool

__all__ = [
    "black_curtain_rod",
    "cardboard_bowl",
    "cardboard_egg_bite_tray",
    "metal_serving_spoon",
    "pink_shepherd_cane",
    "plastic_cup",
    "red_scraper",
    "toy_shoe",
    "wooden_spatula",
]


def _no_handle(grasped_thickness: float, depth: float, length: float, width: float) -> dict:
    """Ground truth of a container: no handle, the head is the whole object."""
    return {"handle_length": 0.0, "handle_cross_section_thickness": grasped_thickness,
            "handle_to_head_angle": math.pi, "head_bowl_curvature": depth,
            "head_length": length, "head_width": width}


# ----------------------------------------------------------------------------- sticks


@register_tool("black_curtain_rod", tasks=("scoop",), role="library")
def black_curtain_rod() -> Tool:
    """Black curtain rod: the pull task's 1.08 m telescopic rod (19/16 mm, ball finials), 0.45 kg.

    A rod has no head: its ground truth is a 1.08 m handle and a head of zero size.
    """
    stick, length = curtain_rod_parts()
    stick.builder.keypoint("grasp", "rod_outer", (0.35, 0.0, 0.0))
    gt = {"handle_length": length, "handle_cross_section_thickness": 0.019,
          "handle_to_head_angle": math.pi, "head_bowl_curvature": 0.0, "head_length": 0.0,
          "head_width": 0.0}
    return finish_tool(stick.builder, name="black_curtain_rod", task="scoop",
                       paper_name="black curtain rod", mass=0.45, material="steel", hollow=False,
                       ground_truth=gt, extra={"same_object_as": "curtain_rod"})


@register_tool("pink_shepherd_cane", tasks=("scoop",), role="library")
def pink_shepherd_cane() -> Tool:
    """Pink shepherd cane: the pull task's 1.0 m pink plastic crook (22 mm tube), 0.28 kg.

    Its head is the open crook (no bowl); ``contact`` is the crook's outer apex, the point
    furthest along the cane.
    """
    stick = shepherd_cane_parts()
    b = stick.builder
    b.keypoint("grasp", "shaft", (0.25, 0.0, 0.0))
    assert stick.crook is not None
    part, point = stick.crook.surface_point((1.0, 0.0, 0.0), inner=False)
    b.keypoint("contact", part, point)
    crook = np.vstack([stick.crook.points, stick.tip])  # centre line of the head
    r = stick.shaft_diameter / 2
    head_length = float(point[0] - stick.bend[0])
    head_width = float(crook[:, 1].max() - crook[:, 1].min() + 2 * r)
    gt = {"handle_length": float(stick.bend[0]),
          "handle_cross_section_thickness": stick.shaft_diameter,
          "handle_to_head_angle": angle_between((-1.0, 0.0, 0.0), stick.tip - stick.bend),
          "head_bowl_curvature": 0.0, "head_length": head_length, "head_width": head_width}
    return finish_tool(b, name="pink_shepherd_cane", task="scoop",
                       paper_name="pink shepherd cane", mass=0.28, material="hard_plastic",
                       hollow=False, ground_truth=gt,
                       extra={"same_object_as": "shepherd_cane",
                              "head_parts": list(stick.blade_parts)})


def _flat_tool(*, handle: tuple[float, float, float], head: tuple[float, float, float],
               overlap: float, grasp: float) -> PartBuilder:
    """A straight handle with a flat blade in line, both lying flat with level undersides.

    Args:
        handle: Handle ``(length, width, thickness)`` [m], from x = 0.
        head: Blade ``(length, width, thickness)`` [m], starting where the handle ends.
        overlap: How far the blade runs back into the handle [m].
        grasp: Grasp keypoint's position along the handle, as a fraction of its length.
    """
    b = PartBuilder()
    hl, _, ht = handle
    b.add_box("handle", handle, role="handle", parent=None, center=(hl / 2, 0, ht / 2))
    bl, _, bt = head
    b.add_box("head", (bl + overlap, head[1], bt), role="head", parent="handle",
              center=(hl + (bl - overlap) / 2, 0, bt / 2))
    b.keypoint("grasp", "handle", (grasp * hl, 0.0, ht / 2))
    b.keypoint("contact", "head", (hl + bl, 0.0, bt / 2))
    return b


@register_tool("wooden_spatula", tasks=("scoop",), role="library")
def wooden_spatula() -> Tool:
    """Wooden spatula: a 0.30 m beech spatula, a 20 cm handle and a flat 10 x 6 cm blade, 55 g.

    Handle 2.5 cm wide and 10 mm thick; blade 5 mm thick, in line with the handle.
    """
    b = _flat_tool(handle=(0.20, 0.025, 0.010), head=(0.10, 0.06, 0.005), overlap=0.005,
                   grasp=0.35)
    gt = {"handle_length": 0.20, "handle_cross_section_thickness": 0.010,
          "handle_to_head_angle": math.pi, "head_bowl_curvature": 0.0, "head_length": 0.10,
          "head_width": 0.06}
    return finish_tool(b, name="wooden_spatula", task="scoop", paper_name="wooden spatula",
                       mass=0.055, material="wood", hollow=False, ground_truth=gt)


@register_tool("red_scraper", tasks=("scoop",), role="library")
def red_scraper() -> Tool:
    """Red scraper: a red plastic ice scraper, a 15 cm grip and a flat 11 x 10 cm blade, 90 g.

    Grip 3.2 cm wide, 22 mm thick; the 4 mm polycarbonate blade lies flat, in line with it.
    """
    b = _flat_tool(handle=(0.15, 0.032, 0.022), head=(0.11, 0.10, 0.004), overlap=0.005,
                   grasp=0.4)
    gt = {"handle_length": 0.15, "handle_cross_section_thickness": 0.022,
          "handle_to_head_angle": math.pi, "head_bowl_curvature": 0.0, "head_length": 0.11,
          "head_width": 0.10}
    return finish_tool(b, name="red_scraper", task="scoop", paper_name="red scraper",
                       mass=0.09, material="hard_plastic", hollow=False, ground_truth=gt)


@register_tool("metal_serving_spoon", tasks=("scoop",), role="library")
def metal_serving_spoon() -> Tool:
    """Metal serving spoon: 0.29 m of stainless steel, a 20 cm handle and a 9 x 6.2 cm bowl, 85 g.

    The handle (2.2 cm wide, 3 mm thick) rises from the bowl's rim at the angle that rests its
    end on the table while the bowl (1.6 cm deep, 2 mm shell) sits level on its bottom.
    """
    length, width, thickness = 0.20, 0.022, 0.003
    head = BowlShell(length=0.09, width=0.062, depth=0.016, thickness=0.002)
    drop = head.depth + head.thickness  # [m] head underside below the handle's axis end
    half = thickness / 2
    pitch = 0.0
    for _ in range(40):  # fixed point of sin(p) * length + cos(p) * half = drop
        pitch = math.asin((drop - math.cos(pitch) * half) / length)
    b = PartBuilder()
    rot = rpy_to_matrix((0.0, -pitch, 0.0))
    b.add_box("handle", (length, width, thickness), role="handle", parent=None,
              center=rot @ np.array([length / 2, 0.0, 0.0]), rot=rot)
    end = rot @ np.array([length, 0.0, 0.0])
    b.add("head", head, role="head", parent="handle", origin=end)
    b.keypoint("grasp", "handle", rot @ np.array([0.35 * length, 0.0, 0.0]))
    b.keypoint("contact", "head", end + np.array([head.length, 0.0, 0.0]))
    gt = {"handle_length": length, "handle_cross_section_thickness": thickness,
          "handle_to_head_angle": math.pi - pitch, "head_bowl_curvature": head.depth,
          "head_length": head.length, "head_width": head.width}
    return finish_tool(b, name="metal_serving_spoon", task="scoop",
                       paper_name="metal serving spoon", mass=0.085,
                       material="stainless_steel", hollow=False, ground_truth=gt)


# ----------------------------------------------------------------------------- containers


def _frustum_container(*, bottom_radius: float, top_radius: float, height: float, wall: float,
                       floor: float, staves: int) -> tuple[PartBuilder, list[str], np.ndarray]:
    """An open round container (a cup, a paper bowl): a disc floor and flat wall staves.

    The walls form a truncated cone, outer radius ``bottom_radius`` at z = 0 and
    ``top_radius`` at z = ``height``, approximated by ``staves`` flat boxes ``wall`` thick
    whose edges meet at the rim. The footprint is centred on the origin.

    Returns:
        The builder, the stave names (stave k faces the direction 2 pi k / staves) and the
        up-slope unit vector (3,) of stave 0 for placing points on it.
    """
    b = PartBuilder()
    b.add_rod("floor", bottom_radius - wall / 2, (0, 0, 0), (0, 0, floor), role="floor",
              parent=None)
    mid_bottom, mid_top = bottom_radius - wall / 2, top_radius - wall / 2
    z0 = floor / 2
    rise = height - z0
    slant = math.hypot(mid_top - mid_bottom, rise)
    stave_width = 2 * mid_top * math.tan(math.pi / staves) * 1.02  # edges meet at the rim
    names = []
    up0 = None
    for k in range(staves):
        theta = 2 * math.pi * k / staves
        radial = np.array([math.cos(theta), math.sin(theta), 0.0])
        tangent = np.array([-math.sin(theta), math.cos(theta), 0.0])
        up = ((mid_top - mid_bottom) * radial + np.array([0.0, 0.0, rise])) / slant
        rot = np.column_stack([up, tangent, np.cross(up, tangent)])
        bottom = mid_bottom * radial + np.array([0.0, 0.0, z0])
        names.append(b.add_box(f"wall_{k}", (slant, stave_width, wall), role="wall",
                               parent="floor", center=bottom + up * slant / 2, rot=rot))
        up0 = up if up0 is None else up0
    return b, names, up0  # type: ignore[return-value]


@register_tool("plastic_cup", tasks=("scoop",), role="library")
def plastic_cup() -> Tool:
    """Plastic cup: a reusable tumbler 11 cm tall, 8 cm across the rim and 6 cm at the base, 35 g.

    2 mm walls, 3 mm floor, hollow: 16 wall staves on a disc floor. Held by the rim wall.
    """
    bottom, top, height, wall, floor, n = 0.03, 0.04, 0.11, 0.002, 0.003, 16
    b, walls, _ = _frustum_container(bottom_radius=bottom, top_radius=top, height=height,
                                     wall=wall, floor=floor, staves=n)
    _container_keypoints(b, walls, n, top, bottom, height, wall, floor)
    return finish_tool(b, name="plastic_cup", task="scoop", paper_name="plastic cup", mass=0.035,
                       material="hard_plastic", hollow=True,
                       ground_truth=_no_handle(wall, height - floor, 2 * top, 2 * top))


@register_tool("cardboard_bowl", tasks=("scoop",), role="library")
def cardboard_bowl() -> Tool:
    """Cardboard bowl: a disposable paperboard bowl 15 cm across and 5.5 cm deep, 12 g.

    A flat base 10 cm across; modelled with 2 mm walls (20 staves) and a 2 mm floor; hollow.
    """
    bottom, top, height, wall, floor, n = 0.05, 0.075, 0.055, 0.002, 0.002, 20
    b, walls, _ = _frustum_container(bottom_radius=bottom, top_radius=top, height=height,
                                     wall=wall, floor=floor, staves=n)
    _container_keypoints(b, walls, n, top, bottom, height, wall, floor)
    return finish_tool(b, name="cardboard_bowl", task="scoop", paper_name="cardboard bowl",
                       mass=0.012, material="cardboard", hollow=True,
                       ground_truth=_no_handle(wall, height - floor, 2 * top, 2 * top))


def _container_keypoints(b: PartBuilder, walls: list[str], n: int, top: float, bottom: float,
                         height: float, wall: float, floor: float) -> None:
    """``grasp`` on the -x wall 15% below the rim; ``contact`` on the +x rim's top."""
    mid_top, mid_bottom = top - wall / 2, bottom - wall / 2

    def on_wall(theta: float, z: float) -> np.ndarray:
        radius = mid_bottom + (mid_top - mid_bottom) * (z - floor / 2) / (height - floor / 2)
        return np.array([radius * math.cos(theta), radius * math.sin(theta), z])

    b.keypoint("grasp", walls[n // 2], on_wall(math.pi, 0.85 * height))
    b.keypoint("contact", walls[0], on_wall(0.0, height))


@register_tool("cardboard_egg_bite_tray", tasks=("scoop",), role="library")
def cardboard_egg_bite_tray() -> Tool:
    """Cardboard egg bite tray: a moulded-pulp tray of two 6 x 6 cm cells 3 cm deep, 12 g.

    12.8 x 6.5 cm and 3.25 cm tall with a 1 cm flange round its rim; 2.5 mm pulp walls and
    floor, a divider between the cells. Hollow.
    """
    cell, depth, t, flange = 0.06, 0.03, 0.0025, 0.01
    lx, ly, height = 2 * cell + 3 * t, cell + 2 * t, depth + t
    b = PartBuilder()
    b.add_box("floor", (lx, ly, t), role="floor", parent=None, center=(0, 0, t / 2))
    for side in (-1, 1):
        b.add_box(f"wall_side_{'left' if side > 0 else 'right'}", (lx, t, height), role="wall",
                  parent="floor", center=(0, side * (ly - t) / 2, height / 2))
        b.add_box(f"wall_end_{'far' if side > 0 else 'near'}", (t, ly - 2 * t, height),
                  role="wall", parent="floor", center=(side * (lx - t) / 2, 0, height / 2))
    b.add_box("divider", (t, ly - 2 * t, height), role="wall", parent="floor",
              center=(0, 0, height / 2))
    for side in (-1, 1):
        b.add_box(f"flange_{'left' if side > 0 else 'right'}", (lx + 2 * flange, flange, t),
                  role="rim", parent=f"wall_side_{'left' if side > 0 else 'right'}",
                  center=(0, side * (ly + flange) / 2, height - t / 2))
        b.add_box(f"flange_{'far' if side > 0 else 'near'}", (flange, ly, t), role="rim",
                  parent=f"wall_end_{'far' if side > 0 else 'near'}",
                  center=(side * (lx + flange) / 2, 0, height - t / 2))
    b.keypoint("grasp", "wall_end_near", (-(lx - t) / 2, 0, height))
    b.keypoint("contact", "wall_end_far", ((lx - t) / 2, 0, height))
    return finish_tool(b, name="cardboard_egg_bite_tray", task="scoop",
                       paper_name="cardboard egg bite tray", mass=0.012, material="cardboard",
                       hollow=True, ground_truth=_no_handle(t, depth, lx + 2 * flange,
                                                            ly + 2 * flange))


@register_tool("toy_shoe", tasks=("scoop",), role="library")
def toy_shoe() -> Tool:
    """Toy shoe: a child's toy shoe 15 cm long and 6 cm wide, with an open collar, 60 g.

    A 1 cm rubber sole, a domed toe cap (a 9 cm :class:`BowlShell` turned over, 3.8 cm tall),
    side quarters and a heel counter 3.5 cm tall, all 3 mm thick; the foot opening between the
    heel and the toe cap is about 6 x 5.4 cm. Hollow. Held by the heel counter; the toe dips.
    """
    length, width, sole, t = 0.15, 0.06, 0.01, 0.003
    b = PartBuilder()
    b.add_box("sole", (length, width, sole), role="sole", parent=None,
              center=(length / 2, 0, sole / 2))
    cap = BowlShell(length=0.09, width=width, depth=0.035, thickness=t, cells=4)
    b.add("toe_cap", cap, role="upper", parent="sole", origin=(length - cap.length, 0, sole),
          rot=rpy_to_matrix((math.pi, 0.0, 0.0)))
    for side, label in ((1, "left"), (-1, "right")):
        b.add_box(f"quarter_{label}", (0.11, t, 0.03), role="upper", parent="sole",
                  center=(0.055, side * (width - t) / 2, sole + 0.015))
    counter = 0.035
    b.add_box("heel_counter", (t, width, counter), role="heel", parent="sole",
              center=(t / 2, 0, sole + counter / 2))
    b.keypoint("grasp", "heel_counter", (t / 2, 0, sole + counter))
    b.keypoint("contact", "toe_cap", (length, 0, sole))
    return finish_tool(b, name="toy_shoe", task="scoop", paper_name="toy shoe", mass=0.06,
                       material="rubber", hollow=True,
                       ground_truth=_no_handle(t, counter, length, width))
