"""ToolScoop-v0: scoop candies out of a bowl with a hand-held tool (Franka Panda)."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, ClassVar

import mujoco
import numpy as np

from toolanalogy_envs.base import as_slice
from toolanalogy_envs.panda import PandaToolEnv
from toolanalogy_envs.scene import TOOL_BODY

__all__ = ["ScoopLayout", "ScoopRewardWeights", "ToolScoopEnv", "settled_candy_offsets"]

_IMPRATIO = 20.0  # frictional-to-normal impedance ratio (elliptic cones)
_RESTING_SPEED = 0.05  # [m/s] a candy slower than this relative to the tool rests on it


@dataclasses.dataclass(frozen=True)
class ScoopLayout:
    """Geometry of the scoop scene; all positions in the world frame, table top at z = 0.

    The bowl is a static body built from convex pieces, a flat floor and ``wall_segments``
    flat wall slabs leaning outwards, so candies sit inside it (a single convex hull would
    fill it).
    """

    bowl_xy: tuple[float, float] = (0.55, 0.0)  # [m] nominal bowl centre
    floor_radius: float = 0.032  # [m] radius of the flat floor
    floor_thickness: float = 0.008  # [m]
    rim_radius: float = 0.08  # [m] inner radius at the rim
    rim_height: float = 0.07  # [m] rim height above the table top
    wall_thickness: float = 0.006  # [m]
    wall_segments: int = 16  # wall slabs around the circumference
    bowl_friction: float = 0.6  # sliding friction of the bowl (glazed ceramic on candy)
    candy_count: int = 28  # number of candies (see ToolScoopEnv, "Why these numbers")
    candy_radius: float = 0.007  # [m] 1.4 cm hard candies
    candy_mass: float = 0.002  # [kg] 2 g (sugar glass, ~1.4 g/cm^3)
    candy_friction: float = 0.6  # sliding friction coefficient of a candy
    candy_rolling_damping: float = 5e-7  # [N m s/rad] on each candy's rotational DOFs
    tool_xy: tuple[float, float] = (0.42, -0.22)  # [m] nominal place of the tool: x of its
    # near end (the point nearest the robot), y of its grasp keypoint, whatever its mesh's
    # origin (the source spoon's origin, the end of its handle, lands there)
    tool_yaw: float = 0.0  # [rad] nominal tool yaw: the head points away from the robot
    tool_yaw_range: float = 0.2  # [rad] full width of the uniform yaw noise
    placement_range: float = 0.05  # [m] full width of the uniform x and y placement noise
    success_margin: float = 0.02  # [m] a candy's bottom must be this far above the rim


@dataclasses.dataclass(frozen=True)
class ScoopRewardWeights:
    """Weights of the dense reward terms (each term is reported in ``info["reward_terms"]``)."""

    reach: float = 1.0  # per metre of TCP distance to the grasp keypoint (negative term)
    grasp: float = 0.5  # while both fingers touch the tool
    carry: float = 1.0  # per metre of horizontal contact-keypoint distance to the bowl, held
    lifted: float = 0.5  # per candy on the tool above the rim (at most 5 counted)
    spilled: float = 0.1  # per candy out of the bowl (negative term)
    success: float = 5.0  # once the success condition holds


def _bowl_pieces(layout: ScoopLayout) -> list[dict[str, Any]]:
    """The bowl's convex pieces as MuJoCo geom kwargs, in the bowl frame (floor centre at 0)."""
    floor_size = [layout.floor_radius + layout.wall_thickness, layout.floor_thickness / 2, 0.0]
    pieces = [dict(name="bowl_floor", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=floor_size,
                   pos=[0.0, 0.0, layout.floor_thickness / 2], quat=[1.0, 0.0, 0.0, 0.0])]
    dr = layout.rim_radius - layout.floor_radius
    dz = layout.rim_height - layout.floor_thickness
    slant, tilt = float(np.hypot(dr, dz)), float(np.arctan2(dr, dz))
    n = layout.wall_segments
    # Size each slab for the rim, where the circumference is largest, with a 8 % overlap so
    # neighbouring slabs leave no slot a candy could slip through.
    half_width = layout.rim_radius * np.tan(np.pi / n) * 1.08 + layout.wall_thickness / 2
    normal = np.array([np.cos(tilt), 0.0, -np.sin(tilt)])  # outward wall normal at phi = 0
    mid = np.array([(layout.floor_radius + layout.rim_radius) / 2, 0.0,
                    (layout.floor_thickness + layout.rim_height) / 2])
    mid = mid + normal * layout.wall_thickness / 2  # inner face on the cone
    for k in range(n):
        phi = 2 * np.pi * k / n
        q_tilt, q_yaw, quat = np.empty(4), np.empty(4), np.empty(4)
        mujoco.mju_axisAngle2Quat(q_tilt, np.array([0.0, 1.0, 0.0]), tilt)
        mujoco.mju_axisAngle2Quat(q_yaw, np.array([0.0, 0.0, 1.0]), phi)
        mujoco.mju_mulQuat(quat, q_yaw, q_tilt)
        pieces.append(dict(name=f"bowl_wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                           size=[layout.wall_thickness / 2, half_width, slant / 2],
                           pos=[mid[0] * np.cos(phi), mid[0] * np.sin(phi), mid[2]],
                           quat=quat.tolist()))
    return pieces


