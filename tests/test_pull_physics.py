"""Tests for tasks/pull.py and skills/pull.py: the pulling outcome comes from the physics.

Each tool runs the keypoint skill on seeds 0-9 once per module (shared by the assertions).
Every failure test names its physical cause and checks a measured metric that shows it, so
a variant that fails for another reason (or succeeds) is caught.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import toolanalogy_envs as te
from toolanalogy_envs.skills.geometry import handle_axis, tool_surface_points
from toolanalogy_envs.skills.pull import PullSkill
from toolanalogy_envs.tasks.pull import REACH_RADIUS, ToolPullEnv

SEEDS = range(10)
ENV_ID = "ToolPull-v0"


def _rollouts(tool: str, mass: float | None = None) -> list[te.RolloutResult]:
    return [te.rollout(ENV_ID, tool, seed=s, mass=mass) for s in SEEDS]


def _failures(results: list[te.RolloutResult]) -> list[te.RolloutResult]:
    return [r for r in results if not r.success and not r.unstable]


@pytest.fixture(scope="module")
def hockey() -> list[te.RolloutResult]:
    return _rollouts("hockey_stick")


@pytest.fixture(scope="module")
def short_shaft() -> list[te.RolloutResult]:
    return _rollouts("pull_short_shaft_stick")


@pytest.fixture(scope="module")
def straight_rod() -> list[te.RolloutResult]:
    return _rollouts("pull_straight_rod")


@pytest.fixture(scope="module")
def heavy() -> list[te.RolloutResult]:
    return _rollouts("hockey_stick", mass=6.0)


@pytest.fixture(scope="module")
def thick_handle() -> list[te.RolloutResult]:
    return _rollouts("pull_thick_handle_stick")


# ---------------------------------------------------------------------- the source tool
def test_hockey_stick_pulls_the_puck_into_reach_on_at_least_8_of_10_seeds(hockey):
    wins = [r for r in hockey if r.success]
    assert len(wins) >= 8, [r.metrics["puck_radius"] for r in hockey]
    for r in wins:
        assert r.metrics["puck_radius"] <= REACH_RADIUS
        assert r.metrics["puck_pulled"] > 0.2  # [m] it started 0.95-1.05 m out
        assert r.metrics["tool_held_ever"]
        assert r.metrics["contact_beyond_puck"] > 0.0  # the blade really got behind it
        assert r.metrics["lift_clearance"] > 0.05  # the fingers carried the stick clear


def test_the_source_stick_hangs_nearly_level_in_a_friction_grasp(hockey):
    # The grip is real friction: a few degrees of droop, the fingers on a 2.4 cm shaft.
    for r in hockey:
        assert abs(r.metrics["tool_tilt"]) < 5.0  # [deg]
        assert 0.018 < r.metrics["grasp_width"] < 0.0245  # [m]


def test_rollouts_report_wall_and_sim_time(hockey):
    for r in hockey:
        assert r.wall_time > 0 and r.sim_time > 1.0
        assert not r.unstable


# ---------------------------------------------------------------------- counterfactual tools
def test_a_10_cm_shaft_is_too_short_to_put_the_blade_behind_the_puck(short_shaft):
    # The arm stretches as far as it can, but the contact keypoint stays on the robot's side
    # of the puck, so the pull moves nothing.
    short = [r for r in _failures(short_shaft) if r.metrics["contact_beyond_puck"] < 0.0]
    assert len(short) >= 8, [r.metrics["contact_beyond_puck"] for r in short_shaft]
    for r in short:
        assert r.metrics["tool_held_ever"]  # it was grasped and carried: reach is the cause
        assert r.metrics["puck_pulled"] < 0.05  # [m]


def test_a_straight_rod_without_a_blade_slides_past_the_puck(straight_rod):
    # The rod's tip gets behind the puck and the rod is held, but with no blade across the
    # pulling direction nothing hooks the puck: it is at most nudged aside.
    slid = [r for r in _failures(straight_rod)
            if r.metrics["contact_beyond_puck"] > 0.0 and r.metrics["tool_held_ever"]]
    assert len(slid) >= 8, [r.metrics for r in straight_rod]
    for r in slid:
        assert r.metrics["puck_pulled"] < 0.05  # [m]


def test_a_6_kg_stick_turns_in_the_grasp_and_never_leaves_the_table(heavy, hockey):
    # Its weight moment about the grasp (~16 N m) beats the fingers' friction and the 12 N m
    # wrist: the stick pivots in the fingers and its blade stays on the table.
    assert all(r.mass == pytest.approx(6.0) for r in heavy)
    dropped = [r for r in _failures(heavy)
               if r.metrics["lift_clearance"] < 0.01 and r.metrics["tool_tilt"] > 10.0]
    assert len(dropped) >= 8, [(r.metrics["lift_clearance"], r.metrics["tool_tilt"]) for r in heavy]
    # A seed may count as held for a moment while the stick starts to turn; most never are.
    held = [r.seed for r in dropped if r.metrics["tool_held_ever"]]
    assert len(held) <= 2, held
    for r in dropped:
        assert r.metrics["puck_pulled"] < 0.05  # [m]
    # The same geometry at 0.33 kg is lifted clear: mass alone makes the difference.
    assert min(r.metrics["lift_clearance"] for r in hockey) > 0.05


def test_a_handle_thicker_than_the_open_gripper_cannot_be_grasped(thick_handle):
    # A 10 cm shaft does not fit between fingers that open to 8 cm: they cannot pass the level
    # where it is 8 cm wide, so they pinch its top cap, which slips out of them under the lift
    # on most seeds (and is held too high to place the blade where it is).
    tool = te.make_tool("pull_thick_handle_stick")
    assert 2 * tool.assembly.parts["shaft"].shape.radius > 0.08
    failures = _failures(thick_handle)
    assert len(failures) >= 8, [r.metrics for r in thick_handle]
    never_carried = [r for r in failures
                     if not r.metrics["tool_held_ever"] and r.metrics["lift_clearance"] < 0.01]
    assert len(never_carried) >= 6, [r.metrics for r in thick_handle]
    for r in failures:
        assert r.metrics["grasp_width"] < 0.08  # [m] the fingers closed on the cap, not around
        assert r.metrics["puck_displacement"] < 0.05  # [m]


# ---------------------------------------------------------------------- no tool use, no success
@pytest.fixture(scope="module")
def env() -> ToolPullEnv:
    env = gym.make(ENV_ID).unwrapped
    yield env
    env.close()


def test_the_skill_with_an_open_hand_never_holds_the_tool_and_never_succeeds(env):
    for seed in range(3):
        env.reset(seed=seed)
        metrics = PullSkill(env, grasp=False).run()
        info = env.evaluate()
        assert not info["is_success"]
        assert not info["tool_held_ever"]
        assert metrics["lift_clearance"] < 0.01  # [m] the tool stayed on the table


def test_zero_actions_never_move_the_puck_and_never_succeed(env):
    zero = np.zeros(env.action_space.shape)
    for seed in range(3):
        env.reset(seed=seed)
        start = env.puck_start
        for _ in range(50):
            _, _, terminated, _, info = env.step(zero)
            assert not info["is_success"]
            assert not terminated
        assert info["puck_displacement"] < 1e-3  # [m]
        np.testing.assert_allclose(env.puck_pose()[0][:2], start[:2], atol=1e-3)


def test_a_puck_put_inside_the_reach_line_by_hand_is_no_success(env):
    # Success needs tool use: the puck inside the line and moved, but no tool was ever held.
    env.reset(seed=0)
    q = env.data.qpos
    q[env._puck_qadr:env._puck_qadr + 2] = (0.5, 0.0)
    env.physics_step(10)
    info = env.evaluate()
    assert info["puck_in_reach"] and info["puck_displacement"] > 0.4
    assert not info["is_success"]


# ---------------------------------------------------------------------- RL interface
def test_reward_terms_add_up_to_the_reward_and_are_documented(env):
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(10):
        _, reward, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        terms = info["reward_terms"]
        assert set(terms) == {"reach", "hold", "place", "pull", "success"}
        assert reward == pytest.approx(sum(terms.values()))
        for name in terms:
            assert f"``{name}``" in ToolPullEnv.__doc__


def test_observation_holds_puck_pose_and_world_keypoints_at_the_documented_indices(env):
    obs, _ = env.reset(seed=2)
    assert obs.shape == (45,)
    kps = env.tool_keypoints_world()
    np.testing.assert_allclose(obs[29:32], kps["grasp"])
    np.testing.assert_allclose(obs[32:35], kps["contact"])
    np.testing.assert_allclose(obs[35:38], env.puck_pose()[0])
    np.testing.assert_allclose(obs[22:25], env.tool_pose()[0])


def test_reset_draws_puck_and_tool_within_their_10_cm_squares(env):
    lay = env.layout
    for seed in range(20):
        env.reset(seed=seed)
        puck = env.puck_pose()[0]
        pos, rot = env.tool_pose()
        near_x = float(np.min(env.tool.mesh.vertices @ rot[0] + pos[0]))  # the tool's near end
        grasp_y = env.tool_keypoints_world()["grasp"][1]
        assert np.all(np.abs(puck[:2] - lay.puck_center) <= lay.placement_half_range + 1e-9)
        assert abs(near_x - lay.tool_center[0]) <= lay.placement_half_range + 1e-9
        assert abs(grasp_y - lay.tool_center[1]) <= lay.placement_half_range + 1e-9
        assert np.hypot(*puck[:2]) > 0.9  # beyond the arm's ~0.8 m top-down reach


def test_the_same_seed_gives_the_same_skill_rollout():
    a = te.rollout(ENV_ID, "hockey_stick", seed=4)
    b = te.rollout(ENV_ID, "hockey_stick", seed=4)
    assert a.success == b.success
    assert a.metrics == b.metrics


# ---------------------------------------------------------------------- the tool and the skill
def test_hockey_stick_matches_its_spec():
    tool = te.make_tool("hockey_stick")
    assert tool.mass == pytest.approx(0.33)
    assert set(tool.parts) == {"shaft", "blade"}
    shaft, blade = tool.assembly.parts["shaft"].shape, tool.assembly.parts["blade"].shape
    assert shaft.length + blade.size[0] == pytest.approx(0.62)
    assert blade.size[0] == pytest.approx(0.2)
    assert tool.keypoints["grasp"][0] < 0.1  # near the shaft's free end
    contact = [tool.keypoints["contact"]]
    _, distance, _ = trimesh.proximity.closest_point(tool.parts["blade"], contact)
    assert distance[0] < 1e-6  # the contact keypoint lies on the blade's face


def test_handle_axis_follows_the_shaft_even_when_the_shaft_is_thick():
    for name in ("hockey_stick", "pull_thick_handle_stick", "pull_straight_rod"):
        tool = te.make_tool(name)
        axis = handle_axis(tool_surface_points(tool), tool.keypoints["grasp"])
        assert abs(axis[0]) > 0.99, (name, axis)


# ---------------------------------------------------------------------- long tools, at an angle
def _long_hooked_stick() -> te.Tool:
    from toolanalogy_envs.objects.sources import hockey_stick_assembly

    return te.Tool.from_assembly(hockey_stick_assembly(shaft_length=0.80), mass=0.33,
                                 name="test_long_hooked_stick")


@pytest.fixture(scope="module")
def long_hooked() -> list[te.RolloutResult]:
    tool = _long_hooked_stick()
    return [te.rollout(ENV_ID, tool, seed=s) for s in SEEDS]


def test_a_long_hooked_stick_is_held_at_an_angle_and_still_pulls_the_puck_in(long_hooked, hockey):
    # Grasp -> contact is ~0.7 m: pulled radially the hand would have to pass ~0.1 m from the
    # robot's axis. The skill turns the pulling line instead, so the arm can follow it.
    wins = [r for r in long_hooked if r.success]
    assert len(wins) >= 8, [(r.metrics["puck_radius"], r.metrics["pull_yaw"])
                            for r in long_hooked]
    for r in wins:
        assert abs(r.metrics["pull_yaw"]) > 5.0  # [deg] not the radial pull
        assert r.metrics["reach_margin"] >= 0.0
        assert r.metrics["puck_pulled"] > 0.2  # [m]
    # The short source stick fits almost radially: its behaviour is kept.
    assert all(abs(r.metrics["pull_yaw"]) <= 3.0 for r in hockey)


def test_the_pull_yaw_is_the_smallest_that_keeps_the_hand_in_the_workspace(env):
    # Geometry only: with the returned yaw the planned TCP stays within the configured radii,
    # and 1 deg less in the same sense would not.
    env.reset(seed=0)
    skill = PullSkill(env)
    cfg = skill.config
    puck = np.array([1.0, 0.0])
    rel_tcp = np.array([-0.75, 0.0])  # the hand 0.75 m behind the contact, along the handle
    land = np.array([cfg.behind_margin + env.layout.puck_radius, 0.0])
    yaw, length, margin = skill._choose_pull_yaw(puck, rel_tcp, land, np.zeros(2), 1.0,
                                                 lambda points, yaw: True)
    assert margin >= 0.0 and 5.0 < np.degrees(yaw) < 45.0

    def closest_hand(angle: float) -> float:
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        d = rot @ puck
        path = np.linspace(0.0, 1.0, 101)[:, None]
        hands = puck + rot @ land + rot @ rel_tcp - path * d * length
        return float(np.linalg.norm(hands, axis=1).min())

    assert closest_hand(yaw) >= cfg.hand_min_radius
    assert closest_hand(yaw - np.radians(1.0)) < cfg.hand_min_radius


def test_a_tool_moved_without_time_passing_is_no_longer_held():
    """The per-state memo of contact queries is keyed on the state, not on the sim time alone:
    the tool moved out of the hand with mj_forward at the same time is seen as not held."""
    import mujoco

    env = ToolPullEnv(start="tool_in_hand")
    env.reset(seed=0)
    assert env.tool_held()
    time = env.data.time
    env.data.qpos[env._tool_qadr + 1] += 0.4  # 40 cm sideways, out of the fingers
    mujoco.mj_forward(env.model, env.data)
    assert env.data.time == time and not env.tool_held()
    env.close()
