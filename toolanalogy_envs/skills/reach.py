"""ReachSkill: Spot's arm reaches for the bottle on the shelf, with mink IK (ToolReach-v0).

The paper's reaching skill walks Spot forward onto the platform and then sends the arm pose
commands towards the object. Here the stepping part is the env's spawn (see
:class:`~toolanalogy_envs.spot.SpotToolEnv`); this skill is the arm part. It perceives the
bottle's position once, then tracks two Cartesian goals for the grasp site between the open
jaws: a pre-reach point 13 cm in front of the bottle, then the bottle's centre. The jaws stay
horizontal, pointing at the shelf, and are rolled so they close sideways around the upright
bottle.

Every control step (0.02 s) the skill runs one step of mink's differential IK on a
robot-only Spot model whose floating base and legs are set to the *measured* state (so the IK
sees how Spot actually stands, sagged and pitched) and whose arm joints continue the plan; only
the six arm joints may move (the others are frozen by an equality constraint), within their
limits and at most 2.5 rad/s. The arm's position servos then track the plan, with a
gravity feed-forward. A target beyond the arm's workspace is approached as closely as the IK
allows; contacts (the shelf board, the bottle) and Spot's balance do the rest.

The gripper stays open around the bottle: the task's success is the reach (grasp site within
5 cm of the bottle's centre). Closing Menagerie's finger servo (kp 500 N m/rad, torque limit
1000 N m) on the bottle squeezes it with kilonewtons and shoots it off the shelf, so a grasp
would need a force-limited finger model first.
"""

from __future__ import annotations

import time
from typing import Any

import mink
import numpy as np

from toolanalogy_envs.skills.base import Skill
from toolanalogy_envs.spot import ARM_JOINTS, GRASP_SITE, spot_ik_model

__all__ = ["ReachSkill"]

# Grasp site axes in the world: x points at the shelf (+x), z across it (+y), so the fixed jaw
# is on the bottle's right (-y) and the finger closes from its left.
APPROACH_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


class ReachSkill(Skill):
    """Reach the bottle with the grasp site (see the module docstring).

    Attributes:
        control_dt: Control period [s].
        pre_reach_offset: Pre-reach point relative to the bottle centre (3,) [m].
        pre_reach_timeout: Longest time spent going to the pre-reach point [s].
        pre_reach_tolerance: Distance [m] at which the pre-reach point counts as reached.
        approach_time: Time for the move from the pre-reach point to the bottle [s].
        hold_time: Time the final pose is held before the outcome is read [s].
        max_joint_speed: Arm joint speed limit of the plan [rad/s].
        orientation_cost: Weight of the jaw orientation against position in the IK.
    """

    control_dt = 0.02
    pre_reach_offset = np.array([-0.13, 0.0, 0.0])
    pre_reach_timeout = 1.2
    pre_reach_tolerance = 0.02
    approach_time = 0.6
    hold_time = 0.3
    max_joint_speed = 2.5
    orientation_cost = 1.0

    def __init__(self, env) -> None:
        super().__init__(env)
        model = spot_ik_model()
        self.model = model
        arm = [model.joint(n).id for n in ARM_JOINTS[:6]]
        self._arm_qadr = model.jnt_qposadr[arm]
        arm_dofs = set(model.jnt_dofadr[arm].tolist())
        self.configuration = mink.Configuration(model)
        self.frame_task = mink.FrameTask(GRASP_SITE, "site", position_cost=1.0,
                                         orientation_cost=self.orientation_cost, lm_damping=1e-2)
        self.posture = mink.PostureTask(model, cost=1e-3)
        self.constraints = [mink.DofFreezingTask(model, sorted(set(range(model.nv)) - arm_dofs))]
        self.limits = [mink.ConfigurationLimit(model),
                       mink.VelocityLimit(model, {n: self.max_joint_speed for n in ARM_JOINTS[:6]})]
        self._closest = float("inf")  # [m] closest grasp site - bottle distance so far

    def _track(self, goal: np.ndarray, duration: float, q_plan: np.ndarray,
               tolerance: float | None = None) -> tuple[np.ndarray, bool]:
        """Track a grasp-site goal (3,) [m] for up to ``duration`` [s]; returns the plan and
        False if the simulation became unstable."""
        env = self.env
        steps_per = max(1, int(round(self.control_dt / env.model.opt.timestep)))
        self.frame_task.set_target(mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(APPROACH_ROTATION), goal))
        tasks = [self.frame_task, self.posture]
        for _ in range(max(1, int(round(duration / self.control_dt)))):
            q = env.ik_qpos()
            q[self._arm_qadr] = q_plan[self._arm_qadr]
            self.configuration.update(q)
            vel = mink.solve_ik(self.configuration, tasks, self.control_dt, "daqp",
                                damping=1e-3, limits=self.limits, constraints=self.constraints)
            self.configuration.integrate_inplace(vel, self.control_dt)
            q_plan = self.configuration.q.copy()
            env.set_arm_target(q_plan[self._arm_qadr])
            if not env.physics_step(steps_per):
                return q_plan, False
            distance = float(np.linalg.norm(env.grasp_pose()[0] - goal))
            self._closest = min(self._closest, float(np.linalg.norm(env.grasp_pose()[0]
                                                                    - env.target_pose()[0])))
            if tolerance is not None and distance < tolerance:
                break
        return q_plan, True

    def run(self) -> dict[str, Any]:
        env = self.env
        t0 = time.perf_counter()
        target, _ = env.target_pose()  # perceived once, as a camera would
        q_plan = env.ik_qpos()
        self.posture.set_target(q_plan)
        self._closest = float("inf")
        env.set_gripper(1.0)
        pre_reach = target + self.pre_reach_offset
        q_plan, ok = self._track(pre_reach, self.pre_reach_timeout, q_plan,
                                 self.pre_reach_tolerance)
        pre_reach_error = float(np.linalg.norm(env.grasp_pose()[0] - pre_reach))
        if ok:
            q_plan, ok = self._track(target, self.approach_time, q_plan)
        if ok:
            q_plan, ok = self._track(target, self.hold_time, q_plan)
        self.configuration.update(q_plan)
        plan = self.configuration.get_transform_frame_to_world(GRASP_SITE, "site")
        plan_site = plan.translation()
        self.metrics = {
            "pre_reach_error": pre_reach_error,  # [m] grasp site to the pre-reach point
            "ik_error": float(np.linalg.norm(plan_site - target)),  # [m] of the final plan
            "closest_distance": self._closest,  # [m] grasp site to bottle centre, over the run
            "skill_wall_time": time.perf_counter() - t0,  # [s]
        }
        return self.metrics
