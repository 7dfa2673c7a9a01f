"""Observing a candidate: one depth view of its scene, back-projected to a point cloud.

:func:`observe` looks at a candidate through its scene handle
(:class:`~toolanalogy_reasoner.perception.scene.CandidateScene`): it asks the handle for depth
frames, finds the candidate's pixels in them and back-projects those to world-frame points.
Only that partial, single-view cloud (with the camera that took it and the depth image) leaves
the function: the reasoner never sees the object's mesh, mass, dimensions or label.
:func:`observe_object` is the same for a tool put into a task scene by the caller.

Cameras. By default the object is seen by a *close-up* camera derived from the scene's own fixed
point-cloud camera (``"overview"``), in two steps, as a robot with a zoom or a movable head
camera would:

1. find the object in the fixed camera's image and take the centroid of its back-projected
   pixels (with realistic sensing the fixed camera holds still for 8 frames, a quarter of a
   second at 30 Hz, and averages them: a 1.2 cm stick on a table 1.8 m away stands only 2.5
   axial standard deviations above it in one frame, 7 in the average);
2. put a camera on the same line of sight, aimed at that centroid, start 0.4 m from it and back
   off by 25 % until the object's silhouette no longer touches the image border (at most 6 m).
   This close-up, the one the fit uses, is a single frame.

So the viewing *direction* is the task's, while the object fills the image (the fixed overview
camera sees a stick on the table as a few hundred pixels at 320 x 240; the close-up sees
thousands). Pass ``camera="overview"`` (any camera name of the task model) to use a fixed
camera as it is, or a :class:`CameraPose` for any other viewpoint.

Which pixels are the object's depends on the scene's sensing
(:class:`~toolanalogy_reasoner.perception.sensors.Sensing`):

* realistic (the default of ``toolanalogy select`` and the benchmark): the depth is the depth
  model's (:mod:`~toolanalogy_reasoner.perception.sensors`), and the object is found by change
  detection against the workspace map, a RANSAC support plane and clustering
  (:func:`~toolanalogy_reasoner.perception.segment.segment_candidate`), which also gives the
  support height;
* ideal: exact depth, the simulator's segmentation render as the object mask, and the support
  height from a histogram of the background pixels around the object (the behaviour before
  realistic sensing, kept to reproduce old figures). Optional Gaussian depth noise
  (``depth_noise``) applies here only.

The robot is part of the scene and may hide parts of the object (as it would for a real
camera), with one exception: Spot stands *on* the reach task's platform after ``reset``, so for
Spot tasks Spot is moved to its parking spot for the picture (see
:func:`~toolanalogy_reasoner.perception.render.clear_view`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from toolanalogy_reasoner.perception.camera import (
    _CLOSEUP_FOVY,
    CameraPose,
    DepthFrame,
    ObjectNotObservedError,
    PerceptionError,
)
from toolanalogy_reasoner.perception.segment import segment_candidate
from toolanalogy_reasoner.perception.sensors import IDEAL, Sensing

if TYPE_CHECKING:
    from toolanalogy_reasoner.perception.scene import CandidateScene

__all__ = ["CameraPose", "ObjectNotObservedError", "Observation", "PerceptionError", "observe",
           "observe_env", "observe_object"]

_START_DISTANCE = 0.4  # [m] first close-up distance from the object's centroid
_MAX_DISTANCE = 6.0  # [m] farthest close-up distance tried
_BACK_OFF = 1.25  # close-up distance growth factor per try
_BORDER = 2  # [px] an object pixel this close to the image edge counts as cut off
_SUPPORT_WINDOW = 0.25  # [m] horizontal margin around the object used to find the support plane
_SEARCH_FRAMES = 8  # frames the fixed camera averages to find the object (realistic sensing)


@dataclasses.dataclass(frozen=True)
class Observation:
    """A single-view, partial point cloud of an object in a task scene.

    Attributes:
        points: (n, 3) [m] world-frame points on the visible surface of the object.
        camera: The camera that saw them.
        depth: The full depth image (h, w) [m] of that camera (object and background), for
            visibility reasoning (e.g. :func:`~toolanalogy_reasoner.perception.complete_symmetric`);
            0 where a realistic sensor returned nothing.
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


