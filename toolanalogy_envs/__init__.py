"""ToolAnalogy Gym environments: MuJoCo tool-use tasks parameterised by a tool mesh and a mass.

>>> import gymnasium as gym, toolanalogy_envs
>>> env = gym.make("ToolPull-v0", tool="hockey_stick")        # doctest: +SKIP
>>> toolanalogy_envs.rollout("ToolPull-v0", "hockey_stick", seed=0).success  # doctest: +SKIP
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede importing mujoco

from toolanalogy_envs.assembly import (  # noqa: E402
    Assembly,
    BowlShell,
    Box,
    Capsule,
    CollisionShape,
    Cylinder,
    MeshShape,
    Part,
    Sphere,
)
from toolanalogy_envs.errors import (  # noqa: E402
    SimulationError,
    ToolAnalogyError,
    ToolError,
    UnknownNameError,
)
from toolanalogy_envs.objects import make_tool, register_tool, tool_names  # noqa: E402
from toolanalogy_envs.registration import ALL_ENV_IDS, register_envs  # noqa: E402
from toolanalogy_envs.rollout import TASK_ENV_IDS, RolloutResult, rollout  # noqa: E402
from toolanalogy_envs.tool import Tool  # noqa: E402

__version__ = "0.1.0"

register_envs()

__all__ = [
    "ALL_ENV_IDS",
    "TASK_ENV_IDS",
    "Assembly",
    "BowlShell",
    "Box",
    "Capsule",
    "CollisionShape",
    "Cylinder",
    "MeshShape",
    "Part",
    "RolloutResult",
    "SimulationError",
    "Sphere",
    "Tool",
    "ToolAnalogyError",
    "ToolError",
    "UnknownNameError",
    "__version__",
    "make_tool",
    "register_tool",
    "rollout",
    "tool_names",
]
