"""How tools look when rendered: a colour and a MuJoCo material per part. Rendering only.

An :class:`Appearance` gives a tool's body a :class:`Finish` (RGBA colour, specular strength and
shininess, MuJoCo's material model) and may give some parts their own (a crowbar's bare steel
claw, a cane's black rubber ferrule). Parts are matched by their role
(``tool.metadata["part_roles"]``) or, for tools without roles, by their part name.

Where a tool's appearance comes from (:func:`tool_appearance`, first match wins):

1. ``tool.metadata["appearance"]`` (:meth:`Appearance.to_json` form): the held-out grammar
   writes its drawn colours there, and :func:`with_appearance` (called by the registry for
   every named object) copies a library object's entry there, so a renamed copy keeps it;
2. :data:`NAMED_APPEARANCES`, by the tool's name: the library objects, coloured after their
   names and descriptions (``blue_iron_crowbar`` is blue-painted steel with bare steel ends,
   ``pink_shepherd_cane`` pink plastic, ``grey_gripper_case`` grey with a black handle) and
   the three source tools;
3. a source's test variant (a name starting ``pull_``, ``scoop_`` or ``reach_``) looks like
   its source;
4. anything else (zoo meshes, user files) gets :data:`DEFAULT_APPEARANCE`, the brown every
   tool had before.

Where a name says no colour (the milk crates, the toy shoe, the hockey stick), the colour is a
common one for such an object, chosen by hand; it is a plausible look, not a measured one.

Nothing here touches physics: colours and materials change what a camera sees, never a mass,
an inertia, a friction or a contact (``tests/test_appearance.py`` rolls the same tool out with
and without them and compares every state).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco

from toolanalogy_envs.tool import Tool

__all__ = [
    "DEFAULT_APPEARANCE",
    "FINISHES",
    "NAMED_APPEARANCES",
    "Appearance",
    "Finish",
    "add_finishes",
    "tool_appearance",
    "with_appearance",
]


@dataclasses.dataclass(frozen=True)
class Finish:
    """The look of one surface, in MuJoCo's material model.

    Attributes:
        rgba: Colour (4,), each in [0, 1].
        specular: Specular highlight strength in [0, 1] (MuJoCo's default 0.5).
        shininess: Highlight sharpness in [0, 1] (MuJoCo's default 0.5).
    """

    rgba: tuple[float, float, float, float]
    specular: float = 0.5
    shininess: float = 0.5

    def __post_init__(self) -> None:
        rgba = tuple(float(v) for v in self.rgba)
        if len(rgba) == 3:
            rgba = (*rgba, 1.0)
        values = (*rgba, self.specular, self.shininess)
        if len(rgba) != 4 or not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values):
            raise ValueError(f"a finish needs rgba (4 values) and specular, shininess, all in "
                             f"[0, 1]; got rgba={self.rgba!r}, specular={self.specular!r}, "
                             f"shininess={self.shininess!r}")
        object.__setattr__(self, "rgba", rgba)
        object.__setattr__(self, "specular", float(self.specular))
        object.__setattr__(self, "shininess", float(self.shininess))

    def to_json(self) -> dict[str, Any]:
        """``{"rgba": [...], "specular": s, "shininess": h}``."""
        return {"rgba": list(self.rgba), "specular": self.specular, "shininess": self.shininess}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Finish:
        """The inverse of :meth:`to_json`."""
        return cls(tuple(data["rgba"]), data.get("specular", 0.5), data.get("shininess", 0.5))


@dataclasses.dataclass(frozen=True)
class Appearance:
    """A tool's look: one finish for its body and optional finishes for some parts.

    Attributes:
        body: Finish of every part not named in ``parts``.
        parts: ``{part role or part name: finish}``.
        description: The look in words ("blue-painted steel, bare steel chisel and claw").
    """

    body: Finish
    parts: Mapping[str, Finish] = dataclasses.field(default_factory=dict)
    description: str = ""

    def finish_for(self, part: str = "", role: str = "") -> Finish:
        """The finish of a part, matched by role first, then by name; else the body's."""
        for key in (role, part):
            if key and key in self.parts:
                return self.parts[key]
        return self.body

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (what ``tool.metadata["appearance"]`` holds)."""
        return {"body": self.body.to_json(),
                "parts": {k: f.to_json() for k, f in self.parts.items()},
                "description": self.description}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Appearance:
        """The inverse of :meth:`to_json`."""
        return cls(Finish.from_json(data["body"]),
                   {k: Finish.from_json(v) for k, v in (data.get("parts") or {}).items()},
                   str(data.get("description", "")))


#: Named finishes the library's appearances are made of: colour, specular, shininess.
FINISHES: dict[str, Finish] = {
    "blue_paint": Finish((0.10, 0.27, 0.68), 0.6, 0.5),        # powder-coated steel
    "black_paint": Finish((0.06, 0.06, 0.07), 0.5, 0.5),
    "bare_steel": Finish((0.60, 0.61, 0.63), 0.9, 0.8),        # ground tool steel
    "stainless": Finish((0.80, 0.81, 0.83), 1.0, 0.9),         # polished stainless
    "aluminium": Finish((0.76, 0.77, 0.79), 0.8, 0.7),         # anodised, clear
    "varnished_ash": Finish((0.58, 0.40, 0.23), 0.35, 0.4),
    "beech": Finish((0.85, 0.70, 0.50), 0.15, 0.2),            # oiled beech
    "light_wood": Finish((0.80, 0.63, 0.42), 0.25, 0.3),       # a varnished toy stick
    "black_rubber": Finish((0.05, 0.05, 0.05), 0.05, 0.1),
    "black_foam": Finish((0.08, 0.08, 0.09), 0.02, 0.05),
    "black_plastic": Finish((0.07, 0.07, 0.08), 0.4, 0.5),
    "pink_plastic": Finish((0.96, 0.45, 0.70), 0.5, 0.6),
    "red_plastic": Finish((0.82, 0.10, 0.09), 0.6, 0.6),
    "pale_blue_plastic": Finish((0.55, 0.75, 0.92), 0.7, 0.7),  # a tinted tumbler
    "white_paperboard": Finish((0.94, 0.93, 0.89), 0.05, 0.1),
    "moulded_pulp": Finish((0.74, 0.70, 0.62), 0.02, 0.05),
    "white_rubber": Finish((0.93, 0.93, 0.91), 0.1, 0.2),
    "blue_hdpe": Finish((0.08, 0.32, 0.72), 0.3, 0.3),
    "red_hdpe": Finish((0.76, 0.11, 0.10), 0.3, 0.3),
    "white_pp": Finish((0.93, 0.93, 0.91), 0.3, 0.3),
    "white_lacquer": Finish((0.95, 0.95, 0.94), 0.5, 0.6),
    "grey_plastic": Finish((0.55, 0.56, 0.58), 0.4, 0.4),
    "light_grey_plastic": Finish((0.74, 0.75, 0.76), 0.3, 0.3),
}


def _look(body: str, description: str, **parts: str) -> Appearance:
    return Appearance(FINISHES[body], {k: FINISHES[v] for k, v in parts.items()}, description)


#: Appearances by tool name: the source tools and every library object. Part keys are roles
#: (``metadata["part_roles"]``) or, for the source tools, part names.
NAMED_APPEARANCES: dict[str, Appearance] = {
    # sources
    "hockey_stick": _look("light_wood", "varnished wooden shaft, black taped blade",
                          blade="black_plastic"),
    "wooden_spoon": _look("beech", "oiled beech"),
    "step_box": _look("light_grey_plastic", "light grey moulded plastic"),
    # pull
    "blue_iron_crowbar": _look("blue_paint", "blue-painted steel, bare steel chisel and claw",
                               chisel="bare_steel", claw="bare_steel"),
    "black_iron_crowbar": _look("black_paint", "black-painted steel, bare steel chisel and claw",
                                chisel="bare_steel", claw="bare_steel"),
    "walking_cane": _look("varnished_ash", "varnished ash, black rubber ferrule",
                          ferrule="black_rubber"),
    "shepherd_cane": _look("pink_plastic", "pink plastic, black rubber end cap",
                           ferrule="black_rubber"),
    "selfie_stick": _look("aluminium", "black foam grip, aluminium sections, black clamp",
                          handle="black_foam", hinge="black_plastic", head="black_plastic"),
    "yoga_stick": _look("black_foam", "black foam cover, black rubber caps",
                        end_cap="black_rubber"),
    "curtain_rod": _look("black_paint", "black steel tubes and finials"),
    # scoop
    "black_curtain_rod": _look("black_paint", "black steel tubes and finials"),
    "pink_shepherd_cane": _look("pink_plastic", "pink plastic, black rubber end cap",
                                ferrule="black_rubber"),
    "wooden_spatula": _look("beech", "oiled beech"),
    "red_scraper": _look("red_plastic", "red plastic grip and blade"),
    "metal_serving_spoon": _look("stainless", "polished stainless steel"),
    "plastic_cup": _look("pale_blue_plastic", "pale blue tinted plastic"),
    "cardboard_bowl": _look("white_paperboard", "white paperboard"),
    "cardboard_egg_bite_tray": _look("moulded_pulp", "grey-beige moulded pulp"),
    "toy_shoe": _look("red_plastic", "red upper and heel, white rubber sole",
                      sole="white_rubber"),
    # reach
    "small_milk_crate": _look("blue_hdpe", "blue HDPE"),
    "large_milk_crate": _look("red_hdpe", "red HDPE"),
    "laundry_basket": _look("white_pp", "white polypropylene"),
    "step_stool": _look("beech", "beech"),
    "ikea_coffee_table": _look("white_lacquer", "white lacquered board (LACK, white)"),
    "black_gripper_case": _look("black_plastic", "black shell, black rubber feet, steel latches",
                                foot="black_rubber", latch="bare_steel"),
    "grey_gripper_case": _look("grey_plastic", "grey shell, black handle and feet, steel "
                               "latches", handle="black_plastic", foot="black_rubber",
                               latch="bare_steel"),
    "aerobic_stepper": _look("grey_plastic", "black rubber deck on a grey moulded body",
                             top="black_rubber"),
}

#: The look of every tool nothing else names (zoo meshes, user files): a plain brown.
DEFAULT_APPEARANCE = Appearance(Finish((0.55, 0.35, 0.2, 1.0)), {}, "plain brown (default)")
_VARIANT_PREFIXES = {"pull_": "hockey_stick", "scoop_": "wooden_spoon", "reach_": "step_box"}


def _named(name: str) -> Appearance | None:
    if name in NAMED_APPEARANCES:
        return NAMED_APPEARANCES[name]
    source = next((s for p, s in _VARIANT_PREFIXES.items() if name.startswith(p)), None)
    return None if source is None else NAMED_APPEARANCES[source]


def tool_appearance(tool: Tool) -> Appearance:
    """A tool's appearance: its metadata's, else its name's, else the default (module doc)."""
    data = tool.metadata.get("appearance") if isinstance(tool.metadata, Mapping) else None
    if isinstance(data, Mapping):
        return Appearance.from_json(data)
    return _named(tool.name) or DEFAULT_APPEARANCE


def with_appearance(tool: Tool, name: str | None = None) -> Tool:
    """The tool with its named appearance copied into ``metadata["appearance"]``.

    A tool that already carries one, or whose name (``name``, default the tool's) has none, is
    returned unchanged. Geometry caches are shared, so no hull is recomputed.
    """
    found = _named(name or tool.name)
    if found is None or "appearance" in tool.metadata:
        return tool
    out = dataclasses.replace(tool, metadata={**tool.metadata, "appearance": found.to_json()})
    for key in ("_collision", "_unit_inertia", "content_hash"):
        if key in tool.__dict__:
            out.__dict__[key] = tool.__dict__[key]
    return out


def add_finishes(spec: mujoco.MjSpec, tool: Tool, shapes: Sequence[Any],
                 prefix: str) -> list[tuple[list[float], str]]:
    """Add one MuJoCo material per distinct finish of ``tool`` to ``spec``.

    Args:
        spec: The spec the tool's geoms go into.
        tool: The tool.
        shapes: Its collision shapes (each has ``.part``), in geom order.
        prefix: Material names are ``f"{prefix}_mat{k}"``.

    Returns:
        ``(rgba, material name)`` per shape, for its geom.
    """
    appearance = tool_appearance(tool)
    roles = tool.metadata.get("part_roles") or {}
    names: dict[Finish, str] = {}
    out = []
    for shape in shapes:
        part = getattr(shape, "part", "") or ""
        finish = appearance.finish_for(part, roles.get(part, ""))
        if finish not in names:
            names[finish] = f"{prefix}_mat{len(names)}"
            spec.add_material(name=names[finish], rgba=list(finish.rgba),
                              specular=finish.specular, shininess=finish.shininess)
        out.append((list(finish.rgba), names[finish]))
    return out
