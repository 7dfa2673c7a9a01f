"""The held-out object set: 30 objects per task from a seeded grammar of fused meshes.

**Held out means held out.** These objects exist to measure the reasoner on objects it was
never tuned on. Nothing (no threshold, setting, rule or range of the reasoner, no skill, no
scene) may be tuned against their geometry or their simulated labels
(``docs/ground_truth/heldout_<task>.json``). The grammar's ranges below were chosen before any
of them was simulated, from the task docstrings (``docs/envs.md``) and physical reasoning,
never from the reasoner's working ranges or a trained model; they are frozen with
:data:`GRAMMAR_SEED`.

How it differs from the other object sources:

* the library (``library_*.py``, ``_builders.py``) builds part trees of exact primitives;
* the semantic editor (``toolanalogy_reasoner.editing``) edits a source tool's part tree;
* the zoo (``zoo.py``) is a hand-written list of fused meshes used to develop the skills;
* here a *grammar* draws every object: a kind (a hooked stick, a crook, a bladed stick, a
  stick cut from a sheet; a lathe-turned bowl, a cup, a dish, a slotted spoon; a foam block,
  an upturned tub or bucket, a bench, a tapered stand, a pedestal, an open crate), a material
  (its density sets the mass, its friction the contacts, its palette the colour), and every
  proportion, cross-section, bend and taper, all from **one** ``numpy.random.Generator`` per
  object (:func:`object_rng`), seeded by ``(GRAMMAR_SEED, task, index)``. Shapes are made with
  :mod:`~toolanalogy_envs.objects.meshing`'s swept tubes and boolean unions and with manifold3d's
  lathe (revolved profiles), extrusions (with tapers) and 2-D strokes, then fused into one
  closed mesh; about a third are degraded as real files arrive (scanner noise, holes, open
  undersides, millimetres, Y-up axes, far-off origins).

**The mix.** Ten objects per task are *nominal*: drawn well inside what the task needs by
physical reasoning. Twenty are *near-misses*: one feature is drawn across a physical boundary
the task implies, so some land on each side of it. The boundaries used, all from the task
docstrings and physics, not from any run:

* pull (puck 7 cm across about 1 m out, the hand reaching 0.78 m, an 8 cm gripper, a
  friction grip): a shaft from butt to bend of 0.12-0.42 m (short) against 0.45-0.80 m, since
  the working end must reach ~0.25-0.3 m beyond the hand; a hook of 1.5-7.5 cm (short)
  against 8-20 cm, since it must reach past the puck's 3.5 cm radius; a hook opened out to
  110-170 deg from the shaft (``blade_shaft_angle``) against 55-105 deg, since a face turned
  more than the friction angle (~27 deg at slope 0.5) past square lets the puck slide off
  (the hook's arm is drawn at that angle; the measured feature, taken from the bend to the
  tip, comes out 104-145 deg); solid steel bar or steel pipe, 0.7-2.5 kg as drawn, against
  0.1-0.7 kg; a grip 6-10 cm thick against the 8 cm gripper;
* scoop (a bowl with a 3.2 cm floor, rim 8 cm in radius and 7 cm high, 1.4 cm candies, a
  12 N m wrist): a cavity 0-10 mm deep (shallow) against 12-30 mm, since a candy of 7 mm radius
  must sit below the rim; a head 1.2-3 cm wide (tiny) or 8.5-13 cm wide (wider than the
  pile's floor) against 3.5-6.5 cm; a handle of 3-10 cm (the hand meets the bowl's 7 cm rim)
  or 40-70 cm against 13-28 cm; a grip 6-10 cm thick; slots of 6-24 mm in the bowl (candies
  are 14 mm); cast-iron or brass stock with thick sections;
* reach (a 52 cm gap, steps of at most 30 cm, a lift of at least ~16 cm, Spot's 33 cm front
  stance, a 250 N shove): 5-17 cm high (low) or 27-42 cm (high) against 17-27 cm; 47-62 cm
  wide against 34-47 cm; a stand whose top is 12-36 cm across (narrow) on a 38-48 cm base; a
  solid concrete or oak block (heavy; a 250 N shove slides at most 250 N / (friction x g): 36 kg
  of concrete, 51 kg of oak); a pedestal on a 5-12 cm column whose base is 8-30 cm across
  (tippy); an open crate (feet drop inside).

Which index gets which near-miss is a fixed plan (:data:`PLAN`), shuffled once with
:data:`GRAMMAR_SEED`. The labels come only from simulation (``toolanalogy gt --set heldout``).

**The validation split** (:data:`VALIDATION`, ``validation_<task>_<index>``, registry role
``"validation"``) is 30 more objects per task from the same grammar, plan and ranges, drawn with
other seeds (``(GRAMMAR_SEED, task, index, 1)``, and its own shuffle of the plan). It exists so
that a setting of the reasoner can be chosen on objects made like the held-out set's without
looking at the held-out set: tune on ``--set validation``, report on ``--set heldout``. Its
labels come from simulation too (``toolanalogy gt --set validation``).

Keypoints are placed by the grammar where a person would click them: ``grasp`` on the shaft,
handle or grip a few centimetres from the butt (on its axis or its top face), ``contact`` on
the part that does the work (a hook's inner face, a crook's inner apex, a bowl's tip or
centre, a platform's top centre or an open crate's floor); platforms also carry ``top`` and,
when their underside is closed, ``footprint``. ``metadata`` holds the task's ground-truth
features (as the library's, see :data:`~toolanalogy_envs.objects._builders.FEATURE_NOTES`),
measured on the clean mesh before degradation, the material, the drawn colour
(``"appearance"``), and the design (kind and near-miss), which no method may read.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
import tempfile
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import manifold3d
import numpy as np
import trimesh

from toolanalogy_envs.objects import meshing as mk
from toolanalogy_envs.objects.appearance import Appearance, Finish
from toolanalogy_envs.objects.registry import register_tool
from toolanalogy_envs.tool import Tool

__all__ = [
    "GRAMMAR_SEED",
    "HELDOUT",
    "N_PER_TASK",
    "PLAN",
    "SPLITS",
    "STOCKS",
    "VALIDATION",
    "HeldoutSpec",
    "Stock",
    "heldout_specs",
    "object_rng",
]

GRAMMAR_SEED = 2_026_1014  # the grammar's own seed: changing it makes a different set
N_PER_TASK = 30
_TASK_CODES = {"pull": 1, "scoop": 2, "reach": 3}
#: The grammar's splits, each its own seeds: name -> its code in the seeds (0 keeps the
#: held-out set's original seeds ``(GRAMMAR_SEED, task, index)``).
SPLITS = {"heldout": 0, "validation": 1}
_X = np.array([1.0, 0.0, 0.0])

#: Per task: the design of each of its 30 objects, before the shuffle: "nominal" or the
#: near-miss drawn across one boundary (see the module docstring).
PLAN: dict[str, tuple[str, ...]] = {
    "pull": ("nominal",) * 10 + ("short_shaft",) * 4 + ("short_hook",) * 4
    + ("open_hook",) * 4 + ("heavy",) * 4 + ("thick_grip",) * 4,
    "scoop": ("nominal",) * 10 + ("shallow",) * 3 + ("tiny_head",) * 2 + ("wide_head",) * 2
    + ("short_handle",) * 2 + ("long_handle",) * 2 + ("thick_handle",) * 3 + ("heavy",) * 3
    + ("slotted",) * 3,
    "reach": ("nominal",) * 10 + ("low",) * 3 + ("high",) * 3 + ("wide",) * 3
    + ("narrow_top",) * 3 + ("heavy",) * 3 + ("tippy",) * 3 + ("open",) * 2,
}


# ============================================================================ materials
@dataclasses.dataclass(frozen=True)
class Stock:
    """A material the grammar builds with.

    Attributes:
        name: In words.
        density: [kg/m^3] of the material itself.
        friction: Sliding friction coefficient on a dry table or floor.
        palette: Colours (r, g, b) it comes in; one is drawn, then jittered by 0.03.
        specular, shininess: MuJoCo material values in [0, 1].
        wall: Wall thickness [m] of hollow tube stock (mass counts the wall only); 0: solid.
    """

    name: str
    density: float
    friction: float
    palette: tuple[tuple[float, float, float], ...]
    specular: float
    shininess: float
    wall: float = 0.0


STOCKS: dict[str, Stock] = {
    "ash": Stock("ash wood", 670, 0.5, ((0.78, 0.62, 0.42), (0.62, 0.45, 0.28),
                                        (0.86, 0.74, 0.56)), 0.25, 0.3),
    "bamboo": Stock("bamboo cane", 700, 0.45, ((0.82, 0.72, 0.45), (0.70, 0.62, 0.35)), 0.35,
                    0.4, wall=0.004),
    "aluminium_tube": Stock("aluminium tube", 2700, 0.35, (
        (0.77, 0.78, 0.80), (0.15, 0.15, 0.17), (0.70, 0.20, 0.18), (0.20, 0.35, 0.65)),
        0.8, 0.7, wall=0.0015),
    "pvc_tube": Stock("PVC tube", 1400, 0.35, ((0.93, 0.93, 0.92), (0.55, 0.56, 0.58),
                                               (0.95, 0.50, 0.10)), 0.5, 0.5, wall=0.002),
    "fibreglass": Stock("fibreglass pole", 1900, 0.4, ((0.95, 0.80, 0.10), (0.95, 0.45, 0.10),
                                                       (0.20, 0.60, 0.25)), 0.6, 0.6,
                        wall=0.0025),
    "steel_bar": Stock("solid steel bar", 7850, 0.4, ((0.60, 0.61, 0.63), (0.80, 0.12, 0.10),
                                                      (0.95, 0.75, 0.10), (0.07, 0.07, 0.08)),
                       0.7, 0.6),
    "steel_pipe": Stock("steel pipe", 7850, 0.4, ((0.60, 0.61, 0.63), (0.12, 0.30, 0.62)), 0.7,
                        0.6, wall=0.0025),
    "hdpe": Stock("HDPE", 950, 0.35, ((0.10, 0.45, 0.80), (0.85, 0.15, 0.15), (0.15, 0.65, 0.30),
                                      (0.95, 0.80, 0.15), (0.93, 0.93, 0.91)), 0.3, 0.3),
    "plywood": Stock("plywood", 600, 0.5, ((0.82, 0.68, 0.48), (0.74, 0.58, 0.38)), 0.15, 0.2),
    "acrylic": Stock("acrylic sheet", 1190, 0.4, ((0.60, 0.80, 0.95), (0.95, 0.35, 0.45),
                                                  (0.10, 0.10, 0.12)), 0.9, 0.9),
    "eva_foam": Stock("EVA foam", 120, 0.8, ((0.08, 0.08, 0.09), (0.20, 0.35, 0.75),
                                             (0.45, 0.25, 0.60), (0.30, 0.65, 0.35)), 0.05, 0.1),
    "rubber": Stock("rubber", 1100, 0.9, ((0.06, 0.06, 0.06), (0.35, 0.36, 0.38)), 0.1, 0.2),
    "beech": Stock("beech wood", 720, 0.5, ((0.85, 0.70, 0.50), (0.76, 0.60, 0.40)), 0.15, 0.2),
    "stainless": Stock("stainless steel", 8000, 0.3, ((0.80, 0.81, 0.83),), 1.0, 0.9),
    "melamine": Stock("melamine", 1500, 0.4, ((0.85, 0.20, 0.15), (0.20, 0.55, 0.35),
                                              (0.93, 0.93, 0.90), (0.15, 0.40, 0.75)), 0.6, 0.6),
    "nylon": Stock("nylon", 1150, 0.4, ((0.08, 0.08, 0.09), (0.45, 0.46, 0.48),
                                        (0.80, 0.15, 0.12)), 0.4, 0.4),
    "silicone": Stock("silicone", 1150, 0.9, ((0.85, 0.25, 0.25), (0.15, 0.55, 0.55),
                                              (0.40, 0.41, 0.43)), 0.2, 0.3),
    "cast_iron": Stock("cast iron", 7200, 0.45, ((0.20, 0.20, 0.21),), 0.3, 0.3),
    "brass": Stock("brass", 8500, 0.35, ((0.78, 0.62, 0.30),), 0.9, 0.8),
    "eps_foam": Stock("expanded polystyrene", 30, 0.7, ((0.95, 0.95, 0.94),), 0.05, 0.1),
    "pine": Stock("pine wood", 500, 0.5, ((0.88, 0.74, 0.52), (0.80, 0.64, 0.42)), 0.2, 0.25),
    "concrete": Stock("concrete", 2300, 0.7, ((0.62, 0.62, 0.60), (0.52, 0.52, 0.50)), 0.05, 0.1),
    "oak": Stock("solid oak", 720, 0.5, ((0.62, 0.46, 0.28), (0.70, 0.55, 0.35)), 0.25, 0.3),
}


def _colour(rng: np.random.Generator, stock: Stock) -> Finish:
    """A colour drawn from the material's palette, jittered, with its specular and shininess."""
    base = np.asarray(stock.palette[int(rng.integers(len(stock.palette)))])
    rgb = np.clip(base + rng.normal(0.0, 0.03, 3), 0.0, 1.0)
    return Finish(tuple(float(v) for v in rgb), stock.specular, stock.shininess)


