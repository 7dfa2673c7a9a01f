"""A ``dm_env.Environment`` view of any ToolAnalogy env, for dm_control- and Acme-style agents.

>>> from toolanalogy_envs.dm_env_adapter import make_dm_env
>>> env = make_dm_env("ToolPull-v0", seed=0, start="tool_in_hand")     # doctest: +SKIP
>>> timestep = env.reset()                                              # doctest: +SKIP
>>> timestep = env.step(env.action_spec().generate_value())            # doctest: +SKIP

The mapping follows dm_env's conventions: ``reset()`` gives a FIRST step (no reward, no
discount); a Gymnasium termination (``terminated``: the sim became unstable or the task
failed) gives a LAST step with discount 0, a time-limit truncation a LAST step with discount 1;
a ``step()`` after a LAST step (or on a fresh env) resets and ignores its action. Observations
keep the Gymnasium space's shape and dtype (a dict for ``obs_mode="pointcloud"``); the last
step's ``info`` (success, reward terms, the episode's tool) is :attr:`DmEnvAdapter.last_info`.
Needs the ``dm`` extra (``pip install "toolanalogy[dm]"``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from toolanalogy_envs.errors import ToolAnalogyError

try:
    import dm_env
    from dm_env import specs
except ImportError as exc:  # pragma: no cover - an optional extra
    raise ToolAnalogyError(
        "toolanalogy_envs.dm_env_adapter needs dm-env: pip install 'toolanalogy[dm]' "
        "(or pip install dm-env)"
    ) from exc

__all__ = ["DmEnvAdapter", "make_dm_env", "space_to_spec"]


def space_to_spec(space: gym.Space, name: str) -> Any:
    """The dm_env spec of a Gymnasium space: a Box becomes a (Bounded)Array, a Dict a dict."""
    if isinstance(space, gym.spaces.Dict):
        return {key: space_to_spec(sub, key) for key, sub in space.spaces.items()}
    if not isinstance(space, gym.spaces.Box):
        raise ToolAnalogyError(f"cannot express a {type(space).__name__} space as a dm_env spec; "
                               "only Box and Dict spaces are supported")
    if np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)):
        return specs.BoundedArray(space.shape, space.dtype, minimum=space.low,
                                  maximum=space.high, name=name)
    return specs.Array(space.shape, space.dtype, name=name)


class DmEnvAdapter(dm_env.Environment):
    """Wraps a Gymnasium env (with its ``TimeLimit``) as a ``dm_env.Environment``.

    Args:
        env: The Gymnasium env, e.g. ``gym.make("ToolPull-v0")``.
        seed: Seed of the first reset (later resets continue its generator), None for fresh
            entropy.
    """

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        self.gym_env = env
        self._seed = seed
        self._needs_reset = True
        self._observation_spec = space_to_spec(env.observation_space, "observation")
        self._action_spec = space_to_spec(env.action_space, "action")
        self.last_info: dict[str, Any] = {}

    def reset(self) -> dm_env.TimeStep:
        obs, info = self.gym_env.reset(seed=self._seed)
        self._seed = None
        self._needs_reset = False
        self.last_info = info
        return dm_env.restart(obs)

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        obs, reward, terminated, truncated, info = self.gym_env.step(np.asarray(action))
        self.last_info = info
        reward = float(reward)
        if terminated:
            self._needs_reset = True
            return dm_env.termination(reward, obs)
        if truncated:
            self._needs_reset = True
            return dm_env.truncation(reward, obs)
        return dm_env.transition(reward, obs)

    def observation_spec(self) -> Any:
        return self._observation_spec

    def action_spec(self) -> Any:
        return self._action_spec

    def close(self) -> None:
        self.gym_env.close()


def make_dm_env(env_id: str, *, seed: int | None = None, **kwargs: Any) -> DmEnvAdapter:
    """``gym.make(env_id, **kwargs)`` (every env argument works) as a dm_env environment."""
    return DmEnvAdapter(gym.make(env_id, **kwargs), seed=seed)
