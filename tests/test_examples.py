"""Tests for docs/examples/: every example runs, briefly, as a newcomer would run it."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "docs" / "examples"
ROOT = EXAMPLES.parents[1]


def _run(script: str, *args: str, cwd: pathlib.Path) -> str:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{script} failed:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def test_every_example_is_listed_in_the_readme_and_tested_here():
    readme = (EXAMPLES / "README.md").read_text()
    source = pathlib.Path(__file__).read_text()
    for script in sorted(EXAMPLES.glob("*.py")):
        assert script.name in readme, f"{script.name} is missing from docs/examples/README.md"
        assert f'"{script.name}"' in source, f"{script.name} has no test here"


def test_custom_mesh_tool(tmp_path):
    out = _run("custom_mesh_tool.py", "--steps", "5", "--out", str(tmp_path), cwd=tmp_path)
    assert "holding 'my_hook'" in out and "skill rollout: success=" in out
    assert (tmp_path / "my_hook.stl").exists() and (tmp_path / "my_hook.json").exists()


def test_tool_distribution_vec(tmp_path):
    out = _run("tool_distribution_vec.py", "--envs", "2", "--resets", "2", "--steps", "1",
               "--mode", "async", cwd=tmp_path)
    assert out.count("sub-envs hold") == 2 and "hook_" in out


def test_record_video(tmp_path):
    pytest.importorskip("moviepy", reason="needs the video extra (moviepy)")
    out = _run("record_video.py", "--steps", "5", "--out", str(tmp_path / "videos"),
               cwd=tmp_path)
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000 and "wrote" in out


def test_pointcloud_obs(tmp_path):
    out = _run("pointcloud_obs.py", "--points", "128", "--steps", "1", "--plot",
               str(tmp_path / "cloud.png"), cwd=tmp_path)
    assert "cloud (128, 3) float32" in out and (tmp_path / "cloud.png").exists()


@pytest.mark.rl
@pytest.mark.slow  # three runs of the script, each importing torch and SB3: 40-100 s here
def test_train_ppo(tmp_path):
    pytest.importorskip("stable_baselines3", reason="needs the rl extra")
    out_dir = tmp_path / "ppo"
    # The default start keeps resets cheap; tests/test_rl.py covers start="tool_in_hand".
    quick = ("--start", "default", "--envs", "2", "--vec", "dummy", "--n-steps", "64",
             "--batch-size", "64", "--epochs", "1", "--max-episode-steps", "40",
             "--out", str(out_dir))
    _run("train_ppo.py", "--steps", "128", *quick, "--random-episodes", "2",
         "--eval-episodes", "2", "--checkpoint-every", "128", cwd=tmp_path)
    for name in ("episodes.csv", "random.json", "model.zip", "vecnormalize.pkl", "eval.json",
                 "command.json"):
        assert (out_dir / name).exists(), name
    assert json.loads((out_dir / "eval.json").read_text())["env_steps"] >= 128
    # Resuming continues from the checkpoint instead of starting over.
    before = (out_dir / "episodes.csv").read_text().splitlines()
    assert before[0] == "env_step,return,length,success" and len(before) > 1
    out = _run("train_ppo.py", "--steps", "256", *quick, "--eval-episodes", "0", "--resume",
               cwd=tmp_path)
    assert "resumed at 128 env steps" in out
    after = (out_dir / "episodes.csv").read_text().splitlines()
    assert after[:len(before)] == before and len(after) > len(before)
    assert int(after[-1].split(",")[0]) > 128
    assert (out_dir / "learning_curve.png").stat().st_size > 10_000
    _run("train_ppo.py", *quick, "--eval-only", "--eval-episodes", "2", cwd=tmp_path)
    evaluation = json.loads((out_dir / "eval.json").read_text())
    assert evaluation["env_steps"] >= 256
    assert evaluation["episodes"] >= 2 and set(evaluation["reward_terms"]) >= {"place", "pull"}
