"""PandaToolEnv: the per-robot base of the Franka Panda table-top tasks (pull, scoop).

The Panda comes from MuJoCo Menagerie unchanged in its physics: position actuators with
force limits of 87 N m (joints 1-4) and 12 N m (joints 5-7), a tendon-driven gripper with a
100 N force limit and an opening of 0-8 cm. We stiffen the gripper servo (keeping its force
limit) and add
gravity compensation of the arm's own links through the actuators (see the functions below).
The robot's base (link0) stands on the table top,
which is the plane z = 0, and faces +x.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from toolanalogy_envs.base import ToolEnv, as_slice
from toolanalogy_envs.ik import MinkIK
from toolanalogy_envs.robots import robot_spec

__all__ = ["PANDA_HOME", "PandaToolEnv", "panda_ik"]

PANDA_HOME = np.array([0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853])  # [rad] Menagerie "home"
TCP_OFFSET = 0.1034  # [m] from the hand frame to the point between the fingertip pads
GRIPPER_CTRL_OPEN = 255.0  # Menagerie maps ctrl 0..255 to 0..4 cm per finger
GRIPPER_KP = 10000.0  # [N/m] stiffened gripper servo gain (Menagerie: 100); see _stiffen_gripper
GRIPPER_KD = 100.0  # [N s/m]
MAX_GRIPPER_WIDTH = 0.08  # [m]
_POS_STEP = 0.02  # [m] TCP translation per control step at |action| = 1
_ROT_STEP = 0.1  # [rad] TCP rotation per control step at |action| = 1
_GRIPPER_STROKE_TIME = 0.4  # [s] fastest full open-to-closed stroke of RL gripper commands
_TARGET_LO = (-0.3, -0.9, 0.0)  # [m] box the RL TCP target is kept in
_TARGET_HI = (1.0, 0.9, 1.2)  # [m]
_TABLE_HALF = (0.85, 0.8, 0.025)  # [m] table half-sizes
_TABLE_CENTER = (0.55, 0.0, -0.025)  # [m]


def _stiffen_gripper(spec: mujoco.MjSpec) -> None:
    """Stiffen the gripper servo; keep Menagerie's 100 N force limit and its 0-255 mapping.

    Menagerie's gripper is a position servo of 100 N/m on the finger tendon: closed on a 2.4 cm
    shaft it squeezes with about 1 N, too little to hold even a 0.33 kg stick, while the real
    Franka hand holds a commanded grasp force (70 N continuous). With 10 kN/m the closed
    command saturates at the unchanged 100 N force limit on anything wider than about 2 cm, so
    the grasp force is the force limit, and slip or payload failures come from it.
    """
    act = spec.actuator("actuator8")
    act.gainprm[0] = GRIPPER_KP * 0.04 / GRIPPER_CTRL_OPEN
    act.biasprm[0:3] = [0.0, -GRIPPER_KP, -GRIPPER_KD]


JOINT_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # [N m] Franka / Menagerie


def _compensate_gravity(spec: mujoco.MjSpec) -> None:
    """Compensate the arm's own weight through its actuators, as Franka's controller does.

    Without it the position servos sag by about a centimetre under the links' weight. The
    compensation torque is routed through the actuators (``actuatorgravcomp``) and each joint's
    total actuation is clamped to the Franka torque limits, so compensation never adds torque
    beyond the real robot's: the weight of a tool still loads the same limited joints.
    """
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    for i, limit in enumerate(JOINT_TORQUE_LIMITS, start=1):
        joint = spec.joint(f"joint{i}")
        joint.actgravcomp = True
        joint.actfrclimited = True
        joint.actfrcrange = [-limit, limit]


def _add_tcp_site(spec: mujoco.MjSpec) -> None:
    hand = spec.body("hand")
    hand.add_site(
        name="tcp",
        pos=[0.0, 0.0, TCP_OFFSET],
        size=[0.005, 0.005, 0.005],
        rgba=[1, 0, 0, 0.5],
        group=4,
    )


@functools.lru_cache(maxsize=1)
def _ik_model() -> mujoco.MjModel:
    spec = robot_spec("panda")
    _add_tcp_site(spec)
    return spec.compile()


def panda_ik() -> MinkIK:
    """A mink IK solver for the Panda's TCP site on a robot-only model (9 qpos: arm + fingers)."""
    posture = np.concatenate([PANDA_HOME, [0.04, 0.04]])
    return MinkIK(
        _ik_model(), "tcp", "site", posture=posture, orientation_cost=0.5, posture_cost=1e-2
    )