def observe(
    scene: CandidateScene,
    *,
    seed: int,
    n_points: int | None = 2048,
    camera: str | CameraPose | None = None,
    where: str = "task",
    depth_noise: float = 0.0,
) -> Observation:
    """Observe a candidate with one depth camera, through its scene handle.

    Args:
        scene: The candidate's scene handle.
        seed: Scene seed (where the task puts the object) and seed of the point sampling, the
            depth noise and the segmentation's RANSAC.
        n_points: Points returned (>= 1), drawn without replacement from the object's pixels
            (with replacement when fewer are visible); None returns every object pixel.
        camera: None for the auto-framed close-up on the scene camera's line of sight (module
            docstring); a camera name of the scene (``"overview"``) for that fixed camera; or a
            :class:`CameraPose` (its image size must be the scene's).
        where: ``"task"`` (the task scene) or ``"weighing"`` (the weighing scene).
        depth_noise: Ideal sensing only: standard deviation [m] of Gaussian noise added to each
            depth pixel.

    Returns:
        The :class:`Observation`, points (n_points, 3) [m] in the world frame.

    Raises:
        ObjectNotObservedError: If the object is not visible (a :class:`PerceptionError`).
        PerceptionError: On bad arguments.
        UnknownNameError: On an unknown camera name.
    """
    if n_points is not None and n_points < 1:
        raise PerceptionError(f"n_points must be >= 1, got {n_points}")
    if depth_noise < 0:
        raise PerceptionError(f"depth_noise must be >= 0 [m], got {depth_noise}")
    sensing = scene.sensing
    if depth_noise > 0 and not sensing.ideal:
        raise PerceptionError("depth_noise adds Gaussian noise to ideal depth; realistic sensing "
                              "has its own depth model (perception.sensors.DepthNoise)")
    if isinstance(camera, CameraPose) and (camera.width, camera.height) != scene.image_size:
        raise PerceptionError(
            f"the camera pose is {camera.width}x{camera.height} px but the image is "
            f"{scene.image_size[0]}x{scene.image_size[1]}; pass a pose of the scene's size"
        )
    if camera is not None and not isinstance(camera, str | CameraPose):
        raise PerceptionError(
            f"camera must be None, a camera name or a CameraPose, got {type(camera).__name__}"
        )
    rng = np.random.default_rng(seed)
    look = _Looker(scene, seed, where)
    frame, mask, support = look.close_up() if camera is None else look.shot(camera)
    n_visible = int(mask.sum())
    if n_visible == 0:
        raise ObjectNotObservedError(
            f"the object is not visible from the camera in the {scene.task} scene (seed "
            f"{seed}); use another camera or pose"
        )
    pose, depth = frame.camera, frame.depth
    if depth_noise > 0:
        depth = depth + rng.normal(0.0, depth_noise, size=depth.shape) * (depth > 0)
    depth = np.array(depth)
    depth.setflags(write=False)
    mask.setflags(write=False)
    points = pose.back_project(depth, mask)
    if sensing.ideal:
        support = _support_height(pose.back_project(depth, ~mask), points)
    if n_points is None:
        idx = np.arange(len(points))
    else:
        idx = np.sort(rng.choice(len(points), size=n_points, replace=len(points) < n_points))
    return Observation(points=points[idx], camera=pose, depth=depth, mask=mask,
                       support_height=float(support), seed=int(seed), task=scene.task,
                       n_visible=n_visible)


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
    sensing: Sensing = IDEAL,
) -> Observation:
    """Observe an object the caller puts into a task scene (see :func:`observe`).

    Args:
        task: Task name (``"pull"``, ``"scoop"``, ``"reach"``) or env id.
        tool: The object: a ``toolanalogy_envs.Tool``, a registered name or a tool file. It
            only populates the simulated scene; nothing of it but the rendered pixels is used.
        seed, n_points, camera, depth_noise: As for :func:`observe`.
        width: Image width [px].
        height: Image height [px].
        sensing: :data:`~toolanalogy_reasoner.perception.sensors.IDEAL` (the default here) or
            a realistic :class:`~toolanalogy_reasoner.perception.sensors.Sensing`.

    Raises:
        PerceptionError: If the object is not visible, or on bad arguments.
        UnknownNameError: On an unknown task, tool or camera name.
    """
    from toolanalogy_reasoner.perception.scene import SimulatedScene

    if isinstance(camera, CameraPose) and (camera.width, camera.height) != (width, height):
        raise PerceptionError(
            f"the camera pose is {camera.width}x{camera.height} px but the image is "
            f"{width}x{height}; pass width/height matching the pose"
        )
    with SimulatedScene(tool, task, sensing=sensing, width=width, height=height) as scene:
        return observe(scene, seed=seed, n_points=n_points, camera=camera,
                       depth_noise=depth_noise)


