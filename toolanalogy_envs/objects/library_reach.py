"""The reach task's candidate platforms (the paper's eight): crates, a basket, a stool, cases,
a coffee table and an aerobic stepper.

Each platform stands on the floor in its natural pose: z up, the tool origin at the centre of
its footprint on the floor, its long side along x (``footprint_depth``) and its short side
along y (``footprint_width``). Containers stand opening up. Hollow objects (the crates, the
basket, the stool, the table, the stepper's open underside) are built from wall, floor, leg
and deck boxes, so their collision geometry is hollow too: a robot foot over a crate's opening
finds nothing until the floor. The gripper cases are closed hard cases and collide as solids.

Keypoints:
    * ``top``: the highest solid point at the middle of the top (a rim's middle for open
      containers).
    * ``contact``: where a foot lowered over the centre of the top lands: the top's centre, or
      the floor's centre inside an open container.
    * ``grasp``: a handle or a side point a hand would hold.

``metadata["top_center"]`` is the centre of the top outline (in mid-air for open containers).
Ground truth (``tool.metadata["ground_truth"]``) gives the step box's six features, measured
from the built object (see :func:`toolanalogy_envs.objects._builders.reach_ground_truth`).
"""

from __future__ import annotations

import numpy as np

from toolanalogy_envs.objects._builders import PartBuilder, finish_tool, frame_from_axes
from toolanalogy_envs.objects.registry import register_tool
from toolanalogy_envs.tool import Tool

__all__ = [
    "aerobic_stepper",
    "black_gripper_case",
    "grey_gripper_case",
    "ikea_coffee_table",
    "large_milk_crate",
    "laundry_basket",
    "small_milk_crate",
    "step_stool",
]


def _finish(b: PartBuilder, *, name: str, paper_name: str, mass: float, material: str,
            hollow: bool, top_center: tuple[float, float, float], extra: dict | None = None
            ) -> Tool:
    meta = {"top_center": [float(v) for v in top_center]}
    meta.update(extra or {})
    return finish_tool(b, name=name, task="reach", paper_name=paper_name, mass=mass,
                       material=material, hollow=hollow, extra=meta)


# ----------------------------------------------------------------------------- crates


def _milk_crate(*, length: float, width: float, height: float, ribs_long: int,
                ribs_short: int) -> PartBuilder:
    """A moulded HDPE milk crate, open on top, with slatted walls and hand holes.

    Four corner posts 3 cm square, a 8 mm floor, and walls 6 mm thick made of a bottom band
    (3 cm), a middle band (2 cm), a top band (5 cm) and vertical ribs between them. The two end
    walls (at +-x) have a 12 x 3.8 cm hand hole in their top band.

    Args:
        length, width, height: Outer extents [m] along x, y and z.
        ribs_long: Vertical ribs in each long (+-y) wall.
        ribs_short: Vertical ribs in each end (+-x) wall.
    """
    t, post, floor = 0.006, 0.03, 0.008
    bottom_band, mid_band, top_band, rib = 0.03, 0.02, 0.05, 0.015
    hole_width, hole_top = 0.12, 0.012  # [m] hand hole width; bar above the hole
    b = PartBuilder()
    b.add_box("floor", (length - 2 * t, width - 2 * t, floor), role="floor", parent=None,
              center=(0, 0, floor / 2))
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add_box(f"corner_post_{'pn'[sx > 0]}x_{'pn'[sy > 0]}y", (post, post, height),
                      role="post", parent="floor",
                      center=(sx * (length - post) / 2, sy * (width - post) / 2, height / 2))

    def wall(prefix: str, span: float, ribs: int, hole: bool, origin, u_axis, v_axis) -> None:
        inner = span / 2 - post  # the wall runs between the posts
        rects = [(-inner, inner, 0.0, bottom_band),
                 (-inner, inner, height / 2 - mid_band / 2, height / 2 + mid_band / 2)]
        for k in range(ribs):
            u = -inner + (k + 1) * 2 * inner / (ribs + 1)
            rects.append((u - rib / 2, u + rib / 2, bottom_band, height - top_band))
        if hole:
            rects += [(-inner, -hole_width / 2, height - top_band, height),
                      (hole_width / 2, inner, height - top_band, height),
                      (-hole_width / 2, hole_width / 2, height - hole_top, height)]
        else:
            rects.append((-inner, inner, height - top_band, height))
        b.panel(prefix, rects, role="wall", parent="floor", origin=origin, u_axis=u_axis,
                v_axis=v_axis, thickness=t)

    up = (0.0, 0.0, 1.0)
    for s, label in ((1, "left"), (-1, "right")):
        wall(f"wall_{label}", length, ribs_long, False, (0, s * (width - t) / 2, 0),
             (1.0, 0.0, 0.0), up)
    for s, label in ((1, "far"), (-1, "near")):
        wall(f"wall_{label}", width, ribs_short, True, (s * (length - t) / 2, 0, 0),
             (0.0, 1.0, 0.0), up)
    # The bar above the near hand hole is the last piece of wall_near.
    b.keypoint("grasp", f"wall_near_{ribs_short + 4}",
               (-(length - t) / 2, 0, height - hole_top / 2))
    b.keypoint("top", "wall_left_" + str(ribs_long + 2), (0, (width - t) / 2, height))
    b.keypoint("contact", "floor", (0, 0, floor))
    return b


