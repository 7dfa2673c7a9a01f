"""Wall time of causal discovery (``toolanalogy train``), fresh and resumed from the store.

One run of :func:`toolanalogy_reasoner.pipeline.train` for a task: the offline suggester's
features, 10 edits each, the source tool, the boundary refinement and the capped joint grid,
every counterfactual on ``--seeds`` seeds. It is timed twice:

* **fresh**: into an empty result store (a temporary file, unless ``--store`` is given), so
  every rollout is simulated;
* **resumed**: the same call again on the same store, so every rollout comes from the store
  and only the editing, the statistics and the files are redone. This is the case the issue's
  target (<= 60 s for pull with >= 120 counterfactual tools x 10 seeds, 2 cores) refers to.

``--resume-only`` skips the fresh run and times a resumed run on ``--store`` (default the
CLI's store, ``~/.cache/toolanalogy/sweeps.sqlite``), for when a fresh run was already made.

Examples:
    python benchmarks/discovery_speed.py --task pull --workers 2
    python benchmarks/discovery_speed.py --task pull --resume-only
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import tempfile
import time

from toolanalogy_reasoner.pipeline import DEFAULT_JOINT_CAP, DEFAULT_REFINE_STEPS, train

TARGET_S = 60.0  # [s] the target for a resumed pull discovery on 2 cores
MIN_TOOLS = 120  # counterfactual tools the target is stated for


def _run(task: str, args: argparse.Namespace, store: pathlib.Path, out: pathlib.Path) -> dict:
    start = time.perf_counter()
    result = train(task, seeds=args.seeds, store=store, out=out, workers=args.workers,
                   joint_cap=args.joint_cap, refine_steps=args.refine,
                   progress=not args.no_progress)
    wall = time.perf_counter() - start
    return {"wall": wall, "result": result}


def _report(label: str, run: dict, seeds: int) -> None:
    result, t = run["result"], run["result"].timings
    sims = t["sweep"] + t["refine"] + t["joint"]
    print(f"{label:8s} {run['wall']:8.1f} s  tools {result.n_tools:4d} x {seeds} seeds  "
          f"rollouts run {result.n_run:5d}, from store {result.n_skipped:5d}  "
          f"(sweeps {sims:.1f} s, counterfactual edits {t['counterfactuals']:.1f} s, "
          f"statistics {t['discovery']:.1f} s, files {t['write']:.1f} s)")
    if result.n_run:
        print(f"{'':8s} {result.n_run / max(sims, 1e-9):8.2f} rollouts/s while simulating")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Time causal discovery (toolanalogy train) fresh and resumed from the "
        "result store.",
        epilog="The resumed time is what the <= 60 s target (pull, >= 120 tools x 10 seeds, "
        "2 cores) refers to.")
    parser.add_argument("--task", default="pull", help="pull, scoop or reach (default pull)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per tool (default 10)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default all CPUs; 0 runs in this process)")
    parser.add_argument("--joint-cap", type=int, default=DEFAULT_JOINT_CAP,
                        help=f"joint-grid cap (default {DEFAULT_JOINT_CAP})")
    parser.add_argument("--refine", type=int, default=DEFAULT_REFINE_STEPS,
                        help=f"boundary bisection rounds (default {DEFAULT_REFINE_STEPS})")
    parser.add_argument("--store", default=None,
                        help="result store; default a temporary one for the fresh run (the "
                        "CLI's ~/.cache/toolanalogy/sweeps.sqlite with --resume-only)")
    parser.add_argument("--resume-only", action="store_true",
                        help="skip the fresh run; time a resumed run on --store")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = parser.parse_args(argv)

    print(f"# discovery speed: task {args.task}, {args.seeds} seeds, "
          f"{args.workers or os.cpu_count()} workers, {os.cpu_count()} CPUs, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory(prefix="discovery_speed_") as tmp:
        out = pathlib.Path(tmp) / f"{args.task}.json"
        if args.resume_only:
            store = pathlib.Path(args.store or "~/.cache/toolanalogy/sweeps.sqlite").expanduser()
        else:
            store = pathlib.Path(args.store) if args.store else pathlib.Path(tmp) / "s.sqlite"
            _report("fresh", _run(args.task, args, store, out), args.seeds)
        resumed = _run(args.task, args, store, out)
        _report("resumed", resumed, args.seeds)
    result = resumed["result"]
    enough = result.n_tools >= MIN_TOOLS and args.seeds >= 10
    ok = resumed["wall"] <= TARGET_S
    print(f"target: resumed <= {TARGET_S:.0f} s with >= {MIN_TOOLS} tools x 10 seeds: "
          f"{'met' if ok and enough else 'NOT met'} ({resumed['wall']:.1f} s, "
          f"{result.n_tools} tools x {args.seeds} seeds; "
          f"{result.n_run} rollouts had to be simulated)")
    causal = [f"{f.name} ({f.effect:.2f}, p={f.p_value:.2g})" for f in result.model.features
              if f.causal]
    print(f"causal: {', '.join(causal) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
