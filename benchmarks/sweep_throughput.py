"""Rollouts per second of the sweep runner with 1 and 2 worker processes.

Each worker count runs the same ``--n`` jobs into a fresh store, so nothing is skipped. Two
rates are printed: over the whole call (worker start-up included) and in steady state (between
the first and the last stored result). ``--rollout box`` swaps the real task rollout for a 1 s
MuJoCo simulation of a pushed box, which measures the runner's own overhead.

Examples:
    python benchmarks/sweep_throughput.py --task pull --n 8
    python benchmarks/sweep_throughput.py --rollout box --n 200 --workers 0,1,2
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

import toolanalogy_envs as envs
from toolanalogy_envs.registration import task_spec
from toolanalogy_reasoner.sweeps import (
    Executor,
    LocalProcessExecutor,
    SerialExecutor,
    default_code_version,
    grid,
    run_sweep,
)

_BOX_XML = """
<mujoco>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <body pos="0 0 {hz}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint type="slide" axis="0 0 1"/>
      <geom type="box" size="{hx} {hy} {hz}" mass="{mass}" friction="{mu} 0.005 0.0001"/>
    </body>
  </worldbody>
  <actuator><motor joint="x" gear="{force}"/></actuator>
</mujoco>
"""


def box_rollout(task: str, tool: envs.Tool, *, seed: int, mass: float | None = None) -> dict:
    """Push the tool's bounding box [m] of ``mass`` [kg] (default the tool's) along a floor for
    1 s with a force [N] drawn from ``seed``."""
    force = 8.0 * np.random.default_rng(seed).uniform(0.8, 1.2)
    hx, hy, hz = tool.extent / 2
    mass = tool.mass if mass is None else mass
    xml = _BOX_XML.format(hx=hx, hy=hy, hz=hz, mass=mass, mu=tool.friction, force=force)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    mujoco.mj_step(model, data, nstep=500)
    moved = float(data.qpos[0])
    return {
        "success": moved > 0.05,
        "unstable": False,
        "sim_time": float(data.time),
        "metrics": {"moved": moved},
    }


def _box_tool() -> envs.Tool:
    body = envs.Part("body", envs.Box((0.1, 0.08, 0.06)), None)
    kps = {"grasp": ("body", (0.5, 0.0, 1.0)), "contact": ("body", (1.0, 0.0, 0.0))}
    return envs.Tool.from_assembly(envs.Assembly([body], kps), mass=0.5, name="box")


def _steady_rate(rows) -> float:
    stamps = sorted(dt.datetime.fromisoformat(r.created_at) for r in rows)
    span = (stamps[-1] - stamps[0]).total_seconds()
    return (len(stamps) - 1) / span if len(stamps) > 1 and span > 0 else float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=8, help="rollouts per worker count (seeds 0..n-1)")
    parser.add_argument("--task", default="pull", help="task name or env id (default: pull)")
    parser.add_argument("--tool", default=None, help="tool name (default: the task's source tool)")
    parser.add_argument(
        "--workers",
        default="1,2",
        help="comma-separated worker counts; 0 runs in-process (default: 1,2)",
    )
    parser.add_argument(
        "--rollout",
        choices=("real", "box"),
        default="real",
        help="real: toolanalogy_envs.rollout; box: a 1 s pushed-box simulation",
    )
    parser.add_argument("--start-method", choices=("spawn", "forkserver"), default="spawn")
    args = parser.parse_args(argv)
    counts = [int(w) for w in args.workers.split(",")]

    rollout_fn: Callable[..., Any]
    if args.rollout == "real":
        spec = task_spec(args.task)  # raises, listing the tasks, on an unknown one
        task = spec.env_id
        if task not in envs.ALL_ENV_IDS:
            print(
                f"{task} is not registered yet (registered: {list(envs.ALL_ENV_IDS)}); "
                "try --rollout box",
                file=sys.stderr,
            )
            return 2
        rollout_fn = envs.rollout
        tool = envs.make_tool(args.tool or spec.source_tool)
    else:
        rollout_fn, task = box_rollout, "box-push"
        tool = envs.make_tool(args.tool) if args.tool else _box_tool()
    jobs = grid([task], [tool], seeds=range(args.n))

    print(
        f"# sweep throughput: {args.n} x {task} / {tool.name}, rollout={args.rollout}, "
        f"{os.cpu_count()} CPUs (load average {os.getloadavg()[0]:.1f} at start: other "
        f"processes share them), {default_code_version(rollout_fn)}"
    )
    print(
        "| workers | rollouts | total [s] | rollouts/s (with start-up) | rollouts/s (steady) "
        "| mean rollout [s] | success |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        for n_workers in counts:
            executor: Executor = (
                SerialExecutor()
                if n_workers == 0
                else LocalProcessExecutor(n_workers, start_method=args.start_method)
            )
            store = Path(tmp) / f"w{n_workers}.sqlite"
            result = run_sweep(jobs, store, executor, rollout_fn=rollout_fn, progress=False)
            mean = float(np.mean([r.wall_time for r in result.rows]))
            rate = sum(r.success for r in result.rows) / len(result.rows)
            label = "in-process" if n_workers == 0 else str(n_workers)
            print(
                f"| {label} | {result.n_run} | {result.elapsed:.2f} | "
                f"{result.n_run / result.elapsed:.2f} | {_steady_rate(result.rows):.2f} | "
                f"{mean:.3f} | {rate:.2f} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