@register_tool("small_milk_crate", tasks=("reach",), role="library")
def small_milk_crate() -> Tool:
    """Small milk crate: a square HDPE milk crate, 33 x 33 x 28 cm, open on top, 1.6 kg.

    Slatted walls 6 mm thick between 3 cm corner posts, hand holes in two walls; hollow.
    """
    b = _milk_crate(length=0.33, width=0.33, height=0.28, ribs_long=2, ribs_short=2)
    return _finish(b, name="small_milk_crate", paper_name="small milk crate", mass=1.6,
                   material="hard_plastic", hollow=True, top_center=(0, 0, 0.28),
                   extra={"also_called": "square milk crate"})


@register_tool("large_milk_crate", tasks=("reach",), role="library")
def large_milk_crate() -> Tool:
    """Large milk crate: a rectangular HDPE milk crate, 48 x 33 x 28 cm, open on top, 2.2 kg.

    Slatted walls 6 mm thick between 3 cm corner posts, hand holes in the end walls; hollow.
    """
    b = _milk_crate(length=0.48, width=0.33, height=0.28, ribs_long=3, ribs_short=2)
    return _finish(b, name="large_milk_crate", paper_name="large milk crate", mass=2.2,
                   material="hard_plastic", hollow=True, top_center=(0, 0, 0.28),
                   extra={"also_called": "rectangular milk crate"})


# ----------------------------------------------------------------------------- basket


