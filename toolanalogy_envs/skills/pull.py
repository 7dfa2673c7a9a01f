"""PullSkill: the paper's two-keypoint pulling controller for the Panda, planned from geometry.

The robot grasps the tool top-down at its ``grasp`` keypoint, lifts it, brings the part near its
``contact`` keypoint behind the puck and pulls the puck back towards the robot. The keypoints
only say where to hold the tool and which part does the work; the rest comes from the mesh
(:mod:`toolanalogy_envs.skills.geometry`), so a user's keypoint a centimetre or two off, on a
surface instead of an axis, still gives a working plan. Every phase is planned from the state
the physics produced (tool pose in the hand, puck pose) with mink IK and executed through the
arm's joint position actuators and the gripper servo; nothing is welded or teleported, so a
tool that slips, tilts, is too heavy or too thick fails by itself.

Phases:
    1. Handle: the principal axis of the tool surface near ``grasp``, and the cross-section
       there; the fingers close across the axis at the section's widest level (a round
       handle's axis height), pointing down.
    2. Approach above that point, descend (stopping on contact), close the gripper, lift.
    3. Measure the tool's pose in the hand and take its outline at the puck's height. Find
       where a puck would come to rest against it when the tool is dragged towards the robot
       (:func:`~toolanalogy_envs.skills.geometry.catch_targets`: a crook, a blade's face near
       its heel, away from a tip it would slide off), near ``contact``. Choose the pulling line
       through the puck along the handle, turned about the vertical by the smallest yaw that
       keeps the hand in the arm's workspace (``hand_min_radius``..``hand_max_radius`` from the
       robot's axis, checked with IK) from landing to the end of the pull: a long tool is held
       at an angle so the hand passes beside the robot instead of through its base.
    4. Carry the tool over its landing point (slowed so its far end is not swung fast),
       re-measure it in the hand and correct, then lower it where its outline clears the puck:
       beside it (then slide in) or beyond it along the handle (then the pull itself brings the
       hook round the puck, as a crook closed on both sides needs). It is never swept across
       the puck, and only slid in if the arm reached the landing pose.
    5. Pull along the line until the puck would be ``pull_to_radius`` from the robot's axis.
       If the puck came in but stopped outside the reach line (it slipped along the face, or
       the arm ran out of room), plan again from where it lies and pull again, up to
       ``max_strokes`` times.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mink
import numpy as np

from toolanalogy_envs.skills.base import PandaSkill, top_down_rotation
from toolanalogy_envs.skills.geometry import (
    catch_targets,
    grasp_section,
    handle_axis,
    tool_surface_points,
)

__all__ = ["PullSkill", "PullSkillConfig"]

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
        hand_min_radius: Least TCP distance from the robot's axis the pulling line may need [m]
            (a top-down TCP near the table is not reachable much closer, ~0.3 m).
        hand_max_radius: Largest such TCP distance [m] (top-down reach near the table ~0.8 m).
        max_pull_yaw: Largest yaw of the pulling line from the radial direction [deg].
        sweep_clearance: Least gap kept between the tool and the puck while it is slid or
            pulled into place [m].
        corrections: Re-measure-and-correct steps above the landing point.
        max_strokes: Most pulls: a stroke that brought the puck in by ``min_stroke_progress``
            but left it outside the reach line is followed by another, planned from where the
            puck and the tool now are.
        min_stroke_progress: Least progress [m] towards the robot that earns another stroke.
        max_arm_checks: Most yaws whose TCP path is verified with IK.
        max_beyond_offset: Largest offset of the landing point past the target, along the
            handle [m].
        close_time: Time given to the gripper to close [s].
        speed: TCP speed of free moves [m/s].
        slow_speed: TCP speed near the table, for sliding and pulling [m/s].
        handle_radius: Least radius of the neighbourhood used to find the handle axis [m].
        height_margin: Tool points up to this much above the puck's top count as its outline
            at the puck's height [m].
        catch_friction: Face slope the puck is taken to stay put on when pushed (see
            :func:`~toolanalogy_envs.skills.geometry.catch_targets`).
        catch_margin: Lateral margin [m] beyond which a resting place's closeness to the
            contact keypoint decides between resting places.
        catch_candidates: Most resting places tried for a plan that keeps the hand in reach.
    """

    approach_height: float = 0.08
    lift_height: float = 0.12
    carry_height: float = 0.15
    table_clearance: float = 0.006
    min_tcp_height: float = 0.010
    behind_margin: float = 0.015
    side_clearance: float = 0.015
    max_side_offset: float = 0.30
    max_beyond_offset: float = 0.30
    placement_tolerance: float = 0.02
    pull_to_radius: float = 0.60
    hand_min_radius: float = 0.33
    hand_max_radius: float = 0.78
    max_pull_yaw: float = 60.0
    sweep_clearance: float = 0.002
    corrections: int = 2
    max_strokes: int = 3
    min_stroke_progress: float = 0.03
    max_arm_checks: int = 25
    close_time: float = 0.35
    speed: float = 0.7
    slow_speed: float = 0.4
    handle_radius: float = 0.05
    height_margin: float = 0.002
    catch_friction: float = 0.5
    catch_margin: float = 0.05
    catch_candidates: int = 3


