"""Menagerie robots, parsed once per process, optionally without their visual meshes.

Visual meshes dominate compile time (a Panda with them compiles in about 70 ms, without them in
a few ms) and play no part in the physics, so the dynamics model drops them. Each call returns a
fresh copy of a cached template spec, which a scene builder may edit freely.
"""

from __future__ import annotations

import functools
import os

import mujoco

from toolanalogy_envs.errors import SimulationError

__all__ = ["ROBOTS", "robot_spec"]

# Our robot name -> (Menagerie model directory, entry point).
ROBOTS: dict[str, tuple[str, str]] = {
    "panda": ("franka_emika_panda", "panda"),
    "spot_arm": ("boston_dynamics_spot", "spot_arm"),
}


def _is_visual_only(geom: mujoco.MjsGeom) -> bool:
    return geom.contype == 0 and geom.conaffinity == 0


@functools.cache
def _template(robot: str, visual: bool) -> mujoco.MjSpec:
    try:
        import mujoco_menagerie
    except ImportError as exc:  # pragma: no cover - a required dependency
        raise SimulationError(
            "mujoco-menagerie is not installed: pip install mujoco-menagerie"
        ) from exc
    model_dir, entry = ROBOTS[robot]
    try:
        spec = mujoco_menagerie.get(model_dir).spec(entry)
    except Exception as exc:
        root = os.environ.get("MENAGERIE_ROOT")
        hint = (
            f"MENAGERIE_ROOT={root!r} does not hold {model_dir}/"
            if root
            else "set MENAGERIE_ROOT to a local Menagerie copy to work offline "
            "(e.g. export MENAGERIE_ROOT=$PWD/../shared/menagerie)"
        )
        raise SimulationError(
            f"could not load the Menagerie robot {model_dir!r}: {exc}; {hint}"
        ) from exc
    if not visual:
        for geom in list(spec.geoms):
            if _is_visual_only(geom):
                spec.delete(geom)
        used = {g.meshname for g in spec.geoms}
        for mesh in list(spec.meshes):
            if mesh.name not in used:
                spec.delete(mesh)
        for geom in spec.geoms:  # collision geoms sit in a hidden group; show them instead
            geom.group = 0 if geom.group == 3 else geom.group
    spec.compile()  # fail early, and warm MuJoCo's mesh cache
    return spec


def robot_spec(robot: str, *, visual: bool = False) -> mujoco.MjSpec:
    """A fresh, editable copy of a Menagerie robot's spec.

    Args:
        robot: One of :data:`ROBOTS` (``"panda"``, ``"spot_arm"``).
        visual: Keep the visual meshes (for good-looking renders); they slow compilation.
    """
    if robot not in ROBOTS:
        from toolanalogy_envs.errors import UnknownNameError

        raise UnknownNameError("robot", robot, sorted(ROBOTS))
    return _template(robot, visual).copy()