@register_tool("laundry_basket", tasks=("reach",), role="library")
def laundry_basket() -> Tool:
    """Laundry basket: a rectangular polypropylene basket, 60 x 45 x 28 cm, open on top, 1.0 kg.

    Walls 4 mm thick taper from 58 x 43 cm at the rim to 50 x 35 cm at the floor, with
    horizontal ventilation slots; a 1 cm rim flange; a 12 x 4 cm hand hole in each end wall;
    round corner posts close the corners. Hollow.
    """
    t, floor, height, lip = 0.004, 0.005, 0.28, 0.01
    top_l, top_w, bot_l, bot_w = 0.58, 0.43, 0.50, 0.35
    b = PartBuilder()
    b.add_box("floor", (bot_l - t, bot_w - t, floor), role="floor", parent=None,
              center=(0, 0, floor / 2))

    def wall(prefix: str, axis: int, sign: int, bands, hole: bool) -> None:
        # Mid-plane of the wall from the bottom edge to the rim, tilted outwards.
        half_bot = ((bot_l, bot_w)[axis] - t) / 2
        half_top = ((top_l, top_w)[axis] - t) / 2
        span_bot, span_top = (bot_w, bot_l)[axis], (top_w, top_l)[axis]
        normal = np.eye(3)[axis] * sign
        u_axis = np.eye(3)[1 - axis]
        bottom = normal * half_bot
        top = normal * half_top + np.array([0.0, 0.0, height])
        slant = float(np.linalg.norm(top - bottom))
        v_axis = (top - bottom) / slant

        def span(v: float) -> float:  # wall width at slant height v
            return span_bot + (span_top - span_bot) * v / slant

        k = slant / height  # slant length per metre of height
        # Each band is as wide as the wall at its lower edge, so no band pokes out past the
        # tapered outline; the corner posts cover the notches this leaves at the band's top.
        rects = [(-span(z0 * k) / 2, span(z0 * k) / 2, z0 * k, z1 * k) for z0, z1 in bands]
        if hole:  # a 12 cm hand hole from 22 to 26.5 cm up, a solid band below it
            half = span(0.20 * k) / 2
            rects += [(-half, -0.06, 0.22 * k, slant), (0.06, half, 0.22 * k, slant),
                      (-0.06, 0.06, 0.265 * k, slant), (-half, half, 0.20 * k, 0.22 * k)]
        b.panel(prefix, rects, role="wall", parent="floor", origin=bottom, u_axis=u_axis,
                v_axis=v_axis, thickness=t)

    long_bands = ((0.0, 0.09), (0.11, 0.15), (0.17, 0.21), (0.23, 0.28))
    end_bands = ((0.0, 0.09), (0.11, 0.15), (0.17, 0.20))
    wall("wall_left", 1, 1, long_bands, False)
    wall("wall_right", 1, -1, long_bands, False)
    wall("wall_far", 0, 1, end_bands, True)
    wall("wall_near", 0, -1, end_bands, True)
    for sx in (-1, 1):
        for sy in (-1, 1):
            r = 0.012  # [m] a capsule, so its rounded ends stay between floor and rim
            start = (sx * (bot_l / 2 - r), sy * (bot_w / 2 - r), r)
            end = (sx * (top_l / 2 - r), sy * (top_w / 2 - r), height - r)
            b.add_rod(f"corner_{'pn'[sx > 0]}x_{'pn'[sy > 0]}y", r, start, end, role="post",
                      parent="floor", capsule=True)
    for s, label in ((1, "left"), (-1, "right")):
        b.add_box(f"rim_{label}", (top_l + 2 * lip, lip + t, 0.012), role="rim",
                  parent="wall_" + label + "_3",
                  center=(0, s * (top_w / 2 + lip / 2 - t / 2), height - 0.006))
    for s, label in ((1, "far"), (-1, "near")):
        b.add_box(f"rim_{label}", (lip + t, top_w, 0.012), role="rim",
                  parent="wall_" + label + "_5",
                  center=(s * (top_l / 2 + lip / 2 - t / 2), 0, height - 0.006))
    z_bar = (0.265 + height) / 2  # [m] middle of the bar above the near hand hole
    x_bar = ((bot_l - t) + (top_l - bot_l) * z_bar / height) / 2
    b.keypoint("grasp", "wall_near_5", (-x_bar, 0, z_bar))
    b.keypoint("top", "rim_left", (0, top_w / 2, height))
    b.keypoint("contact", "floor", (0, 0, floor))
    return _finish(b, name="laundry_basket", paper_name="laundry basket", mass=1.0,
                   material="hard_plastic", hollow=True, top_center=(0, 0, height))


# ----------------------------------------------------------------------------- stool, table


