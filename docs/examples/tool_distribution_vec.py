"""Train-time tool randomisation: a vector env whose sub-envs each draw a tool per episode.

``tool=`` takes a list (names, files or Tools), a built-in set (``"zoo"``, ``"library"``,
``"variants"``) or a callable ``(np_random) -> Tool``. Each reset draws from the sub-env's
own generator (sub-env i is seeded with seed + i), so runs repeat exactly. ``tool_points=n``
appends the held tool's geometry (keypoints, bounding box, n surface points) to the
observation, so one policy can tell the tools apart; the spaces are the same for every tool.

Run: ``python docs/examples/tool_distribution_vec.py [--envs 4] [--resets 3] [--mode async]``
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import toolanalogy_envs as te


def random_hook(rng: np.random.Generator) -> te.Tool:
    """An L-hook of random shaft and blade lengths [m], drawn from the env's generator.

    Built from primitive parts, so it collides as exact MuJoCo boxes; a mesh tool
    (``Tool.from_trimesh``) would be decomposed into convex hulls first (CoACD, cached on
    disk per mesh), which costs far more than the model rebuild.
    """
    shaft, blade = float(rng.uniform(0.4, 0.7)), float(rng.uniform(0.1, 0.2))
    parts = [te.Part("shaft", te.Box((shaft, 0.025, 0.025))),
             te.Part("blade", te.Box((blade, 0.025, 0.025)), parent="shaft",
                     anchor=(1, 1, 0), rpy=(0, 0, np.pi / 2))]
    keypoints = {"grasp": ("shaft", (0.1, 0, 0)), "contact": ("blade", (0.8, 1, 0))}
    return te.Tool.from_assembly(te.Assembly(parts, keypoints), mass=0.35,
                                 name=f"hook_{shaft:.2f}x{blade:.2f}m")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", type=int, default=4, help="sub-envs")
    parser.add_argument("--resets", type=int, default=3, help="episodes per sub-env")
    parser.add_argument("--steps", type=int, default=5, help="random steps per episode")
    parser.add_argument("--mode", choices=("sync", "async"), default="async",
                        help="sub-envs in this process, or one process each")
    args = parser.parse_args(argv)

    tools = ["hockey_stick", "zoo_l_hook", "zoo_cane", "zoo_rake"]
    envs = gym.make_vec("ToolPull-v0", num_envs=args.envs, vectorization_mode=args.mode,
                        tool=tools, tool_points=32)
    print(f"observation space {envs.single_observation_space.shape} for every tool")
    for episode in range(args.resets):
        obs, info = envs.reset(seed=100 * episode)
        print(f"episode {episode}: sub-envs hold {list(info['tool'])}")
        for _ in range(args.steps):
            obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    envs.close()

    # A callable draws a new procedural tool every episode (compiled models are cached per
    # tool, at most model_cache_size of them).
    env = gym.make("ToolPull-v0", tool=random_hook)
    for seed in range(args.resets):
        _, info = env.reset(seed=seed)
        print(f"seed {seed}: {info['tool']}, tool change at reset took "
              f"{env.unwrapped.rebuild_time * 1e3:.1f} ms")
    env.close()


if __name__ == "__main__":
    main()