def _set_solver_options(opt: mujoco.MjOption) -> None:
    """The scene's solver settings (see ToolScoopEnv, "Why these numbers")."""
    # Sleeping islands: the resting pile has no contacts until something awake touches it.
    opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    # A pinch grasp holds by friction: elliptic cones with stiff friction (impratio 20) keep
    # the tool from creeping in the fingers (at impratio 2 the spoon turns 0.3 rad in the hand
    # during a scoop and drops its candies; at 20 it turns under 0.2 rad).
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = _IMPRATIO
    # implicitfast skips the Coriolis derivatives that "implicit" computes for every free
    # body (each candy) and still integrates joint damping implicitly.
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def _add_bowl(body: mujoco.MjsBody, layout: ScoopLayout) -> None:
    for piece in _bowl_pieces(layout):
        body.add_geom(**piece, rgba=[0.92, 0.92, 0.96, 1.0],
                      friction=[layout.bowl_friction, 0.005, 0.0001])


def _add_candy(spec: mujoco.MjSpec, index: int, pos: np.ndarray, layout: ScoopLayout,
               asleep: bool) -> None:
    body = spec.worldbody.add_body(name=f"candy{index}", pos=[float(v) for v in pos])
    if asleep:
        body.sleep = mujoco.mjtSleepPolicy.mjSLEEP_INIT
    body.add_freejoint(name=f"candy{index}_free")
    hue = (0.85, 0.15, 0.25, 1.0) if index % 3 == 0 else (
        (0.95, 0.75, 0.1, 1.0) if index % 3 == 1 else (0.2, 0.55, 0.9, 1.0))
    body.add_geom(name=f"candy{index}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                  size=[layout.candy_radius, 0.0, 0.0], mass=layout.candy_mass, rgba=list(hue),
                  friction=[layout.candy_friction, 0.005, 0.0001])


@functools.lru_cache(maxsize=8)
def settled_candy_offsets(layout: ScoopLayout, timestep: float) -> np.ndarray:
    """Resting positions (n, 3) [m] of the candies in the bowl frame, simulated once per process.

    Args:
        layout: The scene layout (bowl and candy dimensions).
        timestep: Physics timestep [s] of the env.

    The candies are dropped in rings above the floor into a model of the bowl alone, with
    temporary joint damping that bleeds off their rolling, and simulated until they rest. The
    env starts every episode from this pile (translated with the bowl), asleep, so no reset
    pays for settling and the pile costs nothing until the tool touches it. The result is
    deterministic (the drop positions' jitter comes from a fixed-seed Generator).
    """
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    _set_solver_options(spec.option)
    spec.option.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    _add_bowl(spec.worldbody.add_body(name="bowl"), layout)
    r = layout.candy_radius
    ring = max(1, int(2 * np.pi * (layout.floor_radius - 1.5 * r) / (2.3 * r)))
    per_layer = ring + 1
    jitter = np.random.default_rng(0).uniform(-0.3 * r, 0.3 * r, size=(layout.candy_count, 2))
    for i in range(layout.candy_count):
        layer, k = divmod(i, per_layer)
        if k == 0:  # the middle of each layer, offset so the layers do not stack as a tower
            xy = 0.8 * r * np.array([np.cos(2.1 * layer), np.sin(2.1 * layer)])
        else:
            angle = 2 * np.pi * (k - 1) / ring + 0.5 * layer
            xy = (layout.floor_radius - 1.5 * r) * np.array([np.cos(angle), np.sin(angle)])
        xy = xy + jitter[i]
        z = layout.floor_thickness + r + 0.001 + layer * 2.2 * r
        _add_candy(spec, i, np.array([xy[0], xy[1], z]), layout, asleep=False)
    model = spec.compile()
    # Settling only: heavy damping on every candy DOF bleeds off bouncing and rolling.
    model.dof_damping[:] = 0.004  # [N s/m] (a 2 g candy: 0.5 s time constant)
    data = mujoco.MjData(model)
    for _ in range(int(round(2.0 / timestep))):
        mujoco.mj_step(model, data)
    model.dof_damping[:] = 0.0
    for vadr in range(0, model.nv, 6):
        model.dof_damping[vadr + 3:vadr + 6] = layout.candy_rolling_damping
    data.qvel[:] = 0.0
    for _ in range(int(round(0.5 / timestep))):  # rest without the settling damping
        mujoco.mj_step(model, data)
    offsets = data.qpos.reshape(-1, 7)[:, :3].copy()
    offsets.setflags(write=False)
    return offsets


