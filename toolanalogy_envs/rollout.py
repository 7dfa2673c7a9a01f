"""rollout(): the dynamics model z(task, tool, controller) -> success of the paper.

One call builds (or reuses) the task's env for a tool, resets it with a seed, runs the task's
keypoint skill through the robot's actuators, and reports the physics' verdict.
"""

from __future__ import annotations

import dataclasses
import pathlib
import time
from typing import Any

import gymnasium as gym

from toolanalogy_envs import recording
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
        reason: One line saying what happened: for a failure, why (e.g. "puck ended 0.80 m
            from the axis, 5 cm outside the reach line"); for a success, what was achieved.
        video: The video written for this rollout, if one was asked for.
    """

    success: bool
    unstable: bool
    seed: int
    tool: str
    mass: float
    wall_time: float
    sim_time: float
    metrics: dict[str, Any]
    reason: str = ""
    video: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def env_id_for(task_or_id: str) -> str:
    """The env id of a task name (``pull``) or env id (``ToolPull-v0``); see :func:`task_spec`."""
    return task_spec(task_or_id).env_id


_ENV_CACHE: dict[tuple[str, str, bool], gym.Env] = {}


def _env_for(env_id: str, tool: Tool, render: bool = False) -> gym.Env:
    key = (env_id, tool.content_hash, render)
    env = _ENV_CACHE.get(key)
    if env is None:
        for old in _ENV_CACHE.values():
            old.close()
        _ENV_CACHE.clear()  # one env per process: a sweep moves from tool to tool
        kwargs = {"render_mode": "rgb_array"} if render else {}
        env = gym.make(env_id, tool=tool, **kwargs).unwrapped
        _ENV_CACHE[key] = env
    return env


def rollout(
    env_id: str,
    tool: Tool | str | None = None,
    *,
    seed: int,
    mass: float | None = None,
    video: str | pathlib.Path | None = None,
    video_fps: float = 20.0,
    camera: str | None = None,
) -> RolloutResult:
    """Run the task's keypoint skill once and report success from the physics.

    Args:
        env_id: ``"ToolPull-v0"`` (or the task name ``"pull"``), ``"ToolScoop-v0"`` or
            ``"ToolReach-v0"``.
        tool: A Tool, a registered name, a tool file path, or None for the task's source tool.
        seed: Reset seed; the same seed gives the same rollout.
        mass: Optional mass override [kg].
        video: Write a video of the rollout here (``.gif``, or ``.mp4`` with the ``video``
            extra) and a contact sheet of eight frames beside it (same name, ``.png``). The
            rollout itself is the same with or without it.
        video_fps: Frames per simulated second of the video.
        camera: Camera to record; defaults to the task's render camera.

    Returns:
        A :class:`RolloutResult`.
    """
    from toolanalogy_envs.base import resolve_tool

    spec = task_spec(env_id)
    resolved = resolve_tool(tool, spec.source_tool, mass)
    if video is not None:
        video = pathlib.Path(video)
        recording._check_suffix(video)
    env = _env_for(spec.env_id, resolved, render=video is not None)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    sim_start = env.data.time
    recorder = env.record(video_fps, camera) if video is not None else None
    try:
        skill = env.make_skill()
        metrics = dict(skill.run() or {})
    finally:
        env.stop_recording()
    info = env.evaluate()
    metrics.update({k: v for k, v in info.items() if k not in ("is_success", "unstable")})
    metrics = _jsonable(metrics)
    success = bool(info["is_success"])
    reason = env.explain({**metrics, "unstable": bool(info["unstable"])}, success)
    written = None
    if recorder is not None:
        written = str(recording.write_video(recorder.frames, video, video_fps))
        verdict = "success" if success else "failure"
        recording.contact_sheet(recorder.frames, video.with_suffix(".png"),
                                title=f"{resolved.name}, seed {seed}: {verdict}: {reason}")
    return RolloutResult(
        success=success,
        unstable=bool(info["unstable"]),
        seed=int(seed),
        tool=resolved.name,
        mass=resolved.mass,
        wall_time=time.perf_counter() - t0,
        sim_time=env.data.time - sim_start,
        metrics=metrics,
        reason=reason,
        video=written,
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
