"""The success model's learners on development draws, with exact feature values.

For each task the source tool's causal model is trained with the benchmark's settings
(``toolanalogy train``'s defaults, through the store given), and its training rollouts (the
one-at-a-time edits, the space-filling design, the active samples) are refitted with every
learner of :data:`~toolanalogy_reasoner.classify.success_model.KINDS`. Each is then checked on
``--draws`` generated objects of the ablation's generator
(:func:`~toolanalogy_reasoner.benchmark.ablation.generated_objects`: every slider uniform),
labelled by ``--label-seeds`` simulated seeds through the same store, at their exact feature
values. Printed per task and learner: accuracy per rollout (a verdict of suitable scores the
object's success rate, a rejection one minus it), its standard error, the paired difference
from the default learner, and the seed-noise ceiling of the draws.

``--seed`` (default 7001) seeds the draws. The benchmark's own ablation draws use seed 0 and
are a test set: the script warns when asked for them, since nothing may be tuned on them.
docs/discovery.md ("What limits the success model") reports this script's figures.

Usage:
    python benchmarks/success_model_learners.py --store dev.sqlite [--tasks pull,scoop]
        [--draws 300] [--seed 7001] [--label-seeds 2] [--workers 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def run_task(task: str, args, executor) -> dict:
    from toolanalogy_reasoner import pipeline
    from toolanalogy_reasoner.benchmark.ablation import generated_objects, simulated_outcomes
    from toolanalogy_reasoner.benchmark.config import BenchConfig
    from toolanalogy_reasoner.classify.success_model import KINDS, SuccessModel

    t0 = time.perf_counter()
    trained = pipeline.train(task, store=args.store, executor=executor, progress=False,
                             log=None, **BenchConfig(store=args.store).train_settings())
    model = trained.model
    base = SuccessModel.from_json(model.meta["success_model"])
    table = {e.name: e.feature for e in trained.counterfactuals.features}
    names = [f.name for f in model.features if f.name in table]
    cfg = BenchConfig(store=args.store, ablation_seed=args.seed)
    tools, _sliders, _refused, _cached = generated_objects(
        task, model, table, names, trained.counterfactuals.source_tool, args.draws, cfg)
    outcomes, _ = simulated_outcomes(task, tools, list(range(args.label_seeds)), args.store,
                                     executor, progress=True)
    rate = outcomes.mean(axis=1)
    physical = {f.name for f in model.features if f.kind == "physical"}
    x = np.array([[t.mass if n in physical else table[n].measure(t) for n in base.names]
                  for t in tools])
    ceiling = float(np.mean(np.maximum(rate, 1.0 - rate)))
    scores = {}
    for kind in KINDS:
        learner = SuccessModel(base.inputs, base.x, base.y, kind=kind, seed=base.seed,
                               penalty=base.penalty if kind == base.kind else None)
        p = learner.predict(x)
        scores[kind] = np.where(p >= 0.5, rate, 1.0 - rate)
    ref = scores[KINDS[0]]
    out = {"draws": len(tools), "training_rollouts": int(len(base.y)), "ceiling": ceiling,
           "seconds": time.perf_counter() - t0, "learners": {}}
    print(f"\n{task}: {len(tools)} draws (seed {args.seed}, {args.label_seeds} seeds each), "
          f"{len(base.y)} training rollouts; ceiling {100 * ceiling:.1f} %")
    for kind, s in scores.items():
        d = s - ref
        entry = {"accuracy": float(s.mean()), "se": float(s.std(ddof=1) / np.sqrt(len(s))),
                 "paired_difference": float(d.mean()),
                 "paired_se": float(d.std(ddof=1) / np.sqrt(len(d))),
                 "better": int(np.sum(d > 0)), "worse": int(np.sum(d < 0))}
        out["learners"][kind] = entry
        vs = ("(default)" if kind == KINDS[0] else
              f"{100 * entry['paired_difference']:+.1f} ± {100 * entry['paired_se']:.1f} "
              f"points against the default (better on {entry['better']}, worse on "
              f"{entry['worse']} draws)")
        print(f"  {kind:16s} {100 * entry['accuracy']:5.1f} ± {100 * entry['se']:.1f} %  {vs}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--store", required=True, metavar="PATH",
                        help="sweep store for the training and label rollouts (reused)")
    parser.add_argument("--tasks", default="pull,scoop",
                        help="comma-separated tasks (default: %(default)s)")
    parser.add_argument("--draws", type=int, default=300,
                        help="generated objects per task (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=7001,
                        help="seed of the draws (default %(default)s; 0 is the benchmark's)")
    parser.add_argument("--label-seeds", type=int, default=2,
                        help="simulated seeds per draw (default: %(default)s)")
    parser.add_argument("--workers", type=int, default=2, help="rollout processes")
    parser.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    if args.draws < 2 or args.label_seeds < 1 or args.workers < 1:
        parser.error("--draws must be >= 2, --label-seeds and --workers >= 1")
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from toolanalogy_reasoner.benchmark.config import BenchConfig
    from toolanalogy_reasoner.errors import UnknownTaskError
    from toolanalogy_reasoner.sweeps import LocalProcessExecutor
    from toolanalogy_reasoner.tasks import lookup_task

    try:
        tasks = [lookup_task(t.strip()).name for t in args.tasks.split(",") if t.strip()]
    except UnknownTaskError as exc:
        parser.error(str(exc))
    if args.seed == BenchConfig().ablation_seed:
        print(f"warning: seed {args.seed} gives the benchmark's own ablation draws, a test "
              "set; tune nothing on these figures", file=sys.stderr)
    report = {"seed": args.seed, "label_seeds": args.label_seeds, "tasks": {}}
    executor = LocalProcessExecutor(args.workers)
    try:
        for task in tasks:
            report["tasks"][task] = run_task(task, args, executor)
    finally:
        executor.close()
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(report, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
