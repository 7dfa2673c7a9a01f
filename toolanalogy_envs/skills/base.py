"""Skill: the base of the keypoint controllers, with shared Panda motion primitives.

A skill reads keypoints and object poses from the env (state feedback, as a perception stack
would give), plans with mink IK on a robot-only model, and drives the real actuators by joint
position targets. It never teleports or welds anything: whether the tool is held, slips or is
too heavy is decided by the contacts and the actuator force limits.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["PandaSkill", "Skill", "top_down_rotation"]


def top_down_rotation(closing_axis: np.ndarray) -> np.ndarray:
    """TCP rotation (3, 3) pointing the fingers down (-z) and closing them along a horizontal axis.

    Args:
        closing_axis: (3,) direction along which the fingers should close; its horizontal part
            is used.
    """
    y = np.array([closing_axis[0], closing_axis[1], 0.0])
    norm = np.linalg.norm(y)
    y = np.array([0.0, 1.0, 0.0]) if norm < 1e-9 else y / norm
    z = np.array([0.0, 0.0, -1.0])
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


class Skill:
    """A keypoint controller bound to one env (its ``unwrapped`` task env)."""

    def __init__(self, env) -> None:
        self.env = env
        self.metrics: dict[str, Any] = {}

    def run(self) -> dict[str, Any]:
        """Execute the skill from the current (just reset) state; return metrics."""
        raise NotImplementedError


class PandaSkill(Skill):
    """Motion primitives for the Panda: Cartesian moves through mink IK, gripper, waiting."""

    def __init__(self, env) -> None:
        super().__init__(env)
        from toolanalogy_envs.panda import panda_ik

        self.ik = panda_ik()
        self.ik_failures = 0

    def wait(self, seconds: float) -> bool:
        """Hold the current targets for ``seconds`` [s]; False if the sim became unstable."""
        steps = max(1, int(round(seconds / self.env.model.opt.timestep)))
        return self.env.physics_step(steps)

    def gripper(self, opening: float, seconds: float = 0.4) -> bool:
        """Command the gripper (0 closed, 1 open) and wait for it."""
        self.env.set_gripper(opening)
        return self.wait(seconds)

    def move_tcp(self, position: np.ndarray, rotation: np.ndarray | None, duration: float,
                 waypoints: int = 8, settle: float = 0.1) -> bool:
        """Move the TCP along a straight line to a pose in ``duration`` [s].

        The line is cut into ``waypoints`` IK solves (each warm-started from the previous
        solution); between them the joint targets are interpolated every physics step.
        Unreachable targets are tracked as closely as IK allows (and counted in
        ``ik_failures``); the physics then decides what happens.

        Returns:
            False if the simulation became unstable.
        """
        env = self.env
        start_pos, start_rot = env.tcp_pose()
        q_plan = env.ik_qpos()
        q_prev = env.data.ctrl[env._arm_act].copy()
        steps_per = max(1, int(round(duration / waypoints / env.model.opt.timestep)))
        for k in range(1, waypoints + 1):
            s = k / waypoints
            pos = (1 - s) * start_pos + s * np.asarray(position, dtype=float)
            rot = None if rotation is None else _slerp_rot(start_rot, rotation, s)
            result = self.ik.solve(q_plan, pos, rot)
            if not result.converged:
                self.ik_failures += 1
            q_plan = result.q
            q_next = result.q[:7]
            for i in range(1, steps_per + 1):
                env.set_arm_target(q_prev + (q_next - q_prev) * (i / steps_per))
                if not env.physics_step(1):
                    return False
            q_prev = q_next
        return self.wait(settle) if settle > 0 else True


def _slerp_rot(r0: np.ndarray, r1: np.ndarray, s: float) -> np.ndarray:
    """Rotation (3, 3) a fraction ``s`` of the way from r0 to r1 (geodesic)."""
    import mujoco

    q0, q1, q = np.empty(4), np.empty(4), np.empty(4)
    mujoco.mju_mat2Quat(q0, np.asarray(r0).ravel())
    mujoco.mju_mat2Quat(q1, np.asarray(r1).ravel())
    if np.dot(q0, q1) < 0:
        q1 = -q1
    omega = np.arccos(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if omega < 1e-6:
        q = q1
    else:
        q = (np.sin((1 - s) * omega) * q0 + np.sin(s * omega) * q1) / np.sin(omega)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, q / np.linalg.norm(q))
    return mat.reshape(3, 3)
