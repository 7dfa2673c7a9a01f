"""SpotToolEnv: the per-robot base of the Spot tasks (reach).

The robot is Menagerie's Spot with its arm (``spot_arm``), unchanged in its physics: 19
position actuators (12 leg joints, 6 arm joints, 1 gripper finger) with kp = 500 N m/rad,
kv = 40 N m s/rad and joint torques limited to 1000 N m, 56 kg in all, on a floor at z = 0.

The paper had no walking controller in simulation and spawned Spot on its platform; so does
this base. Its *stepping controller* (:meth:`SpotToolEnv.plan_step_up` and
:meth:`SpotToolEnv.spawn`) stands in for the paper's skill, which walks Spot a set distance
towards the goal while Spot's onboard controller steps onto whatever lies in the way: it looks
at the terrain along the walking line with downward rays, steps the front feet onto the first
raised surface and along its top up to the walk's end, keeps the rear feet on the terrain one
body length behind, pitches the body to match, solves the legs' joint angles with mink IK, and
spawns Spot a few millimetres above that stance with those angles as the leg actuators'
targets. From then on only physics acts: the feet land where the geometry under them allows,
the legs hold their targets under load, and a foot with nothing under it drops.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from collections.abc import Iterator
from typing import Any, ClassVar

import gymnasium as gym
import mink
import mujoco
import numpy as np

from toolanalogy_envs.base import ToolEnv
from toolanalogy_envs.robots import robot_spec

__all__ = [
    "ARM_JOINTS",
    "ARM_STOW",
    "FEET",
    "LEG_JOINTS",
    "STEP_SETBACK",
    "SpotStance",
    "SpotToolEnv",
    "spot_ik_model",
]

LEG_JOINTS = tuple(f"{leg}_{j}" for leg in ("fl", "fr", "hl", "hr") for j in ("hx", "hy", "kn"))
ARM_JOINTS = ("arm_sh0", "arm_sh1", "arm_el0", "arm_el1", "arm_wr0", "arm_wr1", "arm_f1x")
FEET = ("FL", "FR", "HL", "HR")  # Menagerie's foot sphere geoms
LEG_HOME = np.array([0.0, 1.04, -1.8] * 4)  # [rad] Menagerie "home" leg angles
ARM_STOW = np.array([0.0, -3.1, 3.06, 0.0, 0.0, 0.0, 0.0])  # [rad] arm folded on the back
GRIPPER_OPEN = -1.5  # [rad] arm_f1x angle of the open gripper (0 is closed, -1.57 the limit)
GRASP_SITE = "grasp"
# The grasp site sits between the jaws, in the arm_link_wr1 frame: 19 cm ahead of the wrist
# axis, where the middle of an object held against the fixed lower jaw would be.
GRASP_SITE_POS = (0.19, 0.0, 0.012)  # [m]

HIP_X = 0.29785  # [m] hip joints ahead of / behind the body origin (Menagerie)
HIP_Y = 0.055 + 0.1108  # [m] lateral offset of the hy/kn plane, i.e. of each foot, from the midline
FOOT_RADIUS = 0.036  # [m] Menagerie foot spheres
STANCE_LEG_LENGTH = 0.44  # [m] vertical hip-to-foot-centre distance the stance keeps (home: 0.43)

_PARK_POS = (-2.5, 0.0, 0.46)  # [m] where Spot stands while a task arranges its scene
_ARM_STEP = 0.05  # [rad] arm joint target change per control step at |action| = 1
_RAY_TOP = 2.5  # [m] height the terrain rays start from (above any platform)
_SPAWN_CLEARANCE = 0.005  # [m] feet start this far above the surface under them
_RAISED = 0.02  # [m] terrain this much above (or off) the current level is a step
_EDGE_MARGIN = 0.03  # [m] front feet keep a foot radius plus this from a top's far edge
MAX_STEP_HEIGHT = 0.30  # [m] the highest step Spot's stair controller climbs (Boston Dynamics spec)
STEP_SETBACK = 0.12  # [m] front feet land this far past the near edge of a step


@dataclasses.dataclass(frozen=True)
class SpotStance:
    """A planned standing pose: body pose, foot positions and the leg joint targets.

    Attributes:
        body_pos: Body origin (3,) [m] in the world.
        body_quat: Body orientation (4,) (w, x, y, z); pitched nose-up by ``pitch``.
        feet: Foot-sphere centres (4, 3) [m] in the order FL, FR, HL, HR.
        leg_q: Leg joint targets (12,) [rad], in :data:`LEG_JOINTS` order.
        front_x: Front footholds' x [m] (the stepping controller's choice).
        step_height: Front footholds' height above the rear ones [m].
        pitch: Body pitch [rad], positive nose-up.
        ik_error: Largest foot position error of the leg IK [m].
        lift: How far [m] the whole stance starts above the plan so no foot starts inside the
            terrain (plus :data:`_SPAWN_CLEARANCE`).
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    feet: np.ndarray
    leg_q: np.ndarray
    front_x: float
    step_height: float
    pitch: float
    ik_error: float
    lift: float


