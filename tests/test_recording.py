"""Tests for recording.py and rollout(video=...): frames at a fixed simulated rate, videos,
contact sheets, and the same rollout with or without a recorder."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import toolanalogy_envs as te
from toolanalogy_envs.errors import ToolAnalogyError
from toolanalogy_envs.recording import contact_sheet, write_video


@pytest.mark.parametrize("env_id", list(te.ALL_ENV_IDS))
def test_a_recorder_renders_one_frame_per_period_and_leaves_the_physics_alone(env_id):
    plain = gym.make(env_id, render_mode="rgb_array").unwrapped
    recorded = gym.make(env_id, render_mode="rgb_array").unwrapped
    plain.reset(seed=2)
    recorded.reset(seed=2)
    recorder = recorded.record(fps=25.0)
    start = recorded.data.time
    action = np.zeros(plain.action_space.shape)
    for _ in range(5):  # 5 control steps
        plain.step(action)
        recorded.step(action)
    recorded.stop_recording()
    np.testing.assert_array_equal(plain.data.qpos, recorded.data.qpos)
    elapsed = recorded.data.time - start
    assert len(recorder.frames) == pytest.approx(elapsed * 25.0 + 1, abs=1)
    assert recorder.frames[0].shape == (recorded.height, recorded.width, 3)
    assert recorded.stop_recording() is None  # detached


def test_a_rollout_with_a_video_is_the_same_rollout_and_writes_a_gif_and_a_contact_sheet(
        tmp_path):
    plain = te.rollout("ToolPull-v0", "hockey_stick", seed=4)
    shown = te.rollout("ToolPull-v0", "hockey_stick", seed=4, video=tmp_path / "pull.gif",
                       video_fps=10)
    assert shown.success == plain.success and shown.metrics == plain.metrics
    assert shown.reason == plain.reason and shown.video == str(tmp_path / "pull.gif")
    with Image.open(tmp_path / "pull.gif") as gif:
        assert gif.n_frames == pytest.approx(shown.sim_time * 10, abs=2)
    with Image.open(tmp_path / "pull.png") as sheet:
        assert sheet.size[0] == 4 * 320


def test_mp4_needs_imageio_and_other_suffixes_are_refused(tmp_path):
    frames = [np.full((48, 64, 3), i * 20, dtype=np.uint8) for i in range(10)]
    with pytest.raises(ToolAnalogyError, match=r"\.gif or \.mp4"):
        write_video(frames, tmp_path / "clip.avi", fps=10)
    with pytest.raises(ToolAnalogyError, match=r"\.gif or \.mp4"):
        te.rollout("ToolPull-v0", seed=0, video=tmp_path / "clip.webm")
    pytest.importorskip("imageio_ffmpeg")
    path = write_video(frames, tmp_path / "clip.mp4", fps=10)
    assert path.stat().st_size > 0


def test_a_contact_sheet_tiles_evenly_spaced_frames(tmp_path):
    frames = [np.full((30, 40, 3), i, dtype=np.uint8) for i in range(100)]
    path = contact_sheet(frames, tmp_path / "sheet.png", count=8, columns=4, title="t")
    with Image.open(path) as sheet:
        assert sheet.size == (160, 2 * 30 + 18)
    with pytest.raises(ToolAnalogyError, match="no frames"):
        contact_sheet([], tmp_path / "empty.png")
