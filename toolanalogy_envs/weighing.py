"""WeighingEnv: the Panda on its table with one object to lift and weigh (a scene, not a task).

The reasoner estimates a candidate's mass by lifting it and reading the arm's joint torques
(``toolanalogy_reasoner.perception.mass``). This module holds only the scene: the robot, table,
gripper and contact physics of the Panda tasks with the object laid out for a lift, and the
read-outs of the scene the estimate needs (robot dofs, hand geoms, the object's pose in the
hand and the velocity of a point on it). It is not registered with Gymnasium: it has no
success test and no reward.

:class:`HandLift` is the lift a weighing from measured signals drives: it grasps at a world
point with the fingers closing along a given direction (both planned from a depth view),
lifts, holds, and records what the robot's own sensors read (joint angles, velocities and
torques, the finger gap). It reads nothing of the object: no keypoint, mesh, pose or contact.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import mujoco
import numpy as np

from toolanalogy_envs.panda import PandaToolEnv
from toolanalogy_envs.skills.base import PandaSkill, top_down_rotation
from toolanalogy_envs.skills.pull import PullSkill, PullSkillConfig

__all__ = ["WEIGH_JITTER", "WEIGH_SPOT", "HandLift", "LiftSignals", "WeighingEnv"]

WEIGH_SPOT = (0.45, -0.25)  # [m] nominal world (x, y) of the object's grasp keypoint
WEIGH_JITTER = 0.02  # [m] half-range of the seeded offset of that spot
_HAND_BODIES = ("hand", "left_finger", "right_finger")
_GRASP_TOLERANCE = 0.002  # [m] how close the TCP gets to the grasp before the fingers close
_LIFT_TOLERANCE = 0.005  # [m] and to the top of the lift (the pull skill's figures)


class WeighingEnv(PandaToolEnv):
    """The weighing scene: the Panda on its table with one object to lift.

    Description:
        The robot, table, gripper and contact physics are those of the Panda tasks
        (:class:`~toolanalogy_envs.panda.PandaToolEnv`); there are no fixtures besides the
        object. A caller (the reasoner's mass estimate) drives the pull skill's
        grasp-and-lift phase and reads the torques.

    Randomizations:
        ``reset(seed)`` lays the object flat (its frame's z up) with its ``grasp`` keypoint over
        :data:`WEIGH_SPOT`, 0.45 m in front of the robot and 0.25 m to its right, moved by up
        to :data:`WEIGH_JITTER` (2 cm) along x and y, turned about z so that the object's body
        (the centroid of its mesh, seen from the anchor point) points along +x, away from the
        robot. With ``rest_pose`` it lies flat with its frame at that pose instead (no draw):
        a candidate weighed where a Panda task put it, or wherever its caller lays it out.

    Success:
        None (``is_success`` is always False).

    Arguments:
        tool: The object (a Tool, a registered name or a tool file).
        tool_mass: Optional mass override [kg].
        anchor: A tool-frame point (3,) [m] that sets the yaw instead of ``grasp`` (the body
            points away from the robot as seen from it); the ``grasp`` keypoint still goes to
            the spot, so a weighing at another grasp lays the object out the same way, shifted
            along itself.
        rest_pose: ``(x, y, yaw)``: where the tool frame's origin lies [m] and its turn about
            z [rad]; overrides the keypoint layout.
        **kwargs: Other :class:`~toolanalogy_envs.base.ToolEnv` arguments.
    """

    task_name: ClassVar[str] = "weigh"
    source_tool: ClassVar[str] = "hockey_stick"

    def __init__(self, tool: Any = None, tool_mass: float | None = None,
                 anchor: np.ndarray | None = None,
                 rest_pose: tuple[float, float, float] | None = None, **kwargs: Any) -> None:
        self.anchor = None if anchor is None else np.asarray(anchor, dtype=float).reshape(3)
        self.rest_pose = None if rest_pose is None else tuple(float(v) for v in rest_pose)
        super().__init__(tool=tool, tool_mass=tool_mass, **kwargs)

    # ------------------------------------------------------------------ read-outs
    @property
    def arm_dofs(self) -> np.ndarray:
        """Dof addresses (7,) of the arm joints."""
        return self._arm_vadr

    @property
    def robot_dofs(self) -> np.ndarray:
        """Dof addresses (9,) of the arm joints and the two finger joints."""
        return self._robot_vadr

    @property
    def hand_geom_mask(self) -> np.ndarray:
        """Lookup (ngeom,) bool: the geoms of the hand and the fingers."""
        return self._hand_mask

    def tool_held(self) -> bool:
        """True when both fingers touch the object and the table does not (as in the pull
        task, from the Panda base's contact queries)."""
        return self.tool_in_gripper() and self.tool_contacts(self._table_only) == 0

    def tool_pose_in_hand(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's pose in the TCP frame: position (3,) [m] and rotation (3, 3)."""
        tcp, rot = self.tcp_pose()
        pos, r_tool = self.tool_pose()
        return rot.T @ (pos - tcp), rot.T @ r_tool

    def tool_point_velocity(self, local: np.ndarray) -> np.ndarray:
        """World velocity (3,) [m/s] of a point (3,) [m] fixed in the object (tool frame), as a
        pose tracker following the object reports it."""
        d, a = self.data, self._tool_vadr
        _, rot = self.tool_pose()
        omega = rot @ d.qvel[a + 3 : a + 6]  # the free joint's angular velocity: body frame
        return d.qvel[a : a + 3] + np.cross(omega, rot @ local)

    def make_skill(self) -> PullSkill:
        """The pull skill, whose grasp-and-lift phase does the lifting."""
        return PullSkill(self)

    # ------------------------------------------------------------------ ToolEnv hooks
    def _cache_ids(self) -> None:
        super()._cache_ids()
        m = self.model
        self._table_only = np.array([self.table_geom])
        fingers = [m.jnt_dofadr[m.joint(f"finger_joint{i}").id] for i in (1, 2)]
        self._robot_vadr = np.concatenate([self._arm_vadr, np.array(fingers)])
        bodies = {m.body(name).id for name in _HAND_BODIES}
        self._hand_mask = np.array([m.geom_bodyid[g] in bodies for g in range(m.ngeom)])

    def _add_fixtures(self, spec: mujoco.MjSpec) -> None:
        return None

    def _reset_task(self) -> None:
        if self.rest_pose is not None:
            x, y, yaw = self.rest_pose
            self.place_tool(np.array([x, y]), yaw, 0.0)
            return
        tool = self.tool
        grasp = np.asarray(tool.keypoints["grasp"], dtype=float)
        anchor = grasp if self.anchor is None else self.anchor
        body = np.asarray(tool.mesh.centroid, dtype=float) - anchor
        yaw = -float(np.arctan2(body[1], body[0])) if np.hypot(body[0], body[1]) > 1e-6 else 0.0
        c, s = np.cos(yaw), np.sin(yaw)
        spot = np.asarray(WEIGH_SPOT) + self.np_random.uniform(-WEIGH_JITTER, WEIGH_JITTER, 2)
        origin = spot - np.array([c * grasp[0] - s * grasp[1], s * grasp[0] + c * grasp[1]])
        self.place_tool(origin, yaw, 0.0)

    def _task_obs(self) -> np.ndarray:
        return np.zeros(0)

    def _evaluate(self) -> dict[str, Any]:
        return {"is_success": False}

    def _reward_terms(self, evaluation: dict[str, Any]) -> dict[str, float]:
        return {}


@dataclasses.dataclass(frozen=True)
class LiftSignals:
    """What the robot's sensors read during a hold, one row per physics step (n steps).

    Attributes:
        q: Joint angles (n, 9): arm (7) [rad] and fingers (2) [m].
        qd: Joint velocities (n, 9) [rad/s, m/s].
        tau: Arm joint torques (n, 7) [N m], exact (a sensor model adds the noise).
        grip: Finger gap (n,) [m].
        grip_closed: Finger gap [m] right after the gripper closed, before the lift.
        dt: Physics step [s].
    """

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    grip: np.ndarray
    grip_closed: float
    dt: float


class HandLift(PandaSkill):
    """Grasp top-down at a world point, lift, hold: the lift of a weighing planned from a view.

    The fingers come down over ``point`` from ``top + approach_height``, closing along
    ``closing`` (horizontal), to the point's height (at least ``min_tcp_height``); they close,
    the hand rises by ``lift_height``, and the arm holds still. Speeds, heights and the closing
    time are the pull skill's (:class:`~toolanalogy_envs.skills.pull.PullSkillConfig`).

    Args:
        env: The weighing scene.
        config: The pull skill's parameters.
    """

    def __init__(self, env: WeighingEnv, config: PullSkillConfig | None = None) -> None:
        super().__init__(env)
        self.config = config or PullSkillConfig()
        self.grip_closed = float("nan")

    def grasp_and_lift(self, point: np.ndarray, closing: np.ndarray, top: float) -> bool:
        """Approach, descend, close, lift. False if the simulation became unstable."""
        env, cfg = self.env, self.config
        point = np.asarray(point, dtype=float)
        _, cur_rot = env.tcp_pose()
        rot_a, rot_b = top_down_rotation(closing), top_down_rotation(-np.asarray(closing))
        rot = rot_a if np.trace(cur_rot.T @ rot_a) >= np.trace(cur_rot.T @ rot_b) else rot_b
        above = np.array([point[0], point[1], top + cfg.approach_height])
        at = np.array([point[0], point[1], max(float(point[2]), cfg.min_tcp_height)])
        ok = (self._line(above, rot, cfg.speed)
              and self._line(at, rot, cfg.slow_speed, tolerance=_GRASP_TOLERANCE)
              and self.gripper(0.0, cfg.close_time))
        self.grip_closed = env.grip_width()
        return ok and self._line(at + [0.0, 0.0, cfg.lift_height], rot, cfg.speed,
                                 tolerance=_LIFT_TOLERANCE)

    def hold(self, seconds: float) -> LiftSignals | None:
        """Hold still for ``seconds`` [s] and record every physics step; None if unstable."""
        env, m, d = self.env, self.env.model, self.env.data
        n = max(1, int(round(seconds / m.opt.timestep)))
        dofs, arm = env.robot_dofs, env.arm_dofs
        q, qd, tau, grip = [], [], [], []
        for _ in range(n):
            if not env.physics_step(1):
                return None
            q.append(env.ik_qpos())
            qd.append(d.qvel[dofs].copy())
            tau.append(d.qfrc_actuator[arm].copy())
            grip.append(env.grip_width())
        return LiftSignals(np.asarray(q), np.asarray(qd), np.asarray(tau), np.asarray(grip),
                           self.grip_closed, float(m.opt.timestep))

    def _line(self, position: np.ndarray, rotation: np.ndarray, speed: float,
              tolerance: float | None = None) -> bool:
        """A straight TCP move at ``speed`` [m/s]; with a ``tolerance`` [m], then wait (at most
        0.6 s) until the TCP (forward kinematics of the joint angles) is that close."""
        start, _ = self.env.tcp_pose()
        dist = float(np.linalg.norm(np.asarray(position) - start))
        if not self.move_tcp(position, rotation, max(dist / speed, 0.1),
                             waypoints=max(2, int(np.ceil(dist / 0.02))), settle=0.1):
            return False
        for _ in range(30 if tolerance is not None else 0):
            if np.linalg.norm(self.env.tcp_pose()[0] - position) <= tolerance:
                break
            if not self.wait(0.02):
                return False
        return True
