"""ToolReach-v0: Spot steps on a platform placed between two obstacles to reach a high shelf."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import mujoco
import numpy as np

from toolanalogy_envs.spot import SpotToolEnv

__all__ = ["ReachLayout", "ReachRewardWeights", "ToolReachEnv"]


@dataclasses.dataclass(frozen=True)
class ReachLayout:
    """Geometry of the reach scene. World frame: floor z = 0; the shelf faces -x; Spot walks
    along the line y = 0 towards +x.

    Attributes:
        shelf_x: x of the shelf unit's front (its closed base and the board's front edge) [m].
        shelf_half_width: Half-width of the shelf unit along y [m].
        shelf_depth: Depth of the shelf unit along x [m].
        base_height: Height of the shelf's closed lower part, the stop the platform is pushed
            against [m].
        board_top: Height of the top of the high shelf board the target stands on [m].
        board_thickness: Board thickness [m].
        shelf_height: Height of the side and back panels [m].
        gap_width: Clear gap between the two obstacles [m], centred on y = 0.
        obstacle_depth: Obstacles' extent along x, in front of the shelf [m].
        obstacle_width: Each obstacle's extent along y [m].
        obstacle_height: Obstacles' height [m].
        target_radius: Radius of the target bottle [m].
        target_height: Height of the target bottle [m].
        target_mass: Mass of the target bottle [kg] (a full half-litre bottle).
        target_inset: Bottle axis behind the board's front edge [m].
        target_y_range: Full width of the uniform noise on the bottle's y [m].
        tool_gap: The platform starts with its far side this far in front of the obstacles [m].
        placement_range: Full width of the uniform noise on the platform's start x and y [m].
        yaw_range: Full width of the uniform noise on the platform's yaw [rad].
        push_speed: Top speed of the pusher's position target [m/s].
        push_accel: Acceleration and braking of the pusher's target [m/s^2]; it brakes as the
            platform's front nears the shelf (the paddle passes through fixtures, so it pushes
            until the platform meets a stop).
        push_force: Force limit of the pusher [N] (a person shoving a box along the floor).
        standoff: Spot's walk ends with its front feet this far in front of the shelf [m]
            (on the step box, 12 cm past its near edge).
        walk_from: Spot's walk (and its terrain scan) starts at this x [m].
        settle_time: Time Spot stands before the episode starts [s].
        success_distance: The grasp site must come this close to the bottle's centre [m].
        max_tilt: Spot counts as upright while its body z axis is within this angle of the
            vertical [rad].
        fallen_tilt: Beyond this body tilt [rad] Spot has fallen; the episode terminates.
    """

    shelf_x: float = 1.2
    shelf_half_width: float = 0.6
    shelf_depth: float = 0.4
    base_height: float = 0.45
    board_top: float = 1.45
    board_thickness: float = 0.03
    shelf_height: float = 1.9
    gap_width: float = 0.52
    obstacle_depth: float = 0.45
    obstacle_width: float = 0.30
    obstacle_height: float = 0.25
    target_radius: float = 0.035
    target_height: float = 0.20
    target_mass: float = 0.5
    target_inset: float = 0.07
    target_y_range: float = 0.05
    tool_gap: float = 0.06
    placement_range: float = 0.05
    yaw_range: float = 0.1
    push_speed: float = 0.5
    push_accel: float = 0.5
    push_force: float = 250.0
    standoff: float = 0.28
    walk_from: float = -0.1
    settle_time: float = 0.5
    success_distance: float = 0.05
    max_tilt: float = np.deg2rad(45.0)
    fallen_tilt: float = np.deg2rad(60.0)


@dataclasses.dataclass(frozen=True)
class ReachRewardWeights:
    """Weights of the dense reward terms (see :class:`ToolReachEnv`, Rewards)."""

    reach: float = 1.0  # per metre of grasp-site distance to the bottle's centre (negative term)
    upright: float = 0.1  # while Spot's body is within max_tilt of the vertical
    on_platform: float = 0.05  # per front foot touching the platform
    success: float = 5.0  # while the success test holds


_PUSHER_HALF = (0.025, 0.15, 0.05)  # [m] paddle half-sizes (x, y, z)
_PUSHER_Z = 0.07  # [m] paddle centre height: it pushes a platform low, near the floor
_PUSHER_KP = 3000.0  # [N/m]
_PUSHER_KV = 300.0  # [N s/m]
_PUSHER_PARK_Z = -0.3  # [m] the paddle retracts below the floor once the platform is placed
_PUSH_WARMUP = 0.3  # [s] the paddle gets going before stalls are detected
_PUSH_STALL_SPEED = 0.02  # [m/s] paddle speed below which the push has stalled
_PUSH_CREEP = 0.08  # [m/s] the slowest the paddle's target moves
_PUSH_TIMEOUT = 3.0  # [s] longest push


class ToolReachEnv(SpotToolEnv):
    """Spot with its arm steps on a platform to reach a bottle on a high shelf (ToolReach-v0).

    ## Description
    Menagerie's Spot with its arm (visual meshes dropped unless rendering) faces a shelf unit
    whose front is at x = 1.2 m: a closed base 45 cm high, a high board and side and back
    panels. A 20 cm tall, 0.5 kg bottle stands on the board, its centre 1.55 m above the floor:
    out of the arm's reach from the floor (the grasp site stops about 0.18 m short of it) but
    within reach once Spot's front feet stand about 16 cm or more higher. Two obstacles, 45 cm
    deep and 25 cm high, stand at the shelf's base with a 52 cm gap between them, so the only
    place to stand close to the shelf is the gap.

    Each episode starts with a placement phase. The platform (the tool) stands on the floor in
    front of the gap; a force-limited pusher (a paddle 30 cm wide, 2-12 cm above the floor,
    250 N at most, moving like a careful person's shove) slides it along +x into the gap until
    it meets the shelf's closed base. A platform wider than the gap jams against the obstacles'
    front faces and stays 45 cm short of the shelf; one too heavy to slide under 250 N (about
    30 kg at the step box's friction) stays where it was. The pusher then sinks below the floor.

    Then Spot is spawned on the platform, as in the paper (which had no walking controller in
    simulation; its skill walks Spot a set distance towards the shelf and lets Spot's onboard
    controller step onto what is in the way). A stepping controller
    (:meth:`SpotToolEnv.plan_step_up`) stands in for that walk along y = 0: with downward rays
    it finds the first raised surface, puts the front feet 12 cm past its near edge and walks
    them on along its top while it stays level, until they are 28 cm in front of the shelf
    (on the step box that is where they land). The rear feet stand one body length behind on
    whatever is under them; the body pitches to match, the legs come from mink IK, and Spot is
    spawned 5 mm above that stance. It settles for 0.5 s under its own joint position servos
    (Menagerie: kp 500 N m/rad, 1000 N m limits). From then on the physics decides: feet over a
    top narrower than the stance slide off it, a platform whose footprint does not carry the
    feet's load tips, a platform too low leaves the shoulder too low, and one stuck in front of
    the obstacles holds Spot too far from the shelf.

    The skill (:class:`~toolanalogy_envs.skills.reach.ReachSkill`) then reaches for the bottle
    with mink IK on the arm's six joints, through the arm's position servos, the jaws kept
    horizontal (an upright bottle is grasped from the side).

    Tool frame convention: the platform rests on the floor with its frame's z axis up; x is the
    push direction (towards the shelf). The env places it by its footprint (centred on the
    walking line, its far side ``tool_gap`` in front of the obstacles), so where the mesh has
    its origin does not matter. Any mesh in this convention works without code changes.

    ## Action Space
    ``Box(-1, 1, (7,), float32)``, one action per control step of 0.04 s (``frame_skip`` 20 x
    0.002 s):

    ====  ===================================================  ======================
    idx   meaning                                              scale
    ====  ===================================================  ======================
    0-5   arm joint targets (sh0, sh1, el0, el1, wr0, wr1)     0.05 rad per step
    6     gripper: -1 closes, +1 opens fully                   absolute command
    ====  ===================================================  ======================

    The legs are not actuated by the policy: they hold the stance the stepping controller chose.

    ## Observation Space
    ``obs_mode="state"``: ``Box(-inf, inf, (72,), float64)``:

    =======  ==========================================================  =======
    idx      meaning                                                     unit
    =======  ==========================================================  =======
    0-6      arm joint angles (sh0, sh1, el0, el1, wr0, wr1, f1x)       rad
    7-13     arm joint velocities                                        rad/s
    14-25    leg joint angles (fl, fr, hl, hr x hx, hy, kn)              rad
    26-28    body position                                               m
    29-32    body orientation quaternion (w, x, y, z)                    -
    33-35    body linear velocity (world frame)                          m/s
    36-38    body angular velocity (body frame)                          rad/s
    39-41    grasp site position                                         m
    42-44    platform (tool frame) position                              m
    45-48    platform orientation quaternion (w, x, y, z)                -
    49-51    ``grasp`` keypoint, world frame (near face centre)          m
    52-54    ``contact`` keypoint, world frame (top face centre)         m
    55-57    bottle centre position                                      m
    58-61    bottle orientation quaternion (w, x, y, z)                  -
    62-64    bottle centre minus grasp site                              m
    65-67    ``top`` keypoint, world frame (the ``contact`` keypoint if
             the tool has no ``top``)                                    m
    68-69    front feet (FL, FR) on the platform (touching it, not
             the floor)                                                  0/1
    70       body tilt from the vertical                                 rad
    71       platform tilt from the vertical                             rad
    =======  ==========================================================  =======

    ``obs_mode="pointcloud"``: ``Dict(state=<the above>, pointcloud=Box((n, 3), float32))``
    with n = ``pointcloud_size`` world-frame points [m] from the fixed ``overview`` camera.

    ## Rewards
    The reward is the sum of the terms in ``info["reward_terms"]`` (weights in
    :class:`ReachRewardWeights`):

    * ``reach``: ``-w * |bottle centre - grasp site|`` [m];
    * ``upright``: ``+w`` while the body tilt is at most 45 deg;
    * ``on_platform``: ``+w`` per front foot on the platform (touching it, not the floor);
    * ``success``: ``+w`` while the success test holds.

    ## Randomizations
    From ``self.np_random`` only, at every reset: the platform's start x and y, each uniform
    over 5 cm; its yaw, uniform over 0.1 rad (+-2.9 deg); the bottle's y, uniform over 5 cm.
    The platform's final pose comes from the push, Spot's stance from the platform.

    ## Success
    ``info["is_success"]`` is True when all of these hold, and never in an unstable episode:

    * the grasp site (between the open jaws) is within 5 cm of the bottle's centre
      (``grasp_distance``; the bottle's radius is 3.5 cm, so the jaws are around it);
    * Spot is upright: body z axis within 45 deg of the vertical (the 20 cm step pitches it
      about 19 deg; a step above about 42 cm pitches it beyond 45 deg);
    * Spot is on the platform: both front feet touch it and neither touches the floor;
    * the bottle still stands on the board (its centre above the board's top).

    ## Stand-in rules
    Spot's walking and its grasp are not simulated; these rules stand in for them, and each
    can decide an outcome:

    * Spot is spawned on the stance its stepping controller plans, as in the paper (which had
      no walking controller either), instead of walking there; from the spawn on, only physics
      acts (its joint servos, contacts, balance).
    * The stepping controller climbs steps of at most 0.30 m (``spot.MAX_STEP_HEIGHT``, the
      limit of Spot's stair controller in Boston Dynamics' specification): before a higher
      surface it stops with its front feet on the floor. Simulating whether Spot could climb
      it would need a locomotion controller.
    * Success is the gripper's grasp site within 5 cm of the bottle's centre, with the jaws
      around it, not a grasp: Menagerie's finger servo (kp 500 N m/rad, 1000 N m) closed on the
      bottle would squeeze it with kilonewtons and throw it off the shelf.
    * The platform is slid into place by a scripted, force-limited paddle (250 N, like a
      person's shove) instead of by Spot.

    ## Episode End
    Termination: the simulation became unstable (``info["unstable"]``) or Spot fell (body
    tilt above 60 deg, ``info["failed"]``). Truncation: the ``TimeLimit`` wrapper, 200 steps
    (8 s) for ``gym.make("ToolReach-v0")``. Success does not end the episode.

    ## Arguments
    ``gym.make("ToolReach-v0", tool=None, tool_mass=None, render_mode=None, obs_mode="state",
    width=320, height=240, pointcloud_size=1024, visual_meshes=None, frame_skip=None,
    start="default", tool_points=0, model_cache_size=8)``:

    * ``tool``: a :class:`~toolanalogy_envs.Tool`, a registered tool name, or a tool file path;
      None uses the source tool ``step_box``;
    * ``tool_mass``: override the platform's mass [kg] (inertia is rescaled);
    * ``render_mode``: None, ``"rgb_array"`` or ``"depth_array"`` (headless);
    * ``obs_mode``: ``"state"`` or ``"pointcloud"``;
    * ``width``, ``height``: render size [px]; ``pointcloud_size``: points per observation;
    * ``visual_meshes``: keep the robot's visual meshes (default: only when rendering);
    * ``frame_skip``: physics steps per control step (default 20);
    * ``start``: ``"default"`` only: every episode already starts with the platform placed and
      Spot on it;
    * ``tool_points``, ``model_cache_size``, and a distribution as ``tool`` (a list, a set name
      or a callable, drawn at each reset): as for ``ToolPull-v0`` (docs/rl.md).

    ## Version History
    * v0: initial release.
    """

    task_name: ClassVar[str] = "reach"
    source_tool: ClassVar[str] = "step_box"
    layout: ClassVar[ReachLayout] = ReachLayout()
    reward_weights: ClassVar[ReachRewardWeights] = ReachRewardWeights()
    render_camera: ClassVar[str] = "overview"
    pointcloud_camera: ClassVar[str] = "overview"

    # ------------------------------------------------------------------ building
    def _add_fixtures(self, spec: mujoco.MjSpec) -> None:
        lay = self.layout
        world = spec.worldbody
        wood, red = [0.62, 0.5, 0.38, 1.0], [0.75, 0.3, 0.22, 1.0]

        def block(name: str, lo: tuple[float, float, float], hi: tuple[float, float, float],
                  rgba: list[float]) -> None:
            lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
            world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=(hi_a - lo_a) / 2,
                           pos=(hi_a + lo_a) / 2, rgba=rgba, friction=[0.6, 0.005, 0.0001])

        x0, x1, hw = lay.shelf_x, lay.shelf_x + lay.shelf_depth, lay.shelf_half_width
        block("shelf_base", (x0, -hw, 0.0), (x1, hw, lay.base_height), wood)
        block("shelf_board", (x0, -hw, lay.board_top - lay.board_thickness),
              (x1, hw, lay.board_top), wood)
        block("shelf_back", (x1, -hw - 0.02, 0.0), (x1 + 0.02, hw + 0.02, lay.shelf_height), wood)
        block("shelf_left", (x0, hw, 0.0), (x1, hw + 0.02, lay.shelf_height), wood)
        block("shelf_right", (x0, -hw - 0.02, 0.0), (x1, -hw, lay.shelf_height), wood)
        g = lay.gap_width / 2
        block("obstacle_left", (x0 - lay.obstacle_depth, g, 0.0),
              (x0, g + lay.obstacle_width, lay.obstacle_height), red)
        block("obstacle_right", (x0 - lay.obstacle_depth, -g - lay.obstacle_width, 0.0),
              (x0, -g, lay.obstacle_height), red)

        bottle = world.add_body(name="target", pos=[x0 + lay.target_inset, 0.0,
                                                    lay.board_top + lay.target_height / 2])
        bottle.add_freejoint(name="target_free")
        bottle.add_geom(name="target", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                        size=[lay.target_radius, lay.target_height / 2, 0.0], mass=lay.target_mass,
                        rgba=[0.15, 0.35, 0.9, 1.0], friction=[0.6, 0.005, 0.0001])

        pusher = world.add_body(name="pusher", pos=[0.0, 0.0, 0.0], gravcomp=1.0)
        pusher.add_joint(name="pusher_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0],
                         range=[-5.0, 5.0])
        pusher.add_joint(name="pusher_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                         range=[-0.5, 0.1])
        pusher.add_geom(name="pusher", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(_PUSHER_HALF),
                        pos=[0.0, 0.0, _PUSHER_Z], mass=2.0, rgba=[0.3, 0.7, 0.3, 1.0],
                        friction=[0.2, 0.005, 0.0001])
        spec.add_exclude(bodyname1="world", bodyname2="pusher")
        for joint, force in (("pusher_x", lay.push_force), ("pusher_z", 2 * lay.push_force)):
            act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=_PUSHER_KP, kv=_PUSHER_KV)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-force, force]

        world.add_camera(name="overview", pos=[-0.9, -1.7, 2.0],
                         xyaxes=_look_at_xyaxes((-0.9, -1.7, 2.0), (0.9, 0.0, 0.5)), fovy=55)
        world.add_camera(name="side", pos=[0.75, -2.6, 1.0],
                         xyaxes=_look_at_xyaxes((0.75, -2.6, 1.0), (0.9, 0.0, 0.8)), fovy=50)

    def _cache_ids(self) -> None:
        super()._cache_ids()
        m = self.model
        self._target_body = m.body("target").id
        self._target_geom = m.geom("target").id
        joint = m.joint("target_free").id
        self._target_qadr, self._target_vadr = m.jnt_qposadr[joint], m.jnt_dofadr[joint]
        self._pusher_x_qadr = m.jnt_qposadr[m.joint("pusher_x").id]
        self._pusher_z_qadr = m.jnt_qposadr[m.joint("pusher_z").id]
        self._pusher_x_vadr = m.jnt_dofadr[m.joint("pusher_x").id]
        self._pusher_x_act = m.actuator("pusher_x").id
        self._pusher_z_act = m.actuator("pusher_z").id
        self._shoulder_body = m.body("arm_link_sh0").id
        self._floor_geoms = np.array([m.geom("floor").id])
        self._top_keypoint = "top" if "top" in self.tool.keypoints else "contact"
        self._tool_points = _hull_points(self.tool)
        self._target_start = np.zeros(3)
        self.placement: dict[str, float] = {}

    # ------------------------------------------------------------------ reset
    def _reset_task(self) -> None:
        lay, rng = self.layout, self.np_random
        dx, dy = rng.uniform(-lay.placement_range / 2, lay.placement_range / 2, size=2)
        yaw = float(rng.uniform(-lay.yaw_range / 2, lay.yaw_range / 2))
        target_y = float(rng.uniform(-lay.target_y_range / 2, lay.target_y_range / 2))

        q = self.data.qpos
        self._target_start = np.array([lay.shelf_x + lay.target_inset, target_y,
                                       lay.board_top + lay.target_height / 2])
        q[self._target_qadr:self._target_qadr + 3] = self._target_start
        q[self._target_qadr + 3:self._target_qadr + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[self._target_vadr:self._target_vadr + 6] = 0.0

        # The platform starts on the floor in front of the gap, its far side tool_gap short of
        # the obstacles; the pusher paddle starts just behind its near side.
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        xs = self._tool_points[:, :2] @ rot.T
        front = lay.shelf_x - lay.obstacle_depth - lay.tool_gap
        # Centred on the walking line by its footprint, wherever the mesh has its origin.
        middle = 0.5 * (xs[:, 1].max() + xs[:, 1].min())
        origin = np.array([front - xs[:, 0].max() + dx, dy - middle])
        self.place_tool(origin, yaw, 0.0)
        mujoco.mj_forward(self.model, self.data)
        behind = origin[0] + xs[:, 0].min() - 0.05
        start = self._near_face_x(behind, origin[0] + xs[:, 0].max()) - _PUSHER_HALF[0] - 0.01
        q[self._pusher_x_qadr], q[self._pusher_z_qadr] = start, 0.0
        self.data.ctrl[self._pusher_x_act], self.data.ctrl[self._pusher_z_act] = start, 0.0
        mujoco.mj_forward(self.model, self.data)
        with self.robot_parked():
            self._push(start)

        stance = self.plan_step_up(lay.walk_from, lay.shelf_x - lay.standoff, 0.0)
        self.placement = {"platform_x": float(self.data.xpos[self._tool_body][0]),
                          "platform_front_gap": self.platform_front_gap(),
                          "platform_tilt_placed": self.platform_tilt()}
        self.spawn(stance, settle=lay.settle_time)

    def _near_face_x(self, x_from: float, x_max: float) -> float:
        """x [m] of the platform's nearest surface across the paddle's face, seen by horizontal
        rays cast along +x from ``x_from`` (so the paddle starts touching close, not far behind
        an overhang); ``x_max`` if no ray hits the platform."""
        hits = [x_max]
        geom = np.array([-1], dtype=np.int32)
        tool = set(self.tool_geom_ids.tolist())
        hy, hz = _PUSHER_HALF[1], _PUSHER_HALF[2]
        for y in np.arange(-hy, hy + 1e-9, 0.01):  # 1 cm apart: a thin post is not missed
            for z in np.linspace(_PUSHER_Z - hz, _PUSHER_Z + hz, 3):
                dist = mujoco.mj_ray(self.model, self.data, np.array([x_from, y, z]),
                                     np.array([1.0, 0.0, 0.0]), None, 1, -1, geom)
                if dist >= 0 and int(geom[0]) in tool:
                    hits.append(x_from + dist)
        return float(min(hits))

    def _push(self, start: float) -> None:
        """Slide the platform along +x with the force-limited paddle, then sink the paddle.

        The paddle's position target moves like a careful person's shove: it speeds up at
        ``push_accel`` to ``push_speed`` and slows down as the platform's front nears the shelf,
        down to a creep of ``_PUSH_CREEP``. The push ends when the paddle stalls against its force
        limit (the shelf's base or the obstacles stopped the platform) or after ``_PUSH_TIMEOUT``.
        """
        lay, d, dt = self.layout, self.data, self.model.opt.timestep
        target, speed, t = start, 0.0, 0.0
        while t < _PUSH_TIMEOUT:
            remaining = max(self.platform_front_gap(), 0.0)
            braking = np.sqrt(2.0 * lay.push_accel * remaining) + _PUSH_CREEP
            speed = min(speed + lay.push_accel * dt, lay.push_speed, braking)
            target += speed * dt
            d.ctrl[self._pusher_x_act] = target
            if not self.physics_step(1):
                return
            t += dt
            saturated = d.actuator_force[self._pusher_x_act] > 0.95 * lay.push_force
            if t > _PUSH_WARMUP and saturated and d.qvel[self._pusher_x_vadr] < _PUSH_STALL_SPEED:
                break  # the paddle has stalled at its force limit: something stopped the platform
        self.physics_step(int(0.1 / dt))  # let the platform come to rest against what stopped it
        d.ctrl[self._pusher_x_act] = d.qpos[self._pusher_x_qadr] - 0.03  # back off, then sink
        self.physics_step(int(0.05 / dt))
        d.ctrl[self._pusher_z_act] = _PUSHER_PARK_Z
        self.physics_step(int(0.15 / dt))

    # ------------------------------------------------------------------ task state
    def target_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Bottle centre position (3,) [m] and orientation quaternion (4,) (w, x, y, z)."""
        q = self.data.qpos
        return (q[self._target_qadr:self._target_qadr + 3].copy(),
                q[self._target_qadr + 3:self._target_qadr + 7].copy())

    def front_feet_on_platform(self) -> np.ndarray:
        """Per front foot (2,) bool, FL FR: standing on the platform, i.e. touching it and not
        the floor (a foot on the floor that grazes the platform's side does not count)."""
        return self.memo("front_feet_on_platform", self._front_feet_on_platform).copy()

    def _front_feet_on_platform(self) -> np.ndarray:
        on_tool, on_floor = self.foot_contacts_with(self.tool_geom_ids, self._floor_geoms)
        return on_tool[:2] & ~on_floor[:2]

    def platform_tilt(self) -> float:
        """Angle [rad] between the platform's z axis and the world vertical."""
        return float(np.arccos(min(max(float(self.data.xmat[self._tool_body, 8]), -1.0), 1.0)))

    def platform_front_gap(self) -> float:
        """How far [m] the platform's foremost point stays in front of the shelf's front."""
        body = self._tool_body
        # The first row of the platform's rotation, read in place (the push asks every step).
        front = np.max(self._tool_points @ self.data.xmat[body, :3] + self.data.xpos[body, 0])
        return float(self.layout.shelf_x - front)

    def _task_obs_parts(self) -> list:
        pos, quat = self.target_pose()
        grasp, _ = self.grasp_pose()
        top = self._keypoints_world_array()[self._kp_names.index(self._top_keypoint)]
        feet = self.front_feet_on_platform().astype(float)
        return [pos, quat, pos - grasp, top, feet, (self.body_tilt(), self.platform_tilt())]

    def _evaluate(self) -> dict[str, Any]:
        lay = self.layout
        target, _ = self.target_pose()
        grasp, _ = self.grasp_pose()
        to_target = target - grasp
        distance = float(np.sqrt(to_target @ to_target))  # np.linalg.norm's formula, cheaper
        tilt = self.body_tilt()
        front_on_tool = self.front_feet_on_platform()
        feet_z = self.data.geom_xpos[self.foot_geom_ids[:2], 2] - 0.036
        upright = tilt <= lay.max_tilt
        on_shelf = target[2] > lay.board_top
        shoulder = self.data.xpos[self._shoulder_body]
        moved = target - self._target_start
        out = {
            "is_success": bool(distance <= lay.success_distance and upright
                               and front_on_tool.all() and on_shelf),
            "grasp_distance": distance,  # [m] grasp site to bottle centre
            "body_tilt": tilt,  # [rad]
            "upright": bool(upright),
            "front_feet_on_platform": int(front_on_tool.sum()),
            "front_feet_height": float(feet_z[0] + feet_z[1]) / 2.0,  # [m] soles of FL, FR
            "body_height": float(self.data.xpos[self._body][2]),  # [m]
            "shoulder_height": float(shoulder[2]),  # [m]
            "platform_tilt": self.platform_tilt(),  # [rad]
            "platform_front_gap": self.platform_front_gap(),  # [m] short of the shelf front
            "target_on_shelf": bool(on_shelf),
            "target_displacement": float(np.sqrt(moved @ moved)),  # [m]
            "failed": bool(tilt > lay.fallen_tilt),
        }
        out.update(self.placement)
        out.update(self.robot_summary())
        return out

    def _reward_terms(self, evaluation: dict[str, Any]) -> dict[str, float]:
        w = self.reward_weights
        return {
            "reach": -w.reach * float(evaluation["grasp_distance"]),
            "upright": w.upright if evaluation["upright"] else 0.0,
            "on_platform": w.on_platform * float(evaluation["front_feet_on_platform"]),
            "success": w.success if evaluation["is_success"] else 0.0,
        }

    def _explain(self, metrics: dict[str, Any], success: bool) -> str:
        lay = self.layout
        distance = metrics.get("grasp_distance", float("nan"))
        if success:
            return (f"the gripper reached within {distance * 100:.0f} cm of the bottle from the "
                    "platform")
        if metrics.get("failed"):
            return f"Spot fell (body tilted {np.degrees(metrics.get('body_tilt', 0.0)):.0f} deg)"
        gap = metrics.get("platform_front_gap", 0.0)
        if gap > 0.2:
            return (f"the platform stuck {gap * 100:.0f} cm in front of the shelf (too wide for "
                    "the gap?)")
        if metrics.get("front_feet_on_platform", 0) < 2:
            feet = metrics.get("front_feet_on_platform", 0)
            return f"{feet} of Spot's front feet stood on the platform"
        if not metrics.get("upright", True):
            return f"Spot tilted {np.degrees(metrics.get('body_tilt', 0.0)):.0f} deg, beyond 45"
        if not metrics.get("target_on_shelf", True):
            return "the bottle was knocked off the shelf"
        return (f"the gripper stopped {distance * 100:.0f} cm from the bottle "
                f"(success needs {lay.success_distance * 100:.0f} cm; the platform lifts the "
                f"front feet {metrics.get('front_feet_height', 0.0) * 100:.0f} cm)")

    # ------------------------------------------------------------------ skill
    def make_skill(self):
        """The reaching controller for this task (:class:`ReachSkill`)."""
        from toolanalogy_envs.skills.reach import ReachSkill

        return ReachSkill(self)


def _hull_points(tool) -> np.ndarray:
    """Vertices (n, 3) [m] of the tool mesh's convex hull, in the tool frame (read only)."""
    return tool.hull_vertices()


def _look_at_xyaxes(eye: tuple[float, float, float], target: tuple[float, float, float]) -> list:
    """MuJoCo camera ``xyaxes`` (6,) for a camera at ``eye`` looking at ``target``, z up."""
    forward = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return [*right, *up]
