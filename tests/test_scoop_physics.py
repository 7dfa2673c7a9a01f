"""Tests for tasks/scoop.py and skills/scoop.py: the scooping outcome comes from the physics.

Each tool runs the keypoint skill on seeds 0-9 once per module (shared by the assertions).
Every failure test names its physical cause and checks a measured metric that shows it, so
a variant that fails for another reason (or succeeds) is caught.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import toolanalogy_envs as te
from toolanalogy_envs.tasks.scoop import ScoopLayout, ToolScoopEnv, settled_candy_offsets

SEEDS = range(10)
ENV_ID = "ToolScoop-v0"
WRIST_LIMIT = 12.0  # [N m] Menagerie's force range of Panda joints 5-7


def _rollouts(tool: str) -> list[te.RolloutResult]:
    return [te.rollout(ENV_ID, tool, seed=s) for s in SEEDS]


def _failures(results: list[te.RolloutResult]) -> list[te.RolloutResult]:
    return [r for r in results if not r.success and not r.unstable]


@pytest.fixture(scope="module")
def spoon() -> list[te.RolloutResult]:
    return _rollouts("wooden_spoon")


@pytest.fixture(scope="module")
def flat_rod() -> list[te.RolloutResult]:
    return _rollouts("scoop_flat_rod")


@pytest.fixture(scope="module")
def flat_scraper() -> list[te.RolloutResult]:
    return _rollouts("scoop_flat_scraper")


@pytest.fixture(scope="module")
def thick_handle() -> list[te.RolloutResult]:
    return _rollouts("scoop_thick_handle_spoon")


@pytest.fixture(scope="module")
def heavy() -> list[te.RolloutResult]:
    return _rollouts("scoop_heavy_spoon")


@pytest.fixture(scope="module")
def env() -> ToolScoopEnv:
    env = ToolScoopEnv()
    yield env
    env.close()


# ---------------------------------------------------------------------- the source tool
def test_wooden_spoon_scoops_candies_on_at_least_7_of_10_seeds(spoon):
    wins = [r for r in spoon if r.success]
    assert len(wins) >= 7, [r.metrics["candies_scooped"] for r in spoon]
    for r in wins:
        assert r.metrics["candies_scooped"] >= 1
        assert r.metrics["max_candies_on_tool"] >= 1  # step 4 really reached the pile
        assert r.metrics["grasp_lost_in"] == ""  # held by friction from grasp to the end
        # The success margin: a scooped candy's bottom is >= 2 cm above the rim.
        assert r.metrics["highest_candy_above_rim"] >= ScoopLayout().success_margin
        assert r.metrics["candies_in_gripper"] == 0


def test_the_spoon_stays_in_a_friction_grasp_well_inside_the_wrist_limit(spoon):
    # Reference values for the heavy-spoon test: the 50 g spoon turns little in the fingers
    # and the wrist joints never reach their 12 N m limit.
    for r in spoon:
        assert r.metrics["grasp_slip_angle"] < 0.3  # [rad]
        assert r.metrics["wrist_peak_torque"] < 0.75 * WRIST_LIMIT
        assert 0.015 < r.metrics["grip_width_closed"] < 0.021  # [m] fingers on the 2 cm handle
        assert r.metrics["tool_lift"] > 0.1  # [m]


def test_rollouts_report_wall_and_sim_time(spoon):
    for r in spoon:
        assert r.wall_time > 0 and r.sim_time > 5.0
        assert not r.unstable


def test_the_same_seed_gives_the_same_scoop(spoon):
    again = te.rollout(ENV_ID, "wooden_spoon", seed=0)
    assert again.success == spoon[0].success
    assert again.metrics == spoon[0].metrics


# ---------------------------------------------------------------------- failures
def test_flat_rod_fails_because_a_round_rod_cannot_carry_candies(flat_rod):
    """A 1.6 cm rod dips into the pile and pushes candies aside, but its round top holds none:
    nothing lies on it when it comes out, although it was grasped and moved like the spoon."""
    fails = _failures(flat_rod)
    assert len(fails) >= 8
    for r in fails:
        assert r.metrics["grasp_lost_in"] == ""  # not a grasp failure
        assert r.metrics["touched_candy"]
        assert r.metrics["candies_on_tool"] == 0
        assert r.metrics["highest_candy_above_rim"] < 0.0  # no candy left the bowl


def test_flat_scraper_fails_because_candies_roll_off_a_head_without_concavity(flat_scraper,
                                                                            spoon):
    """The flat head has the spoon's outline and sweep: candies do get onto it (several touch
    it during the sweep) but, with no hollow to sit in, they roll off before it is level and
    lifted. The spoon ends with candies resting on it."""
    fails = _failures(flat_scraper)
    assert len(fails) >= 8
    for r in fails:
        assert r.metrics["grasp_lost_in"] == ""
        assert r.metrics["max_candies_on_tool"] >= 3  # they were on the head ...
        assert r.metrics["candies_on_tool"] == 0  # ... and rolled off
    assert np.median([r.metrics["candies_on_tool"] for r in spoon]) >= 2


def test_thick_handle_fails_because_the_open_gripper_cannot_straddle_it(thick_handle):
    """The handle is 9 cm across; the gripper opens 8 cm. The fingers come down on top of it
    instead of around it, stay blocked at (nearly) full opening, and lift nothing."""
    fails = _failures(thick_handle)
    assert len(fails) >= 8
    for r in fails:
        assert r.metrics["grip_width_closed"] > 0.07 or r.metrics["grip_width_closed"] < 0.005
        assert r.metrics["tool_lift"] < 0.02  # [m] the tool stayed on the table
        assert r.metrics["max_candies_on_tool"] == 0


def test_heavy_spoon_fails_because_it_is_too_heavy_to_rotate_and_lift(heavy):
    """At 5 kg the spoon's weight moment about the grasp (5 kg x 9.81 N/kg x 0.06 m = 2.9 N m)
    is more than the 100 N pinch can resist, and lifting and turning it drives the wrist
    joints to (or within 10 % of) their 12 N m limit: the spoon swings round in the fingers
    before it reaches the bowl, so it never dips. (The 50 g spoon turns under 0.3 rad in the
    fingers and loads the wrist to under 9 N m.)"""
    fails = _failures(heavy)
    assert len(fails) >= 8
    for r in fails:
        assert r.metrics["wrist_peak_torque"] >= 0.9 * WRIST_LIMIT  # vs < 0.75 for 50 g
        assert r.metrics["grasp_slip_angle"] > 0.5  # [rad] vs < 0.3 for the 50 g spoon
        assert r.metrics["max_candies_on_tool"] == 0


# ---------------------------------------------------------------------- the success test
def test_the_pile_starts_settled_asleep_and_inside_the_bowl(env):
    env.reset(seed=1)
    lay = env.layout
    pos = env.candy_positions()
    radial = np.linalg.norm(pos[:, :2] - env.bowl_position[:2], axis=1)
    assert lay.candy_count >= 20
    assert np.all(radial < lay.rim_radius) and np.all(pos[:, 2] < env.rim_height)
    candy_trees = env.model.body_treeid[env._candy_body]
    assert not env.data.tree_awake[candy_trees].any()
    # Asleep, the pile has no contacts at all: it costs nothing until the tool touches it.
    env.physics_step(5)
    assert not np.isin(env._contact_pairs(), env.candy_geom_ids).any()
    offsets = settled_candy_offsets(lay, env.model.opt.timestep)
    np.testing.assert_allclose(pos - env.bowl_position, offsets, atol=1e-9)


def test_nothing_counts_as_scooped_at_the_start(env):
    _, info = env.reset(seed=2)
    assert not info["is_success"]
    assert info["candies_scooped"] == 0 and info["candies_above_rim"] == 0


def test_reset_moves_bowl_and_tool_within_5_cm(env):
    bowls, tools = [], []
    for seed in range(6):
        env.reset(seed=seed)
        bowls.append(env.bowl_position[:2])
        pos, rot = env.tool_pose()
        near_x = float(np.min(env.tool.mesh.vertices @ rot[0] + pos[0]))  # the tool's near end
        tools.append((near_x, env.tool_keypoints_world()["grasp"][1]))
    for points, nominal in ((bowls, env.layout.bowl_xy), (tools, env.layout.tool_xy)):
        offsets = np.array(points) - np.asarray(nominal)
        assert np.all(np.abs(offsets) <= env.layout.placement_range / 2 + 1e-9)
        assert np.ptp(offsets[:, 0]) > 0.01  # it really varies


def _place_candy(env: ToolScoopEnv, index: int, position: np.ndarray) -> None:
    qadr, vadr = env._candy_qadr[index], env._candy_vadr[index]
    env.data.qpos[qadr:qadr + 3] = position
    env.data.qpos[qadr + 3:qadr + 7] = (1.0, 0.0, 0.0, 0.0)
    env.data.qvel[vadr:vadr + 6] = 0.0
    mujoco.mj_forward(env.model, env.data)


def test_a_candy_pinched_in_the_gripper_does_not_count(env):
    env.reset(seed=0)
    env.set_gripper(0.2)  # 1.6 cm apart, just wider than a candy
    env.physics_step(150)
    tcp, _ = env.tcp_pose()  # the home pose holds the hand far above the rim
    _place_candy(env, 0, tcp)
    for i in range(1, 21):  # close the fingers on it at the hand's speed
        env.set_gripper(0.2 * (1.0 - i / 20))
        env.physics_step(2)
    env.physics_step(100)
    info = env.evaluate()
    assert info["candies_in_gripper"] >= 1 and info["candies_above_rim"] >= 1
    assert info["candies_scooped"] == 0 and not info["is_success"]


def test_a_candy_thrown_out_of_the_bowl_does_not_count(env):
    env.reset(seed=0)
    outside = env.bowl_position + np.array([0.0, 0.2, env.layout.candy_radius])
    _place_candy(env, 3, outside)
    env.physics_step(50)
    info = env.evaluate()
    assert info["candies_spilled"] == 1
    assert not info["is_success"]


def _same_evaluation(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_the_cached_evaluation_equals_a_fresh_one_at_every_step():
    """The pile's metrics are cached on the candies' positions (the pile rests most of an
    episode): at every step, resting or disturbed, they equal a computation from scratch."""
    env = ToolScoopEnv(start="tool_in_hand")
    rng = np.random.default_rng(3)
    env.reset(seed=4)
    changed = 0
    for t in range(60):
        if t in (10, 30):  # disturb the pile: one candy out of the bowl, one onto the rim
            offset = (0.0, 0.2, 0.01) if t == 10 else (env.layout.rim_radius, 0.0, 0.08)
            _place_candy(env, t // 10, env.bowl_position + np.array(offset))
        before = env._pile_cache
        env.step(rng.uniform(-1.0, 1.0, 7) * (1.0, 1.0, 1.0, 0.2, 0.2, 0.2, 1.0))
        cached = env.evaluate()
        changed += env._pile_cache is not before
        env._pile_cache, env._memo_time = None, None
        assert _same_evaluation(cached, env.evaluate()), t
    assert changed >= 3  # the cache was refilled when the pile moved, not only at the start
    env.close()


def test_a_state_set_without_time_passing_is_evaluated_anew():
    """A candy moved along the table with mj_forward at the same sim time and the same contact
    count (as skills and users move bodies) changes the evaluation; a cache keyed on the time
    and the contact count alone would repeat the old one."""
    env = ToolScoopEnv(start="tool_in_hand")
    env.reset(seed=4)
    env.step(np.zeros(7))
    _place_candy(env, 0, env.bowl_position + np.array((0.0, 0.3, 0.005)))  # out on the table
    first = env.evaluate()
    time, ncon = env.data.time, env.data.ncon
    _place_candy(env, 0, env.bowl_position + np.array((0.05, 0.3, 0.005)))  # 5 cm along it
    assert (env.data.time, env.data.ncon) == (time, ncon)  # what the old key saw: no change
    moved = env.evaluate()
    shift = moved["mean_candy_offset"] - first["mean_candy_offset"]
    np.testing.assert_allclose(shift, (0.05 / env.layout.candy_count, 0.0, 0.0), atol=1e-9)
    env._pile_cache, env._memo_time = None, None
    assert _same_evaluation(moved, env.evaluate())
    env.close()


# ---------------------------------------------------------------------- the grasp direction
def test_fingers_close_across_a_cup_rim_and_hold_it_through_the_lift():
    """At a rim keypoint grasp->contact runs along the rim; the fingers must close across the
    wall (from the local surface) and lift the cup without it turning over in the hand."""
    for seed in (0, 1):
        m = te.rollout(ENV_ID, "plastic_cup", seed=seed).metrics
        assert m["grasp_closing_angle"] > 1.2  # [rad] turned from across grasp->contact
        assert m["held_after_lift"] and m["tool_lift"] > 0.05  # [m]
        assert m["grasp_slip_angle"] < 1.0  # [rad] it turned 1.6-1.8 rad with the old grasp


def test_a_stick_handle_keeps_the_closing_direction_across_grasp_to_contact(spoon):
    for r in spoon:
        assert r.metrics["grasp_closing_angle"] < 0.1  # [rad]
