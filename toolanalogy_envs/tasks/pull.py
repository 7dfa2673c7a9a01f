"""ToolPull-v0: pull a puck that lies beyond the Panda's reach back into reach with a tool."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import mujoco
import numpy as np

from toolanalogy_envs.panda import PandaToolEnv

__all__ = ["PullLayout", "PullRewardWeights", "ToolPullEnv"]

REACH_RADIUS = 0.75  # [m] the reach line: horizontal distance from the joint-1 axis
MIN_PUCK_DISPLACEMENT = 0.05  # [m] a success must have moved the puck at least this far
_HELD_CHECK_PERIOD = 0.01  # [s] how often the "tool held" latch samples the contacts
HELD_MIN_DURATION = 0.2  # [s] the gripper must carry the tool alone this long to count as held
_OFF_TABLE_Z = -0.05  # [m] an object below this height has fallen off the table


@dataclasses.dataclass(frozen=True)
class PullLayout:
    """Geometry of the pull scene (world frame: the robot's joint-1 axis is the z axis, the
    table top is z = 0, the robot faces +x).

    Attributes:
        puck_radius: Puck radius [m].
        puck_half_height: Puck half-height [m] (a 2.5 cm tall puck).
        puck_mass: Puck mass [kg].
        puck_friction: Sliding friction coefficient of the puck (the table's is 0.6; MuJoCo
            uses the larger of the two).
        puck_center: Centre (x, y) [m] of the puck's placement square.
        tool_center: Centre (x, y) [m] of the tool's placement square: x is where its near end
            (the point nearest the robot) lands, y where its ``grasp`` keypoint does, so a
            mesh's origin does not matter (a stick with its origin at its free end, like the
            source stick, lands with that origin there).
        tool_yaw: Tool yaw [rad] about z; 0 points the tool's x axis (its working end) along +x.
        placement_half_range: Half side [m] of both placement squares (10 cm squares).
    """

    puck_radius: float = 0.035
    puck_half_height: float = 0.0125
    puck_mass: float = 0.05
    puck_friction: float = 0.3
    puck_center: tuple[float, float] = (1.0, 0.0)
    tool_center: tuple[float, float] = (0.40, -0.30)
    tool_yaw: float = 0.0
    placement_half_range: float = 0.05


@dataclasses.dataclass(frozen=True)
class PullRewardWeights:
    """Weights of the dense reward terms (see :class:`ToolPullEnv`, Rewards).

    Attributes:
        reach: Per metre of TCP distance to the grasp keypoint while the tool is not held.
        hold: Per step while the tool is held (both fingers on it, off the table).
        place: Per metre of distance from the contact keypoint to the point behind the puck.
        pull: Per metre the puck has come closer to the robot than where it started.
        success: Per step while the success test holds.
    """

    reach: float = 1.0
    hold: float = 0.25
    place: float = 1.0
    pull: float = 5.0
    success: float = 10.0


class ToolPullEnv(PandaToolEnv):
    """Pull a puck into the Panda's reach with a hand-held tool (ToolPull-v0).

    ## Description
    A Franka Emika Panda (MuJoCo Menagerie, visual meshes dropped unless rendering) stands on a
    table with its base at the world origin and faces +x. A puck 7 cm across, 2.5 cm tall and
    0.05 kg lies about 1 m in front of it, beyond the arm's reach (a top-down
    TCP reaches about 0.80 m at table height). A tool lies flat on the table within reach, to
    the robot's right, pointing away from it. The robot must grasp the tool, bring the tool's
    working end behind the puck and drag the puck back across the reach line.

    Everything that decides the outcome is physics: the Menagerie actuators' force limits
    (87 N m on joints 1-4, 12 N m on joints 5-7, 100 N on the gripper), the 8 cm gripper
    opening, the fingers' friction grip (no weld), the tool's mass and inertia from its
    geometry, and the contacts between fingers, tool, puck and table. The pinch grasp relies
    on friction, so the scene uses elliptic friction cones with ``impratio`` 20, gives tool
    contacts torsional friction of 0.02 m (about a finger pad's contact patch) and a contact
    time constant of 0.01 s on fingers and tool (so the 100 N grip does not sink the pads into
    the handle). The 0.33 kg source stick then hangs within a few degrees of level from its
    grasp, while a stick of 0.8 kg or more turns in the fingers until its blade rests on the
    table. Like the real Franka controller, the arm's own weight is compensated (MuJoCo
    gravcomp through the joint actuators, with servo plus compensation clamped to the
    Menagerie force limits); the tool's weight is not.

    Tool frame convention: the tool rests on the table with its frame's z axis up; the env puts
    near end (the point nearest the robot) at a drawn x and its ``grasp`` keypoint at a drawn
    y, turns it by ``PullLayout.tool_yaw`` and lowers it until its lowest point touches the
    table, so where the mesh has its origin does not matter.
    For stick-like tools x runs from the grasp end to the working end. Any mesh in this
    convention works without code changes.

    ## Action Space
    ``Box(-1, 1, (7,), float32)``, one action per control step of 0.04 s (``frame_skip`` 20 x
    0.002 s):

    ====  ===========================================  =================
    idx   meaning                                      scale
    ====  ===========================================  =================
    0-2   TCP target translation, world x, y, z        0.02 m per step
    3-5   TCP target rotation, world axis-angle        0.1 rad per step
    6     gripper: -1 closes fully, +1 opens to 8 cm   absolute command
    ====  ===========================================  =================

    ## Observation Space
    ``obs_mode="state"``: ``Box(-inf, inf, (45,), float64)``:

    =======  ==============================================  ======
    idx      meaning                                         unit
    =======  ==============================================  ======
    0-6      arm joint angles                                rad
    7-13     arm joint velocities                            rad/s
    14       gripper opening                                 m
    15-17    TCP position                                    m
    18-21    TCP orientation quaternion (w, x, y, z)         -
    22-24    tool frame position                             m
    25-28    tool orientation quaternion (w, x, y, z)        -
    29-31    ``grasp`` keypoint, world frame                 m
    32-34    ``contact`` keypoint, world frame               m
    35-37    puck position                                   m
    38-41    puck orientation quaternion (w, x, y, z)        -
    42-44    puck linear velocity                            m/s
    =======  ==============================================  ======

    ``obs_mode="pointcloud"``: ``Dict(state=<the above>, pointcloud=Box((n, 3), float32))``
    with n = ``pointcloud_size`` world-frame points [m] from the fixed ``overview`` camera.

    ## Rewards
    The reward is the sum of the terms in ``info["reward_terms"]`` (weights in
    :class:`PullRewardWeights`):

    * ``reach``: ``-w * |TCP - grasp keypoint|`` [m] while the tool is not held, else 0;
    * ``hold``: ``+w`` while the tool is held (both fingers touch it and it is off the table);
    * ``place``: ``-w * |contact keypoint - point behind the puck|`` [m], where the point
      behind the puck lies ``puck_radius + 2 cm`` beyond its centre, away from the robot;
    * ``pull``: ``+w * (r0 - r)``, the distance [m] the puck has come towards the robot's axis;
    * ``success``: ``+w`` while the success test holds.

    ## Randomizations
    From ``self.np_random`` only: the puck centre uniformly in a 10 cm x 10 cm square around
    (1.00, 0.00) m, so 0.95-1.05 m from the robot; the tool's near end (x) and ``grasp``
    keypoint (y) uniformly in a 10 cm square around (0.40, -0.30) m. The tool's yaw is fixed
    (0 rad), as in the paper's pulling setup. The tool lies 0.2-0.4 m to the right of the
    puck's line, so it cannot touch the puck at reset unless it is both longer than about
    0.45 m and wider than about 0.2 m.

    ## Success
    ``info["is_success"]`` is True when all of these hold, and never in an unstable episode:

    * the puck's centre lies inside the reach line, ``hypot(x, y) <= 0.75`` m from the
      joint-1 axis (5 cm inside the measured 0.80 m top-down reach at table height, so the
      robot could then pick the puck up);
    * the puck has moved at least 5 cm from where it started;
    * the tool has been held at some point of the episode: for at least 0.2 s on end, both
      fingers touched it while it touched nothing on the table (a latched, contact-based
      test, so a puck knocked in by a tool that was never grasped does not count).

    ## Stand-in rules
    * The reach line stands in for what would follow: a puck inside it is one the robot could
      pick up (5 cm inside its measured top-down reach), which is not simulated.

    The rest is physics: whether the tool is held is read from the finger-tool and tool-table
    contacts, and the puck moves only where the tool's collision geometry pushes it.

    ## Episode End
    Termination: the simulation became unstable (``info["unstable"]``) or the puck or the tool
    fell off the table (``info["failed"]``). Truncation: the ``TimeLimit`` wrapper, 250 steps
    (10 s) for ``gym.make("ToolPull-v0")``. Success does not end the episode.

    ## Arguments
    ``gym.make("ToolPull-v0", tool=None, tool_mass=None, render_mode=None, obs_mode="state",
    width=320, height=240, pointcloud_size=1024, visual_meshes=None, frame_skip=None,
    start="default", tool_points=0, model_cache_size=8)``:

    * ``tool``: a :class:`~toolanalogy_envs.Tool`, a registered tool name, or a tool file path;
      None uses the source tool ``hockey_stick``;
    * ``tool_mass``: override the tool's mass [kg] (inertia is rescaled);
    * ``render_mode``: None, ``"rgb_array"`` or ``"depth_array"`` (headless);
    * ``obs_mode``: ``"state"`` or ``"pointcloud"``;
    * ``width``, ``height``: render size [px]; ``pointcloud_size``: points per observation;
    * ``visual_meshes``: keep the robot's visual meshes (default: only when rendering);
    * ``frame_skip``: physics steps per control step (default 20);
    * ``start``: ``"default"`` (above) or ``"tool_in_hand"``: during reset the task skill's
      own grasp closes the fingers on the tool and lifts it (friction only, no weld);
      ``info["tool_in_hand"]`` says whether both fingers hold it;
    * ``tool_points``: n > 0 appends the held tool's geometry to the state observation (9 + 3n
      values: keypoints, bounding box, n surface points, tool frame, from ``grasp``; see
      :mod:`toolanalogy_envs.tool_observation`); 0 (default) leaves the observation as above;
    * ``model_cache_size``: compiled models kept for a tool distribution (default 8).

    ``tool`` may also be a distribution (:mod:`toolanalogy_envs.distributions`): a list of tools,
    a built-in set (``"source"``, ``"variants"``, ``"library"``, ``"zoo"``: the task's registered
    tools of that role) or a callable ``(np_random) -> Tool``; each reset draws the episode's tool
    from ``np_random`` (``reset(options={"tool": ...})`` picks one) and ``info["tool"]`` names it.
    The spaces are the same for every tool.

    The keypoint skill (the paper's controller) is ``env.unwrapped.make_skill()``; see
    :class:`~toolanalogy_envs.skills.pull.PullSkill` and :func:`toolanalogy_envs.rollout`.

    ## Version History
    * v0: initial release.
    """

    task_name: ClassVar[str] = "pull"
    source_tool: ClassVar[str] = "hockey_stick"
    layout: ClassVar[PullLayout] = PullLayout()
    reward_weights: ClassVar[PullRewardWeights] = PullRewardWeights()
    reach_radius: ClassVar[float] = REACH_RADIUS  # [m]
    tool_torsional_friction: ClassVar[float] = 0.02  # [m]

    # ------------------------------------------------------------------ building
    def _add_fixtures(self, spec: mujoco.MjSpec) -> None:
        lay = self.layout
        puck = spec.worldbody.add_body(name="puck", pos=[*lay.puck_center, lay.puck_half_height])
        puck.add_freejoint(name="puck_free")
        puck.add_geom(name="puck", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[lay.puck_radius, lay.puck_half_height, 0.0], mass=lay.puck_mass,
                      friction=[lay.puck_friction, 0.005, 0.0001], rgba=[0.1, 0.1, 0.12, 1.0])
        # The reach line, drawn on the table (visual only).
        spec.worldbody.add_geom(name="reach_line", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                size=[self.reach_radius, 0.0005, 0.0], pos=[0.0, 0.0, 0.0005],
                                rgba=[0.2, 0.6, 0.2, 0.25], contype=0, conaffinity=0, group=1)

    def _cache_ids(self) -> None:
        super()._cache_ids()
        m = self.model
        self._puck_body = m.body("puck").id
        self._puck_geom = m.geom("puck").id
        joint = m.joint("puck_free").id
        self._puck_qadr = m.jnt_qposadr[joint]
        self._puck_vadr = m.jnt_dofadr[joint]
        self._finger_set = np.asarray(self.finger_geom_ids)
        self._tool_set = np.asarray(self.tool_geom_ids)
        self._puck_start = np.zeros(3)
        self._puck_start_radius = 0.0
        self._held_ever = False
        self._held_since = np.inf
        self._last_held_check = -np.inf

    # ------------------------------------------------------------------ reset
    def _reset_task(self) -> None:
        lay = self.layout
        rng = self.np_random
        h = lay.placement_half_range
        puck_xy = np.asarray(lay.puck_center) + rng.uniform(-h, h, size=2)
        tool_xy = np.asarray(lay.tool_center) + rng.uniform(-h, h, size=2)
        q = self.data.qpos
        q[self._puck_qadr:self._puck_qadr + 3] = (puck_xy[0], puck_xy[1], lay.puck_half_height)
        q[self._puck_qadr + 3:self._puck_qadr + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[self._puck_vadr:self._puck_vadr + 6] = 0.0
        self.place_tool(tool_xy, lay.tool_yaw, 0.0, anchor=self.near_end_anchor(lay.tool_yaw))
        self._puck_start = np.array([puck_xy[0], puck_xy[1], lay.puck_half_height])
        self._puck_start_radius = float(np.hypot(*self._puck_start[:2]))
        self._held_ever = False
        self._held_since = np.inf
        self._last_held_check = -np.inf

    # ------------------------------------------------------------------ stepping
    def physics_step(self, n: int = 1) -> bool:
        ok = super().physics_step(n)
        now = self.data.time
        if not self._held_ever and now - self._last_held_check >= _HELD_CHECK_PERIOD - 1e-9:
            self._last_held_check = now
            if not self.tool_held():
                self._held_since = np.inf
            else:
                self._held_since = min(self._held_since, now)
                self._held_ever = now - self._held_since >= HELD_MIN_DURATION
        return ok

    def tool_held(self) -> bool:
        """True when both fingers touch the tool and the tool touches nothing on the table.

        That is, the gripper alone carries the tool (the latch behind the success test).
        """
        return self.memo("tool_held", self._tool_held)

    def _tool_held(self) -> bool:
        ncon = self.data.ncon
        if ncon == 0:
            return False
        pairs = self.data.contact.geom[:ncon]
        tool_first = self.is_tool_geom[pairs[:, 0]]
        tool_second = self.is_tool_geom[pairs[:, 1]]
        other = np.where(tool_first, pairs[:, 1], pairs[:, 0])[tool_first ^ tool_second]
        if (other == self.table_geom).any():  # the method: np.any's wrapper costs more
            return False
        bodies = self.model.geom_bodyid[other[self.is_finger_geom[other]]]
        return len(set(bodies.tolist())) == 2

    # ------------------------------------------------------------------ task state
    def puck_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Puck position (3,) [m] and orientation quaternion (4,) (w, x, y, z)."""
        q = self.data.qpos
        return (q[self._puck_qadr:self._puck_qadr + 3].copy(),
                q[self._puck_qadr + 3:self._puck_qadr + 7].copy())

    @property
    def puck_start(self) -> np.ndarray:
        """Puck position (3,) [m] at reset."""
        return self._puck_start.copy()

    def behind_puck_point(self) -> np.ndarray:
        """Point (3,) [m] behind the puck, away from the robot, where the contact should go."""
        q, a = self.data.qpos, self._puck_qadr  # the reward asks every step: scalar math
        x, y, z = float(q[a]), float(q[a + 1]), float(q[a + 2])
        scale = 1.0 + (self.layout.puck_radius + 0.02) / max(math.sqrt(x * x + y * y), 1e-9)
        return np.array([x * scale, y * scale, z])

    def _task_obs_parts(self) -> list:
        q, a = self.data.qpos, self._puck_qadr  # views: the observation copies them
        return [q[a:a + 7], self.data.qvel[self._puck_vadr:self._puck_vadr + 3]]

    def _evaluate(self) -> dict[str, Any]:
        pos = self.data.qpos[self._puck_qadr:self._puck_qadr + 3]  # a view: read, not kept
        radius = float(np.hypot(pos[0], pos[1]))
        start_radius = self._puck_start_radius
        moved = pos[:2] - self._puck_start[:2]
        displacement = float(np.sqrt(moved @ moved))  # np.linalg.norm's own formula
        held = self._held_ever
        in_reach = radius <= self.reach_radius
        tool_z = self.data.xpos[self._tool_body][2]
        failed = bool(pos[2] < _OFF_TABLE_Z or tool_z < _OFF_TABLE_Z)
        return {
            "is_success": bool(in_reach and displacement >= MIN_PUCK_DISPLACEMENT and held),
            "puck_radius": radius,  # [m] from the joint-1 axis
            "puck_pulled": start_radius - radius,  # [m] towards the robot
            "puck_displacement": displacement,  # [m]
            "puck_in_reach": bool(in_reach),
            "tool_held_ever": bool(held),
            "failed": failed,
        }

    def _reward_terms(self, evaluation: dict[str, Any]) -> dict[str, float]:
        w = self.reward_weights
        kps = self._keypoints_world_array()
        grasp, contact = kps[self._obs_kp[0]], kps[self._obs_kp[1]]  # rows: views
        tcp = self.data.site_xpos[self._tcp]
        held = self.tool_held()
        to_grasp, to_place = tcp - grasp, contact - self.behind_puck_point()
        return {
            "reach": 0.0 if held else -w.reach * math.sqrt(to_grasp @ to_grasp),
            "hold": w.hold if held else 0.0,
            "place": -w.place * math.sqrt(to_place @ to_place),
            "pull": w.pull * float(evaluation["puck_pulled"]),
            "success": w.success if evaluation["is_success"] else 0.0,
        }

    def _explain(self, metrics: dict[str, Any], success: bool) -> str:
        radius = metrics.get("puck_radius", float("nan"))
        where = f"puck ended {radius:.2f} m from the axis"
        if success:
            return f"{where}, inside the {self.reach_radius:.2f} m reach line"
        if metrics.get("failed"):
            return "the puck or the tool fell off the table"
        if not metrics.get("tool_held_ever", False):
            width = metrics.get("grasp_width")
            if width is not None and width >= 0.079:
                return "the fingers never closed on the tool (too thick for the 8 cm gripper?)"
            if metrics.get("lift_clearance", 1.0) < 0.01:
                return "the tool was never carried: it stayed on the table in the fingers"
            return "the gripper never carried the tool on its own for 0.2 s"
        moved = metrics.get("puck_displacement", 0.0)
        if moved < MIN_PUCK_DISPLACEMENT:
            if metrics.get("catch_found") is False:
                return (f"no part of the tool can catch the puck: it moved {moved * 100:.0f} cm "
                        "(nothing at puck height faces the robot)")
            beyond = metrics.get("face_beyond_puck")
            if beyond is not None and beyond < self.layout.puck_radius:
                short = self.layout.puck_radius - beyond
                return (f"the tool never got behind the puck: its catching face stayed "
                        f"{short * 100:.0f} cm short of the puck's far side (out of reach)")
            return f"the tool never pulled the puck: it moved {moved * 100:.0f} cm"
        outside = radius - self.reach_radius
        return f"{where}, {outside * 100:.0f} cm outside the reach line"

    def _grasp_at_start(self) -> None:
        """The skill's grasp-and-lift (``start="tool_in_hand"``): 12 cm above the grasp."""
        skill = self.make_skill()
        skill.metrics = {"descent_blocked": False}
        skill._grasp_and_lift(skill.metrics)

    # ------------------------------------------------------------------ skill
    def make_skill(self):
        """The paper's keypoint controller for this task (:class:`PullSkill`)."""
        from toolanalogy_envs.skills.pull import PullSkill

        return PullSkill(self)
