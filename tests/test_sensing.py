"""Tests for perception/sensors.py, perception/segment.py and perception/lift.py: the sensor
models, segmentation from depth alone, and the weighing from measured signals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from toolanalogy_envs import make_tool
from toolanalogy_reasoner.editing import edit, features_for
from toolanalogy_reasoner.perception import (
    IDEAL,
    REALISTIC,
    CameraPose,
    DepthNoise,
    SimulatedScene,
    TorqueNoise,
    observe,
    observe_object,
)
from toolanalogy_reasoner.perception.lift import measured_reading, weigh
from toolanalogy_reasoner.perception.segment import fit_support_plane, segment_candidate
from toolanalogy_reasoner.perception.sensors import Sensing, projector_shadow

FOCAL = 289.7  # [px] the close-up camera's: 320 x 240 at 45 deg vertical field of view


# ----------------------------------------------------------------------------- depth model
def test_the_axial_noise_is_nguyens_fit():
    model = DepthNoise()
    # Nguyen et al. 2012: 0.0012 + 0.0019 (z - 0.4)^2 up to 60 deg, plus the angle term beyond
    assert model.axial_sigma(0.4) == pytest.approx(0.0012)
    assert model.axial_sigma(2.4) == pytest.approx(0.0012 + 0.0019 * 4.0)
    assert model.axial_sigma(1.0, np.radians(59.0)) == pytest.approx(model.axial_sigma(1.0))
    theta = np.radians(70.0)
    extra = 0.0001 / np.sqrt(1.0) * theta**2 / (np.pi / 2 - theta) ** 2
    assert model.axial_sigma(1.0, theta) == pytest.approx(model.axial_sigma(1.0) + extra)


def test_a_flat_wall_gets_the_models_spread_and_no_bias():
    depth = np.full((240, 320), 1.5)
    noisy = DepthNoise().apply(depth, FOCAL, np.random.default_rng(0))
    seen = noisy > 0
    assert seen.mean() > 0.99  # a plain wall has no edges, shadows or grazing pixels
    error = noisy[seen] - 1.5
    assert abs(error.mean()) < 2e-4
    assert error.std() == pytest.approx(DepthNoise().axial_sigma(1.5), rel=0.05)


def test_the_projector_shadow_lies_left_of_a_near_box_and_is_as_wide_as_the_disparity_step():
    depth = np.full((40, 200), 1.0)
    depth[:, 100:140] = 0.5  # a box 0.5 m nearer, columns 100-139
    shadow = projector_shadow(depth, depth > 0, FOCAL * 0.075)
    width = FOCAL * 0.075 * (1 / 0.5 - 1 / 1.0)  # [px] 21.7
    cols = np.flatnonzero(shadow[20])
    assert cols.max() == 99 and len(cols) == pytest.approx(width, abs=1.0)
    assert not shadow[:, 100:].any()  # the box itself and the wall right of it are lit


def test_edge_pixels_drop_at_the_stated_rate_and_the_draws_follow_the_generator():
    depth = np.full((100, 100), 1.0)
    depth[:, 50:] = 1.2  # a step of 5.5 native disparity pixels, no shadow (far side right)
    model = DepthNoise()
    a = model.apply(depth, FOCAL, np.random.default_rng(3))
    b = model.apply(depth, FOCAL, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    band = a[:, 48:52]  # two pixels each side of the step
    assert (band == 0).mean() == pytest.approx(model.edge_dropout, abs=0.08)
    assert (a[:, :40] > 0).all() and (a[:, 60:] > 0).all()
    assert not np.array_equal(a, model.apply(depth, FOCAL, np.random.default_rng(4)))


def test_torque_noise_has_its_white_spread_and_one_bias_per_lift():
    model, rng = TorqueNoise(), np.random.default_rng(0)
    bias = model.draw_bias(rng)
    measured = model.apply(np.zeros((20000, 7)), bias, rng)
    np.testing.assert_allclose(measured.mean(axis=0), bias, atol=0.002)
    np.testing.assert_allclose(measured.std(axis=0), model.white, rtol=0.03)
    biases = np.array([model.draw_bias(rng) for _ in range(2000)])
    assert biases.std() == pytest.approx(model.bias, rel=0.05)


# ----------------------------------------------------------------------------- segmentation
def test_ransac_finds_a_noisy_table_among_clutter_and_ignores_a_wall():
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(0, 1, (3000, 2)), rng.normal(0.002, 0.001, 3000)])
    wall = np.column_stack([np.full(4000, 0.5), rng.uniform(0, 1, 4000),
                            rng.uniform(0, 1, 4000)])  # more points, but vertical
    clutter = rng.uniform(0, 1, (500, 3))
    pts = np.vstack([table, wall, clutter])
    plane = fit_support_plane(pts, np.full(len(pts), 0.003), rng)
    assert plane is not None and plane.normal[2] > np.cos(np.radians(1.0))
    assert plane.height(np.array([[0.5, 0.5]]))[0] == pytest.approx(0.002, abs=5e-4)
    assert fit_support_plane(pts[:10], np.full(10, 0.003), rng) is None


@pytest.fixture(scope="module")
def stick_close_up():
    """The ideal close-up of the hockey stick (its camera and the simulator's mask)."""
    return observe_object("pull", "hockey_stick", seed=0)


def test_the_stick_is_found_from_depth_alone_without_the_puck(stick_close_up):
    ideal = stick_close_up
    with SimulatedScene("hockey_stick", "pull", sensing=REALISTIC) as scene:
        frame = scene.capture(0, ideal.camera)
    seg = segment_candidate(frame, REALISTIC.depth, np.random.default_rng(0))
    overlap = (seg.mask & ideal.mask).sum()
    # Measured: IoU 0.75, the loss being edge pixels (shadow, dropout, grazing side faces).
    assert overlap / (seg.mask | ideal.mask).sum() > 0.65
    assert overlap / seg.mask.sum() > 0.95  # what it keeps is the stick's
    assert abs(seg.support_height) < 0.002  # the table top is z = 0


def test_the_workspace_map_holds_the_puck_unless_told_not_to():
    """Realistic segmentation compares each frame with a map of the workspace as it was just
    before the candidate was put down (``Sensing.map_movables``, the default): the puck is in
    it, where it rests, so it is not new. With ``map_movables=False`` the map holds the
    furniture and the robot only, and the puck's pixels see the table behind it."""
    refs = {}
    for movables in (True, False):
        with SimulatedScene("hockey_stick", "pull",
                            sensing=Sensing(map_movables=movables)) as scene:
            refs[movables] = scene.capture(0, scene.fixed_camera()).reference
    nearer = refs[True] < refs[False] - 0.005  # the puck stands in front of the table
    assert nearer.sum() > 30  # it is in the overview camera's view (97 px measured)
    assert not (refs[True] > refs[False] + 1e-6).any()  # nothing else differs
    assert Sensing().map_movables and REALISTIC.map_movables


def test_a_thin_blade_hidden_behind_a_thick_shaft_is_joined_to_the_stick():
    """A stick edited to a thick shaft and a thin blade (a development draw, seed 7002, whose
    fit from pixels was 2.7 sweep steps off before the join): where the blade leaves the
    shaft its visible pixels lie behind the shaft's silhouette, centimetres deeper, and form a
    cluster of their own. Segmentation step 5 joins it, and what it adds is the stick's (but
    for edge pixels the lateral noise frays: measured 119 of 128)."""
    stick = make_tool("hockey_stick")
    feats = features_for(stick)
    sliders = {"shaft_length": 0.732, "blade_shaft_angle": -0.274, "blade_length": -0.467,
               "shaft_diameter": 0.338, "blade_width": -0.766, "blade_thickness": -0.526}
    truth = edit(stick, {feats[n]: v for n, v in sliders.items()})
    with SimulatedScene(truth, "pull", sensing=REALISTIC) as scene:
        camera = observe(scene, seed=1, n_points=None).camera
        frame = scene.capture(1, camera)
    with SimulatedScene(truth, "pull", sensing=IDEAL) as scene:
        true_mask = scene.capture(1, camera).object_mask
    masks = {join: segment_candidate(frame, REALISTIC.depth, np.random.default_rng(0),
                                     join_hidden=join).mask for join in (False, True)}
    added = masks[True] & ~masks[False]
    assert not (masks[False] & ~masks[True]).any()  # the join only adds
    assert added.sum() > 60  # measured: 128 pixels of blade
    assert (added & true_mask).sum() / added.sum() > 0.85
    recall = {j: (m & true_mask).sum() / true_mask.sum() for j, m in masks.items()}
    assert recall[True] > recall[False] + 0.01, recall


def test_a_realistic_cloud_lies_on_the_object_within_the_depth_noise(stick_close_up):
    import gymnasium as gym
    import trimesh
    from scipy.spatial import cKDTree

    real = observe_object("pull", "hockey_stick", seed=0, sensing=REALISTIC)
    env = gym.make("ToolPull-v0", tool="hockey_stick").unwrapped
    env.reset(seed=0)
    pos, rot = env.tool_pose()
    surface = trimesh.sample.sample_surface_even(env.tool.mesh, 20000, seed=0)[0] @ rot.T + pos
    dist, _ = cKDTree(surface).query(real.points)
    assert np.percentile(dist, 50) < 0.002 and np.percentile(dist, 99) < 0.006
    assert real.n_visible > 0.5 * stick_close_up.n_visible


# ----------------------------------------------------------------------------- weighing
@pytest.fixture(scope="module")
def stick_weighing():
    with SimulatedScene("hockey_stick", "pull", sensing=REALISTIC) as scene:
        return weigh(scene, seed=0)


def test_the_stick_is_weighed_from_measured_signals_within_the_sensor_noise(stick_weighing):
    est = stick_weighing
    assert est.lifted and not est.lower_bound and est.details["sensing"] == "realistic"
    assert est.details["held"] and est.details["raised"] > 0.05
    # 0.33 kg; the torque bias alone gives a spread of about 0.012 kg here
    assert est.kg == pytest.approx(0.33, abs=3 * est.details["bias_kg_sigma"])


def test_a_long_thin_stick_held_off_its_middle_gives_a_bound_below_its_mass():
    stick = make_tool("hockey_stick")
    table = features_for(stick)
    tool = edit(stick, {table["shaft_length"]: 1.0, table["shaft_diameter"]: -1.0})
    with SimulatedScene(tool, "pull", sensing=REALISTIC) as scene:
        est = weigh(scene, seed=0)
    # its middle lies beyond the arm's reach: held near the reach limit, its far end rests
    assert est.lower_bound and not est.details["raised"] > 0.02
    assert 0.0 < est.kg <= tool.mass


def test_fingers_that_closed_on_nothing_weigh_nothing(stick_weighing):
    # The same lift's log, with the finger gap of a grasp that missed: not held, so 0 kg.
    from toolanalogy_reasoner.perception.lift import _after_camera, _plans
    from toolanalogy_reasoner.perception.scene import LiftPlan

    with SimulatedScene("hockey_stick", "pull", sensing=REALISTIC) as scene:
        view = observe(scene, seed=0, n_points=None, where="weighing")
        _, grasp = _plans(scene, view, None)[0]
        record = scene.lift(0, LiftPlan(grasp.point, grasp.closing, grasp.top,
                                        _after_camera(view.camera)))
    full = measured_reading(record, view, REALISTIC)
    assert not full.lower_bound
    missed = dataclasses.replace(record, signals=dataclasses.replace(
        record.signals, grip=np.zeros_like(record.signals.grip), grip_closed=0.0))
    empty = measured_reading(missed, view, REALISTIC)
    assert empty.lower_bound and empty.kg == 0.0 and not empty.details["held"]


def test_the_realistic_weighing_is_refused_ideal_readouts_and_vice_versa():
    from toolanalogy_reasoner.perception import PerceptionError
    from toolanalogy_reasoner.perception.scene import LiftPlan

    with SimulatedScene("hockey_stick", "pull", sensing=IDEAL) as ideal:
        with pytest.raises(PerceptionError, match="ideal_weighing"):
            ideal.lift(0, LiftPlan(np.zeros(3), np.array([0.0, 1.0, 0.0]), 0.05))
        with pytest.raises(PerceptionError, match="grasp_point"):
            weigh(ideal, seed=0)
    pose = CameraPose.look_at([1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    with SimulatedScene("hockey_stick", "pull", sensing=REALISTIC) as real:
        with pytest.raises(PerceptionError, match="depth_noise"):
            observe(real, seed=0, camera=pose, depth_noise=0.001)
