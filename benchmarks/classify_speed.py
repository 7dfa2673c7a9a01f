"""Classification speed: the paper's sequential Chamfer search vs the lattice and joint optimisers.

For each task, the source tool is edited to random causal sliders (objects the classifier
never saw), placed on the table at a random yaw, and observed in one partial view
(:func:`~toolanalogy_reasoner.geometry.synthetic_view`, 1 mm noise). Each object is then
classified three times in the same run: ``method="sequential"`` (the paper's procedure: per
feature an 11-value grid, two passes, every candidate edited, sampled and re-aligned),
``method="fast"`` (the precomputed lattice, ``classify/chamfer/fast.py``) and
``method="joint"`` (Gauss-Newton over pose and sliders at once, ``classify/chamfer/joint.py``).
Printed per task:

* the one-off builds (once per causal model, not per object): the fast optimiser's lattice,
  and the joint optimiser's start surfaces;
* the classification time per object for each (median and fastest, wall clock; median CPU),
  and each one's speed-up over the sequential search, the baseline (target: <= 0.25 s per
  object on every task; the paper reports 12 s for pull and scoop and 120 s for reach);
* the mean absolute error of each inferred causal feature, for each.

The causal features and working ranges come from causal model files: by default the trained
models of the library rows that ``docs/results_current/results.json`` reports
(``race_pull``, ``race_scoop`` and ``full_benchmark`` under ``docs/results_current/``), or the
``--model`` files given.

``--fit-config pipeline`` (the default) fits with the settings ``select`` and ``bench`` use
(:func:`~toolanalogy_reasoner.pipeline.select.default_fit_config`: the non-causal geometric
features as nuisance sliders, and for those fits the raced multi-start); the objects then
differ from the source in the nuisance sliders too. ``--fit-config paper`` fits the causal
sliders alone, the others held at the source value, as the paper does (the figures of this
script before the nuisance sliders).

Usage:
    python benchmarks/classify_speed.py [--tasks pull,scoop,reach] [--objects 5] [--seed 0]
                                        [--fit-config pipeline|paper]
                                        [--model pull=model_pull.json ...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time

import numpy as np

SOURCES = {"pull": "hockey_stick", "scoop": "wooden_spoon", "reach": "step_box"}
#: The default ``--model`` of each task: the trained model of the library row that
#: docs/results_current/results.json reports for it (docs/results.md, "merged results").
DEFAULT_MODELS = {task: os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs",
                                     "results_current", run, "models", f"{task}.json")
                  for task, run in (("pull", "race_pull"), ("scoop", "race_scoop"),
                                    ("reach", "full_benchmark"))}
CAMERA = np.array([1.2, -0.8, 1.0])  # [m] above and beside the table


def _fit_config(task: str, which: str):
    """The FitConfig of ``--fit-config``: the pipeline's for the task, or the paper's."""
    from toolanalogy_reasoner.classify import FitConfig
    from toolanalogy_reasoner.pipeline.select import default_fit_config

    return default_fit_config(task) if which == "pipeline" else FitConfig()


def _classifier(task: str, model_path: str, config):
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.classify.chamfer import ChamferClassifier
    from toolanalogy_reasoner.classify.success_model import model_rule
    from toolanalogy_reasoner.discovery import read_model

    tool = make_tool(SOURCES[task])
    model = read_model(model_path, task=task)
    # The model's own feature records (a suggester's feature need not be in the table), and
    # its default decision rule, as select and bench use them.
    clf = ChamferClassifier.from_model(model, tool, config=config, rule=model_rule(model))
    return tool, clf.features, clf


def _objects(tool, features, names, n: int, rng: np.random.Generator):
    from toolanalogy_reasoner.editing import edit
    from toolanalogy_reasoner.geometry import rotation_z, synthetic_view

    out = []
    while len(out) < n:
        sliders = {features[name]: float(rng.uniform(-1.0, 1.0)) for name in names}
        truth = edit(tool, sliders)
        pose = np.eye(4)
        pose[:3, :3] = rotation_z(rng.uniform(-math.pi, math.pi))
        pose[:3, 3] = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.0]
        mesh = truth.mesh.copy()
        mesh.apply_transform(pose)
        out.append((truth, synthetic_view(mesh, CAMERA, 1024, rng, noise=0.001)))
    return out


def _run(clf, features, objects, method: str) -> dict[str, object]:
    walls, cpus, errors = [], [], {n: [] for n in clf.judged_features}
    for truth, cloud in objects:
        c0, w0 = time.process_time(), time.perf_counter()
        result = clf.classify(cloud, camera=CAMERA, mass=float(truth.mass), method=method)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        for name in clf.judged_features:
            errors[name].append(abs(result.inferred[name] - features[name].measure(truth)))
    return {"median_s": statistics.median(walls), "min_s": min(walls),
            "median_cpu_s": statistics.median(cpus),
            "mean_abs_error": {n: float(np.mean(e)) for n, e in errors.items()}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="Target: <= 0.25 s per object on every task.")
    parser.add_argument("--tasks", default="pull,scoop,reach",
                        help="comma-separated tasks (default: %(default)s)")
    parser.add_argument("--objects", type=int, default=5,
                        help="held-out objects per task (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the objects' sliders")
    parser.add_argument("--model", action="append", default=[], metavar="TASK=PATH",
                        help="a causal model file for a task (repeatable; default: the model of "
                             "the task's library row in docs/results_current/results.json)")
    parser.add_argument("--fit-config", choices=("pipeline", "paper"), default="pipeline",
                        help="the fit's settings: those of select and bench (nuisance sliders, "
                             "raced multi-start), or the paper's (causal sliders only) "
                             "(default: %(default)s)")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    bad = [item for item in args.model if "=" not in item]
    if bad:
        parser.error(f"--model takes TASK=PATH, got {bad[0]!r}")
    models = dict(item.split("=", 1) for item in args.model)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    unknown = [t for t in tasks if t not in SOURCES]
    if unknown:
        parser.error(f"unknown task(s) {unknown}; choose from {', '.join(SOURCES)}")
    for task in tasks:
        models.setdefault(task, DEFAULT_MODELS[task])
        if not os.path.isfile(models[task]):
            parser.error(f"no causal model file {models[task]} for {task}: train one "
                         f"(toolanalogy train --task {task} --out model_{task}.json) and pass "
                         f"--model {task}=model_{task}.json")
    rng = np.random.default_rng(args.seed)
    report = {"load_average": list(os.getloadavg()), "cpus": os.cpu_count(),
              "fit_config": args.fit_config, "tasks": {}}
    print(f"load average {report['load_average'][0]:.1f} on {report['cpus']} CPUs "
          "(wall times on a shared machine are inflated; CPU times less so)")
    for task in tasks:
        tool, features, clf = _classifier(task, models[task],
                                          _fit_config(task, args.fit_config))
        prepare = clf.prepare()
        start = time.perf_counter()
        clf.surface_model()
        joint_prepare = time.perf_counter() - start
        objects = _objects(tool, features, clf.fit_features, args.objects, rng)
        results = {m: _run(clf, features, objects, m) for m in ("sequential", "fast", "joint")}
        seq = results["sequential"]
        nuisance = (f" (nuisance: {', '.join(clf.nuisance_features)})"
                    if clf.nuisance_features else "")
        print(f"\n{task} ({SOURCES[task]}; fitting {', '.join(clf.fit_features)}{nuisance}; "
              f"{args.objects} objects, {args.fit_config} fit settings)")
        print(f"  one-off builds (once per model): lattice {prepare:.2f} s, "
              f"{len(clf.lattice_levels()) ** len(clf.judged_features)} nodes; joint start "
              f"surfaces {joint_prepare:.2f} s")
        labels = {"sequential": "sequential (paper)", "fast": "fast lattice",
                  "joint": "joint Gauss-Newton"}
        entry = {"prepare_s": prepare, "joint_prepare_s": joint_prepare,
                 "features": list(clf.fit_features)}
        for method, res in results.items():
            errs = ", ".join(f"{n} {e:.4g}" for n, e in res["mean_abs_error"].items())
            res["ratio"] = seq["median_s"] / res["median_s"]
            res["cpu_ratio"] = seq["median_cpu_s"] / max(res["median_cpu_s"], 1e-9)
            if res["median_s"] <= 0.25:
                res["verdict"] = "met"
            elif res["median_cpu_s"] <= 0.25:
                res["verdict"] = "met on CPU time; wall time is inflated by the machine's load"
            else:
                res["verdict"] = "missed"
            print(f"  {labels[method]:19s} median {res['median_s']:.3f} s/object (fastest "
                  f"{res['min_s']:.3f} s, median CPU {res['median_cpu_s']:.3f} s); "
                  f"mean |error|: {errs}")
            if method != "sequential":
                print(f"  {'':19s} speed-up {res['ratio']:.1f}x wall, {res['cpu_ratio']:.1f}x "
                      f"CPU; 0.25 s/object target: {res['verdict']}")
            entry[method] = res
        report["tasks"][task] = entry
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(report, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
