"""Mass from joint torques: lift the object with the Panda and weigh it, as the paper's robot does.

The robot grasps the object at its grasp keypoint and lifts it with the pull skill's own
grasp-and-lift phase (:class:`toolanalogy_envs.skills.pull.PullSkill`, called, not copied), holds
it still, and reads its arm joint torques. The object's weight is then recovered from the
torques alone:

1. ``tau_meas`` (7,) [N m]: ``data.qfrc_actuator`` on the 7 arm joints, averaged over the hold
   window. The Panda base routes the gravity compensation of the arm's own links through the
   actuators (``actgravcomp``, see :mod:`toolanalogy_envs.panda`), so this is the arm's total
   joint torque, as Franka's torque sensors report it.
2. ``tau_free`` (7,) [N m]: what the *unloaded* arm needs in the same state, by MuJoCo inverse
   dynamics (``mujoco.mj_inverse``) on the robot-only Panda model
   (:func:`toolanalogy_envs.panda._ik_model`, the same Menagerie MJCF without the scene), at
   each sample's joint positions, velocities and accelerations (arm and fingers).
3. The payload acts on the hand as an external wrench ``w = (f, m)`` (force [N] and moment
   about the TCP [N m], world frame). The arm must add ``-J^T w`` to hold it, where ``J`` is the
   (6, 7) TCP Jacobian (``mj_jacSite``), so ``tau_meas - tau_free = -J^T w``; ``w`` is its
   least-squares solution (7 equations, 6 unknowns), and ``mass = -f_z / g``.

The moment gives the horizontal offset of the payload's centre of mass from the TCP,
``r = (f x m) / |f|^2`` (reported in ``details``).

Flags. ``saturated``: some arm joint reached 97 % of its torque limit during the window (then the
actuators cannot show the whole load). ``lifted``: the object hung from the fingers alone (both
fingers on it, the table not touching it, its lowest point raised by at least 5 mm) during the
whole window. When the object is not lifted or a joint saturates, part of the weight is carried
by the table (or not measured) and ``kg`` is a lower bound (``MassEstimate.lower_bound``).
``details["steady"]`` says whether the object also kept still in the grasp (turned by at most
3 deg and slid by at most 5 mm over the window); a slowly creeping object is still weighed
correctly (the motion is quasi-static), a fast-slipping one adds inertial forces.

Objects held far from their centre of mass (a 1 m cane grasped 10 cm from its end) turn in the
pinch grasp until their far end rests on the table: they come back not lifted, with a lower
bound. Weighing them at a grasp point nearer their middle (``grasp_point``) gives their full
weight.

Scene. Every task's objects are weighed in one weighing scene, :class:`WeighingEnv`: the Panda
task base (the table, the robot, the same contact and gripper physics as ToolPull-v0 and
ToolScoop-v0) with only the object on the table. The reach task's robot is Spot; weighing a
platform with Spot's arm would need its own grasp controller, so reach objects are weighed by
the same Panda routine (a platform too heavy for the Panda comes back flagged, with a lower
bound). The object lies with its grasp keypoint at a spot 0.45 m in front of the robot, turned so
that its body extends away from the robot; the seed moves that spot by up to 2 cm.

The grasp keypoint is the tool's own ``grasp`` (given, or transferred by the reasoner: pass a tool
whose keypoints are the transferred ones, or ``grasp_point``). Nothing of the object's mass is
read: the simulator uses it, the estimate only sees torques.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

import toolanalogy_envs  # noqa: F401  (MUJOCO_GL before mujoco loads)

# isort: split
import mujoco

from toolanalogy_envs.panda import JOINT_TORQUE_LIMITS, PandaToolEnv, _ik_model
from toolanalogy_reasoner.perception.observe import PerceptionError

__all__ = ["MassEstimate", "WeighingEnv", "estimate_mass", "payload_wrench"]

GRAVITY = 9.81  # [m/s^2] magnitude; the scenes use MuJoCo's default (0, 0, -9.81)
_WEIGH_SPOT = (0.45, -0.25)  # [m] nominal world (x, y) of the grasp keypoint
_WEIGH_JITTER = 0.02  # [m] half-range of the seeded offset of that spot
_SETTLE = 0.6  # [s] hold before the measurement window
_WINDOW = 0.4  # [s] measurement window
_SAMPLE_EVERY = 5  # physics steps between torque samples (10 ms)
_SATURATION = 0.97  # fraction of a joint's torque limit that counts as saturated
_MIN_RAISE = 0.005  # [m] the object's lowest point must rise this much to count as lifted
_MAX_SLIP_ANGLE = 3.0  # [deg] rotation of the object in the hand over the window
_MAX_SLIP_SHIFT = 0.005  # [m] translation of the object in the hand over the window
_TASKS = ("pull", "scoop", "reach")


@dataclasses.dataclass(frozen=True)
class MassEstimate:
    """A mass measured from joint torques.

    Attributes:
        kg: The estimate [kg] (>= 0). A lower bound when ``lower_bound`` is True.
        saturated: An arm joint reached its torque limit while holding the object.
        lifted: The object hung from the gripper alone, steadily, during the measurement.
        details: ``wrench`` (6,) [N, N m], ``com_offset`` (3,) [m] of the payload from the TCP
            (horizontal part), ``tau_measured`` / ``tau_unloaded`` / ``tau_payload`` (7,)
            [N m], ``torque_ratio`` (7,) peak |torque| / limit, ``residual`` [N m] of the
            least-squares fit, ``slip_angle`` [deg] and ``slip_shift`` [m] of the object in
            the hand over the window, ``steady`` (both small), ``raised`` [m] (rise of the
            object's lowest point), ``n_samples``, ``grasp`` (the pull skill's grasp metrics),
            ``task``, ``scene``, ``method``, ``seed``.
    """

    kg: float
    saturated: bool
    lifted: bool
    details: dict[str, Any]

    @property
    def lower_bound(self) -> bool:
        """True when ``kg`` only bounds the mass from below (saturated or not lifted)."""
        return self.saturated or not self.lifted


class WeighingEnv(PandaToolEnv):
    """The weighing scene: the Panda on its table with one object to lift (not a task).

    The robot, table, gripper and contact physics are those of the Panda tasks
    (:class:`~toolanalogy_envs.panda.PandaToolEnv`). ``reset(seed)`` lays the object flat (its
    frame's z up) with its ``grasp`` keypoint over a spot 0.45 m in front of the robot and
    0.25 m to its right (moved by up to 2 cm by the seed), turned about z so that the object's
    body (the centroid of its mesh, seen from the grasp keypoint) points along +x, away from
    the robot. There is no success test; :func:`estimate_mass` drives it.

    Args:
        tool: The object (a Tool, a registered name or a tool file).
        tool_mass: Optional mass override [kg].
        **kwargs: Other :class:`~toolanalogy_envs.base.ToolEnv` arguments.
    """

    task_name: ClassVar[str] = "weigh"
    source_tool: ClassVar[str] = "hockey_stick"

    def __init__(self, tool: Any = None, tool_mass: float | None = None, **kwargs: Any) -> None:
        super().__init__(tool=tool, tool_mass=tool_mass, **kwargs)

    def tool_held(self) -> bool:
        """True when both fingers touch the object and the table does not.

        The same test as ``ToolPullEnv.tool_held`` (the pull skill's grasp-and-lift reports it),
        from the Panda base's public contact queries.
        """
        return self.tool_in_gripper() and self.tool_contacts(self._table_only) == 0

    def _cache_ids(self) -> None:
        super()._cache_ids()
        self._table_only = np.array([self.table_geom])

    def _add_fixtures(self, spec: mujoco.MjSpec) -> None:
        return None

    def _reset_task(self) -> None:
        tool = self.tool
        grasp = np.asarray(tool.keypoints["grasp"], dtype=float)
        body = np.asarray(tool.mesh.centroid, dtype=float) - grasp
        yaw = -float(np.arctan2(body[1], body[0])) if np.hypot(body[0], body[1]) > 1e-6 else 0.0
        c, s = np.cos(yaw), np.sin(yaw)
        spot = np.asarray(_WEIGH_SPOT) + self.np_random.uniform(-_WEIGH_JITTER, _WEIGH_JITTER, 2)
        origin = spot - np.array([c * grasp[0] - s * grasp[1], s * grasp[0] + c * grasp[1]])
        self.place_tool(origin, yaw, 0.0)

    def _task_obs(self) -> np.ndarray:
        return np.zeros(0)

    def _evaluate(self) -> dict[str, Any]:
        return {"is_success": False}

    def _reward_terms(self, evaluation: dict[str, Any]) -> dict[str, float]:
        return {}

    def make_skill(self):
        """The pull skill, whose grasp-and-lift phase does the lifting."""
        from toolanalogy_envs.skills.pull import PullSkill

        return PullSkill(self)


def payload_wrench(q: np.ndarray, tau_payload: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares external wrench on the hand at the TCP from payload joint torques.

    Args:
        q: Robot configuration (9,): arm joints (7) [rad] and finger joints (2) [m].
        tau_payload: ``tau_measured - tau_unloaded`` (7,) [N m].

    Returns:
        ``(w, residual)``: the wrench (6,) (force [N], moment about the TCP [N m], world
        frame) with ``tau_payload = -J^T w``, and the fit residual norm [N m].
    """
    model = _ik_model()
    data = mujoco.MjData(model)
    data.qpos[:9] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    jac = np.zeros((6, model.nv))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], model.site("tcp").id)
    jt = jac[:, :7].T  # (7, 6)
    w, *_ = np.linalg.lstsq(jt, -np.asarray(tau_payload, dtype=float), rcond=None)
    return w, float(np.linalg.norm(jt @ w + tau_payload))


