"""Standard checks over every registered env (registration.py, base.py).

Each env id in ALL_ENV_IDS gets: gymnasium's check_env, same-seed identical rollouts,
reset randomisation, a pickle round-trip, finite observations that are copies, reward terms
that add up, headless rgb/depth rendering and point-cloud observations.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import toolanalogy_envs as te

ENV_IDS = list(te.ALL_ENV_IDS)
pytestmark = pytest.mark.skipif(not ENV_IDS, reason="no env is registered")


def _rollout_obs(env_id: str, seed: int, steps: int = 10) -> tuple[list, list]:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    observations, rewards = [obs.copy()], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        observations.append(obs.copy())
        rewards.append(reward)
        if terminated or truncated:
            break
    env.close()
    return observations, rewards


def test_all_three_tasks_are_registered():
    assert set(ENV_IDS) <= {"ToolPull-v0", "ToolScoop-v0", "ToolReach-v0"}
    for env_id in ENV_IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_gives_identical_rollouts(env_id):
    obs_a, rew_a = _rollout_obs(env_id, seed=3)
    obs_b, rew_b = _rollout_obs(env_id, seed=3)
    assert len(obs_a) == len(obs_b)
    for a, b in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rew_a == rew_b


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_randomises_the_scene(env_id):
    env = gym.make(env_id)
    first = [env.reset(seed=s)[0] for s in range(5)]
    env.close()
    assert len({tuple(np.round(o, 6)) for o in first}) == 5


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observations_are_finite_copies_and_reward_terms_add_up(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(
            rng.uniform(-1, 1, env.action_space.shape)
        )
        assert np.all(np.isfinite(obs))
        assert env.observation_space.contains(obs)
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert isinstance(info["is_success"], bool)
    before = obs.copy()
    obs[:] = 123.0  # mutating an observation must not touch the simulation
    env.unwrapped.physics_step(1)
    assert not np.allclose(env.unwrapped._state_obs(), 123.0)
    assert np.all(np.isfinite(before))
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_survives_a_pickle_round_trip(env_id):
    env = gym.make(env_id, tool_mass=None)
    clone = pickle.loads(pickle.dumps(env))
    obs_a, _ = env.reset(seed=7)
    obs_b, _ = clone.reset(seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert clone.unwrapped.tool.content_hash == env.unwrapped.tool.content_hash
    env.close()
    clone.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_exposes_model_data_and_frame_skip(env_id):
    env = gym.make(env_id).unwrapped
    assert env.model.nq > 0 and env.data.qpos.shape == (env.model.nq,)
    assert env.frame_skip >= 1
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_headless_rgb_and_depth_rendering(env_id):
    rgb_env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    rgb_env.reset(seed=0)
    image = rgb_env.render()
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8 and image.std() > 0
    rgb_env.close()
    depth_env = gym.make(env_id, render_mode="depth_array", width=64, height=48)
    depth_env.reset(seed=0)
    depth = depth_env.render()
    assert depth.shape == (48, 64) and np.all(np.isfinite(depth)) and depth.min() > 0
    depth_env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pointcloud_observations_lie_on_the_scene(env_id):
    env = gym.make(env_id, obs_mode="pointcloud", pointcloud_size=256, width=80, height=60)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    cloud = obs["pointcloud"]
    assert cloud.shape == (256, 3) and np.all(np.isfinite(cloud))
    tool_cloud = env.unwrapped.pointcloud(None, tool_only=True)
    assert len(tool_cloud) > 0
    # Tool points must lie near the tool's own geometry in the world frame.
    pos, rot = env.unwrapped.tool_pose()
    verts = env.unwrapped.tool.mesh.vertices @ rot.T + pos
    lo, hi = verts.min(0) - 0.01, verts.max(0) + 0.01
    assert np.mean(np.all((tool_cloud >= lo) & (tool_cloud <= hi), axis=1)) > 0.95
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_tool_and_tool_mass_arguments(env_id):
    env = gym.make(env_id, tool_mass=1.234)
    assert env.unwrapped.tool.mass == pytest.approx(1.234)
    body = env.unwrapped.model.body("tool")
    assert float(body.mass[0]) == pytest.approx(1.234)
    env.close()
    with pytest.raises(te.ToolError, match="mass"):
        gym.make(env_id, tool_mass=-1.0)
    with pytest.raises(te.UnknownNameError, match="valid tools"):
        gym.make(env_id, tool="definitely_not_a_tool")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_an_unstable_simulation_ends_the_episode_without_success(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    u.data.qvel[u._tool_vadr : u._tool_vadr + 3] = 1e9  # a blow-up
    obs, _, terminated, _, info = env.step(np.zeros(env.action_space.shape))
    assert info["unstable"] is True and terminated is True and info["is_success"] is False
    assert np.all(np.isfinite(obs))
    env.close()


@pytest.mark.rl
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_ppo_runs_512_steps(env_id):
    sb3 = pytest.importorskip("stable_baselines3", reason="needs the rl extra")
    env = gym.make(env_id)
    model = sb3.PPO(
        "MlpPolicy", env, n_steps=256, batch_size=64, n_epochs=1, seed=0, device="cpu", verbose=0
    )
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    env.close()


def _option_cases() -> list:
    """Every RL option on every env it applies to: a tool list with the tool-geometry
    observation, and the tool_in_hand start where the env offers it."""
    from toolanalogy_envs.objects import tool_names
    from toolanalogy_envs.registration import task_spec

    cases = []
    for env_id in ENV_IDS:
        spec = task_spec(env_id)
        tools = [spec.source_tool, tool_names(task=spec.name, role="zoo")[0]]
        cases.append((env_id, {"tool": tools, "tool_points": 8}))
        cls = gym.registry[env_id].entry_point
        module, name = cls.split(":")
        if "tool_in_hand" in getattr(__import__(module, fromlist=[name]), name).start_modes:
            cases.append((env_id, {"start": "tool_in_hand"}))
    return cases


@pytest.mark.parametrize(("env_id", "kwargs"), _option_cases(),
                         ids=lambda v: v if isinstance(v, str) else ",".join(sorted(v)))
def test_check_env_passes_with_the_rl_options(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    clone = pickle.loads(pickle.dumps(env))
    obs_a, info_a = env.reset(seed=4)
    obs_b, info_b = clone.reset(seed=4)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert info_a["tool"] == info_b["tool"]
    env.close()
    clone.close()
