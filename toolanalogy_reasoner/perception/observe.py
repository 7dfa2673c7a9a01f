"""Observing a novel object: one depth view in the task scene, back-projected to a point cloud.

:func:`observe_object` builds the task's env with the candidate as its tool, resets it with a
seed (the task draws where the object lies), renders a depth image and a segmentation image
with MuJoCo, and back-projects the object's pixels to world-frame points. Only that partial,
single-view cloud (with the camera that took it and the raw depth image) leaves the function:
the reasoner never sees the object's mesh, mass, dimensions or label.

Cameras. By default the object is seen by a *close-up* camera derived from the task's own fixed
point-cloud camera (``env.pointcloud_camera``, e.g. ``"overview"``), in two steps, as a robot
with a zoom or a movable head camera would:

1. find the object in the fixed camera's segmentation image and take the centroid of its
   back-projected pixels;
2. put a camera on the same line of sight, aimed at that centroid, start 0.4 m from it and back
   off by 25 % until the object's silhouette no longer touches the image border (at most 6 m).

So the viewing *direction* is the task's, while the object fills the image (the fixed overview
camera sees a stick on the table as a few hundred pixels at 320 x 240; the close-up sees
thousands). Pass ``camera="overview"`` (any camera name of the task model) to use a fixed
camera as it is, or a :class:`CameraPose` for any other viewpoint.

The robot is part of the scene and may hide parts of the object (as it would for a real
camera), with one exception: Spot stands *on* the reach task's platform after ``reset``, so for
Spot tasks Spot is moved to its parking spot in a copy of the state before rendering (a
kinematic change for the picture only; the physics state is not touched).

Pixels are the object's by the segmentation render (the task's tool geoms), which stands in for
an instance segmentation of the camera image. Optional Gaussian depth noise comes from an
explicit generator seeded by ``seed``.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

import toolanalogy_envs  # noqa: F401  (sets MUJOCO_GL for headless rendering before mujoco loads)

# isort: split
import gymnasium as gym
import mujoco

from toolanalogy_envs import spot
from toolanalogy_envs.errors import UnknownNameError
from toolanalogy_envs.spot import SpotToolEnv
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["CameraPose", "Observation", "PerceptionError", "observe_env", "observe_object"]

_START_DISTANCE = 0.4  # [m] first close-up distance from the object's centroid
_MAX_DISTANCE = 6.0  # [m] farthest close-up distance tried
_BACK_OFF = 1.25  # close-up distance growth factor per try
_BORDER = 2  # [px] an object pixel this close to the image edge counts as cut off
_CLOSEUP_FOVY = 45.0  # [deg] vertical field of view of the close-up camera
_SUPPORT_WINDOW = 0.25  # [m] horizontal margin around the object used to find the support plane
_SPOT_AWAY = (-2.5, 0.0, 0.46)  # [m] where Spot is put for the picture (its parking spot)


class PerceptionError(ReasonerError, ValueError):
    """The object cannot be observed or measured as asked (not visible, not graspable...)."""


@dataclasses.dataclass(frozen=True)
class CameraPose:
    """A pinhole camera in the world frame (MuJoCo / OpenGL convention).

    Attributes:
        position: Optical centre (3,) [m].
        rotation: Camera-to-world rotation (3, 3); its columns are the camera's x (image right),
            y (image up) and z axes; the camera looks along -z.
        fovy: Vertical field of view [deg].
        width: Image width [px].
        height: Image height [px].
    """

    position: np.ndarray
    rotation: np.ndarray
    fovy: float
    width: int
    height: int

    @property
    def forward(self) -> np.ndarray:
        """Viewing direction (3,), a unit vector."""
        return -self.rotation[:, 2]

    @property
    def intrinsics(self) -> np.ndarray:
        """The (3, 3) pinhole matrix K [px] (square pixels, principal point at the centre)."""
        f = 0.5 * self.height / np.tan(0.5 * np.deg2rad(self.fovy))
        return np.array(
            [[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]]
        )

    @classmethod
    def look_at(
        cls,
        eye: np.ndarray,
        target: np.ndarray,
        *,
        fovy: float = _CLOSEUP_FOVY,
        width: int = 320,
        height: int = 240,
    ) -> CameraPose:
        """A camera at ``eye`` (3,) [m] looking at ``target`` (3,) [m], image up towards +z.

        Raises:
            PerceptionError: If eye and target coincide, or the view is straight up or down.
        """
        eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
        forward = target - eye
        norm = np.linalg.norm(forward)
        if norm < 1e-9:
            raise PerceptionError("a camera's eye and target must differ")
        forward /= norm
        right = np.cross(forward, [0.0, 0.0, 1.0])
        if np.linalg.norm(right) < 1e-6:
            raise PerceptionError(
                "a look-at camera cannot look straight up or down (its image 'up' is "
                "undefined); tilt it a little"
            )
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        rotation = np.column_stack([right, up, -forward])
        return cls(eye, rotation, float(fovy), int(width), int(height))

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (n, 3) [m] to pixels.

        Returns:
            ``(uv, depth)``: pixel coordinates (n, 2) (column, row; row 0 at the top) and depth
            along the optical axis (n,) [m] (<= 0 behind the camera).
        """
        cam = (np.asarray(points, dtype=float) - self.position) @ self.rotation
        depth = -cam[:, 2]
        k = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = k[0, 2] + k[0, 0] * cam[:, 0] / depth
            v = k[1, 2] - k[1, 1] * cam[:, 1] / depth
        return np.stack([u, v], axis=1), depth

    def back_project(self, depth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """World points (n, 3) [m] of the pixels of a depth image (h, w) [m] selected by mask."""
        h, w = depth.shape
        if (w, h) != (self.width, self.height):
            raise PerceptionError(
                f"depth image is {w}x{h} px, the camera is {self.width}x{self.height} px"
            )
        v, u = np.nonzero(np.ones_like(depth, dtype=bool) if mask is None else mask)
        z = depth[v, u].astype(float)
        k = self.intrinsics
        cam = np.stack([(u - k[0, 2]) * z / k[0, 0], -(v - k[1, 2]) * z / k[1, 1], -z], axis=1)
        return cam @ self.rotation.T + self.position


@dataclasses.dataclass(frozen=True)
class Observation:
    """A single-view, partial point cloud of an object in a task scene.

    Attributes:
        points: (n, 3) [m] world-frame points on the visible surface of the object.
        camera: The camera that saw them.
        depth: The full depth image (h, w) [m] of that camera (object and background), for
            visibility reasoning (e.g. :func:`~toolanalogy_reasoner.perception.complete_symmetric`).
        mask: (h, w) bool, the object's pixels in ``depth``.
        support_height: Height [m] of the horizontal surface the object rests on, estimated
            from the background pixels around it (the table top or the floor).
        seed: The env reset seed (it decides where the task put the object).
        task: Task name (``"pull"``, ``"scoop"``, ``"reach"``).
        n_visible: Object pixels in the image, before resampling to ``n`` points.
    """

    points: np.ndarray
    camera: CameraPose
    depth: np.ndarray
    mask: np.ndarray
    support_height: float
    seed: int
    task: str
    n_visible: int


def _free_camera(pose: CameraPose) -> mujoco.MjvCamera:
    """A MuJoCo free camera with the pose's position and viewing direction (no roll)."""
    f = pose.forward
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance = 1.0
    cam.lookat[:] = pose.position + f
    cam.azimuth = float(np.degrees(np.arctan2(f[1], f[0])))
    cam.elevation = float(np.degrees(np.arcsin(np.clip(f[2], -1.0, 1.0))))
    return cam


class _Shooter:
    """Renders depth + segmentation of one state with one renderer."""

    def __init__(self, env: Any, data: mujoco.MjData) -> None:
        self.env, self.model, self.data = env, env.model, data
        self.width, self.height = env.width, env.height
        self.renderer = mujoco.Renderer(self.model, self.height, self.width)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 1

    def close(self) -> None:
        self.renderer.close()

    def _render(self, camera: Any, kind: str) -> np.ndarray:
        r = self.renderer
        if kind == "depth":
            r.enable_depth_rendering()
        else:
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=camera, scene_option=self.option)
            image = r.render()
        finally:
            r.disable_depth_rendering()
            r.disable_segmentation_rendering()
        if kind == "depth":
            return image.astype(np.float64)
        ids = image[..., 0].astype(np.int64)
        ids[image[..., 1] != mujoco.mjtObj.mjOBJ_GEOM] = -1
        return ids

    def pose_of(self, camera: Any) -> CameraPose:
        """The pose MuJoCo renders ``camera`` (a name or a free camera) with."""
        self.renderer.update_scene(self.data, camera=camera, scene_option=self.option)
        gl = self.renderer.scene.camera
        pos = 0.5 * (np.asarray(gl[0].pos) + np.asarray(gl[1].pos))
        forward, up = np.asarray(gl[0].forward, float), np.asarray(gl[0].up, float)
        right = np.cross(forward, up)
        fovy = 2.0 * np.degrees(np.arctan(gl[0].frustum_top / gl[0].frustum_near))
        rot = np.column_stack([right / np.linalg.norm(right), up / np.linalg.norm(up), -forward])
        return CameraPose(pos, rot, float(fovy), self.width, self.height)

    def shoot(self, camera: Any) -> tuple[CameraPose, np.ndarray, np.ndarray]:
        """(pose, depth (h, w) [m], object mask (h, w))."""
        pose = self.pose_of(camera)
        depth = self._render(camera, "depth")
        seg = self._render(camera, "seg")
        far = self.model.stat.extent * self.model.vis.map.zfar * 0.99
        mask = np.isin(seg, self.env.tool_geom_ids) & (depth < far) & (depth > 0)
        return pose, depth, mask


