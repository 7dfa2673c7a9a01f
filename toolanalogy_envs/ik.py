"""Inverse kinematics with mink, on a robot-only model.

The skills plan with a model of the robot alone (no tool, no fixtures), so IK never tries to move
free bodies and is cheap. :class:`MinkIK` iterates mink's differential IK (a QP with joint limits)
from a start configuration until the frame reaches its target pose.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np

__all__ = ["IKResult", "MinkIK"]


class IKResult:
    """Outcome of one IK solve.

    Attributes:
        q: The joint configuration (nq,) of the IK model.
        position_error: Distance of the frame from its target [m].
        rotation_error: Angle between the frame and its target orientation [rad].
        converged: Whether both errors are under the solver's tolerances.
    """

    def __init__(
        self, q: np.ndarray, position_error: float, rotation_error: float, converged: bool
    ):
        self.q = q
        self.position_error = position_error
        self.rotation_error = rotation_error
        self.converged = converged

    def __repr__(self) -> str:
        return (
            f"IKResult(converged={self.converged}, position_error={self.position_error:.4f} m, "
            f"rotation_error={self.rotation_error:.3f} rad)"
        )


class MinkIK:
    """Differential IK for one frame of a robot-only model.

    Args:
        model: The robot-only MuJoCo model.
        frame: Name of the controlled frame.
        frame_type: ``"site"`` or ``"body"``.
        posture: Joint configuration (nq,) that a weak posture task pulls towards (null space).
        orientation_cost: Weight of orientation against position in the frame task.
        posture_cost: Weight of the posture task.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frame: str,
        frame_type: str = "site",
        posture: Sequence[float] | None = None,
        orientation_cost: float = 1.0,
        posture_cost: float = 1e-3,
        dt: float = 0.05,
        damping: float = 1e-3,
        position_tolerance: float = 2e-3,
        rotation_tolerance: float = 2e-2,
    ) -> None:
        self.model = model
        self.configuration = mink.Configuration(model)
        self.frame, self.frame_type = frame, frame_type
        self.orientation_cost = orientation_cost
        self.task = mink.FrameTask(
            frame, frame_type, position_cost=1.0, orientation_cost=orientation_cost, lm_damping=1.0
        )
        self.posture = mink.PostureTask(model, cost=posture_cost)
        self.posture.set_target(np.asarray(posture if posture is not None else model.qpos0, float))
        self.limits = [mink.ConfigurationLimit(model)]
        self.dt, self.damping = dt, damping
        self.position_tolerance, self.rotation_tolerance = position_tolerance, rotation_tolerance

    def solve(
        self,
        q_start: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray | None = None,
        max_iterations: int = 80,
    ) -> IKResult:
        """Solve for a configuration putting the frame at ``position`` (3,) [m] with ``rotation``
        (3, 3) (None: position only)."""
        self.configuration.update(np.asarray(q_start, dtype=float))
        position_only = rotation is None
        if rotation is None:
            self.task.set_orientation_cost(0.0)
            rotation = (
                self.configuration.get_transform_frame_to_world(self.frame, self.frame_type)
                .rotation()
                .as_matrix()
            )
        else:
            self.task.set_orientation_cost(self.orientation_cost)
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(np.asarray(rotation)), np.asarray(position, dtype=float)
        )
        self.task.set_target(target)
        tasks = [self.task, self.posture]
        pos_err = rot_err = np.inf
        for _ in range(max_iterations):
            vel = mink.solve_ik(
                self.configuration,
                tasks,
                self.dt,
                solver="daqp",
                damping=self.damping,
                limits=self.limits,
            )
            self.configuration.integrate_inplace(vel, self.dt)
            err = self.task.compute_error(self.configuration)
            pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pos_err < self.position_tolerance and rot_err < self.rotation_tolerance:
                break
        if position_only:
            rot_err = 0.0
        converged = pos_err < self.position_tolerance and rot_err < self.rotation_tolerance
        return IKResult(self.configuration.q.copy(), pos_err, rot_err, converged)
