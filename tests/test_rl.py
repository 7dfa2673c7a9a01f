"""Tests for distributions.py, tool_observation.py and the RL options of base.py and panda.py:
tool distributions per episode, the model cache, the tool-geometry observation, start modes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import toolanalogy_envs as te
from toolanalogy_envs.distributions import TOOL_SETS, ToolChoice, tool_distribution
from toolanalogy_envs.objects import tool_names
from toolanalogy_envs.tool_observation import TOOL_FEATURE_HEADER, farthest_points, tool_geometry

PULL_TOOLS = ["hockey_stick", "zoo_l_hook", "pull_straight_rod"]


def _stick(length: float) -> te.Tool:
    mesh = trimesh.creation.box(extents=(length, 0.025, 0.025))
    mesh.apply_translation((length / 2, 0.0, 0.0))
    return te.Tool.from_trimesh(mesh, mass=0.3, name=f"stick{length:.3f}",
                                keypoints={"grasp": (0.05, 0, 0), "contact": (length - 0.01, 0, 0)})


def _tools_over_resets(env, seeds) -> list[str]:
    return [env.reset(seed=int(s))[1]["tool"] for s in seeds]


def test_a_tool_list_gives_different_tools_across_resets_with_fixed_spaces():
    env = gym.make("ToolPull-v0", tool=PULL_TOOLS)
    space = env.observation_space
    seen, shapes = set(), set()
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        seen.add(info["tool"])
        shapes.add(obs.shape)
        assert env.unwrapped.tool.name == info["tool"]
        assert env.observation_space is space and space.contains(obs)
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert info["tool"] == env.unwrapped.tool.name and space.contains(obs)
    env.close()
    assert len(seen) >= 2 and seen <= set(PULL_TOOLS)
    assert shapes == {space.shape}


def test_tool_draws_and_episodes_are_deterministic_per_seed():
    a = gym.make("ToolPull-v0", tool=PULL_TOOLS)
    b = gym.make("ToolPull-v0", tool=PULL_TOOLS)
    assert _tools_over_resets(a, range(6)) == _tools_over_resets(b, range(6))
    obs_a, _ = a.reset(seed=11)
    obs_b, _ = b.reset(seed=11)
    np.testing.assert_array_equal(obs_a, obs_b)
    action = np.linspace(-1, 1, 7)
    np.testing.assert_array_equal(a.step(action)[0], b.step(action)[0])
    a.close()
    b.close()


def test_a_cached_model_gives_the_same_episode_as_a_fresh_env():
    # Switch away and back: the cached model and data must not carry state over.
    env = gym.make("ToolPull-v0", tool=PULL_TOOLS)
    env.reset(seed=0, options={"tool": "zoo_l_hook"})
    for _ in range(3):
        env.step(np.ones(7))
    env.reset(seed=0, options={"tool": "hockey_stick"})
    obs, info = env.reset(seed=5, options={"tool": "zoo_l_hook"})
    assert info["tool"] == "zoo_l_hook" and env.unwrapped.rebuild_time < 0.05
    fresh = gym.make("ToolPull-v0", tool="zoo_l_hook")
    obs_f, _ = fresh.reset(seed=5)
    np.testing.assert_array_equal(obs, obs_f)
    for _ in range(3):
        action = np.full(7, 0.5)
        np.testing.assert_array_equal(env.step(action)[0], fresh.step(action)[0])
    env.close()
    fresh.close()


def test_the_model_cache_is_bounded_and_reuses_models():
    env = gym.make("ToolPull-v0", tool=PULL_TOOLS, model_cache_size=2).unwrapped
    env.reset(seed=0, options={"tool": "hockey_stick"})
    first = env.mj_spec
    env.reset(seed=0, options={"tool": "zoo_l_hook"})
    second = env.mj_spec
    env.reset(seed=0, options={"tool": "hockey_stick"})
    assert env.mj_spec is first  # served from the cache: not built again
    env.reset(seed=0, options={"tool": "pull_straight_rod"})  # evicts zoo_l_hook
    assert len(env._models) == 2
    env.reset(seed=0, options={"tool": "hockey_stick"})
    assert env.mj_spec is first
    env.reset(seed=0, options={"tool": "zoo_l_hook"})
    assert env.mj_spec is not second  # evicted, so built again
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_a_vector_env_gives_different_tools_per_sub_env(mode):
    def draw(seed):
        envs = gym.make_vec("ToolPull-v0", num_envs=3, vectorization_mode=mode, tool=PULL_TOOLS)
        obs, info = envs.reset(seed=seed)
        tools = [list(info["tool"])]
        assert obs.shape == (3, *envs.single_observation_space.shape)
        space = envs.single_observation_space
        for _ in range(2):
            obs, _, _, _, info = envs.step(envs.action_space.sample())
            assert all(space.contains(o) for o in obs)
        obs, info = envs.reset(seed=seed + 100)
        tools.append(list(info["tool"]))
        envs.close()
        return tools

    first = draw(3)
    assert first == draw(3)  # deterministic per seed
    assert len({t for row in first for t in row}) >= 2  # across sub-envs and resets
    assert len(set(first[0])) >= 2 or len(set(first[1])) >= 2  # sub-envs differ


def test_built_in_sets_are_the_tasks_registered_tools():
    for name, role in TOOL_SETS.items():
        assert name not in tool_names()  # a set name never shadows a tool name
        dist = tool_distribution(name, "pull", te.make_tool)
        assert isinstance(dist, ToolChoice)
        assert dist.names == tool_names(task="pull", role=role)
    env = gym.make("ToolReach-v0", tool="variants").unwrapped
    assert env.tool.name in tool_names(task="reach", role="variant")
    env.close()


def test_bad_tool_distributions_say_what_to_do():
    with pytest.raises(te.ToolError, match="toolanalogy_reasoner"):
        gym.make("ToolPull-v0", tool="edits")
    with pytest.raises(te.ToolError, match="at least one tool"):
        gym.make("ToolPull-v0", tool=[])
    with pytest.raises(te.UnknownNameError):
        gym.make("ToolPull-v0", tool=["hockey_stick", "no_such_tool"])
    with pytest.raises(te.ToolError, match="returned 42"):
        gym.make("ToolPull-v0", tool=lambda rng: 42)
    with pytest.raises(te.ToolError, match="weights"):
        ToolChoice([te.make_tool("hockey_stick")], weights=[-1.0])


def test_a_callable_draws_each_episodes_tool_from_the_env_generator():
    env = gym.make("ToolPull-v0", tool=lambda rng: _stick(float(rng.uniform(0.4, 0.7))),
                   model_cache_size=3).unwrapped
    lengths = []
    for seed in (0, 1, 2, 3, 0):
        env.reset(seed=seed)
        lengths.append(float(env.tool.extent[0]))
        assert len(env._models) <= 3
    assert len(set(np.round(lengths[:4], 6))) == 4
    assert lengths[0] == pytest.approx(lengths[4])  # same seed, same tool
    env.close()


def test_the_mass_override_reaches_every_tool_of_a_distribution():
    env = gym.make("ToolPull-v0", tool=PULL_TOOLS, tool_mass=0.9).unwrapped
    for seed in range(4):
        env.reset(seed=seed)
        assert float(env.model.body("tool").mass[0]) == pytest.approx(0.9)
    env.close()


def test_the_tool_geometry_observation_describes_the_held_tool():
    plain = gym.make("ToolPull-v0")
    env = gym.make("ToolPull-v0", tool=PULL_TOOLS, tool_points=16)
    n = plain.observation_space.shape[0]
    assert env.observation_space.shape == (n + TOOL_FEATURE_HEADER + 48,)
    tails = {}
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        tool = env.unwrapped.tool
        tail = obs[n:]
        np.testing.assert_array_equal(tail, tool_geometry(tool, 16))
        np.testing.assert_array_equal(obs[:n], env.unwrapped._state_obs()[:n])
        tails[info["tool"]] = tail
        points = tail[TOOL_FEATURE_HEADER:].reshape(16, 3) + tool.keypoints["grasp"]
        distance = trimesh.proximity.closest_point(tool.mesh, points)[1]
        assert distance.max() < 2e-3  # surface points of the tool, in its frame
    assert len(tails) >= 2
    values = list(tails.values())
    assert not np.allclose(values[0], values[1])
    env.close()
    plain.close()


def test_farthest_points_spread_and_are_deterministic():
    rng = np.random.default_rng(0)
    points = rng.uniform(size=(200, 3))
    idx = farthest_points(points, 10)
    np.testing.assert_array_equal(idx, farthest_points(points, 10))
    assert len(set(idx.tolist())) == 10
    chosen = points[idx]
    gaps = np.linalg.norm(chosen[:, None] - chosen[None], axis=2) + np.eye(10) * 9
    random_gaps = np.linalg.norm(points[:10, None] - points[None, :10], axis=2) + np.eye(10) * 9
    assert gaps.min() > random_gaps.min()


@pytest.mark.parametrize("env_id", ["ToolPull-v0", "ToolScoop-v0"])
def test_tool_in_hand_starts_with_the_tool_held_by_friction(env_id):
    env = gym.make(env_id, start="tool_in_hand")
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    assert info["tool_in_hand"] is True and u.tool_in_gripper()
    lowest = float((u.tool.mesh.vertices @ u.tool_pose()[1].T + u.tool_pose()[0])[:, 2].min())
    assert lowest > 0.03  # lifted off the table
    assert u.model.neq == gym.make(env_id).unwrapped.model.neq  # no weld added
    # Holding the gripper closed keeps the tool; opening it drops the tool: friction, no weld.
    hold = np.zeros(7)
    hold[6] = -1.0
    for _ in range(10):
        env.step(hold)
    assert u.tool_in_gripper()
    release = np.zeros(7)
    release[6] = 1.0
    z0 = float(u.tool_pose()[0][2])
    for _ in range(25):
        env.step(release)
    assert not u.tool_in_gripper() and float(u.tool_pose()[0][2]) < z0 - 0.02
    env.close()


def test_start_modes_are_checked():
    with pytest.raises(te.ToolError, match="platform"):
        gym.make("ToolReach-v0", start="tool_in_hand")
    with pytest.raises(te.ToolError, match="tool_in_hand"):
        gym.make("ToolPull-v0", start="in_hand")


def test_the_default_envs_keep_their_spaces():
    # Existing RL users: the default action and observation spaces do not change.
    expected = {"ToolPull-v0": 45, "ToolScoop-v0": 45, "ToolReach-v0": 72}
    for env_id, size in expected.items():
        env = gym.make(env_id)
        assert env.observation_space.shape == (size,)
        assert env.action_space.shape == (7,)
        env.close()
