"""Pinhole camera geometry for MuJoCo cameras: depth maps to world-frame point clouds."""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["camera_intrinsics", "depth_to_points"]


def camera_intrinsics(
    model: mujoco.MjModel, camera: str | int, width: int, height: int
) -> np.ndarray:
    """The (3, 3) pinhole matrix K [pixels] of a MuJoCo camera rendered at width x height."""
    cam = model.camera(camera)
    fovy = np.deg2rad(float(cam.fovy[0]))
    f = 0.5 * height / np.tan(0.5 * fovy)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def depth_to_points(
    depth: np.ndarray,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str | int,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Back-project a depth map to world coordinates.

    Args:
        depth: (h, w) distances along the camera's optical axis [m] (MuJoCo depth rendering).
        model, data: The model and the state the depth was rendered from.
        camera: Camera name or id.
        mask: Optional (h, w) bool array of pixels to keep.

    Returns:
        (n, 3) points [m] in the world frame.
    """
    h, w = depth.shape
    k = camera_intrinsics(model, camera, w, h)
    v, u = np.nonzero(np.ones_like(depth, dtype=bool) if mask is None else mask)
    z = depth[v, u]
    # MuJoCo cameras look along -z with y up; image rows grow downwards.
    x_cam = (u - k[0, 2]) * z / k[0, 0]
    y_cam = -(v - k[1, 2]) * z / k[1, 1]
    pts_cam = np.stack([x_cam, y_cam, -z], axis=1)
    cam_id = model.camera(camera).id
    rot = data.cam_xmat[cam_id].reshape(3, 3)
    return pts_cam @ rot.T + data.cam_xpos[cam_id]