def _fill(stock: Stock, width: float) -> float:
    """Share of a round section of diameter ``width`` [m] that is material."""
    if not stock.wall:
        return 1.0
    return 1.0 - max(1.0 - 2.0 * stock.wall / width, 0.0) ** 2


# ============================================================================ shapes
def _mesh(m: manifold3d.Manifold) -> trimesh.Trimesh:
    """A manifold3d solid as a closed triangle mesh [m]."""
    return mk._from_manifold(m)


def _section(kind: str, width: float, height: float) -> tuple[str | np.ndarray, Any]:
    """A tube section for :func:`meshing.tube`: (section, size) of a width x height outline."""
    if kind == "circle":
        return "circle", width / 2
    t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    if kind == "ellipse":
        return np.column_stack([width / 2 * np.cos(t), height / 2 * np.sin(t)]), None
    if kind == "hexagon":
        h = np.linspace(0.0, 2 * np.pi, 6, endpoint=False) + np.pi / 6
        return np.column_stack([width / 2 * np.cos(h), height / 2 * np.sin(h)]), None
    # rounded square: a superellipse of exponent 4
    c, s = np.cos(t), np.sin(t)
    return np.column_stack([width / 2 * np.sign(c) * np.abs(c) ** 0.5,
                            height / 2 * np.sign(s) * np.abs(s) ** 0.5]), None