class _Looker:
    """The framing loop's shots in one scene: frames from the handle, the object's pixels."""

    def __init__(self, scene: CandidateScene, seed: int, where: str) -> None:
        self.scene, self.seed, self.where = scene, seed, where
        self.rng = np.random.default_rng([seed, 1])  # the segmentation's RANSAC samples

    def shot(self, camera: str | CameraPose, frames: int = 1
             ) -> tuple[DepthFrame, np.ndarray, float]:
        """A frame (the mean of ``frames``), the object's mask in it (h, w) and the support
        height [m] (NaN when the sensing is ideal: it is then found from the background
        afterwards)."""
        frame = self.scene.capture(self.seed, camera, where=self.where, frames=frames)
        if frame.object_mask is not None:
            return frame, np.array(frame.object_mask), float("nan")
        try:
            seg = segment_candidate(frame, self.scene.sensing.depth, self.rng)
        except PerceptionError:
            return frame, np.zeros(frame.depth.shape, dtype=bool), float("nan")
        return frame, seg.mask, seg.support_height

    def close_up(self) -> tuple[DepthFrame, np.ndarray, float]:
        """Find the object with the scene's fixed camera, then frame it with a closer one."""
        fixed = self.scene.fixed_camera(self.where)
        frame, mask, _ = self.shot(fixed, frames=_SEARCH_FRAMES)
        if not mask.any():
            raise ObjectNotObservedError(
                f"the object is not visible from the task camera {fixed!r}, so it cannot be "
                "framed; pass camera=<a CameraPose> that sees it"
            )
        pose = frame.camera
        centroid = pose.back_project(frame.depth, mask).mean(axis=0)
        direction = centroid - pose.position
        direction /= np.linalg.norm(direction)
        width, height = self.scene.image_size
        distance = _START_DISTANCE
        while True:
            candidate = CameraPose.look_at(
                centroid - distance * direction, centroid, fovy=_CLOSEUP_FOVY,
                width=width, height=height,
            )
            shot = self.shot(candidate)
            if not _touches_border(shot[1]) or distance * _BACK_OFF > _MAX_DISTANCE:
                return shot
            distance *= _BACK_OFF


def observe_env(env: Any) -> tuple[np.ndarray, float, np.ndarray]:
    """One close-up depth view of an env's object in its current state (ideal sensing).

    The same auto-framed close-up as :func:`observe`, for an env that is already built and
    reset (the ideal weighing of :mod:`~toolanalogy_reasoner.perception.mass`), with the
    simulator's mask; the physics state is not touched.

    Args:
        env: An unwrapped ToolEnv (its ``width`` and ``height`` set the image size).

    Returns:
        ``(points, support_height, camera_position)``: every object pixel back-projected,
        (n, 3) [m] world frame; the height [m] of the surface the object rests on; and the
        camera's position (3,) [m].

    Raises:
        PerceptionError: If the object is not visible.
    """
    from toolanalogy_reasoner.perception.scene import EnvScene

    scene = EnvScene(env)
    try:
        frame, mask, _ = _Looker(scene, 0, "task").close_up()
    finally:
        scene.close()
    points = frame.camera.back_project(frame.depth, mask)
    support = _support_height(frame.camera.back_project(frame.depth, ~mask), points)
    return points, support, frame.camera.position


def _touches_border(mask: np.ndarray) -> bool:
    b = _BORDER
    return bool(mask[:b].any() or mask[-b:].any() or mask[:, :b].any() or mask[:, -b:].any())


def _support_height(points_bg: np.ndarray, object_points: np.ndarray) -> float:
    """Height of the dominant horizontal surface among background points near the object
    (ideal sensing)."""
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
