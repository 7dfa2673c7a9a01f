"""Keypoint robustness: success rate against how far the keypoints are moved.

Transferred or hand-clicked keypoints are never exact. For every tool that works (each task's
source tool, the zoo tools that should work, and, with ``--library``, the library objects the
ground truth calls suitable), this moves the ``grasp`` and ``contact`` keypoints by each of
``--distances`` along the surface in seeded random directions (the grasp on the surface or on
the handle's axis; :func:`toolanalogy_envs.objects.keypoint_noise.perturb_keypoints`), one
draw per seed, runs the task's skill and writes the success-rate curve.

Outputs (``--out`` folder, default ``docs/``): ``keypoint_robustness.md`` (a table per task),
``keypoint_robustness.png`` (the curves) and ``keypoint_robustness.json``.

Examples:
    python benchmarks/keypoint_robustness.py                      # all tasks, 10 seeds
    python benchmarks/keypoint_robustness.py --tasks pull --seeds 3 --out /tmp/kp
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import sys
import zlib
from pathlib import Path

import numpy as np

import toolanalogy_envs as te
from toolanalogy_envs.objects.keypoint_noise import perturb_keypoints
from toolanalogy_envs.objects.zoo import zoo_specs
from toolanalogy_envs.rollout import env_id_for
from toolanalogy_reasoner.ground_truth import DEFAULT_STORE
from toolanalogy_reasoner.sweeps import Job, executor_for, run_sweep

TASKS = ("pull", "scoop", "reach")
PASS = 0.8  # the bar: at least 8 of 10 at every distance up to 2 cm


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Move every working tool's grasp and contact keypoints by each distance "
                    "and measure the skill's success rate (one random draw per seed).")
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated tasks")
    parser.add_argument("--distances", default="0,0.005,0.01,0.015,0.02",
                        help="keypoint displacements [m] (default: %(default)s)")
    parser.add_argument("--seeds", type=int, default=10, help="draws (and seeds) per distance")
    parser.add_argument("--library", action="store_true",
                        help="also the library objects whose ground truth is suitable (reads "
                             "docs/ground_truth/gt_<task>.json)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes")
    parser.add_argument("--store", default=str(DEFAULT_STORE), help="sweep store")
    parser.add_argument("--out", default=str(Path(__file__).parents[1] / "docs"),
                        help="output folder (default: docs/)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    args.tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    if set(args.tasks) - set(TASKS):
        parser.error(f"tasks must be among {', '.join(TASKS)}")
    args.distances = [float(d) for d in args.distances.split(",")]
    if args.seeds < 1 or any(d < 0 for d in args.distances):
        parser.error("--seeds must be at least 1 and --distances non-negative")
    return args


def _library_suitable(task: str) -> list[str]:
    path = Path(__file__).parents[1] / "docs" / "ground_truth" / f"gt_{task}.json"
    if not path.exists():
        return []
    table = json.loads(path.read_text())  # {object: {"label": "suitable" | ..., ...}}
    return sorted(name for name, row in table.items() if row.get("label") == "suitable")


def _tools(task: str, library: bool) -> list[str]:
    source = te.tool_names(task=task, role="source")
    names = source + [s.name for s in zoo_specs(task, works=True)]
    return names + (_library_suitable(task) if library else [])


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    Path(args.store).parent.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, list[float]]] = {}
    for task in args.tasks:
        env_id = env_id_for(task)
        jobs, labels = [], {}
        for name in _tools(task, args.library):
            tool = te.make_tool(name)
            for d in args.distances:
                for seed in range(args.seeds):
                    rng = np.random.default_rng([zlib.crc32(name.encode()), int(d * 1e4), seed])
                    moved = perturb_keypoints(tool, d, rng)
                    jobs.append(Job(env_id, moved, None, seed))
                    labels[moved.content_hash, seed] = (name, d)
        sweep = run_sweep(jobs, args.store, executor_for(args.workers),
                          progress=not args.no_progress)
        rates: dict[str, dict[float, list[bool]]] = {}
        for row in sweep.rows:
            name, d = labels[row.tool_hash, row.seed]
            rates.setdefault(name, {}).setdefault(d, []).append(row.success)
        results[task] = {name: [float(np.mean(by_d[d])) for d in args.distances]
                         for name, by_d in sorted(rates.items())}
        worst = min(min(r) for r in results[task].values())
        print(f"{task}: worst success rate over tools and distances {worst:.0%}", flush=True)
    _write(out, args, results)
    return 0 if all(min(r) >= PASS for per in results.values() for r in per.values()) else 1


def _write(out: Path, args: argparse.Namespace, results: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = [100 * d for d in args.distances]
    payload = {"distances_m": args.distances, "seeds": args.seeds,
               "date": dt.date.today().isoformat(),
               "machine": f"{platform.machine()}, {os.cpu_count()} CPUs", "success_rate": results}
    (out / "keypoint_robustness.json").write_text(json.dumps(payload, indent=2))
    lines = ["# Keypoint robustness", "",
             f"Generated by `python benchmarks/keypoint_robustness.py` ({args.seeds} seeds per "
             f"distance, one random keypoint draw per seed, {payload['date']}, "
             f"{payload['machine']}). Each tool's `grasp` and `contact` keypoints are moved by "
             "the distance along its surface in a random direction; the grasp lands on the "
             "surface or on the handle's axis with equal odds. The bar is "
             f"{PASS:.0%} at every distance up to 2 cm.", "",
             "![success rate against keypoint displacement](keypoint_robustness.png)", ""]
    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 4), squeeze=False)
    for ax, (task, per_tool) in zip(axes[0], results.items(), strict=True):
        lines += [f"## {task}", "", "| tool | " + " | ".join(f"{c:g} cm" for c in cm) + " |",
                  "|---|" + "---:|" * len(cm)]
        for name, rates in per_tool.items():
            cells = " | ".join(f"{r:.0%}" if r >= PASS else f"**{r:.0%}**" for r in rates)
            lines.append(f"| `{name}` | {cells} |")
            ax.plot(cm, rates, color="0.75", lw=1)
        mean = np.mean(list(per_tool.values()), axis=0)
        low = np.min(list(per_tool.values()), axis=0)
        ax.plot(cm, mean, color="C0", lw=2.5, label="mean over tools")
        ax.plot(cm, low, color="C3", lw=1.5, ls="--", label="worst tool")
        ax.axhline(PASS, color="k", lw=0.8, ls=":")
        ax.set(title=f"{task} ({len(per_tool)} tools)", xlabel="keypoint displacement [cm]",
               ylabel="success rate", ylim=(-0.05, 1.05))
        ax.legend(loc="lower left")
        lines.append("")
    fig.tight_layout()
    fig.savefig(out / "keypoint_robustness.png", dpi=110)
    (out / "keypoint_robustness.md").write_text("\n".join(lines))
    print(f"wrote {out / 'keypoint_robustness.md'}")


if __name__ == "__main__":
    sys.exit(main())