def _touches_border(mask: np.ndarray) -> bool:
    b = _BORDER
    return bool(mask[:b].any() or mask[-b:].any() or mask[:, :b].any() or mask[:, -b:].any())


def _support_height(points_bg: np.ndarray, object_points: np.ndarray) -> float:
    """Height of the dominant horizontal surface among background points near the object."""
    lo = object_points[:, :2].min(axis=0) - _SUPPORT_WINDOW
    hi = object_points[:, :2].max(axis=0) + _SUPPORT_WINDOW
    near = points_bg[np.all((points_bg[:, :2] >= lo) & (points_bg[:, :2] <= hi), axis=1)]
    near = near[near[:, 2] <= object_points[:, 2].min() + 0.01]
    if len(near) < 20:
        return float(object_points[:, 2].min())
    z = near[:, 2]
    hist, edges = np.histogram(z, bins=np.arange(z.min() - 0.001, z.max() + 0.002, 0.002))
    i = int(np.argmax(hist))
    in_bin = z[(z >= edges[i]) & (z < edges[i + 1] + 1e-12)]
    return float(np.median(in_bin))


def _clear_view(env: Any, data: mujoco.MjData) -> None:
    """Move a robot that stands on the object out of the picture (Spot on the platform)."""
    if isinstance(env, SpotToolEnv):
        joint = env.model.joint("freejoint").id  # Spot's floating base
        adr = env.model.jnt_qposadr[joint]
        data.qpos[adr:adr + 3] = getattr(spot, "_PARK_POS", _SPOT_AWAY)
        data.qpos[adr + 3:adr + 7] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mj_kinematics(env.model, data)
    mujoco.mj_camlight(env.model, data)


