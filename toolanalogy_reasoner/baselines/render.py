"""Images of tools for the vision baselines, rendered in the task scene at a placement seed.

* :func:`render_tool_views`: a tool on its own, as the env placed it at a seed: a top-down and
  an oblique view, each with an RGB image (the tool on a plain background), a segmentation
  mask, a depth map [m], the camera (to project points and back-project pixels) and the tool's
  keypoints in pixels. Everything but the tool is moved out of sight before rendering, so
  nothing (the arm, the table) hides or frames it.
* :func:`render_task_image`: the whole task scene with a tool in it, from the task's
  ``overview`` camera (robot, fixtures, tool), for the VLM prompts.
* :func:`lineup_image`: a captioned grid of several tools' images (matplotlib), the "image of
  all candidates" a VLM ranks.

Renders use MuJoCo's offscreen renderer on the env's own model (one env per tool, built with
``gym.make(env_id, tool=tool)`` and reset with the seed), without shadows or reflections, at
224 x 224 pixels by default. Results are cached per process by (task, tool content, seed,
view, size, framing, appearance), so several baselines ranking the same scene render it once.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import toolanalogy_envs  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

# isort: split
import gymnasium as gym
import mujoco
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from toolanalogy_envs.objects.appearance import tool_appearance
from toolanalogy_reasoner.baselines.base import BaselineError, baseline_task
from toolanalogy_reasoner.errors import ReasonerError

__all__ = [
    "DEFAULT_SIZE",
    "VIEWS",
    "PinholeCamera",
    "RenderError",
    "ToolView",
    "clear_render_cache",
    "composite",
    "lineup_image",
    "render_task_image",
    "render_tool_views",
    "tool_footprint",
]

DEFAULT_SIZE = 224  # [px] square renders: small and quick, and what ViT backbones expect
#: View name -> (elevation, azimuth) [deg] of MuJoCo's free camera. "top" looks straight down
#: with world +x to the right of the image and +y up; "oblique" looks down 35 degrees.
VIEWS: dict[str, tuple[float, float]] = {"top": (-90.0, 90.0), "oblique": (-35.0, 135.0)}
BACKGROUND = (255, 255, 255)  # RGB behind the isolated tool
_FIT_MARGIN = 1.1  # the view is this much wider than the tool (rotated copies still fit)
_CACHE_SIZE = 256  # views (about 0.5 MB each at 224 px)
_CACHE: OrderedDict[tuple, ToolView] = OrderedDict()


class RenderError(ReasonerError, RuntimeError):
    """A tool or a scene could not be rendered (no OpenGL, a tool the env cannot place)."""


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """A perspective camera: world points to pixels and back.

    Pixels are (u, v): u grows to the right, v downwards, (0, 0) is the centre of the top-left
    pixel. The camera looks along ``forward``; ``up`` points to the top of the image.

    Attributes:
        position: Camera centre (3,) [m], world frame.
        forward: Unit viewing direction (3,).
        up: Unit image-up direction (3,).
        focal: Focal length [px] (square pixels).
        width, height: Image size [px].
    """

    position: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    focal: float
    width: int
    height: int

    @property
    def right(self) -> np.ndarray:
        """Unit image-right direction (3,)."""
        return np.cross(self.forward, self.up)

    @property
    def center(self) -> tuple[float, float]:
        """Principal point (cu, cv) [px]."""
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) of world points (n, 3) [m], and their depths (n,) [m] along forward."""
        q = np.atleast_2d(np.asarray(points, dtype=np.float64)) - self.position
        z = q @ self.forward
        cu, cv = self.center
        with np.errstate(divide="ignore", invalid="ignore"):
            u = cu + self.focal * (q @ self.right) / z
            v = cv - self.focal * (q @ self.up) / z
        return np.stack([u, v], axis=-1), z

    def unproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """World points (n, 3) [m] of pixels (n, 2) seen at depths (n,) [m] along forward."""
        uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        cu, cv = self.center
        x = (uv[:, 0] - cu) * z / self.focal
        y = -(uv[:, 1] - cv) * z / self.focal
        return (self.position + z[:, None] * self.forward + x[:, None] * self.right
                + y[:, None] * self.up)


