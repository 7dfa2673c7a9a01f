"""Record episodes to MP4 with Gymnasium's ``RecordVideo`` wrapper (needs ``moviepy``).

``render_mode="rgb_array"`` renders headless (EGL) from the task's fixed ``overview`` camera
at ``width`` x ``height``; ``visual_meshes`` turns on automatically, so the robot looks like
itself. For a video of the paper's keypoint skill instead, use
``toolanalogy_envs.rollout(..., video="run.mp4")``, which records between control steps too.

Run: ``python docs/examples/record_video.py [--steps 60] [--out videos]``
"""

from __future__ import annotations

import argparse
import pathlib

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordVideo

import toolanalogy_envs  # noqa: F401  (registers the envs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="ToolPull-v0", help="env id")
    parser.add_argument("--steps", type=int, default=60, help="steps per episode")
    parser.add_argument("--episodes", type=int, default=1, help="episodes to record")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("videos"),
                        help="folder for the videos")
    args = parser.parse_args(argv)
    env = gym.make(args.env, render_mode="rgb_array", width=480, height=360,
                   max_episode_steps=args.steps)
    env = RecordVideo(env, str(args.out), episode_trigger=lambda episode: True,
                      name_prefix=args.env)
    rng = np.random.default_rng(0)
    for episode in range(args.episodes):
        env.reset(seed=episode)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
            done = terminated or truncated
    env.close()
    for video in sorted(args.out.glob("*.mp4")):
        print(f"wrote {video} ({video.stat().st_size // 1024} KiB)")


if __name__ == "__main__":
    main()
