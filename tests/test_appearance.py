"""Tests for objects/appearance.py and the tool colouring in scene.py: rendering only."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import toolanalogy_envs as te
from toolanalogy_envs.objects.appearance import (
    DEFAULT_APPEARANCE,
    NAMED_APPEARANCES,
    Appearance,
    Finish,
    tool_appearance,
)
from toolanalogy_envs.scene import add_tool_body

# Model fields that only rendering (or the names table) reads; every other array must match.
_VISUAL_PREFIXES = ("name", "mat_", "paths", "tex")
_VISUAL_FIELDS = {"geom_rgba", "geom_matid"}


def _uncoloured(tool: te.Tool) -> te.Tool:
    """The same tool under a name nothing colours, with no appearance in its metadata."""
    meta = {k: v for k, v in tool.metadata.items() if k != "appearance"}
    return dataclasses.replace(tool, name="plain_copy", metadata=meta)


def _physics_fields(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        if name.startswith(("_", *_VISUAL_PREFIXES)) or name in _VISUAL_FIELDS:
            continue
        value = getattr(model, name)
        if isinstance(value, np.ndarray) and value.dtype != object:
            out[name] = value
    return out


def test_every_library_object_and_source_has_a_named_appearance():
    names = te.tool_names(role="library") + te.tool_names(role="source")
    assert sorted(set(names) - set(NAMED_APPEARANCES)) == []
    for name in names:
        assert tool_appearance(te.make_tool(name)) == NAMED_APPEARANCES[name]


def test_names_give_the_colours_they_say():
    blue = tool_appearance(te.make_tool("blue_iron_crowbar")).body.rgba
    pink = tool_appearance(te.make_tool("shepherd_cane")).body.rgba
    red = tool_appearance(te.make_tool("red_scraper")).body.rgba
    grey, black = (tool_appearance(te.make_tool(f"{c}_gripper_case")).body.rgba
                   for c in ("grey", "black"))
    assert blue[2] > blue[0] + 0.3 and red[0] > red[1] + 0.5 and pink[0] > pink[1] + 0.3
    assert max(black[:3]) < 0.15 and 0.4 < min(grey[:3]) and max(grey[:3]) - min(grey[:3]) < 0.1
    case = tool_appearance(te.make_tool("grey_gripper_case"))
    assert case.finish_for("handle_grip", "handle").rgba[0] < 0.15  # a black handle
    assert tool_appearance(te.make_tool("metal_serving_spoon")).body.specular == 1.0


def test_a_renamed_copy_keeps_its_colours_and_an_unknown_tool_gets_the_default():
    cane = te.make_tool("walking_cane")
    assert tool_appearance(cane.with_name("my_cane")) == tool_appearance(cane)
    assert tool_appearance(_uncoloured(cane)) == DEFAULT_APPEARANCE
    assert tool_appearance(te.make_tool("pull_heavy_stick")) == NAMED_APPEARANCES["hockey_stick"]


def test_appearances_survive_json_and_reject_bad_colours():
    look = NAMED_APPEARANCES["selfie_stick"]
    assert Appearance.from_json(look.to_json()) == look
    with pytest.raises(ValueError, match="rgba"):
        Finish((1.2, 0.0, 0.0))


def test_parts_get_their_own_materials_in_the_model():
    spec = mujoco.MjSpec()
    tool = te.make_tool("walking_cane")
    add_tool_body(spec, tool)
    model = spec.compile()
    assert model.nmat == 2  # varnished ash and the black ferrule
    look = NAMED_APPEARANCES["walking_cane"]
    colours = {tuple(np.round(rgba.astype(float), 3).tolist()) for rgba in model.geom_rgba}
    assert colours == {tuple(np.round(f.rgba, 3).tolist())
                       for f in (look.body, look.parts["ferrule"])}


def test_colours_change_no_physics_field_of_the_model_and_no_step():
    tool = te.make_tool("selfie_stick")
    models = []
    for rgba in (None, (0.55, 0.35, 0.2, 1.0)):
        spec = mujoco.MjSpec()
        add_tool_body(spec, tool, pos=(0.0, 0.0, 0.3), rgba=rgba)
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
        models.append(spec.compile())
    coloured, plain = models
    assert coloured.nmat > 1 and plain.nmat == 0  # the two really differ in looks
    a, b = _physics_fields(coloured), _physics_fields(plain)
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    data = [mujoco.MjData(m) for m in models]
    for _ in range(400):  # the stick falls and bounces on the plane
        for m, d in zip(models, data, strict=True):
            mujoco.mj_step(m, d)
    np.testing.assert_array_equal(data[0].qpos, data[1].qpos)
    assert data[0].qpos[2] < 0.1  # it did fall


def test_a_skill_rollout_is_identical_with_and_without_colours():
    """The pull skill with the walking cane, coloured and in the default brown."""
    tool = te.make_tool("walking_cane")
    finals = []
    for candidate in (tool, _uncoloured(tool)):
        env = gym.make("ToolPull-v0", tool=candidate).unwrapped
        env.reset(seed=1)
        metrics = env.make_skill().run() or {}
        finals.append((env.data.qpos.copy(), env.data.qvel.copy(), env.data.time,
                       {k: v for k, v in metrics.items() if "time" not in k},
                       env.model.geom_rgba.copy()))
        env.close()
    (q1, v1, t1, m1, rgba1), (q2, v2, t2, m2, rgba2) = finals
    assert not np.array_equal(rgba1, rgba2)  # the colours were applied
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(v1, v2)
    assert t1 == t2 and str(m1) == str(m2)