@dataclasses.dataclass(frozen=True, eq=False)
class ToolView:
    """One rendered view of one tool, isolated from the rest of the scene.

    Attributes:
        tool: Tool name.
        view: View name (a key of :data:`VIEWS`).
        rgb: (h, w, 3) uint8: the tool, lit as in the scene, on :data:`BACKGROUND`.
        mask: (h, w) bool: pixels that see the tool.
        depth: (h, w) float32 distances along the camera axis [m]; ``inf`` off the tool.
        camera: The camera the view was rendered with.
        keypoints_px: ``{keypoint: (2,) pixel}`` of every tool keypoint (may lie off the mask:
            keypoints inside or under the tool).
        keypoints_world: ``{keypoint: (3,) [m]}`` in the world frame.
        tool_position: Tool frame origin (3,) [m] in the world.
        tool_rotation: Tool frame rotation (3, 3) in the world.
        span: Width of the view at the tool's centre [m].
    """

    tool: str
    view: str
    rgb: np.ndarray
    mask: np.ndarray
    depth: np.ndarray
    camera: PinholeCamera
    keypoints_px: Mapping[str, np.ndarray]
    keypoints_world: Mapping[str, np.ndarray]
    tool_position: np.ndarray
    tool_rotation: np.ndarray
    span: float

    @property
    def size(self) -> tuple[int, int]:
        """(height, width) [px]."""
        return self.mask.shape

    def nearest_on_mask(self, uv: np.ndarray) -> np.ndarray:
        """The tool pixel (2,) nearest to ``uv`` (u, v) [px]."""
        return _nearest_on_mask(self.mask, np.asarray(uv, dtype=np.float64))

    def pixel_to_world(self, uv: np.ndarray) -> np.ndarray:
        """The world point (3,) [m] seen at pixel ``uv``; off the tool, at its nearest tool pixel
        (the depth is read there, the ray of ``uv`` itself is kept)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(2)
        on = self.nearest_on_mask(uv).astype(int)
        z = float(self.depth[on[1], on[0]])
        return self.camera.unproject(uv[None], np.array([z]))[0]

    def world_to_tool(self, point: np.ndarray) -> np.ndarray:
        """A world point (3,) [m] in the tool frame."""
        return (np.asarray(point, dtype=np.float64) - self.tool_position) @ self.tool_rotation


def _nearest_on_mask(mask: np.ndarray, uv: np.ndarray) -> np.ndarray:
    if not mask.any():
        raise RenderError("the view shows no tool pixel; check the tool's placement")
    h, w = mask.shape
    u = int(np.clip(round(float(uv[0])), 0, w - 1))
    v = int(np.clip(round(float(uv[1])), 0, h - 1))
    if mask[v, u]:
        return np.array([u, v], dtype=np.float64)
    vs, us = np.nonzero(mask)
    i = int(np.argmin((us - uv[0]) ** 2 + (vs - uv[1]) ** 2))
    return np.array([us[i], vs[i]], dtype=np.float64)


def composite(rgb: np.ndarray, mask: np.ndarray,
              background: Sequence[int] = BACKGROUND) -> np.ndarray:
    """``rgb`` (h, w, 3) uint8 with every pixel outside ``mask`` set to ``background``."""
    out = np.array(rgb, dtype=np.uint8, copy=True)
    out[~np.asarray(mask, dtype=bool)] = np.asarray(background, dtype=np.uint8)
    return out


# ----------------------------------------------------------------------------- geometry
def tool_footprint(tool: Any, position: np.ndarray, rotation: np.ndarray) -> dict[str, Any]:
    """Where a placed tool is: world-frame bounding box and radii about its centre.

    Returns:
        ``{"center": (3,), "lo": (3,), "hi": (3,), "radius_xy": float, "radius": float}`` [m];
        radii are the largest horizontal and 3-D distances of a vertex from ``center``.
    """
    vertices = np.asarray(tool.mesh.vertices) @ np.asarray(rotation).T + np.asarray(position)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    center = 0.5 * (lo + hi)
    offsets = vertices - center
    return {"center": center, "lo": lo, "hi": hi,
            "radius_xy": float(np.max(np.linalg.norm(offsets[:, :2], axis=1))),
            "radius": float(np.max(np.linalg.norm(offsets, axis=1)))}


# ----------------------------------------------------------------------------- rendering
def _make_env(env_id: str, tool: Any, *, seed: int, size: int, visual: bool) -> Any:
    try:
        env = gym.make(env_id, tool=tool, visual_meshes=visual, width=size,
                       height=size).unwrapped
        env.reset(seed=seed)
    except ReasonerError:
        raise
    except Exception as exc:  # the env refused the tool: say which and why
        raise RenderError(f"cannot place {getattr(tool, 'name', tool)!r} in {env_id} at seed "
                          f"{seed}: {type(exc).__name__}: {exc}") from exc
    return env


def _renderer(model: Any, height: int, width: int) -> Any:
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # no GL platform: say how to get one
        raise RenderError(f"MuJoCo cannot render offscreen ({type(exc).__name__}: {exc}); set "
                          "MUJOCO_GL=egl (GPU or Mesa's EGL) or MUJOCO_GL=osmesa before "
                          "importing mujoco") from exc


def _plain_flags(scene: Any) -> None:
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0


def _isolate(scene: Any, keep_geoms: set[int]) -> None:
    """Move every scene geom that is not one of ``keep_geoms`` far out of view."""
    for i in range(scene.ngeom):
        geom = scene.geoms[i]
        if not (geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid in keep_geoms):
            geom.pos[:] = (1.0e6, 1.0e6, 1.0e6)


def _free_camera(center: np.ndarray, elevation: float, azimuth: float, distance: float) -> Any:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = center
    cam.elevation = elevation
    cam.azimuth = azimuth
    cam.distance = distance
    return cam


def _camera_model(scene: Any, fovy_deg: float, width: int, height: int) -> PinholeCamera:
    # Each eye sits half the inter-pupillary distance to the side; a mono render uses their mean.
    gl = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])
    forward = np.array(gl.forward, dtype=np.float64)
    up = np.array(gl.up, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    up -= forward * (up @ forward)
    up /= np.linalg.norm(up)
    focal = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return PinholeCamera(position=np.array(gl.pos, dtype=np.float64), forward=forward, up=up,
                         focal=focal, width=width, height=height)


def _render_views(env: Any, views: Sequence[str], size: int, span: float | None) -> dict:
    position, rotation = env.tool_pose()
    foot = tool_footprint(env.tool, position, rotation)
    fovy = float(env.model.vis.global_.fovy)
    half_tan = math.tan(math.radians(fovy) / 2.0)
    keep = {int(g) for g in env.tool_geom_ids}
    keypoints_world = env.tool_keypoints_world()
    option = mujoco.MjvOption()
    out: dict[str, ToolView] = {}
    renderer = _renderer(env.model, size, size)
    try:
        for view in views:
            elevation, azimuth = VIEWS[view]
            if view == "top":
                width_m = span if span is not None else 2.0 * _FIT_MARGIN * foot["radius_xy"]
                # the tool's top face (not its centre) is framed, so tall tools fit too
                distance = float(foot["hi"][2] - foot["center"][2]) + 0.5 * width_m / half_tan
            else:
                width_m = span if span is not None else 2.0 * _FIT_MARGIN * foot["radius"]
                distance = (0.5 * width_m / half_tan if span is not None
                            else _FIT_MARGIN * foot["radius"] / math.sin(math.radians(fovy) / 2))
            cam = _free_camera(foot["center"], elevation, azimuth, distance)
            renderer.update_scene(env.data, camera=cam, scene_option=option)
            _plain_flags(renderer.scene)
            _isolate(renderer.scene, keep)
            rgb = renderer.render().copy()
            renderer.enable_depth_rendering()
            depth = renderer.render().astype(np.float32)
            renderer.disable_depth_rendering()
            renderer.enable_segmentation_rendering()
            seg = renderer.render()
            renderer.disable_segmentation_rendering()
            mask = (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[..., 0], list(keep))
            camera = _camera_model(renderer.scene, fovy, size, size)
            depth = np.where(mask, depth, np.float32(np.inf))
            names = list(keypoints_world)
            px, _z = camera.project(np.array([keypoints_world[k] for k in names]))
            out[view] = ToolView(
                tool=env.tool.name, view=view, rgb=composite(rgb, mask), mask=mask, depth=depth,
                camera=camera, keypoints_px={k: px[i] for i, k in enumerate(names)},
                keypoints_world={k: np.asarray(v, dtype=np.float64)
                                 for k, v in keypoints_world.items()},
                tool_position=position, tool_rotation=rotation, span=float(width_m))
    finally:
        renderer.close()
    return out


def render_tool_views(
    task: str,
    tool: Any,
    *,
    seed: int,
    views: Sequence[str] = ("top", "oblique"),
    size: int = DEFAULT_SIZE,
    span: float | None = None,
    cache: bool = True,
) -> dict[str, ToolView]:
    """Render a tool on its own, where the task's env puts it at ``seed``.

    Args:
        task: Task name or env id.
        tool: The tool (or a registered tool name).
        seed: Placement seed (the env's reset seed).
        views: Names from :data:`VIEWS`.
        size: Image side [px].
        span: Width the view covers at the tool's centre [m]: the same for several tools keeps
            one metric scale across their images. None fits each view to the tool (the top view
            leaves room for the tool to be turned about its centre and still fit).
        cache: Reuse an identical earlier render from this process.

    Returns:
        ``{view: ToolView}``.

    Raises:
        BaselineError: An unknown view, or a bad size or span.
        RenderError: The scene could not be built or rendered.
    """
    env_id = baseline_task(task).env_id
    unknown = [v for v in views if v not in VIEWS]
    if unknown:
        raise BaselineError(f"unknown views {unknown}; valid: {', '.join(VIEWS)}")
    if not (isinstance(size, (int, np.integer)) and 16 <= size <= 2048):
        raise BaselineError(f"size must be an int of 16 to 2048 pixels, got {size!r}")
    if span is not None and not (math.isfinite(span) and span > 0):
        raise BaselineError(f"span must be a positive width in metres or None, got {span!r}")
    if isinstance(tool, str):
        tool = toolanalogy_envs.make_tool(tool)
    look = json.dumps(tool_appearance(tool).to_json(), sort_keys=True)  # colours are not hashed
    base = (env_id, tool.content_hash, tool.name, look, int(seed), int(size),
            None if span is None else round(float(span), 6))
    missing = [v for v in dict.fromkeys(views) if not (cache and (*base, v) in _CACHE)]
    if missing:
        env = _make_env(env_id, tool, seed=int(seed), size=int(size), visual=False)
        try:
            fresh = _render_views(env, tuple(missing), int(size), span)
        finally:
            env.close()
        if cache:
            for view, result in fresh.items():
                _CACHE[(*base, view)] = result
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
    else:
        fresh = {}
    out = {}
    for view in views:
        if view in fresh:
            out[view] = fresh[view]
        else:
            _CACHE.move_to_end((*base, view))
            out[view] = _CACHE[(*base, view)]
    return out


def clear_render_cache() -> None:
    """Forget every cached render."""
    _CACHE.clear()
    _task_image.cache_clear()


def render_task_image(task: str, tool: Any, *, seed: int, width: int = 320,
                      height: int = 240) -> np.ndarray:
    """The whole task scene with ``tool`` placed at ``seed``, from the ``overview`` camera.

    Args:
        task: Task name or env id.
        tool: The tool shown in the scene (usually the source tool).
        seed: Placement seed.
        width, height: Image size [px].

    Returns:
        (height, width, 3) uint8 RGB, with the robot's visual meshes and shadows.
    """
    env_id = baseline_task(task).env_id
    if isinstance(tool, str):
        tool = toolanalogy_envs.make_tool(tool)
    return _task_image(env_id, tool, tool.content_hash, int(seed), int(width), int(height)).copy()


@functools.lru_cache(maxsize=16)
def _task_image(env_id: str, tool: Any, _hash: str, seed: int, width: int,
                height: int) -> np.ndarray:
    env = _make_env(env_id, tool, seed=seed, size=max(width, height), visual=True)
    try:
        renderer = _renderer(env.model, height, width)
        try:
            renderer.update_scene(env.data, camera=env.render_camera)
            image = renderer.render().copy()
        finally:
            renderer.close()
    finally:
        env.close()
    image.setflags(write=False)
    return image


# ----------------------------------------------------------------------------- lineup
def lineup_image(images: Mapping[str, np.ndarray], *, title: str | None = None,
                 columns: int | None = None, cell: int = DEFAULT_SIZE) -> np.ndarray:
    """A grid of captioned images, e.g. every candidate tool with its name.

    Args:
        images: ``{caption: (h, w, 3) uint8 image}``, laid out in this order.
        title: Optional line above the grid.
        columns: Grid columns; default about the square root of the count.
        cell: Side of one cell [px].

    Returns:
        (H, W, 3) uint8 RGB.
    """
    if not images:
        raise BaselineError("lineup_image needs at least one image")
    n = len(images)
    cols = int(columns or math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    dpi = 100
    caption_in = 0.28
    fig = Figure(figsize=(cols * cell / dpi, rows * (cell / dpi + caption_in)
                          + (0.35 if title else 0.0)), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (caption, image) in zip(axes.ravel(), images.items(), strict=False):
        ax.imshow(np.asarray(image))
        ax.set_title(str(caption), fontsize=9, pad=2)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(pad=0.3)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[..., :3])
