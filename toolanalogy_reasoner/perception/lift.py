"""Weighing a candidate through its scene handle, from measured signals only.

:func:`weigh` is how the reasoner weighs a candidate. With ideal sensing it is the simulator's
privileged weighing of :func:`~toolanalogy_reasoner.perception.mass.estimate_mass` (the grasp
converted into the object's frame with its true pose, the object laid out by its true
centroid, the "lifted" flag from the simulator's contacts), kept so old figures can be
reproduced. With realistic sensing (the default) it uses what a robot measures:

1. **Look.** One close-up view of the candidate in the weighing scene
   (:func:`~toolanalogy_reasoner.perception.observe.observe`, the depth model and the
   segmentation of realistic sensing).
2. **Plan.** The grasp is the graspable cross-section of the seen points nearest their
   centroid within the arm's reach (0.78 m from its axis, the pull skill's top-down reach;
   :func:`~toolanalogy_reasoner.perception.mass.view_grasp`: across the local handle axis, at
   half the section's seen height). If that gives no full reading, the
   transferred grasp keypoint is tried too (only where the weighing scene shares the task
   scene's frame, see :class:`~toolanalogy_reasoner.perception.scene.CandidateScene`), at the
   seen cross-section nearest it.
3. **Lift and read.** The handle lifts the candidate as planned and returns the robot's sensor
   log: joint angles and velocities, joint torques through the torque sensor model, finger gaps,
   and a depth frame of the object held up.
4. **Mass.** As in :mod:`~toolanalogy_reasoner.perception.mass`: the payload wrench at the TCP
   by least squares on ``tau_measured - tau_unloaded`` (MuJoCo inverse dynamics of the
   robot-only Panda at the measured joint state; accelerations by finite differences of the
   measured velocities), averaged over the window; ``mass = -mean(f_z) / (g + a_z)`` with
   ``a_z`` the hand's mean vertical acceleration (joint velocities through the TCP Jacobian).

The "lifted" flag, from measured signals only:

* **held**: the fingers stopped at least 2 mm apart when they closed (something is between
  them) and their gap changed by at most 1 mm over the window (nothing slid out);
* **raised**: in the depth frame taken while it is held, the object's lowest seen points (their
  2nd percentile) stand at least 2 cm higher above the support plane than before the lift, and
  at least 1 cm above it (nothing of it still rests on the table);
* **quasi-static**: the hand's mean vertical acceleration at most 0.05 g, the per-step force
  spread at most 0.02 kg + 5 % (the ideal weighing's rule);
* not **saturated**: no measured joint torque reached 97 % of its limit.

Otherwise the reading is a lower bound: held but not hanging free, the table top can only push
the object up, so the reading is below the weight; it is lowered by two standard errors of the
window mean and by two standard deviations of what the torque bias does to the vertical force
(propagated through the Jacobian). Not held, it is 0. The camera cannot see contacts, so an
object dragging on something other than the table top (none of the weighing layouts puts one
near the robot's base) would not be told apart; the ideal weighing can and does.
"""

from __future__ import annotations

import numpy as np

from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.skills.pull import PullSkillConfig
from toolanalogy_reasoner.perception.camera import CameraPose, PerceptionError
from toolanalogy_reasoner.perception.mass import (
    _BOUND_SIGMAS,
    _MAX_MEAN_ACCEL,
    _MAX_SPREAD,
    _MAX_SPREAD_KG,
    _REGRASP_MIN_SHIFT,
    _SATURATION,
    GRAVITY,
    MassEstimate,
    ViewGrasp,
    _UnloadedArm,
    best_reading,
    view_grasp,
)
from toolanalogy_reasoner.perception.observe import Observation, observe
from toolanalogy_reasoner.perception.scene import CandidateScene, LiftPlan, LiftRecord
from toolanalogy_reasoner.perception.segment import segment_candidate
from toolanalogy_reasoner.perception.sensors import DepthNoise, Sensing

__all__ = ["measured_reading", "weigh"]

