"""The simulator's side of a depth camera: render depth, the object mask and the workspace map.

Only a candidate's scene (:mod:`~toolanalogy_reasoner.perception.scene`) and the ideal
weighing use this module; the reasoner receives what they make of it, a
:class:`~toolanalogy_reasoner.perception.camera.DepthFrame`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import toolanalogy_envs  # noqa: F401  (sets MUJOCO_GL for headless rendering before mujoco loads)

# isort: split
import mujoco

from toolanalogy_envs import spot
from toolanalogy_envs.spot import SpotToolEnv
from toolanalogy_reasoner.perception.camera import CameraPose

__all__ = ["Shooter", "clear_view", "free_camera"]

_SPOT_AWAY = (-2.5, 0.0, 0.46)  # [m] where Spot is put for the picture (its parking spot)
_HIDDEN_GROUP = 5  # geom group the map render leaves out (unused by the task models)


def free_camera(pose: CameraPose) -> mujoco.MjvCamera:
    """A MuJoCo free camera with the pose's position and viewing direction (no roll)."""
    f = pose.forward
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance = 1.0
    cam.lookat[:] = pose.position + f
    cam.azimuth = float(np.degrees(np.arctan2(f[1], f[0])))
    cam.elevation = float(np.degrees(np.arcsin(np.clip(f[2], -1.0, 1.0))))
    return cam


def clear_view(env: Any, data: mujoco.MjData) -> None:
    """Move a robot that stands on the object out of the picture (Spot on the platform)."""
    if isinstance(env, SpotToolEnv):
        joint = env.model.joint("freejoint").id  # Spot's floating base
        adr = env.model.jnt_qposadr[joint]
        data.qpos[adr:adr + 3] = getattr(spot, "_PARK_POS", _SPOT_AWAY)
        data.qpos[adr + 3:adr + 7] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mj_kinematics(env.model, data)
    mujoco.mj_camlight(env.model, data)


def map_hidden_geoms(env: Any, movables: bool = False) -> np.ndarray:
    """Geom ids (k,) a workspace map does not hold: the candidate's and, unless ``movables``,
    those of movable bodies (free-floating bodies other than the robot: a puck, candies, a
    bottle)."""
    m = env.model
    if movables:
        return np.asarray(env.tool_geom_ids, dtype=int)
    robot_root = m.joint("freejoint").id if isinstance(env, SpotToolEnv) else -1
    movable = {int(m.jnt_bodyid[j]) for j in range(m.njnt)
               if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and j != robot_root}
    hidden = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in movable]
    return np.union1d(np.asarray(hidden, dtype=int), env.tool_geom_ids).astype(int)


class Shooter:
    """Renders depth + segmentation of one state with one renderer.

    Args:
        env: An unwrapped ToolEnv.
        data: The state to render (a copy of ``env.data``, possibly with the robot moved).
    """

    def __init__(self, env: Any, data: mujoco.MjData) -> None:
        self.env, self.model, self.data = env, env.model, data
        self.width, self.height = env.width, env.height
        self.renderer = mujoco.Renderer(self.model, self.height, self.width)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 1

    def close(self) -> None:
        self.renderer.close()

    def _render(self, camera: Any, kind: str, option: mujoco.MjvOption | None = None
                ) -> np.ndarray:
        r = self.renderer
        if kind == "depth":
            r.enable_depth_rendering()
        else:
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=camera, scene_option=option or self.option)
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

    @property
    def far(self) -> float:
        """Depth [m] at and beyond which a pixel saw nothing (the far clipping plane)."""
        return float(self.model.stat.extent * self.model.vis.map.zfar * 0.99)

    def shoot(self, camera: Any) -> tuple[CameraPose, np.ndarray, np.ndarray]:
        """(pose, depth (h, w) [m], object mask (h, w))."""
        pose = self.pose_of(camera)
        depth = self._render(camera, "depth")
        seg = self._render(camera, "seg")
        mask = np.isin(seg, self.env.tool_geom_ids) & (depth < self.far) & (depth > 0)
        return pose, depth, mask

    def map_depth(self, camera: Any, movables: bool = False) -> np.ndarray:
        """Depth (h, w) [m] of the scene without the geoms of :func:`map_hidden_geoms` (the
        movable bodies in view with ``movables``); 0 where nothing is in view."""
        hidden = map_hidden_geoms(self.env, movables)
        groups = self.model.geom_group[hidden].copy()
        option = mujoco.MjvOption()
        option.geomgroup[:] = 1
        option.geomgroup[_HIDDEN_GROUP] = 0
        self.model.geom_group[hidden] = _HIDDEN_GROUP
        try:
            depth = self._render(camera, "depth", option)
        finally:
            self.model.geom_group[hidden] = groups
        return np.where((depth > 0) & (depth < self.far), depth, 0.0)
