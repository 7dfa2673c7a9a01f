"""Every gymnasium.register call of the project, and ALL_ENV_IDS."""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ALL_ENV_IDS", "register_envs"]

# id -> (entry point, max_episode_steps). Variants come from kwargs, not copied classes.
_ENVS = {
    "ToolPull-v0": ("toolanalogy_envs.tasks.pull:ToolPullEnv", 250),
    "ToolScoop-v0": ("toolanalogy_envs.tasks.scoop:ToolScoopEnv", 250),
    "ToolReach-v0": ("toolanalogy_envs.tasks.reach:ToolReachEnv", 200),
}


def _available(entry_point: str) -> bool:
    import importlib.util

    module = entry_point.split(":")[0]
    return importlib.util.find_spec(module) is not None


ALL_ENV_IDS: tuple[str, ...] = tuple(env_id for env_id, (ep, _) in _ENVS.items() if _available(ep))


def register_envs() -> None:
    """Register every env id with Gymnasium (idempotent)."""
    for env_id in ALL_ENV_IDS:
        entry_point, steps = _ENVS[env_id]
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=steps)
