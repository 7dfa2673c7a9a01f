"""A candidate's scene handle: the only way the reasoner meets a candidate object.

The caller (``toolanalogy select``, the benchmark, a user's script) builds one
:class:`CandidateScene` per candidate; the reasoner
(:class:`~toolanalogy_reasoner.pipeline.Selector`) receives only that handle. Through it the
reasoner can

* take depth frames of the candidate in its task scene or in the weighing scene
  (:meth:`CandidateScene.capture`),
* have the Panda lift it at a world point and read the robot's own sensors while it holds it
  (:meth:`CandidateScene.lift`),
* run the task with keypoints it chose (:meth:`CandidateScene.run_task`, for execution),

and it may read the handle's display ``label`` and a ``declared_mass`` (a mass its owner
states, e.g. from a tool file; None when the robot must weigh it). Nothing else: the simulated
:class:`~toolanalogy_envs.Tool` (its mesh, mass, keypoints, name, metadata) stays inside
:class:`SimulatedScene`, which uses it only to populate the simulator.

With ideal sensing (:data:`~toolanalogy_reasoner.perception.sensors.IDEAL`) the handle also
answers the simulator's privileged questions the reasoner asked before realistic sensing
existed (the object mask of a frame, :meth:`CandidateScene.ideal_weighing`), so old figures can
be reproduced; with realistic sensing those are refused.

Where the weighing happens. For the Panda tasks (pull, scoop) the weighing scene is the task's
own table and robot without the task's fixtures, with the candidate lying exactly where the
task scene put it, so a point the reasoner saw in the task scene is the same point in the
weighing scene (:attr:`CandidateScene.shares_weighing_frame`). The reach task's candidate lies
on Spot's floor; it is laid on the Panda's table for the weighing, turned as it lay, with the
side of its footprint nearest the robot 0.30 m from the robot's axis and centred 0.25 m to its
right (the old weighing spot's side); the reasoner then plans the weighing grasp from a view of
the weighing scene only.
"""

from __future__ import annotations

import abc
import copy
import dataclasses
import hashlib
import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import toolanalogy_envs  # noqa: F401  (MUJOCO_GL before mujoco loads)

# isort: split
import gymnasium as gym

from toolanalogy_envs.base import resolve_tool
from toolanalogy_envs.errors import UnknownNameError
from toolanalogy_envs.panda import JOINT_TORQUE_LIMITS
from toolanalogy_envs.rollout import RolloutResult, rollout
from toolanalogy_envs.tool import Tool
from toolanalogy_envs.weighing import HandLift, LiftSignals, WeighingEnv
from toolanalogy_reasoner.perception.camera import CameraPose, DepthFrame, PerceptionError
from toolanalogy_reasoner.perception.render import Shooter, clear_view, free_camera
from toolanalogy_reasoner.perception.sensors import REALISTIC, Sensing
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["CandidateScene", "LiftPlan", "LiftRecord", "SimulatedScene"]

_SETTLE = 0.6  # [s] hold before the measurement window (as the ideal weighing)
_WINDOW = 0.4  # [s] measurement window
_REACH_NEAR_X = 0.30  # [m] the reach candidate's footprint starts this far from the robot
_REACH_Y = -0.25  # [m] and is centred here, for the weighing
_WHERE = ("task", "weighing")


@dataclasses.dataclass(frozen=True)
class LiftPlan:
    """A weighing lift, as the reasoner plans it from a view.

    Attributes:
        point: Where the fingers close (3,) [m], world frame of the weighing scene.
        closing: Horizontal direction (3,) the fingers close along.
        top: Height [m] of the highest seen surface under the approach.
        camera_after: The camera (in the weighing scene) that looks at the object once it is
            held; None for no look.
    """

    point: np.ndarray
    closing: np.ndarray
    top: float
    camera_after: CameraPose | None = None


@dataclasses.dataclass(frozen=True)
class LiftRecord:
    """What the robot's sensors reported during one weighing lift.

    Attributes:
        signals: Joint angles, velocities, measured torques (with the sensor model's noise
            under realistic sensing), finger gaps, over the measurement window; None when the
            simulation became unstable.
        torque_limits: The arm's joint torque limits (7,) [N m] (a data-sheet figure).
        after: A frame of the object held up (``plan.camera_after``), or None.
    """

    signals: LiftSignals | None
    torque_limits: np.ndarray
    after: DepthFrame | None