class _UnloadedArm:
    """Inverse dynamics of the robot-only Panda: the torques the empty arm needs."""

    def __init__(self) -> None:
        self.model = _ik_model()
        self.data = mujoco.MjData(self.model)

    def torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        d = self.data
        d.qpos[:9], d.qvel[:9], d.qacc[:9] = q, qd, qdd
        mujoco.mj_inverse(self.model, d)
        return d.qfrc_inverse[:7].copy()


def _hand_relative(env: PandaToolEnv) -> tuple[np.ndarray, np.ndarray]:
    """The object's pose in the TCP frame: position (3,) [m] and rotation (3, 3)."""
    tcp, rot = env.tcp_pose()
    pos, r_tool = env.tool_pose()
    return rot.T @ (pos - tcp), rot.T @ r_tool


def estimate_mass(
    task: str,
    tool: Any,
    *,
    seed: int,
    grasp_point: np.ndarray | None = None,
    torque_noise: float = 0.0,
) -> MassEstimate:
    """Weigh an object by lifting it with the Panda and reading its joint torques.

    Args:
        task: The task the object is a candidate for (``"pull"``, ``"scoop"``, ``"reach"`` or
            an env id); recorded. All are weighed in :class:`WeighingEnv` (module docstring).
        tool: The object: a ``toolanalogy_envs.Tool``, a registered name or a tool file. Its
            mass drives the simulation only.
        seed: Reset seed of the weighing scene (and of the torque noise).
        grasp_point: Grasp point (3,) [m] in the tool frame, e.g. a transferred keypoint;
            default the tool's ``grasp`` keypoint.
        torque_noise: Standard deviation of Gaussian noise on each torque sample [N m] (the
            Franka's joint torque sensors are good to a few 0.01 N m).

    Returns:
        The :class:`MassEstimate`.

    Raises:
        PerceptionError: On bad arguments or if the simulation becomes unstable.
        UnknownNameError: On an unknown task or tool name.
    """
    from toolanalogy_envs.base import resolve_tool
    from toolanalogy_envs.rollout import TASK_ENV_IDS, env_id_for
    from toolanalogy_envs.skills.pull import PullSkill

    env_id = env_id_for(task)
    task_name = next(n for n, e in TASK_ENV_IDS.items() if e == env_id)
    if torque_noise < 0:
        raise PerceptionError(f"torque_noise must be >= 0 [N m], got {torque_noise}")
    obj = resolve_tool(tool, WeighingEnv.source_tool)
    if grasp_point is not None:
        point = np.asarray(grasp_point, dtype=float).reshape(3)
        obj = dataclasses.replace(obj, keypoints={**obj.keypoints, "grasp": point})
    rng = np.random.default_rng(seed)
    env = WeighingEnv(tool=obj)
    try:
        env.reset(seed=seed)
        skill = PullSkill(env)
        grasp: dict[str, Any] = {"descent_blocked": False}
        skill.metrics = grasp
        lowest_rest = float(skill._tool_points_world()[:, 2].min())
        ok = skill._grasp_and_lift(grasp) and skill.wait(_SETTLE)
        if not ok:
            raise PerceptionError(
                f"the weighing simulation of {obj.name!r} became unstable (seed {seed}); try "
                "another seed"
            )
        unloaded = _UnloadedArm()
        limits = np.asarray(JOINT_TORQUE_LIMITS)
        n = max(1, int(round(_WINDOW / (env.model.opt.timestep * _SAMPLE_EVERY))))
        tau_meas, tau_free, qs, ratios = [], [], [], []
        held_all = True
        vadr = np.concatenate([env._arm_vadr, _finger_dofs(env)])  # the robot's 9 dofs
        pose0 = _hand_relative(env)
        for _ in range(n):
            if not env.physics_step(_SAMPLE_EVERY):
                raise PerceptionError(f"the weighing simulation of {obj.name!r} became unstable")
            d = env.data
            q = env.ik_qpos()
            tau = d.qfrc_actuator[env._arm_vadr].copy()
            if torque_noise > 0:
                tau += rng.normal(0.0, torque_noise, 7)
            tau_meas.append(tau)
            tau_free.append(unloaded.torques(q, d.qvel[vadr], d.qacc[vadr]))
            qs.append(q)
            ratios.append(np.abs(d.qfrc_actuator[env._arm_vadr]) / limits)
            held_all &= bool(env.tool_held())
        pose1 = _hand_relative(env)
        raised = float(skill._tool_points_world()[:, 2].min()) - lowest_rest
    finally:
        env.close()
    tau_meas_m, tau_free_m = np.mean(tau_meas, axis=0), np.mean(tau_free, axis=0)
    tau_payload = tau_meas_m - tau_free_m
    w, residual = payload_wrench(np.mean(qs, axis=0), tau_payload)
    force, moment = w[:3], w[3:]
    com = np.cross(force, moment) / max(float(force @ force), 1e-12)
    peak = np.max(ratios, axis=0)
    slip_angle = float(np.degrees(np.arccos(np.clip((np.trace(pose0[1].T @ pose1[1]) - 1) / 2,
                                                    -1.0, 1.0))))
    slip_shift = float(np.linalg.norm(pose1[0] - pose0[0]))
    saturated = bool(np.any(peak >= _SATURATION))
    lifted = bool(held_all and raised >= _MIN_RAISE)
    steady = bool(slip_angle <= _MAX_SLIP_ANGLE and slip_shift <= _MAX_SLIP_SHIFT)
    return MassEstimate(
        kg=max(0.0, float(-force[2] / GRAVITY)),
        saturated=saturated,
        lifted=lifted,
        details={
            "wrench": w,
            "com_offset": com,
            "tau_measured": tau_meas_m,
            "tau_unloaded": tau_free_m,
            "tau_payload": tau_payload,
            "torque_ratio": peak,
            "residual": residual,
            "slip_angle": slip_angle,
            "slip_shift": slip_shift,
            "steady": steady,
            "raised": raised,
            "n_samples": n,
            "grasp": dict(grasp),
            "task": task_name,
            "scene": "WeighingEnv (Panda)",
            "method": "MuJoCo mj_inverse on the robot-only Panda model (panda._ik_model)",
            "seed": int(seed),
        },
    )


def _finger_dofs(env: PandaToolEnv) -> np.ndarray:
    m = env.model
    return np.array([m.jnt_dofadr[m.joint(f"finger_joint{i}").id] for i in (1, 2)])