def _tube(path: np.ndarray, kind: str, width: float, height: float) -> trimesh.Trimesh:
    """A closed tube [m] along ``path`` (n, 3) of section ``kind``, ``width`` across the path in
    the horizontal and ``height`` up (a circle uses ``width`` as its diameter)."""
    section, size = _section(kind, width, height)
    if size is None:
        return mk.tube(path, section)
    return mk.tube(path, section, size, segments=24)


def _stroke(points: np.ndarray, width: float, thickness: float) -> trimesh.Trimesh:
    """A flat part cut from a sheet: the 2-D stroke of ``points`` (n, 2) [m] ``width`` wide,
    with round ends and joins, extruded ``thickness`` up from z = 0."""
    disc = manifold3d.CrossSection.circle(width / 2, 24)
    pieces = [manifold3d.CrossSection.batch_hull([disc.translate(tuple(a)),
                                                  disc.translate(tuple(b))])
              for a, b in zip(points[:-1], points[1:], strict=True)]
    outline = manifold3d.CrossSection.batch_boolean(pieces, manifold3d.OpType.Add)
    return _mesh(manifold3d.Manifold.extrude(outline, thickness))


def _lathe(profile: Sequence[Sequence[float]], segments: int = 48) -> trimesh.Trimesh:
    """A solid of revolution about z from a closed (r, z) profile (n, 2) [m], r >= 0."""
    ring = np.asarray(profile, dtype=float)
    area = np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1])
    ring = ring if area > 0 else ring[::-1]  # counter-clockwise, or it would be a hole
    return _mesh(manifold3d.Manifold.revolve(manifold3d.CrossSection([ring]), segments))


def _rounded_rect(depth: float, width: float, radius: float) -> manifold3d.CrossSection:
    """A rectangle (x extent ``depth``, y extent ``width``) [m] with round corners, centred."""
    r = min(radius, 0.45 * min(depth, width))
    core = manifold3d.CrossSection.square((depth - 2 * r, width - 2 * r), True)
    return core.offset(r, manifold3d.JoinType.Round, 2.0, 24)


def _prism(outline: manifold3d.CrossSection, height: float, taper: tuple[float, float] = (1, 1),
           z0: float = 0.0) -> manifold3d.Manifold:
    """``outline`` extruded ``height`` [m] up from ``z0``, its top scaled by ``taper`` (x, y)."""
    return manifold3d.Manifold.extrude(outline, height, 0, 0.0, taper).translate((0, 0, z0))


def _arc_points(start: np.ndarray, heading: float, radius: float, turn: float) -> np.ndarray:
    """Points (n, 3) [m] of a left turn by ``turn`` [rad] on a circle of ``radius`` [m], from
    ``start`` (3,) where the path heads ``heading`` [rad] from +x; at ``start``'s height."""
    if turn <= 1e-6:
        return start[None].copy()
    left = np.array([-math.sin(heading), math.cos(heading), 0.0])
    a0 = heading - math.pi / 2
    return mk.arc(start + radius * left, radius, a0, a0 + turn)


def _line(start: np.ndarray, heading: float, length: float, spacing: float = 0.01) -> np.ndarray:
    """Points (n, 3) [m] of a straight horizontal run of ``length`` from ``start`` at
    ``heading`` [rad] from +x."""
    end = start + length * np.array([math.cos(heading), math.sin(heading), 0.0])
    return mk.polyline(start, end, spacing=spacing)


def _join(*paths: np.ndarray) -> np.ndarray:
    """Paths (n_i, 3) end to end, each shared end point kept once."""
    out = [paths[0]]
    for p in paths[1:]:
        out.append(p[1:] if np.allclose(p[0], out[-1][-1]) else p)
    return np.vstack(out)


