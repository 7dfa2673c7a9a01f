"""The success model against the rollouts it learned from, per task, on fixed generated objects.

Per task: train (``toolanalogy train``'s defaults unless told: sequential discovery, then
``--active-budget`` rollouts of active sampling), draw the ablation's generated objects once
(``--generated`` of them, every suggested feature edited at once; half inside the working
ranges, half with one causal feature outside; the draw is cached next to the store and replayed),
simulate each on ``--generated-seeds`` seeds, and score on their exact (editor-measured) values:

* the seed-noise ceiling, the working-range rule and the success model (the default rule named
  by the model file, chosen from training rollouts alone);
* the learning curve: the success model refitted on the first n training rollouts, for n from
  the end of discovery to all of them.

The generated objects are only scored, never fitted to or tuned on. Prints one table and writes
the figure (``--plot``) and the summaries (``--json``).

Example:
    python benchmarks/success_model_curve.py --tasks pull,reach,scoop --store runs/store.sqlite \\
        --generated pull=300,reach=300,scoop=150 --plot docs/success_model_curve.png
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

from toolanalogy_reasoner.benchmark.ablation import results_entry, run_ablation
from toolanalogy_reasoner.benchmark.config import BenchConfig
from toolanalogy_reasoner.benchmark.plots import plot_learning_curve
from toolanalogy_reasoner.jsonable import jsonable
from toolanalogy_reasoner.pipeline import train
from toolanalogy_reasoner.pipeline.active import DEFAULT_ACTIVE_BUDGET
from toolanalogy_reasoner.sweeps import executor_for


def _counts(text: str, tasks: list[str]) -> dict[str, int]:
    if "=" not in text:
        return dict.fromkeys(tasks, int(text))
    return {k.strip(): int(v) for k, v in (p.split("=") for p in text.split(","))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Success-model accuracy against training rollouts on fixed generated "
        "objects, beside the working-range rule and the seed-noise ceiling.")
    parser.add_argument("--tasks", default="pull,reach,scoop", help="comma-separated tasks")
    parser.add_argument("--store", required=True, help="result store (reused across runs)")
    parser.add_argument("--out", default="runs/success_model_curve",
                        help="folder for the trained models (default runs/success_model_curve)")
    parser.add_argument("--active-budget", type=int, default=DEFAULT_ACTIVE_BUDGET,
                        help=f"active-sampling rollouts in training (default "
                        f"{DEFAULT_ACTIVE_BUDGET})")
    parser.add_argument("--generated", default="300",
                        help="generated objects per task: N or task=N,... (default 300)")
    parser.add_argument("--generated-seeds", type=int, default=2,
                        help="rollouts per generated object (default 2)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes")
    parser.add_argument("--plot", default=None, help="write the figure here (PNG)")
    parser.add_argument("--json", default=None, help="write the summaries here")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = parser.parse_args(argv)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    counts = _counts(args.generated, tasks)
    out = pathlib.Path(args.out)
    (out / "models").mkdir(parents=True, exist_ok=True)
    details: dict = {"tasks": {}}
    print(f"# success model curve: tasks {', '.join(tasks)}, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.1f}")
    print("| task | rollouts (discovery + active) | objects | ceiling | working ranges | "
          "success model | default rule | abstained | train s | objects s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with executor_for(args.workers) as executor:
        for task in tasks:
            t0 = time.perf_counter()
            trained = train(task, store=args.store, out=out / "models" / f"{task}.json",
                            executor=executor, active_budget=args.active_budget,
                            progress=not args.no_progress,
                            log=lambda line, t=task: print(f"  train {t}: {line}",
                                                           file=sys.stderr, flush=True))
            t_train = time.perf_counter() - t0
            config = BenchConfig(tasks=(task,), store=args.store, generated=counts[task],
                                 generated_seeds=args.generated_seeds, generated_observed=0)
            t0 = time.perf_counter()
            ab = run_ablation(task, trained, config, out, args.store, executor,
                              not args.no_progress, lambda line: print(line, file=sys.stderr))
            t_objects = time.perf_counter() - t0
            details["tasks"][task] = {"ablation": ab}
            entry = results_entry(ab)
            rules = ab["rules"]
            learned = rules.get("success-model") or {}
            n_train = ab["learning_curve"][-1]["rollouts"] if ab["learning_curve"] else "-"
            print(f"| {task} | {n_train} | {ab['n_objects']} | {_pct(entry['ceiling'])} | "
                  f"{_pct(rules['working-range']['accuracy'])} | "
                  f"{_pct(learned.get('accuracy'))} | {rules['default']} | "
                  f"{learned.get('abstained', '-')} | {t_train:.0f} | {t_objects:.0f} |",
                  flush=True)
            if args.json:
                pathlib.Path(args.json).write_text(json.dumps(jsonable(
                    {t: {k: v for k, v in info["ablation"].items() if k != "objects"}
                     for t, info in details["tasks"].items()}, finite=True), indent=1))
    for task, info in details["tasks"].items():
        print(f"{task} learning curve: " + ", ".join(
            f"{c['rollouts']}: {_pct(c['accuracy'])}" for c in info["ablation"]
            ["learning_curve"]))
    if args.plot:
        print(f"wrote {plot_learning_curve(details, pathlib.Path(args.plot))}")
    return 0


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


if __name__ == "__main__":
    sys.exit(main())
