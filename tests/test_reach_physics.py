"""Tests for tasks/reach.py, skills/reach.py and spot.py: the reaching outcome comes from physics.

Each tool runs the reaching skill on seeds 0-9 once per module (shared by the assertions).
Every failure test names its physical cause and checks a measured metric that shows it, so a
variant that fails for another reason (or succeeds) is caught.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import toolanalogy_envs as te
from toolanalogy_envs.tasks.reach import ToolReachEnv

SEEDS = range(10)
ENV_ID = "ToolReach-v0"
LAYOUT = ToolReachEnv.layout
REACH = LAYOUT.success_distance  # [m]


def _rollouts(tool, seeds=SEEDS) -> list[te.RolloutResult]:
    return [te.rollout(ENV_ID, tool, seed=s) for s in seeds]


def _failures(results: list[te.RolloutResult]) -> list[te.RolloutResult]:
    return [r for r in results if not r.success and not r.unstable]


def _metric(results: list[te.RolloutResult], key: str) -> list[float]:
    return [r.metrics[key] for r in results]


@pytest.fixture(scope="module")
def step_box() -> list[te.RolloutResult]:
    return _rollouts("step_box")


@pytest.fixture(scope="module")
def low_box() -> list[te.RolloutResult]:
    return _rollouts("reach_low_box")


@pytest.fixture(scope="module")
def wide_box() -> list[te.RolloutResult]:
    return _rollouts("reach_wide_box")


@pytest.fixture(scope="module")
def small_top() -> list[te.RolloutResult]:
    return _rollouts("reach_small_top_stand")


@pytest.fixture(scope="module")
def tipping_stand() -> list[te.RolloutResult]:
    return _rollouts("reach_tipping_stand")


# ---------------------------------------------------------------------- the source tool
def test_step_box_lets_spot_reach_the_bottle_on_at_least_8_of_10_seeds(step_box):
    wins = [r for r in step_box if r.success]
    assert len(wins) >= 8, _metric(step_box, "grasp_distance")
    for r in wins:
        m = r.metrics
        assert m["grasp_distance"] <= REACH
        assert m["front_feet_on_platform"] == 2
        assert m["upright"] and m["body_tilt"] < np.deg2rad(30)  # the 20 cm step: about 19 deg
        assert m["front_feet_height"] > 0.15  # [m] the soles stand on the 20 cm top
        assert m["platform_front_gap"] < 0.02  # [m] pushed right up to the shelf, in the gap
        assert m["target_on_shelf"] and m["target_displacement"] < 0.03


def test_rollouts_report_wall_and_sim_time(step_box):
    for r in step_box:
        assert r.wall_time > 0 and r.sim_time > 1.0  # the reach (placement is part of reset)
        assert not r.unstable


def test_same_seed_gives_an_identical_rollout(step_box):
    again = te.rollout(ENV_ID, "step_box", seed=3)
    first = step_box[3]
    assert again.success == first.success
    for key, value in first.metrics.items():
        if key != "skill_wall_time":
            assert again.metrics[key] == value, key


def test_success_is_not_reported_before_the_arm_reaches():
    env = gym.make(ENV_ID).unwrapped
    _, info = env.reset(seed=0)
    # Spot stands upright on the box, but the stowed arm is far from the bottle.
    assert info["front_feet_on_platform"] == 2 and info["upright"]
    assert info["grasp_distance"] > 0.5
    assert info["is_success"] is False
    env.close()


# ---------------------------------------------------------------------- failures, by cause
def test_a_5cm_box_fails_because_it_leaves_the_bottle_out_of_the_arms_reach(low_box, step_box):
    failures = _failures(low_box)
    assert len(failures) >= 8, _metric(low_box, "grasp_distance")
    box_shoulder = np.mean(_metric(step_box, "shoulder_height"))
    for r in failures:
        m = r.metrics
        # Spot stands fine on the slab: both front feet on it, upright ...
        assert m["front_feet_on_platform"] == 2 and m["upright"]
        # ... but its shoulder is over 10 cm lower than on the step box, and even the IK plan
        # (arm at its workspace boundary) ends short of the bottle.
        assert m["shoulder_height"] < box_shoulder - 0.10
        assert m["ik_error"] > REACH and m["grasp_distance"] > REACH


def test_a_box_wider_than_the_gap_fails_because_it_jams_against_the_obstacles(wide_box):
    failures = _failures(wide_box)
    assert len(failures) >= 8, _metric(wide_box, "platform_front_gap")
    for r in failures:
        m = r.metrics
        # The push stopped it at the obstacles' front faces, 45 cm short of the shelf ...
        assert m["platform_front_gap"] > LAYOUT.obstacle_depth - 0.01
        # ... where Spot stands on it as high as on the step box, but 14 cm further back (its
        # walk ends at the box's far edge).
        assert m["front_feet_on_platform"] == 2 and m["front_feet_height"] > 0.15
        assert m["stance_front_x"] < LAYOUT.shelf_x - LAYOUT.obstacle_depth
        assert m["ik_error"] > REACH and m["grasp_distance"] > 2 * REACH


def test_a_top_narrower_than_the_stance_fails_because_the_feet_find_no_foothold(small_top):
    failures = _failures(small_top)
    assert len(failures) >= 8, _metric(small_top, "front_feet_height")
    for r in failures:
        m = r.metrics
        # The stepping controller aimed the feet at the 20 cm top (seen on Spot's midline) ...
        assert m["stance_step_height"] > 0.15
        # ... but the 14 cm top lies between feet 33 cm apart: they slid down to the floor.
        assert m["front_feet_on_platform"] == 0
        assert m["front_feet_height"] < 0.03  # [m] soles on the floor (soft foot contact)
        assert m["platform_tilt"] < np.deg2rad(5)  # the stand itself did not move
        assert m["grasp_distance"] > REACH


def test_a_narrow_footprint_stand_fails_because_it_tips_over_under_spot(tipping_stand, step_box):
    # The pedestal has the step box's height and top; only its footprint (a 4 cm post) differs.
    failures = _failures(tipping_stand)
    assert len(failures) >= 8, _metric(tipping_stand, "platform_tilt")
    box_feet = np.mean(_metric(step_box, "front_feet_height"))
    for r in failures:
        m = r.metrics
        # It stood (nearly) upright after the push; Spot's weight, 8 cm behind the post, tipped
        # it ...
        assert m["platform_tilt_placed"] < np.deg2rad(10)
        assert m["platform_tilt"] > np.deg2rad(30)
        # ... until its top's near edge hit the floor: the feet ride it down by 8 cm or more.
        assert m["front_feet_height"] < box_feet - 0.06
        assert m["grasp_distance"] > REACH


# ---------------------------------------------------------------------- the stepping controller
def test_the_stepping_controller_puts_the_front_feet_on_the_step_box_top():
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=1)
    stance = env.stance
    assert stance is not None
    assert stance.step_height == pytest.approx(0.20, abs=0.005)
    assert stance.ik_error < 1e-3  # the legs reach the planned footholds
    assert stance.front_x == pytest.approx(LAYOUT.shelf_x - LAYOUT.standoff, abs=0.011)
    assert np.degrees(stance.pitch) == pytest.approx(np.degrees(np.arcsin(0.2 / 0.5957)), abs=1)
    # After settling the feet are where the plan put them (up to the soft foot contact).
    feet = env.data.geom_xpos[env.foot_geom_ids]
    np.testing.assert_allclose(feet[:, :2], stance.feet[:, :2], atol=0.03)
    assert np.all(np.abs(feet[:, 2] - stance.feet[:, 2]) < 0.03)
    env.close()


def test_foot_contacts_agree_with_the_contact_list_for_every_geom_set():
    """One pass over the contacts serves several geom sets; each answer equals a check of
    every contact against that set (feet on the floor, on the platform, on arbitrary sets)."""
    env = ToolReachEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    m = env.model
    sets = [env.tool_geom_ids, env._floor_geoms, np.arange(m.ngeom),
            rng.choice(m.ngeom, m.ngeom // 2, replace=False)]
    feet = [int(g) for g in env.foot_geom_ids]
    answers = []
    for _ in range(25):
        env.step(rng.uniform(-1.0, 1.0, 7))
        pairs = [(int(c.geom1), int(c.geom2)) for c in (env.data.contact[i]
                                                         for i in range(env.data.ncon))]
        for geoms, got in zip(sets, env.foot_contacts_with(*sets), strict=True):
            inside = set(int(g) for g in geoms)
            expected = [any((a == foot and b in inside) or (b == foot and a in inside)
                            for a, b in pairs) for foot in feet]
            assert got.tolist() == expected
            assert env.foot_contacts(geoms).tolist() == expected
            answers.append(expected)
    assert any(any(a) for a in answers) and not all(all(a) for a in answers)
    env.close()
