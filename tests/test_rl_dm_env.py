"""Tests for dm_env_adapter.py with dm_env's own conformance tests (needs the dm extra)."""

from __future__ import annotations

import unittest

import numpy as np
import pytest

dm_env = pytest.importorskip("dm_env", reason="needs the dm extra (dm-env)")
test_utils = pytest.importorskip("dm_env.test_utils", reason="needs dm-tree")

from toolanalogy_envs.dm_env_adapter import make_dm_env  # noqa: E402


class PullConformsToDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        # A short time limit, so the longer action sequence crosses an episode end.
        return make_dm_env("ToolPull-v0", seed=0, max_episode_steps=8)

    def make_action_sequence(self):
        for _ in range(20):
            yield np.zeros(7, dtype=np.float32)


class PointCloudReachConformsToDmEnv(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return make_dm_env("ToolReach-v0", seed=0, obs_mode="pointcloud", pointcloud_size=64,
                           width=64, height=48, max_episode_steps=3)


def test_truncation_and_termination_keep_their_discounts():
    env = make_dm_env("ToolPull-v0", seed=1, max_episode_steps=2)
    first = env.reset()
    assert first.first() and first.reward is None
    assert env.last_info["tool"] == "hockey_stick"
    mid = env.step(np.zeros(7, dtype=np.float32))
    last = env.step(np.zeros(7, dtype=np.float32))
    assert mid.mid() and last.last() and last.discount == 1.0  # a time limit, not an end
    assert env.step(np.zeros(7, dtype=np.float32)).first()  # a step after LAST resets
    unwrapped = env.gym_env.unwrapped
    unwrapped.data.qvel[unwrapped._tool_vadr:unwrapped._tool_vadr + 3] = 1e9  # a blow-up
    blown = env.step(np.zeros(7, dtype=np.float32))
    assert blown.last() and blown.discount == 0.0 and env.last_info["unstable"]
    env.close()


def test_the_same_seed_gives_the_same_first_observation():
    a, b = make_dm_env("ToolPull-v0", seed=3), make_dm_env("ToolPull-v0", seed=3)
    np.testing.assert_array_equal(a.reset().observation, b.reset().observation)
    spec = a.action_spec()
    assert spec.shape == (7,) and np.all(spec.minimum == -1) and np.all(spec.maximum == 1)
    a.close()
    b.close()
