"""rollout(): the dynamics model z(task, tool, controller) -> success of the paper.

One call builds (or reuses) the task's env for a tool, resets it with a seed, runs the task's
keypoint skill through the robot's actuators, and reports the physics' verdict.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import gymnasium as gym

from toolanalogy_envs.registration import TASKS, task_spec
from toolanalogy_envs.tool import Tool

__all__ = ["RolloutResult", "rollout", "env_id_for"]

#: ``{task name: env id}``, a view of the task table (:data:`~toolanalogy_envs.registration.TASKS`).
TASK_ENV_IDS = {spec.name: spec.env_id for spec in TASKS}


@dataclasses.dataclass(frozen=True)
class RolloutResult:
    """The outcome of one skill rollout.

    Attributes:
        success: The task's success test at the end of the skill.
        unstable: The simulation blew up (never a success).
        seed: The reset seed.
        tool: Name of the tool.
        mass: Tool mass used [kg].
        wall_time: Wall-clock time of the rollout, env build excluded [s].
        sim_time: Simulated time [s].
        metrics: Task and skill metrics (grasped, lift height, object displacement, ...).
    """

    success: bool
    unstable: bool
    seed: int
    tool: str
    mass: float
    wall_time: float
    sim_time: float
    metrics: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def env_id_for(task_or_id: str) -> str:
    """The env id of a task name (``pull``) or env id (``ToolPull-v0``); see :func:`task_spec`."""
    return task_spec(task_or_id).env_id


_ENV_CACHE: dict[tuple[str, str], gym.Env] = {}


def _env_for(env_id: str, tool: Tool) -> gym.Env:
    key = (env_id, tool.content_hash)
    env = _ENV_CACHE.get(key)
    if env is None:
        for old in _ENV_CACHE.values():
            old.close()
        _ENV_CACHE.clear()  # one env per process: a sweep moves from tool to tool
        env = gym.make(env_id, tool=tool).unwrapped
        _ENV_CACHE[key] = env
    return env


def rollout(
    env_id: str, tool: Tool | str | None = None, *, seed: int, mass: float | None = None
) -> RolloutResult:
    """Run the task's keypoint skill once and report success from the physics.

    Args:
        env_id: ``"ToolPull-v0"`` (or the task name ``"pull"``), ``"ToolScoop-v0"`` or
            ``"ToolReach-v0"``.
        tool: A Tool, a registered name, a tool file path, or None for the task's source tool.
        seed: Reset seed; the same seed gives the same rollout.
        mass: Optional mass override [kg].

    Returns:
        A :class:`RolloutResult`.
    """
    from toolanalogy_envs.base import resolve_tool

    spec = task_spec(env_id)
    resolved = resolve_tool(tool, spec.source_tool, mass)
    env = _env_for(spec.env_id, resolved)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    sim_start = env.data.time
    skill = env.make_skill()
    metrics = dict(skill.run() or {})
    info = env.evaluate()
    metrics.update({k: v for k, v in info.items() if k not in ("is_success", "unstable")})
    return RolloutResult(
        success=bool(info["is_success"]),
        unstable=bool(info["unstable"]),
        seed=int(seed),
        tool=resolved.name,
        mass=resolved.mass,
        wall_time=time.perf_counter() - t0,
        sim_time=env.data.time - sim_start,
        metrics=_jsonable(metrics),
    )


def _jsonable(value):
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