def _angle(u: Sequence[float], v: Sequence[float]) -> float:
    """Angle [rad] in [0, pi] between two vectors (3,)."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    return math.acos(float(np.clip(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)), -1, 1)))


def _inner_face(a: np.ndarray, b: np.ndarray, half: float) -> np.ndarray:
    """The point half-way from ``a`` to ``b`` (3,), moved ``half`` [m] sideways in the table
    plane onto the face that looks back towards the grasp end (-x)."""
    u = (b - a) / np.linalg.norm(b - a)
    n = np.array([-u[1], u[0], 0.0])
    if n @ -_X < 0:
        n = -n
    return (a + b) / 2 + half * n


# ============================================================================ the objects
@dataclasses.dataclass(frozen=True)
class Built:
    """A grammar object before it becomes a Tool.

    Attributes:
        mesh: The clean fused mesh [m], tool frame.
        keypoints: ``{name: (3,) [m]}``.
        mass: [kg], from the materials' densities.
        friction: The material's sliding friction.
        features: The task's ground-truth features, measured on ``mesh``.
        hollow: It has a cavity or an open underside.
        closed_bottom: Its underside is closed (it gets a ``footprint`` keypoint).
        top_center: A platform's centre of its top outline (3,) [m] (in mid-air over an open
            crate), as the library's platforms carry it; None for sticks and spoons.
    """

    mesh: trimesh.Trimesh
    keypoints: dict[str, np.ndarray]
    mass: float
    friction: float
    features: dict[str, float]
    hollow: bool
    closed_bottom: bool = True
    top_center: np.ndarray | None = None


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    """One uniform draw in [lo, hi)."""
    return float(rng.uniform(lo, hi))


def _pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    """One of ``options``, uniformly (repeat an option to weight it)."""
    return str(options[int(rng.integers(len(options)))])


def _ranged(rng: np.random.Generator, design: str, nominal: tuple[float, float],
            **near_misses: tuple[float, float]) -> float:
    """One uniform draw from the range of ``design`` (a near-miss or a kind), else ``nominal``."""
    return _u(rng, *near_misses.get(design, nominal))


# ----------------------------------------------------------------------------- pull
def _draw_pull(rng: np.random.Generator, design: str) -> dict[str, Any]:
    """A pull object's parameters: kind, material, shaft, section, bow, grip, keypoint choices
    and the working end's sizes [m, rad] (ranges in the module docstring)."""
    kinds = {"short_hook": ("hook", "blade", "sheet"), "open_hook": ("hook", "blade", "sheet"),
             "heavy": ("hook", "crook"), "thick_grip": ("hook", "crook", "blade")}
    kind = _pick(rng, kinds.get(design, ("hook", "hook", "crook", "blade", "sheet")))
    if design == "heavy":
        stock = _pick(rng, ("steel_bar", "steel_pipe"))
    elif kind == "sheet":
        stock = _pick(rng, ("plywood", "hdpe", "acrylic"))
    elif kind == "blade":
        stock = _pick(rng, ("ash", "fibreglass", "hdpe"))
    else:
        stock = _pick(rng, ("ash", "bamboo", "aluminium_tube", "pvc_tube", "fibreglass"))
    hollow = STOCKS[stock].wall > 0
    p: dict[str, Any] = {"kind": kind, "stock": stock}
    p["shaft"] = _ranged(rng, design, (0.45, 0.80), short_shaft=(0.12, 0.42))
    if stock == "steel_bar":
        p["width"] = _u(rng, 0.016, 0.026)
    elif kind == "sheet":
        p["width"] = _u(rng, 0.025, 0.045)
    else:
        p["width"] = _u(rng, 0.016, 0.034)
    p["section"] = "circle" if hollow or kind == "sheet" else _pick(
        rng, ("circle", "circle", "ellipse", "hexagon", "rounded_square"))
    p["aspect"] = _u(rng, 1.2, 1.6) if p["section"] == "ellipse" else 1.0
    p["bow"] = _u(rng, -0.02, 0.02) if rng.random() < 0.3 else 0.0
    grip = design == "thick_grip" or (kind != "sheet" and rng.random() < 0.25)
    p["grip"] = None if not grip else {
        "length": _u(rng, 0.10, 0.18),
        "width": _u(rng, 0.060, 0.100) if design == "thick_grip"
        else min(p["width"] + _u(rng, 0.008, 0.016), 0.05),
        "stock": "eva_foam" if design == "thick_grip" else _pick(rng, ("eva_foam", "rubber"))}
    p["grasp"] = (_u(rng, 0.04, p["grip"]["length"] - 0.03) if grip else _u(rng, 0.05, 0.11))
    p["grasp_on"] = _pick(rng, ("axis", "top"))
    p["angle"] = math.radians(_u(rng, 110, 170) if design == "open_hook" else _u(rng, 55, 105))
    arm = _u(rng, 0.015, 0.075) if design == "short_hook" else None
    if kind == "hook":
        p["arm"] = arm if arm is not None else _u(rng, 0.08, 0.20)
        p["elbow"] = _u(rng, 0.008, 0.035)
    elif kind == "crook":
        p["radius"] = _u(rng, 0.05, 0.09)
        p["sweep"] = math.radians(_u(rng, 150, 215))
        p["tail"] = _u(rng, 0.0, 0.04)
        p["flare"] = math.radians(_u(rng, 0, 40))
    elif kind == "blade":
        p["arm"] = arm if arm is not None else _u(rng, 0.10, 0.22)
        p["blade_height"] = _u(rng, 0.03, 0.07)
        p["blade_thickness"] = _u(rng, 0.008, 0.016)
        p["curve"] = math.radians(_u(rng, -15, 25))
    else:  # sheet
        p["arm"] = arm if arm is not None else _u(rng, 0.08, 0.20)
        p["elbow"] = _u(rng, 0.01, 0.04)
        p["sheet"] = _u(rng, 0.012, 0.025)
    return p