_MIN_GRIP = 0.002  # [m] finger gap after closing that says something is held
_MAX_GRIP_CHANGE = 0.001  # [m] largest change of that gap over the window
_MIN_RISE = 0.02  # [m] the lowest seen points must rise this much ...
_MIN_CLEARANCE = 0.01  # [m] ... and end this far above the support
_LOW_PERCENTILE = 2.0  # the "lowest seen points" of a cloud
_LIFT = PullSkillConfig().lift_height  # [m] how far the hand rises
_REACH = PullSkillConfig().hand_max_radius  # [m] farthest top-down grasp from the robot's axis
_AFTER_BACK_OFF = 1.25  # the after-lift camera stands this much farther back


def weigh(scene: CandidateScene, *, seed: int, grasp_point: np.ndarray | None = None
          ) -> MassEstimate:
    """Weigh a candidate through its scene handle (module docstring).

    Args:
        scene: The candidate's handle.
        seed: Scene seed.
        grasp_point: The transferred grasp keypoint (3,) [m], world frame of the task scene
            (required with ideal sensing, where it also lays the object out).

    Returns:
        The :class:`~toolanalogy_reasoner.perception.mass.MassEstimate`;
        ``details["attempts"]`` lists every lift made.

    Raises:
        PerceptionError: The candidate could not be seen or lifted at all.
    """
    if scene.sensing.ideal:
        if grasp_point is None:
            raise PerceptionError("the ideal weighing lays the object out by its grasp "
                                  "keypoint; pass grasp_point")
        return scene.ideal_weighing(seed, grasp_point)
    view = observe(scene, seed=seed, n_points=None, where="weighing")
    plans = _plans(scene, view, grasp_point)
    if not plans:
        raise PerceptionError("no graspable cross-section was seen in the weighing scene")
    camera_after = _after_camera(view.camera)
    try:
        best, attempts = best_reading(plans, lambda grasp: measured_reading(
            scene.lift(seed, LiftPlan(grasp.point, grasp.closing, grasp.top, camera_after)),
            view, scene.sensing))
    except ToolAnalogyError as exc:
        raise PerceptionError(f"every weighing lift failed: {exc}") from exc
    best.details.update(task=scene.task, attempts=attempts, sensing="realistic",
                        seed=int(seed))
    return best


def _plans(scene: CandidateScene, view: Observation, grasp_point: np.ndarray | None
           ) -> list[tuple[str, ViewGrasp]]:
    """The lifts to try, in order: the view's grasp, then the seen section at the keypoint."""
    plans: list[tuple[str, ViewGrasp]] = []
    pts, support = view.points, view.support_height
    centroid = view_grasp(pts, support, view.camera.position, max_radius=_REACH)
    keypoint = None
    if grasp_point is not None and scene.shares_weighing_frame:
        keypoint = view_grasp(pts, support, near=np.asarray(grasp_point, dtype=float)[:2],
                              max_radius=_REACH)
    if centroid is not None and (keypoint is None or np.linalg.norm(
            centroid.point - keypoint.point) > _REGRASP_MIN_SHIFT):
        plans.append(("centroid", centroid))
    if keypoint is not None:
        plans.append(("keypoint", keypoint))
    return plans


def _after_camera(view: CameraPose) -> CameraPose:
    """The close-up camera raised with the object and backed off a little (the held object
    may hang lower on one side)."""
    target = view.position + view.forward + np.array([0.0, 0.0, _LIFT])
    eye = target - _AFTER_BACK_OFF * view.forward
    return CameraPose.look_at(eye, target, fovy=view.fovy, width=view.width,
                              height=view.height)