def observe_object(
    task: str,
    tool: Any,
    *,
    seed: int,
    n_points: int = 2048,
    camera: str | CameraPose | None = None,
    width: int = 320,
    height: int = 240,
    depth_noise: float = 0.0,
) -> Observation:
    """Observe a candidate object with one depth camera in a task scene.

    Args:
        task: Task name (``"pull"``, ``"scoop"``, ``"reach"``) or env id.
        tool: The candidate: a ``toolanalogy_envs.Tool``, a registered name or a tool file. It
            only populates the simulated scene; nothing of it but the rendered pixels is used.
        seed: Env reset seed (where the task puts the object) and seed of the point sampling
            and of the depth noise.
        n_points: Points returned (>= 1), drawn without replacement from the object's pixels
            (with replacement when fewer are visible).
        camera: None for the auto-framed close-up on the task camera's line of sight (see the
            module docstring); a camera name of the task model (``"overview"``) for that fixed
            camera; or a :class:`CameraPose` (its width and height must match).
        width: Image width [px].
        height: Image height [px].
        depth_noise: Standard deviation of Gaussian noise added to each depth pixel [m].

    Returns:
        The :class:`Observation`, points (n_points, 3) [m] in the world frame.

    Raises:
        PerceptionError: If the object is not visible, or on bad arguments.
        UnknownNameError: On an unknown task, tool or camera name.
    """
    if n_points < 1:
        raise PerceptionError(f"n_points must be >= 1, got {n_points}")
    if depth_noise < 0:
        raise PerceptionError(f"depth_noise must be >= 0 [m], got {depth_noise}")
    if isinstance(camera, CameraPose) and (camera.width, camera.height) != (width, height):
        raise PerceptionError(
            f"the camera pose is {camera.width}x{camera.height} px but the image is "
            f"{width}x{height}; pass width/height matching the pose"
        )
    spec = lookup_task(task)
    env_id, task_name = spec.env_id, spec.name
    rng = np.random.default_rng(seed)
    env: Any = gym.make(env_id, tool=tool, render_mode="depth_array", width=width,
                        height=height, visual_meshes=False).unwrapped
    try:
        env.reset(seed=seed)
        data = copy.copy(env.data)
        _clear_view(env, data)
        shooter = _Shooter(env, data)
        try:
            if isinstance(camera, str):
                names = [env.model.camera(i).name for i in range(env.model.ncam)]
                if camera not in names:
                    raise UnknownNameError("camera", camera, names)
                pose, depth, mask = shooter.shoot(camera)
            elif isinstance(camera, CameraPose):
                env.model.vis.global_.fovy = camera.fovy
                pose, depth, mask = shooter.shoot(_free_camera(camera))
            elif camera is None:
                pose, depth, mask = _close_up(env, shooter)
            else:
                raise PerceptionError(
                    f"camera must be None, a camera name or a CameraPose, got "
                    f"{type(camera).__name__}"
                )
        finally:
            shooter.close()
    finally:
        env.close()
    n_visible = int(mask.sum())
    if n_visible == 0:
        raise PerceptionError(
            f"the object is not visible from the camera in the {task_name} scene (seed {seed}); "
            "use another camera or pose"
        )
    if depth_noise > 0:
        depth = depth + rng.normal(0.0, depth_noise, size=depth.shape) * (depth > 0)
    depth.setflags(write=False)
    mask.setflags(write=False)
    points = pose.back_project(depth, mask)
    support = _support_height(pose.back_project(depth, ~mask), points)
    idx = rng.choice(len(points), size=n_points, replace=len(points) < n_points)
    return Observation(
        points=points[np.sort(idx)],
        camera=pose,
        depth=depth,
        mask=mask,
        support_height=support,
        seed=int(seed),
        task=task_name,
        n_visible=n_visible,
    )


