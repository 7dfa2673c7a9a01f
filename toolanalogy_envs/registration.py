"""The task table and every gymnasium.register call of the project.

One frozen :class:`TaskSpec` per task says everything a caller needs to know about a task's
identity: its short name, its Gymnasium env id, the env class, the source tool its skill was
written for and the robot. Every lookup of a task by name or env id goes through
:func:`task_spec`, so an unknown task raises one error (:class:`UnknownNameError`, listing the
valid names) wherever it is looked up.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import gymnasium as gym

from toolanalogy_envs.errors import UnknownNameError

__all__ = ["ALL_ENV_IDS", "TASKS", "TASK_NAMES", "TaskSpec", "register_envs", "task_spec"]


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """The identity of one task.

    Attributes:
        name: Short task name, e.g. ``"pull"`` (what the command line and results use).
        env_id: Gymnasium id, e.g. ``"ToolPull-v0"``.
        entry_point: ``"module:Class"`` of the env.
        max_episode_steps: Gymnasium's time limit [steps].
        source_tool: Registered name of the tool the task's skill was written for (the env
            class's ``source_tool``; ``tests/test_envs.py`` checks that they agree).
        robot: The robot of the scene, a key of :data:`toolanalogy_envs.robots.ROBOTS`.
    """

    name: str
    env_id: str
    entry_point: str
    max_episode_steps: int
    source_tool: str
    robot: str

    @property
    def module(self) -> str:
        """The env's module, e.g. ``"toolanalogy_envs.tasks.pull"``."""
        return self.entry_point.split(":")[0]


# In table order: results, plots and seeded draws that index tasks use this order.
TASKS: tuple[TaskSpec, ...] = (
    TaskSpec("pull", "ToolPull-v0", "toolanalogy_envs.tasks.pull:ToolPullEnv", 250,
             "hockey_stick", "panda"),
    TaskSpec("scoop", "ToolScoop-v0", "toolanalogy_envs.tasks.scoop:ToolScoopEnv", 250,
             "wooden_spoon", "panda"),
    TaskSpec("reach", "ToolReach-v0", "toolanalogy_envs.tasks.reach:ToolReachEnv", 200,
             "step_box", "spot_arm"),
)

TASK_NAMES: tuple[str, ...] = tuple(spec.name for spec in TASKS)


def task_spec(name_or_id: str) -> TaskSpec:
    """The spec of a task given by its name (``"pull"``) or its env id (``"ToolPull-v0"``).

    Raises:
        UnknownNameError: Neither a task name nor an env id; the message lists both kinds.
    """
    for spec in TASKS:
        if name_or_id in (spec.name, spec.env_id):
            return spec
    valid = [*TASK_NAMES, *(spec.env_id for spec in TASKS)]
    raise UnknownNameError("task", name_or_id, valid)


def _available(spec: TaskSpec) -> bool:
    return importlib.util.find_spec(spec.module) is not None


ALL_ENV_IDS: tuple[str, ...] = tuple(spec.env_id for spec in TASKS if _available(spec))


def register_envs() -> None:
    """Register every env id with Gymnasium (idempotent)."""
    for spec in TASKS:
        if spec.env_id in ALL_ENV_IDS and spec.env_id not in gym.registry:
            gym.register(id=spec.env_id, entry_point=spec.entry_point,
                         max_episode_steps=spec.max_episode_steps)