def _spread(targets: list, count: int, apart: float = 0.03) -> list:
    """The first ``count`` targets (best first) that lie at least ``apart`` [m] from each other."""
    chosen: list = []
    for target in targets:
        if all(np.linalg.norm(target.position - c.position) >= apart for c in chosen):
            chosen.append(target)
            if len(chosen) == count:
                break
    return chosen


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
        self.grasp_local = np.zeros(3)  # handle centre the fingers closed on, tool frame

    # ------------------------------------------------------------------ helpers
    def _move(self, position: np.ndarray, rotation: np.ndarray, speed: float,
              settle: float = 0.0, tolerance: float | None = None, guard: bool = False,
              lever: float = 0.0) -> bool:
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
            lever: Distance [m] from the TCP to the farthest point of a held tool; the move is
                slowed so that this point, swung round by the hand's turn, also keeps to
                ``speed`` (a long stick swung fast sags and sweeps the table).

        Returns:
            False if the simulation became unstable.
        """
        env = self.env
        start_pos, start_rot = env.tcp_pose()
        position = np.asarray(position, dtype=float)
        dist = float(np.linalg.norm(position - start_pos))
        waypoints = max(2, int(np.ceil(dist / _WAYPOINT_SPACING)))
        rot_delta = mink.SO3.from_matrix(start_rot.T @ rotation).log()
        duration = max((dist + lever * float(np.linalg.norm(rot_delta))) / speed, 0.1)
        steps_per = max(1, int(round(duration / waypoints / env.model.opt.timestep)))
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
            ``grasp_offset`` (keypoint to the handle centre the fingers aimed at),
            ``grasp_section_width`` (the handle's width there), ``grasp_width`` (finger gap
            after closing), ``lift_clearance`` (the tool's lowest
            point over the table after the lift), ``tool_lifted`` (how much that point rose),
            ``tool_tilt`` (downward pitch of grasp->contact after the lift),
            ``held_after_lift``, ``catch_found`` (some face of the tool can hold the puck),
            ``catch_offset`` (that face's distance from the contact keypoint),
            ``side_offset`` / ``beyond_offset`` (offsets of the lowering
            point from the target, sideways / past it along the handle), ``pull_yaw`` (the
            pulling line's yaw from the radial, [deg]), ``reach_margin`` (planned TCP radius
            margin [m], negative when no yaw fits and the radial pull is used),
            ``placement_error`` / ``placement_reached`` (TCP error at the lowering pose),
            ``contact_reach`` (contact keypoint's distance from the robot axis before the
            pull), ``contact_beyond_puck`` (how far past the puck centre, along the
            pulling line, the contact got), ``face_beyond_puck`` (the same for the catching
            face; it was aimed at ``puck_radius + behind_margin``), ``strokes`` (pulls made),
            ``ik_failures`` and
            ``skill_completed`` (False: the sim blew up). Per-stroke values are the last
            stroke's.
        """
        env, cfg = self.env, self.config
        m: dict[str, Any] = {"descent_blocked": False}
        self.metrics = m
        ok = self._grasp_and_lift(m)
        m["strokes"] = 0
        while ok and m["strokes"] < cfg.max_strokes:
            before = float(np.hypot(*env.puck_pose()[0][:2]))
            ok = self._place_and_pull(m)
            m["strokes"] += 1
            after = float(np.hypot(*env.puck_pose()[0][:2]))
            # Another stroke only where this one brought the puck in but not far enough, with
            # the tool still in the hand (a person pulls again from where the puck now lies).
            if after <= env.reach_radius or before - after < cfg.min_stroke_progress:
                break
            if not env.tool_held():
                break
        m["ik_failures"] = self.ik_failures
        m["skill_completed"] = bool(ok)
        return m

    def _grasp_and_lift(self, m: dict[str, Any]) -> bool:
        env, cfg = self.env, self.config
        tool = env.tool
        tool_pos, tool_rot = env.tool_pose()
        pts = self._tool_points_world()
        axis_local = handle_axis(self.points, tool.keypoints["grasp"], cfg.handle_radius)
        if np.dot(axis_local, tool.keypoints["contact"] - tool.keypoints["grasp"]) < 0:
            axis_local = -axis_local
        self.axis_local = axis_local  # handle direction in the tool frame, towards the contact
        axis = tool_rot @ axis_local
        closing = np.cross([0.0, 0.0, 1.0], axis)
        if np.linalg.norm(closing[:2]) < 1e-6:  # a vertical handle: close along world y
            closing = np.array([0.0, 1.0, 0.0])
        # Aim the fingers at the handle's centre line through the keypoint, wherever on the
        # handle the keypoint was put (its axis, its top face, its side).
        section = grasp_section(self.points, tool.keypoints["grasp"],
                                tool_rot.T @ np.cross(closing, [0.0, 0.0, 1.0]),
                                up=tool_rot.T @ np.array([0.0, 0.0, 1.0]), mesh=tool.mesh)
        self.grasp_local = section.centre
        m["grasp_offset"] = section.offset  # [m] keypoint to the handle's centre line
        m["grasp_section_width"] = section.width  # [m] what the fingers straddle
        grasp = tool_pos + tool_rot @ section.centre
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

    def _plan_placement(self, rel_xy: np.ndarray, r_puck: float) -> tuple[np.ndarray, np.ndarray]:
        """Where to lower the tool and how it then gets to its pulling pose.

        Works in a frame centred on the puck whose first axis is the handle direction (grasp
        towards contact, the reverse of the pull) and whose second axis is its left normal.
        ``rel_xy`` is the tool's footprint (n, 2) [m] relative to its contact keypoint; at the
        target the contact lies ``puck_radius + behind_margin`` beyond the puck on the first
        axis.

        Candidates, by growing offset (1 cm steps, the least travel past the puck first): land
        the tool beside the puck (sideways) and/or beyond it (along the handle), slide it
        sideways onto the pulling line, and let the pull itself bring the hook round the puck
        (a crook closed on both sides cannot be slid in sideways, only entered along the
        handle). A candidate is kept if the tool lands at least ``side_clearance`` from the
        puck and neither the slide nor the pull's approach to the target crosses it (gap above
        ``sweep_clearance``; if no candidate keeps that, the search is repeated for paths that
        only just miss the puck, as into a crook barely wider than it). With none (a tool
        whose target overlaps the puck, such as a
        straight rod), the tool is lowered at the first spot beside the puck and pulled from
        there: it is never swept across the puck.

        Args:
            rel_xy: Footprint (n, 2) [m] relative to the contact, in the frame above.
            r_puck: Puck radius [m].

        Returns:
            The landing offset (2,) [m] of the contact from its target, and the slide (2,) [m]
            done after landing, before the pull.
        """
        cfg = self.config
        foot0 = rel_xy + np.array([r_puck + cfg.behind_margin, 0.0])
        reach = cfg.max_side_offset + cfg.max_beyond_offset + 0.1
        foot0 = foot0[np.linalg.norm(foot0, axis=1) < reach]  # only what can meet the puck

        def gap(offsets: np.ndarray) -> np.ndarray:
            """Least footprint-puck gap [m] for contact offsets (m, 2) from the target."""
            diff = foot0[None, :, :] + offsets[:, None, :]
            return np.sqrt(np.min(np.einsum("mni,mni->mn", diff, diff), axis=1)) - r_puck

        def clear(start: np.ndarray, end: np.ndarray, threshold: float) -> bool:
            # 1 cm steps: a wall thinner than that still overlaps the 7 cm puck for 8 cm.
            n = max(1, int(np.ceil(np.linalg.norm(end - start) / 0.01)))
            t = np.linspace(0.0, 1.0, n + 1)[1:, None]
            return bool(np.all(gap(start + t * (end - start)) > threshold))

        steps = np.round(np.arange(0.0, cfg.max_side_offset + 1e-9, 0.01), 3)
        beyond = np.round(np.arange(0.0, cfg.max_beyond_offset + 1e-9, 0.01), 3)
        fallback = None
        # A path that keeps sweep_clearance is preferred; a crook barely wider than the puck
        # is entered along a path that only just misses it.
        for threshold in (cfg.sweep_clearance, 0.0):
            if gap(np.zeros((1, 2)))[0] <= threshold:  # every path ends in the puck
                continue
            for k in beyond:
                line = np.array([k, 0.0])
                if not clear(line, np.zeros(2), threshold):
                    continue
                lands = np.array([[k, j] for step in steps
                                  for j in ((step, -step) if step else (0.0,))])
                for land in lands[gap(lands) > cfg.side_clearance]:
                    if clear(land, line, threshold):
                        return land, line - land
        for step in steps:
            for j in (step, -step):
                if gap(np.array([[0.0, j]]))[0] > cfg.side_clearance:
                    fallback = np.array([0.0, j])
                    break
            if fallback is not None:
                break
        if fallback is None:
            fallback = np.zeros(2)
        return fallback, np.zeros(2)

    def _choose_pull_yaw(self, puck: np.ndarray, rel_tcp: np.ndarray, land: np.ndarray,
                         slide: np.ndarray, prefer: float,
                         arm_can_follow) -> tuple[float, float, float]:
        """Smallest yaw of the pulling line that keeps the hand in the arm's workspace.

        The pull runs along the handle (the hook meets the puck as it would in a straight
        radial pull), but the line through the puck may be turned by a yaw about the vertical
        away from the robot-to-puck direction: a long tool held radially would need the hand
        closer to the robot's axis than the arm can go, and turning the line moves the hand
        sideways instead. The pull stops when the puck would be ``pull_to_radius`` from the
        axis (or at its closest approach on the line). A yaw fits when the TCP stays between
        ``hand_min_radius`` and ``hand_max_radius`` from the axis at the landing point, through
        the slide and all along the pull, and IK finds the arm poses for that TCP path with
        the turned hand (``arm_can_follow``; at most ``max_arm_checks`` yaws are tried this
        way). Angles grow in 1 deg steps, both senses per angle (``prefer`` first, the side
        where the hand already is).

        Args:
            puck: Puck centre (2,) [m].
            rel_tcp: TCP (2,) [m] relative to the contact keypoint, tool turned radially.
            land: Contact landing point (2,) [m] relative to the puck, radial frame.
            slide: Slide (2,) [m] after landing, radial frame.
            prefer: +1 or -1, the sense tried first.
            arm_can_follow: ``f(points, yaw) -> bool``: whether the arm can take the TCP through
                the horizontal positions (m, 2) [m] (landing point first, then the pull) with
                the hand turned by ``yaw`` [rad].

        Returns:
            The yaw [rad], the pull length [m] after the slide, and the TCP radius margin [m]
            (negative: no yaw fits, and the straight radial pull, yaw 0, is returned).
        """
        cfg = self.config
        best = (0.0, 0.0, -np.inf)  # yaw 0, filled in on the first pass
        target_distance = self.env.layout.puck_radius + cfg.behind_margin  # [m] contact past puck
        checks = 0
        radial = puck / np.linalg.norm(puck)
        s = np.linspace(0.0, 1.0, 21)[:, None]
        for deg in range(0, int(cfg.max_pull_yaw) + 1):
            for sense in ((prefer, -prefer) if deg else (1.0,)):
                yaw = sense * np.radians(deg)
                rot = _rot_z(yaw)[:2, :2]
                d = rot @ radial
                start = puck + rot @ (land + slide)  # contact when the pull starts
                # Contact past its target when the pull starts: travelled before the hook bites.
                idle = float(np.dot(land + slide, radial)) - target_distance
                along = float(np.dot(puck, d))
                disc = along ** 2 - float(puck @ puck) + cfg.pull_to_radius ** 2
                travel = along - np.sqrt(disc) if disc >= 0.0 else along  # puck's own travel
                length = max(0.0, travel + idle)
                puck_end = float(np.linalg.norm(puck - travel * d))
                hand = rot @ rel_tcp
                points = np.vstack([puck + rot @ land + hand, start + hand - s * d * length])
                radii = np.linalg.norm(points, axis=1)
                margin = min(float(radii.min() - cfg.hand_min_radius),
                             float(cfg.hand_max_radius - radii.max()),
                             cfg.pull_to_radius + 0.02 - puck_end)
                if margin >= 0.0 and checks < cfg.max_arm_checks:
                    checks += 1
                    if arm_can_follow(points[[0, 1, -1]], yaw):
                        return yaw, length, margin
                if deg == 0:
                    best = (yaw, length, margin)
        return best

    def _place_and_pull(self, m: dict[str, Any]) -> bool:
        env, cfg = self.env, self.config
        tcp_pos, tcp_rot = env.tcp_pose()
        kps = env.tool_keypoints_world()
        contact = kps["contact"]
        pts = self._tool_points_world()
        puck, _ = env.puck_pose()
        r_puck = env.layout.puck_radius
        radial = np.array([puck[0], puck[1], 0.0]) / np.hypot(puck[0], puck[1])
        side = np.array([-radial[1], radial[0], 0.0])
        # First turn the handle (its axis at the grasp, towards the contact) radially at the puck.
        _, tool_rot = env.tool_pose()
        along = (tool_rot @ self.axis_local)[:2]
        if np.linalg.norm(along) < 1e-6:  # a handle held upright: fall back on grasp->contact
            along = (contact - kps["grasp"])[:2]
        turn0 = _rot_z(np.arctan2(radial[1], radial[0]) - np.arctan2(along[1], along[0]))
        # Hand + tool as one rigid group, expressed relative to the contact keypoint, turned.
        rel_pts0 = (pts - contact) @ turn0.T
        rel_tcp0 = turn0 @ (tcp_pos - contact)
        basis = np.vstack([radial[:2], side[:2]])  # world xy -> (along the handle, left of it)
        # The tool's outline at the puck's height while it is pulled (its lowest point
        # table_clearance above the table), in the (along the handle, left) frame.
        reach_up = 2 * env.layout.puck_half_height - cfg.table_clearance + cfg.height_margin
        low = rel_pts0[:, 2] <= rel_pts0[:, 2].min() + reach_up
        foot = rel_pts0[low, :2] @ basis.T
        prefer = 1.0 if np.dot(tcp_pos[:2], side[:2]) <= 0.0 else -1.0  # hand stays on its side
        z = cfg.table_clearance - rel_pts0[:, 2].min()  # contact height while pulling [m]
        tcp_z = z + rel_tcp0[2]

        def arm_can_follow(points: np.ndarray, yaw: float) -> bool:
            rot = _rot_z(yaw) @ turn0 @ tcp_rot
            path = [np.append(points[0], tcp_z + cfg.carry_height)]
            for a, b in zip(points[:-1], points[1:], strict=True):
                n = max(1, int(np.ceil(np.linalg.norm(b - a) / 0.05)))
                path += [np.append(a + (b - a) * (i / n), tcp_z) for i in range(1, n + 1)]
            q = env.ik_qpos()
            for point in path:
                result = self.ik.solve(q, point, rot, max_iterations=30)
                if not result.converged:
                    return False
                q = result.q
            return True

        # Where the puck would come to rest against the tool (a crook, the blade's face near
        # its heel, ...), near the contact keypoint; the plan puts a face point just in front
        # of that resting place where the contact keypoint would otherwise go. Several
        # resting places are tried, best first, until one keeps the hand in reach.
        targets = catch_targets(foot, r_puck, np.zeros(2), friction=cfg.catch_friction,
                                max_margin=cfg.catch_margin)
        faces = [t.position + (r_puck, 0.0) for t in _spread(targets, cfg.catch_candidates)]
        best = None
        for face in faces or [np.zeros(2)]:
            rel_tcp = rel_tcp0 - np.append(basis.T @ face, 0.0)
            land_ds, slide_ds = self._plan_placement(foot - face, r_puck)
            target0 = np.array([r_puck + cfg.behind_margin, 0.0])  # face past the puck centre
            land0 = basis.T @ (target0 + land_ds)  # face landing point - puck, radial frame
            slide0 = basis.T @ slide_ds
            # Turn the pulling line (and the tool with it) just enough to keep the hand in reach.
            yaw, pull, margin = self._choose_pull_yaw(puck[:2], rel_tcp[:2], land0, slide0,
                                                      prefer, arm_can_follow)
            if best is None or margin > best[0]:
                best = (margin, face, rel_tcp, land_ds, land0, slide0, yaw, pull)
            if margin >= 0.0:
                break
        margin, face, rel_tcp0, land_ds, land0, slide0, yaw, pull = best
        m["catch_found"] = bool(faces)
        m["catch_offset"] = float(np.linalg.norm(face))  # [m] catching face to the contact
        tool_pos, tool_rot = env.tool_pose()
        face_world = contact + turn0.T @ np.append(basis.T @ face, 0.0)
        face_local = tool_rot.T @ (face_world - tool_pos)  # the catching face, tool frame
        rot = _rot_z(yaw)
        turn = rot @ turn0
        rel_tcp = rot @ rel_tcp0
        hand_rot = turn @ tcp_rot
        d = rot @ radial  # handle direction; the pull runs along -d
        m["side_offset"] = float(land_ds[1])  # [m] sideways offset of the lowering point
        m["beyond_offset"] = float(land_ds[0])  # [m] offset of the lowering point past the target
        m["pull_yaw"] = float(np.degrees(yaw))  # [deg] pulling line from the radial
        m["reach_margin"] = float(margin)  # [m] planned TCP radius margin (< 0: out of reach)
        beside = np.array([*(puck[:2] + (rot @ np.append(land0, 0.0))[:2]), z])
        target = beside + rot @ np.append(slide0, 0.0)
        over = beside + [0.0, 0.0, cfg.carry_height]

        def tcp_for(contact_pos: np.ndarray) -> np.ndarray:
            return contact_pos + rel_tcp

        lift_over = np.array([tcp_pos[0], tcp_pos[1], max(tcp_pos[2], tcp_for(over)[2])])
        if not self._move(lift_over, tcp_rot, cfg.speed, settle=0.0):
            return False
        lever = float(np.linalg.norm(pts - tcp_pos, axis=1).max())  # [m] TCP to the far end
        if not self._move(tcp_for(over), hand_rot, cfg.speed, settle=0.0, lever=lever):
            return False
        # A long tool can turn a little in the pinch while it is swung round; measure it again
        # above the landing point and correct the hand pose (closed loop, as with a camera).
        for _ in range(cfg.corrections):
            tcp_pos, tcp_rot = env.tcp_pose()
            tool_pos, tool_rot = env.tool_pose()
            along = (tool_rot @ self.axis_local)[:2]
            if np.linalg.norm(along) < 1e-6:
                break
            fix = _rot_z(np.arctan2(d[1], d[0]) - np.arctan2(along[1], along[0]))
            rel_tcp = fix @ (tcp_pos - (tool_pos + tool_rot @ face_local))
            hand_rot = fix @ tcp_rot
            if not self._move(tcp_for(over), hand_rot, cfg.slow_speed, settle=0.1):
                return False
        if not self._move(tcp_for(beside), hand_rot, cfg.slow_speed, tolerance=0.003):
            return False
        # Slide in behind the puck only if the arm really got the tool down beside it; a tool
        # held short of its planned pose (out of reach) is not swept across the puck.
        reached = float(np.linalg.norm(env.tcp_pose()[0] - tcp_for(beside)))
        m["placement_error"] = reached  # [m] TCP distance from the planned lowering pose
        m["placement_reached"] = bool(reached <= cfg.placement_tolerance)
        if np.any(slide0 != 0.0) and m["placement_reached"]:
            if not self._move(tcp_for(target), hand_rot, cfg.slow_speed, tolerance=0.003):
                return False
        placed = env.tool_keypoints_world()["contact"]
        puck_now, _ = env.puck_pose()
        m["contact_reach"] = float(np.hypot(placed[0], placed[1]))  # [m] from the robot axis
        m["contact_beyond_puck"] = float(np.dot(placed[:2] - puck_now[:2], d[:2]))  # [m]
        tool_pos, tool_rot = env.tool_pose()
        face_now = tool_pos + tool_rot @ face_local
        m["face_beyond_puck"] = float(np.dot(face_now[:2] - puck_now[:2], d[:2]))  # [m]
        # Pull along the handle from wherever the tool got to (an arm that could not reach the
        # planned pose does not swoop down onto the puck on the way back).
        tcp_now, _ = env.tcp_pose()
        if not self._move(tcp_now - d * pull, hand_rot, cfg.slow_speed, settle=0.3):
            return False
        return True
