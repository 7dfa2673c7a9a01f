"""Causal discovery (``toolanalogy train``) from an empty store: sequential against exhaustive.

Both procedures run in this one call, each into its own empty result store (temporary files),
on the same executor:

* **sequential** (the default of ``toolanalogy train``): each end of every feature's working
  range bisected, each edit's seeds stopped by the truncated SPRT, every feature's batch on one
  pool; ``--active-budget`` rollouts of active sampling after it (default 0 here: the figure is
  discovery's);
* **exhaustive** (``--procedure exhaustive``): 10 edits per feature on every seed, 2 refinement
  rounds per range end and the 48-setting joint grid (``--joint-cap``), as before.

Printed: wall time and rollouts of each, whether the causal features are identical, and each
causal working range's ends in slider units side by side, with whether they lie within one
sweep step (0.2) of the exhaustive result. The target (issue 12): sequential pull discovery
<= 60 s on this 2-core machine when it is quiet, same causal features, ends within one step.

``--exhaustive-model M.json`` compares the sequential run with an exhaustive model file made
earlier (``toolanalogy train --procedure exhaustive``; its rollouts and wall time are read from
the file) instead of running the exhaustive procedure again.

Examples:
    python benchmarks/discovery_speed.py --task pull --workers 2
    python benchmarks/discovery_speed.py --task pull --exhaustive-model runs/exh/pull.json
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import tempfile
import time

from toolanalogy_reasoner.discovery import read_model
from toolanalogy_reasoner.pipeline import DEFAULT_JOINT_CAP, train
from toolanalogy_reasoner.sweeps import executor_for

TARGET_S = 60.0  # [s] the target for pull discovery from an empty store, 2 cores
STEP = 0.2  # [slider] one step of the exhaustive sweep


def _run(procedure: str, args: argparse.Namespace, tmp: pathlib.Path, executor) -> dict:
    store = tmp / f"{procedure}.sqlite"
    start = time.perf_counter()
    extra = ({"active_budget": args.active_budget} if procedure == "sequential" else
             {"active_budget": 0, "joint_cap": args.joint_cap})
    result = train(args.task, seeds=args.seeds, store=store, out=tmp / f"{procedure}.json",
                   executor=executor, procedure=procedure, progress=not args.no_progress,
                   **extra)
    return {"wall": time.perf_counter() - start, "result": result}


def _ends(result) -> dict[str, tuple[float, float]]:
    """Causal features' working-range ends in slider units."""
    out = {}
    for f in result.model.causal_features:
        if f.boundary_tools:
            out[f.name] = (float(f.boundary_tools["low"]["slider"]),
                           float(f.boundary_tools["high"]["slider"]))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Time causal discovery from an empty store, sequential against "
        "exhaustive, and compare their causal features and working ranges.",
        epilog=f"Target: sequential pull discovery <= {TARGET_S:.0f} s on 2 quiet cores, the "
        "same causal features, every range end within one sweep step (0.2 slider).")
    parser.add_argument("--task", default="pull", help="pull, scoop or reach (default pull)")
    parser.add_argument("--seeds", type=int, default=10,
                        help="seeds per edit (sequential: the most per edit; default 10)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default all CPUs; 0 runs in this process)")
    parser.add_argument("--joint-cap", type=int, default=DEFAULT_JOINT_CAP,
                        help=f"exhaustive joint-grid cap (default {DEFAULT_JOINT_CAP})")
    parser.add_argument("--active-budget", type=int, default=0,
                        help="sequential: active-sampling rollouts after discovery (default 0)")
    parser.add_argument("--only", choices=["sequential", "exhaustive"], default=None,
                        help="run one procedure only")
    parser.add_argument("--exhaustive-model", default=None, metavar="JSON",
                        help="compare with this exhaustive model file instead of rerunning it")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = parser.parse_args(argv)
    if args.exhaustive_model:
        args.only = "sequential"

    load = os.getloadavg()
    print(f"# discovery speed: task {args.task}, {args.seeds} seeds, "
          f"{args.workers if args.workers is not None else os.cpu_count()} workers, "
          f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, Python "
          f"{platform.python_version()}, load average {load[0]:.1f} / {load[1]:.1f}")
    procedures = [args.only] if args.only else ["sequential", "exhaustive"]
    runs = {}
    with tempfile.TemporaryDirectory(prefix="discovery_speed_") as tmp, \
            executor_for(args.workers) as executor:
        for procedure in procedures:
            runs[procedure] = _run(procedure, args, pathlib.Path(tmp), executor)
            r, t = runs[procedure]["result"], runs[procedure]["result"].timings
            print(f"{procedure:10s} {runs[procedure]['wall']:7.1f} s  {r.n_tools:4d} tools, "
                  f"{r.n_run:5d} rollouts (sweeps {t['sweep'] + t['refine'] + t['joint']:.1f} "
                  f"s, active sampling {t.get('active', 0.0):.1f} s, success model "
                  f"{t.get('success_model', 0.0):.1f} s, edits {t['counterfactuals']:.1f} s, "
                  f"statistics {t['discovery']:.1f} s)", flush=True)
    seq = runs.get("sequential")
    if seq is not None and args.task == "pull":
        ok = seq["wall"] <= TARGET_S
        print(f"target: sequential pull <= {TARGET_S:.0f} s: {'met' if ok else 'NOT met'} "
              f"({seq['wall']:.1f} s at load {load[0]:.1f})")
    for procedure, run in runs.items():
        causal = [f"{f.name} ({f.effect:.2f}, p={f.p_value:.2g})"
                  for f in run["result"].model.features if f.causal]
        print(f"causal ({procedure}): {', '.join(causal) or 'none'}")
    if args.exhaustive_model:
        stored = read_model(args.exhaustive_model, task=args.task)
        runs["exhaustive"] = {"wall": float(stored.meta["timings"]["total"]),
                              "result": _Stored(stored)}
        print(f"exhaustive (from {args.exhaustive_model}) {runs['exhaustive']['wall']:.1f} s, "
              f"{runs['exhaustive']['result'].n_run} rollouts")
    if len(runs) == 2:
        a, b = runs["sequential"]["result"], runs["exhaustive"]["result"]
        same = {f.name for f in a.model.causal_features} == {f.name for f in
                                                             b.model.causal_features}
        print(f"same causal features: {'yes' if same else 'NO'}; rollouts "
              f"{a.n_run} vs {b.n_run} ({b.n_run / max(a.n_run, 1):.1f}x fewer); wall "
              f"{runs['sequential']['wall']:.0f} vs {runs['exhaustive']['wall']:.0f} s "
              f"({runs['exhaustive']['wall'] / max(runs['sequential']['wall'], 1e-9):.1f}x)")
        ea, eb = _ends(a), _ends(b)
        print("| feature | sequential [lo, hi] | exhaustive [lo, hi] | within one step |")
        print("|---|---|---|---|")
        for name in sorted(set(ea) | set(eb)):
            sa, sb = ea.get(name), eb.get(name)
            within = sa is not None and sb is not None and all(
                abs(x - y) <= STEP + 1e-9 for x, y in zip(sa, sb, strict=True))
            print(f"| {name} | {_fmt(sa)} | {_fmt(sb)} | {'yes' if within else 'NO'} |")
    return 0


class _Stored:
    """What the comparison reads of a training run, from its model file."""

    def __init__(self, model) -> None:
        self.model = model
        self.n_run = int(model.meta["rollouts"]["run"])


def _fmt(ends: tuple[float, float] | None) -> str:
    return "-" if ends is None else f"[{ends[0]:+.3f}, {ends[1]:+.3f}]"


if __name__ == "__main__":
    sys.exit(main())
