"""Env speed: step overhead over raw mj_step, model build time, skill rollout time.

Prints, per registered env:
  * env.step time over the time of one raw ``mj_step(model, data, frame_skip)`` call, the
    physics of one control step on the same model (target: overhead <= 1.15x);
  * the build time of an env for a new tool: cold (its convex hulls not yet cached, CoACD runs)
    and warm (hulls cached; target <= 15 ms);
  * the wall time of one skill rollout (targets: pull <= 0.5 s, scoop and reach <= 1 s), and its
    CPU time over the CPU time of its own ``mj_step`` calls (target <= 1.2x);
  * for RL: a tool change at reset (a tool distribution), first use (spec + compile) and from
    the model cache, beside the warm gym.make build of the first table; the reset cost of
    each start mode; vector-env throughput (env steps/s) with N sync and async sub-envs.

Usage:
    python benchmarks/env_speed.py [--envs ToolPull-v0,...] [--steps 300] [--rollouts 3]
        [--rebuilds 10] [--vector-envs 1,2,4] [--vector-steps 200]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np


def _step_overhead(env_id: str, steps: int, blocks: int = 7) -> tuple[float, float, float]:
    """Per control step: env.step time, raw ``mj_step(nstep=frame_skip)`` time, and their ratio.

    Both replay the same physics (same reset, zero action, so the same actuator targets), in
    interleaved blocks; the fastest block of each is kept. Times are this thread's CPU time
    (``time.thread_time``), so time the scheduler gives other jobs on a shared machine is not
    counted in either.
    """
    import gymnasium as gym
    import mujoco

    env = gym.make(env_id).unwrapped
    action = np.zeros(env.action_space.shape)
    per_block = max(1, steps // blocks)
    env_best = raw_best = np.inf
    for _ in range(blocks):
        env.reset(seed=0)
        t0 = time.thread_time()
        for _ in range(per_block):
            env.step(action)
        env_best = min(env_best, (time.thread_time() - t0) / per_block)
        env.reset(seed=0)
        env.step(action)  # the same targets as the env run
        model, data = env.model, env.data
        env.reset(seed=0)
        skip = env.frame_skip
        t0 = time.thread_time()
        for _ in range(per_block):
            mujoco.mj_step(model, data, skip)  # one call per control step, as env.step makes
        raw_best = min(raw_best, (time.thread_time() - t0) / per_block)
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


def _rollout_time(env_id: str, n: int) -> tuple[float, float, float]:
    """Median rollout wall time [s], success rate, and the rollouts' CPU time over the CPU
    time of their ``mj_step`` calls (the skill's own work on top of the physics)."""
    import mujoco

    import toolanalogy_envs as te

    te.rollout(env_id, seed=100)  # build and warm up
    times, wins, cpu, physics = [], 0, 0.0, 0.0
    step = mujoco.mj_step

    def timed_step(*args):  # the rollout's physics, timed where it is called
        nonlocal physics
        t0 = time.thread_time()
        step(*args)
        physics += time.thread_time() - t0

    mujoco.mj_step = timed_step
    try:
        for seed in range(n):
            t0 = time.thread_time()
            result = te.rollout(env_id, seed=seed)
            cpu += time.thread_time() - t0
            times.append(result.wall_time)
            wins += result.success
    finally:
        mujoco.mj_step = step
    return statistics.median(times), wins / n, cpu / physics


def _second_tool(env_id: str) -> str:
    """A registered tool of the task other than its source tool (its first zoo tool)."""
    from toolanalogy_envs.objects import tool_names
    from toolanalogy_envs.registration import task_spec

    return tool_names(task=task_spec(env_id).name, role="zoo")[0]


def _rebuild_times(env_id: str, repeats: int) -> tuple[float, float]:
    """Median tool change at reset [s]: compiled anew (cache of 1), and from the cache."""
    import gymnasium as gym

    from toolanalogy_envs.registration import task_spec

    tools = [task_spec(env_id).source_tool, _second_tool(env_id)]
    medians = []
    for cache in (1, 8):
        env = gym.make(env_id, tool=tools, model_cache_size=cache).unwrapped
        times = []
        for i in range(repeats + 2):
            env.reset(seed=i, options={"tool": tools[i % 2]})
            if i >= 2:  # the first two changes warm the tools' own caches (hulls, inertia)
                times.append(env.rebuild_time)
        env.close()
        medians.append(statistics.median(times))
    return medians[0], medians[1]


def _reset_times(env_id: str, repeats: int) -> dict[str, float]:
    """Median reset wall time [s] per start mode of the env."""
    import gymnasium as gym

    out = {}
    env = gym.make(env_id)
    modes = env.unwrapped.start_modes
    env.close()
    for mode in modes:
        env = gym.make(env_id, start=mode)
        env.reset(seed=0)
        times = []
        for seed in range(1, repeats + 1):
            t0 = time.perf_counter()
            env.reset(seed=seed)
            times.append(time.perf_counter() - t0)
        env.close()
        out[mode] = statistics.median(times)
    return out


def _vector_rate(env_id: str, n: int, mode: str, steps: int) -> float:
    """Env steps per second of ``gym.make_vec`` with ``n`` sub-envs and random actions."""
    import gymnasium as gym

    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    for _ in range(5):
        envs.step(envs.action_space.sample())
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(envs.action_space.sample())
    rate = steps * n / (time.perf_counter() - t0)
    envs.close()
    return rate


def main(argv: list[str] | None = None) -> None:
    import toolanalogy_envs as te

    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--envs", default=",".join(te.ALL_ENV_IDS), help="comma-separated env ids")
    parser.add_argument("--steps", type=int, default=300, help="control steps timed per env")
    parser.add_argument("--builds", type=int, default=10,
                        help="warm builds timed per env (0: skip)")
    parser.add_argument("--rollouts", type=int, default=3,
                        help="skill rollouts timed per env (0: skip)")
    parser.add_argument("--rebuilds", type=int, default=10,
                        help="tool changes at reset and resets timed per env (0: skip)")
    parser.add_argument("--vector-envs", default="1,2,4",
                        help="sub-env counts for the vector-env rate ('' to skip)")
    parser.add_argument("--vector-steps", type=int, default=200,
                        help="vector steps timed per count and mode")
    args = parser.parse_args(argv)
    print(
        f"{'env':14s} {'step [us]':>10s} {'raw [us]':>9s} {'overhead':>9s} "
        f"{'build cold [ms]':>16s} "
        f"{'build warm [ms]':>16s} {'rollout [s]':>12s} {'success':>8s} {'rollout/physics':>16s}"
    )
    for env_id in [e for e in args.envs.split(",") if e]:
        step, raw, ratio = _step_overhead(env_id, args.steps)
        builds = rolls = ["-"] * 3  # not measured (--builds 0, --rollouts 0)
        if args.builds > 0:
            cold, warm = _build_times(env_id, args.builds)
            builds = [f"{cold * 1e3:.1f}", f"{warm * 1e3:.1f}"]
        if args.rollouts > 0:
            roll, rate, over_physics = _rollout_time(env_id, args.rollouts)
            rolls = [f"{roll:.2f}", f"{rate:.0%}", f"{over_physics:.2f}x"]
        print(
            f"{env_id:14s} {step * 1e6:10.0f} {raw * 1e6:9.0f} {ratio:8.2f}x {builds[0]:>16s} "
            f"{builds[1]:>16s} {rolls[0]:>12s} {rolls[1]:>8s} {rolls[2]:>16s}",
            flush=True,
        )
    print(
        "targets: overhead <= 1.15x; warm build <= 15 ms; rollout <= 0.5 s (pull), <= 1 s "
        "(others); rollout CPU <= 1.2x its mj_step CPU\n(step and raw: CPU time per control "
        "step, raw = one mj_step(nstep=frame_skip) call; rollout: median wall time; "
        "rollout/physics: CPU time over mj_step's CPU time)"
    )
    env_ids = [e for e in args.envs.split(",") if e]
    if args.rebuilds > 0:
        print(f"\n{'env':14s} {'change new [ms]':>16s} {'change cached [ms]':>19s} "
              f"{'reset per start mode [ms]'}")
        for env_id in env_ids:
            fresh, cached = _rebuild_times(env_id, args.rebuilds)
            resets = _reset_times(env_id, max(3, args.rebuilds // 2))
            modes = ", ".join(f"{m} {t * 1e3:.1f}" for m, t in resets.items())
            print(f"{env_id:14s} {fresh * 1e3:16.1f} {cached * 1e3:19.1f} {modes}", flush=True)
        print("a tool change at reset: compiled anew (target <= 15 ms), or from the model cache")
    counts = [int(c) for c in args.vector_envs.split(",") if c]
    if counts:
        print(f"\n{'env':14s} {'mode':6s} " + " ".join(f"{f'{n} envs':>10s}" for n in counts)
              + "   [env steps/s, random actions]")
        for env_id in env_ids:
            for mode in ("sync", "async"):
                rates = [_vector_rate(env_id, n, mode, args.vector_steps) for n in counts]
                print(f"{env_id:14s} {mode:6s} " + " ".join(f"{r:10.0f}" for r in rates),
                      flush=True)


if __name__ == "__main__":
    main()