class PandaToolEnv(ToolEnv):
    """Shared parts of the Panda tasks; see :class:`~toolanalogy_envs.tasks.pull.ToolPullEnv`.

    Action (7,) in [-1, 1], applied every control step (``frame_skip * timestep`` = 0.04 s):

    ====  ===========================================  =================
    idx   meaning                                      scale
    ====  ===========================================  =================
    0-2   TCP target translation, world x, y, z        0.02 m per step
    3-5   TCP target rotation, world axis-angle        0.1 rad per step
    6     gripper: -1 closes fully, +1 opens to 8 cm   absolute command
    ====  ===========================================  =================

    Gripper commands are rate-limited to a full stroke in 0.4 s, like a real hand. The TCP
    target is integrated from the deltas and tracked through one damped-least-squares
    IK step per control step; the joint position actuators then follow it under their force
    limits.

    Proprioception (22,): arm joint angles (7) [rad], arm joint velocities (7) [rad/s],
    gripper opening (1) [m], TCP position (3) [m], TCP orientation quaternion (4).
    """

    robot: ClassVar[str] = "panda"
    start_modes: ClassVar[tuple[str, ...]] = ("default", "tool_in_hand")
    table_half: ClassVar[tuple[float, float, float]] = _TABLE_HALF
    table_center: ClassVar[tuple[float, float, float]] = _TABLE_CENTER

    # ------------------------------------------------------------------ building
    def _edit_robot(self, spec: mujoco.MjSpec) -> None:
        # A pinch grasp holds by friction: elliptic cones with a high impedance ratio keep a
        # held tool from creeping in the fingers (with pyramidal cones it slowly slides out).
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 20.0
        _add_tcp_site(spec)
        _stiffen_gripper(spec)
        _compensate_gravity(spec)
        for name in ("left_finger", "right_finger"):  # stiff pads: see scene.add_tool_body
            for geom in spec.body(name).geoms:
                geom.solref = [0.01, 1.0]
        table = spec.worldbody.add_body(name="table", pos=list(self.table_center))
        table.add_geom(
            name="table_top",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(self.table_half),
            rgba=[0.62, 0.5, 0.38, 1.0],
            friction=[0.6, 0.005, 0.0001],
        )
        spec.worldbody.add_light(
            name="key", pos=[0.5, -0.5, 2.0], dir=[0, 0.3, -1], diffuse=[0.7, 0.7, 0.7]
        )
        spec.worldbody.add_camera(
            name="overview",
            pos=[1.9, -1.2, 1.3],
            xyaxes=[0.55, 0.835, 0.0, -0.37, 0.24, 0.9],
            fovy=45,
        )

    def _cache_ids(self) -> None:
        m = self.model
        self._arm_qadr = np.array([m.jnt_qposadr[m.joint(f"joint{i}").id] for i in range(1, 8)])
        self._arm_vadr = np.array([m.jnt_dofadr[m.joint(f"joint{i}").id] for i in range(1, 8)])
        self._finger_qadr = np.array(
            [m.jnt_qposadr[m.joint(f"finger_joint{i}").id] for i in (1, 2)]
        )
        self._tcp = m.site("tcp").id
        self._arm_act = np.array([m.actuator(f"actuator{i}").id for i in range(1, 8)])
        self._grip_act = m.actuator("actuator8").id
        # Hot paths index with slices (views, no copies) when the ids are contiguous.
        self._arm_q = as_slice(self._arm_qadr)
        self._arm_v = as_slice(self._arm_vadr)
        self._arm_u = as_slice(self._arm_act)
        self._ctrl_lo = m.actuator_ctrlrange[self._arm_act, 0]
        self._ctrl_hi = m.actuator_ctrlrange[self._arm_act, 1]
        self.table_geom = m.geom("table_top").id
        # Geoms by body, looked up on the id arrays (a tool change runs this again).
        fingers = [m.body(name).id for name in ("left_finger", "right_finger")]
        self.finger_geom_ids = np.flatnonzero(np.isin(m.geom_bodyid, fingers))
        root = m.body_rootid[m.body("link0").id]
        self.robot_geom_ids = np.flatnonzero(
            (m.geom_bodyid != 0) & (m.body_rootid[m.geom_bodyid] == root)
        )
        self._jac = np.zeros((6, m.nv))
        self._err6 = np.zeros(6)
        self._err_pos, self._err_rot = self._err6[:3], self._err6[3:]  # views
        self._gram = np.zeros((6, 6))
        self._gram_diag = self._gram.ravel()[::7]  # a view of the diagonal
        self._sol6 = np.zeros(6)
        self._quat_tmp = np.zeros(4)
        self._quat_tmp2 = np.zeros(4)
        self._quat_obs = np.zeros(4)
        self.is_finger_geom = np.zeros(m.ngeom, dtype=bool)
        self.is_finger_geom[self.finger_geom_ids] = True
        self._target_pos = np.zeros(3)
        self._target_quat = np.array([1.0, 0.0, 0.0, 0.0])

    def _reset_robot(self) -> None:
        self.data.qpos[self._arm_qadr] = PANDA_HOME
        self.data.qpos[self._finger_qadr] = 0.04
        self.data.ctrl[self._arm_act] = PANDA_HOME
        self.data.ctrl[self._grip_act] = GRIPPER_CTRL_OPEN

    def _after_reset(self) -> None:
        # The rate-limited RL gripper command starts where the gripper is: open after the
        # default reset, closed on the tool after a tool_in_hand start.
        self._grip_cmd = float(self.data.ctrl[self._grip_act]) / GRIPPER_CTRL_OPEN
        # The largest change of that command in one control step (read at each reset).
        self._grip_max_change = self.frame_skip * self.model.opt.timestep / _GRIPPER_STROKE_TIME
        self._target_pos = self.data.site_xpos[self._tcp].copy()
        mujoco.mju_mat2Quat(self._target_quat, self.data.site_xmat[self._tcp])

    def _start_episode(self, mode: str) -> dict:
        """``start="tool_in_hand"``: the task skill's own grasp closes the fingers on the tool
        and lifts it (physics only, nothing welded); the episode starts from that state.

        Returns ``{"tool_in_hand": both fingers on the tool after the lift}``. A tool the
        grasp cannot hold (too thick, too heavy) starts the episode where the grasp left it.
        """
        self._grasp_at_start()
        return {"tool_in_hand": bool(self.tool_in_gripper())}

    def _grasp_at_start(self) -> None:
        """Grasp and lift the tool with the task skill's grasp; hook of each Panda task."""
        raise NotImplementedError

    # ------------------------------------------------------------------ action
    def _make_action_space(self) -> gym.Space:
        return gym.spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)

    def _apply_action(self, action: np.ndarray) -> None:
        # Seven numbers: Python floats cost less than numpy's per-call overhead here.
        ax, ay, az, rx, ry, rz, grip = action.tolist()
        x, y, z = self._target_pos.tolist()
        # Keep the target within a box around the robot so it cannot wind up unreachably far.
        pos = self._target_pos
        pos[0] = min(max(x + _POS_STEP * ax, _TARGET_LO[0]), _TARGET_HI[0])
        pos[1] = min(max(y + _POS_STEP * ay, _TARGET_LO[1]), _TARGET_HI[1])
        pos[2] = min(max(z + _POS_STEP * az, _TARGET_LO[2]), _TARGET_HI[2])
        norm = math.sqrt(rx * rx + ry * ry + rz * rz)
        if norm > 1e-9:
            delta = self._quat_tmp
            mujoco.mju_axisAngle2Quat(delta, action[3:6] / norm, _ROT_STEP * norm)
            mujoco.mju_mulQuat(self._target_quat, delta, self._target_quat.copy())
        self.set_arm_target(self._dls_step(pos, self._target_quat))
        # Rate-limit the gripper like a real hand (full stroke in 0.4 s): a slammed command lets
        # the 100 N servo drive the fingertips into a thin handle within one control step.
        max_change = self._grip_max_change
        wanted = (grip + 1.0) / 2.0
        self._grip_cmd += min(max(wanted - self._grip_cmd, -max_change), max_change)
        self.set_gripper(self._grip_cmd)

    def _dls_step(self, pos: np.ndarray, quat: np.ndarray, damping: float = 0.05) -> np.ndarray:
        """One damped-least-squares IK step towards a TCP pose (position (3,) [m], quaternion
        (4,)); returns arm joint targets (7,) [rad]."""
        m, d = self.model, self.data
        mujoco.mj_jacSite(m, d, self._jac[:3], self._jac[3:], self._tcp)
        jac = self._jac[:, self._arm_v]
        cur = self._quat_tmp2
        mujoco.mju_mat2Quat(cur, d.site_xmat[self._tcp])
        mujoco.mju_negQuat(cur, cur)
        err_q = self._quat_tmp
        mujoco.mju_mulQuat(err_q, quat, cur)
        err = self._err6
        np.subtract(pos, d.site_xpos[self._tcp], out=self._err_pos)
        mujoco.mju_quat2Vel(self._err_rot, err_q, 1.0)
        # (J J^T + damping^2 I) x = err by MuJoCo's in-place Cholesky: a few microseconds less
        # than np.linalg.solve, which matters at one call per control step.
        gram = self._gram
        np.dot(jac, jac.T, out=gram)
        self._gram_diag += damping**2
        mujoco.mju_cholFactor(gram, 0.0)
        mujoco.mju_cholSolve(self._sol6, gram, err)
        return d.qpos[self._arm_q] + jac.T @ self._sol6

    # ------------------------------------------------------------------ low-level API (skills)
    def set_arm_target(self, q: np.ndarray) -> None:
        """Joint position targets (7,) [rad] for the arm actuators (clipped to their ranges)."""
        ctrl = self.data.ctrl
        if isinstance(self._arm_u, slice):  # clip straight into the controls (a view)
            np.minimum(np.maximum(q, self._ctrl_lo), self._ctrl_hi, out=ctrl[self._arm_u])
        else:
            ctrl[self._arm_u] = np.minimum(np.maximum(q, self._ctrl_lo), self._ctrl_hi)

    def set_gripper(self, opening: float) -> None:
        """Gripper command: 0 closes fully, 1 opens to 8 cm."""
        self.data.ctrl[self._grip_act] = min(max(float(opening), 0.0), 1.0) * GRIPPER_CTRL_OPEN

    def arm_qpos(self) -> np.ndarray:
        """Arm joint angles (7,) [rad]."""
        return self.data.qpos[self._arm_qadr].copy()

    def ik_qpos(self) -> np.ndarray:
        """The IK model's configuration (9,) for the current state: arm (7) and fingers (2)."""
        return np.concatenate([self.arm_qpos(), self.data.qpos[self._finger_qadr]])

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) [m] and rotation (3, 3) in the world; z points along the fingers."""
        return (
            self.data.site_xpos[self._tcp].copy(),
            self.data.site_xmat[self._tcp].reshape(3, 3).copy(),
        )

    def grip_width(self) -> float:
        """Distance between the fingers [m] (0 to 0.08)."""
        return float(self.data.qpos[self._finger_qadr].sum())

    def tool_in_gripper(self) -> bool:
        """True when both fingers touch the tool."""
        ncon = self.data.ncon
        if ncon == 0:
            return False
        pairs = self.data.contact.geom[:ncon]
        t0, t1 = self.is_tool_geom[pairs[:, 0]], self.is_tool_geom[pairs[:, 1]]
        other = np.where(t0, pairs[:, 1], pairs[:, 0])[t0 ^ t1]
        fingers = other[self.is_finger_geom[other]]
        return len(set(self.model.geom_bodyid[fingers].tolist())) == 2

    def _robot_obs_parts(self) -> list:
        d = self.data
        quat = self._quat_obs
        mujoco.mju_mat2Quat(quat, d.site_xmat[self._tcp])
        q = d.qpos
        return [
            q[self._arm_q],
            d.qvel[self._arm_v],
            (q[self._finger_qadr[0]] + q[self._finger_qadr[1]],),
            d.site_xpos[self._tcp],
            quat,
        ]