@register_tool("step_stool", tasks=("reach",), role="library")
def step_stool() -> Tool:
    """Step stool: a 40 cm beech step stool, a 40 x 28 cm seat on splayed legs, 2.6 kg.

    A 22 mm seat, four 5 x 3.5 cm legs splayed out to a 44 x 32 cm footprint, 6 cm aprons under
    the seat and two stretchers 12 cm up. Open underneath.
    """
    height, seat = 0.40, 0.022
    top_l, top_w = 0.40, 0.28
    b = PartBuilder()
    b.add_box("seat", (top_l, top_w, seat), role="top", parent=None,
              center=(0, 0, height - seat / 2))
    leg_top, leg_foot = (0.16, 0.11), (0.195, 0.1425)  # [m] leg axis, half-spacing x and y
    cross = (0.035, 0.05)  # [m] leg section along y and x
    for sx in (-1, 1):
        for sy in (-1, 1):
            top = np.array([sx * leg_top[0], sy * leg_top[1], height - seat])
            foot = np.array([sx * leg_foot[0], sy * leg_foot[1], 0.0])
            rot = frame_from_axes(top - foot, (1.0, 0.0, 0.0))
            # Raise the foot so the splayed leg's lowest corner, not its axis, meets the floor.
            foot[2] = (cross[0] * abs(rot[2, 1]) + cross[1] * abs(rot[2, 2])) / 2
            b.add_bar(f"leg_{'pn'[sx > 0]}x_{'pn'[sy > 0]}y", cross, foot, top, role="leg",
                      parent="seat", z_hint=(1.0, 0.0, 0.0))
    apron = 0.06
    for s, label in ((1, "left"), (-1, "right")):
        b.add_box(f"apron_{label}", (0.30, 0.018, apron), role="apron", parent="seat",
                  center=(0, s * 0.11, height - seat - apron / 2))
    for s, label in ((1, "far"), (-1, "near")):
        b.add_box(f"apron_{label}", (0.018, 0.20, apron), role="apron", parent="seat",
                  center=(s * 0.16, 0, height - seat - apron / 2))
    z = 0.12
    frac = z / (height - seat)
    y = leg_foot[1] + (leg_top[1] - leg_foot[1]) * frac
    x = leg_foot[0] + (leg_top[0] - leg_foot[0]) * frac
    for s, label in ((1, "left"), (-1, "right")):
        b.add_box(f"stretcher_{label}", (2 * x, 0.02, 0.03), role="stretcher",
                  parent=f"leg_px_{'pn'[s > 0]}y", center=(0, s * y, z))
    b.keypoint("grasp", "seat", (-top_l / 2, 0, height - seat / 2))
    b.keypoint("top", "seat", (0, 0, height))
    b.keypoint("contact", "seat", (0, 0, height))
    return _finish(b, name="step_stool", paper_name="step stool", mass=2.6, material="wood",
                   hollow=True, top_center=(0, 0, height))


@register_tool("ikea_coffee_table", tasks=("reach",), role="library")
def ikea_coffee_table() -> Tool:
    """IKEA coffee table: a LACK coffee table, 90 x 55 x 45 cm, four legs and a shelf, 7.0 kg.

    A 5 cm honeycomb-board top, 5 x 5 cm legs flush with its corners, and a 1.5 cm shelf 9 cm
    above the floor between the legs. Open underneath, between top and shelf.
    """
    length, width, height, top, leg = 0.90, 0.55, 0.45, 0.05, 0.05
    b = PartBuilder()
    b.add_box("top", (length, width, top), role="top", parent=None,
              center=(0, 0, height - top / 2))
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add_box(f"leg_{'pn'[sx > 0]}x_{'pn'[sy > 0]}y", (leg, leg, height - top),
                      role="leg", parent="top",
                      center=(sx * (length - leg) / 2, sy * (width - leg) / 2,
                              (height - top) / 2))
    shelf_z, shelf_t = 0.09, 0.015
    b.add_box("shelf", (length - 2 * leg, width - 2 * leg, shelf_t), role="shelf",
              parent="leg_px_py", center=(0, 0, shelf_z + shelf_t / 2))
    b.keypoint("grasp", "top", (0, width / 2, height - top / 2))
    b.keypoint("top", "top", (0, 0, height))
    b.keypoint("contact", "top", (0, 0, height))
    return _finish(b, name="ikea_coffee_table", paper_name="IKEA coffee table", mass=7.0,
                   material="lacquered_wood", hollow=True, top_center=(0, 0, height),
                   extra={"model": "IKEA LACK coffee table 90x55 cm, white"})


# ----------------------------------------------------------------------------- cases


