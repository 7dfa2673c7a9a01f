"""Skill rollout time of this checkout against a baseline checkout, measured in one run.

Each round runs the same rollouts (each task's source tool, fixed seeds) once in a subprocess
importing the baseline tree and once in a subprocess importing this tree, alternating which
goes first, so both see the same machine load. It prints the median wall time per rollout of
each tree and their ratio (this / baseline) per task.

    git worktree add /tmp/baseline f60039d
    python benchmarks/rollout_regression.py --baseline /tmp/baseline --rounds 5

Hull caches are warmed before timing (a cold CoACD build is not a rollout cost). Both trees
use the same ``MENAGERIE_ROOT`` and ``TOOLANALOGY_CACHE_DIR``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys

_ROOT = pathlib.Path(__file__).resolve().parents[1]
_ENVS = ("ToolPull-v0", "ToolScoop-v0", "ToolReach-v0")


def _worker(envs: list[str], seeds: list[int], warm: bool) -> None:
    """Print {env_id: [wall seconds per rollout]} for the importable toolanalogy_envs."""
    import time

    import toolanalogy_envs as te

    times: dict[str, list[float]] = {}
    for env_id in envs:
        if warm:  # build the hulls and models once, untimed
            te.rollout(env_id, seed=seeds[0])
        times[env_id] = []
        for seed in seeds:
            start = time.perf_counter()
            te.rollout(env_id, seed=seed)
            times[env_id].append(time.perf_counter() - start)
    print(json.dumps({"file": te.__file__, "times": times}))


def _run(tree: pathlib.Path, envs: list[str], seeds: list[int]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, __file__, "--worker", "--envs", ",".join(envs),
           "--seeds", ",".join(map(str, seeds))]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"rollouts in {tree} failed:\n{out.stderr[-2000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if not pathlib.Path(result["file"]).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"{tree} did not import its own toolanalogy_envs ({result['file']}); "
                         "is the package installed there as a plain folder?")
    return result["times"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=pathlib.Path,
                        help="checkout of the baseline commit (e.g. a git worktree)")
    parser.add_argument("--envs", default=",".join(_ENVS), help="comma-separated env ids")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated rollout seeds")
    parser.add_argument("--rounds", type=int, default=3,
                        help="alternating rounds (each runs both trees once)")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    envs = [e for e in args.envs.split(",") if e]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    if args.worker:
        _worker(envs, seeds, warm=True)
        return
    if args.baseline is None or not (args.baseline / "toolanalogy_envs").is_dir():
        parser.error("--baseline must be a checkout with a toolanalogy_envs/ folder, e.g. "
                     "`git worktree add /tmp/baseline f60039d`")
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    samples: dict[str, dict[str, list[float]]] = {"baseline": {}, "this": {}}
    for r in range(args.rounds):
        order = [("baseline", args.baseline), ("this", _ROOT)]
        for label, tree in order if r % 2 == 0 else order[::-1]:
            for env_id, times in _run(tree, envs, seeds).items():
                samples[label].setdefault(env_id, []).extend(times)
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    print(f"{'env':14s} {'baseline [s]':>13s} {'this [s]':>9s} {'ratio':>6s}")
    for env_id in envs:
        base = statistics.median(samples["baseline"][env_id])
        this = statistics.median(samples["this"][env_id])
        print(f"{env_id:14s} {base:13.3f} {this:9.3f} {this / base:6.2f}")
    print(f"median wall time per rollout over {args.rounds} rounds x {len(seeds)} seeds; "
          f"baseline {args.baseline}")


if __name__ == "__main__":
    main()
