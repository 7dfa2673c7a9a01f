"""ToolEnv: the shared MuJoCo base of every ToolAnalogy task.

The base owns what all tasks share: building the MjSpec (robot + fixtures + tool), the seeded
reset (with the episode's tool drawn from a tool distribution, and start modes), stepping with
instability detection, keypoints in the world frame, headless rendering and
point clouds. A task subclass supplies only its fixtures, its randomisation, its observation,
its reward terms and its success test (see the hooks below).
"""

from __future__ import annotations

import copy
import functools
import math
import time
from collections import OrderedDict
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from toolanalogy_envs.camera import depth_to_points
from toolanalogy_envs.distributions import ToolDistribution, tool_distribution
from toolanalogy_envs.recording import FrameRecorder
from toolanalogy_envs.robots import robot_spec
from toolanalogy_envs.scene import TOOL_BODY, TOOL_JOINT, add_tool_body, tool_geom_prefix
from toolanalogy_envs.tool import Tool
from toolanalogy_envs.tool_observation import tool_geometry

__all__ = ["ToolEnv", "as_slice", "resolve_tool"]

_MAX_QVEL = 1e3  # [m/s or rad/s] any joint faster than this means the integration blew up


def as_slice(ids: np.ndarray) -> slice | np.ndarray:
    """A slice equal to a run of consecutive ids (indexing with it gives a view, not a copy),
    else the ids themselves."""
    if len(ids) and np.all(np.diff(ids) == 1):
        return slice(int(ids[0]), int(ids[-1]) + 1)
    return ids


def resolve_tool(tool: Tool | str | None, default: str, mass: float | None = None) -> Tool:
    """Turn a Tool, a built-in or library name, a tool file path or None into a Tool.

    Args:
        tool: A :class:`Tool`; a name from :func:`toolanalogy_envs.tool_names`; a path to a
            tool JSON file or to a mesh with a sidecar ``<stem>.json`` (see docs/tools.md); or
            None for ``default``.
        default: Name of the task's source tool.
        mass: Optional mass override [kg].
    """
    from toolanalogy_envs.objects import load_tool_file, make_tool

    if tool is None:
        resolved = make_tool(default)
    elif isinstance(tool, Tool):
        resolved = tool
    elif isinstance(tool, str):
        looks_like_path = any(sep in tool for sep in ("/", "\\")) or "." in tool.rsplit("/", 1)[-1]
        resolved = load_tool_file(tool) if looks_like_path else make_tool(tool)
    else:
        from toolanalogy_envs.errors import ToolError

        raise ToolError(
            f"tool must be a Tool, a tool name or a file path, got {type(tool).__name__}"
        )
    return resolved if mass is None else resolved.with_mass(mass)


