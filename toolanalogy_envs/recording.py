"""Recording rollouts: frames from a fixed camera while the physics runs, videos, contact sheets.

A :class:`FrameRecorder` attached to an env (:meth:`~toolanalogy_envs.base.ToolEnv.record`)
renders one frame every ``1 / fps`` seconds of simulated time, however the controller steps
the physics, so a skill's rollout becomes a video at real-time speed. :func:`write_video`
writes GIF (Pillow) or MP4 (``pip install "toolanalogy[video]"``, imageio with its ffmpeg);
:func:`contact_sheet` tiles a few frames into one PNG, which beats a video in a report.
Rendering never touches the simulation state, so a recorded rollout is the same rollout.
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence

import numpy as np

from toolanalogy_envs.errors import ToolAnalogyError

__all__ = ["FrameRecorder", "contact_sheet", "write_video"]

VIDEO_FORMATS = (".gif", ".mp4")


class FrameRecorder:
    """Collects rgb frames (h, w, 3) uint8 of one camera at a fixed simulated frame rate.

    Args:
        env: The (unwrapped) env whose physics is recorded.
        fps: Frames per simulated second.
        camera: Camera name; defaults to the env's render camera.
    """

    def __init__(self, env, fps: float = 20.0, camera: str | None = None) -> None:
        if not np.isfinite(fps) or fps <= 0:
            raise ToolAnalogyError(
                f"fps must be a positive number of frames per second, got {fps!r}")
        self.env = env
        self.fps = float(fps)
        self.camera = camera or env.render_camera
        self.frames: list[np.ndarray] = []
        self._next = float(env.data.time)

    @property
    def next_time(self) -> float:
        """Simulated time [s] of the next frame."""
        return self._next

    def capture(self) -> None:
        """Render a frame if the simulation has reached the next frame time."""
        if self.env.data.time + 1e-9 >= self._next:
            self.frames.append(self.env.render_camera_image(self.camera))
            self._next += 1.0 / self.fps


def _check_suffix(path: pathlib.Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in VIDEO_FORMATS:
        raise ToolAnalogyError(
            f"cannot write a video to {str(path)!r}: use a file ending in "
            f"{' or '.join(VIDEO_FORMATS)}")
    return suffix


def write_video(frames: Sequence[np.ndarray], path: str | pathlib.Path, fps: float) -> pathlib.Path:
    """Write frames (each (h, w, 3) uint8) as a GIF or an MP4, chosen by the file's suffix."""
    path = pathlib.Path(path)
    suffix = _check_suffix(path)
    if not frames:
        raise ToolAnalogyError("no frames to write: the rollout recorded nothing")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=int(round(1000.0 / fps)), loop=0, optimize=False)
        return path
    try:
        import imageio.v2 as imageio
    except ImportError as exc:
        raise ToolAnalogyError(
            "writing MP4 needs imageio with ffmpeg: pip install 'toolanalogy[video]' "
            "(or write a .gif, which needs nothing more)") from exc
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7,
                            macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame))
    return path


def contact_sheet(frames: Sequence[np.ndarray], path: str | pathlib.Path, *, count: int = 8,
                  columns: int = 4, title: str | None = None) -> pathlib.Path:
    """Tile ``count`` evenly spaced frames into one PNG, each labelled with its index."""
    from PIL import Image, ImageDraw

    if not frames:
        raise ToolAnalogyError("no frames for a contact sheet: the rollout recorded nothing")
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    picks = np.unique(np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int))
    h, w = frames[0].shape[:2]
    rows = int(np.ceil(len(picks) / columns))
    top = 18 if title else 0
    sheet = Image.new("RGB", (columns * w, rows * h + top), "white")
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((4, 3), title, fill="black")
    for k, i in enumerate(picks):
        x, y = (k % columns) * w, top + (k // columns) * h
        sheet.paste(Image.fromarray(np.asarray(frames[i])), (x, y))
        draw.text((x + 4, y + 3), f"{i}/{len(frames) - 1}", fill="white")
    sheet.save(path)
    return path