def _add_grasp_site(spec: mujoco.MjSpec) -> None:
    spec.body("arm_link_wr1").add_site(name=GRASP_SITE, pos=list(GRASP_SITE_POS),
                                        size=[0.01, 0.01, 0.01], rgba=[1, 0, 0, 0.5], group=4)


@functools.lru_cache(maxsize=1)
def spot_ik_model() -> mujoco.MjModel:
    """A robot-only Spot model (26 qpos: free base, 12 legs, 7 arm) with the grasp site, for IK."""
    spec = robot_spec("spot_arm")
    _add_grasp_site(spec)
    return spec.compile()


@functools.lru_cache(maxsize=1)
def _ik_hinge_limits() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """qpos addresses, lower and upper limits [rad] of the limited hinges of the IK model."""
    model = spot_ik_model()
    joints = [j for j in range(model.njnt) if model.jnt_limited[j]
              and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    return (model.jnt_qposadr[joints].copy(), model.jnt_range[joints, 0].copy(),
            model.jnt_range[joints, 1].copy())


def _joint_addresses(model: mujoco.MjModel,
                     names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    joints = [model.joint(n).id for n in names]
    return model.jnt_qposadr[joints].copy(), model.jnt_dofadr[joints].copy()


class _LegIK:
    """mink IK for the four feet with the base pose fixed (only the 12 leg joints move)."""

    def __init__(self) -> None:
        model = spot_ik_model()
        self.model = model
        self.qadr, vadr = _joint_addresses(model, LEG_JOINTS)
        self.arm_qadr, _ = _joint_addresses(model, ARM_JOINTS)
        self.configuration = mink.Configuration(model)
        self.tasks = [mink.FrameTask(f, "geom", position_cost=1.0, orientation_cost=0.0)
                      for f in FEET]
        self.posture = mink.PostureTask(model, cost=1e-3)
        frozen = sorted(set(range(model.nv)) - set(vadr.tolist()))
        self.constraints = [mink.DofFreezingTask(model, frozen)]
        self.limits = [mink.ConfigurationLimit(model)]
        self.foot_geoms = [model.geom(f).id for f in FEET]

    def solve(self, body_pos: np.ndarray, body_quat: np.ndarray, feet: np.ndarray,
              iterations: int = 30, tolerance: float = 1e-4) -> tuple[np.ndarray, float]:
        q = np.zeros(self.model.nq)
        q[:3], q[3:7] = body_pos, body_quat
        q[self.qadr], q[self.arm_qadr] = LEG_HOME, ARM_STOW
        self.configuration.update(q)
        self.posture.set_target(q)
        for task, foot in zip(self.tasks, feet, strict=True):
            task.set_target(mink.SE3.from_translation(np.asarray(foot, dtype=float)))
        tasks = [*self.tasks, self.posture]
        error = np.inf
        for _ in range(iterations):
            vel = mink.solve_ik(self.configuration, tasks, 0.1, "daqp", damping=1e-4,
                                limits=self.limits, constraints=self.constraints)
            self.configuration.integrate_inplace(vel, 0.1)
            xpos = self.configuration.data.geom_xpos[self.foot_geoms]
            error = float(np.max(np.linalg.norm(xpos - feet, axis=1)))
            if error < tolerance:
                break
        return self.configuration.q[self.qadr].copy(), error


@functools.lru_cache(maxsize=1)
def _leg_ik() -> _LegIK:
    return _LegIK()


def _pitch_quat(pitch: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a nose-up pitch [rad] (a rotation about -y)."""
    return np.array([np.cos(pitch / 2), 0.0, -np.sin(pitch / 2), 0.0])


def _pitch_matrix(pitch: float) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


class SpotToolEnv(ToolEnv):
    """Shared parts of the Spot tasks; see :class:`~toolanalogy_envs.tasks.reach.ToolReachEnv`.

    Action (7,) in [-1, 1], applied every control step (``frame_skip * timestep`` = 0.04 s):

    ====  ===================================================  ======================
    idx   meaning                                              scale
    ====  ===================================================  ======================
    0-5   arm joint targets (sh0, sh1, el0, el1, wr0, wr1)     0.05 rad per step
    6     gripper: -1 closes, +1 opens fully                   absolute command
    ====  ===================================================  ======================

    The arm targets integrate the deltas (clipped to the joint ranges) and reach the servos with
    the gravity feed-forward of :meth:`set_arm_target`. The legs are not part of the action:
    they hold the stance the stepping controller chose, through their own position actuators.

    Proprioception (42,): arm joint angles (7) [rad], arm joint velocities (7) [rad/s], leg
    joint angles (12) [rad], body position (3) [m], body orientation quaternion (4), body
    linear velocity (3) [m/s, world frame] and angular velocity (3) [rad/s, body frame], grasp
    site position (3) [m].
    """

    robot: ClassVar[str] = "spot_arm"

    def _start_modes_note(self) -> str:
        return (" (Spot's tool is a platform it stands on: every episode already starts with "
                "the platform placed and Spot on it)")

    # ------------------------------------------------------------------ building
    def _edit_robot(self, spec: mujoco.MjSpec) -> None:
        _add_grasp_site(spec)
        spec.body("body").pos = list(_PARK_POS)
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0.0, 0.0, 0.05], rgba=[0.32, 0.36, 0.4, 1.0],
                                friction=[0.8, 0.02, 0.01])
        spec.worldbody.add_light(name="key", pos=[0.0, -1.0, 3.0], dir=[0.3, 0.3, -1.0],
                                 diffuse=[0.7, 0.7, 0.7])

    def _cache_ids(self) -> None:
        m = self.model
        self._geom_sets: dict[bytes, frozenset[int]] = {}
        self._base_qadr = m.jnt_qposadr[m.joint("freejoint").id]
        self._base_vadr = m.jnt_dofadr[m.joint("freejoint").id]
        self._leg_qadr, self._leg_vadr = _joint_addresses(m, LEG_JOINTS)
        self._arm_qadr, self._arm_vadr = _joint_addresses(m, ARM_JOINTS)
        self._leg_act = np.array([m.actuator(n).id for n in LEG_JOINTS])
        self._arm_act = np.array([m.actuator(n).id for n in ARM_JOINTS])
        self._arm_lo = m.actuator_ctrlrange[self._arm_act, 0].copy()
        self._arm_hi = m.actuator_ctrlrange[self._arm_act, 1].copy()
        self._arm_kp = m.actuator_gainprm[self._arm_act, 0].copy()
        self._body = m.body("body").id
        self._grasp_site = m.site(GRASP_SITE).id
        self.foot_geom_ids = np.array([m.geom(f).id for f in FEET])
        self._foot_of_geom = {int(g): i for i, g in enumerate(self.foot_geom_ids)}  # id -> foot
        root = m.body("body").rootid
        self.robot_geom_ids = np.array([g for g in range(m.ngeom)
                                        if m.body_rootid[m.geom_bodyid[g]] == root])
        self._robot_bodies = np.array([b for b in range(m.nbody) if m.body_rootid[b] == root])
        self._ik_qadr = np.concatenate([np.arange(7) + self._base_qadr, self._leg_qadr,
                                        self._arm_qadr])
        self.stance: SpotStance | None = None

    def _reset_robot(self) -> None:
        q = self.data.qpos
        q[self._base_qadr:self._base_qadr + 3] = _PARK_POS
        q[self._base_qadr + 3:self._base_qadr + 7] = (1.0, 0.0, 0.0, 0.0)
        q[self._leg_qadr] = LEG_HOME
        q[self._arm_qadr] = ARM_STOW
        self.data.ctrl[self._leg_act] = LEG_HOME
        self.data.ctrl[self._arm_act] = ARM_STOW
        self._arm_target = ARM_STOW[:6].copy()
        self.stance = None

    @contextlib.contextmanager
    def robot_parked(self) -> Iterator[None]:
        """Take Spot out of the physics while a task arranges its scene (placement phases).

        Inside the block Spot's geoms collide with nothing and its bodies are gravity
        compensated, so it hangs motionless at its parking spot and costs no contacts; on exit
        the model is restored. Spot's state at that time is irrelevant: :meth:`spawn` sets it.
        """
        m = self.model
        geoms, bodies = self.robot_geom_ids, self._robot_bodies
        saved = (m.geom_contype[geoms].copy(), m.geom_conaffinity[geoms].copy(),
                 m.body_gravcomp[bodies].copy())
        m.geom_contype[geoms] = 0
        m.geom_conaffinity[geoms] = 0
        m.body_gravcomp[bodies] = 1.0
        self.data.qvel[self._base_vadr:self._base_vadr + 6] = 0.0
        try:
            yield
        finally:
            m.geom_contype[geoms], m.geom_conaffinity[geoms], m.body_gravcomp[bodies] = saved

    # ------------------------------------------------------------------ stepping controller
    def terrain_height(self, x: float, y: float) -> float:
        """Height [m] of the first surface below (x, y) seen by a downward ray (0 for the floor).

        Call it while Spot is parked (before :meth:`spawn`), so the ray does not hit Spot.
        """
        geom = np.array([-1], dtype=np.int32)
        start = np.array([x, y, _RAY_TOP])
        dist = mujoco.mj_ray(self.model, self.data, start, np.array([0.0, 0.0, -1.0]), None, 1,
                             -1, geom)
        return float(_RAY_TOP - dist) if dist >= 0 else 0.0

    def _footprint_height(self, x: float, y: float) -> float:
        """Highest terrain [m] under a foot sphere centred over (x, y) (centre and 8 rim rays)."""
        angles = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
        points = [(x, y)] + [(x + FOOT_RADIUS * np.cos(a), y + FOOT_RADIUS * np.sin(a))
                             for a in angles]
        return max(self.terrain_height(px, py) for px, py in points)

    def plan_step_up(self, x_from: float, x_stop: float, line_y: float = 0.0) -> SpotStance:
        """Plan the stance Spot takes after walking along ``y = line_y`` towards +x, from
        ``x_from`` until its front feet reach ``x_stop``, stepping up onto what is in the way.

        The controller looks at the terrain height on the walking line (downward rays 1 cm
        apart). Like Spot's own stair controller it climbs steps of at most
        :data:`MAX_STEP_HEIGHT`; in front of a higher surface it stops with its front feet on the
        floor. If a surface rises more than 2 cm above the floor before ``x_stop``, the front
        feet step onto it :data:`STEP_SETBACK` past its near edge and walk on along its top
        while the top stays level (within 2 cm) one foot radius and a margin ahead, up to
        ``x_stop``. Otherwise they stop at ``x_stop``. The rear feet stand on the terrain one body
        length behind. The body pitches so both hip pairs keep :data:`STANCE_LEG_LENGTH` above
        their feet, with vertical legs, and the legs' joint targets come from mink IK. Whether
        the feet find support (the midline ray sees nothing of a top's width) is left to the
        physics (:meth:`spawn`).

        Args:
            x_from: Where the walk starts [m] (behind anything Spot should step on).
            x_stop: Where the walk ends at the latest [m] (front feet).
            line_y: Walking line [m] (Spot's midline).
        """
        step = 0.01
        xs = np.arange(x_from, x_stop + 1e-9, step)
        heights = np.array([self.terrain_height(x, line_y) for x in xs])
        raised = np.flatnonzero(heights > _RAISED)
        front_x = x_stop
        first_step = float(np.max(heights[raised[0]:raised[0] + 5])) if len(raised) else 0.0
        if len(raised) and first_step > MAX_STEP_HEIGHT:
            # Too high to step onto: the walk stops with the front feet on the floor before it.
            front_x = float(xs[raised[0]])
            for _ in range(200):  # back off (at most 2 m) until the feet have floor under them
                front_x -= step
                if self._footprint_height(front_x - FOOT_RADIUS - _EDGE_MARGIN, line_y) <= _RAISED \
                        and self._footprint_height(front_x, line_y) <= _RAISED:
                    break
            front_x -= FOOT_RADIUS + _EDGE_MARGIN
        elif len(raised):
            front_x = min(xs[raised[0]] + STEP_SETBACK, x_stop)
            level = self.terrain_height(front_x, line_y)
            lookahead = FOOT_RADIUS + _EDGE_MARGIN
            while front_x + step <= x_stop + 1e-9:
                ahead = self.terrain_height(front_x + step + lookahead, line_y)
                if abs(ahead - level) > _RAISED:
                    break  # the top ends (or steps again) just ahead: stop here
                front_x += step
        front_z = self.terrain_height(front_x, line_y)
        rear_z, pitch, rear_x = 0.0, 0.0, front_x - 2 * HIP_X
        for _ in range(3):  # the rear foothold depends on the pitch, which depends on it
            pitch = float(np.arcsin(np.clip((front_z - rear_z) / (2 * HIP_X), -0.8, 0.8)))
            rear_x = front_x - 2 * HIP_X * np.cos(pitch)
            rear_z = max(self._footprint_height(rear_x, line_y + s * HIP_Y) for s in (1, -1))
        pitch = float(np.arcsin(np.clip((front_z - rear_z) / (2 * HIP_X), -0.8, 0.8)))
        rot = _pitch_matrix(pitch)
        rear_hip = np.array([rear_x, line_y, rear_z + FOOT_RADIUS + STANCE_LEG_LENGTH])
        body_pos = rear_hip + rot @ np.array([HIP_X, 0.0, 0.0])
        rows = []
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            hip = body_pos + rot @ np.array([sx * HIP_X, sy * HIP_Y, 0.0])
            rows.append([hip[0], hip[1], (front_z if sx > 0 else rear_z) + FOOT_RADIUS])
        feet = np.array(rows)
        body_quat = _pitch_quat(pitch)
        leg_q, ik_error = _leg_ik().solve(body_pos, body_quat, feet)
        # No foot may start inside the terrain: lift the whole stance above the highest one.
        under = np.array([self._footprint_height(f[0], f[1]) for f in feet]) + FOOT_RADIUS
        lift = float(max(0.0, np.max(under - feet[:, 2]))) + _SPAWN_CLEARANCE
        return SpotStance(body_pos=body_pos, body_quat=body_quat, feet=feet, leg_q=leg_q,
                          front_x=float(front_x), step_height=float(front_z - rear_z),
                          pitch=pitch, ik_error=ik_error, lift=lift)

    def spawn(self, stance: SpotStance, settle: float = 0.6) -> bool:
        """Put Spot at rest ``stance.lift`` above a planned stance and let it settle.

        The leg actuators get the stance's joint targets and the arm stays stowed; then the
        physics runs ``settle`` [s]. Returns False if the simulation became unstable.
        """
        q, v = self.data.qpos, self.data.qvel
        q[self._base_qadr:self._base_qadr + 3] = stance.body_pos + (0.0, 0.0, stance.lift)
        q[self._base_qadr + 3:self._base_qadr + 7] = stance.body_quat
        q[self._leg_qadr] = stance.leg_q
        q[self._arm_qadr] = ARM_STOW
        v[self._base_vadr:self._base_vadr + 6] = 0.0
        v[self._leg_vadr] = 0.0
        v[self._arm_vadr] = 0.0
        self.data.ctrl[self._leg_act] = stance.leg_q
        self.data.ctrl[self._arm_act] = ARM_STOW
        self._arm_target = ARM_STOW[:6].copy()
        self.stance = stance
        mujoco.mj_forward(self.model, self.data)
        return self.physics_step(max(1, int(round(settle / self.model.opt.timestep))))

    # ------------------------------------------------------------------ action
    def _make_action_space(self) -> gym.Space:
        return gym.spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)

    def _apply_action(self, action: np.ndarray) -> None:
        self._arm_target = np.minimum(
            np.maximum(self._arm_target + _ARM_STEP * action[:6], self._arm_lo[:6]),
            self._arm_hi[:6])
        self.set_arm_target(self._arm_target)
        self.set_gripper((action[6] + 1.0) / 2.0)

    # ------------------------------------------------------------------ low-level API (skills)
    def set_arm_target(self, q: np.ndarray, gravity_compensation: bool = True) -> None:
        """Joint targets (6,) [rad] for the arm (sh0 ... wr1), clipped to their ranges.

        With ``gravity_compensation`` each target is offset by the joint's gravity and Coriolis
        torque divided by the servo gain, so the arm settles at ``q`` instead of sagging below it
        (a feed-forward that Spot's own arm controller also applies).
        """
        q = np.asarray(q, dtype=float).copy()
        if gravity_compensation:
            q += self.data.qfrc_bias[self._arm_vadr[:6]] / self._arm_kp[:6]
        self.data.ctrl[self._arm_act[:6]] = np.minimum(np.maximum(q, self._arm_lo[:6]),
                                                       self._arm_hi[:6])

    def set_gripper(self, opening: float) -> None:
        """Gripper command: 0 closes, 1 opens fully."""
        self.data.ctrl[self._arm_act[6]] = GRIPPER_OPEN * min(max(float(opening), 0.0), 1.0)

    def arm_qpos(self) -> np.ndarray:
        """Arm joint angles (7,) [rad]: sh0, sh1, el0, el1, wr0, wr1, f1x."""
        return self.data.qpos[self._arm_qadr].copy()

    def ik_qpos(self) -> np.ndarray:
        """The configuration (26,) of :func:`spot_ik_model` for the current state, clipped to the
        joint ranges (servos under load sit a hair outside them)."""
        q = self.data.qpos[self._ik_qadr]
        adr, lo, hi = _ik_hinge_limits()
        q[adr] = np.clip(q[adr], lo, hi)
        return q

    def grasp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Grasp site position (3,) [m] and rotation (3, 3); its x points out of the gripper."""
        return (self.data.site_xpos[self._grasp_site].copy(),
                self.data.site_xmat[self._grasp_site].reshape(3, 3).copy())

    def body_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Body origin (3,) [m] and rotation (3, 3) in the world."""
        return (self.data.xpos[self._body].copy(),
                self.data.xmat[self._body].reshape(3, 3).copy())

    def body_tilt(self) -> float:
        """Angle [rad] between the body's z axis and the world vertical."""
        return float(np.arccos(min(max(float(self.data.xmat[self._body, 8]), -1.0), 1.0)))

    def foot_contacts(self, geoms: np.ndarray) -> np.ndarray:
        """Per foot (4,) bool, FL FR HL HR: does the foot touch any geom in ``geoms``?"""
        return self.foot_contacts_with(geoms)[0]

    def foot_contacts_with(self, *geom_sets: np.ndarray) -> list[np.ndarray]:
        """:meth:`foot_contacts` for each geom set, from one pass over the contacts."""
        touching = [[False] * len(FEET) for _ in geom_sets]
        ncon = self.data.ncon
        if ncon:
            foot_of = self._foot_of_geom
            members = [self._geom_set(geoms) for geoms in geom_sets]
            # A few dozen contacts: plain Python beats numpy's per-call overhead here.
            for g0, g1 in self.data.contact.geom[:ncon].tolist():
                f0, f1 = foot_of.get(g0), foot_of.get(g1)
                if f0 is None and f1 is None:
                    continue
                for feet, inside in zip(touching, members, strict=True):
                    if f0 is not None and g1 in inside:
                        feet[f0] = True
                    if f1 is not None and g0 in inside:
                        feet[f1] = True
        return [np.array(feet) for feet in touching]

    def _geom_set(self, geoms: np.ndarray) -> frozenset[int]:
        """``geoms`` as a set of ids, built once per geom set."""
        key = np.asarray(geoms, dtype=np.int64).tobytes()
        inside = self._geom_sets.get(key)
        if inside is None:
            inside = frozenset(int(g) for g in np.asarray(geoms).ravel())
            self._geom_sets[key] = inside
        return inside

    def _robot_obs_parts(self) -> list:
        d = self.data
        base_q = d.qpos[self._base_qadr:self._base_qadr + 7]
        base_v = d.qvel[self._base_vadr:self._base_vadr + 6]
        return [d.qpos[self._arm_qadr], d.qvel[self._arm_vadr], d.qpos[self._leg_qadr], base_q,
                base_v, d.site_xpos[self._grasp_site]]

    def robot_summary(self) -> dict[str, Any]:
        """Stance facts for metrics: step height [m], pitch [rad], foothold x [m], IK error [m]."""
        if self.stance is None:
            return {}
        return {"stance_step_height": self.stance.step_height,
                "stance_pitch": self.stance.pitch,
                "stance_front_x": self.stance.front_x,
                "stance_ik_error": self.stance.ik_error}