def observe_env(env: Any) -> tuple[np.ndarray, float, np.ndarray]:
    """One close-up depth view of an env's object in its current state.

    The same auto-framed close-up as :func:`observe_object` (module docstring), for an env
    that is already built and reset (e.g. the weighing scene of
    :mod:`~toolanalogy_reasoner.perception.mass`); the physics state is not touched.

    Args:
        env: An unwrapped ToolEnv (its ``width`` and ``height`` set the image size).

    Returns:
        ``(points, support_height, camera_position)``: every object pixel back-projected,
        (n, 3) [m] world frame; the height [m] of the surface the object rests on; and the
        camera's position (3,) [m].

    Raises:
        PerceptionError: If the object is not visible.
    """
    data = copy.copy(env.data)
    _clear_view(env, data)
    shooter = _Shooter(env, data)
    try:
        pose, depth, mask = _close_up(env, shooter)
    finally:
        shooter.close()
    points = pose.back_project(depth, mask)
    return points, _support_height(pose.back_project(depth, ~mask), points), pose.position


def _close_up(env: Any, shooter: _Shooter) -> tuple[CameraPose, np.ndarray, np.ndarray]:
    """Find the object with the task's fixed camera, then frame it with a closer camera."""
    fixed = env.pointcloud_camera
    pose, depth, mask = shooter.shoot(fixed)
    if not mask.any():
        raise PerceptionError(
            f"the object is not visible from the task camera {fixed!r}, so it cannot be framed; "
            "pass camera=<a CameraPose> that sees it"
        )
    centroid = pose.back_project(depth, mask).mean(axis=0)
    direction = centroid - pose.position
    direction /= np.linalg.norm(direction)
    env.model.vis.global_.fovy = _CLOSEUP_FOVY
    distance = _START_DISTANCE
    while True:
        candidate = CameraPose.look_at(
            centroid - distance * direction, centroid, fovy=_CLOSEUP_FOVY,
            width=shooter.width, height=shooter.height,
        )
        shot = shooter.shoot(_free_camera(candidate))
        if not _touches_border(shot[2]) or distance * _BACK_OFF > _MAX_DISTANCE:
            return shot
        distance *= _BACK_OFF