def _build_pull(p: Mapping[str, Any]) -> Built:
    """A stick lying on the table (z = 0 under it), x from the butt to the working end, which
    turns towards +y."""
    stock = STOCKS[p["stock"]]
    width, shaft = p["width"], p["shaft"]
    height = width if p["kind"] == "sheet" else width / p["aspect"]
    z = height / 2 if p["kind"] != "sheet" else p["sheet"] / 2  # the stick lies on z = 0
    x = np.linspace(0.0, shaft, max(8, int(shaft / 0.01)))
    line = np.column_stack([x, p["bow"] * np.sin(np.pi * x / shaft) ** 2, np.full(len(x), z)])
    bend = line[-1].copy()
    heading = math.pi - p["angle"]  # the working end turns left by this from +x
    parts: list[tuple[trimesh.Trimesh, float]] = []  # (mesh, kg per m^3 of mesh)
    if p["kind"] == "crook":
        arc = _arc_points(bend, 0.0, p["radius"], p["sweep"])
        end_heading = p["sweep"] - p["flare"]
        tail = _line(arc[-1], end_heading, max(p["tail"], 0.005))
        working = _join(arc, tail)
        path = _join(line, working)
        main = _tube(path, p["section"], width, height)
        centre = bend + np.array([0.0, p["radius"], 0.0])
        contact = centre + (p["radius"] - width / 2) * _X  # inner apex, furthest along x
        thickness, blade_h = width, height
    elif p["kind"] == "blade":
        main = _tube(_join(line, _line(bend, 0.0, 0.01)), p["section"], width, height)
        s = np.linspace(0.0, 1.0, max(8, int(p["arm"] / 0.005)))
        theta = heading + p["curve"] * s
        steps = p["arm"] / (len(s) - 1)
        xy = np.vstack([[0.0, 0.0], np.cumsum(np.column_stack([np.cos(theta), np.sin(theta)])
                                              * steps, axis=0)[:-1]])
        bh, bt = p["blade_height"], p["blade_thickness"]
        working = np.column_stack([xy + bend[:2] - (0.005, 0.0), np.full(len(xy), bh / 2)])
        blade = mk.tube(working, "rect", (bt, bh), segments=16)
        parts.append((blade, stock.density))
        mid = len(working) // 2
        contact = _inner_face(working[mid - 1], working[mid + 1], bt / 2)
        thickness, blade_h = bt, bh
    else:  # hook, sheet
        elbow = _arc_points(bend, 0.0, p["elbow"], heading)
        arm_len = max(p["arm"] - p["elbow"] * heading, 0.01)
        arm = _line(elbow[-1], heading, arm_len, spacing=0.005)
        working = _join(elbow, arm)
        if p["kind"] == "sheet":
            main = _stroke(_join(line, working)[:, :2], width, p["sheet"])
        else:
            main = _tube(_join(line, working), p["section"], width, height)
        contact = _inner_face(arm[0], arm[-1], width / 2)
        thickness, blade_h = width, (p["sheet"] if p["kind"] == "sheet" else height)
    parts.insert(0, (main, stock.density * _fill(stock, width)))
    grasp_width, half_up = width, z
    if p["grip"]:  # a sleeve round the butt, on the shaft's axis
        g = p["grip"]
        sleeve = mk.tube(mk.polyline((0.0, 0.0, z), (g["length"], 0.0, z)), "circle",
                         g["width"] / 2, segments=32)
        parts.append((sleeve, STOCKS[g["stock"]].density * (1 - (width / g["width"]) ** 2)))
        if p["grasp"] <= g["length"]:
            grasp_width, half_up = g["width"], g["width"] / 2
    mesh = mk.fuse(*(m for m, _ in parts))
    mass = sum(m.volume * rho for m, rho in parts)
    xg = p["grasp"]
    axis = np.array([xg, p["bow"] * math.sin(math.pi * xg / shaft) ** 2, z])
    top = axis + (0.0, 0.0, half_up)
    on_axis = p["grasp_on"] == "axis" and half_up < 0.018  # nobody clicks inside a fat grip
    tip = working[-1]
    features = {"shaft_length": float(bend[0]), "shaft_diameter": float(grasp_width),
                "blade_length": float(np.linalg.norm(np.diff(working, axis=0), axis=1).sum()),
                "blade_shaft_angle": _angle(-_X, (tip - bend) * (1, 1, 0)),
                "blade_thickness": float(thickness), "blade_width": float(blade_h),
                "mass": float(mass)}
    return Built(mesh, {"grasp": axis if on_axis else top, "contact": contact},
                 mass, stock.friction, features, hollow=False)


# ----------------------------------------------------------------------------- scoop
def _draw_scoop(rng: np.random.Generator, design: str) -> dict[str, Any]:
    """A scoop object's parameters: head kind and size, wall, depth, slots, handle, grip and
    keypoint choices [m]."""
    kinds = {"shallow": ("dish",), "slotted": ("bowl",), "tiny_head": ("bowl", "cup"),
             "wide_head": ("bowl",)}
    kind = _pick(rng, kinds.get(design, ("bowl", "bowl", "ladle", "cup")))
    heavy = design == "heavy"
    stock = _pick(rng, ("cast_iron", "brass") if heavy else
                  ("beech", "stainless", "melamine", "nylon", "silicone"))
    p: dict[str, Any] = {"kind": kind, "stock": stock}
    p["width"] = _ranged(rng, design, (0.035, 0.065), tiny_head=(0.012, 0.030),
                         wide_head=(0.085, 0.13))
    p["length"] = p["width"] * (1.0 if kind in ("cup", "ladle") else _u(rng, 1.0, 1.6))
    thin = {"stainless": (0.0012, 0.002), "cast_iron": (0.004, 0.007), "brass": (0.004, 0.007)}
    p["wall"] = min(_u(rng, *thin.get(stock, (0.0015, 0.004))), 0.2 * p["width"])
    p["depth"] = min(_ranged(rng, kind, (0.012, 0.030), dish=(0.0, 0.010), cup=(0.02, 0.04),
                             ladle=(0.022, 0.035)), 0.9 * p["width"])
    p["flat"] = _u(rng, 0.2, 0.5)
    p["holes"] = _u(rng, 0.006, 0.024) if design == "slotted" else 0.0
    p["handle"] = _ranged(rng, design, (0.13, 0.28), short_handle=(0.03, 0.10),
                          long_handle=(0.40, 0.70))
    p["section"] = _pick(rng, ("rect", "ellipse", "circle"))
    if heavy:
        p["section"], p["handle_width"] = "circle", _u(rng, 0.018, 0.030)
    elif p["section"] == "circle":
        p["handle_width"] = _u(rng, 0.008, 0.020)
    else:
        p["handle_width"] = _u(rng, 0.012, 0.028)
    p["handle_width"] = min(p["handle_width"], 0.8 * p["width"])  # no handle beside a tiny head
    p["handle_height"] = (p["handle_width"] if p["section"] == "circle"
                          else _u(rng, 0.004, min(0.012, p["handle_width"])))
    p["crank"] = kind == "ladle" or rng.random() < 0.3
    grip = design == "thick_handle" or rng.random() < 0.2
    p["grip"] = None if not grip else {
        "share": _u(rng, 0.4, 0.6),
        "width": _u(rng, 0.06, 0.10) if design == "thick_handle" else _u(rng, 0.022, 0.035),
        "stock": _pick(rng, ("silicone", "rubber", "beech"))}
    p["grasp"] = _u(rng, 0.3, 0.45)
    p["grasp_on"] = _pick(rng, ("axis", "top"))
    p["contact_at"] = _pick(rng, ("tip", "centre"))
    return p


def _head_profile(kind: str, radius: float, depth: float, wall: float,
                  flat: float) -> list[tuple[float, float]]:
    """Closed (r, z) profile [m] of a head resting on z = 0, open at the top."""
    if kind == "cup":
        r0 = radius * 0.85
        return [(0.0, 0.0), (r0, 0.0), (radius, depth), (radius - wall, depth),
                (r0 - wall, wall), (0.0, wall)]
    s = np.linspace(0.0, 1.0, 16)
    rb = radius * flat
    outer = [(rb + (radius - rb) * math.sin(np.pi * v / 2), depth * (1 - math.cos(np.pi * v / 2)))
             for v in s]
    rbi = max(rb - wall, 0.0)
    inner = [(rbi + (radius - wall - rbi) * math.sin(np.pi * v / 2),
              wall + (depth - wall) * (1 - math.cos(np.pi * v / 2))) for v in s[::-1]]
    return [(0.0, 0.0), *outer, *inner, (0.0, wall)]


