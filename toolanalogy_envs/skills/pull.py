"""PullSkill: the paper's two-keypoint pulling controller for the Panda.

The robot grasps the tool top-down at its ``grasp`` keypoint, lifts it, carries its ``contact``
keypoint behind the puck and pulls it back towards the robot. Every phase is planned from the
state the physics produced (keypoints, tool pose in the hand, puck pose), with mink IK, and
executed through the arm's joint position actuators and the gripper servo; nothing is welded
or teleported, so a tool that slips, tilts, is too heavy or too thick fails by itself.

Phases:
    1. Handle axis: principal axis of the tool surface near ``grasp`` (local geometry, so it
       works for any mesh); the fingers close across it, pointing down.
    2. Approach above the grasp point, descend, close the gripper, lift.
    3. Measure the tool's pose in the hand. Turn hand and tool together about the vertical so
       that the handle (its axis at the grasp, oriented towards ``contact``) points from the
       robot at the puck; place the contact keypoint just behind the puck with the tool's
       lowest point a few millimetres above the table.
    4. Lower the tool *beside* the puck: it is offset sideways until its footprint clears the
       puck, so it never lands on it; then, if the arm did reach that pose, slide sideways
       into place behind the puck.
    5. Pull straight back towards the robot until the puck would be well inside the reach line.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mink
import numpy as np
import trimesh

from toolanalogy_envs.skills.base import PandaSkill, top_down_rotation

__all__ = ["PullSkill", "PullSkillConfig", "handle_axis", "tool_surface_points"]

_WAYPOINT_SPACING = 0.02  # [m] distance between IK waypoints along a line
_IK_ITERATIONS = 10  # IK iterations per waypoint (warm-started, so few are needed when reachable)
_CHUNK = 4  # physics steps per joint-target update (8 ms at the 2 ms timestep)


@dataclasses.dataclass(frozen=True)
class PullSkillConfig:
    """Parameters of the pulling controller.

    Attributes:
        approach_height: TCP height above the tool's top for the approach [m].
        lift_height: How far the TCP lifts the tool after grasping [m].
        carry_height: Extra height of the tool's lowest point over the table while carrying [m].
        table_clearance: Height of the tool's lowest point over the table while pulling [m].
        min_tcp_height: Lowest TCP height for the grasp, keeps the fingertips off the table [m].
        behind_margin: Gap between the puck's far edge and the contact keypoint [m].
        side_clearance: Gap the footprint must keep from the puck when lowered beside it [m].
        max_side_offset: Largest sideways offset tried for the lowering point [m].
        placement_tolerance: Largest TCP error at the lowering pose for which the tool is
            slid in behind the puck [m]; beyond it the arm could not reach the pose.
        pull_to_radius: Puck distance from the robot's axis the pull aims for [m].
        close_time: Time given to the gripper to close [s].
        speed: TCP speed of free moves [m/s].
        slow_speed: TCP speed near the table, for sliding and pulling [m/s].
        handle_radius: Least radius of the neighbourhood used to find the handle axis [m].
    """

    approach_height: float = 0.08
    lift_height: float = 0.12
    carry_height: float = 0.08
    table_clearance: float = 0.006
    min_tcp_height: float = 0.010
    behind_margin: float = 0.015
    side_clearance: float = 0.015
    max_side_offset: float = 0.30
    placement_tolerance: float = 0.02
    pull_to_radius: float = 0.60
    close_time: float = 0.35
    speed: float = 0.7
    slow_speed: float = 0.4
    handle_radius: float = 0.05


_POINTS_CACHE: dict[str, np.ndarray] = {}


def tool_surface_points(tool) -> np.ndarray:
    """Deterministic surface samples (n, 3) [m] of a tool, tool frame (cached per tool)."""
    points = _POINTS_CACHE.get(tool.content_hash)
    if points is None:
        samples, _ = trimesh.sample.sample_surface_even(tool.mesh, 3000, seed=0)
        points = np.vstack([samples, tool.mesh.vertices])
        if len(_POINTS_CACHE) > 64:
            _POINTS_CACHE.clear()
        _POINTS_CACHE[tool.content_hash] = points
    return points


def handle_axis(points: np.ndarray, grasp: np.ndarray, min_radius: float = 0.05) -> np.ndarray:
    """Unit direction (3,) of the handle at ``grasp``: the principal axis of nearby surface.

    Args:
        points: Surface points (n, 3) [m], any frame.
        grasp: The grasp point (3,) [m], same frame.
        min_radius: Least neighbourhood radius [m]; it grows to three times the distance from
            ``grasp`` to the surface, so a thick handle still shows its length.
    """
    dist = np.linalg.norm(points - grasp, axis=1)
    radius = max(min_radius, 3.0 * float(dist.min()))
    near = points[dist <= radius]
    if len(near) < 3:
        return np.array([1.0, 0.0, 0.0])
    centred = near - near.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    return vecs[:, -1]


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class PullSkill(PandaSkill):
    """Grasp at ``grasp``, bring ``contact`` behind the puck, pull back (see module docstring).

    Args:
        env: The (unwrapped) :class:`~toolanalogy_envs.tasks.pull.ToolPullEnv`.
        config: Controller parameters.
        grasp: Close the gripper on the tool (False runs the same motion with an open hand,
            a control experiment in which the tool is never held).
    """

    def __init__(self, env, config: PullSkillConfig | None = None, grasp: bool = True) -> None:
        super().__init__(env)
        self.config = config or PullSkillConfig()
        self.close_gripper = grasp
        self.points = tool_surface_points(env.tool)  # (n, 3) [m] tool frame
        self.axis_local = np.array([1.0, 0.0, 0.0])  # handle direction, tool frame (set in run)

    # ------------------------------------------------------------------ helpers
    def _move(self, position: np.ndarray, rotation: np.ndarray, speed: float,
              settle: float = 0.0, tolerance: float | None = None, guard: bool = False) -> bool:
        """Move the TCP along a straight line from where it is to a pose, at ``speed`` [m/s].

        The line is cut into 2 cm waypoints, each an IK solve warm-started from the last; joint
        targets are interpolated between them every 4 physics steps. An unreachable waypoint is
        tracked as closely as IK allows (counted in ``ik_failures``); the physics decides.

        Args:
            position: TCP target (3,) [m].
            rotation: TCP target rotation (3, 3).
            speed: TCP speed [m/s].
            settle: Time to hold the final targets [s].
            tolerance: If given, then also wait (at most 0.6 s) until the TCP is this close [m].
            guard: Stop as soon as a finger touches anything (a guarded descent); the arm then
                holds the pose it has reached.

        Returns:
            False if the simulation became unstable.
        """
        env = self.env
        start_pos, start_rot = env.tcp_pose()
        position = np.asarray(position, dtype=float)
        dist = float(np.linalg.norm(position - start_pos))
        waypoints = max(2, int(np.ceil(dist / _WAYPOINT_SPACING)))
        duration = max(dist / speed, 0.1)
        steps_per = max(1, int(round(duration / waypoints / env.model.opt.timestep)))
        rot_delta = mink.SO3.from_matrix(start_rot.T @ rotation).log()
        q_plan = env.ik_qpos()
        q_prev = env.data.ctrl[env._arm_act].copy()
        for k in range(1, waypoints + 1):
            s = k / waypoints
            rot = start_rot @ mink.SO3.exp(s * rot_delta).as_matrix()
            result = self.ik.solve(q_plan, start_pos + s * (position - start_pos), rot,
                                   max_iterations=_IK_ITERATIONS)
            if not result.converged:
                self.ik_failures += 1
            q_plan = result.q
            q_next = result.q[:7]
            done = 0
            while done < steps_per:  # interpolate the targets in chunks of a few physics steps
                n = min(_CHUNK, steps_per - done)
                done += n
                env.set_arm_target(q_prev + (q_next - q_prev) * (done / steps_per))
                if not env.physics_step(n):
                    return False
                if guard and self._fingers_touch():
                    env.set_arm_target(env.arm_qpos())
                    self.metrics["descent_blocked"] = True
                    return self.wait(0.05)
            q_prev = q_next
        if settle > 0 and not self.wait(settle):
            return False
        if tolerance is not None:
            for _ in range(30):
                if np.linalg.norm(env.tcp_pose()[0] - position) <= tolerance:
                    break
                if not self.wait(0.02):
                    return False
        return True

    def _fingers_touch(self) -> bool:
        """True when any finger geom touches the tool or the table."""
        env = self.env
        pairs = env.data.contact.geom[: env.data.ncon]
        if len(pairs) == 0:
            return False
        finger = np.isin(pairs, env.finger_geom_ids)
        return bool(np.any(finger[:, 0] ^ finger[:, 1]))

    def _tool_points_world(self) -> np.ndarray:
        pos, rot = self.env.tool_pose()
        return self.points @ rot.T + pos

    # ------------------------------------------------------------------ the skill
    def run(self) -> dict[str, Any]:
        """Execute the skill from the current (just reset) state.

        Returns:
            Metrics measured along the way (lengths [m], angles [deg]):
            ``descent_blocked`` (the fingers hit something on the way down to the grasp),
            ``grasp_width`` (finger gap after closing), ``lift_clearance`` (the tool's lowest
            point over the table after the lift), ``tool_lifted`` (how much that point rose),
            ``tool_tilt`` (downward pitch of grasp->contact after the lift),
            ``held_after_lift``, ``side_offset`` (sideways offset of the lowering point),
            ``placement_error`` / ``placement_reached`` (TCP error at the lowering pose),
            ``contact_reach`` (contact keypoint's distance from the robot axis before the
            pull), ``contact_beyond_puck`` (how far past the puck centre, radially, the
            contact got), ``ik_failures`` and ``skill_completed`` (False: the sim blew up).
        """
        m: dict[str, Any] = {"descent_blocked": False}
        self.metrics = m
        ok = self._grasp_and_lift(m)
        if ok:
            ok = self._place_and_pull(m)
        m["ik_failures"] = self.ik_failures
        m["skill_completed"] = bool(ok)
        return m

    def _grasp_and_lift(self, m: dict[str, Any]) -> bool:
        env, cfg = self.env, self.config
        kps = env.tool_keypoints_world()
        grasp = kps["grasp"]
        pts = self._tool_points_world()
        tool = env.tool
        axis_local = handle_axis(self.points, tool.keypoints["grasp"], cfg.handle_radius)
        if np.dot(axis_local, tool.keypoints["contact"] - tool.keypoints["grasp"]) < 0:
            axis_local = -axis_local
        self.axis_local = axis_local  # handle direction in the tool frame, towards the contact
        axis = env.tool_pose()[1] @ axis_local
        closing = np.cross([0.0, 0.0, 1.0], axis)
        if np.linalg.norm(closing[:2]) < 1e-6:  # a vertical handle: close along world y
            closing = np.array([0.0, 1.0, 0.0])
        _, cur_rot = env.tcp_pose()
        rot_a, rot_b = top_down_rotation(closing), top_down_rotation(-closing)
        rot = rot_a if np.trace(cur_rot.T @ rot_a) >= np.trace(cur_rot.T @ rot_b) else rot_b
        top = float(pts[:, 2].max())
        grasp_z = max(float(grasp[2]), cfg.min_tcp_height)
        above = np.array([grasp[0], grasp[1], top + cfg.approach_height])
        at = np.array([grasp[0], grasp[1], grasp_z])
        if not self._move(above, rot, cfg.speed):
            return False
        if not self._move(at, rot, cfg.slow_speed, tolerance=0.002, guard=True):
            return False
        lowest_before = float(self._tool_points_world()[:, 2].min())
        if not self.gripper(0.0 if self.close_gripper else 1.0, cfg.close_time):
            return False
        m["grasp_width"] = env.grip_width()  # [m] finger gap after closing
        if not self._move(at + [0.0, 0.0, cfg.lift_height], rot, cfg.speed, tolerance=0.005):
            return False
        pts = self._tool_points_world()
        kps = env.tool_keypoints_world()
        along = kps["contact"] - kps["grasp"]
        m["lift_clearance"] = float(pts[:, 2].min())  # [m] tool's lowest point over the table
        m["tool_lifted"] = float(pts[:, 2].min() - lowest_before)  # [m]
        m["tool_tilt"] = float(np.degrees(np.arctan2(-along[2], np.linalg.norm(along[:2]))))
        m["held_after_lift"] = bool(env.tool_held())
        return True

    def _place_and_pull(self, m: dict[str, Any]) -> bool:
        env, cfg = self.env, self.config
        tcp_pos, tcp_rot = env.tcp_pose()
        kps = env.tool_keypoints_world()
        contact = kps["contact"]
        pts = self._tool_points_world()
        puck, _ = env.puck_pose()
        radial = np.array([puck[0], puck[1], 0.0]) / np.hypot(puck[0], puck[1])
        side = np.array([-radial[1], radial[0], 0.0])
        # Point the handle (its axis at the grasp, oriented towards the contact) at the puck.
        _, tool_rot = env.tool_pose()
        along = (tool_rot @ self.axis_local)[:2]
        if np.linalg.norm(along) < 1e-6:  # a handle held upright: fall back on grasp->contact
            along = (contact - kps["grasp"])[:2]
        turn = _rot_z(np.arctan2(radial[1], radial[0]) - np.arctan2(along[1], along[0]))
        # Hand + tool as one rigid group, expressed relative to the contact keypoint, turned.
        rel_pts = (pts - contact) @ turn.T
        rel_tcp = turn @ (tcp_pos - contact)
        hand_rot = turn @ tcp_rot
        r_puck = env.layout.puck_radius
        target = puck[:2] + radial[:2] * (r_puck + cfg.behind_margin)
        target = np.array([target[0], target[1], cfg.table_clearance - rel_pts[:, 2].min()])

        def clears(offset: float) -> bool:
            foot = rel_pts[:, :2] + target[:2] + offset * side[:2]
            gap = np.linalg.norm(foot - puck[:2], axis=1).min()
            return bool(gap > r_puck + cfg.side_clearance)

        offset = 0.0
        for step in np.arange(0.0, cfg.max_side_offset + 1e-9, 0.01):
            hits = [s for s in (step, -step) if clears(s)]
            if hits:
                offset = float(hits[0])
                break
        m["side_offset"] = offset  # [m] sideways offset of the lowering point

        def tcp_for(contact_pos: np.ndarray) -> np.ndarray:
            return contact_pos + rel_tcp

        beside = target + offset * side
        over = beside + [0.0, 0.0, cfg.carry_height]
        lift_over = np.array([tcp_pos[0], tcp_pos[1], max(tcp_pos[2], tcp_for(over)[2])])
        if not self._move(lift_over, tcp_rot, cfg.speed, settle=0.0):
            return False
        if not self._move(tcp_for(over), hand_rot, cfg.speed, settle=0.0):
            return False
        if not self._move(tcp_for(beside), hand_rot, cfg.slow_speed, tolerance=0.003):
            return False
        # Slide in behind the puck only if the arm really got the tool down beside it; a tool
        # held short of its planned pose (out of reach) is not swept across the puck.
        reached = float(np.linalg.norm(env.tcp_pose()[0] - tcp_for(beside)))
        m["placement_error"] = reached  # [m] TCP distance from the planned lowering pose
        m["placement_reached"] = bool(reached <= cfg.placement_tolerance)
        if offset != 0.0 and m["placement_reached"]:
            if not self._move(tcp_for(target), hand_rot, cfg.slow_speed, tolerance=0.003):
                return False
        placed = env.tool_keypoints_world()["contact"]
        puck_now, _ = env.puck_pose()
        m["contact_reach"] = float(np.hypot(placed[0], placed[1]))  # [m] from the robot axis
        m["contact_beyond_puck"] = float(np.dot(placed[:2] - puck_now[:2], radial[:2]))  # [m]
        # Pull straight back from wherever the tool got to (an arm that could not reach the
        # planned pose does not swoop down onto the puck on the way back).
        pull = max(0.0, float(np.hypot(puck[0], puck[1])) - cfg.pull_to_radius)
        tcp_now, _ = env.tcp_pose()
        if not self._move(tcp_now - radial * pull, hand_rot, cfg.slow_speed, settle=0.3):
            return False
        return True