class CandidateScene(abc.ABC):
    """A candidate object as the reasoner may meet it (module docstring).

    Attributes:
        label: Display name, for reports only.
        task: The task's name.
        sensing: How the candidate is sensed.
        declared_mass: A mass [kg] the candidate's owner states, or None.
        image_size: ``(width, height)`` [px] of every frame.
    """

    label: str
    task: str
    sensing: Sensing
    declared_mass: float | None
    image_size: tuple[int, int]

    @abc.abstractmethod
    def fixed_camera(self, where: str = "task") -> str:
        """The fixed camera of the task or weighing scene (the framing loop starts there)."""

    @abc.abstractmethod
    def capture(self, seed: int, camera: str | CameraPose, *, where: str = "task",
                frames: int = 1) -> DepthFrame:
        """One depth frame of the candidate's scene at ``seed`` (``where``: ``"task"`` or
        ``"weighing"``); with ``frames`` > 1 the camera holds still for that many frames and
        each pixel is the mean of its returns (no return where fewer than half returned)."""

    @abc.abstractmethod
    def lift(self, seed: int, plan: LiftPlan) -> LiftRecord:
        """Lift the candidate in the weighing scene at ``seed`` as planned; hold it and record."""

    @property
    @abc.abstractmethod
    def shares_weighing_frame(self) -> bool:
        """True when points of the task scene are the same points in the weighing scene."""

    def ideal_weighing(self, seed: int, grasp_point: np.ndarray) -> Any:
        """Ideal sensing only: the simulator's privileged weighing at a world grasp point."""
        raise PerceptionError("the ideal weighing reads the simulator's object pose and "
                              "contacts; it exists only with ideal sensing")

    @abc.abstractmethod
    def run_task(self, seed: int, keypoints: Mapping[str, np.ndarray], *,
                 rollout_seed: int | None = None) -> RolloutResult:
        """Run the task's skill on the candidate with world-frame keypoints seen at ``seed``
        (in a scene reset with ``rollout_seed``, default ``seed``)."""

    def transferred_keypoints(self, seed: int, keypoints: Mapping[str, np.ndarray]
                              ) -> dict[str, np.ndarray]:
        """Keypoints seen at ``seed`` in the object's own frame where the scene knows it
        (the simulator does), else as given (world frame)."""
        return {k: np.asarray(v, dtype=float) for k, v in keypoints.items()}

    def close(self) -> None:  # noqa: B027  (a handle that holds nothing needs no override)
        """Release what the handle holds (renderers, envs)."""

    def __enter__(self) -> CandidateScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Stage:
    """One state of a built env, ready to be photographed: a render copy and a shooter."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.data = copy.copy(env.data)
        clear_view(env, self.data)
        self.shooter = Shooter(env, self.data)

    def frame(self, camera: str | CameraPose, sensing: Sensing,
              rng: np.random.Generator, frames: int = 1) -> DepthFrame:
        env = self.env
        if isinstance(camera, str):
            names = [env.model.camera(i).name for i in range(env.model.ncam)]
            if camera not in names:
                raise UnknownNameError("camera", camera, names)
            cam: Any = camera
        else:
            env.model.vis.global_.fovy = camera.fovy
            cam = free_camera(camera)
        pose, depth, mask = self.shooter.shoot(cam)
        if sensing.ideal:
            return DepthFrame(pose, depth, object_mask=mask)
        valid = (depth > 0) & (depth < self.shooter.far)
        shots = np.stack([sensing.depth.apply(depth, pose.focal, rng, valid=valid)
                          for _ in range(max(1, int(frames)))])
        returns = (shots > 0).sum(axis=0)
        noisy = np.where(2 * returns >= len(shots),
                         shots.sum(axis=0) / np.maximum(returns, 1), 0.0)
        reference = self.shooter.map_depth(cam, movables=sensing.map_movables)
        return DepthFrame(pose, noisy, reference=reference, frames=len(shots))

    def close(self) -> None:
        self.shooter.close()


class EnvScene:
    """An ideal view of an env the caller built and reset (the ideal weighing's own look)."""

    sensing = Sensing(ideal=True)

    def __init__(self, env: Any) -> None:
        self.task = getattr(env, "task_name", "weigh")
        self.image_size = (env.width, env.height)
        self._camera = env.pointcloud_camera
        self._stage = _Stage(env)

    def fixed_camera(self, where: str = "task") -> str:
        return self._camera

    def capture(self, seed: int, camera: str | CameraPose, *, where: str = "task",
                frames: int = 1) -> DepthFrame:
        return self._stage.frame(camera, self.sensing, np.random.default_rng(seed))

    def close(self) -> None:
        self._stage.close()


class SimulatedScene(CandidateScene):
    """A candidate in the simulator: the handle the caller builds from a tool.

    Args:
        tool: The object (a Tool, a registered name or a tool file): it populates the
            simulator and nothing else.
        task: The task (name or env id).
        sensing: :data:`~toolanalogy_reasoner.perception.sensors.REALISTIC` (default) or
            ``IDEAL``.
        label: Display name (default the tool's name).
        declared_mass: A mass [kg] the owner states (passed on to the reasoner), or None.
        width: Image width [px].
        height: Image height [px].

    Raises:
        UnknownNameError: On an unknown task or tool name.
    """

    def __init__(self, tool: Tool | str, task: str, *, sensing: Sensing = REALISTIC,
                 label: str | None = None, declared_mass: float | None = None,
                 width: int = 320, height: int = 240) -> None:
        spec = lookup_task(task)
        self._spec = spec
        self._tool = resolve_tool(tool, spec.source_tool)
        self.task = spec.name
        self.sensing = sensing
        self.label = label if label is not None else (
            tool if isinstance(tool, str) else str(self._tool.name))
        self.declared_mass = None if declared_mass is None else float(declared_mass)
        self.image_size = (int(width), int(height))
        module, cls = spec.entry_point.split(":")
        self._task_camera = getattr(importlib.import_module(module), cls).pointcloud_camera
        self._stages: dict[tuple[str, int], _Stage] = {}
        self._poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._panda = spec.robot == WeighingEnv.robot  # the weighing scene's own robot

    # ------------------------------------------------------------------ the interface
    @property
    def shares_weighing_frame(self) -> bool:
        return bool(self._panda)

    def fixed_camera(self, where: str = "task") -> str:
        return self._task_camera if where == "task" else WeighingEnv.pointcloud_camera

    def capture(self, seed: int, camera: str | CameraPose, *, where: str = "task",
                frames: int = 1) -> DepthFrame:
        if where not in _WHERE:
            raise PerceptionError(f"where must be one of {_WHERE}, got {where!r}")
        stage = self._stage(where, int(seed))
        return stage.frame(camera, self.sensing, _capture_rng(seed, where, camera), frames)

    def lift(self, seed: int, plan: LiftPlan) -> LiftRecord:
        if self.sensing.ideal:
            raise PerceptionError("with ideal sensing the weighing is ideal_weighing(); lift() "
                                  "is the measured weighing of realistic sensing")
        env = self._weighing_env(int(seed))
        limits = np.asarray(JOINT_TORQUE_LIMITS, dtype=float)
        try:
            env.reset(seed=int(seed))
            skill = HandLift(env)
            ok = skill.grasp_and_lift(plan.point, plan.closing, plan.top) and skill.wait(_SETTLE)
            signals = skill.hold(_WINDOW) if ok else None
            if signals is None:
                return LiftRecord(None, limits, None)
            rng = _lift_rng(seed, plan.point)
            torque = self.sensing.torque
            tau = torque.apply(signals.tau, torque.draw_bias(rng), rng)
            signals = dataclasses.replace(signals, tau=tau)
            after = None
            if plan.camera_after is not None:
                stage = _Stage(env)
                try:
                    after = stage.frame(plan.camera_after, self.sensing,
                                        _capture_rng(seed, "after", plan.camera_after))
                finally:
                    stage.close()
            return LiftRecord(signals, limits, after)
        finally:
            env.close()

    def ideal_weighing(self, seed: int, grasp_point: np.ndarray) -> Any:
        """The weighing before realistic sensing: the grasp converted into the object's frame
        with its true pose, weighed by :func:`~toolanalogy_reasoner.perception.mass.
        estimate_mass` (true centroid layout, contact flags)."""
        if not self.sensing.ideal:
            return super().ideal_weighing(seed, grasp_point)
        from toolanalogy_reasoner.perception.mass import estimate_mass

        pos, rot = self._task_pose(int(seed))
        local = rot.T @ (np.asarray(grasp_point, dtype=float) - pos)
        return estimate_mass(self.task, self._tool, seed=int(seed), grasp_point=local)

    def run_task(self, seed: int, keypoints: Mapping[str, np.ndarray], *,
                 rollout_seed: int | None = None) -> RolloutResult:
        """The task's rollout with keypoints seen in the task scene at ``seed`` (world frame).

        In simulation the skill takes tool-frame keypoints, so they are converted with the
        object's pose in that scene: bookkeeping a real robot, which acts on world points,
        does not need. The tool's own keypoints, labels and metadata are dropped."""
        local = self.transferred_keypoints(seed, keypoints)
        tool = dataclasses.replace(self._tool, name=f"{self.label}[transferred]",
                                   keypoints=local, assembly=None, metadata={})
        return rollout(self._spec.env_id, tool,
                       seed=int(seed if rollout_seed is None else rollout_seed))

    def transferred_keypoints(self, seed: int, keypoints: Mapping[str, np.ndarray]
                              ) -> dict[str, np.ndarray]:
        """World keypoints seen at ``seed`` in the object's own frame (bookkeeping for
        reports; see :meth:`run_task`)."""
        pos, rot = self._task_pose(int(seed))
        return {k: rot.T @ (np.asarray(v, dtype=float) - pos) for k, v in keypoints.items()}

    def close(self) -> None:
        for stage in self._stages.values():
            stage.close()
            stage.env.close()
        self._stages.clear()

    # ------------------------------------------------------------------ the simulator's side
    def _stage(self, where: str, seed: int) -> _Stage:
        key = (where, seed)
        if key not in self._stages:
            for old in [k for k in self._stages if k[1] != seed]:  # one seed at a time
                self._stages[old].close()
                self._stages.pop(old).env.close()
            width, height = self.image_size
            if where == "task":
                env = gym.make(self._spec.env_id, tool=self._tool, render_mode="depth_array",
                               width=width, height=height, visual_meshes=False).unwrapped
                env.reset(seed=seed)
                self._poses[seed] = env.tool_pose()
            else:
                env = self._weighing_env(seed)
                env.reset(seed=seed)
            self._stages[key] = _Stage(env)
        return self._stages[key]

    def _task_pose(self, seed: int) -> tuple[np.ndarray, np.ndarray]:
        if seed not in self._poses:
            self._stage("task", seed)
        return self._poses[seed]

    def _weighing_env(self, seed: int) -> WeighingEnv:
        """The weighing scene with the candidate laid out (module docstring)."""
        width, height = self.image_size
        kwargs = dict(render_mode="depth_array", width=width, height=height, visual_meshes=False)
        if self.sensing.ideal:
            return WeighingEnv(tool=self._tool, **kwargs)
        pos, rot = self._task_pose(seed)
        yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
        if self._panda:
            return WeighingEnv(tool=self._tool, rest_pose=(pos[0], pos[1], yaw), **kwargs)
        c, s = np.cos(yaw), np.sin(yaw)
        xy = np.asarray(self._tool.mesh.vertices)[:, :2] @ np.array([[c, s], [-s, c]])
        origin = (_REACH_NEAR_X - xy[:, 0].min(), _REACH_Y - 0.5 * (xy[:, 1].min()
                                                                    + xy[:, 1].max()))
        return WeighingEnv(tool=self._tool, rest_pose=(origin[0], origin[1], yaw), **kwargs)


def _seed_words(*parts: object) -> list[int]:
    """Non-negative 32-bit words of a digest of ``parts`` (for a SeedSequence)."""
    digest = hashlib.sha256(repr(parts).encode()).digest()
    return [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]


def _capture_rng(seed: int, where: str, camera: str | CameraPose) -> np.random.Generator:
    """The depth noise generator of one capture: a function of the seed, the scene and the
    camera (not of the candidate), so the same shot of the same scene draws the same noise."""
    key = camera if isinstance(camera, str) else tuple(
        np.round(np.concatenate([camera.position, camera.rotation.ravel()]), 9).tolist())
    return np.random.default_rng([int(seed), *_seed_words(where, key)])


def _lift_rng(seed: int, point: Sequence[float]) -> np.random.Generator:
    """The torque noise generator of one lift (seed and grasp point)."""
    key = tuple(np.round(np.asarray(point, dtype=float), 9).tolist())
    return np.random.default_rng([int(seed), *_seed_words("lift", key)])
