"""Point-cloud observations: world-frame points from a depth render of a fixed camera.

``obs_mode="pointcloud"`` makes the observation a dict: ``"state"`` (the state vector) and
``"pointcloud"`` (``pointcloud_size`` points (n, 3) [m], float32, sampled from the env's
generator). ``env.unwrapped.pointcloud(tool_only=True)`` keeps only the pixels that see the
tool (a segmentation render), e.g. to check what the policy sees of it. SB3 takes the dict
with ``MultiInputPolicy``; a PointNet-style encoder takes the (n, 3) array as it is.

Run: ``python docs/examples/pointcloud_obs.py [--points 1024] [--steps 3] [--plot cloud.png]``
"""

from __future__ import annotations

import argparse
import pathlib

import gymnasium as gym
import numpy as np

import toolanalogy_envs  # noqa: F401  (registers the envs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="ToolPull-v0", help="env id")
    parser.add_argument("--points", type=int, default=1024, help="points per observation")
    parser.add_argument("--steps", type=int, default=3, help="random steps")
    parser.add_argument("--plot", type=pathlib.Path, default=None,
                        help="save a top view of the last cloud (tool points in colour)")
    args = parser.parse_args(argv)
    env = gym.make(args.env, obs_mode="pointcloud", pointcloud_size=args.points,
                   width=160, height=120)
    obs, info = env.reset(seed=0)
    print(f"spaces: {env.observation_space}")
    for _ in range(args.steps):
        obs, *_ = env.step(env.action_space.sample())
    cloud = obs["pointcloud"]
    tool = env.unwrapped.pointcloud(None, tool_only=True)
    lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    print(f"cloud {cloud.shape} {cloud.dtype}: x {lo[0]:.2f}..{hi[0]:.2f} m, z {lo[2]:.2f}.."
          f"{hi[2]:.2f} m; {len(tool)} pixels see the tool {info['tool']!r}")
    if args.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 5))
        ax.scatter(cloud[:, 0], cloud[:, 1], s=1, c="0.6", label="scene")
        ax.scatter(tool[:, 0], tool[:, 1], s=1, c="tab:orange", label="tool")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(loc="upper right")
        fig.savefig(args.plot, dpi=100)
        print(f"wrote {args.plot}")
    env.close()
    assert np.all(np.isfinite(cloud))


if __name__ == "__main__":
    main()