def _build_scoop(p: Mapping[str, Any]) -> Built:
    """A handled head resting on its bottom and its handle's end, x from the handle's end to
    the head's tip."""
    stock = STOCKS[p["stock"]]
    width, length, wall = p["width"], p["length"], p["wall"]
    depth = p["depth"]
    run = p["handle"]
    cx = run + length / 2  # head centre
    if depth < wall + 0.002:  # a dish this shallow is a plate
        outline = manifold3d.CrossSection.circle(0.5, 48).scale((length, width))
        head = _mesh(_prism(outline, wall))
        depth, cavity = wall, 0.0
    else:
        head = _lathe(_head_profile("cup" if p["kind"] == "cup" else "bowl", width / 2, depth,
                                    wall, p["flat"]))
        head.apply_scale((length / width, 1.0, 1.0))
        cavity = depth - wall
    head.apply_translation((cx, 0.0, 0.0))
    if p["holes"]:
        d = p["holes"]
        pitch = 1.8 * d
        floor = 0.7 * width / 2 - d / 2  # slots over the floor and the lower walls
        cutters = [mk._from_manifold(manifold3d.Manifold.cylinder(0.2, d / 2, d / 2, 24)
                                     .translate((cx + i * pitch, j * pitch, -0.1)))
                   for i in range(-3, 4) for j in range(-3, 4)
                   if math.hypot(i * pitch * width / length, j * pitch) <= max(floor, 0.6 * d)]
        head = mk.subtract(head, *cutters)
    hw, hh = p["handle_width"], p["handle_height"]
    g = p["grip"]
    z_end = max(hh / 2, g["width"] / 2 if g else 0.0)
    end = np.array([0.0, 0.0, z_end])
    rim = np.array([run + wall + 0.003, 0.0, max(depth - 0.003, hh / 2)])  # a fat grip's
    # handle slopes down to the rim, so the object rests on its grip and its head
    if p["crank"]:
        knee = np.array([0.6 * run, 0.0, z_end + 0.25 * (rim[2] - z_end)])
        path = mk.polyline(end, knee, rim, spacing=0.005)
    else:
        path = mk.polyline(end, rim, spacing=0.005)
    kind = {"rect": "rounded_square", "ellipse": "ellipse", "circle": "circle"}[p["section"]]
    handle = _tube(path, kind, hw, hh)
    parts = [(head, stock.density), (handle, stock.density)]
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = s[-1] * p["grasp"]
    axis = np.array([np.interp(at, s, path[:, k]) for k in range(3)])
    thick = min(hw, hh)
    half_up = hh / 2
    if g:
        cut = s[-1] * g["share"]
        grip_path = path[s <= cut]
        if len(grip_path) >= 2:
            sleeve = mk.tube(grip_path, "circle", g["width"] / 2, segments=32)
            parts.append((sleeve, STOCKS[g["stock"]].density))
            if at <= cut:
                thick, half_up = g["width"], g["width"] / 2
    mesh = mk.fuse(*(m for m, _ in parts))
    mass = sum(m.volume * rho for m, rho in parts)
    keypoints = {"grasp": axis if p["grasp_on"] == "axis" else axis + (0, 0, half_up),
                 "contact": (np.array([cx + length / 2 - wall / 2, 0.0, depth])
                             if p["contact_at"] == "tip" else np.array([cx, 0.0, wall]))}
    last = path[-1] - path[-2]
    features = {"handle_length": float(s[-1]), "handle_cross_section_thickness": float(thick),
                "handle_to_head_angle": math.pi - abs(math.atan2(last[2], last[0])),
                "head_bowl_curvature": float(cavity), "head_length": float(length),
                "head_width": float(width), "mass": float(mass)}
    return Built(mesh, keypoints, mass, stock.friction, features, hollow=cavity > 0)


# ----------------------------------------------------------------------------- reach
def _draw_reach(rng: np.random.Generator, design: str) -> dict[str, Any]:
    """A platform's parameters: kind, material, depth (x), width (y), height and the kind's
    own sizes [m]."""
    kinds = {"narrow_top": ("stand",), "heavy": ("block",), "tippy": ("pedestal",),
             "open": ("crate",), "low": ("block", "tub", "bench", "bucket"),
             "high": ("block", "tub", "bench", "bucket"), "wide": ("block", "tub", "bench")}
    kind = _pick(rng, kinds.get(design, ("block", "tub", "bench", "bucket", "stand")))
    stocks = {"block": ("eva_foam", "eps_foam"), "tub": ("hdpe",), "bucket": ("hdpe",),
              "bench": ("pine", "plywood"), "stand": ("eva_foam", "eps_foam"),
              "pedestal": ("pine", "hdpe"), "crate": ("hdpe",)}
    stock = _pick(rng, ("concrete", "oak") if design == "heavy" else stocks[kind])
    p: dict[str, Any] = {"kind": kind, "stock": stock}
    p["depth"] = _u(rng, 0.34, 0.56)
    p["width"] = _ranged(rng, design, (0.34, 0.47), wide=(0.47, 0.62))
    p["height"] = _ranged(rng, design, (0.17, 0.27), low=(0.05, 0.17), high=(0.27, 0.42))
    p["corner"] = _u(rng, 0.005, 0.04)
    p["wall"] = _u(rng, 0.004, 0.008)
    p["taper"] = _u(rng, 0.90, 1.0)
    if kind == "bench":
        p["top"] = _u(rng, 0.02, 0.04)
        p["leg"] = _u(rng, 0.03, 0.05)
        p["splay"] = _u(rng, 0.0, 0.04)
        p["stretchers"] = bool(rng.random() < 0.5)
    if kind == "stand":
        base = _u(rng, 0.38, 0.48)
        p["depth"] = p["width"] = base
        top = _u(rng, 0.12, 0.36) if design == "narrow_top" else _u(rng, 0.34, 0.44)
        p["taper"] = min(top / base, 1.0)
    if kind == "pedestal":
        p["top_size"] = _u(rng, 0.36, 0.46)
        p["column"] = _u(rng, 0.05, 0.12)
        p["base"] = max(_u(rng, 0.08, 0.30), p["column"] + 0.01)
        p["top"] = _u(rng, 0.02, 0.04)
    return p


def _shell(depth: float, width: float, height: float, corner: float, wall: float,
           taper: float) -> manifold3d.Manifold:
    """An upturned tub [m]: a tapered hollow box with a top ``wall`` thick and no bottom."""
    outer = _prism(_rounded_rect(depth, width, corner), height, (taper, taper))
    inner_h = height - wall

    def inner_scale(a: float) -> float:
        top = a / 2 * (1 - (1 - taper) * inner_h / height) - wall
        return top / (a / 2 - wall)

    inner = _prism(_rounded_rect(depth - 2 * wall, width - 2 * wall, max(corner - wall, 0.002)),
                   inner_h + 0.001, (inner_scale(depth), inner_scale(width)), z0=-0.001)
    return outer - inner