def measured_reading(record: LiftRecord, before: Observation, sensing: Sensing
                     ) -> MassEstimate:
    """The mass and its flags from one lift's sensor log (module docstring).

    Args:
        record: The handle's log of the lift.
        before: The view of the candidate in the weighing scene before the lift.
        sensing: The sensor models: the depth model segments the after-lift frame, the
            torque model's bias (its data-sheet figure) widens the lower bound.

    Raises:
        PerceptionError: The lift's simulation became unstable.
    """
    sig = record.signals
    if sig is None:
        raise PerceptionError("the weighing simulation became unstable; try another seed")
    unloaded = _UnloadedArm()
    qdd = np.diff(sig.qd, axis=0) / sig.dt  # (n - 1, 9) from the measured velocities
    q, qd, tau = sig.q[1:], sig.qd[1:], sig.tau[1:]
    n = len(q)
    wrenches = np.array([unloaded.payload(q[k], qd[k], qdd[k], tau[k])[0] for k in range(n)])
    force = wrenches.mean(axis=0)[:3]
    accel = float((_tcp_velocity(unloaded, q[-1], qd[-1])[2]
                   - _tcp_velocity(unloaded, q[0], qd[0])[2]) / (n * sig.dt))
    support = GRAVITY + accel
    measured = max(0.0, float(-force[2] / support)) if support > 0.5 * GRAVITY else 0.0
    spread = float(np.std(-wrenches[:, 2] / GRAVITY))
    quasi_static = bool(abs(accel) <= _MAX_MEAN_ACCEL * GRAVITY
                        and spread <= _MAX_SPREAD_KG + _MAX_SPREAD * measured)
    held = bool(sig.grip_closed >= _MIN_GRIP and np.ptp(sig.grip) <= _MAX_GRIP_CHANGE)
    rise, clearance = _rise(record, before, sensing.depth)
    raised = bool(rise >= _MIN_RISE and clearance >= _MIN_CLEARANCE)
    peak = np.max(np.abs(sig.tau), axis=0) / record.torque_limits
    saturated = bool(np.any(peak >= _SATURATION))
    lifted = bool(held and raised and quasi_static)
    bias_kg = _bias_kg(unloaded, q.mean(axis=0), sensing.torque.bias)
    kg = measured
    if saturated or not lifted:
        kg = 0.0 if not held else max(0.0, measured - _BOUND_SIGMAS * (
            spread / np.sqrt(n) + bias_kg))
    details = {"wrench": wrenches.mean(axis=0), "measured_kg": measured, "mean_accel": accel,
               "kg_spread": spread, "quasi_static": quasi_static, "held": held,
               "grip_closed": float(sig.grip_closed), "grip_change": float(np.ptp(sig.grip)),
               "raised": rise, "clearance": clearance, "torque_ratio": peak,
               "bias_kg_sigma": bias_kg, "n_samples": n,
               "scene": "WeighingEnv (Panda)", "method": "MuJoCo mj_inverse on the robot-only "
               "Panda model at the measured joint state; sensor-model torques"}
    return MassEstimate(kg=kg, saturated=saturated, lifted=lifted, details=details)


def _tcp_velocity(arm: _UnloadedArm, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """The TCP's linear velocity (3,) [m/s] for measured joint angles and velocities."""
    import mujoco

    m, d = arm.model, arm.data
    d.qpos[:9] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, m.site("tcp").id)
    return jac[:, :9] @ qd


def _bias_kg(arm: _UnloadedArm, q: np.ndarray, bias_sigma: float) -> float:
    """Standard deviation [kg] of the vertical payload force that independent per-joint torque
    biases of ``bias_sigma`` [N m] cause at configuration ``q`` (through the wrench fit)."""
    import mujoco

    m, d = arm.model, arm.data
    d.qpos[:9] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jac = np.zeros((6, m.nv))
    mujoco.mj_jacSite(m, d, jac[:3], jac[3:], m.site("tcp").id)
    fit = np.linalg.pinv(jac[:, :7].T)  # (6, 7): wrench per joint torque
    return float(bias_sigma * np.linalg.norm(fit[2]) / GRAVITY)


def _rise(record: LiftRecord, before: Observation, depth: DepthNoise) -> tuple[float, float]:
    """How much the object's lowest seen points rose [m], and how high above the support they
    end [m] (both -inf when the held object was not found in the after-lift frame)."""
    if record.after is None:
        return float("-inf"), float("-inf")
    try:
        seg = segment_candidate(record.after, depth, np.random.default_rng(0))
    except PerceptionError:
        return float("-inf"), float("-inf")
    pts = record.after.camera.back_project(record.after.depth, seg.mask)
    low_before = np.percentile(before.points[:, 2], _LOW_PERCENTILE) - before.support_height
    low_after = np.percentile(pts[:, 2], _LOW_PERCENTILE) - seg.support_height
    return float(low_after - low_before), float(low_after)

