"""The zoo: real-style tool meshes that the skills were not written for.

Every zoo tool is one fused triangle mesh made by :mod:`toolanalogy_envs.objects.meshing`
(swept tubes, shells and boolean unions), not by the library's part builders or the semantic
editor, and most are degraded the way real files arrive: dense scans with 1 mm vertex noise
and holes, open undersides, millimetre units, Y-up axes, origins far from the object. Their
keypoints are placed the way a user would click them (on a surface, on a blade's centre
line, at a tip), not where the skill would like them.

Each entry says whether the tool should do its task and, if not, the physical reason. The
test suite checks every entry on a few seeds; ``benchmarks/zoo_table.py`` runs 10 seeds each and
writes the table in ``docs/zoo.md``. Zoo tools are registered with role ``"zoo"``, so
``gym.make("ToolPull-v0", tool="zoo_l_hook")`` works.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tempfile
import zlib
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import trimesh

from toolanalogy_envs.objects import meshing as mk
from toolanalogy_envs.objects.registry import register_tool
from toolanalogy_envs.tool import Tool

__all__ = ["ZOO", "ZooSpec", "zoo_specs"]


@dataclasses.dataclass(frozen=True)
class ZooSpec:
    """One zoo tool.

    Attributes:
        name: Registry name (``zoo_...``).
        task: The task it is meant for (``"pull"``, ``"scoop"`` or ``"reach"``).
        works: Whether it should do the task (succeed on at least 8 of 10 seeds) or fail (fail
            on at least 8 of 10).
        why: What the tool is and, for one that should fail, the physical reason.
        builder: Returns the Tool.
    """

    name: str
    task: str
    works: bool
    why: str
    builder: Callable[[], Tool]


ZOO: dict[str, ZooSpec] = {}


def _zoo(name: str, task: str, works: bool, why: str):
    def decorator(builder: Callable[[], Tool]) -> Callable[[], Tool]:
        full = f"zoo_{name}"
        ZOO[full] = ZooSpec(full, task, works, why, builder)
        return register_tool(full, tasks=(task,), role="zoo", description=why)(builder)

    return decorator


def zoo_specs(task: str | None = None, works: bool | None = None) -> list[ZooSpec]:
    """The zoo's entries, optionally only one task's, or only those that should work/fail."""
    return [s for s in ZOO.values()
            if (task is None or s.task == task) and (works is None or s.works == works)]


def _rng(name: str) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(name.encode()))


def _tool(name: str, mesh: trimesh.Trimesh, keypoints: Mapping[str, Sequence[float]],
          mass: float, *, friction: float = 1.0, origin: Sequence[float] = (0.0, 0.0, 0.0),
          units: str = "m", up: str = "z") -> Tool:
    """A Tool from ``mesh``, optionally moved to another origin and passed through a file in
    other units or up axis (loaded back with ``Tool.from_file``, as a user would)."""
    shift = np.asarray(origin, dtype=float)
    mesh = mesh.copy()
    mesh.apply_translation(shift)
    kps = {k: np.asarray(v, dtype=float) + shift for k, v in keypoints.items()}
    if units == "m" and up == "z":
        return Tool.from_trimesh(mesh, mass=mass, keypoints=kps, name=name, friction=friction)
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / f"{name}.stl"
        file_kps = mk.export_tool_file(mesh, kps, path, units=units, up=up)
        scale = {"m": 1.0, "mm": 0.001}[units]
        return Tool.from_file(path, mass=mass, keypoints=file_kps, scale=scale, name=name,
                              friction=friction, up=up)


# ============================================================================ pull: hooks
# Tool frame: the stick lies on the table (z = 0 under it), x from the butt (grasp end) to
# the working end, the hook turning towards +y.

def _stick_blade(heel: Sequence[float], length: float, height: float, thickness: float,
                 angle: float, curve: float = 0.0) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A blade standing on edge, from ``heel`` at ``angle`` [rad] from +x towards +y, bent by
    ``curve`` [rad] over its length; returns the mesh and its centre line (n, 3)."""
    s = np.linspace(0.0, 1.0, max(8, int(length / 0.005)))
    theta = angle + curve * s
    step = length / (len(s) - 1)
    xy = np.cumsum(np.column_stack([np.cos(theta), np.sin(theta)]) * step, axis=0)
    xy = np.vstack([[0.0, 0.0], xy[:-1]]) + np.asarray(heel[:2])
    line = np.column_stack([xy, np.full(len(xy), height / 2)])
    return mk.tube(line, "rect", (thickness, height), segments=16), line


_BLADE_ANGLE = np.radians(105.0)  # [rad] a hockey blade's heel angle from the shaft
_BLADE_CURVE = np.radians(25.0)  # [rad] how far the blade bends over its length


