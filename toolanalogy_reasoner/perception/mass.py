"""Mass from joint torques: lift the object with the Panda and weigh it, as the paper's robot does.

The robot grasps the object, lifts it with the pull skill's own grasp-and-lift phase
(:class:`toolanalogy_envs.skills.pull.PullSkill`, called, not copied), holds it, and reads its arm
joint torques at every physics step (2 ms) of a 0.4 s window. The object's weight is recovered
from the torques alone:

1. ``tau_meas`` (7,) [N m]: ``data.qfrc_actuator`` on the 7 arm joints. The Panda base routes the
   gravity compensation of the arm's own links through the actuators (``actgravcomp``, see
   :mod:`toolanalogy_envs.panda`), so this is the arm's total joint torque, as Franka's torque
   sensors report it.
2. ``tau_free`` (7,) [N m]: what the *unloaded* arm needs in the same state, by MuJoCo inverse
   dynamics (``mujoco.mj_inverse``) on the robot-only Panda model
   (:func:`toolanalogy_envs.panda._ik_model`, the same Menagerie MJCF without the scene), at the
   step's joint positions, velocities and accelerations (arm and fingers).
3. The payload acts on the hand as an external wrench ``w = (f, m)`` (force [N] and moment
   about the TCP [N m], world frame). The arm must add ``-J^T w`` to hold it, where ``J`` is the
   (6, 7) TCP Jacobian (``mj_jacSite``), so ``tau_meas - tau_free = -J^T w``; ``w`` is its
   least-squares solution (7 equations, 6 unknowns), found at every step and averaged.
4. Momentum balance over the window: the hand and whatever else touches the object hold up
   ``m (g + a_z)``, where ``a_z`` is the object's mean vertical acceleration over the window
   (its tracked velocity change divided by the window, at its geometric centre), so
   ``mass = -mean(f_z) / (g + a_z)``.

Every step is read, not every fifth: a grasp that chatters (an object jammed against one
finger, swinging at tens of Hz) has a per-step force that swings by more than its weight, and
sampling it every 10 ms aliased that swing into a wrong mean (held-out stick 9 of the pipeline
test: 0.48 kg read for 0.293 kg).

The moment gives the horizontal offset of the payload's centre of mass from the TCP,
``r = (f x m) / |f|^2`` (reported in ``details``).

Flags. ``saturated``: some arm joint reached 97 % of its torque limit during the window.
``lifted``: during the whole window the object touched the hand or the fingers and nothing
else, its lowest point was raised by at least 5 mm, and the reading was quasi-static (mean
vertical acceleration at most 0.05 g, per-step force spread at most 0.02 kg + 5 %). Otherwise
``kg`` is a lower bound (``MassEstimate.lower_bound``), and an honest one:

- resting partly on the table top, the object is pushed up by it, never down (the top is
  horizontal, so its friction is horizontal): the reading is below the weight;
- touching anything else (the robot's base, a table edge) friction may pull it down, so the
  reading bounds nothing and ``kg`` is 0 (``details["upward_support_only"]`` False);
- a bound is lowered by two standard errors of the window mean (a chattering reading), which
  also covers the simulator's contact bookkeeping under chatter (its per-step contact forces
  then add up to up to 1 % more than the momentum change the integrator applies).

Grasp (``grasp="centroid"``, the default). Objects held far from their centre of mass (a 1 m
cane grasped 10 cm from its end) turn in the pinch until their far end rests on the table, and
come back as lower bounds. So the robot first looks at the object in the weighing scene
(one close-up depth view, :func:`~toolanalogy_reasoner.perception.observe.observe_env`) and
grasps it at the seen point nearest the centroid of the seen surface where the cross-section
fits the fingers (:func:`weighing_grasp`); if that gives no full reading it also weighs at
the keypoint grasp and returns the better reading (a full one, else the larger bound: both are
bounds). ``grasp="keypoint"`` weighs at the keypoint grasp only.

Scene. Every task's objects are weighed in one weighing scene,
:class:`~toolanalogy_envs.weighing.WeighingEnv`: the Panda task base (the table, the robot, the
same contact and gripper physics as ToolPull-v0 and ToolScoop-v0) with only the object on the
table. The reach task's robot is Spot; weighing a platform with Spot's arm would need its own
grasp controller, so reach objects are weighed by the same Panda routine (a platform wider than
the 8 cm fingers comes back with a lower bound, usually 0). The object lies with its weighing
grasp at a spot 0.45 m in front of the robot, turned so that its body extends away from the
robot as seen from the keypoint grasp; the seed moves that spot by up to 2 cm.

The keypoint grasp is the tool's own ``grasp`` (given, or transferred by the reasoner: pass
``grasp_point``). Nothing of the object's mass is read: the simulator uses it, the estimate only
sees torques (and, for the grasp, depth pixels and the object's tracked pose).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import toolanalogy_envs  # noqa: F401  (MUJOCO_GL before mujoco loads)

# isort: split
import mujoco
from scipy.spatial import cKDTree

from toolanalogy_envs.base import resolve_tool
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.panda import JOINT_TORQUE_LIMITS, _ik_model
from toolanalogy_envs.skills.pull import PullSkill
from toolanalogy_envs.tool import Tool
from toolanalogy_envs.weighing import WeighingEnv
from toolanalogy_reasoner.perception.observe import PerceptionError, observe_env
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["MassEstimate", "ViewGrasp", "best_reading", "estimate_mass", "payload_wrench",
           "view_grasp", "weighing_grasp"]

GRAVITY = 9.81  # [m/s^2] magnitude; the scenes use MuJoCo's default (0, 0, -9.81)
_SETTLE = 0.6  # [s] hold before the measurement window
_WINDOW = 0.4  # [s] measurement window
_SATURATION = 0.97  # fraction of a joint's torque limit that counts as saturated
_MIN_RAISE = 0.005  # [m] the object's lowest point must rise this much to count as lifted
_MAX_SLIP_ANGLE = 3.0  # [deg] rotation of the object in the hand over the window
_MAX_SLIP_SHIFT = 0.005  # [m] translation of the object in the hand over the window
_MAX_MEAN_ACCEL = 0.05  # mean vertical acceleration of the object over the window, in g,
# up to which the reading counts as quasi-static
_MAX_SPREAD_KG = 0.02  # [kg] and
_MAX_SPREAD = 0.05  # fraction of the estimate: largest standard deviation of the per-step
# vertical force (in kg) over the window for a quasi-static reading (a chattering grasp is not)
_BOUND_SIGMAS = 2.0  # standard errors of the window mean a lower bound is lowered by
_GRASP_MODES = ("centroid", "keypoint")
_REGRASP_MIN_SHIFT = 0.02  # [m] a view grasp closer than this to the keypoint is not tried
_MAX_CANDIDATES = 400  # seen points tried as view grasps (every k-th, nearest first)
_AXIS_RADIUS = 0.05  # [m] neighbourhood giving the local handle direction at a candidate
_MIN_NEIGHBOURS = 20  # seen points that neighbourhood needs
_MIN_ELONGATION = 4.0  # variance ratio along / across the handle direction it needs
_FINGER_HALF_WIDTH = 0.015  # [m] half the fingers' extent along the handle
_MIN_SLICE_POINTS = 5  # seen points between the fingers it needs
_MAX_TILT_TABLE = 5.0  # [deg] largest tilt of a table contact's normal from the vertical for
# which the table can only push the object up (beyond it friction may pull it down)
_MAX_GRASP_SPAN = 0.06  # [m] widest seen cross-section the 8 cm fingers are sent to
_MIN_GRASP_HEIGHT = 0.005  # [m] a slice must rise this much above the table


@dataclasses.dataclass(frozen=True)
class MassEstimate:
    """A mass measured from joint torques.

    Attributes:
        kg: The estimate [kg] (>= 0). A lower bound when ``lower_bound`` is True.
        saturated: An arm joint reached its torque limit while holding the object.
        lifted: The object hung from the hand alone, raised and quasi-static, during the
            whole measurement window (module docstring).
        details: ``wrench`` (6,) [N, N m] (window mean), ``com_offset`` (3,) [m] of the
            payload from the TCP (horizontal part), ``torque_ratio`` (7,) peak |torque| /
            limit, ``residual`` [N m] of the least-squares fit (mean), ``slip_angle`` [deg] and
            ``slip_shift`` [m] of the object in the hand over the window, ``steady`` (both
            small), ``hung_free`` (only the hand touched it), ``upward_support_only`` (else
            only the table top), ``measured_kg`` (the reading before the bound rules),
            ``static_kg`` (without the acceleration term), ``mean_accel`` [m/s^2],
            ``kg_spread`` (standard deviation of the per-step reading [kg]),
            ``quasi_static``, ``raised`` [m] (rise of the object's lowest point),
            ``n_samples``, ``grasp`` (the pull skill's grasp metrics), ``grasp_point`` (3,)
            [m] (tool frame, the grasp of this reading), ``attempts`` (every weighing made:
            grasp label, point, kg, flags or error), ``view_grasp`` (the grasp the view gave,
            or None), ``grasp_mode``, ``task``, ``scene``, ``method``, ``seed``.
    """

    kg: float
    saturated: bool
    lifted: bool
    details: dict[str, Any]

    @property
    def lower_bound(self) -> bool:
        """True when ``kg`` only bounds the mass from below (saturated or not lifted)."""
        return self.saturated or not self.lifted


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

    def payload(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                tau: np.ndarray) -> tuple[np.ndarray, float]:
        """The payload wrench (6,) at the TCP and the fit residual [N m] for measured arm
        torques ``tau`` (7,) in the state (q, qd, qdd) (see :func:`payload_wrench`)."""
        tau_payload = tau - self.torques(q, qd, qdd)  # leaves the kinematics of q in data
        jac = np.zeros((6, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jac[:3], jac[3:], self.model.site("tcp").id)
        jt = jac[:, :7].T
        w, *_ = np.linalg.lstsq(jt, -tau_payload, rcond=None)
        return w, float(np.linalg.norm(jt @ w + tau_payload))


def estimate_mass(
    task: str,
    tool: Tool | str,
    *,
    seed: int,
    grasp_point: np.ndarray | None = None,
    torque_noise: float = 0.0,
    grasp: str = "centroid",
) -> MassEstimate:
    """Weigh an object by lifting it with the Panda and reading its joint torques.

    Args:
        task: The task the object is a candidate for (``"pull"``, ``"scoop"``, ``"reach"`` or
            an env id); recorded. All are weighed in :class:`WeighingEnv` (module docstring).
        tool: The object: a ``toolanalogy_envs.Tool``, a registered name or a tool file. Its
            mass drives the simulation only.
        seed: Reset seed of the weighing scene (and of the torque noise).
        grasp_point: The keypoint grasp (3,) [m] in the tool frame, e.g. a transferred
            keypoint; default the tool's ``grasp`` keypoint. It sets how the object is laid in
            the weighing scene and is the fallback weighing grasp.
        torque_noise: Standard deviation of Gaussian noise on each torque sample [N m] (the
            Franka's joint torque sensors are good to a few 0.01 N m).
        grasp: ``"centroid"`` (default): weigh first at a grasp chosen from a depth view of
            the object (:func:`weighing_grasp`: the graspable cross-section nearest the
            centroid of the seen points), then, if that does not give a full reading, at the
            keypoint grasp, and return the better reading (module docstring).
            ``"keypoint"``: weigh at the keypoint grasp only.

    Returns:
        The :class:`MassEstimate`; ``details["attempts"]`` lists every weighing made.

    Raises:
        PerceptionError: On bad arguments, or if every weighing became unstable.
        UnknownNameError: On an unknown task or tool name.
    """
    task_name = lookup_task(task).name
    if torque_noise < 0:
        raise PerceptionError(f"torque_noise must be >= 0 [N m], got {torque_noise}")
    if grasp not in _GRASP_MODES:
        raise PerceptionError(f"grasp must be one of {_GRASP_MODES}, got {grasp!r}")
    obj = resolve_tool(tool, WeighingEnv.source_tool)
    keypoint = np.asarray(obj.keypoints["grasp"] if grasp_point is None else grasp_point,
                          dtype=float).reshape(3)
    obj = dataclasses.replace(obj, keypoints={**obj.keypoints, "grasp": keypoint})
    plan, view_grasp = _grasp_plan(obj, keypoint, seed, grasp)
    best, attempts = best_reading(
        plan, lambda point: _weigh(obj, point, keypoint, seed=seed, torque_noise=torque_noise))
    best.details.update(task=task_name, attempts=attempts, view_grasp=view_grasp,
                        grasp_mode=grasp)
    return best


def best_reading(plan: Sequence[tuple[str, Any]], weigh_one: Callable[[Any], MassEstimate]
                 ) -> tuple[MassEstimate, list[dict[str, Any]]]:
    """Weigh at each grasp of ``plan`` (``(label, grasp)``, a grasp being a tool-frame point or
    a :class:`ViewGrasp`) in turn until one gives a full reading.

    Returns:
        The first full reading (else the largest bound) and every attempt as JSON (grasp label,
        point, kg and flags, or the error).

    Raises:
        ToolAnalogyError: The last error, when every weighing failed.
    """
    attempts: list[dict[str, Any]] = []
    readings: list[MassEstimate] = []
    error: Exception | None = None
    for label, grasp in plan:
        point = getattr(grasp, "point", grasp)
        try:
            est = weigh_one(grasp)
        except ToolAnalogyError as exc:  # unstable, or the grasp point is off the object
            attempts.append({"grasp": label, "grasp_point": point, "error": str(exc)})
            error = exc
            continue
        attempts.append({"grasp": label, "grasp_point": point, "kg": est.kg,
                         "lower_bound": est.lower_bound, "lifted": est.lifted,
                         "saturated": est.saturated})
        readings.append(est)
        if not est.lower_bound:
            break
    if not readings:
        if error is None:
            raise PerceptionError("nothing to weigh: the grasp plan is empty")
        raise error
    full = [r for r in readings if not r.lower_bound]
    return (full[0] if full else max(readings, key=lambda r: r.kg)), attempts


def _grasp_plan(obj: Tool, keypoint: np.ndarray, seed: int, grasp: str
                ) -> tuple[list[tuple[str, np.ndarray]], np.ndarray | None]:
    """The weighings to try, in order (``(label, tool-frame grasp (3,) [m])``), and the grasp
    the depth view gave (None when not looked for or not found)."""
    plan: list[tuple[str, np.ndarray]] = []
    view_grasp = None
    if grasp == "centroid":
        try:
            view_grasp = weighing_grasp(obj, seed=seed)
        except PerceptionError:  # not seen from the scene's camera: weigh at the keypoint
            view_grasp = None
        if view_grasp is not None and np.linalg.norm(view_grasp - keypoint) > _REGRASP_MIN_SHIFT:
            plan.append(("centroid", view_grasp))
    plan.append(("keypoint", keypoint))
    return plan, view_grasp


@dataclasses.dataclass(frozen=True)
class _Window:
    """What one measurement window recorded, step by step (n steps)."""

    wrenches: np.ndarray  # (n, 6) payload wrench at the TCP [N, N m], world frame
    ratios: np.ndarray  # (n, 7) |arm torque| / limit, before noise
    residuals: np.ndarray  # (n,) least-squares residual [N m]
    hung_free: bool  # only the hand and the fingers touched the object, at every step
    upward_only: bool  # anything else it touched could only push it up, at every step
    accel: float  # [m/s^2] mean vertical acceleration of the object's centre
    raised: float  # [m] rise of the object's lowest point since it rested on the table
    slip_angle: float  # [deg] rotation of the object in the hand over the window
    slip_shift: float  # [m] translation of the object in the hand over the window
    grasp_metrics: dict[str, Any]  # the pull skill's grasp-and-lift metrics


def _weigh(obj: Tool, point: np.ndarray, anchor: np.ndarray, *, seed: int,
           torque_noise: float) -> MassEstimate:
    """One weighing of ``obj`` grasped at ``point`` (tool frame), laid out by ``anchor``."""
    held = dataclasses.replace(obj, keypoints={**obj.keypoints, "grasp": np.asarray(point)})
    rng = np.random.default_rng(seed)
    env = WeighingEnv(tool=held, anchor=anchor)
    try:
        env.reset(seed=seed)
        window = _record_window(env, obj, seed, rng, torque_noise)
    finally:
        env.close()
    return _reading(window, point, seed)


def _record_window(env: WeighingEnv, obj: Tool, seed: int, rng: np.random.Generator,
                   torque_noise: float) -> _Window:
    """Grasp and lift the object, settle, then record every physics step of the window."""
    skill = PullSkill(env)
    metrics: dict[str, Any] = {"descent_blocked": False}
    skill.metrics = metrics
    lowest_rest = float(skill._tool_points_world()[:, 2].min())
    if not (skill._grasp_and_lift(metrics) and skill.wait(_SETTLE)):
        raise PerceptionError(
            f"the weighing simulation of {obj.name!r} became unstable (seed {seed}); try "
            "another seed"
        )
    m, d = env.model, env.data
    unloaded = _UnloadedArm()
    limits = np.asarray(JOINT_TORQUE_LIMITS)
    n = max(1, int(round(_WINDOW / m.opt.timestep)))
    centre = np.asarray(obj.mesh.centroid, dtype=float)  # tracked point, tool frame
    wrenches, ratios, residuals = [], [], []
    free_all, upward_all = True, True
    min_cos = float(np.cos(np.radians(_MAX_TILT_TABLE)))
    pose0 = env.tool_pose_in_hand()
    v0 = env.tool_point_velocity(centre)
    for _ in range(n):
        if not env.physics_step(1):
            raise PerceptionError(f"the weighing simulation of {obj.name!r} became unstable")
        tau = d.qfrc_actuator[env.arm_dofs].copy()
        ratios.append(np.abs(tau) / limits)
        if torque_noise > 0:
            tau += rng.normal(0.0, torque_noise, 7)
        dofs = env.robot_dofs
        w, res = unloaded.payload(env.ik_qpos(), d.qvel[dofs], d.qacc[dofs], tau)
        wrenches.append(w)
        residuals.append(res)
        free, upward = _contact_state(env, env.hand_geom_mask, min_cos)
        free_all &= free
        upward_all &= upward
    v1 = env.tool_point_velocity(centre)
    pose1 = env.tool_pose_in_hand()
    angle = np.clip((np.trace(pose0[1].T @ pose1[1]) - 1) / 2, -1.0, 1.0)
    return _Window(
        wrenches=np.asarray(wrenches), ratios=np.asarray(ratios),
        residuals=np.asarray(residuals), hung_free=bool(free_all),
        upward_only=bool(upward_all), accel=float((v1[2] - v0[2]) / (n * m.opt.timestep)),
        raised=float(skill._tool_points_world()[:, 2].min()) - lowest_rest,
        slip_angle=float(np.degrees(np.arccos(angle))),
        slip_shift=float(np.linalg.norm(pose1[0] - pose0[0])), grasp_metrics=dict(metrics))


def _reading(window: _Window, point: np.ndarray, seed: int) -> MassEstimate:
    """The mass and its flags from a recorded window (module docstring, steps 3 and 4)."""
    n = len(window.wrenches)
    w = window.wrenches.mean(axis=0)
    force, moment = w[:3], w[3:]
    # Momentum balance over the window: what the hand and the table together hold up is
    # m (g + mean vertical acceleration); the table can only push up.
    accel = window.accel
    support = GRAVITY + accel
    measured = max(0.0, float(-force[2] / support)) if support > 0.5 * GRAVITY else 0.0
    # Held, or resting on the table top, the reading bounds the mass from below; touching
    # anything else, friction may have pulled the object down, so it bounds nothing.
    kg = measured if (window.hung_free or window.upward_only) else 0.0
    fz = -window.wrenches[:, 2] / GRAVITY
    spread = float(np.std(fz))
    quasi_static = bool(abs(accel) <= _MAX_MEAN_ACCEL * GRAVITY
                        and spread <= _MAX_SPREAD_KG + _MAX_SPREAD * measured)
    lifted = bool(window.hung_free and window.raised >= _MIN_RAISE and quasi_static)
    peak = np.max(window.ratios, axis=0)
    saturated = bool(np.any(peak >= _SATURATION))
    if saturated or not lifted:
        # A bound, from a reading that may swing (a chattering grasp): two standard errors of
        # the window mean below it, which also covers the simulator's contact-force
        # bookkeeping under chatter (measured up to 1 % above the weight).
        kg = max(0.0, kg - _BOUND_SIGMAS * spread / np.sqrt(n))
    details = {
        "wrench": w,
        "com_offset": np.cross(force, moment) / max(float(force @ force), 1e-12),
        "torque_ratio": peak,
        "residual": float(np.mean(window.residuals)),
        "slip_angle": window.slip_angle,
        "slip_shift": window.slip_shift,
        "steady": bool(window.slip_angle <= _MAX_SLIP_ANGLE
                       and window.slip_shift <= _MAX_SLIP_SHIFT),
        "hung_free": window.hung_free,
        "upward_support_only": window.upward_only,
        "measured_kg": measured,
        "mean_accel": accel,
        "quasi_static": quasi_static,
        "static_kg": max(0.0, float(-force[2] / GRAVITY)),
        "kg_spread": spread,
        "raised": window.raised,
        "n_samples": n,
        "grasp": window.grasp_metrics,
        "grasp_point": np.asarray(point, dtype=float),
        "scene": "WeighingEnv (Panda)",
        "method": "MuJoCo mj_inverse on the robot-only Panda model (panda._ik_model)",
        "seed": int(seed),
    }
    return MassEstimate(kg=kg, saturated=saturated, lifted=lifted, details=details)


def weighing_grasp(tool: Tool | str, *, seed: int,
                   anchor: np.ndarray | None = None) -> np.ndarray | None:
    """A weighing grasp chosen from one depth view of the object in the weighing scene.

    The object lies in :class:`WeighingEnv` as the keypoint grasp (``anchor``, default the
    tool's ``grasp``) lays it out; a close-up depth camera on the scene's overview line of
    sight (:func:`~toolanalogy_reasoner.perception.observe.observe_env`) sees it. The seen
    points are cut into 1 cm slices along their horizontal principal axis; a slice is
    graspable when the points in it and its two neighbours span at most 6 cm across the axis
    (the fingers open to 8 cm) and rise above the table. The grasp is the graspable slice
    nearest the points' centroid along the axis: across the axis at the middle of the slice's
    span, at half the slice's top height above the table (a shaft's axis).

    Only the depth pixels decide the point. It is returned in the tool frame (the skill
    takes tool-frame keypoints), converted with the simulator's pose of the object, a
    bookkeeping step a real robot, which acts on world points, does not need.

    Args:
        tool: The object (a Tool, a name or a tool file).
        seed: Reset seed of the weighing scene.
        anchor: The keypoint grasp (3,) [m], tool frame, that lays the object out.

    Returns:
        The grasp (3,) [m] in the tool frame, or None when no slice is graspable.
    """
    obj = resolve_tool(tool, WeighingEnv.source_tool)
    if anchor is not None:
        obj = dataclasses.replace(obj, keypoints={**obj.keypoints, "grasp": np.asarray(anchor)})
    env = WeighingEnv(tool=obj, render_mode="depth_array", visual_meshes=False)
    try:
        env.reset(seed=seed)
        points, support, camera = observe_env(env)
        pos, rot = env.tool_pose()
    finally:
        env.close()
    point = _grasp_from_points(points, support, camera)
    return None if point is None else rot.T @ (point - pos)


@dataclasses.dataclass(frozen=True)
class ViewGrasp:
    """A grasp read off seen points: where the fingers close and how.

    Attributes:
        point: The grasp (3,) [m], world frame: across the handle at the middle of the seen
            cross-section, at half its top height above the support.
        closing: Horizontal unit direction (3,) across the local handle axis.
        top: Height [m] of the highest seen point in the cross-section.
    """

    point: np.ndarray
    closing: np.ndarray
    top: float


def _grasp_from_points(points: np.ndarray, support: float,
                       camera: np.ndarray | None = None) -> np.ndarray | None:
    """The weighing grasp (3,) [m], world frame, from seen points (n, 3) (see
    :func:`weighing_grasp`); None when no seen point is graspable."""
    grasp = view_grasp(points, support, camera)
    return None if grasp is None else grasp.point


def view_grasp(points: np.ndarray, support: float, camera: np.ndarray | None = None,
               near: np.ndarray | None = None, max_radius: float | None = None
               ) -> ViewGrasp | None:
    """The graspable cross-section of seen points (n, 3) [m] nearest a point (module docstring).

    Each point stands for the surface patch its pixel covers, which grows with the square of
    its distance from the camera (3,) [m]; the centroid weighs the points by it, so the near
    part of a long object does not pull it closer (unweighted without a camera).

    Args:
        points: Seen points (n, 3) [m], world frame.
        support: Height [m] of the surface they rest on.
        camera: The camera's position (3,) [m], or None.
        near: Horizontal position (2,) [m] to search from (default that weighted centroid).
        max_radius: Only seen points at most this far [m] from the robot's vertical axis (the
            world's z axis) are tried: the arm's reach. None: no limit.

    Returns:
        The :class:`ViewGrasp`, or None when no seen point is graspable.
    """
    if len(points) < _MIN_NEIGHBOURS:
        return None
    xy = points[:, :2]
    if near is None:
        weight = (np.ones(len(points)) if camera is None
                  else np.sum((points - np.asarray(camera)) ** 2, axis=1))
        centre = weight @ xy / weight.sum()
    else:
        centre = np.asarray(near, dtype=float)[:2]
    tree = cKDTree(xy)
    step = max(1, len(points) // _MAX_CANDIDATES)
    candidates = np.arange(0, len(points), step)
    if max_radius is not None:
        candidates = candidates[np.linalg.norm(xy[candidates], axis=1) <= max_radius]
    order = candidates[np.argsort(np.linalg.norm(xy[candidates] - centre, axis=1),
                                  kind="stable")]
    for i in order:
        section = _section(points, xy, tree, int(i), support)
        if section is not None:
            return section
    return None


def _section(points: np.ndarray, xy: np.ndarray, tree: cKDTree, i: int,
             support: float) -> ViewGrasp | None:
    """The cross-section between the fingers at seen point ``i``, if the fingers fit it."""
    near = np.asarray(tree.query_ball_point(xy[i], _AXIS_RADIUS), dtype=int)
    if len(near) < _MIN_NEIGHBOURS:
        return None
    local = xy[near] - xy[near].mean(axis=0)
    vals, vecs = np.linalg.eigh(local.T @ local)
    if vals[1] < _MIN_ELONGATION * max(vals[0], 1e-12):
        return None  # no clear handle direction here (a plate, a corner)
    along, across = vecs[:, 1], vecs[:, 0]
    rel = xy[near] - xy[i]
    slab = near[np.abs(rel @ along) <= _FINGER_HALF_WIDTH]
    p = (xy[slab] - xy[i]) @ across
    if len(slab) < _MIN_SLICE_POINTS or np.ptp(p) > _MAX_GRASP_SPAN:
        return None
    top = float(points[slab, 2].max())
    if top - support < _MIN_GRASP_HEIGHT:
        return None
    g = xy[i] + 0.5 * (p.min() + p.max()) * across
    return ViewGrasp(np.array([g[0], g[1], support + 0.5 * (top - support)]),
                     np.array([across[0], across[1], 0.0]), top)


def _contact_state(env: WeighingEnv, hand: np.ndarray, min_cos: float) -> tuple[bool, bool]:
    """``(free, upward_only)`` for the object's contacts now.

    ``free``: it touches the hand or the fingers and nothing else. ``upward_only``: whatever
    else it touches is the table's top, through contacts whose normals lie within
    ``arccos(min_cos)`` of the vertical, so those can only push it up (the friction of the
    table top is horizontal); a contact on a side face or an edge, or with any other body
    (the robot's base, say), may pull it down through friction.
    """
    d = env.data
    if d.ncon == 0:
        return False, True
    pairs = d.contact.geom[: d.ncon]
    t0, t1 = env.is_tool_geom[pairs[:, 0]], env.is_tool_geom[pairs[:, 1]]
    mine = np.nonzero(t0 ^ t1)[0]
    other = np.where(t0, pairs[:, 1], pairs[:, 0])[mine]
    on_hand = hand[other]
    free = bool(len(other) and on_hand.all())
    rest = mine[~on_hand]
    upward = all(
        pairs[c, 0] == env.table_geom or pairs[c, 1] == env.table_geom for c in rest
    ) and all(abs(d.contact.frame[c, 2]) >= min_cos for c in rest)
    return free, bool(upward)