class ToolScoopEnv(PandaToolEnv):
    """Scoop candies out of a bowl with a tool held by a Franka Panda.

    ## Description
    A Panda stands at a table (its base at the origin, the table top at z = 0). On the table
    are a bowl of candies and, to the robot's right of it, the tool, lying in its rest pose
    with its working end pointing away from the robot. The task is to pick the tool up and
    lift candies out of the bowl with it. The source tool is ``wooden_spoon``; any
    :class:`~toolanalogy_envs.Tool` (a Tool, a registered name or a mesh path) can be passed
    as ``tool=``. The keypoint skill (:class:`~toolanalogy_envs.skills.scoop.ScoopSkill`)
    grasps ``grasp``, carries the tool over the bowl, points ``contact`` down, dips into the
    pile and lifts while turning the tool level.

    The outcome comes from the physics only: the Menagerie Panda's actuator force limits
    (87 N m on joints 1-4, 12 N m on the wrist joints 5-7, 100 N on the gripper), its 8 cm
    gripper opening, friction and contacts between fingers, tool, candies and bowl.

    The bowl is static and hollow: a floor of radius 3.2 cm and 16 flat wall slabs leaning
    out to an inner rim radius of 8 cm at a height of 7 cm (each piece a convex MuJoCo box
    or cylinder). It holds 28 rigid candy spheres of radius 7 mm and 2 g each.

    ## Why these numbers (simulation cost)
    Awake candies dominate the step cost: with the pile stirred (about 80-100 contacts) a
    step costs 0.5-0.9 ms on a busy 2-core machine, the robot and the held tool alone about
    0.07 ms. The choices that keep that purposeful:

    * 28 candies on a 3.2 cm floor: enough for a pile more than one layer deep under the
      dipping head wherever the randomised entry point falls (the spoon lifts 4-7 of them);
      fewer candies spread into a single layer the head slides through.
    * Plain spheres with condim 3: sphere-sphere and sphere-box contacts have analytic
      colliders, and no torsional or rolling friction rows. Rolling resistance (real candies
      are not perfect spheres) is a small damping on the candies' rotational DOFs instead
      (``candy_rolling_damping``), which costs nothing in the solver and lets a stirred pile
      come to rest and fall asleep again.
    * The pile is settled once per process (:func:`settled_candy_offsets`) and every episode
      starts from it with the candies asleep (MuJoCo's sleeping islands): until the tool
      touches them they have no contacts, so grasping and carrying cost what the robot costs.
    * Elliptic friction cones with ``impratio`` 20 hold the pinch grasp (at 2 the spoon turns
      0.3 rad in the fingers during a scoop and loses its candies); no noslip pass.
      ``implicitfast`` integration skips the Coriolis derivatives that ``implicit`` computes
      for every free candy. The timestep is the base's 2 ms.

    ## Action Space
    See :class:`~toolanalogy_envs.panda.PandaToolEnv`: TCP translation (3) and rotation (3)
    deltas and a gripper command, every 0.04 s.

    ## Observation Space
    ``obs_mode="state"``: a flat float64 vector, in this order:

    =====================  ====  ==========================================================
    part                   size  meaning
    =====================  ====  ==========================================================
    proprioception         22    arm angles [rad], velocities [rad/s], grip width [m],
                                 TCP position [m] and quaternion
    tool pose              7     tool frame position [m], quaternion (w, x, y, z)
    grasp keypoint         3     world position [m]
    contact keypoint       3     world position [m]
    bowl position          3     bowl floor centre [m]
    mean candy offset      3     mean candy position minus the bowl position [m]
    candies above rim      1     fraction of candies whose bottom is above the rim
    candies on tool        1     fraction of candies touching the tool
    highest candy          1     highest candy bottom above the rim [m] (negative: below)
    candies scooped        1     fraction of candies meeting the success condition
    =====================  ====  ==========================================================

    ``obs_mode="pointcloud"``: ``{"state": <above>, "pointcloud": (n, 3) float32 [m]}``.

    ## Rewards
    The sum of the terms in ``info["reward_terms"]`` (weights in
    :class:`ScoopRewardWeights`): ``reach`` (minus the TCP's distance to the grasp keypoint),
    ``grasp`` (both fingers on the tool), ``carry`` (minus the contact keypoint's horizontal
    distance to the bowl while grasped), ``lifted`` (candies on the tool above the rim, at
    most 5), ``spilled`` (minus candies out of the bowl) and ``success``.

    ## Randomizations
    From ``np_random`` at reset: the bowl and the tool each move uniformly over a 5 cm square
    around their nominal positions; the tool's yaw varies uniformly over 0.2 rad. The tool is
    placed by its near end (x, the point nearest the robot) and its ``grasp`` keypoint (y),
    nominally at ``ScoopLayout.tool_xy``, so where its mesh has its origin does not matter.

    ## Success
    ``info["is_success"]`` holds when at least one candy meets all of:

    * its bottom is at least 2 cm (``success_margin``) above the bowl's rim;
    * it touches a tool geom;
    * it touches no robot geom (a candy pinched by the fingers does not count);
    * it moves with the tool (relative speed under 5 cm/s): it rests on the tool.

    A candy thrown out of the bowl lies on the table, below the rim, and cannot count. Never
    true in an unstable episode.

    ## Stand-in rules
    * A candy held 2 cm above the rim on the tool stands in for carrying it out of the bowl;
      the carry itself is not simulated.

    Whether a candy rests on the tool, touches the robot or moves with the tool is read from
    the contacts and velocities of the physics.

    ## Episode End
    Truncation only, by ``max_episode_steps`` (250 control steps, 10 s). Termination when the
    simulation becomes unstable (``info["unstable"] = True``).

    ## Arguments
    ``tool`` (Tool | str | None | a distribution), ``tool_mass`` [kg] override,
    ``render_mode`` (``"rgb_array"``, ``"depth_array"``), ``obs_mode`` (``"state"``,
    ``"pointcloud"``), ``width``, ``height``, ``pointcloud_size``, ``visual_meshes``,
    ``frame_skip``, ``start`` (``"default"`` or ``"tool_in_hand"``), ``tool_points``,
    ``model_cache_size``: as for ``ToolPull-v0``.

    ## Version History
    * v0: initial version.
    """

    task_name: ClassVar[str] = "scoop"
    source_tool: ClassVar[str] = "wooden_spoon"
    layout: ClassVar[ScoopLayout] = ScoopLayout()
    reward_weights: ClassVar[ScoopRewardWeights] = ScoopRewardWeights()
    # [m] torsional friction of tool contacts, about a finger pad's contact patch (as in the
    # pull task): the pinch grasp must resist the scoop's moment about the finger axis.
    tool_torsional_friction: ClassVar[float] = 0.02

    # ------------------------------------------------------------------ building
    def _build_spec(self, visual: bool) -> mujoco.MjSpec:
        spec = super()._build_spec(visual)
        # The model's default configuration (qpos0) is where MuJoCo puts the candies to sleep;
        # leave the tool there at its nominal rest pose, clear of the bowl, so that no tool
        # (however long) overlaps the pile and keeps it awake.
        lay = self.layout
        hull = self.tool.hull_vertices()
        c, s = np.cos(lay.tool_yaw), np.sin(lay.tool_yaw)
        near_x = float(np.min(hull[:, 0] * c - hull[:, 1] * s))
        grasp = self.tool.keypoints["grasp"]
        spec.body(TOOL_BODY).pos = [lay.tool_xy[0] - near_x,
                                    lay.tool_xy[1] - (s * grasp[0] + c * grasp[1]),
                                    self.tool.rest_height()]
        half = 0.5 * lay.tool_yaw
        spec.body(TOOL_BODY).quat = [float(np.cos(half)), 0.0, 0.0, float(np.sin(half))]
        return spec

    def _add_fixtures(self, spec: mujoco.MjSpec) -> None:
        lay = self.layout
        _set_solver_options(spec.option)
        origin = np.array([lay.bowl_xy[0], lay.bowl_xy[1], 0.0])
        _add_bowl(spec.worldbody.add_body(name="bowl", pos=origin.tolist()), lay)
        offsets = settled_candy_offsets(lay, float(spec.option.timestep))
        for i, offset in enumerate(offsets):
            _add_candy(spec, i, origin + offset, lay, asleep=True)

    def _cache_ids(self) -> None:
        super()._cache_ids()
        m = self.model
        lay = self.layout
        self._bowl_body = m.body("bowl").id
        self._bowl_nominal = m.body_pos[self._bowl_body].copy()
        self._candy_offsets = settled_candy_offsets(lay, float(m.opt.timestep))
        joints = [m.joint(f"candy{i}_free").id for i in range(lay.candy_count)]
        self._candy_qadr = np.array([m.jnt_qposadr[j] for j in joints])
        self._candy_vadr = np.array([m.jnt_dofadr[j] for j in joints])
        self._candy_body = np.array([m.body(f"candy{i}").id for i in range(lay.candy_count)])
        self._candy_rows = as_slice(self._candy_body)  # a view of xpos when contiguous
        self.candy_geom_ids = np.array([m.geom(f"candy{i}").id for i in range(lay.candy_count)])
        self.bowl_geom_ids = np.array([g for g in range(m.ngeom)
                                       if m.geom_bodyid[g] == self._bowl_body])
        self._candy_of_geom = np.full(m.ngeom, -1, dtype=np.int64)
        self._candy_of_geom[self.candy_geom_ids] = np.arange(lay.candy_count)
        self._is_tool_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_tool_geom[self.tool_geom_ids] = True
        self._is_robot_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_robot_geom[self.robot_geom_ids] = True
        self._is_finger_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_finger_geom[self.finger_geom_ids] = True
        self._bowl_pos = self._bowl_nominal.copy()
        self._pile_cache: tuple[bytes, np.ndarray, tuple] | None = None
        # Rolling resistance: real candies are not perfect spheres and stop rolling; ideal
        # spheres oscillate in a bowl for seconds and keep the pile awake. Damping on the
        # candies' rotational DOFs models a rolling-resistance coefficient of about 0.005.
        for vadr in self._candy_vadr:
            m.dof_damping[vadr + 3:vadr + 6] = lay.candy_rolling_damping

    # ------------------------------------------------------------------ reset
    def _reset_task(self) -> None:
        lay = self.layout
        rng = self.np_random
        half = lay.placement_range / 2
        bowl = self._bowl_nominal + np.array([*rng.uniform(-half, half, size=2), 0.0])
        tool_xy = np.asarray(lay.tool_xy) + rng.uniform(-half, half, size=2)
        yaw = lay.tool_yaw + rng.uniform(-lay.tool_yaw_range / 2, lay.tool_yaw_range / 2)
        # The bowl is static, so it moves through the model; the candies' default pose
        # (qpos0) moves with it, and a second mj_resetData puts them to sleep there, exactly
        # settled. Both are rewritten on every reset, so episodes do not depend on history.
        self.model.body_pos[self._bowl_body] = bowl
        for qadr, offset in zip(self._candy_qadr, self._candy_offsets, strict=True):
            self.model.qpos0[qadr:qadr + 3] = bowl + offset
            self.model.qpos0[qadr + 3:qadr + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_resetData(self.model, self.data)
        self._reset_robot()
        self._bowl_pos = bowl
        self._pile_cache = None  # the bowl moved: the same positions mean another pile
        self.place_tool(tool_xy, float(yaw), 0.0, anchor=self.near_end_anchor(float(yaw)))

    # ------------------------------------------------------------------ queries
    @property
    def bowl_position(self) -> np.ndarray:
        """Bowl floor centre (3,) [m] on the table top (z = 0)."""
        return self._bowl_pos.copy()

    @property
    def rim_height(self) -> float:
        """Height of the bowl's rim above the table top [m]."""
        return float(self._bowl_pos[2] + self.layout.rim_height)

    def candy_positions(self) -> np.ndarray:
        """Candy centres (n, 3) [m] in the world."""
        return self.data.xpos[self._candy_body].copy()

    def _contact_pairs(self) -> np.ndarray:
        ncon = self.data.ncon
        if ncon == 0:
            return np.zeros((0, 2), dtype=np.int64)
        return np.asarray(self.data.contact.geom[:ncon], dtype=np.int64)

    def tool_touches_candy(self) -> bool:
        """True when any tool geom touches any candy."""
        pairs = self._contact_pairs()
        if len(pairs) == 0:
            return False
        a, b = pairs[:, 0], pairs[:, 1]
        hit = ((self._candy_of_geom[a] >= 0) & self._is_tool_geom[b]) | (
            (self._candy_of_geom[b] >= 0) & self._is_tool_geom[a])
        return bool(hit.any())

    def _candy_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Per candy: touches the tool (n,) bool, touches the robot (n,) bool."""
        n = self.layout.candy_count
        on_tool = np.zeros(n, dtype=bool)
        on_robot = np.zeros(n, dtype=bool)
        pairs = self._contact_pairs()
        if len(pairs):
            for first, second in ((0, 1), (1, 0)):
                candy = self._candy_of_geom[pairs[:, first]]
                sel = candy >= 0
                if sel.any():
                    other = pairs[sel, second]
                    on_tool[candy[sel][self._is_tool_geom[other]]] = True
                    on_robot[candy[sel][self._is_robot_geom[other]]] = True
        return on_tool, on_robot

    def _grasped(self) -> bool:
        pairs = self._contact_pairs()
        if len(pairs) == 0:
            return False
        m = self.model
        touching = set()
        for first, second in ((0, 1), (1, 0)):
            sel = self._is_tool_geom[pairs[:, first]] & self._is_finger_geom[pairs[:, second]]
            touching.update(m.geom_bodyid[pairs[sel, second]].tolist())
        return len(touching) == 2

    # ------------------------------------------------------------------ task API
    def _evaluate(self) -> dict[str, Any]:
        return dict(self._current_evaluation())

    def _current_evaluation(self) -> dict[str, Any]:
        """The evaluation of this state, kept for the state by :meth:`memo` (read it, do not
        keep or change it): step() and the observation both ask for it."""
        return self.memo("evaluation", self._compute_evaluation)

    def _compute_evaluation(self) -> dict[str, Any]:
        lay = self.layout
        d = self.data
        pos = d.xpos[self._candy_rows]  # (n, 3), read only
        bottom_above_rim, pile = self._pile_metrics(pos)
        on_tool, on_robot = self._candy_contacts()
        n_on_tool = int(np.count_nonzero(on_tool))
        n_scooped = 0
        if n_on_tool:  # nothing on the tool (most steps): nothing is scooped
            scooped = (bottom_above_rim >= lay.success_margin) & on_tool & ~on_robot
            if scooped.any():  # rests on the tool: moves with the tool point under it
                idx = np.flatnonzero(scooped)
                tool_origin, tool_rot = self.tool_pose()
                tq = self._tool_vadr
                omega = tool_rot @ d.qvel[tq + 3:tq + 6]
                tool_vel = d.qvel[tq:tq + 3] + np.cross(omega, pos[idx] - tool_origin)
                candy_vel = d.qvel[self._candy_vadr[idx, None] + np.arange(3)]
                moving = np.linalg.norm(candy_vel - tool_vel, axis=1) >= _RESTING_SPEED
                scooped[idx[moving]] = False
            n_scooped = int(np.count_nonzero(scooped))
        n = lay.candy_count
        return {
            "is_success": n_scooped > 0,
            "candies_scooped": n_scooped,
            "candies_on_tool": n_on_tool,
            "candies_above_rim": pile[0],
            "candies_in_gripper": int(np.count_nonzero(on_robot)),
            "candies_spilled": pile[1],
            "highest_candy_above_rim": pile[2],
            "mean_candy_offset": pile[3],
            "_fractions": (pile[0] / n, n_on_tool / n, n_scooped / n),
        }

    def _pile_metrics(self, pos: np.ndarray) -> tuple[np.ndarray, tuple]:
        """What the candies' positions ``pos`` (n, 3) [m] alone decide: each candy's bottom
        height over the rim (n,) [m], and (candies above the rim, candies spilled, the highest
        bottom over the rim [m], the mean candy offset from the bowl (3,) [m]).

        Cached on the positions' bytes: while the pile rests (its candies asleep, most of an
        episode) the positions do not change, and neither does anything computed from them.
        """
        key = pos.tobytes()
        cached = self._pile_cache
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        lay = self.layout
        rim = self.rim_height
        bottom_above_rim = pos[:, 2] - (lay.candy_radius + rim)
        offset = pos[:, :2] - self._bowl_pos[:2]
        outside = np.einsum("ij,ij->i", offset, offset) > (lay.rim_radius + lay.wall_thickness) ** 2
        spilled = outside & (pos[:, 2] < rim)
        pile = (
            int(np.count_nonzero(bottom_above_rim > 0)),
            int(np.count_nonzero(spilled)),
            float(bottom_above_rim.max()),
            np.add.reduce(pos, axis=0) / lay.candy_count - self._bowl_pos,  # = mean
        )
        for shared in (bottom_above_rim, pile[3]):  # shared by every evaluation of this pile
            shared.flags.writeable = False
        self._pile_cache = (key, bottom_above_rim, pile)
        return bottom_above_rim, pile

    def _get_info(self, evaluation: dict[str, Any]) -> dict[str, Any]:
        info = super()._get_info(evaluation)
        info.pop("_fractions", None)
        info["mean_candy_offset"] = np.asarray(info["mean_candy_offset"]).copy()
        return info

    def _task_obs_parts(self) -> list:
        ev = self._current_evaluation()
        frac = ev["_fractions"]
        return [self._bowl_pos, ev["mean_candy_offset"],
                (frac[0], frac[1], ev["highest_candy_above_rim"], frac[2])]

    def _reward_terms(self, evaluation: dict[str, Any]) -> dict[str, float]:
        w = self.reward_weights
        kps = self._keypoints_world_array()  # every step: no dict, no copies
        grasp, contact = kps[self._obs_kp[0]], kps[self._obs_kp[1]]  # rows: views
        to_grasp = self.data.site_xpos[self._tcp] - grasp
        to_bowl = contact[:2] - self._bowl_pos[:2]
        grasped = self._grasped()
        carry = math.sqrt(to_bowl @ to_bowl)
        return {
            "reach": -w.reach * math.sqrt(to_grasp @ to_grasp),
            "grasp": w.grasp * float(grasped),
            "carry": -w.carry * carry * float(grasped),
            "lifted": w.lifted * float(min(evaluation["candies_scooped"], 5)),
            "spilled": -w.spilled * float(evaluation["candies_spilled"]),
            "success": w.success * float(bool(evaluation["is_success"]) and not self._unstable),
        }

    def _explain(self, metrics: dict[str, Any], success: bool) -> str:
        scooped = int(metrics.get("candies_scooped", 0))
        if success:
            return f"{scooped} candies lifted on the tool, 2 cm or more above the rim"
        if metrics.get("grasped") is False:
            width = metrics.get("grip_width_closed", 0.0)
            if width >= 0.079:
                return "the fingers never closed on the tool (too wide for the 8 cm gripper?)"
            return "the fingers closed but did not hold the tool"
        lost = metrics.get("grasp_lost_in", "")
        if lost:
            saturated = metrics.get("wrist_saturated_time", 0.0)
            why = (f", the wrist at its 12 N m limit for {saturated:.1f} s"
                   if saturated > 0.05 else "")
            return f"the tool slipped out of the grasp during the {lost}{why}"
        most = int(metrics.get("max_candies_on_tool", 0))
        above = int(metrics.get("candies_above_rim", 0))
        if most == 0:
            if not metrics.get("touched_candy", False):
                return "the tool never reached the candies"
            return "the tool touched the pile but carried no candy"
        return (f"up to {most} candies were on the tool during the scoop, none stayed on it "
                f"above the rim ({above} above the rim in all)")

    def _grasp_at_start(self) -> None:
        """The skill's grasp and lift (``start="tool_in_hand"``)."""
        skill = self.make_skill()
        skill._phase = "grasp"
        skill.metrics = {}
        skill._grasp(skill.metrics)

    def make_skill(self):
        """The paper's scoop controller (:class:`~toolanalogy_envs.skills.scoop.ScoopSkill`)."""
        from toolanalogy_envs.skills.scoop import ScoopSkill

        return ScoopSkill(self)