def _hockey(shaft: float, blade: float, *, shaft_section=(0.03, 0.022), blade_height=0.05,
            blade_thickness=0.012, angle: float = _BLADE_ANGLE, curve: float = _BLADE_CURVE):
    """A fused hockey stick: a rectangular shaft and a curved blade on edge at its heel, the
    blade at ``angle`` [rad] from the shaft and bent by ``curve`` [rad]."""
    w, h = shaft_section
    shaft_mesh = mk.tube(mk.polyline((0.0, 0.0, h / 2), (shaft, 0.0, h / 2)), "rect", (w, h),
                         segments=16)
    blade_mesh, line = _stick_blade((shaft - 0.01, 0.0), blade, blade_height, blade_thickness,
                                    angle, curve)
    mesh = mk.fuse(shaft_mesh, blade_mesh)
    mid = line[len(line) // 2]
    grasp = (0.06, 0.0, h)  # on the shaft's top face, 6 cm from the butt
    return mesh, {"grasp": grasp, "contact": (mid[0], mid[1], blade_height / 2)}


@_zoo("hockey_stick", "pull", True,
      "fused hockey stick: 45 cm rectangular shaft, 22 cm curved blade 5 cm tall; 20k-face "
      "scan with 1 mm noise and holes; contact on the blade's centre line")
def zoo_hockey_stick() -> Tool:
    name = "zoo_hockey_stick"
    mesh, kps = _hockey(0.45, 0.22)
    mesh = mk.scan(mesh, _rng(name), faces=20000, holes=4, keep=list(kps.values()))
    return _tool(name, mesh, kps, 0.35)


@_zoo("long_hockey_stick", "pull", True,
      "long-lever hockey stick: 55 cm shaft, grasp at the butt, about 0.5 m from grasp to "
      "contact; open 10k-vertex scan without its underside")
def zoo_long_hockey_stick() -> Tool:
    name = "zoo_long_hockey_stick"
    mesh, kps = _hockey(0.55, 0.2, angle=np.radians(100.0), curve=np.radians(20.0))
    kps["grasp"] = (0.03, 0.0, 0.022)
    mesh = mk.scan(mesh, _rng(name), faces=20000, holes=3, keep=list(kps.values()),
                   open_bottom=True)
    return _tool(name, mesh, kps, 0.4)


def _l_hook(shaft: float = 0.6, blade: float = 0.2, side: float = 0.025, angle: float = 90.0,
            round_section: bool = False):
    """A bent-bar hook: a straight bar and an arm at ``angle`` [deg] from it (90: an L)."""
    a = np.radians(angle)
    end = np.array([shaft, 0.0, side / 2])
    tip = end + blade * np.array([-np.cos(a), np.sin(a), 0.0])
    section, size = ("circle", side / 2) if round_section else ("rect", (side, side))
    bar = mk.tube(mk.polyline((0.0, 0.0, side / 2), end + (side / 2, 0.0, 0.0)),
                  section, size, segments=24 if round_section else 16)
    arm = mk.tube(mk.polyline(end, tip), section, size, segments=24 if round_section else 16)
    return mk.fuse(bar, arm), end, tip


@_zoo("l_hook", "pull", True,
      "the issue's L-hook: 60 cm shaft and 20 cm blade at 90 deg, 2.5 cm square bar, 0.33 kg; "
      "grasp on the axis 5 cm from the end, contact at the blade's tip on its centre line")
def zoo_l_hook() -> Tool:
    mesh, end, tip = _l_hook()
    kps = {"grasp": (0.05, 0.0, 0.0125), "contact": tip - (0.0, 0.005, 0.0)}
    return _tool("zoo_l_hook", mesh, kps, 0.33)


@_zoo("l_hook_mm_yup", "pull", True,
      "the L-hook as a Y-up STL file in millimetres, its origin 1.2 m from the hook, grasp on "
      "the bar's top face")
def zoo_l_hook_mm_yup() -> Tool:
    mesh, end, tip = _l_hook()
    kps = {"grasp": (0.05, 0.0, 0.025), "contact": tip - (0.0, 0.005, 0.0)}
    return _tool("zoo_l_hook_mm_yup", mesh, kps, 0.33, origin=(-0.7, 0.9, 0.3), units="mm",
                 up="y")


@_zoo("round_l_hook", "pull", True,
      "L-hook of 2 cm round rod, 50 cm shaft and 15 cm arm at 90 deg, contact on the arm's "
      "axis 2 cm from its tip; scan with noise and holes")
def zoo_round_l_hook() -> Tool:
    name = "zoo_round_l_hook"
    mesh, end, tip = _l_hook(0.5, 0.15, 0.02, round_section=True)
    kps = {"grasp": (0.06, 0.0, 0.02), "contact": tip - (0.0, 0.02, 0.0)}
    mesh = mk.scan(mesh, _rng(name), faces=15000, holes=3, keep=list(kps.values()))
    return _tool(name, mesh, kps, 0.25)


@_zoo("hooked_back_bar", "pull", True,
      "bent bar: 50 cm shaft and an 18 cm arm hooked back at 60 deg from the shaft, 2 cm square")
def zoo_hooked_back_bar() -> Tool:
    mesh, end, tip = _l_hook(0.5, 0.18, 0.02, angle=60.0)
    mid = (end + tip) / 2
    return _tool("zoo_hooked_back_bar", mesh, {"grasp": (0.05, 0.0, 0.01), "contact": mid},
                 0.3)


@_zoo("j_hook", "pull", True,
      "J-hook: 55 cm of 1.8 cm round rod ending in a half circle of 6 cm radius; contact at "
      "the hook's tip")
def zoo_j_hook() -> Tool:
    r, rod = 0.06, 0.009
    straight = mk.polyline((0.0, 0.0, rod), (0.55, 0.0, rod))
    crook = mk.arc((0.55, r, rod), r, -np.pi / 2, np.pi / 2)
    path = np.vstack([straight, crook[1:]])
    mesh = mk.tube(path, "circle", rod, segments=20)
    tip = path[-1]
    return _tool("zoo_j_hook", mesh, {"grasp": (0.05, 0.0, 2 * rod), "contact": tip}, 0.28)


@_zoo("cane", "pull", True,
      "walking cane lying on its side: 70 cm shaft of 2.2 cm with a crook of 6 cm radius, "
      "held by its tip, contact on the crook")
def zoo_cane() -> Tool:
    r, rod = 0.06, 0.011
    straight = mk.polyline((0.0, 0.0, rod), (0.7, 0.0, rod))
    crook = mk.arc((0.7, r, rod), r, -np.pi / 2, np.radians(120.0))
    path = np.vstack([straight, crook[1:]])
    name = "zoo_cane"
    mesh = mk.scan(mk.tube(path, "circle", rod, segments=24), _rng(name), faces=12000)
    apex = crook[len(crook) // 2]
    return _tool(name, mesh, {"grasp": (0.06, 0.0, 2 * rod), "contact": apex}, 0.35)


@_zoo("putter", "pull", True,
      "golf putter: 55 cm shaft of 1.4 cm and a 10 x 3 x 3 cm head across its end; contact on "
      "the head's face")
def zoo_putter() -> Tool:
    rod = 0.007
    head_len, head_w, head_h = 0.10, 0.03, 0.03
    shaft = mk.tube(mk.polyline((0.0, 0.0, head_h / 2), (0.55, 0.0, head_h / 2)), "circle", rod)
    head = mk.rounded_box((head_w, head_len, head_h), 0.004,
                          center=(0.55 + head_w / 2 - 0.005, head_len / 2 - 0.01, head_h / 2))
    grip = mk.tube(mk.polyline((0.0, 0.0, head_h / 2), (0.2, 0.0, head_h / 2)), "circle", 0.012)
    mesh = mk.fuse(shaft, head, grip)
    face = (0.55 - 0.005, head_len / 2, head_h / 2)
    return _tool("zoo_putter", mesh, {"grasp": (0.08, 0.0, head_h / 2 + 0.012), "contact": face},
                 0.35)


@_zoo("rake", "pull", True,
      "T-shaped rake: 55 cm round handle and a 30 cm bar across its end; contact on the bar, "
      "off the handle")
def zoo_rake() -> Tool:
    rod = 0.011
    handle = mk.tube(mk.polyline((0.0, 0.0, rod), (0.55, 0.0, rod)), "circle", rod)
    bar = mk.rounded_box((0.025, 0.30, 0.03), 0.005, center=(0.56, 0.0, 0.015))
    mesh = mk.fuse(handle, bar)
    return _tool("zoo_rake", mesh, {"grasp": (0.06, 0.0, 2 * rod), "contact": (0.56, 0.09, 0.015)},
                 0.4)


@_zoo("scanned_stick_offset", "pull", True,
      "hockey stick as a 40k-face scan with 1 mm noise, its origin 0.5 m off the mesh, grasp "
      "on the shaft's side")
def zoo_scanned_stick_offset() -> Tool:
    name = "zoo_scanned_stick_offset"
    mesh, kps = _hockey(0.42, 0.2, shaft_section=(0.026, 0.026), angle=np.radians(110.0),
                        curve=np.radians(10.0))
    kps["grasp"] = (0.05, -0.013, 0.013)
    mesh = mk.scan(mesh, _rng(name), faces=40000, holes=5, keep=list(kps.values()))
    return _tool(name, mesh, kps, 0.33, origin=(0.3, -0.4, 0.05))


# --- pull: should fail

@_zoo("broom_handle", "pull", False,
      "straight 70 cm broom handle of 2.5 cm: nothing reaches behind the puck, it slides past")
def zoo_broom_handle() -> Tool:
    rod = 0.0125
    mesh = mk.tube(mk.polyline((0.0, 0.0, rod), (0.7, 0.0, rod)), "circle", rod)
    return _tool("zoo_broom_handle", mesh, {"grasp": (0.05, 0.0, 2 * rod),
                                            "contact": (0.69, 0.0, rod)}, 0.3)


@_zoo("short_hook", "pull", False,
      "L-hook with a 15 cm shaft and 10 cm blade: held at its end it cannot reach behind a "
      "puck 1 m away")
def zoo_short_hook() -> Tool:
    mesh, end, tip = _l_hook(0.15, 0.10, 0.02)
    return _tool("zoo_short_hook", mesh, {"grasp": (0.04, 0.0, 0.01), "contact": (end + tip) / 2},
                 0.15)


@_zoo("steel_hook", "pull", False,
      "the L-hook in solid steel, 3 kg: it turns in the 100 N pinch and drags on the table")
def zoo_steel_hook() -> Tool:
    mesh, end, tip = _l_hook()
    return _tool("zoo_steel_hook", mesh, {"grasp": (0.05, 0.0, 0.0125),
                                          "contact": (end + tip) / 2}, 3.0)


@_zoo("thick_hook", "pull", False,
      "hook with a 9 cm thick round shaft: wider than the gripper's 8 cm opening")
def zoo_thick_hook() -> Tool:
    rod = 0.045
    shaft = mk.tube(mk.polyline((0.0, 0.0, rod), (0.5, 0.0, rod)), "circle", rod)
    blade, line = _stick_blade((0.48, 0.0), 0.2, 0.05, 0.015, np.radians(100.0))
    mesh = mk.fuse(shaft, blade)
    mid = line[len(line) // 2]
    return _tool("zoo_thick_hook", mesh, {"grasp": (0.08, 0.0, 2 * rod), "contact": mid}, 0.5)


@_zoo("raised_hook", "pull", False,
      "L-hook whose 20 cm arm points up, not sideways: at puck height there is only the "
      "straight shaft, which slides past the puck")
def zoo_raised_hook() -> Tool:
    side = 0.025
    bar = mk.tube(mk.polyline((0.0, 0.0, side / 2), (0.6 + side / 2, 0.0, side / 2)), "rect",
                  (side, side), segments=16)
    arm = mk.tube(mk.polyline((0.6, 0.0, side / 2), (0.6, 0.0, 0.2)), "rect", (side, side),
                  segments=16, up=(0.0, 1.0, 0.0))
    mesh = mk.fuse(bar, arm)
    return _tool("zoo_raised_hook", mesh, {"grasp": (0.05, 0.0, side / 2),
                                           "contact": (0.6, 0.0, 0.19)}, 0.33)


# ============================================================================ scoop: spoons
# Tool frame: the spoon rests on the table on its bowl and the end of its handle, bowl up;
# x from the handle's end to the bowl's tip.

def _spoon(handle: float, bowl: tuple[float, float, float], *, shell: float = 0.003,
           handle_section=(0.02, 0.008), round_handle: bool = False, flat: bool = False,
           solid: bool = False):
    """A spoon: a straight handle from the table up to the rim of a half-ellipsoid bowl.

    Args:
        handle: Handle length [m] (horizontal run from its end to the bowl's rim).
        bowl: Bowl semi-axes (length, width, depth) [m] of its outer surface.
        shell: Bowl wall thickness [m].
        handle_section: Handle (width, thickness) [m], or (radius, -) for a round handle.
        round_handle: Round instead of flat handle.
        flat: A flat plate instead of a bowl (a spatula).
        solid: The bowl filled in (a solid half-ellipsoid: nothing can lie in it).
    Returns:
        The fused mesh and the keypoints (grasp on the handle's axis at 35 % of its run,
        contact at the bowl's tip on its rim).
    """
    a, b, c = bowl
    centre = np.array([handle + a, 0.0, c])  # the rim plane's centre; the bowl hangs below it
    if flat:
        head = mk.rounded_box((2 * a, 2 * b, shell), min(0.002, shell / 2),
                              center=(handle + a, 0.0, shell / 2))
        centre = np.array([handle + a, 0.0, shell])
    elif solid:
        import manifold3d

        ball = manifold3d.Manifold.sphere(1.0, 48).scale((a, b, c)).trim_by_plane(
            (0.0, 0.0, -1.0), 0.0)
        head = mk._from_manifold(ball)
        head.apply_translation(centre)
    else:
        head = mk.ellipsoid_shell((a, b, c), shell, 0.0)
        head.apply_translation(centre)
    w, t = handle_section
    rim = centre + (-a + 0.004, 0.0, -0.002)
    end = np.array([0.0, 0.0, (w if round_handle else t) / 2])
    section, size = ("circle", w) if round_handle else ("rect", (w, t))
    bar = mk.tube(mk.polyline(end, rim), section, size, segments=24 if round_handle else 16)
    mesh = mk.fuse(bar, head)
    grasp = end + 0.35 * (rim - end)
    tip = centre + (a - shell / 2, 0.0, -0.002)
    return mesh, {"grasp": grasp, "contact": tip}


@_zoo("spoon", "scoop", True,
      "the issue's fused spoon: 18 cm flat handle and a half-ellipsoid shell bowl 7.4 x 5 cm, "
      "1.8 cm deep, one mesh; grasp on the handle's axis")
def zoo_spoon() -> Tool:
    mesh, kps = _spoon(0.18, (0.037, 0.025, 0.018))
    return _tool("zoo_spoon", mesh, kps, 0.05, friction=0.8)


@_zoo("spoon_surface_grasp", "scoop", True,
      "the fused spoon with its grasp keypoint on the handle's top face, as a user clicks it")
def zoo_spoon_surface_grasp() -> Tool:
    mesh, kps = _spoon(0.18, (0.037, 0.025, 0.018))
    grasp = np.asarray(kps["grasp"]) + (0.0, 0.0, 0.004)
    return _tool("zoo_spoon_surface_grasp", mesh, {**kps, "grasp": grasp}, 0.05, friction=0.8)


@_zoo("serving_spoon_scan", "scoop", True,
      "serving spoon: 20 cm handle, bowl 9 x 6 cm and 2.2 cm deep; 20k-face scan with 1 mm "
      "noise and holes, open underneath")
def zoo_serving_spoon_scan() -> Tool:
    name = "zoo_serving_spoon_scan"
    mesh, kps = _spoon(0.20, (0.045, 0.03, 0.022), handle_section=(0.022, 0.008))
    mesh = mk.scan(mesh, _rng(name), faces=20000, holes=3, keep=list(kps.values()))
    return _tool(name, mesh, kps, 0.07, friction=0.8)


@_zoo("ladle", "scoop", True,
      "ladle: 24 cm round handle and a deep round bowl 7 cm across and 3.2 cm deep")
def zoo_ladle() -> Tool:
    mesh, kps = _spoon(0.24, (0.035, 0.035, 0.032), handle_section=(0.007, 0.0),
                       round_handle=True, shell=0.0025)
    return _tool("zoo_ladle", mesh, kps, 0.12, friction=0.7)


@_zoo("measuring_scoop", "scoop", True,
      "measuring scoop: a cylindrical cup 4.4 cm across and 3 cm deep on a 14 cm flat handle")
def zoo_measuring_scoop() -> Tool:
    cup = mk.cylinder_shell(0.022, 0.03, 0.0025, 0.003)
    cup.apply_translation((0.14 + 0.022, 0.0, 0.0))
    bar = mk.tube(mk.polyline((0.0, 0.0, 0.004), (0.142, 0.0, 0.026)), "rect", (0.018, 0.006),
                  segments=16)
    mesh = mk.fuse(bar, cup)
    kps = {"grasp": (0.05, 0.0, 0.004 + 0.05 / 0.142 * 0.022),
           "contact": (0.14 + 0.044 - 0.002, 0.0, 0.028)}
    return _tool("zoo_measuring_scoop", mesh, kps, 0.04, friction=0.7)


@_zoo("ice_cream_scoop", "scoop", True,
      "ice-cream scoop: a hemispherical bowl 5.6 cm across on a 12 cm round handle 2.4 cm thick")
def zoo_ice_cream_scoop() -> Tool:
    mesh, kps = _spoon(0.12, (0.028, 0.028, 0.028), handle_section=(0.012, 0.0),
                       round_handle=True, shell=0.003)
    return _tool("zoo_ice_cream_scoop", mesh, kps, 0.15, friction=0.6)


@_zoo("soup_spoon_mm_yup", "scoop", True,
      "soup spoon as a Y-up OBJ file in millimetres, origin 30 cm off: 17 cm handle, bowl "
      "6.4 x 4.4 cm")
def zoo_soup_spoon_mm_yup() -> Tool:
    mesh, kps = _spoon(0.17, (0.032, 0.022, 0.016), handle_section=(0.016, 0.006),
                       shell=0.002)
    return _tool("zoo_soup_spoon_mm_yup", mesh, kps, 0.045, friction=0.6,
                 origin=(0.2, -0.25, 0.1), units="mm", up="y")


@_zoo("thin_metal_spoon", "scoop", True,
      "thin metal spoon, 1.5 mm bowl wall: 18 cm handle and a 7 x 4.6 cm bowl 1.6 cm deep; "
      "contact at the bowl's centre")
def zoo_thin_metal_spoon() -> Tool:
    mesh, kps = _spoon(0.18, (0.035, 0.023, 0.016), handle_section=(0.014, 0.004),
                       shell=0.0015)
    bowl_centre = np.asarray(kps["contact"]) - (0.035, 0.0, 0.0)
    return _tool("zoo_thin_metal_spoon", mesh, {**kps, "contact": bowl_centre}, 0.06,
                 friction=0.5)


@_zoo("wooden_spoon_scan", "scoop", True,
      "wooden cooking spoon as a 30k-face scan with 1 mm noise, grasp on the handle's side")
def zoo_wooden_spoon_scan() -> Tool:
    name = "zoo_wooden_spoon_scan"
    mesh, kps = _spoon(0.19, (0.038, 0.026, 0.017), handle_section=(0.022, 0.01), shell=0.004)
    grasp = np.asarray(kps["grasp"]) + (0.0, 0.011, 0.0)
    mesh = mk.scan(mesh, _rng(name), faces=30000, holes=2, keep=[grasp, kps["contact"]])
    return _tool(name, mesh, {**kps, "grasp": grasp}, 0.05, friction=0.8)


@_zoo("long_spoon", "scoop", True,
      "long-handled spoon: 26 cm flat handle and a 7 x 5 cm bowl, grasp near the handle's end")
def zoo_long_spoon() -> Tool:
    mesh, kps = _spoon(0.26, (0.035, 0.025, 0.018))
    grasp = np.asarray(kps["grasp"]) * (0.5 / 0.35)
    return _tool("zoo_long_spoon", mesh, {**kps, "grasp": grasp}, 0.06, friction=0.8)



@_zoo("paper_bowl", "scoop", True,
      "a paper bowl 13 cm across and 4.5 cm deep with 2 mm walls, no handle, held by its rim "
      "and dipped opening first like a cup")
def zoo_paper_bowl() -> Tool:
    def cone(r_bottom: float, r_top: float, height: float, z0: float) -> trimesh.Trimesh:
        angles = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
        ring = np.column_stack([np.cos(angles), np.sin(angles)])
        rings = [np.column_stack([r * ring, np.full(64, z)])
                 for r, z in ((r_bottom, z0), (r_top, z0 + height))]
        return trimesh.convex.convex_hull(np.vstack(rings))

    bowl = mk.subtract(cone(0.055, 0.065, 0.045, 0.0), cone(0.053, 0.063, 0.045, 0.002))
    kps = {"grasp": (-0.064, 0.0, 0.045), "contact": (0.064, 0.0, 0.045)}
    return _tool("zoo_paper_bowl", bowl, kps, 0.02, friction=0.7)


# --- scoop: should fail

@_zoo("spatula", "scoop", False,
      "flat spatula: a 7.4 x 5 cm plate 3 mm thick on the spoon's handle; nothing keeps "
      "candies on it, they roll off")
def zoo_spatula() -> Tool:
    mesh, kps = _spoon(0.18, (0.037, 0.025, 0.018), flat=True)
    return _tool("zoo_spatula", mesh, kps, 0.05, friction=0.8)


@_zoo("solid_head", "scoop", False,
      "spoon-shaped but solid: the head is a filled half-ellipsoid, convex on top, so nothing "
      "lies in it")
def zoo_solid_head() -> Tool:
    mesh, kps = _spoon(0.18, (0.037, 0.025, 0.018), solid=True)
    return _tool("zoo_solid_head", mesh, kps, 0.08, friction=0.8)


@_zoo("iron_ladle", "scoop", False,
      "cast-iron ladle, 4 kg: beyond what the Panda's 12 N m wrist can turn and hold level")
def zoo_iron_ladle() -> Tool:
    mesh, kps = _spoon(0.24, (0.035, 0.035, 0.032), handle_section=(0.008, 0.0),
                       round_handle=True, shell=0.004)
    return _tool("zoo_iron_ladle", mesh, kps, 4.0, friction=0.7)


@_zoo("fat_handle_spoon", "scoop", False,
      "spoon with a 9 cm wide handle: wider than the gripper's 8 cm opening")
def zoo_fat_handle_spoon() -> Tool:
    mesh, kps = _spoon(0.18, (0.037, 0.025, 0.018), handle_section=(0.09, 0.03))
    return _tool("zoo_fat_handle_spoon", mesh, kps, 0.08, friction=0.8)


@_zoo("skimmer", "scoop", False,
      "a skimmer: the spoon's bowl with five 2 cm holes through it, wider than a 1.4 cm candy, "
      "so candies fall through")
def zoo_skimmer() -> Tool:
    import manifold3d

    mesh, kps = _spoon(0.18, (0.037, 0.025, 0.018))
    centre = 0.18 + 0.037
    holes = []
    for dx, dy in ((0.0, 0.0), (-0.021, 0.0), (0.021, 0.0), (0.0, -0.013), (0.0, 0.013)):
        hole = manifold3d.Manifold.cylinder(0.08, 0.01, 0.01, 32).translate(
            (centre + dx, dy, -0.02))
        holes.append(mk._from_manifold(hole))
    return _tool("zoo_skimmer", mk.subtract(mesh, *holes), kps, 0.05, friction=0.8)


# ============================================================================ reach: platforms
# Tool frame: the platform stands on the floor (z = 0 under it); x is the push direction.

def _platform_keypoints(size: Sequence[float], hollow: bool = False) -> dict[str, tuple]:
    """Keypoints of a box-like platform of extents ``size`` centred on the origin: the top
    face's centre (``top``, ``contact``), the near face's middle (``grasp``) and, unless it is
    hollow underneath, the bottom face's centre (``footprint``)."""
    d, w, h = size
    kps = {"top": (0.0, 0.0, h), "contact": (0.0, 0.0, h), "grasp": (-d / 2, 0.0, h / 2)}
    if not hollow:
        kps["footprint"] = (0.0, 0.0, 0.0)
    return kps


@_zoo("step_box_scan", "reach", True,
      "a 40 x 44 x 20 cm step box as a 20k-face scan with rounded edges, 1 mm noise, holes and "
      "no underside")
def zoo_step_box_scan() -> Tool:
    name = "zoo_step_box_scan"
    size = (0.40, 0.44, 0.20)
    mesh = mk.rounded_box(size, 0.015, center=(0.0, 0.0, 0.10))
    kps = _platform_keypoints(size, hollow=True)
    mesh = mk.scan(mesh, _rng(name), faces=20000, holes=5, hole_radius=0.015,
                   keep=list(kps.values()), open_bottom=True)
    return _tool(name, mesh, kps, 3.0, friction=0.8)


@_zoo("upturned_crate", "reach", True,
      "a plastic crate 44 x 42 x 24 cm turned upside down: five 1.5 cm walls with hand slots, "
      "hollow underneath, its solid bottom as the step")
def zoo_upturned_crate() -> Tool:
    size = (0.44, 0.42, 0.24)
    outer = mk.box(size, center=(0.0, 0.0, 0.12))
    inner = mk.box((0.41, 0.39, 0.225), center=(0.0, 0.0, 0.1125 - 0.001))
    slots = [mk.box((0.10, 0.05, 0.03), center=(0.0, s * 0.2, 0.07)) for s in (-1, 1)]
    mesh = mk.subtract(outer, inner, *slots)
    return _tool("zoo_upturned_crate", mesh, _platform_keypoints(size, hollow=True), 2.5,
                 friction=0.8)


@_zoo("step_box_mm_yup", "reach", True,
      "a 38 x 42 x 20 cm box as a Y-up STL file in millimetres, origin 1 m away")
def zoo_step_box_mm_yup() -> Tool:
    size = (0.38, 0.42, 0.20)
    mesh = mk.box(size, center=(0.0, 0.0, 0.10))
    return _tool("zoo_step_box_mm_yup", mesh, _platform_keypoints(size), 3.0, friction=0.8,
                 origin=(0.6, 0.7, -0.3), units="mm", up="y")


@_zoo("chamfered_block", "reach", True,
      "a foam block 42 x 42 x 18 cm with 2 cm rounded edges, grasp keypoint on its side")
def zoo_chamfered_block() -> Tool:
    size = (0.42, 0.42, 0.18)
    mesh = mk.rounded_box(size, 0.02, center=(0.0, 0.0, 0.09))
    kps = _platform_keypoints(size)
    kps["grasp"] = (0.0, -0.21, 0.09)
    return _tool("zoo_chamfered_block", mesh, kps, 2.0, friction=0.8)


@_zoo("drum", "reach", True,
      "a round drum platform 44 cm across and 20 cm high")
def zoo_drum() -> Tool:
    import manifold3d

    drum = mk._from_manifold(manifold3d.Manifold.cylinder(0.20, 0.22, 0.22, 64))
    return _tool("zoo_drum", drum, _platform_keypoints((0.44, 0.44, 0.20)), 3.0, friction=0.8)


@_zoo("step_block_offset", "reach", True,
      "a 45 x 40 x 22 cm block whose mesh origin lies 0.4 m off its footprint")
def zoo_step_block_offset() -> Tool:
    size = (0.45, 0.40, 0.22)
    mesh = mk.box(size, center=(0.0, 0.0, 0.11))
    return _tool("zoo_step_block_offset", mesh, _platform_keypoints(size), 3.5, friction=0.8,
                 origin=(0.3, 0.25, 0.0))


@_zoo("storage_box", "reach", True,
      "a closed storage box 46 x 44 x 21 cm whose lid overhangs 1 cm all round")
def zoo_storage_box() -> Tool:
    body = mk.box((0.44, 0.42, 0.19), center=(0.0, 0.0, 0.095))
    lid = mk.box((0.46, 0.44, 0.02), center=(0.0, 0.0, 0.20))
    mesh = mk.fuse(body, lid)
    return _tool("zoo_storage_box", mesh, _platform_keypoints((0.46, 0.44, 0.21)), 2.5,
                 friction=0.8)


@_zoo("upturned_bin", "reach", True,
      "a tapered waste bin turned upside down: 48 cm square at the floor, 42 cm at its 22 cm "
      "high top, hollow, walls 1.2 cm")
def zoo_upturned_bin() -> Tool:
    def frustum(base: float, top: float, height: float, z0: float = 0.0) -> trimesh.Trimesh:
        b, t = base / 2, top / 2
        corners = [(x * b, y * b, z0) for x, y in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        corners += [(x * t, y * t, z0 + height) for x, y in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        return trimesh.convex.convex_hull(np.array(corners))

    mesh = mk.subtract(frustum(0.48, 0.42, 0.22), frustum(0.456, 0.396, 0.208, -0.001))
    kps = _platform_keypoints((0.48, 0.48, 0.22), hollow=True)
    kps["grasp"] = (-0.225, 0.0, 0.11)  # on the sloped near wall
    return _tool("zoo_upturned_bin", mesh, kps, 1.5, friction=0.8)


@_zoo("low_wide_platform", "reach", True,
      "a low, wide step 48 x 46 x 17 cm")
def zoo_low_wide_platform() -> Tool:
    size = (0.48, 0.46, 0.17)
    mesh = mk.rounded_box(size, 0.01, center=(0.0, 0.0, 0.085))
    return _tool("zoo_low_wide_platform", mesh, _platform_keypoints(size), 4.0, friction=0.8)


@_zoo("plywood_step", "reach", True,
      "a plywood step: a 40 x 40 cm top 2 cm thick on four 2 cm side walls, 20 cm high, open "
      "underneath, as a scan with holes")
def zoo_plywood_step() -> Tool:
    name = "zoo_plywood_step"
    outer = mk.box((0.40, 0.40, 0.20), center=(0.0, 0.0, 0.10))
    inner = mk.box((0.36, 0.36, 0.18), center=(0.0, 0.0, 0.089))
    mesh = mk.subtract(outer, inner)
    kps = _platform_keypoints((0.40, 0.40, 0.20), hollow=True)
    mesh = mk.scan(mesh, _rng(name), faces=20000, holes=4, hole_radius=0.012,
                   keep=list(kps.values()))
    return _tool(name, mesh, kps, 4.0, friction=0.8)


# --- reach: should fail

@_zoo("tall_crate", "reach", False,
      "a 45 cm tall crate: higher than the 30 cm steps Spot's stair controller climbs")
def zoo_tall_crate() -> Tool:
    size = (0.42, 0.40, 0.45)
    outer = mk.box(size, center=(0.0, 0.0, 0.225))
    inner = mk.box((0.39, 0.37, 0.44), center=(0.0, 0.0, 0.22 - 0.001))
    return _tool("zoo_tall_crate", mk.subtract(outer, inner),
                 _platform_keypoints(size, hollow=True), 3.0, friction=0.8)


@_zoo("floor_mat", "reach", False,
      "a 4 cm thick mat: it lifts the front feet too little for the arm to reach the bottle")
def zoo_floor_mat() -> Tool:
    size = (0.45, 0.45, 0.04)
    mesh = mk.rounded_box(size, 0.01, center=(0.0, 0.0, 0.02))
    return _tool("zoo_floor_mat", mesh, _platform_keypoints(size), 2.0, friction=0.9)


@_zoo("wide_bench", "reach", False,
      "a bench 70 cm wide: wider than the 52 cm gap, it jams against the obstacles")
def zoo_wide_bench() -> Tool:
    size = (0.40, 0.70, 0.20)
    mesh = mk.rounded_box(size, 0.01, center=(0.0, 0.0, 0.10))
    return _tool("zoo_wide_bench", mesh, _platform_keypoints(size), 5.0, friction=0.8)


@_zoo("pyramid_stand", "reach", False,
      "a pyramid stand 42 cm at its foot but 12 cm at its 20 cm high top: narrower than Spot's "
      "stance, the feet slide off")
def zoo_pyramid_stand() -> Tool:
    b, t, h = 0.21, 0.06, 0.20
    corners = [(x * b, y * b, 0.0) for x, y in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    corners += [(x * t, y * t, h) for x, y in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    mesh = trimesh.convex.convex_hull(np.array(corners))
    kps = _platform_keypoints((0.42, 0.42, h))
    kps["grasp"] = (-(b + t) / 2, 0.0, h / 2)  # on the sloped near face
    return _tool("zoo_pyramid_stand", mesh, kps, 3.0, friction=0.8)


@_zoo("open_crate", "reach", False,
      "a 25 cm crate standing open side up, walls 1.5 cm: the feet go through the opening onto "
      "its floor, 1.5 cm above the ground")
def zoo_open_crate() -> Tool:
    size = (0.44, 0.40, 0.25)
    outer = mk.box(size, center=(0.0, 0.0, 0.125))
    inner = mk.box((0.41, 0.37, 0.24), center=(0.0, 0.0, 0.135 + 0.001))
    kps = _platform_keypoints(size, hollow=True)
    kps["top"] = kps["contact"] = (0.0, 0.0, 0.015)  # its floor, inside
    return _tool("zoo_open_crate", mk.subtract(outer, inner), kps, 2.0, friction=0.8)


@_zoo("ball", "reach", False,
      "a 40 cm exercise ball: its top is a point, the feet slide off it")
def zoo_ball() -> Tool:
    import manifold3d

    ball = mk._from_manifold(manifold3d.Manifold.sphere(0.20, 64).translate((0.0, 0.0, 0.20)))
    return _tool("zoo_ball", ball, _platform_keypoints((0.40, 0.40, 0.40)), 1.0, friction=0.8)

