"""Running the benchmark: per task the ground truth, training, one ranking loop over every
method, the sensitivity and the ablation; then the outputs.

Every method, Ours included, sits behind the baselines' interface
(:meth:`~toolanalogy_reasoner.baselines.Baseline.rank_seeds`), so :func:`rank_method` is the one
loop that turns rankings into a :class:`~toolanalogy_reasoner.benchmark.rows.MethodRow`. All
rollouts and Ours' observations share one sweep executor.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from toolanalogy_envs import make_tool
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner import pipeline
from toolanalogy_reasoner.baselines import Baseline, make_baseline
from toolanalogy_reasoner.benchmark.ablation import ablation_summary, results_entry, run_ablation
from toolanalogy_reasoner.benchmark.config import TASKS, BenchConfig
from toolanalogy_reasoner.benchmark.metrics import top_n_accuracy
from toolanalogy_reasoner.benchmark.ours import OursMethod
from toolanalogy_reasoner.benchmark.plots import (
    plot_ablation,
    plot_learning_curve,
    plot_sensitivity_bars,
    plot_timing,
)
from toolanalogy_reasoner.benchmark.provenance import source_commit
from toolanalogy_reasoner.benchmark.report import cell, results_markdown
from toolanalogy_reasoner.benchmark.rows import MethodRow
from toolanalogy_reasoner.benchmark.sensitivity import sensitivity
from toolanalogy_reasoner.discovery import read_model
from toolanalogy_reasoner.errors import BenchError
from toolanalogy_reasoner.ground_truth import (
    DEFAULT_STORE,
    OBJECT_SETS,
    ground_truth,
    save_ground_truth,
    task_objects,
)
from toolanalogy_reasoner.jsonable import jsonable
from toolanalogy_reasoner.sweeps import Executor, executor_for
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["rank_method", "run_benchmark", "write_report"]

Say = Callable[[str], None]


def run_benchmark(config: BenchConfig, out: str | os.PathLike[str], *, progress: bool = True,
                  log: Say | None = None) -> dict[str, Any]:
    """Run the benchmark and write every output (see :mod:`toolanalogy_reasoner.bench`).

    Args:
        config: The settings (:class:`BenchConfig`, or :func:`quick_config`).
        out: Output folder (created).
        progress: Show progress bars.
        log: Called with one line per stage (None: silent).

    Returns:
        ``results.json``'s content, ``{task: {method: row}}``; every row (and the ablation
        entry) names the commit it ran on (:func:`~toolanalogy_reasoner.benchmark.provenance.
        source_commit`).
    """
    say = log or (lambda _line: None)
    started = time.perf_counter()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = config.store or str(DEFAULT_STORE)
    pathlib.Path(store).parent.mkdir(parents=True, exist_ok=True)
    config = dataclasses.replace(config, store=store)
    results: dict[str, dict[str, Any]] = {}
    details: dict[str, Any] = {"config": config.to_json(), "tasks": {},
                               "machine": {"cpus": os.cpu_count(),
                                           "platform": platform.platform(),
                                           "python": platform.python_version(),
                                           "commit": source_commit()}}
    with executor_for(config.workers, executor=config.executor,
                      ray_address=config.ray_address) as executor:
        for task in config.tasks:
            results[task], details["tasks"][task] = _run_task(task, config, out, store,
                                                              executor, progress, say)
            if task != config.tasks[-1]:  # the finished tasks survive a stop part-way
                details["seconds"] = time.perf_counter() - started
                details["complete"] = False
                _write_outputs(out, results, details)
    details["seconds"] = time.perf_counter() - started
    details["complete"] = True
    _write_outputs(out, results, details)
    say(f"wrote {out / 'results.json'}, {out / 'results.md'} and the plots in "
        f"{time.perf_counter() - started:.0f} s")
    return results


def _run_task(task: str, config: BenchConfig, out: pathlib.Path, store: str,
              executor: Executor, progress: bool,
              say: Say) -> tuple[dict[str, Any], dict[str, Any]]:
    """One task: ``(its results.json rows, its details.json entry)``."""
    t_task = time.perf_counter()
    stage: dict[str, float] = {}
    words = OBJECT_SETS[config.object_set][1]
    say(f"[{task}] ground truth: {len(task_objects(task, config.object_set))} {words} x "
        f"{config.gt_seeds} seeds")
    t0 = time.perf_counter()
    gt = ground_truth(task, seeds=config.gt_seeds, store=store, executor=executor,
                      progress=progress, role=config.object_set)
    save_ground_truth(gt, out / "gt")
    stage["ground_truth"] = time.perf_counter() - t0
    suitable = gt.names("suitable")
    say(f"[{task}] {gt.balance_message()}")
    candidates = [make_tool(n) for n in gt.objects]
    source = make_tool(lookup_task(task).source_tool)
    info: dict[str, Any] = {"n": len(suitable), "suitable": suitable,
                            "candidates": [c.name for c in candidates],
                            "ground_truth": gt.to_json_dict(), "methods": {}}
    trained = None
    n_generated = config.n_generated(task)
    if "ours" in config.methods or n_generated:
        trained = _train(task, config, out, store, executor, progress, stage, info, say)
    rows: dict[str, Any] = {}
    for name in sorted(config.methods, key=lambda m: m != "ours"):  # Ours first
        t0 = time.perf_counter()
        method = _method(name, task, trained, config, out, store, executor)
        row, extra = rank_method(method, name, task, candidates, source, suitable,
                                 config.seeds, progress)
        rows[row.method] = {**row.to_json(), "commit": source_commit()}
        info["methods"][row.method] = extra
        stage[name] = time.perf_counter() - t0
        say(f"[{task}] {row.method}: {cell(rows[row.method])} ({stage[name]:.0f} s)")
    if n_generated and trained is not None:
        t0 = time.perf_counter()
        info["ablation"] = run_ablation(task, trained, config, out, store, executor, progress,
                                        say)
        stage["ablation"] = time.perf_counter() - t0
    stage["total"] = time.perf_counter() - t_task
    info["stage_seconds"] = stage
    say(f"[{task}] done in {stage['total']:.0f} s: " + ", ".join(
        f"{k} {cell(v)}" for k, v in rows.items()))
    if info.get("ablation"):
        rows["ablation"] = {**results_entry(info["ablation"]), "commit": source_commit()}
    return rows, info


def _train(task: str, config: BenchConfig, out: pathlib.Path, store: str, executor: Executor,
           progress: bool, stage: dict[str, float], info: dict[str, Any],
           say: Say) -> pipeline.TrainResult:
    """Train Ours on the source tool, and measure the feature sensitivity of the run."""
    say(f"[{task}] training Ours on {lookup_task(task).source_tool} ({config.train_seeds} "
        "seeds)")
    t0 = time.perf_counter()
    trained = pipeline.train(task, out=out / "models" / f"{task}.json", store=config.store,
                             executor=executor, progress=progress,
                             log=lambda line: say(f"  train {task}: {line}"),
                             **config.train_settings())
    stage["train"] = time.perf_counter() - t0
    info["model"] = {"path": f"models/{task}.json",
                     "causal": [f.name for f in trained.model.causal_features],
                     "rollouts_run": trained.n_run, "rollouts_from_store": trained.n_skipped,
                     "timings": dict(trained.timings)}
    t0 = time.perf_counter()
    info["sensitivity"] = sensitivity(task, trained, config, store, executor)
    stage["sensitivity"] = time.perf_counter() - t0
    return trained


def _method(name: str, task: str, trained: pipeline.TrainResult | None, config: BenchConfig,
            out: pathlib.Path, store: str, executor: Executor) -> Baseline:
    """The method ``name`` set up for this run (Ours with the task's trained model)."""
    if name == "ours":
        assert trained is not None
        causal = [f.name for f in trained.model.causal_features]
        label = (f"Ours ({config.suggester} suggester, {config.train_seeds}-seed discovery, "
                 f"Chamfer classifier '{config.classifier}'; causal: "
                 f"{', '.join(causal) if causal else 'none found'})")
        return OursMethod(out / "models" / f"{task}.json", label=label,
                          method=config.classifier, vlm=config.vlm_second_opinion,
                          executor=executor, setup_seconds=trained.timings.get("total"),
                          ideal_sensing=config.ideal_sensing,
                          store=store if config.reuse_assessments else None)
    if name == "gt_object":
        return make_baseline(name, seeds=config.gt_seeds, store=store, executor=executor)
    return make_baseline(name)


def rank_method(method: Baseline, name: str, task: str, candidates: Sequence[Tool],
                source: Tool, suitable: Sequence[str], seeds: int,
                progress: bool) -> tuple[MethodRow, dict[str, Any]]:
    """One method on every placement seed: its row and what ``details.json`` records.

    Args:
        method: The method (a baseline, or Ours).
        name: The name it was asked for (``"dino"``; the row's ``baseline``).
        task: Task name.
        candidates: The candidate objects (the object set the run was given).
        source: The task's source tool.
        suitable: The ground truth's suitable names (``n``).
        seeds: Placement seeds ``0 .. seeds-1``.
        progress: Show progress bars.
    """
    result = method.rank_seeds(task, candidates, source, seeds=range(seeds),
                               progress=progress)
    extra = dict(result.details)
    if not result.ok:
        last = result.rankings[-1]
        return MethodRow.not_run(last.reason, label=last.label, seconds=last.seconds,
                                 baseline=name, method=last.method), extra
    rankings = result.rankings
    first = rankings[0]
    per_seed = [top_n_accuracy(r.order, suitable) if suitable else math.nan for r in rankings]
    seconds = [r.seconds for r in rankings]
    if not suitable:
        return MethodRow.no_suitable(first.label, name, first.method, seconds), extra
    return MethodRow.ok(per_seed, label=first.label, seconds=seconds,
                        per_object=result.seconds_per_object, baseline=name,
                        method=first.method, privileged=method.privileged), extra


def _write_outputs(out: pathlib.Path, results: Mapping[str, Any],
                   details: dict[str, Any]) -> None:
    """Write ``results.json``, ``details.json``, the plots and ``results.md``.

    Called after every task as well as at the end, so a run stopped part-way leaves the
    finished tasks' results (``details["complete"]`` is False until the last task is done).
    """
    order = {t: i for i, t in enumerate(TASKS)}
    results = {t: results[t] for t in sorted(results, key=lambda t: order.get(t, len(order)))}
    details["tasks"] = {t: details["tasks"][t] for t in results if t in details["tasks"]}
    _write_report(out, results, details)


def _write_report(out: pathlib.Path, results: Mapping[str, Any],
                  details: Mapping[str, Any]) -> pathlib.Path:
    """Write ``results.json``, ``details.json``, the plots and ``results.md``; the path of
    ``results.md``."""
    (out / "results.json").write_text(json.dumps(results, indent=2, allow_nan=False) + "\n")
    (out / "details.json").write_text(json.dumps(jsonable(details, finite=True), indent=2,
                                                 allow_nan=False) + "\n")
    plots = {"sensitivity": plot_sensitivity_bars(details, out / "sensitivity.png"),
             "ablation": plot_ablation(details, out / "ablation.png"),
             "learning_curve": plot_learning_curve(details, out / "learning_curve.png"),
             "timing": plot_timing(results, out / "timing.png")}
    path = out / "results.md"
    path.write_text(results_markdown(results, details, plots))
    return path


def write_report(out: str | os.PathLike[str]) -> pathlib.Path:
    """Rebuild ``results.md``, the plots and the ablation rows of ``DIR/results.json`` from
    ``DIR/results.json`` and ``DIR/details.json``.

    Nothing is simulated or observed. The ablation curves and rows are recomputed from the
    recorded inferred values and labels with
    :func:`~toolanalogy_reasoner.benchmark.ablation.ablation_accuracy` and the model files in
    ``DIR/models`` (so a change of the decision rule shows without a rerun).

    Returns:
        The path of ``results.md``.

    Raises:
        BenchError: ``DIR`` holds no benchmark results.
    """
    out = pathlib.Path(out)
    try:
        results = json.loads((out / "results.json").read_text())
        details = json.loads((out / "details.json").read_text())
    except FileNotFoundError as exc:
        raise BenchError(f"{out} holds no benchmark results ({exc.filename} is missing); run "
                         f"`toolanalogy bench --out {out}` first") from None
    for task, info in details["tasks"].items():
        ab = info.get("ablation")
        model_path = out / "models" / f"{task}.json"
        if ab and ab.get("objects") and model_path.is_file():
            ab.update(ablation_summary(ab["objects"], read_model(model_path)))
            if task in results:  # the row keeps the commit it was measured on
                kept = {k: v for k, v in (results[task].get("ablation") or {}).items()
                        if k == "commit"}
                results[task]["ablation"] = {**results_entry(ab), **kept}
    return _write_report(out, results, details)