def _build_reach(p: Mapping[str, Any]) -> Built:
    """A platform standing on the floor, its footprint centred on the origin, x the push
    direction."""
    stock = STOCKS[p["stock"]]
    d, w, h = p["depth"], p["width"], p["height"]
    kind = p["kind"]
    top_z, closed, hollow = h, True, False
    grasp = np.array([-d / 2, 0.0, h / 2])
    if kind == "block":
        mesh = _mesh(_prism(_rounded_rect(d, w, p["corner"]), h))
    elif kind == "stand":
        mesh = _mesh(_prism(_rounded_rect(d, w, p["corner"]), h, (p["taper"], p["taper"])))
        grasp = np.array([-d / 2 * (1 + p["taper"]) / 2, 0.0, h / 2])
    elif kind in ("tub", "crate"):
        shell = _shell(d, w, h, p["corner"], p["wall"], p["taper"])
        if kind == "crate":  # the tub stood on its top: open above, widest at the rim
            shell = shell.mirror((0.0, 0.0, 1.0)).translate((0.0, 0.0, h))
        mesh = _mesh(shell)
        grasp = np.array([-d / 2 * (1 + p["taper"]) / 2, 0.0, h / 2])
        closed, hollow = kind == "crate", True
    elif kind == "bucket":
        r, t = w / 2, p["wall"]
        profile = [(0.0, h), (r * p["taper"], h), (r, 0.0), (r - t, 0.0),
                   (r * p["taper"] - t, h - t), (0.0, h - t)][::-1]
        mesh = _lathe(profile, 64)
        d = w
        grasp = np.array([-r * (1 + p["taper"]) / 2, 0.0, h / 2])
        closed, hollow = False, True
    elif kind == "bench":
        top = _prism(_rounded_rect(d, w, p["corner"]), p["top"], z0=h - p["top"])
        legs = []
        inset, r = 0.04 + p["leg"] / 2, p["leg"] / 2
        feet = []
        for sx in (-1, 1):
            for sy in (-1, 1):
                head = np.array([sx * (d / 2 - inset), sy * (w / 2 - inset), h - p["top"] + 0.005])
                foot = head * (1, 1, 0) + np.array([sx * p["splay"], sy * p["splay"], 0.0])
                feet.append(foot)
                legs.append(mk.tube(mk.polyline(foot, head), "circle", r, segments=20))
        if p["stretchers"]:
            for sy in (-1, 1):
                a, b = [f for f in feet if np.sign(f[1]) == sy]
                zz = 0.3 * h
                legs.append(mk.tube(mk.polyline((a[0] * 0.9, a[1] * 0.95, zz),
                                                 (b[0] * 0.9, b[1] * 0.95, zz)), "circle",
                                    0.6 * r, segments=16))
        mesh = mk.fuse(_mesh(top), *legs)
        grasp = np.array([-d / 2, 0.0, h - p["top"] / 2])
        closed, hollow = False, True
    else:  # pedestal: a square top on a column on a round base
        top = _prism(_rounded_rect(p["top_size"], p["top_size"], p["corner"]), p["top"],
                     z0=h - p["top"])
        rc, rb = p["column"] / 2, p["base"] / 2
        stem = _lathe([(0.0, 0.0), (rb, 0.0), (rb, 0.02), (rc, 0.03), (rc, h - p["top"] + 0.005),
                       (0.0, h - p["top"] + 0.005)])
        mesh = mk.fuse(_mesh(top), stem)
        d = w = p["top_size"]
        grasp = np.array([-d / 2, 0.0, h - p["top"] / 2])
    mass = float(mesh.volume) * stock.density
    keypoints = {"top": np.array([0.0, 0.0, top_z]), "contact": np.array([0.0, 0.0, top_z]),
                 "grasp": grasp}
    if kind == "crate":
        keypoints["top"] = np.array([0.0, w / 2 - p["wall"] / 2, h])  # the rim's middle
        keypoints["contact"] = np.array([0.0, 0.0, p["wall"]])  # the floor, inside
    if closed:
        keypoints["footprint"] = np.zeros(3)
    return Built(mesh, keypoints, mass, stock.friction, _platform_features(mesh, mass), hollow,
                 closed_bottom=closed, top_center=np.array([0.0, 0.0, top_z]))


def _platform_features(mesh: trimesh.Trimesh, mass: float) -> dict[str, float]:
    """The step box's features of a clean platform mesh (see ``_builders.FEATURE_NOTES``); the
    centre of mass is the mesh's at uniform density."""
    v = np.asarray(mesh.vertices)
    lo, hi = v.min(axis=0), v.max(axis=0)
    base = np.ptp(v[v[:, 2] <= lo[2] + 0.02], axis=0)
    cap = np.ptp(v[v[:, 2] >= hi[2] - 0.005], axis=0)
    return {"footprint_width": float(base[1]), "footprint_depth": float(base[0]),
            "overall_height": float(hi[2] - lo[2]), "top_surface_area": float(cap[0] * cap[1]),
            "center_of_mass": float(mesh.center_mass[2] - lo[2]), "mass": float(mass)}


# ============================================================================ degradation
def _draw_file(rng: np.random.Generator, task: str) -> dict[str, Any]:
    """How the object's file arrives: scanned or not, in which units and axes, where."""
    noise = {"pull": (0.0005, 0.0012), "scoop": (0.0003, 0.0006), "reach": (0.0008, 0.0015)}
    out: dict[str, Any] = {"scan": None, "units": "m", "up": "z", "origin": [0.0, 0.0, 0.0]}
    if rng.random() < 0.35:
        out["scan"] = {"faces": int(rng.integers(12_000, 30_000)), "noise": _u(rng, *noise[task]),
                       "holes": int(rng.integers(0, 3 if task == "scoop" else 5)),
                       "open_bottom": bool(rng.random() < (0.5 if task == "reach" else 0.2))}
    if rng.random() < 0.3:
        out["units"] = _pick(rng, ("m", "mm", "mm"))
        out["up"] = _pick(rng, ("z", "y"))
        out["origin"] = [_u(rng, -0.8, 0.8) for _ in range(3)]
    return out