class ToolEnv(gym.Env, EzPickle):
    """Base class; see each task's docstring for its spec.

    Subclass hooks (all required unless noted):
        ``_add_fixtures(spec)``: add the task's static and dynamic objects and cameras.
        ``_reset_task()``: randomise the scene from ``self.np_random``; place the tool with
            :meth:`place_tool`.
        ``_task_obs()``: the task part of the state observation, a flat float array; or
            ``_task_obs_parts()``: the same as a list of pieces (arrays, float sequences)
            that the state observation joins in one ``np.concatenate`` (cheaper per step).
            A task defines one of the two.
        ``_evaluate()``: a dict with at least ``is_success`` (bool) and task metrics.
        ``_reward_terms(evaluation)``: ``{term: value}``, summed into the reward.
        ``make_skill()``: the task's keypoint controller (used by :func:`rollout`).
        ``_start_episode(mode)``: optional, for envs whose :attr:`start_modes` list more
            than ``"default"``; turns the reset scene into that start.
    Per-robot bases add the action space (``_apply_action``) and proprioception.

    A tool distribution (``tool=`` a list, a set name or a callable; see
    :mod:`toolanalogy_envs.distributions`) draws each episode's tool at reset and switches to
    its compiled model (:meth:`_use_tool`); a task never sees the change except through
    :attr:`tool` and the ids :meth:`_cache_ids` looks up again.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array", "depth_array"],
        "render_fps": 25,
    }
    task_name: ClassVar[str] = ""
    #: Values of ``start``: how an episode begins ("default": the task's own reset).
    start_modes: ClassVar[tuple[str, ...]] = ("default",)
    source_tool: ClassVar[str] = ""
    robot: ClassVar[str] = ""
    timestep: ClassVar[float] = 0.002  # [s] physics step
    default_frame_skip: ClassVar[int] = 20  # physics steps per control step
    tool_torsional_friction: ClassVar[float] = 0.01  # [m] torsional friction of tool contacts
    render_camera: ClassVar[str] = "overview"
    pointcloud_camera: ClassVar[str] = "overview"

    def __init__(
        self,
        tool: Any = None,
        tool_mass: float | None = None,
        render_mode: str | None = None,
        obs_mode: str = "state",
        width: int = 320,
        height: int = 240,
        pointcloud_size: int = 1024,
        visual_meshes: bool | None = None,
        frame_skip: int | None = None,
        start: str = "default",
        tool_points: int = 0,
        model_cache_size: int = 8,
    ) -> None:
        EzPickle.__init__(
            self,
            tool,
            tool_mass,
            render_mode,
            obs_mode,
            width,
            height,
            pointcloud_size,
            visual_meshes,
            frame_skip,
            start,
            tool_points,
            model_cache_size,
        )
        from toolanalogy_envs.errors import ToolError

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ToolError(
                f"render_mode {render_mode!r} is not supported; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        if obs_mode not in ("state", "pointcloud"):
            raise ToolError(f"obs_mode {obs_mode!r} is not supported; use 'state' or 'pointcloud'")
        if start not in self.start_modes:
            raise ToolError(
                f"start {start!r} is not available for {type(self).__name__}; use one of "
                f"{list(self.start_modes)}{self._start_modes_note()}"
            )
        if int(tool_points) < 0 or int(model_cache_size) < 1:
            raise ToolError(
                f"tool_points must be >= 0 and model_cache_size >= 1, got {tool_points!r} and "
                f"{model_cache_size!r}"
            )
        resolve = functools.partial(resolve_tool, default=self.source_tool, mass=tool_mass)
        #: Where each episode's tool comes from (None: the one tool passed as ``tool``).
        self.tool_source: ToolDistribution | None = tool_distribution(tool, self.task_name,
                                                                      resolve)
        self.tool = resolve(tool) if self.tool_source is None else self.tool_source.first()
        self.render_mode = render_mode
        self.obs_mode = obs_mode
        self.start = start
        self.tool_points = int(tool_points)
        self.model_cache_size = int(model_cache_size)
        self._resolve = resolve
        self.width, self.height = int(width), int(height)
        self.pointcloud_size = int(pointcloud_size)
        self.frame_skip = int(frame_skip or self.default_frame_skip)
        self._visual = bool(render_mode) if visual_meshes is None else bool(visual_meshes)

        t0 = time.perf_counter()
        self.mj_spec = self._build_spec(self._visual)  # (env.spec is Gymnasium's EnvSpec)
        self.model = self.mj_spec.compile()
        self.data = mujoco.MjData(self.model)
        self.build_time = time.perf_counter() - t0  # [s]
        #: Compiled models by tool content hash, as compiled (before any reset edited them),
        #: least recently used first; at most ``model_cache_size``, the current tool's included.
        self._models: OrderedDict[str, tuple[mujoco.MjSpec, mujoco.MjModel]] = OrderedDict(
            {self.tool.content_hash: (self.mj_spec, copy.copy(self.model))}
        )
        self.rebuild_time = 0.0  # [s] the tool change at the last reset took (0: none)
        self._renderer: mujoco.Renderer | None = None
        self._recorder: FrameRecorder | None = None
        self._unstable = False
        self._keypoints_now: np.ndarray | None = None  # set by step() while its state holds
        self._bind_model()
        self.action_space = self._make_action_space()
        self._action_shape = self.action_space.shape  # read every step; Box.shape is a property
        self.observation_space = self._make_observation_space()

    def _bind_model(self) -> None:
        """Look up the ids of the current model and tool (after a build or a tool change)."""
        self._tool_body = self.model.body(TOOL_BODY).id
        self._tool_qadr = self.model.jnt_qposadr[self.model.joint(TOOL_JOINT).id]
        self._tool_vadr = self.model.jnt_dofadr[self.model.joint(TOOL_JOINT).id]
        prefix = tool_geom_prefix()
        self.tool_geom_ids = np.array(
            [
                i
                for i in range(self.model.ngeom)
                if (self.model.geom(i).name or "").startswith(prefix)
            ]
        )
        self.is_tool_geom = np.zeros(self.model.ngeom, dtype=bool)  # lookup table by geom id
        self.is_tool_geom[self.tool_geom_ids] = True
        self._hull_xy = self.tool.hull_vertices()[:, :2]  # footprint
        self._kp_names = tuple(self.tool.keypoints)
        self._kp_local = np.array([self.tool.keypoints[k] for k in self._kp_names])  # (k, 3)
        # Rows of the grasp and contact keypoints in _keypoints_world_array (Python ints).
        self._obs_kp = (self._kp_names.index("grasp"), self._kp_names.index("contact"))
        self._tool_features = (
            tool_geometry(self.tool, self.tool_points) if self.tool_points > 0 else None
        )
        # Live views into MjData, looked up once: the stability check runs every physics step.
        self._qvel_view = self.data.qvel
        self._badqacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
        self._memo: dict[str, Any] = {}
        self._memo_time: tuple | None = None
        self._cache_ids()
        mujoco.mj_forward(self.model, self.data)

    def _start_modes_note(self) -> str:
        """Why a start mode is missing, appended to the error; optional hook."""
        return ""

    # ------------------------------------------------------------------ building
    def _build_spec(self, visual: bool) -> mujoco.MjSpec:
        """The scene's spec with :attr:`tool` in it: a copy of the tool-free scene (robot,
        options, fixtures; built once per env) plus the tool body."""
        scene = self.__dict__.get("_scene_spec")
        if scene is None:
            scene = robot_spec(self.robot, visual=visual)
            scene.option.timestep = self.timestep
            scene.visual.global_.offwidth = max(self.width, 640)
            scene.visual.global_.offheight = max(self.height, 480)
            self._edit_robot(scene)
            self._add_fixtures(scene)
            self._scene_spec = scene
        spec = scene.copy()
        add_tool_body(spec, self.tool, torsional_friction=self.tool_torsional_friction)
        return spec

    def _edit_robot(self, spec: mujoco.MjSpec) -> None:
        """Per-robot edits (sites, options); optional hook."""

    def _cache_ids(self) -> None:
        """Look up task model ids once; optional hook."""

    def _add_fixtures(self, spec: mujoco.MjSpec) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------------ tool state
    def place_tool(self, xy: np.ndarray, yaw: float, surface_z: float,
                   anchor: np.ndarray | None = None) -> None:
        """Put the tool at rest on a surface, turned by ``yaw`` [rad] about z.

        Args:
            xy: Where [m] the anchor point lands (horizontally).
            yaw: Rotation of the tool frame about the vertical [rad].
            surface_z: Height [m] of the surface; the tool's lowest point rests on it.
            anchor: Tool-frame point (3,) [m] placed over ``xy`` (its height is ignored);
                None is the tool frame's origin. Tasks anchor a tool at a keypoint, so where
                a mesh file puts its origin does not matter.
        """
        q = self.data.qpos
        half = 0.5 * yaw
        origin = np.asarray(xy, dtype=float)[:2].copy()
        if anchor is not None:
            c, s = np.cos(yaw), np.sin(yaw)
            a = np.asarray(anchor, dtype=float)
            origin -= (c * a[0] - s * a[1], s * a[0] + c * a[1])
        q[self._tool_qadr : self._tool_qadr + 3] = (
            origin[0],
            origin[1],
            surface_z + self.tool.rest_height(),
        )
        q[self._tool_qadr + 3 : self._tool_qadr + 7] = (np.cos(half), 0.0, 0.0, np.sin(half))
        self.data.qvel[self._tool_vadr : self._tool_vadr + 6] = 0.0

    def near_end_anchor(self, yaw: float) -> np.ndarray:
        """The tool-frame point (3,) [m] to place a tool by its near end, for ``yaw`` [rad].

        Turned by ``yaw``, the point's x is the tool's least x (the end nearest a robot that
        looks along +x) and its y is the ``grasp`` keypoint's: :meth:`place_tool` with it puts
        the tool's near end at the drawn x and its grasp keypoint at the drawn y, whatever the
        mesh's origin. A stick whose origin is its free end lands where its origin would.
        """
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s], [s, c]])
        near_x = float(np.min(self._hull_xy @ rot[0]))
        grasp_y = float(rot[1] @ self.tool.keypoints["grasp"][:2])
        anchor = rot.T @ np.array([near_x, grasp_y])
        return np.array([anchor[0], anchor[1], 0.0])

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool frame position (3,) [m] and rotation matrix (3, 3) in the world."""
        return (
            self.data.xpos[self._tool_body].copy(),
            self.data.xmat[self._tool_body].reshape(3, 3).copy(),
        )

    def tool_keypoints_world(self) -> dict[str, np.ndarray]:
        """Every tool keypoint (3,) [m] in the world frame."""
        points = self._keypoints_world_array()
        return dict(zip(self._kp_names, points, strict=True))

    def _keypoints_world_array(self) -> np.ndarray:
        """Keypoints (k, 3) [m] in the world frame, in ``self._kp_names`` order (read only)."""
        now = self._keypoints_now
        if now is not None:  # inside step(), after the physics
            return now
        rot = self.data.xmat[self._tool_body].reshape(3, 3)
        points = self._kp_local @ rot.T + self.data.xpos[self._tool_body]
        points.flags.writeable = False
        return points

    def tool_contacts(self, other_geoms: np.ndarray) -> int:
        """Number of active contacts between the tool and any geom in ``other_geoms``."""
        ncon = self.data.ncon
        if ncon == 0:
            return 0
        pairs = self.data.contact.geom[:ncon]
        is_other = np.zeros(self.model.ngeom, dtype=bool)
        is_other[np.asarray(other_geoms, dtype=int)] = True
        t0, t1 = self.is_tool_geom[pairs[:, 0]], self.is_tool_geom[pairs[:, 1]]
        return int(np.count_nonzero((t0 & is_other[pairs[:, 1]]) | (t1 & is_other[pairs[:, 0]])))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``options={"tool": ...}`` holds that tool (a Tool, name or file)
        in this episode instead of drawing one."""
        super().reset(seed=seed)
        self.rebuild_time = 0.0
        if options and options.get("tool") is not None:
            self._use_tool(self._resolve(options["tool"]))
        elif self.tool_source is not None:
            self._use_tool(self.tool_source.sample(self.np_random))
        mujoco.mj_resetData(self.model, self.data)
        self._unstable = False
        self._memo_time = None
        self._reset_robot()
        self._reset_task()
        mujoco.mj_forward(self.model, self.data)
        start_info = {}
        if self.start != "default":
            start_info = self._start_episode(self.start)
            mujoco.mj_forward(self.model, self.data)
        self._after_reset()
        obs = self._get_obs()
        info = self._get_info(self._evaluate())
        info.update(start_info)
        info.update(self._tool_info())
        return obs, info

    def _use_tool(self, tool: Tool) -> None:
        """Hold ``tool`` from now on: switch to its compiled model (built on first use).

        Compiled models are cached by the tool's content hash, at most ``model_cache_size``
        of them (least recently used dropped first), so a distribution over a few tools
        compiles each once; a change back to a cached tool copies its model and makes new
        MjData. :attr:`rebuild_time` [s] says what the change cost.
        """
        if tool is self.tool:
            return
        key = tool.content_hash
        if key == self.tool.content_hash:
            self.tool = tool  # the same geometry, mass and keypoints under another name
            return
        t0 = time.perf_counter()
        self.tool = tool
        built = self._models.pop(key, None)
        if built is None:
            spec = self._build_spec(self._visual)
            built = (spec, spec.compile())
        self._models[key] = built
        while len(self._models) > self.model_cache_size:
            self._models.popitem(last=False)
        # Tasks edit their model at reset (a bowl's pose, damping): each episode gets a fresh
        # copy of the model as compiled, so no episode depends on the ones before it.
        self.mj_spec, self.model = built[0], copy.copy(built[1])
        self.data = mujoco.MjData(self.model)
        if self._renderer is not None:  # a renderer belongs to one model
            self._renderer.close()
            self._renderer = None
        self._bind_model()
        self.rebuild_time = time.perf_counter() - t0

    def _tool_info(self) -> dict[str, Any]:
        """The episode's tool: its name and the first 12 hex digits of its content hash."""
        return {"tool": self.tool.name, "tool_hash": self.tool.content_hash[:12]}

    def _start_episode(self, mode: str) -> dict[str, Any]:
        """Bring the reset scene into the ``mode`` start (not "default"); returns facts for
        the reset info. Hook of the envs that list more than one of :attr:`start_modes`."""
        raise NotImplementedError

    def _reset_robot(self) -> None:
        """Put the robot in its home pose; optional hook."""

    def _after_reset(self) -> None:
        """Called after the reset state is final; optional hook."""

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self._action_shape:
            from toolanalogy_envs.errors import ToolAnalogyError

            raise ToolAnalogyError(
                f"action has shape {action.shape}, expected {self.action_space.shape}"
            )
        if not self._unstable:
            self._apply_action(np.minimum(np.maximum(action, -1.0), 1.0))  # np.clip, cheaper
            self.physics_step(self.frame_skip)
        # The state is fixed from here to the return: reward and observation share one
        # computation of the keypoints.
        self._keypoints_now = self._keypoints_world_array()
        try:
            evaluation = self._evaluate()
            terms = self._reward_terms(evaluation)
            obs = self._get_obs()
        finally:
            self._keypoints_now = None
        reward = float(sum(terms.values()))
        info = self._get_info(evaluation)
        info["reward_terms"] = terms
        info.update(self._tool_info())
        terminated = bool(self._unstable or evaluation.get("failed", False))
        if self.render_mode is not None:
            info["render"] = None  # rendering happens on demand through render()
        return obs, reward, terminated, False, info

    def physics_step(self, n: int = 1) -> bool:
        """Advance the physics ``n`` steps; returns False (and flags instability) on blow-up."""
        if self._unstable:
            return False
        recorder = self._recorder
        if recorder is None:
            mujoco.mj_step(self.model, self.data, n)
        else:  # the same steps, cut where the recorder wants a frame
            dt = self.model.opt.timestep
            while n > 0:
                recorder.capture()
                to_frame = (recorder.next_time - self.data.time) / dt
                chunk = min(n, max(1, int(np.ceil(to_frame - 1e-6))))
                mujoco.mj_step(self.model, self.data, chunk)
                n -= chunk
            recorder.capture()
        if not self._is_stable():
            self._unstable = True
            return False
        return True

    def _is_stable(self) -> bool:
        # MuJoCo resets the state itself on a bad acceleration, so its warning counter is the
        # reliable sign; the velocity bound catches blow-ups before they reach that point.
        if self._badqacc.number > 0:
            return False
        qvel = self._qvel_view
        if mujoco.mju_norm(qvel) < _MAX_QVEL:  # bounds every entry; fast, and NaN fails it
            return True
        return bool(qvel.max() < _MAX_QVEL and qvel.min() > -_MAX_QVEL)  # NaN compares False

    def memo(self, key: str, compute):
        """``compute()``, cached until the simulation state changes.

        Tasks use it for queries that observation, evaluation and reward all need in one step
        (contact analysis, scoop's success test), so each runs once per state. The state is
        the sim time, the contact count, the positions and the velocities: a body moved with
        ``mj_forward`` while time stands still (a skill placing the tool, a user's reset) is a
        new state. The values are shared: read them, do not change them.
        """
        d = self.data
        now = (d.time, d.ncon, d.qpos.tobytes(), d.qvel.tobytes())
        if self._memo_time != now:
            self._memo_time = now
            self._memo.clear()
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def record(self, fps: float = 20.0, camera: str | None = None) -> FrameRecorder:
        """Start recording frames of ``camera`` every ``1 / fps`` s of simulated time.

        Every later :meth:`physics_step` (the skills' and the actions' alike) renders frames
        as the simulation passes their times; the physics is stepped exactly as without
        recording. Returns the recorder; :meth:`stop_recording` detaches it.
        """
        self._recorder = FrameRecorder(self, fps, camera)
        return self._recorder

    def stop_recording(self) -> FrameRecorder | None:
        """Detach and return the recorder (None if none was attached)."""
        recorder, self._recorder = self._recorder, None
        return recorder

    @property
    def unstable(self) -> bool:
        """True once the simulation has blown up in this episode."""
        return self._unstable

    def evaluate(self) -> dict[str, Any]:
        """The task's success test and metrics for the current state."""
        return self._get_info(self._evaluate())

    def explain(self, metrics: dict[str, Any], success: bool) -> str:
        """One line on how a skill rollout ended: why it failed, or what it achieved.

        Args:
            metrics: The rollout's metrics (the skill's and :meth:`evaluate`'s together).
            success: The success test's verdict.
        """
        if metrics.get("unstable"):
            return "the simulation became unstable"
        return self._explain(metrics, success)

    def _explain(self, metrics: dict[str, Any], success: bool) -> str:
        """Task hook for :meth:`explain` (stable rollouts only)."""
        return "the success test held" if success else "the success test did not hold"

    def _get_info(self, evaluation: dict[str, Any]) -> dict[str, Any]:
        info = dict(evaluation)
        info["is_success"] = bool(evaluation.get("is_success", False)) and not self._unstable
        info["unstable"] = self._unstable
        return info

    # ------------------------------------------------------------------ observations
    def _make_observation_space(self) -> gym.Space:
        state = self._state_obs()
        box = gym.spaces.Box(-np.inf, np.inf, shape=state.shape, dtype=np.float64)
        if self.obs_mode == "state":
            return box
        cloud = gym.spaces.Box(-np.inf, np.inf, shape=(self.pointcloud_size, 3), dtype=np.float32)
        return gym.spaces.Dict({"state": box, "pointcloud": cloud})

    def _state_obs(self) -> np.ndarray:
        kps = self._keypoints_world_array()
        body = self._tool_body
        parts = self._robot_obs_parts()  # one concatenate of every piece
        parts += (self.data.xpos[body], self.data.xquat[body], kps[self._obs_kp[0]],
                  kps[self._obs_kp[1]])
        parts += self._task_obs_parts()
        if self._tool_features is not None:
            parts.append(self._tool_features)
        obs = np.concatenate(parts)
        if not math.isfinite(np.add.reduce(obs)):  # only after a blow-up (or overflow)
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)  # keep obs finite
        return obs

    def _get_obs(self):
        state = self._state_obs()
        if self.obs_mode == "state":
            return state
        return {"state": state, "pointcloud": self.pointcloud(self.pointcloud_size)}

    def _robot_obs(self) -> np.ndarray:
        """Proprioception, a flat float array (the per-robot bases define its pieces)."""
        return np.concatenate(self._robot_obs_parts())

    def _robot_obs_parts(self) -> list:
        """Proprioception as a list of pieces (arrays, float sequences); per-robot hook."""
        raise NotImplementedError

    def _task_obs(self) -> np.ndarray:
        """The task part of the state observation, a flat float array."""
        return np.concatenate(self._task_obs_parts())

    def _task_obs_parts(self) -> list:
        """The same as a list of pieces; a task defines this or :meth:`_task_obs`."""
        if type(self)._task_obs is ToolEnv._task_obs:
            raise NotImplementedError(
                f"{type(self).__name__} defines neither _task_obs nor _task_obs_parts; "
                "define one of them (the task part of the state observation)"
            )
        return [self._task_obs()]

    # ------------------------------------------------------------------ rendering
    def _get_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        return self._renderer

    def _scene_option(self) -> mujoco.MjvOption:
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 1
        return opt

    def render(self):
        """An (h, w, 3) uint8 image or an (h, w) float32 depth map [m], by ``render_mode``."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        return self.render_camera_image(self.render_camera, depth=self.render_mode == "depth_array")

    def render_camera_image(
        self, camera: str | int, *, depth: bool = False, segmentation: bool = False
    ) -> np.ndarray:
        """Render a camera: rgb (h, w, 3) uint8, depth (h, w) [m] or segmentation (h, w) ids."""
        renderer = self._get_renderer()
        if depth:
            renderer.enable_depth_rendering()
        elif segmentation:
            renderer.enable_segmentation_rendering()
        try:
            renderer.update_scene(self.data, camera=camera, scene_option=self._scene_option())
            image = renderer.render()
        finally:
            renderer.disable_depth_rendering()
            renderer.disable_segmentation_rendering()
        if segmentation:
            ids = image[..., 0].astype(np.int64)
            ids[image[..., 1] != mujoco.mjtObj.mjOBJ_GEOM] = -1
            return ids
        return image.copy()

    def pointcloud(
        self, n: int | None = None, *, camera: str | None = None, tool_only: bool = False
    ) -> np.ndarray:
        """World-frame points (n, 3) [m] back-projected from a depth render of a fixed camera.

        Args:
            n: Number of points (sampled from ``self.np_random`` without replacement, padded by
                repetition when fewer are visible); None keeps all.
            camera: Camera name; defaults to the task's point-cloud camera.
            tool_only: Keep only pixels that see the tool (segmentation render).
        """
        camera = camera or self.pointcloud_camera
        depth = self.render_camera_image(camera, depth=True)
        mask = depth < self.model.stat.extent * 10
        if tool_only:
            seg = self.render_camera_image(camera, segmentation=True)
            mask &= np.isin(seg, self.tool_geom_ids)
        points = depth_to_points(depth, self.model, self.data, camera, mask).astype(np.float32)
        if n is None:
            return points
        if len(points) == 0:
            return np.zeros((n, 3), dtype=np.float32)
        idx = self.np_random.choice(len(points), size=n, replace=len(points) < n)
        return points[np.sort(idx)]

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ hooks with defaults
    def _make_action_space(self) -> gym.Space:
        raise NotImplementedError

    def _apply_action(self, action: np.ndarray) -> None:
        raise NotImplementedError

    def _reset_task(self) -> None:
        raise NotImplementedError

    def _evaluate(self) -> dict[str, Any]:
        raise NotImplementedError

    def _reward_terms(self, evaluation: dict[str, Any]) -> dict[str, float]:
        raise NotImplementedError

    def make_skill(self):
        """The task's keypoint controller, an object with ``run() -> dict``."""
        raise NotImplementedError
