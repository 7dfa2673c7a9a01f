"""Env speed: step overhead over raw mj_step, model build time, skill rollout time.

Prints, per registered env:
  * env.step rate over the raw ``mj_step`` rate on the same model and frame_skip
    (target: overhead <= 1.15x);
  * the build time of an env for a new tool: cold (its convex hulls not yet cached, CoACD runs)
    and warm (hulls cached; target <= 15 ms);
  * the wall time of one skill rollout (targets: pull <= 0.5 s, scoop and reach <= 1 s).

Usage:
    python benchmarks/env_speed.py [--envs ToolPull-v0,...] [--steps 300] [--rollouts 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np


def _step_overhead(env_id: str, steps: int, blocks: int = 7) -> tuple[float, float, float]:
    """Per control step: env.step time, raw mj_step x frame_skip time, and their ratio.

    Both replay the same physics (same reset, zero action, so the same actuator targets), in
    interleaved blocks; the fastest block of each is kept, which filters out the noise of a
    shared machine.
    """
    import gymnasium as gym
    import mujoco

    env = gym.make(env_id).unwrapped
    action = np.zeros(env.action_space.shape)
    per_block = max(1, steps // blocks)
    env_best = raw_best = np.inf
    for _ in range(blocks):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(per_block):
            env.step(action)
        env_best = min(env_best, (time.perf_counter() - t0) / per_block)
        env.reset(seed=0)
        env.step(action)  # the same targets as the env run
        model, data = env.model, env.data
        env.reset(seed=0)
        n = per_block * env.frame_skip
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, data)
        raw_best = min(raw_best, (time.perf_counter() - t0) / per_block)
    env.close()
    return env_best, raw_best, env_best / raw_best


def _new_mesh_tool(seed: int):
    """A never-seen concave mesh tool (an L-hook of random proportions) without parts."""
    import trimesh

    from toolanalogy_envs.tool import Tool

    rng = np.random.default_rng(seed)
    length, blade = rng.uniform(0.45, 0.6), rng.uniform(0.12, 0.2)
    shaft = trimesh.creation.box(extents=(length, 0.025, 0.025))
    shaft.apply_translation((length / 2, 0, 0))
    hook = trimesh.creation.box(extents=(0.025, blade, 0.025))
    hook.apply_translation((length - 0.0125, blade / 2, 0))
    mesh = trimesh.util.concatenate([shaft, hook])
    return Tool.from_trimesh(
        mesh,
        mass=0.35,
        name=f"hook{seed}",
        keypoints={"grasp": (0.05, 0, 0), "contact": (length - 0.02, blade * 0.6, 0)},
    )


def _build_times(env_id: str, repeats: int) -> tuple[float, float]:
    import gymnasium as gym

    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("TOOLANALOGY_CACHE_DIR")
        os.environ["TOOLANALOGY_CACHE_DIR"] = cache
        try:
            gym.make(env_id).close()  # warm the robot template
            tool = _new_mesh_tool(seed=1)
            t0 = time.perf_counter()
            gym.make(env_id, tool=tool).close()
            cold = time.perf_counter() - t0
            warm = []
            for _ in range(repeats):
                fresh = _new_mesh_tool(seed=1)  # same geometry, a new object: hulls from disk
                t0 = time.perf_counter()
                env = gym.make(env_id, tool=fresh)
                warm.append(time.perf_counter() - t0)
                env.close()
        finally:
            if old is None:
                os.environ.pop("TOOLANALOGY_CACHE_DIR", None)
            else:
                os.environ["TOOLANALOGY_CACHE_DIR"] = old
    return cold, statistics.median(warm)


def _rollout_time(env_id: str, n: int) -> tuple[float, float]:
    import toolanalogy_envs as te

    te.rollout(env_id, seed=100)  # build and warm up
    times, wins = [], 0
    for seed in range(n):
        result = te.rollout(env_id, seed=seed)
        times.append(result.wall_time)
        wins += result.success
    return statistics.median(times), wins / n


def main(argv: list[str] | None = None) -> None:
    import toolanalogy_envs as te

    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--envs", default=",".join(te.ALL_ENV_IDS), help="comma-separated env ids")
    parser.add_argument("--steps", type=int, default=300, help="control steps timed per env")
    parser.add_argument("--builds", type=int, default=10, help="warm builds timed per env")
    parser.add_argument("--rollouts", type=int, default=3, help="skill rollouts timed per env")
    args = parser.parse_args(argv)
    print(
        f"{'env':14s} {'step [us]':>10s} {'raw [us]':>9s} {'overhead':>9s} "
        f"{'build cold [ms]':>16s} "
        f"{'build warm [ms]':>16s} {'rollout [s]':>12s} {'success':>8s}"
    )
    for env_id in [e for e in args.envs.split(",") if e]:
        step, raw, ratio = _step_overhead(env_id, args.steps)
        cold, warm = _build_times(env_id, args.builds)
        roll, rate = _rollout_time(env_id, args.rollouts)
        print(
            f"{env_id:14s} {step * 1e6:10.0f} {raw * 1e6:9.0f} {ratio:8.2f}x {cold * 1e3:16.1f} "
            f"{warm * 1e3:16.1f} {roll:12.2f} {rate:8.0%}",
            flush=True,
        )
    print(
        "targets: overhead <= 1.15x; warm build <= 15 ms; rollout <= 0.5 s (pull), <= 1 s (others)"
    )


if __name__ == "__main__":
    main()
