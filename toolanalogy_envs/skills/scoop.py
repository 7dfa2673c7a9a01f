"""ScoopSkill: the paper's keypoint controller for scooping, on the Franka Panda.

The paper's five steps, driven through the arm's position actuators with mink IK:

1. grasp the tool at its ``grasp`` keypoint (top-down, fingers closing across the handle, or
   across the wall or rim, found from the tool's own surface near the keypoint);
2. carry it over the bowl, high enough for the whole tool to clear the rim (a cup held by
   its rim hangs 10 cm below the hand);
3. rotate it so that its ``contact`` keypoint points down into the bowl, by the dip angle
   chosen for the tool's shape (below);
4. dip it until the tool touches candy, then on into the pile (never closer to the bowl than
   ``floor_clearance``);
5. lift it while rotating it back to horizontal: first turn it towards level while it skims
   the bowl, so the head gathers candies with its concave side (a container: its opening)
   first, then lift it clear of the rim while it turns the rest of the way.

The dip angle (grasp->contact below horizontal) is the least steep angle, from 80 degrees
up to 130, at which the tip gets deepest into the bowl with the whole tool and the hand
clear of its floor and walls. A spoon reaches the floor at 80 degrees. A container held by
its rim and tipped 80 degrees lies on its side with its body over the rim; tipped a little
past vertical its opening faces down and forward into the pile, the way a person scoops with
a cup, and turning it back to level brings the opening up under the candies. Tall containers
cannot be dipped at all: the hand, 20 cm wide along the closing direction and gripping the
rim, meets the bowl first. The choice depends only on the tool's mesh and keypoints, the
measured grasp and the bowl's shape, never on what the object is.

Every planned pose keeps the tool (its mesh vertices and surface samples), the fingertips and
the hand out of the bowl's floor and walls (a model of the bowl's inside surface), so any tool
shape can be run without collisions that the plan itself causes.

After the grasp the skill measures where the tool actually sits in the hand and plans every
later motion as a tool pose, converted to a TCP pose through that measured grasp (re-measured
before the dip and before the scoop; the hand moves smoothly onto the re-planned pose). It
never welds or teleports the tool: slip in the grasp, a tool too heavy for the wrist, a handle
too thick for the fingers all show up in the physics.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from toolanalogy_envs.skills.base import PandaSkill, _slerp_rot, top_down_rotation
from toolanalogy_envs.skills.geometry import (
    grasp_section,
    handle_axis,
    tool_surface_points,
    working_tip,
)

__all__ = ["ScoopSkill", "ScoopSkillConfig"]

_MONITOR_EVERY = 4  # physics steps between wrist-load samples
# [m] the Panda hand's collision box in the TCP frame (x across the palm, y along the finger
# closing direction, z along the fingers, the TCP 10.3 cm out from the palm)
_HAND_X = (-0.032, 0.032)
_HAND_Y = (-0.104, -0.05, 0.0, 0.05, 0.1)
_HAND_Z = (-0.129, -0.037)


@dataclasses.dataclass(frozen=True)
class ScoopSkillConfig:
    """Parameters of the scoop controller (lengths [m], angles [rad], durations [s])."""

    # 1. grasp
    pregrasp_height: float = 0.10  # TCP height above the grasp keypoint before descending
    grasp_offset: float = 0.003  # TCP height above the grasp keypoint when closing
    handle_radius: float = 0.05  # least radius of the surface patch giving the local handle
    # (or wall / rim) axis at the grasp keypoint; the fingers close across that axis
    max_axis_tilt: float = np.deg2rad(60.0)  # a local axis steeper than this gives no
    # horizontal closing direction (an upright handle): close across grasp->contact instead
    finger_depth: float = 0.02  # how far below the grasp keypoint the finger pads reach,
    # for measuring what the fingers would straddle along a closing direction
    slab_half_width: float = 0.005  # half width of the finger pads' sweep across that direction
    surface_gap: float = 0.01  # a gap wider than this between surface samples along the
    # closing direction separates two pieces of the tool (a cup's near and far wall)
    approach_time: float = 0.9  # home -> above the grasp keypoint
    descend_time: float = 0.5  # down to the grasp keypoint
    close_time: float = 0.4  # finger closing ramp (8 cm in 0.4 s, the real hand's speed)
    lift_height: float = 0.20  # TCP height above the table after lifting the tool
    lift_time: float = 0.6
    # 2. carry, 3. tip down
    heading: float = np.pi / 2  # world yaw of the sweep (+y: to the robot's left); the wrist
    # keeps its widest joint margins on this heading (joint 6 runs out of range when the head
    # points back at the robot)
    carry_height: float = 0.08  # pivot height above the rim while carrying and tipping
    carry_clearance: float = 0.02  # least gap between the tool (and fingers) and the rim or
    # the table while carrying and tipping (a cup hangs 10 cm below the hand)
    carry_time: float = 1.1
    dip_angle: float = np.deg2rad(80.0)  # preferred tool axis angle below horizontal while
    # dipping (grasp->contact); steeper angles are tried if the tool cannot reach the pile
    max_dip_angle: float = np.deg2rad(130.0)  # steepest dip tried: past 90 degrees the tool's
    # up side (a container's opening) faces down and forward, its body rising behind the tip
    dip_angle_step: float = np.deg2rad(5.0)  # spacing of the dip angles tried
    dip_depth_tolerance: float = 0.001  # tip heights closer than this count as equally deep
    # (a spoon's tip reaches the floor clearance at every angle from 80 degrees on); of
    # equally deep angles the least steep is used
    tip_time: float = 1.0
    pivot_from_tip: float = 0.04  # the point the tool turns about, back from the tip
    entry_offset: float = 0.01  # tip entry point short of the bowl centre, against the heading
    # 4. dip
    replan_time: float = 0.3  # move onto the dip's start pose re-planned on the measured grasp
    dip_speed: float = 0.15  # [m/s] descent speed while searching for candy
    dig_depth: float = 0.05  # extra descent after the first tool-candy contact (floor permitting)
    floor_clearance: float = 0.008  # gap kept between the tool (and fingers) and the bowl
    # 5. scoop: turn while skimming the bowl, then lift while turning level
    scoop_time: float = 1.6
    scoop_angle: float = np.deg2rad(20.0)  # tool angle at the end of the skimming turn
    turn_fraction: float = 0.55  # share of the scoop spent turning; the rest lifts and levels
    scoop_sweep: float = 0.03  # horizontal pivot travel along the heading while turning
    final_clearance: float = 0.05  # tool's lowest point above the rim at the end
    hold_time: float = 0.4  # time the tool is held still before the outcome is read
    waypoint_dt: float = 0.04  # spacing of IK waypoints along planned motions


def _rotation_between(r0: np.ndarray, r1: np.ndarray) -> float:
    """Angle [rad] of the rotation taking r0 to r1 (both (3, 3))."""
    cos = (np.trace(r0.T @ r1) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _frame(first: np.ndarray, third: np.ndarray) -> np.ndarray:
    """Right-handed orthonormal frame (3, 3) with columns e1 = first, e3 ~ third, e2 = e3 x e1."""
    e1 = first / np.linalg.norm(first)
    e3 = third - (third @ e1) * e1
    if np.linalg.norm(e3) < 1e-6:  # third is parallel to first: any perpendicular will do
        e3 = np.cross(e1, [1.0, 0.0, 0.0] if abs(e1[0]) < 0.9 else [0.0, 1.0, 0.0])
    e3 = e3 / np.linalg.norm(e3)
    frame = np.empty((3, 3))
    frame[:, 0], frame[:, 2] = e1, e3
    # e3 x e1, written out (np.cross costs ten times more on 3-vectors, same arithmetic)
    frame[0, 1] = e3[1] * e1[2] - e3[2] * e1[1]
    frame[1, 1] = e3[2] * e1[0] - e3[0] * e1[2]
    frame[2, 1] = e3[0] * e1[1] - e3[1] * e1[0]
    return frame


class ScoopSkill(PandaSkill):
    """Grasp, carry, tip down, dip and scoop; see the module docstring.

    Args:
        env: A :class:`~toolanalogy_envs.tasks.scoop.ToolScoopEnv` (unwrapped).
        config: Controller parameters.
    """

    def __init__(self, env, config: ScoopSkillConfig | None = None) -> None:
        super().__init__(env)
        self.config = config or ScoopSkillConfig()
        self._wrist_dofs = env._arm_vadr[4:7]
        first, last = int(self._wrist_dofs[0]), int(self._wrist_dofs[-1])
        if last - first != len(self._wrist_dofs) - 1:
            raise RuntimeError("the Panda's wrist joints 5-7 are expected to have adjacent dofs")
        self._wrist_force = env.data.qfrc_actuator[first:last + 1]  # a live view of MjData
        self._wrist_limit = 12.0  # [N m] Franka / Menagerie limit of joints 5-7
        self._wrist_peak = 0.0  # [N m]
        self._wrist_saturated = 0  # physics steps with a wrist joint at its limit
        self._steps = 0
        self._phase = "start"
        self._q_cmd: np.ndarray = env.arm_qpos()  # current arm joint targets (7,) [rad]
        self._q_plan: np.ndarray = env.ik_qpos()  # IK warm start (9,)
        self._tool_in_tcp: tuple[np.ndarray, np.ndarray] | None = None  # measured grasp
        self._grasp_at_lift: tuple[np.ndarray, np.ndarray] | None = None  # slip reference
        self._points: np.ndarray | None = None
        self._dip_pivot = np.zeros(3)
        self._dip_angle = self.config.dip_angle  # [rad] chosen for the tool in _carry_and_tip
        self._last_s = 0.0
        # Where the fingers close (the piece of tool between them, through the grasp keypoint)
        # and the working part's far end, in the tool frame, read off the mesh; set for the
        # chosen closing direction by _plan_grasp_point.
        self._grasp_local = np.asarray(env.tool.keypoints["grasp"], dtype=float)
        self._tip_local = np.asarray(env.tool.keypoints["contact"], dtype=float)
        self._axes_cache: tuple | None = None  # _tool_axes() for the current grasp and tip

    # ------------------------------------------------------------------ motion primitives
    def _command(self, q: np.ndarray) -> None:
        """Arm joint position targets (7,) [rad]; the env's gravity compensation holds the arm."""
        self.env.set_arm_target(q)

    def _step(self) -> bool:
        """One physics step; every few steps, record the wrist load (peak, saturated time)."""
        if not self.env.physics_step(1):
            return False
        self._steps += 1
        if self._steps % _MONITOR_EVERY == 0:
            wrist = self._wrist_force
            load = float(max(wrist.max(), -wrist.min()))
            self._wrist_peak = max(self._wrist_peak, load)
            if load >= 0.99 * self._wrist_limit:
                self._wrist_saturated += _MONITOR_EVERY
        return True

    def _goto(self, q_next: np.ndarray, q_prev: np.ndarray, seconds: float) -> bool:
        """Move the joint targets linearly from q_prev to q_next, updated every physics step
        (a servo fed targets at a coarser rate sees steps that spike the wrist torques)."""
        env = self.env
        steps = max(1, int(round(seconds / env.model.opt.timestep)))
        delta = (q_next - q_prev) / steps
        # Every step's target at once, clipped as set_arm_target clips them.
        targets = q_prev + delta * np.arange(1, steps + 1, dtype=float)[:, None]
        np.minimum(np.maximum(targets, env._ctrl_lo, out=targets), env._ctrl_hi, out=targets)
        ctrl, arm = env.data.ctrl, env._arm_u
        for target in targets:
            ctrl[arm] = target
            if not self._step():
                return False
        return True

    def _hold(self, seconds: float) -> bool:
        self._command(self._q_cmd)
        steps = max(1, int(round(seconds / self.env.model.opt.timestep)))
        return all(self._step() for _ in range(steps))

    def _close_gripper(self, seconds: float) -> bool:
        """Close the fingers at a finite speed, like the real hand (8 cm in ``seconds``).

        Commanding the stiff gripper servo shut in one step slams the fingers in at about
        1 m/s, and MuJoCo's soft contacts (20 ms time constant) then let them sink through a
        2 cm handle before pushing back. A ramp keeps the approach slow; the squeeze still
        builds up to the servo's 100 N force limit once the target passes the handle.
        """
        env = self.env
        steps = max(1, int(round(seconds / env.model.opt.timestep)))
        start = float(env.data.ctrl[env._grip_act]) / 255.0
        self._command(self._q_cmd)
        for i in range(1, steps + 1):
            env.set_gripper(start * (1.0 - i / steps))
            if not self._step():
                return False
        return self._hold(0.15)

    def _follow(self, tcp_pose_at: Callable[[float], tuple[np.ndarray, np.ndarray]],
                duration: float, stop: Callable[[], bool] | None = None) -> bool | None:
        """Track TCP poses ``tcp_pose_at(s)``, s in (0, 1], over ``duration`` [s].

        Waypoints every ``waypoint_dt`` are solved with IK (warm-started); joint targets are
        interpolated between them at every physics step. Returns False if the simulation
        became unstable, None if ``stop()`` ended the motion early, True otherwise.
        """
        n = max(1, int(round(duration / self.config.waypoint_dt)))
        seg = duration / n
        for k in range(1, n + 1):
            self._last_s = k / n
            pos, rot = tcp_pose_at(k / n)
            result = self.ik.solve(self._q_plan, pos, rot)
            if not result.converged:
                self.ik_failures += 1
            self._q_plan = result.q
            q_next = result.q[:7].copy()
            if not self._goto(q_next, self._q_cmd, seg):
                return False
            self._q_cmd = q_next
            self._monitor()
            if stop is not None and stop():
                return None
        return True

    def _grasp_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The measured grasp: tool rotation (3, 3) and position (3,) [m] in the TCP frame."""
        if self._tool_in_tcp is None:
            raise RuntimeError("the grasp has not been measured yet; run the grasp step first")
        return self._tool_in_tcp

    def _grasp_slip(self) -> float:
        """Angle [rad] the tool has turned in the hand since the grasp was measured."""
        if self._grasp_at_lift is None:
            return 0.0
        _, tcp_rot = self.env.tcp_pose()
        _, tool_rot = self.env.tool_pose()
        return _rotation_between(self._grasp_at_lift[0], tcp_rot.T @ tool_rot)

    def _measure_grasp(self) -> None:
        """Measure where the tool sits in the hand now (its pose in the TCP frame) and plan
        the following motions through it. A tool that has turned a little in the fingers
        (its weight while tipping) would otherwise be planned several millimetres off at
        its far end and driven into the bowl."""
        tcp_pos, tcp_rot = self.env.tcp_pose()
        tool_pos, tool_rot = self.env.tool_pose()
        self._tool_in_tcp = (tcp_rot.T @ tool_rot, tcp_rot.T @ (tool_pos - tcp_pos))
        self._points = None  # the fingertips' place in the tool frame moved with it

    def _monitor(self) -> None:
        """Per-waypoint bookkeeping: the most candies on the tool, and when the grasp was lost."""
        env, m = self.env, self.metrics
        on_tool, _ = env._candy_contacts()
        m["max_candies_on_tool"] = max(int(m.get("max_candies_on_tool", 0)), int(on_tool.sum()))
        if self._tool_in_tcp is not None and "grasp_lost_in" not in m and not env._grasped():
            m["grasp_lost_in"] = self._phase

    def _line(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> bool:
        start_pos, start_rot = self.env.tcp_pose()

        def at(s: float) -> tuple[np.ndarray, np.ndarray]:
            u = _smooth(s)
            return (1 - u) * start_pos + u * position, _slerp_rot(start_rot, rotation, u)

        return self._follow(at, duration) is not False

    # ------------------------------------------------------------------ the skill
    def run(self) -> dict[str, Any]:
        """Run the five steps and hold still; return metrics.

        Returns:
            Metrics: ``phase_reached`` (last completed step), ``grasp_closing_angle``
            [rad] (how far the closing direction, chosen from the local surface, turned from
            across grasp->contact), ``grasped``, ``grip_width_closed`` [m], ``tool_lift``
            [m] (rise of the tool's centre of mass), ``dip_angle`` [rad] (grasp->contact
            below horizontal while dipping, chosen for the tool's shape; the preferred
            ``dip_angle`` if the carry was never reached), ``touched_candy``,
            ``touch_depth`` [m],
            ``max_candies_on_tool``, ``grasp_lost_in`` (the step in which the fingers first
            lost the tool, "" if never), ``grasp_slip_angle`` [rad] (how far the tool turned in
            the hand), ``wrist_peak_torque`` [N m] and ``wrist_saturated_time`` [s] (joints
            5-7 against their 12 N m limit), ``ik_failures``, ``unstable``.
        """
        env, cfg = self.env, self.config
        self._q_cmd = env.arm_qpos()
        self._q_plan = env.ik_qpos()
        self._tool_in_tcp = None
        self._grasp_at_lift = None
        self._points = None
        self._dip_angle = cfg.dip_angle
        metrics: dict[str, Any] = {"phase_reached": "start", "max_candies_on_tool": 0}
        self.metrics = metrics
        ok = True
        for phase, step in (("grasp", self._grasp), ("carry", self._carry_and_tip),
                            ("dip", self._dip), ("scoop", self._scoop)):
            self._phase = phase
            ok = step(metrics)
            if not ok:
                break
            metrics["phase_reached"] = phase
        if ok:
            self._phase = "hold"
            ok = self._hold(cfg.hold_time)
        metrics["dip_angle"] = self._dip_angle  # [rad]
        metrics["grasp_slip_angle"] = self._grasp_slip()  # [rad]
        metrics["ik_failures"] = self.ik_failures
        metrics["wrist_peak_torque"] = self._wrist_peak  # [N m]
        metrics["wrist_saturated_time"] = self._wrist_saturated * env.model.opt.timestep  # [s]
        metrics.setdefault("grasp_lost_in", "")
        metrics.setdefault("touched_candy", False)
        metrics["unstable"] = bool(env.unstable)
        return metrics

    def _grasp(self, metrics: dict[str, Any]) -> bool:
        env, cfg = self.env, self.config
        com_start = float(env.data.xipos[env._tool_body][2])
        closing = self._closing_direction()
        grasp = self._plan_grasp_point(closing, metrics)
        metrics["grasp_closing_angle"] = self._closing_angle(closing)  # [rad]
        rot = self._choose_grasp_rotation(grasp + [0.0, 0.0, cfg.grasp_offset], closing)
        env.set_gripper(1.0)
        if not self._line(grasp + [0.0, 0.0, cfg.pregrasp_height], rot, cfg.approach_time):
            return False
        if not self._line(grasp + [0.0, 0.0, cfg.grasp_offset], rot, cfg.descend_time):
            return False
        if not self._hold(0.1):
            return False
        if not self._close_gripper(cfg.close_time):
            return False
        metrics["grip_width_closed"] = env.grip_width()
        metrics["grasped"] = bool(env._grasped())
        tcp, _ = env.tcp_pose()
        if not self._line(np.array([tcp[0], tcp[1], cfg.lift_height]), rot, cfg.lift_time):
            return False
        if not self._hold(0.1):
            return False
        metrics["tool_lift"] = float(env.data.xipos[env._tool_body][2] - com_start)  # [m]
        metrics["held_after_lift"] = bool(env._grasped())
        # The grasp as it turned out: the tool pose in the TCP frame.
        self._measure_grasp()
        self._grasp_at_lift = self._tool_in_tcp
        return True

    def _plan_grasp_point(self, closing: np.ndarray, metrics: dict[str, Any]) -> np.ndarray:
        """World point (3,) [m] the fingers' centre closes on, for closing along ``closing``.

        It is the middle of the piece of tool between the fingers in the vertical plane through
        the ``grasp`` keypoint across the closing direction
        (:func:`~toolanalogy_envs.skills.geometry.grasp_section`): a handle's centre line, or a
        wall's middle just below its rim, wherever on it the keypoint was put. Also fixes the
        working tip the dip is planned with.
        """
        tool = self.env.tool
        tool_pos, tool_rot = self.env.tool_pose()
        points = tool_surface_points(tool)
        up = tool_rot.T @ np.array([0.0, 0.0, 1.0])
        along = tool_rot.T @ np.cross(closing, [0.0, 0.0, 1.0])
        section = grasp_section(points, tool.keypoints["grasp"], along, up=up, mesh=tool.mesh)
        self._grasp_local = section.centre
        self._tip_local = working_tip(points, section.centre, tool.keypoints["contact"])
        metrics["grasp_offset"] = section.offset  # [m] keypoint to the fingers' centre
        return tool_pos + tool_rot @ section.centre

    def _closing_direction(self) -> np.ndarray:
        """World direction (3,) along which the fingers close: across the local axis of the
        tool's surface at the grasp keypoint (a handle's length, a rim's or wall's run).

        Closing across grasp->contact only straddles the tool where the handle points at the
        working end; at a keypoint on a rim or a thin wall (a cup, a bowl, a shoe's heel) that
        direction runs along the wall, and the fingers slide along it or close on nothing.
        The local axis comes from the same surface analysis the pull skill uses
        (:func:`~toolanalogy_envs.skills.geometry.handle_axis`). Its neighbourhood can be smaller
        than a wide handle, whose principal axis then runs across the handle; so of the two
        candidates (across the local axis, across grasp->contact) the hand takes the one
        along which the piece of tool between the fingers is narrower. Where the local axis
        is nearly upright it says nothing about a top-down closing direction, and
        grasp->contact is used.
        """
        env, cfg = self.env, self.config
        tool = env.tool
        points = tool_surface_points(tool)
        axis_local = handle_axis(points, tool.keypoints["grasp"], cfg.handle_radius)
        tool_pos, tool_rot = env.tool_pose()
        kps = env.tool_keypoints_world()
        along = np.cross([0.0, 0.0, 1.0], kps["contact"] - kps["grasp"])
        axis = tool_rot @ axis_local
        if np.linalg.norm(axis[:2]) < np.cos(cfg.max_axis_tilt):
            return along
        across = np.cross([0.0, 0.0, 1.0], axis)
        world = points @ tool_rot.T + tool_pos
        if self._straddled_width(world, kps["grasp"], along) < self._straddled_width(
                world, kps["grasp"], across):
            return along
        return across

    def _straddled_width(self, points: np.ndarray, grasp: np.ndarray,
                         closing: np.ndarray) -> float:
        """Width [m] of the piece of tool the fingers would close on along ``closing``.

        Args:
            points: Tool surface samples (n, 3) [m], world frame.
            grasp: Grasp keypoint (3,) [m], world frame.
            closing: Horizontal closing direction (3,).

        Returns:
            The extent along ``closing`` of the contiguous run of surface samples through the
            grasp point, within the finger pads' sweep (``slab_half_width`` across,
            ``finger_depth`` below the keypoint); infinite if no sample lies there.
        """
        cfg = self.config
        d = np.array([closing[0], closing[1], 0.0])
        d /= max(float(np.linalg.norm(d)), 1e-12)
        side = np.array([-d[1], d[0], 0.0])
        rel = points - grasp
        keep = ((np.abs(rel @ side) <= cfg.slab_half_width)
                & (rel[:, 2] >= -cfg.finger_depth) & (rel[:, 2] <= cfg.slab_half_width))
        t = np.sort(rel[keep] @ d)
        if len(t) == 0:
            return np.inf
        i = int(np.argmin(np.abs(t)))
        lo = hi = i
        while lo > 0 and t[lo] - t[lo - 1] <= cfg.surface_gap:
            lo -= 1
        while hi < len(t) - 1 and t[hi + 1] - t[hi] <= cfg.surface_gap:
            hi += 1
        return float(t[hi] - t[lo])

    def _closing_angle(self, closing: np.ndarray) -> float:
        """Angle [rad] in [0, pi/2] between ``closing`` and the old choice, the horizontal
        perpendicular of grasp->contact (0: the fingers close across grasp->contact)."""
        kps = self.env.tool_keypoints_world()
        old = np.cross([0.0, 0.0, 1.0], kps["contact"] - kps["grasp"])[:2]
        new = np.asarray(closing, dtype=float)[:2]
        denom = float(np.linalg.norm(old) * np.linalg.norm(new))
        if denom < 1e-12:
            return 0.0
        return float(np.arccos(np.clip(abs(old @ new) / denom, 0.0, 1.0)))

    def _choose_grasp_rotation(self, tcp_pos: np.ndarray, closing: np.ndarray) -> np.ndarray:
        """Pick which of the two top-down grasps (fingers closing along +-``closing``) lets
        the arm reach the tipped and the scooping poses best.

        The two grasps differ by a half turn of the hand. Either the grasp itself (a hand
        turned far about the vertical puts joint 6 or 7 at its limit) or, after the tool is
        turned onto the heading and tipped down, the later poses may leave the wrist near a
        joint limit; both are checked with IK, from the current configuration: the pregrasp
        and grasp poses, then the carry, tipped and scooping poses on the predicted grasp.
        """
        env, cfg = self.env, self.config
        tool_pos, tool_rot = env.tool_pose()
        lo, hi = self.ik.model.jnt_range[:7, 0], self.ik.model.jnt_range[:7, 1]
        options = (top_down_rotation(closing), top_down_rotation(-closing))
        best, best_score = options[0], np.inf
        for rot in options:
            self._tool_in_tcp = (rot.T @ tool_rot, rot.T @ (tool_pos - tcp_pos))
            self._points = None
            entry = self._entry()
            dip = self._choose_dip_angle()
            score = 0.0
            q = self._q_plan
            above = tcp_pos + [0.0, 0.0, cfg.pregrasp_height - cfg.grasp_offset]
            for target in (above, tcp_pos):
                result = self.ik.solve(q, target, rot, max_iterations=60)
                margin = float(np.min(np.minimum(result.q[:7] - lo, hi - result.q[:7])))
                score += 10.0 * result.position_error + max(0.0, 0.3 - margin)
                q = result.q
            q = self._q_plan
            for beta in (0.0, dip, cfg.scoop_angle):
                pivot = self._pivot_for_tip(entry, beta)
                pivot[2] = self._carry_pivot_height(pivot[:2], beta)
                result = self.ik.solve(q, *self._tcp_for(pivot, beta), max_iterations=60)
                margin = float(np.min(np.minimum(result.q[:7] - lo, hi - result.q[:7])))
                score += 10.0 * result.position_error + max(0.0, 0.3 - margin)
                q = result.q
            if score < best_score:
                best, best_score = rot, score
        self._tool_in_tcp = None
        self._points = None
        return best

    # Tool poses -> TCP poses ------------------------------------------------------------
    def _tool_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool-frame basis (3, 3) with e1 along grasp->tip, and the pivot point (3,).

        The grasp is the handle's centre line through the ``grasp`` keypoint and the tip the
        working part's far end (:func:`~toolanalogy_envs.skills.geometry.working_tip`).
        """
        grasp, tip = self._grasp_local, self._tip_local
        key = (grasp.tobytes(), tip.tobytes())
        if self._axes_cache is None or self._axes_cache[0] != key:
            basis = _frame(tip - grasp, np.array([0.0, 0.0, 1.0]))
            self._axes_cache = (key, basis, tip - self.config.pivot_from_tip * basis[:, 0])
        return self._axes_cache[1], self._axes_cache[2]

    def _heading(self) -> np.ndarray:
        """Horizontal unit vector (3,) of the sweep direction."""
        psi = self.config.heading
        return np.array([np.cos(psi), np.sin(psi), 0.0])

    def _world_frame(self, beta: float) -> np.ndarray:
        """World basis (3, 3) for the tool at angle ``beta`` [rad] below horizontal.

        The tool axis points along the sweep heading and down by beta; at beta = 90 degrees
        the tool's up side (a spoon's open face) faces the heading, so rotating back to
        horizontal sweeps the head through the pile with its concave side first.
        """
        c, s = np.cos(beta), np.sin(beta)
        h = self._heading()
        return _frame(c * h + np.array([0.0, 0.0, -s]), s * h + np.array([0.0, 0.0, c]))

    def _tool_pose(self, pivot_world: np.ndarray, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """Tool frame position (3,) and rotation (3, 3) putting the pivot at ``pivot_world``."""
        basis, pivot = self._tool_axes()
        rot = self._world_frame(beta) @ basis.T
        return pivot_world - rot @ pivot, rot

    def _tcp_for(self, pivot_world: np.ndarray, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """TCP pose (3,), (3, 3) holding the tool, through the measured grasp, at a tool pose."""
        tool_pos, tool_rot = self._tool_pose(pivot_world, beta)
        rot_ct, pos_ct = self._grasp_frame()
        tcp_rot = tool_rot @ rot_ct.T
        return tool_pos - tcp_rot @ pos_ct, tcp_rot

    def _pivot_for_tip(self, tip_world: np.ndarray, beta: float) -> np.ndarray:
        return tip_world - self.config.pivot_from_tip * self._world_frame(beta)[:, 0]

    # Keeping clear of the bowl ------------------------------------------------------------
    def _body_points(self) -> np.ndarray:
        """Points (n, 3) in the tool frame that must stay out of the bowl's walls and floor:
        a sample of the tool's mesh vertices and of its surface, the fingertips and the
        corners and edges of the hand (its collision box, 20 cm along the closing direction:
        for a container held by its rim and tipped over, the hand is what comes closest to the
        bowl). The surface samples matter for tools made of large flat pieces (a shoe's sole
        has only its 8 corners as vertices, and its edges can cut through the rim between
        them)."""
        if self._points is None:
            surface = tool_surface_points(self.env.tool)  # even samples, then the vertices
            step = max(1, len(surface) // 800)
            verts = surface
            rot_ct, pos_ct = self._grasp_frame()
            tips = np.array([[0.0, y, 0.012] for y in (-0.045, 0.045)])  # [m] TCP frame
            hand = np.array([[x, y, z] for x in _HAND_X for y in _HAND_Y for z in _HAND_Z])
            robot = np.vstack([tips, hand])
            robot_tool = (robot - pos_ct) @ rot_ct  # rot_ct.T @ (p - pos_ct), row-wise
            self._points = np.vstack([verts[::step], robot_tool])
        return self._points

    def _surface_height(self, radial: np.ndarray) -> np.ndarray:
        """Height [m] of the bowl's inside surface (floor, then leaning wall, then rim) at
        horizontal distances ``radial`` (n,) [m] from the bowl axis; the rim height beyond."""
        env = self.env
        lay = env.layout
        floor = env.bowl_position[2] + lay.floor_thickness
        rim = env.rim_height
        frac = np.clip((radial - lay.floor_radius) / (lay.rim_radius - lay.floor_radius), 0.0, 1.0)
        height = floor + frac * (rim - floor)
        far = radial > lay.rim_radius + 3 * lay.wall_thickness + 0.03
        return np.where(far, env.bowl_position[2], height)

    def _lowest_pivot_height(self, pivot_xy: np.ndarray, beta: float, clearance: float) -> float:
        """Lowest pivot height [m] at which every body point clears the bowl by ``clearance``."""
        pivot_world = np.array([pivot_xy[0], pivot_xy[1], 0.0])
        tool_pos, tool_rot = self._tool_pose(pivot_world, beta)
        pts = self._body_points() @ tool_rot.T + tool_pos
        radial = np.linalg.norm(pts[:, :2] - self.env.bowl_position[:2], axis=1)
        return float(np.max(self._surface_height(radial) + clearance - pts[:, 2]))

    def _carry_pivot_height(self, pivot_xy: np.ndarray, beta: float) -> float:
        """Pivot height [m] for carrying and tipping the tool at angle ``beta`` [rad] with its
        pivot above ``pivot_xy`` (2,) [m]: ``carry_height`` above the rim, or higher where the
        tool or the fingertips would otherwise pass less than ``carry_clearance`` above the
        bowl (taken as solid up to its rim) or the table. A flat spoon clears the rim at the
        nominal height; an upright cup hangs 10 cm below the hand and is carried higher."""
        env, cfg = self.env, self.config
        lay = env.layout
        pivot_world = np.array([pivot_xy[0], pivot_xy[1], 0.0])
        tool_pos, tool_rot = self._tool_pose(pivot_world, beta)
        pts = self._body_points() @ tool_rot.T + tool_pos
        radial = np.linalg.norm(pts[:, :2] - env.bowl_position[:2], axis=1)
        over_bowl = radial <= lay.rim_radius + 3 * lay.wall_thickness + 0.03
        obstacle = np.where(over_bowl, env.rim_height, env.bowl_position[2])
        needed = float(np.max(obstacle + cfg.carry_clearance - pts[:, 2]))
        return max(env.rim_height + cfg.carry_height, needed)

    def _choose_dip_angle(self) -> float:
        """Dip angle [rad]: the least steep of the angles tried (``dip_angle`` up to
        ``max_dip_angle``) at which the tip gets within ``dip_depth_tolerance`` of the deepest
        point any of them reaches in the bowl, keeping the whole tool and the fingertips
        ``floor_clearance`` clear of its floor and walls.

        A spoon's long, thin shape reaches the pile at the preferred 80 degrees. A container
        held by its rim, tipped that far, lies on its side: its body sticks out behind the
        tip, over the rim, and holds the opening above the candies. Tipped past vertical, its
        opening faces down and forward into the pile and the body rises behind the tip, the
        way a person scoops with a cup. The choice uses only the tool's mesh, its keypoints,
        the measured grasp and the bowl's shape.
        """
        cfg = self.config
        count = max(0, int(round((cfg.max_dip_angle - cfg.dip_angle) / cfg.dip_angle_step)))
        betas = cfg.dip_angle + cfg.dip_angle_step * np.arange(count + 1)
        entry = self._entry()
        tips = np.empty(len(betas))
        for i, beta in enumerate(betas):
            pivot = self._pivot_for_tip(entry, float(beta))
            bottom = self._lowest_pivot_height(pivot[:2], float(beta), cfg.floor_clearance)
            tips[i] = bottom - cfg.pivot_from_tip * np.sin(beta)  # [m] tip height there
        good = np.flatnonzero(tips <= tips.min() + cfg.dip_depth_tolerance)
        return float(betas[good[0]])

    # The steps ------------------------------------------------------------------------------
    def _entry(self) -> np.ndarray:
        return self.env.bowl_position - self.config.entry_offset * self._heading()

    def _carried_pivot(self, beta: float) -> np.ndarray:
        """Pivot (3,) [m] with the tip over the entry point, the tool at angle ``beta`` [rad],
        high enough to clear the rim (see :meth:`_carry_pivot_height`)."""
        pivot = self._pivot_for_tip(self._entry(), beta)
        pivot[2] = self._carry_pivot_height(pivot[:2], beta)
        return pivot

    def _carry_and_tip(self, metrics: dict[str, Any]) -> bool:
        cfg = self.config
        self._dip_angle = self._choose_dip_angle()
        pos, rot = self._tcp_for(self._carried_pivot(0.0), 0.0)
        if not self._line(pos, rot, cfg.carry_time):
            return False

        def tipping(s: float) -> tuple[np.ndarray, np.ndarray]:
            beta = _smooth(s) * self._dip_angle
            return self._tcp_for(self._carried_pivot(beta), beta)

        if self._follow(tipping, cfg.tip_time) is False:
            return False
        return True

    def _dip(self, metrics: dict[str, Any]) -> bool:
        env, cfg = self.env, self.config
        self._measure_grasp()
        beta = self._dip_angle
        pivot = self._carried_pivot(beta)
        bottom = self._lowest_pivot_height(pivot[:2], beta, self.config.floor_clearance)
        top = float(pivot[2])
        travel = max(top - bottom, 1e-3)

        def at_height(z: float) -> tuple[np.ndarray, np.ndarray]:
            return self._tcp_for(np.array([pivot[0], pivot[1], max(z, bottom)]), beta)

        # The tool may have turned a little in the fingers while it was tipped; move the hand
        # smoothly onto the re-planned pose instead of stepping the wrist targets (a 0.2 rad
        # step in one 40 ms waypoint drives a wrist joint against its 12 N m limit).
        result = self.ik.solve(self._q_plan, *at_height(top))
        self._q_plan = result.q
        if not self._goto(result.q[:7].copy(), self._q_cmd, cfg.replan_time):
            return False
        self._q_cmd = result.q[:7].copy()
        touched = self._follow(lambda s: at_height(top - s * travel), travel / cfg.dip_speed,
                               stop=env.tool_touches_candy)
        if touched is False:
            return False
        z_touch = top - travel * min(1.0, self._last_s)
        metrics["touched_candy"] = touched is None
        # [m] how far above the lowest allowed pivot height the candy was met (0: not met
        # before the tool reached the floor clearance)
        metrics["touch_depth"] = round(max(0.0, float(z_touch - bottom)), 6)
        target = max(bottom, z_touch - cfg.dig_depth)
        if self._follow(lambda s: at_height(z_touch + s * (target - z_touch)),
                        max(0.1, (z_touch - target) / cfg.dip_speed)) is False:
            return False
        self._dip_pivot = np.array([pivot[0], pivot[1], target])
        return True

    def _scoop(self, metrics: dict[str, Any]) -> bool:
        """Rotate back to horizontal while sweeping along the heading, skimming the bowl, then
        lift until the tool's lowest point is ``final_clearance`` above the rim."""
        env, cfg = self.env, self.config
        self._measure_grasp()
        beta0 = self._dip_angle
        p0 = self._dip_pivot
        heading = self._heading()
        end_xy = p0[:2] + cfg.scoop_sweep * heading[:2]
        tool_pos, tool_rot = self._tool_pose(np.array([end_xy[0], end_xy[1], 0.0]), 0.0)
        lowest = float(np.min((self._body_points() @ tool_rot.T + tool_pos)[:, 2]))
        final_z = env.rim_height + cfg.final_clearance - lowest

        def sweep(s: float) -> tuple[np.ndarray, np.ndarray]:
            # First turn from the dip angle to scoop_angle while skimming the bowl (the head
            # gathers candies with its concave side first), then lift while turning level.
            turn = _smooth(s / cfg.turn_fraction)
            lift = _smooth((s - cfg.turn_fraction) / (1.0 - cfg.turn_fraction))
            beta = beta0 + turn * (cfg.scoop_angle - beta0) - lift * cfg.scoop_angle
            xy = p0[:2] + cfg.scoop_sweep * turn * heading[:2]
            skim = self._lowest_pivot_height(xy, beta, self.config.floor_clearance)
            held = max(skim, p0[2])  # the dip depth, unless the bowl pushes the tool up
            z = max(skim, (1.0 - lift) * held + lift * final_z)
            return self._tcp_for(np.array([xy[0], xy[1], z]), beta)

        if self._follow(sweep, cfg.scoop_time) is False:
            return False
        return True


def _smooth(s: float) -> float:
    """Smoothstep on [0, 1]: zero velocity at both ends."""
    s = min(1.0, max(0.0, s))
    return s * s * (3.0 - 2.0 * s)
