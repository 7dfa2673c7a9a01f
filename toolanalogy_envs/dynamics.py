"""Rigid-body dynamics of a Menagerie arm with Pinocchio: inverse dynamics and payload fits.

:func:`pinocchio_model` converts the kinematic tree of a compiled MuJoCo model (hinge and
slide joints, fixed bodies folded into their parent joint) into a Pinocchio model with the same
frames, masses and inertias, so the two libraries describe one robot.
:class:`ArmDynamics` then gives

* :meth:`~ArmDynamics.inverse_dynamics`: the joint forces (nv,) [N m or N] that produce an
  acceleration, Pinocchio's recursive Newton-Euler algorithm with the MuJoCo joints' armature
  and damping (``tests/test_rl_dynamics.py`` checks it against ``mujoco.mj_inverse``);
* :meth:`~ArmDynamics.fit_payload`: the mass [kg] and centre of mass [m] of a load held by
  the hand, from joint torques measured at rest in a few poses, through Pinocchio's joint
  torque regressor (torques are linear in the hand's inertial parameters: least squares).

A weighing scene can use the fit: lift the object, hold still in two or more wrist poses,
read the arm's actuator torques, subtract nothing (the model knows the arm's own weight) and
get the mass with its residual, the centre of mass coming with it.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

from toolanalogy_envs.errors import ToolAnalogyError

__all__ = ["ArmDynamics", "PayloadFit", "panda_dynamics", "pinocchio_model"]


def _pin():
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - a required dependency
        raise ToolAnalogyError("toolanalogy_envs.dynamics needs Pinocchio: pip install pin") \
            from exc
    return pinocchio


def _se3(rot: np.ndarray, pos: np.ndarray):
    return _pin().SE3(np.asarray(rot, dtype=float), np.asarray(pos, dtype=float))


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def pinocchio_model(model: mujoco.MjModel, root: str):
    """A Pinocchio model of the subtree of MuJoCo body ``root`` (fixed to the world).

    Every hinge joint becomes a revolute joint and every slide joint a prismatic one about
    the same axis, at the same place; bodies without a joint are welded to their parent.
    Joint order, and so q and v, follow the MuJoCo joint order (the subtree's dofs).

    Args:
        model: A compiled MuJoCo model.
        root: Name of the subtree's root body (e.g. ``"link0"`` for the Panda).

    Returns:
        ``(pinocchio.Model, dof addresses (nv,) of the subtree's joints in ``model``)``.

    Raises:
        ToolAnalogyError: A body of the subtree has a free or ball joint, or several joints.
    """
    pin = _pin()
    root_id = model.body(root).id
    out = pin.Model()
    out.name = root
    out.gravity = pin.Motion(np.asarray(model.opt.gravity, dtype=float), np.zeros(3))
    # MuJoCo body id -> (Pinocchio joint id, body frame in that joint's frame)
    frames: dict[int, tuple[int, object]] = {}
    dofs, armature, damping = [], [], []
    for b in range(root_id, model.nbody):
        parent = int(model.body_parentid[b])
        if b != root_id and parent not in frames:
            continue  # not in the subtree
        parent_joint, parent_frame = frames.get(parent, (0, pin.SE3.Identity()))
        if b == root_id:  # the root's pose in the world
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            local = _se3(data.xmat[b].reshape(3, 3), data.xpos[b])
        else:
            local = parent_frame * _se3(_quat_matrix(model.body_quat[b]), model.body_pos[b])
        njnt = int(model.body_jntnum[b])
        if njnt > 1:
            raise ToolAnalogyError(f"body {model.body(b).name!r} has {njnt} joints; one at most")
        if njnt == 1:
            j = int(model.body_jntadr[b])
            kind = int(model.jnt_type[j])
            axis = np.asarray(model.jnt_axis[j], dtype=float)
            if kind == mujoco.mjtJoint.mjJNT_HINGE:
                joint_model = pin.JointModelRevoluteUnaligned(axis)
            elif kind == mujoco.mjtJoint.mjJNT_SLIDE:
                joint_model = pin.JointModelPrismaticUnaligned(axis)
            else:
                raise ToolAnalogyError(f"joint {model.joint(j).name!r} is not a hinge or a slide")
            offset = np.asarray(model.jnt_pos[j], dtype=float)
            placement = local * _se3(np.eye(3), offset)
            parent_joint = out.addJoint(parent_joint, joint_model, placement,
                                        model.joint(j).name)
            local = _se3(np.eye(3), -offset)
            dof = int(model.jnt_dofadr[j])
            dofs.append(dof)
            armature.append(float(model.dof_armature[dof]))
            damping.append(float(model.dof_damping[dof]))
        frames[b] = (parent_joint, local)
        mass = float(model.body_mass[b])
        if mass > 0:
            rot_i = _quat_matrix(model.body_iquat[b])
            inertia = rot_i @ np.diag(model.body_inertia[b]) @ rot_i.T
            body_inertia = pin.Inertia(mass, np.asarray(model.body_ipos[b], dtype=float),
                                       inertia)
            out.appendBodyToJoint(parent_joint, local.act(body_inertia), pin.SE3.Identity())
    out.armature = np.asarray(armature)
    out.damping = np.asarray(damping)
    return out, np.asarray(dofs, dtype=np.int64)


@dataclasses.dataclass(frozen=True)
class PayloadFit:
    """A load's inertial parameters fitted from joint torques.

    Attributes:
        mass: Mass [kg].
        com: Centre of mass (3,) [m] in the frame of the hand's joint (the last arm joint).
        residual: RMS of the torques the fit leaves unexplained [N m].
    """

    mass: float
    com: np.ndarray
    residual: float


class ArmDynamics:
    """Inverse dynamics and payload fits for the arm of a MuJoCo model (see the module doc).

    Args:
        model: A compiled MuJoCo model holding the arm (robot-only, or a whole scene).
        root: The arm's base body.
        hand_joint: The joint whose body carries a held load (the last arm joint).
    """

    def __init__(self, model: mujoco.MjModel, root: str, hand_joint: str) -> None:
        self.pin = _pin()
        self.model, self.dofs = pinocchio_model(model, root)
        self.data = self.model.createData()
        self.hand = int(self.model.getJointId(hand_joint))
        if self.hand >= self.model.njoints:
            raise ToolAnalogyError(f"{hand_joint!r} is not a joint of the subtree of {root!r}")
        self.arm_dofs = int(self.model.joints[self.hand].idx_v) + 1  # dofs up to the hand

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Joint forces (nv,) giving accelerations ``a`` at ``q``, ``v`` (each (nv,)).

        Rigid-body dynamics (Pinocchio's RNEA, which adds the joints' armature x a) plus
        damping x v: what ``mujoco.mj_inverse`` reports for the same model with its
        constraints disabled.
        """
        q, v, a = (np.asarray(x, dtype=float) for x in (q, v, a))
        tau = self.pin.rnea(self.model, self.data, q, v, a)
        return tau + self.model.damping * v

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """Joint forces (nv,) that hold the unloaded arm still at ``q``."""
        return np.asarray(self.pin.computeGeneralizedGravity(self.model, self.data,
                                                             np.asarray(q, dtype=float)))

    def payload_regressor(self, q: np.ndarray) -> np.ndarray:
        """Matrix (arm dofs, 4) taking (m, m c_x, m c_y, m c_z) of a load on the hand to the
        arm's static joint torques at ``q``."""
        zero = np.zeros(self.nv)
        full = self.pin.computeJointTorqueRegressor(self.model, self.data,
                                                    np.asarray(q, dtype=float), zero, zero)
        column = 10 * (self.hand - 1)
        return np.asarray(full)[: self.arm_dofs, column:column + 4]

    def fit_payload(self, qs: np.ndarray, torques: np.ndarray) -> PayloadFit:
        """Fit a held load from static poses.

        Args:
            qs: Joint positions (k, nv) of k poses held still.
            torques: Measured joint torques (k, >= arm dofs) [N m] that held them (the
                actuator torques at rest); only the arm's dofs are used.

        Raises:
            ToolAnalogyError: Fewer than 2 poses (one pose cannot separate the mass from the
                centre of mass).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        torques = np.atleast_2d(np.asarray(torques, dtype=float))
        if len(qs) < 2 or len(qs) != len(torques):
            raise ToolAnalogyError(f"fit_payload needs at least 2 poses with one torque row "
                                   f"each, got {len(qs)} poses and {len(torques)} rows")
        n = self.arm_dofs
        rows = [self.payload_regressor(q) for q in qs]
        rhs = [t[:n] - self.gravity_torques(q)[:n] for q, t in zip(qs, torques, strict=True)]
        a, b = np.vstack(rows), np.concatenate(rhs)
        params, *_ = np.linalg.lstsq(a, b, rcond=None)
        residual = float(np.sqrt(np.mean((a @ params - b) ** 2)))
        mass = float(params[0])
        com = params[1:4] / mass if abs(mass) > 1e-9 else np.zeros(3)
        return PayloadFit(mass=mass, com=com, residual=residual)


@functools.lru_cache(maxsize=1)
def _panda_model() -> mujoco.MjModel:
    from toolanalogy_envs.robots import robot_spec

    return robot_spec("panda").compile()


def panda_dynamics(model: mujoco.MjModel | None = None) -> ArmDynamics:
    """:class:`ArmDynamics` of the Menagerie Panda (base ``link0``, hand on ``joint7``).

    Args:
        model: A model holding the Panda (a task env's ``env.unwrapped.model``); None for
            Menagerie's robot-only model.
    """
    return ArmDynamics(model if model is not None else _panda_model(), "link0", "joint7")
