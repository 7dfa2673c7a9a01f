"""Tests for the object library (objects/library_*.py)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import trimesh

from toolanalogy_envs import collision
from toolanalogy_envs import tool as tool_module
from toolanalogy_envs.assembly import Box
from toolanalogy_envs.errors import ToolError
from toolanalogy_envs.objects import make_tool, tool_entries, tool_names
from toolanalogy_envs.objects._builders import TASK_FEATURES, PartBuilder, finish_tool
from toolanalogy_envs.scene import add_tool_body

PAPER_OBJECTS = {
    "pull": ["blue_iron_crowbar", "black_iron_crowbar", "walking_cane", "shepherd_cane",
             "selfie_stick", "yoga_stick", "curtain_rod"],
    "scoop": ["black_curtain_rod", "cardboard_egg_bite_tray", "wooden_spatula",
              "pink_shepherd_cane", "cardboard_bowl", "metal_serving_spoon", "plastic_cup",
              "toy_shoe", "red_scraper"],
    "reach": ["laundry_basket", "small_milk_crate", "large_milk_crate", "step_stool",
              "black_gripper_case", "grey_gripper_case", "ikea_coffee_table", "aerobic_stepper"],
}
ALL_OBJECTS = sorted(name for names in PAPER_OBJECTS.values() for name in names)
TASK_OF = {name: task for task, names in PAPER_OBJECTS.items() for name in names}
# The paper's hard cases for classification: containers and the table's open underside.
MUST_BE_HOLLOW = ["laundry_basket", "small_milk_crate", "large_milk_crate", "ikea_coffee_table",
                  "cardboard_bowl", "plastic_cup", "cardboard_egg_bite_tray"]
HOLLOW = sorted([*MUST_BE_HOLLOW, "toy_shoe", "step_stool", "aerobic_stepper"])
CLOSED_SOLIDS = ["black_gripper_case", "grey_gripper_case"]
MASS_RANGE = {"pull": (0.1, 5.0), "scoop": (0.005, 1.0), "reach": (0.5, 15.0)}  # [kg]
ROLES = {"shaft", "handle", "ferrule", "end_cap", "chisel", "hook", "claw", "crook", "hinge",
         "head", "finial", "floor", "wall", "rim", "sole", "upper", "heel", "post", "top", "leg",
         "apron", "stretcher", "shelf", "body", "lid", "foot", "latch", "rib"}


def _collision_volume(tool) -> float:
    return sum(shape.volume() for shape in tool.collision_shapes())


@pytest.mark.parametrize("task", sorted(PAPER_OBJECTS))
def test_each_task_lists_exactly_the_papers_candidate_objects(task):
    assert tool_names(task=task, role="library") == sorted(PAPER_OBJECTS[task])
    for entry in tool_entries(task=task, role="library"):
        assert entry.tasks == (task,)
        assert entry.description


def test_library_has_twenty_four_objects():
    assert tool_names(role="library") == ALL_OBJECTS
    assert len(ALL_OBJECTS) == 24


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_object_loads_and_compiles_into_a_mujoco_body(name):
    tool = make_tool(name)
    spec = mujoco.MjSpec()
    add_tool_body(spec, tool)
    model = spec.compile()
    body = model.body("tool")
    assert model.body_mass[body.id] == pytest.approx(tool.mass)
    assert model.ngeom == len(tool.collision_shapes())
    assert np.all(model.body_inertia[body.id] > 0)


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_ground_truth_has_every_feature_of_its_task_and_is_finite(name):
    tool = make_tool(name)
    gt = tool.metadata["ground_truth"]
    assert tuple(gt) == TASK_FEATURES[TASK_OF[name]]
    assert all(isinstance(v, float) and math.isfinite(v) and v >= 0 for v in gt.values())
    assert gt["mass"] == tool.mass
    assert tool.metadata["task"] == TASK_OF[name]
    assert tool.metadata["paper_name"].replace(" ", "_").lower() == name
    assert isinstance(tool.metadata["hollow"], bool) and tool.metadata["material"]


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_mass_is_realistic_for_the_task(name):
    low, high = MASS_RANGE[TASK_OF[name]]
    assert low <= make_tool(name).mass <= high


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_keypoints_lie_on_the_object(name):
    tool = make_tool(name)
    required = {"grasp", "contact"} | ({"top"} if TASK_OF[name] == "reach" else set())
    assert required <= set(tool.keypoints)
    points = np.array([tool.keypoints[k] for k in sorted(required)])
    _, distance, _ = trimesh.proximity.closest_point(tool.mesh, points)
    assert np.all(distance < 0.015), dict(zip(sorted(required), distance, strict=True))


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_collision_geometry_is_exact_and_small(name):
    tool = make_tool(name)
    assert tool.primitives is not None  # primitives and BowlShell slabs: no decomposition
    assert 1 <= len(tool.collision_shapes()) <= 40
    assert set(tool.metadata["part_roles"]) == set(tool.parts)
    assert set(tool.metadata["part_roles"].values()) <= ROLES


def test_hollow_flags_cover_the_papers_hard_cases():
    flagged = sorted(name for name in ALL_OBJECTS if make_tool(name).metadata["hollow"])
    assert flagged == HOLLOW
    assert set(MUST_BE_HOLLOW) <= set(flagged)


@pytest.mark.parametrize("name", HOLLOW)
def test_hollow_objects_are_hollow_in_their_collision_geometry(name):
    tool = make_tool(name)
    fraction = _collision_volume(tool) / float(np.prod(tool.extent))
    assert fraction < 0.4


@pytest.mark.parametrize("name", CLOSED_SOLIDS)
def test_closed_objects_nearly_fill_their_bounding_box(name):
    tool = make_tool(name)
    assert _collision_volume(tool) / float(np.prod(tool.extent)) > 0.75


def test_straight_rod_is_solid_but_a_crook_is_not():
    rod, cane = make_tool("yoga_stick"), make_tool("walking_cane")
    rod_fraction = _collision_volume(rod) / rod.mesh.convex_hull.volume
    cane_fraction = _collision_volume(cane) / cane.mesh.convex_hull.volume
    assert rod_fraction > 0.9
    assert cane_fraction < 0.5 * rod_fraction


def test_open_container_has_its_contact_on_the_floor_and_its_top_on_the_rim():
    crate = make_tool("small_milk_crate")
    assert crate.keypoints["contact"][2] < 0.01
    assert crate.keypoints["top"][2] == pytest.approx(crate.mesh.bounds[1, 2])
    top_center = np.asarray(crate.metadata["top_center"])
    _, distance, _ = trimesh.proximity.closest_point(crate.mesh, top_center[None])
    assert distance[0] > 0.1  # the middle of the opening is empty air


@pytest.mark.parametrize("name", PAPER_OBJECTS["reach"])
def test_reach_ground_truth_agrees_with_the_mesh(name):
    tool = make_tool(name)
    gt = tool.metadata["ground_truth"]
    lo, hi = tool.mesh.bounds
    assert gt["overall_height"] == pytest.approx(hi[2] - lo[2])
    assert gt["footprint_depth"] <= tool.extent[0] + 1e-9
    assert gt["footprint_width"] <= tool.extent[1] + 1e-9
    assert gt["top_surface_area"] <= tool.extent[0] * tool.extent[1] + 1e-9
    assert 0 < gt["center_of_mass"] < gt["overall_height"]
    assert gt["footprint_depth"] >= gt["footprint_width"]  # long side along x
    if not tool.metadata["hollow"] or name in ("step_stool", "ikea_coffee_table",
                                                 "aerobic_stepper"):
        np.testing.assert_allclose(tool.keypoints["contact"][:2], 0.0, atol=1e-9)
        assert tool.keypoints["contact"][2] == pytest.approx(hi[2])


def test_reach_platforms_have_real_world_sizes():
    gt = {n: make_tool(n).metadata["ground_truth"] for n in PAPER_OBJECTS["reach"]}
    assert gt["ikea_coffee_table"]["footprint_depth"] == pytest.approx(0.90)
    assert gt["ikea_coffee_table"]["footprint_width"] == pytest.approx(0.55)
    assert gt["ikea_coffee_table"]["overall_height"] == pytest.approx(0.45)
    assert gt["small_milk_crate"]["footprint_depth"] == pytest.approx(0.33)
    assert gt["step_stool"]["overall_height"] == pytest.approx(0.40, abs=0.005)
    assert gt["aerobic_stepper"]["overall_height"] == pytest.approx(0.15)
    # A crate's mass sits low (floor, bands); a closed case's at its middle.
    assert gt["large_milk_crate"]["center_of_mass"] < gt["large_milk_crate"]["overall_height"] / 2
    case = gt["black_gripper_case"]
    assert case["center_of_mass"] == pytest.approx(case["overall_height"] / 2, abs=0.015)


@pytest.mark.parametrize("name", PAPER_OBJECTS["pull"])
def test_pull_ground_truth_agrees_with_the_shape(name):
    tool = make_tool(name)
    gt = tool.metadata["ground_truth"]
    assert 0.3 < gt["shaft_length"] <= tool.extent[0] + 1e-9
    assert 0 < gt["shaft_diameter"] < 0.08  # every candidate's shaft fits the 8 cm gripper
    if gt["blade_length"] == 0:
        assert gt["blade_shaft_angle"] == pytest.approx(math.pi)
        assert gt["shaft_length"] == pytest.approx(tool.extent[0])
    else:
        assert 0.5 < gt["blade_shaft_angle"] < 2.0  # hooked or angled
        assert tool.keypoints["contact"][1] > 0.02  # the hook bends towards +y


def test_crowbars_are_the_heavy_steel_pull_candidates():
    masses = {n: make_tool(n).mass for n in PAPER_OBJECTS["pull"]}
    heaviest = sorted(masses, key=masses.get)[-2:]
    assert set(heaviest) == {"blue_iron_crowbar", "black_iron_crowbar"}
    assert 2.5 <= masses["blue_iron_crowbar"] <= 4.0


def test_serving_spoon_has_a_real_bowl_and_flat_tools_have_none():
    spoon = make_tool("metal_serving_spoon").metadata["ground_truth"]
    assert 0.01 < spoon["head_bowl_curvature"] < 0.03
    assert spoon["handle_to_head_angle"] < math.pi
    for name in ("wooden_spatula", "red_scraper"):
        assert make_tool(name).metadata["ground_truth"]["head_bowl_curvature"] == 0.0


@pytest.mark.parametrize("pair", [("curtain_rod", "black_curtain_rod"),
                                  ("shepherd_cane", "pink_shepherd_cane")])
def test_objects_used_in_two_tasks_share_their_geometry(pair):
    a, b = (make_tool(n) for n in pair)
    assert collision.mesh_digest(a.mesh) == collision.mesh_digest(b.mesh)
    assert a.mass == b.mass


def test_building_the_library_never_decomposes_a_mesh(tmp_path, monkeypatch):
    monkeypatch.setenv("TOOLANALOGY_CACHE_DIR", str(tmp_path))

    def refuse(*args, **kwargs):
        raise AssertionError("a library object asked for a CoACD decomposition")

    monkeypatch.setattr(tool_module, "convex_hulls", refuse)
    monkeypatch.setattr(collision, "_run_coacd", refuse)
    for entry in tool_entries(role="library"):
        tool = entry.builder()  # a fresh build, not the registry's cached Tool
        assert tool.collision_shapes()
        tool.inertia()
    # No decomposition had to be cached (only what a build derives from exact primitives:
    # their mass properties, collision.cached_arrays).
    assert not [p for p in tmp_path.rglob("*.npz") if not p.name.startswith("inertia-")]


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_object_rests_stably_in_its_tool_frame(name):
    tool = make_tool(name)
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1],
                            friction=[0.6, 0.005, 0.0001])
    add_tool_body(spec, tool, pos=(0.0, 0.0, tool.rest_height() + 0.005))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, 400)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, data.qpos[3:7])
    tilt = math.degrees(math.acos(min(1.0, rot[8])))
    assert tilt < 2.0  # it stays in the pose its tool frame describes
    assert data.qpos[2] == pytest.approx(tool.rest_height(), abs=0.003)
    assert np.abs(data.qvel).max() < 0.01


def test_part_builder_refuses_a_second_root_and_a_duplicate_name():
    b = PartBuilder()
    b.add_box("top", (0.1, 0.1, 0.1), role="top", parent=None, center=(0, 0, 0.05))
    with pytest.raises(ToolError, match="root"):
        b.add_box("other", (0.1, 0.1, 0.1), role="top", parent=None, center=(0, 0, 0.05))
    with pytest.raises(ToolError, match="duplicate"):
        b.add("top", Box((0.1, 0.1, 0.1)), role="top", parent="top")


def test_finish_tool_refuses_incomplete_ground_truth():
    b = PartBuilder()
    b.add_rod("shaft", 0.01, (0, 0, 0), (0.5, 0, 0), role="shaft", parent=None)
    b.keypoint("grasp", "shaft", (0.05, 0, 0))
    b.keypoint("contact", "shaft", (0.5, 0, 0))
    with pytest.raises(ToolError, match="expected"):
        finish_tool(b, name="rod", task="pull", paper_name="rod", mass=0.2, material="wood",
                    hollow=False, ground_truth={"shaft_length": 0.5})
