"""Tests for perception/observe.py, perception/completion.py and perception/mass.py."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from toolanalogy_envs import make_tool
from toolanalogy_envs.errors import SimulationError, UnknownNameError
from toolanalogy_reasoner.perception import (
    CameraPose,
    PerceptionError,
    complete_symmetric,
    estimate_mass,
    observe_object,
)
from toolanalogy_reasoner.perception.completion import reflect
from toolanalogy_reasoner.perception.mass import MassEstimate, best_reading, payload_wrench


def _true_surface(task: str, name: str, seed: int, n: int = 20000) -> np.ndarray:
    """Dense samples (n, 3) [m] of the object's true surface where the task put it (test-only
    ground truth, read from the simulator)."""
    env = gym.make({"pull": "ToolPull-v0", "reach": "ToolReach-v0"}[task], tool=name).unwrapped
    env.reset(seed=seed)
    pos, rot = env.tool_pose()
    env.close()
    samples, _ = trimesh.sample.sample_surface_even(env.tool.mesh, n, seed=0)
    return samples @ rot.T + pos


# ----------------------------------------------------------------------------- observe
@pytest.fixture(scope="module")
def stick_view():
    return observe_object("pull", "hockey_stick", seed=0)


@pytest.fixture(scope="module")
def stick_surface():
    return _true_surface("pull", "hockey_stick", 0)


@pytest.fixture(scope="module")
def box_view():
    return observe_object("reach", "step_box", seed=0)


@pytest.fixture(scope="module")
def box_surface():
    return _true_surface("reach", "step_box", 0)


def test_the_cloud_is_world_frame_points_on_the_objects_surface(stick_view, stick_surface):
    pts = stick_view.points
    assert pts.shape == (2048, 3) and np.isfinite(pts).all()
    dist, _ = cKDTree(stick_surface).query(pts)
    assert np.percentile(dist, 99) < 0.004  # [m] back-projection error, 20k-sample spacing
    assert abs(stick_view.support_height) < 0.003  # the table top is z = 0


def test_the_cloud_is_partial_it_sees_only_the_camera_side(box_view, box_surface):
    dist, _ = cKDTree(box_view.points).query(box_surface)
    covered = np.mean(dist < 0.01)
    assert 0.2 < covered < 0.8  # one view of a box sees its top and two of its four walls


def test_the_close_up_sees_far_more_of_the_object_than_the_overview(stick_view):
    overview = observe_object("pull", "hockey_stick", seed=0, camera="overview", n_points=256)
    assert stick_view.n_visible > 5 * overview.n_visible > 0
    assert overview.points.shape == (256, 3)


def test_the_cloud_is_deterministic_and_does_not_depend_on_the_mass(stick_view):
    heavy = observe_object("pull", make_tool("hockey_stick").with_mass(2.0), seed=0)
    np.testing.assert_array_equal(heavy.points, stick_view.points)
    fields = {f.name for f in dataclasses.fields(heavy)}
    assert fields == {"points", "camera", "depth", "mask", "support_height", "seed", "task",
                      "n_visible"}


def test_spot_standing_on_the_platform_is_kept_out_of_the_view(box_view, box_surface):
    dist, _ = cKDTree(box_surface).query(box_view.points)
    assert box_view.n_visible > 5000
    assert np.percentile(dist, 99) < 0.006


def test_projecting_back_projected_pixels_returns_the_pixels(stick_view):
    cam = stick_view.camera
    v, u = np.nonzero(stick_view.mask)
    pts = cam.back_project(stick_view.depth, stick_view.mask)
    uv, depth = cam.project(pts)
    np.testing.assert_allclose(uv, np.stack([u, v], axis=1), atol=1e-6)
    np.testing.assert_allclose(depth, stick_view.depth[v, u], rtol=1e-6)


def test_bad_observation_requests_fail_clearly():
    with pytest.raises(PerceptionError, match="n_points"):
        observe_object("pull", "hockey_stick", seed=0, n_points=0)
    with pytest.raises(UnknownNameError, match="overview"):
        observe_object("pull", "hockey_stick", seed=0, camera="wrist")
    with pytest.raises(PerceptionError, match="straight up or down"):
        CameraPose.look_at([0, 0, 1], [0, 0, 0])


# ----------------------------------------------------------------------------- completion
def test_completion_finds_the_mirror_plane_of_a_symmetric_cloud():
    rng = np.random.default_rng(0)
    box = trimesh.creation.box(extents=(0.4, 0.1, 0.05))
    pts, _ = trimesh.sample.sample_surface(box, 3000, seed=1)
    yaw = 0.5
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    centre = np.array([0.3, -0.2, 0.025])
    pts = pts @ rot.T + centre + rng.normal(0, 1e-4, (3000, 3))
    result = complete_symmetric(pts)
    axes = rot[:, :2].T  # the box's two horizontal axes, in the world
    assert abs(result.normal[2]) < 1e-12  # table prior: a vertical plane
    assert np.max(np.abs(axes @ result.normal)) > np.cos(np.radians(3.0))
    # the mirror image lands on the box's own faces (in box coordinates, on the boundary)
    local = (result.reflected - centre) @ rot
    on_face = np.max(np.abs(local) / [0.2, 0.05, 0.025], axis=1)
    assert np.percentile(np.abs(on_face - 1.0), 95) < 0.05
    assert result.points.shape == (6000, 3)


def test_completion_fills_in_the_hidden_walls_of_the_box():
    view = observe_object("pull", "step_box", seed=0)  # a box alone on the Panda's table
    surface = _true_surface("pull", "step_box", 0)
    result = complete_symmetric(view, max_planes=2)

    def coverage(points):
        dist, _ = cKDTree(points).query(surface)
        return np.mean(dist < 0.01)

    assert coverage(result.points) > coverage(view.points) + 0.2
    dist, _ = cKDTree(surface).query(result.reflected)
    assert np.percentile(dist, 90) < 0.01  # the added points lie on the real (hidden) walls
    assert result.accepted == (True, True)
    assert all(abs(n[2]) < 1e-12 for n, _ in result.planes)
    assert max(result.violation) < 0.05


def test_completion_adds_nothing_when_the_mirror_image_contradicts_the_view(stick_view):
    # The hockey stick's blade is angled: mirrored, it would lie where the camera saw table.
    result = complete_symmetric(stick_view)
    assert not result.symmetric and result.violation[0] > 0.25
    assert len(result.reflected) == 0
    np.testing.assert_array_equal(result.points, stick_view.points)


def test_reflection_is_an_involution():
    pts = np.random.default_rng(0).normal(size=(50, 3))
    normal, point = np.array([1.0, 2.0, 0.0]), np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(reflect(reflect(pts, normal, point), normal, point), pts)


def test_completion_refuses_an_empty_cloud():
    with pytest.raises(PerceptionError, match="at least 3"):
        complete_symmetric(np.zeros((0, 3)))
    with pytest.raises(PerceptionError, match="prior"):
        complete_symmetric(np.zeros((5, 3)), prior="sideways")


# ----------------------------------------------------------------------------- mass
@pytest.fixture(scope="module")
def stick_mass():
    return estimate_mass("pull", "hockey_stick", seed=0)


@pytest.mark.parametrize(
    ("task", "name"), [("pull", "selfie_stick"), ("scoop", "metal_serving_spoon")]
)
def test_library_objects_are_weighed_within_ten_percent(task, name):
    est = estimate_mass(task, name, seed=1)
    assert est.lifted and not est.saturated and not est.lower_bound
    assert est.kg == pytest.approx(make_tool(name).mass, rel=0.10)


def test_the_hockey_stick_weighs_its_0_33_kg(stick_mass):
    assert stick_mass.lifted and not stick_mass.saturated
    assert stick_mass.kg == pytest.approx(0.33, rel=0.10)
    # weighed where the view puts its middle: its centre of mass lies within a few cm
    assert np.linalg.norm(stick_mass.details["com_offset"][:2]) < 0.06


def test_held_at_its_grasp_keypoint_the_stick_shows_its_mass_far_from_the_hand():
    est = estimate_mass("pull", "hockey_stick", seed=0, grasp="keypoint")
    assert not est.lower_bound and est.kg == pytest.approx(0.33, rel=0.02)
    assert est.details["attempts"] == [est.details["attempts"][0]]  # one weighing
    assert 0.1 < np.linalg.norm(est.details["com_offset"][:2]) < 0.35


def test_the_estimate_follows_the_simulated_mass_so_it_comes_from_torques(stick_mass):
    light = estimate_mass("pull", make_tool("hockey_stick").with_mass(0.2), seed=0)
    assert light.lifted
    assert light.kg == pytest.approx(0.2, rel=0.10)
    assert stick_mass.kg - light.kg > 0.1


def test_a_heavy_bar_held_at_its_end_gives_only_a_lower_bound():
    est = estimate_mass("pull", "blue_iron_crowbar", seed=0, grasp="keypoint")
    assert est.lower_bound and not est.lifted
    assert 0.5 < est.kg < 3.0  # its far end rests on the table


def test_a_heavy_bar_grasped_near_its_middle_is_weighed_in_full():
    est = estimate_mass("pull", "blue_iron_crowbar", seed=0)
    assert not est.lower_bound and est.details["attempts"][0]["grasp"] == "centroid"
    assert est.kg == pytest.approx(3.0, rel=0.02)


def test_an_object_the_gripper_cannot_take_weighs_nothing():
    est = estimate_mass("reach", "step_box", seed=0)  # 40 cm wide: the fingers land on its top
    assert not est.lifted and est.lower_bound
    assert est.kg < 0.05


def test_the_wrench_fit_inverts_the_jacobian_transpose():
    from toolanalogy_envs.panda import PANDA_HOME

    q = np.concatenate([PANDA_HOME, [0.01, 0.01]])
    w_true = np.array([0.3, -0.2, -0.33 * 9.81, 0.05, -0.4, 0.02])
    w_zero, _ = payload_wrench(q, np.zeros(7))
    assert np.allclose(w_zero, 0.0)
    import mujoco

    from toolanalogy_envs.panda import _ik_model

    model = _ik_model()
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    jac = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], model.site("tcp").id)
    w, residual = payload_wrench(q, -jac[:, :7].T @ w_true)
    np.testing.assert_allclose(w, w_true, atol=1e-8)
    assert residual < 1e-8


def _held_out_stick_9():
    """Tool 9 of an earlier held-out draw of tests/test_pipeline.py (rng seed 20260512) and the
    grasp point the pipeline transferred to it (tool frame, 10 cm off the short shaft's axis,
    on its blade side)."""
    from toolanalogy_reasoner.editing import edit, features_for

    stick = make_tool("hockey_stick")
    table = features_for(stick)
    sliders = {"shaft_length": -0.9211789206266063, "blade_shaft_angle": -0.22396839752687236,
               "mass": -0.1312085498388278, "blade_length": -0.12892174889491376,
               "shaft_diameter": 0.4883118380944531}
    tool = edit(stick, {table[k]: v for k, v in sliders.items()})
    return tool, np.array([0.0725237714979387, 0.1072271749776866, 0.0034859890379405])


@pytest.fixture(scope="module")
def stick_9():
    return _held_out_stick_9()


def test_the_transferred_grasp_is_centred_on_the_handle_and_weighs_the_stick_exactly(stick_9):
    # The keypoint lies off the shaft's axis; the pull skill's grasp aims at the handle's centre
    # line through it (skills/geometry.grasp_section), so the fingers hold the stick firmly.
    tool, grasp_point = stick_9
    est = estimate_mass("pull", tool, seed=9, grasp_point=grasp_point, grasp="keypoint")
    assert not est.lower_bound and est.details["quasi_static"]
    assert est.kg == pytest.approx(tool.mass, rel=0.01)


def test_a_grasp_at_the_very_end_of_the_shaft_gives_a_bound_below_the_truth(stick_9):
    # Closed on the last few millimetres of the 13 cm shaft, the fingers do not carry the stick
    # on their own: the reading is a lower bound, never more than the true mass.
    tool, _ = stick_9
    est = estimate_mass("pull", tool, seed=9, grasp_point=np.array([0.125, 0.001, -0.002]),
                        grasp="keypoint")
    assert est.lower_bound
    assert est.kg <= tool.mass


def test_the_same_stick_grasped_where_the_view_says_is_weighed_exactly(stick_9):
    tool, grasp_point = stick_9
    est = estimate_mass("pull", tool, seed=9, grasp_point=grasp_point)
    assert not est.lower_bound and est.details["quasi_static"]
    assert est.kg == pytest.approx(tool.mass, rel=0.01)


@pytest.mark.parametrize(
    "name", ["walking_cane", "black_iron_crowbar", "curtain_rod", "large_milk_crate",
             "pull_thick_handle_stick"]
)
def test_every_lower_bound_stays_at_or_below_the_true_mass(name):
    est = estimate_mass("pull", name, seed=0, grasp="keypoint")
    assert est.lower_bound  # all of these are held badly (or not at all) at their keypoint
    assert est.kg <= make_tool(name).mass
    if not (est.details["hung_free"] or est.details["upward_support_only"]):
        assert est.kg == 0.0  # touching more than the table top: friction may pull it down


def test_a_long_cane_is_regrasped_near_its_middle_and_weighed_in_full():
    from toolanalogy_reasoner.perception.mass import weighing_grasp

    cane = make_tool("walking_cane")
    point = weighing_grasp(cane, seed=0)
    assert point is not None
    assert abs(point[0] - cane.mesh.centroid[0]) < 0.1  # [m] near its middle, not its end
    assert abs(point[1]) < 0.01  # on the shaft's axis
    est = estimate_mass("pull", cane, seed=0)
    assert not est.lower_bound and est.kg == pytest.approx(cane.mass, rel=0.02)
    np.testing.assert_allclose(est.details["grasp_point"], point)


def test_an_object_with_no_graspable_section_falls_back_to_its_keypoint():
    est = estimate_mass("reach", "step_box", seed=0)
    assert [a["grasp"] for a in est.details["attempts"]][-1] == "keypoint"
    assert est.lower_bound


def test_bad_mass_requests_fail_clearly():
    with pytest.raises(PerceptionError, match="torque_noise"):
        estimate_mass("pull", "hockey_stick", seed=0, torque_noise=-1.0)
    with pytest.raises(PerceptionError, match="grasp must be one of"):
        estimate_mass("pull", "hockey_stick", seed=0, grasp="anywhere")
    with pytest.raises(UnknownNameError):
        estimate_mass("juggle", "hockey_stick", seed=0)


def test_the_grasp_plan_stops_at_the_first_full_reading_and_keeps_the_largest_bound():
    def reading(kg, lifted):
        return MassEstimate(kg=kg, saturated=False, lifted=lifted, details={})

    def weigh_one(grasp):
        if grasp == "off":
            raise SimulationError("unstable")
        return {"end": reading(0.2, False), "tip": reading(0.3, False),
                "middle": reading(0.5, True), "never": reading(9.0, True)}[grasp]

    plan = [("a", "off"), ("b", "end"), ("c", "tip"), ("d", "middle"), ("e", "never")]
    best, attempts = best_reading(plan, weigh_one)
    assert best.kg == 0.5 and [a["grasp"] for a in attempts] == ["a", "b", "c", "d"]
    assert "error" in attempts[0] and attempts[2]["lower_bound"]
    best, _ = best_reading(plan[:3], weigh_one)
    assert best.kg == 0.3 and best.lower_bound
    with pytest.raises(SimulationError, match="unstable"):
        best_reading(plan[:1], weigh_one)
    with pytest.raises(PerceptionError, match="grasp plan is empty"):
        best_reading([], weigh_one)