def _to_tool(name: str, built: Built, file: Mapping[str, Any], rng: np.random.Generator,
             metadata: dict[str, Any]) -> Tool:
    """The Tool as a user would get it from the file: scanned (noise and holes from ``rng``),
    moved to its file's origin, written in its units and axes and read back."""
    mesh, kps = built.mesh, dict(built.keypoints)
    scan = file["scan"]
    if scan:
        hole = 0.012 if metadata["task"] == "reach" else 0.005
        mesh = mk.scan(mesh, rng, faces=scan["faces"], noise=scan["noise"], holes=scan["holes"],
                       hole_radius=hole, keep=list(kps.values()), keep_radius=0.03,
                       open_bottom=scan["open_bottom"] and built.closed_bottom)
        if scan["open_bottom"]:
            kps.pop("footprint", None)
    shift = np.asarray(file["origin"], dtype=float)
    mesh = mesh.copy()
    mesh.apply_translation(shift)
    kps = {k: np.asarray(v, dtype=float) + shift for k, v in kps.items()}
    if built.top_center is not None:
        metadata = {**metadata, "top_center": (built.top_center + shift).tolist()}
    if file["units"] == "m" and file["up"] == "z":
        tool = Tool.from_trimesh(mesh, mass=built.mass, keypoints=kps, name=name,
                                 friction=built.friction)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            path = pathlib.Path(tmp) / f"{name}.ply"
            file_kps = mk.export_tool_file(mesh, kps, path, units=file["units"], up=file["up"])
            tool = Tool.from_file(path, mass=built.mass, keypoints=file_kps, name=name,
                                  scale={"m": 1.0, "mm": 0.001}[file["units"]],
                                  friction=built.friction, up=file["up"])
    return dataclasses.replace(tool, metadata=metadata)


# ============================================================================ the set
@dataclasses.dataclass(frozen=True)
class HeldoutSpec:
    """One object of the grammar: of the held-out set, or of its validation split.

    Attributes:
        name: Registry name, ``<split>_<task>_<index>`` (``heldout_pull_03``).
        task: ``"pull"``, ``"scoop"`` or ``"reach"``.
        index: Its index in the task's set (0..29).
        design: ``"nominal"`` or the near-miss it was drawn as (see :data:`PLAN`); what the
            grammar aimed at, never a label.
        params: Everything the grammar drew for its shape and material.
        file: How its file arrives (scan, units, up axis, origin).
        split: ``"heldout"`` or ``"validation"`` (a key of :data:`SPLITS`).
    """

    name: str
    task: str
    index: int
    design: str
    params: Mapping[str, Any]
    file: Mapping[str, Any]
    split: str = "heldout"

    @property
    def description(self) -> str:
        """One line: kind, material, main sizes, and how the file arrives."""
        p = self.params
        stock = STOCKS[p["stock"]].name
        if self.task == "pull":
            what = f"{p['kind']} of {stock}, shaft {100 * p['shaft']:.0f} cm"
        elif self.task == "scoop":
            what = (f"{p['kind']} of {stock}, head {100 * p['width']:.1f} cm wide, "
                    f"handle {100 * p['handle']:.0f} cm")
        else:
            what = (f"{p['kind']} of {stock}, {100 * p['depth']:.0f} x {100 * p['width']:.0f} x "
                    f"{100 * p['height']:.0f} cm")
        how = []
        if self.file["scan"]:
            how.append("scan")
        if self.file["units"] != "m" or self.file["up"] != "z":
            how.append(f"{self.file['units']}, {self.file['up']}-up file")
        return what + (f" ({'; '.join(how)})" if how else "")

    def build(self) -> Tool:
        """The Tool: the grammar is replayed from the object's own Generator."""
        rng = object_rng(self.task, self.index, self.split)
        params, file = _DRAW[self.task](rng, self.design), _draw_file(rng, self.task)
        colour = _colour(rng, STOCKS[params["stock"]])
        built = _BUILD[self.task](params)
        appearance = Appearance(colour, {}, f"{STOCKS[params['stock']].name}, drawn colour")
        meta = {"task": self.task, "set": self.split, "grammar_seed": GRAMMAR_SEED,
                "design": {"kind": params["kind"], "near_miss": self.design},
                "material": STOCKS[params["stock"]].name, "hollow": built.hollow,
                "ground_truth": built.features, "appearance": appearance.to_json(),
                "file": dict(file), "description": self.description}
        return _to_tool(self.name, built, file, rng, meta)


_DRAW: dict[str, Callable[[np.random.Generator, str], dict[str, Any]]] = {
    "pull": _draw_pull, "scoop": _draw_scoop, "reach": _draw_reach}
_BUILD: dict[str, Callable[[Mapping[str, Any]], Built]] = {
    "pull": _build_pull, "scoop": _build_scoop, "reach": _build_reach}


def object_rng(task: str, index: int, split: str = "heldout") -> np.random.Generator:
    """The one Generator every draw of object ``index`` of ``task`` comes from, in ``split``."""
    return np.random.default_rng([GRAMMAR_SEED, _TASK_CODES[task], int(index),
                                  _split_code(split)])


def _split_code(split: str) -> int:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    return SPLITS[split]


@functools.cache
def _designs(task: str, split: str = "heldout") -> tuple[str, ...]:
    # A trailing 0 leaves a seed sequence unchanged, so the held-out shuffle keeps its seeds;
    # the validation split's (..., 0, 0, 1) is no object's seed (theirs have four entries).
    code = _split_code(split)
    entropy = [GRAMMAR_SEED, _TASK_CODES[task]] + ([0, 0, code] if code else [])
    order = np.random.default_rng(entropy).permutation(N_PER_TASK)
    return tuple(PLAN[task][i] for i in order)


def _make_specs(split: str = "heldout") -> dict[str, HeldoutSpec]:
    specs = {}
    for task in _TASK_CODES:
        for index, design in enumerate(_designs(task, split)):
            rng = object_rng(task, index, split)
            params, file = _DRAW[task](rng, design), _draw_file(rng, task)
            name = f"{split}_{task}_{index:02d}"
            specs[name] = HeldoutSpec(name, task, index, design, params, file, split)
    return specs


#: Every held-out object by name.
HELDOUT: dict[str, HeldoutSpec] = _make_specs()
#: Every object of the validation split by name (same grammar, other seeds; tune on these).
VALIDATION: dict[str, HeldoutSpec] = _make_specs("validation")


def heldout_specs(task: str | None = None, split: str = "heldout") -> list[HeldoutSpec]:
    """The held-out objects (or the validation split's), optionally one task's, in index
    order."""
    _split_code(split)  # raises on an unknown split
    specs = VALIDATION if split == "validation" else HELDOUT
    return [s for s in specs.values() if task is None or s.task == task]


def _register(spec: HeldoutSpec) -> None:
    register_tool(spec.name, tasks=(spec.task,), role=spec.split,
                  description=spec.description)(spec.build)


for _spec in (*HELDOUT.values(), *VALIDATION.values()):
    _register(_spec)