def _hard_case(*, length: float, width: float, height: float) -> PartBuilder:
    """A closed hard case lying flat: a base shell and a lid (solid), a folding handle and two
    latches on the front (+y) face, and four feet.

    Args:
        length, width, height: Body extents [m] (without feet, handle and latches).
    """
    feet, base_frac = 0.008, 0.7
    b = PartBuilder()
    base_h = height * base_frac
    b.add_box("base", (length, width, base_h), role="body", parent=None,
              center=(0, 0, feet + base_h / 2))
    b.add_box("lid", (length, width, height - base_h), role="lid", parent="base",
              center=(0, 0, feet + base_h + (height - base_h) / 2))
    for sx in (-1, 1):
        for sy in (-1, 1):
            b.add_box(f"foot_{'pn'[sx > 0]}x_{'pn'[sy > 0]}y", (0.04, 0.04, feet), role="foot",
                      parent="base",
                      center=(sx * (length / 2 - 0.04), sy * (width / 2 - 0.04), feet / 2))
    z_handle = feet + base_h
    front = width / 2
    for s, label in ((1, "far"), (-1, "near")):
        b.add_box(f"handle_post_{label}", (0.02, 0.015, 0.03), role="handle", parent="base",
                  center=(s * 0.06, front + 0.0075, z_handle))
        b.add_box(f"latch_{label}", (0.04, 0.012, 0.05), role="latch", parent="lid",
                  center=(s * length * 0.3, front + 0.006, z_handle))
    b.add_box("handle_grip", (0.14, 0.02, 0.025), role="handle", parent="handle_post_far",
              center=(0, front + 0.015 + 0.01, z_handle))
    b.keypoint("grasp", "handle_grip", (0, front + 0.025, z_handle))
    b.keypoint("top", "lid", (0, 0, feet + height))
    b.keypoint("contact", "lid", (0, 0, feet + height))
    return b


@register_tool("black_gripper_case", tasks=("reach",), role="library")
def black_gripper_case() -> Tool:
    """Black gripper case: a closed black hard case (a robot gripper's), 50 x 36 x 19 cm, 5.5 kg.

    Polypropylene shell with a gripper and foam inside (mass includes them); handle and
    latches on the front face. Solid for collision (closed).
    """
    b = _hard_case(length=0.50, width=0.36, height=0.19)
    return _finish(b, name="black_gripper_case", paper_name="black gripper case", mass=5.5,
                   material="hard_plastic", hollow=False, top_center=(0, 0, 0.198),
                   extra={"also_called": "black gripper box"})


@register_tool("grey_gripper_case", tasks=("reach",), role="library")
def grey_gripper_case() -> Tool:
    """Grey gripper case: a closed grey hard case, 56 x 43 x 23 cm, 7.0 kg with its contents.

    Larger than the black case; handle and latches on the front face. Solid for collision.
    """
    b = _hard_case(length=0.56, width=0.43, height=0.23)
    return _finish(b, name="grey_gripper_case", paper_name="grey gripper case", mass=7.0,
                   material="hard_plastic", hollow=False, top_center=(0, 0, 0.238),
                   extra={"also_called": "gray gripper box"})


# ----------------------------------------------------------------------------- stepper


@register_tool("aerobic_stepper", tasks=("reach",), role="library")
def aerobic_stepper() -> Tool:
    """Aerobic stepper: a moulded fitness step, 70 x 28 x 15 cm, with a rubber deck, 2.5 kg.

    A 2.5 cm deck on a 6 mm perimeter skirt and two cross ribs reaching the floor; open
    underneath, like the moulded shell it is.
    """
    length, width, height, deck, t = 0.70, 0.28, 0.15, 0.025, 0.006
    b = PartBuilder()
    b.add_box("deck", (length, width, deck), role="top", parent=None,
              center=(0, 0, height - deck / 2))
    skirt = height - deck
    for s, label in ((1, "left"), (-1, "right")):
        b.add_box(f"skirt_{label}", (length, t, skirt), role="wall", parent="deck",
                  center=(0, s * (width - t) / 2, skirt / 2))
    for s, label in ((1, "far"), (-1, "near")):
        b.add_box(f"skirt_{label}", (t, width - 2 * t, skirt), role="wall", parent="deck",
                  center=(s * (length - t) / 2, 0, skirt / 2))
    for s, label in ((1, "far"), (-1, "near")):
        b.add_box(f"rib_{label}", (t, width - 2 * t, skirt), role="rib", parent="deck",
                  center=(s * length / 6, 0, skirt / 2))
    b.keypoint("grasp", "skirt_near", (-(length - t) / 2, 0, skirt * 0.8))
    b.keypoint("top", "deck", (0, 0, height))
    b.keypoint("contact", "deck", (0, 0, height))
    return _finish(b, name="aerobic_stepper", paper_name="aerobic stepper", mass=2.5,
                   material="rubber", hollow=True, top_center=(0, 0, height),
                   extra={"also_called": "aerobic step"})
