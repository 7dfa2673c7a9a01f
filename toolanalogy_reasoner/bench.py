"""The benchmark runner: the paper's Table 1, its sensitivity figure and its feature ablation.

``toolanalogy bench --tasks pull,scoop,reach --seeds 10 --out DIR`` (or :func:`run_benchmark`)
measures, per task, how well each tool-selection method finds the objects that can do the task,
and writes the results next to the paper's numbers.

What one run does, per task
---------------------------
1. **Ground truth.** Every library object runs the task's skill with its true mesh, mass and
   keypoints on ``gt_seeds`` seeds (:func:`~toolanalogy_reasoner.ground_truth.ground_truth`);
   suitable at a success rate of at least 50 %. ``n`` is the number of suitable objects.
2. **Training "Ours".** :func:`~toolanalogy_reasoner.pipeline.train` on the task's source tool
   (suggest, counterfactual edits, sweeps, causal discovery). It only ever simulates the source
   tool and its edits: nothing of a library object reaches it.
3. **Ranking.** For each placement seed ``s`` in ``0 .. seeds-1`` (the seed moves where the
   scene puts each candidate when it is observed, rendered or simulated):

   * *Ours* observes every candidate (one depth view, a mass from the joint torques of a lift),
     classifies it with the trained model (the Chamfer optimiser ``toolanalogy select``
     defaults to) and ranks suitable candidates first, each group by its working-range margin
     (:class:`~toolanalogy_reasoner.pipeline.Selector` and the shared rule
     :func:`~toolanalogy_reasoner.ranking.rank_candidates`);
   * every baseline ranks the candidates
     (:func:`~toolanalogy_reasoner.baselines.make_baseline` ``(name).rank(..., seed=s)``).

   The seed's **top-n accuracy** is the fraction of the ``n`` suitable objects found among the
   method's ``n`` best-ranked candidates (the paper's metric). The table reports its mean and
   standard deviation over the seeds (population standard deviation, as the paper's ±: 90 ± 20
   is eight seeds at 100 % and two at 50 %). A method that cannot run here (no VLM endpoint,
   no keypoints on the reaching task) gets ``status: "not run"``, a reason and null numbers.
4. **Feature sensitivity.** For each suggested feature, the largest change of the success rate
   against the unedited source over its edits (the discovery effect), with its standard
   deviation over bootstrap resamples of the seeds, and the seed-noise floor of the causal
   test.
5. **Ablation on generated objects.** ``generated`` new objects per task (default 1000, the
   paper's count; ``generated_by_task`` overrides it per task): the source tool with every
   suggested feature edited at once. Causal sliders are drawn inside their working ranges for
   half of them and with one causal feature outside its range for the other half; non-causal
   sliders are uniform over the whole edit range. The accepted draws are cached next to the
   store and replayed (drawing is cheap except where coupled features make the editor refuse
   most draws). Each object is simulated on ``generated_seeds`` seeds (default 2, the fewest
   that give a seed disagreement; label: suitable at >= 50 %) through the sweep store, so an
   interrupted run resumes. Two predictions per object: the causal model's check on the editor's
   *measured* feature values (every object; nothing of perception in it), and, for the first
   ``generated_observed`` objects (default 200), Ours' own classification from one depth view
   and a lift, like a library object (the paper's bars; the difference between the two on the
   same objects is what perception and the Chamfer fit cost). Accuracy is computed when only the
   ``k`` most influential causal features (by discovery effect) are checked, ``k = 0 .. K``; ``k
   = 0`` checks nothing and calls every object suitable. A feature the classifier left unchecked
   for an object (a mass the lift only bounded from below, under the range's low end) is skipped
   for it, as the Selector does. The fit itself always uses every causal geometric feature: the
   ablation varies which values are *checked*. Accuracy is counted per rollout: each object
   scores the share of its seeds' outcomes its verdict agrees with, so a suitable verdict on an
   object that succeeded on one seed of two scores 0.5, and ``k = 0`` scores the share of
   successful rollouts. The ceiling (dashed) is then exact: the best any classifier that gives
   each object one verdict could reach on these rollouts, the mean of ``max(k, s - k) / s`` (``1
   - d/2`` with two seeds, ``d`` the share of objects whose seeds disagree). The paper's dashed
   line, one minus the mean pairwise disagreement between seeds (``1 - d``), is drawn dotted; it
   is not a bound on this accuracy. Why not every generated object observed: on 2 cores an
   observation and fit costs about 1.5-3 s, so 3 x 1000 of them alone would take over an hour.
6. **Timing** of classification per object and method: Ours' observation, fit and weighing
   per candidate (its lattice, built once per model, is reported apart); a baseline's
   ``rank`` time divided by the number of candidates (renders included; views rendered for one
   baseline are reused by the next within a process); GT-object's simulation time, the wall
   time of the stored rollouts of an object summed over its seeds.

Everything simulated goes through the resumable sweep store (``store``, by default the one
``toolanalogy gt`` and ``toolanalogy train`` use), so a rerun, or a run after those commands,
simulates only what is missing. ``--quick`` shrinks every count (see :func:`quick_config`) so a
one-task run takes a few minutes on 2 cores, for CI.

Outputs in ``DIR``: ``results.json`` (``{task: {method: {top_n_accuracy, std, status,
seconds, label, ...}}}``), ``results.md`` (Table 1 with the paper's numbers beside ours),
``details.json`` (per-seed rankings, ground truth, sensitivity, ablation, timings, settings),
``sensitivity.png``, ``ablation.png``, ``timing.png``, ``models/<task>.json`` (the trained
models and their per-feature plots) and ``gt/gt_<task>.{json,md}``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import inspect
import itertools
import json
import math
import multiprocessing
import os
import pathlib
import platform
import time
import traceback
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner import ground_truth as _ground_truth
from toolanalogy_reasoner import pipeline as _pipeline
from toolanalogy_reasoner.errors import BenchError, ReasonerError
from toolanalogy_reasoner.ranking import rank_candidates
from toolanalogy_reasoner.sweeps import executor_for
from toolanalogy_reasoner.tasks import TASK_NAMES, lookup_task

__all__ = [
    "METHOD_COLUMNS",
    "PAPER_TABLE",
    "BenchConfig",
    "BenchError",
    "ablation_accuracy",
    "quick_config",
    "run_benchmark",
    "rollout_ceiling",
    "seed_disagreement",
    "top_n_accuracy",
    "write_report",
]

TASKS = TASK_NAMES

#: Table columns in the paper's order: (baseline name, our column title, the paper's title).
METHOD_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("ours", "Ours", "Ours"),
    ("vlm_rgb", "VLM (RGB)", "GPT-5.2"),
    ("vlm_tobj", "VLM (t-OBJ)", "GPT-5.2 (t-OBJ)"),
    ("dino", "DINO", "DINOv3"),
    ("magic", "MAGIC", "MAGIC"),
    ("cotdet", "CoTDet", "CoTDet"),
    ("gt_object", "GT-object", "GT Obj."),
)

#: The paper's Table 1 (real robot, 10 seeds) as fractions: (mean, std), std None where the
#: paper gives none (deterministic baselines); None for "N/A".
PAPER_TABLE: dict[str, dict[str, tuple[float, float | None] | None]] = {
    "pull": {"ours": (0.90, 0.20), "vlm_rgb": (0.20, 0.245), "vlm_tobj": (0.15, 0.23),
             "dino": (0.50, None), "magic": (0.50, None), "cotdet": (0.50, None),
             "gt_object": (1.00, None)},
    "scoop": {"ours": (0.40, 0.20), "vlm_rgb": (0.0, 0.0), "vlm_tobj": (0.0, 0.0),
              "dino": (0.0, None), "magic": (0.0, None), "cotdet": (0.0, None),
              "gt_object": (0.50, None)},
    "reach": {"ours": (0.667, 0.258), "vlm_rgb": (0.0, 0.0), "vlm_tobj": (0.0, 0.0),
              "dino": None, "magic": None, "cotdet": (0.667, None), "gt_object": (1.00, None)},
}

BASELINES = ("vlm_rgb", "vlm_tobj", "dino", "magic", "cotdet", "gt_object")
STATUS_OK, STATUS_NOT_RUN = "ok", "not run"
_BOOTSTRAP = 500  # resamples of the seeds for the sensitivity error bars


def _default_of(func: Callable[..., Any], name: str) -> Any:
    """The default value of ``func``'s keyword ``name`` (the single source of a default)."""
    return inspect.signature(func).parameters[name].default


def _train_default(name: str) -> Any:
    return _default_of(_pipeline.train, name)


#: Ours' Chamfer optimiser unless told otherwise: whatever ``toolanalogy select`` uses
#: (:class:`~toolanalogy_reasoner.pipeline.Selector`'s default), read from its signature.
def default_classifier() -> str:
    """The classifier optimiser :class:`~toolanalogy_reasoner.pipeline.Selector` defaults to."""
    return str(_default_of(_pipeline.Selector, "method"))


# ============================================================================= configuration
@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """Settings of one benchmark run (the defaults are the full run).

    Defaults that belong to another command are read from it, not copied: ``gt_seeds`` from
    :func:`~toolanalogy_reasoner.ground_truth.ground_truth`, ``train_seeds``, ``n_values``,
    ``refine_steps`` and ``suggester`` from :func:`~toolanalogy_reasoner.pipeline.train`, and
    ``classifier`` from :class:`~toolanalogy_reasoner.pipeline.Selector` (what ``toolanalogy
    select`` uses).

    Attributes:
        tasks: Task names, in table order.
        seeds: Placement seeds per task (0 .. seeds-1) the methods rank under.
        gt_seeds: Rollouts per library object for its ground-truth label (and GT-object).
        train_seeds: Seeds per counterfactual in training (``toolanalogy train --seeds``).
        n_values: Edit values per feature in training.
        refine_steps: Bisection rounds per working-range boundary in training.
        joint_cap: Most joint-grid settings in training. Default 0 (``toolanalogy train``
            samples 48): the joint grid only fills the model's diagnostic table of
            interactions, the working ranges the classifier checks come before it, so the
            benchmark's numbers do not depend on it and it would add about 480 rollouts per
            task. Rollouts a default ``toolanalogy train`` stored are reused either way.
        generated: Generated objects per task for the ablation (the paper: 1000; 0 skips it).
        generated_by_task: Per-task overrides of ``generated`` (``{"scoop": 200}``).
        generated_seeds: Rollouts per generated object (>= 2, for the seed disagreement; the
            label and the ceiling both come from these seeds).
        generated_observed: How many of the generated objects (the first ones drawn; the
            draws alternate inside / outside the working ranges) Ours also observes and
            classifies from a depth view and a lift, like a library object. Every generated
            object is also checked with its measured (editor) feature values.
        methods: Methods to run (``"ours"`` and baseline names); others get no row.
        workers: Worker processes for rollouts and for Ours' observations (None: all CPUs;
            0: everything in this process).
        store: Result store path (None: the default ``~/.cache/toolanalogy/sweeps.sqlite``).
        suggester: Feature suggester of the training (``"offline"`` or ``"vlm"``).
        classifier: Chamfer optimiser of Ours, ``"fast"`` or ``"sequential"`` (default: the
            Selector's, see above).
        vlm_second_opinion: Let Ours ask the VLM boundary classifier about hollow-looking
            objects when an endpoint is configured.
        ablation_seed: Seed of the generated objects' slider draws.
        quick: This is a ``--quick`` run (recorded in the outputs).
    """

    tasks: tuple[str, ...] = TASKS
    seeds: int = 10
    gt_seeds: int = dataclasses.field(
        default_factory=lambda: int(_default_of(_ground_truth.ground_truth, "seeds")))
    train_seeds: int = dataclasses.field(default_factory=lambda: int(_train_default("seeds")))
    n_values: int = dataclasses.field(default_factory=lambda: int(_train_default("n_values")))
    refine_steps: int = dataclasses.field(
        default_factory=lambda: int(_train_default("refine_steps")))
    joint_cap: int = 0
    generated: int = 1000
    generated_by_task: Mapping[str, int] = dataclasses.field(default_factory=dict)
    generated_seeds: int = 2
    generated_observed: int = 200
    methods: tuple[str, ...] = ("ours", *BASELINES)
    workers: int | None = None
    store: str | None = None
    suggester: str = dataclasses.field(
        default_factory=lambda: str(_train_default("suggester")))
    classifier: str = dataclasses.field(default_factory=default_classifier)
    vlm_second_opinion: bool = True
    ablation_seed: int = 0
    quick: bool = False

    def __post_init__(self) -> None:
        tasks = [lookup_task(t).name for t in self.tasks]
        if not tasks:
            raise BenchError("no tasks given; pass e.g. --tasks pull,scoop,reach")
        object.__setattr__(self, "tasks", tuple(dict.fromkeys(tasks)))
        valid = ("ours", *BASELINES)
        bad = [m for m in self.methods if m not in valid]
        if bad:
            raise BenchError(f"unknown method(s) {bad}; valid: {', '.join(valid)}")
        object.__setattr__(self, "methods", tuple(dict.fromkeys(self.methods)))
        for name, low in (("seeds", 1), ("gt_seeds", 1), ("train_seeds", 2), ("n_values", 2),
                          ("refine_steps", 0), ("joint_cap", 0), ("generated", 0),
                          ("generated_seeds", 2), ("generated_observed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise BenchError(f"{name} must be an integer >= {low}, got {value!r}")
        per_task = {}
        for t, value in dict(self.generated_by_task).items():
            key = lookup_task(t).name
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise BenchError(f"generated_by_task[{t!r}] must be an integer >= 0, got "
                                 f"{value!r}")
            per_task[key] = value
        object.__setattr__(self, "generated_by_task", per_task)
        if self.workers is not None and (isinstance(self.workers, bool)
                                         or not isinstance(self.workers, int)
                                         or self.workers < 0):
            raise BenchError(f"workers must be an integer >= 0 (0 runs everything in this "
                             f"process), got {self.workers!r}")
        if self.classifier not in ("fast", "sequential"):
            raise BenchError(f"classifier must be 'fast' or 'sequential', got "
                             f"{self.classifier!r}")

    def n_generated(self, task: str) -> int:
        """Generated objects for ``task``'s ablation (``generated_by_task``, else ``generated``)."""
        return int(self.generated_by_task.get(task, self.generated))

    def to_json(self) -> dict[str, Any]:
        """The settings as a JSON-ready dict."""
        return {k: list(v) if isinstance(v, tuple) else dict(v) if isinstance(v, Mapping)
                else v for k, v in dataclasses.asdict(self).items()}


#: What ``--quick`` changes (every other setting keeps its full-run value). Four training seeds
#: are the fewest with which the causal test can reach significance after the Holm correction
#: over six or seven features (three seeds give p >= 0.008 on a clean step).
QUICK = {"seeds": 2, "gt_seeds": 3, "train_seeds": 4, "n_values": 4, "refine_steps": 0,
         "joint_cap": 0, "generated": 6, "generated_seeds": 2, "generated_observed": 6}


def quick_config(**overrides: Any) -> BenchConfig:
    """The ``--quick`` settings (:data:`QUICK`), with explicit overrides on top."""
    return BenchConfig(**{**QUICK, **overrides, "quick": True})


# ============================================================================= metrics
def top_n_accuracy(order: Sequence[str], suitable: Sequence[str]) -> float:
    """Fraction of the ``n`` suitable objects among the first ``n`` names of ``order``.

    Args:
        order: Candidate names, best first (a method's ranking).
        suitable: The ground truth's suitable names (``n = len(suitable)`` >= 1).

    Raises:
        BenchError: No suitable object (the metric is undefined).
    """
    truth = set(suitable)
    if not truth:
        raise BenchError("top-n accuracy is undefined without suitable objects")
    return len(truth & set(list(order)[:len(truth)])) / len(truth)


def seed_disagreement(outcomes: np.ndarray) -> float:
    """Mean over objects of the share of seed pairs whose outcomes differ.

    Args:
        outcomes: (objects, seeds) of 0/1, at least two seeds.
    """
    arr = np.asarray(outcomes, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 2 or arr.shape[0] == 0:
        raise BenchError(f"outcomes must be (objects, >= 2 seeds), got shape {arr.shape}")
    s = arr.shape[1]
    k = arr.sum(axis=1)
    return float(np.mean(k * (s - k) / (s * (s - 1) / 2)))


def rollout_ceiling(outcomes: np.ndarray) -> float:
    """The best accuracy any one-verdict-per-object classifier can reach on these rollouts.

    An object with ``k`` successes out of ``s`` seeds agrees with at most ``max(k, s - k)`` of
    them whatever the verdict, so the bound is the mean of ``max(k, s - k) / s``. With two
    seeds it is ``1 - d / 2``, where ``d`` is the share of objects whose seeds disagree
    (:func:`seed_disagreement`; the paper's dashed line is ``1 - d``, the agreement of two
    seeds with each other).

    Args:
        outcomes: (objects, seeds) of 0/1, at least one seed.
    """
    arr = np.asarray(outcomes, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 1 or arr.shape[0] == 0:
        raise BenchError(f"outcomes must be (objects, seeds), got shape {arr.shape}")
    rate = arr.mean(axis=1)
    return float(np.mean(np.maximum(rate, 1.0 - rate)))


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std())  # population std, as the paper's ±


# ============================================================================= Ours' workers
_WORKER: dict[str, Any] = {}


def _init_assess_worker(model_path: str, task: str, method: str, vlm: bool) -> None:
    """Build one Selector per worker process (its lattice is prepared once)."""
    from toolanalogy_reasoner.pipeline import Selector

    _WORKER["selector"] = Selector(model_path, task=task, method=method,
                                   vlm="auto" if vlm else None)


def _assess(job: tuple[int, Any, int]) -> dict[str, Any]:
    """Observe, weigh and classify one candidate; a compact, picklable report."""
    index, obj, seed = job
    selector = _WORKER["selector"]
    started = time.perf_counter()
    try:
        report = selector.assess(obj, seed=seed)
    except Exception as exc:  # noqa: BLE001 - reported, never turned into a verdict
        return {"index": index, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "wall": time.perf_counter() - started}
    return {"index": index, "name": report.name, "suitable": bool(report.suitable),
            "score": float(report.score), "explanation": report.explanation,
            "inferred": {k: float(v) for k, v in report.inferred.items()},
            "deciding_feature": report.deciding_feature, "mass": report.mass,
            "unchecked": [str(u) for u in getattr(report.classification, "unchecked", ())],
            "hollow_fraction": float(report.hollow_fraction),
            "second_opinion": report.second_opinion,
            "seconds": {k: float(v) for k, v in report.seconds.items()},
            "wall": time.perf_counter() - started}


def _assess_all(model_path: pathlib.Path, task: str, jobs: list[tuple[int, Any, int]],
                config: BenchConfig, *, desc: str, progress: bool) -> list[dict[str, Any]]:
    """Run :func:`_assess` over ``jobs`` in a process pool (or here with ``workers=0``)."""
    from tqdm.auto import tqdm

    out: list[dict[str, Any]] = []
    n_workers = config.workers if config.workers is not None else (os.cpu_count() or 1)
    n_workers = min(n_workers, len(jobs))
    with tqdm(total=len(jobs), desc=desc, unit="object", disable=not progress,
              dynamic_ncols=True) as bar:
        if n_workers <= 0 or len(jobs) <= 1 or config.workers == 0:
            _init_assess_worker(str(model_path), task, config.classifier,
                                config.vlm_second_opinion)
            for job in jobs:
                out.append(_assess(job))
                bar.update(1)
            _WORKER.clear()
        else:
            ctx = multiprocessing.get_context("spawn")
            with cf.ProcessPoolExecutor(
                    max_workers=n_workers, mp_context=ctx, initializer=_init_assess_worker,
                    initargs=(str(model_path), task, config.classifier,
                              config.vlm_second_opinion)) as pool:
                for result in pool.map(_assess, jobs, chunksize=1):
                    out.append(result)
                    bar.update(1)
    return sorted(out, key=lambda r: r["index"])


def _rank_reports(reports: Sequence[Mapping[str, Any]]) -> list[str]:
    """Names in the shared ranking order (:func:`toolanalogy_reasoner.ranking.rank_candidates`,
    the rule ``toolanalogy select`` uses)."""
    return [r["name"] for r in rank_candidates(reports)]


# ============================================================================= per-task stages
def _row_not_run(reason: str, *, label: str = "", seconds: float = 0.0,
                 baseline: str, method: str) -> dict[str, Any]:
    return {"top_n_accuracy": None, "std": None, "status": STATUS_NOT_RUN, "reason": reason,
            "seconds": seconds, "seconds_per_object": None, "label": label,
            "baseline": baseline, "method": method, "per_seed": None}


def _row_ok(per_seed: Sequence[float], *, label: str, seconds: Sequence[float],
            per_object: Sequence[float], baseline: str, method: str,
            privileged: bool = False) -> dict[str, Any]:
    mean, std = _mean_std(per_seed)
    sec = float(np.mean(seconds)) if len(seconds) else 0.0
    obj_mean, obj_std = _mean_std(per_object) if len(per_object) else (None, None)
    return {"top_n_accuracy": mean, "std": std, "status": STATUS_OK, "reason": "",
            "seconds": sec, "seconds_per_object": obj_mean, "seconds_per_object_std": obj_std,
            "label": label, "baseline": baseline, "method": method,
            "per_seed": [float(v) for v in per_seed], "privileged": privileged}


def _train(task: str, config: BenchConfig, out: pathlib.Path, executor: Any,
           progress: bool, say: Callable[[str], None]) -> Any:
    from toolanalogy_reasoner import pipeline

    return pipeline.train(task, suggester=config.suggester, seeds=config.train_seeds,
                          out=out / "models" / f"{task}.json", store=config.store,
                          executor=executor, n_values=config.n_values,
                          refine_steps=config.refine_steps, joint_cap=config.joint_cap,
                          progress=progress, log=lambda line: say(f"  train {task}: {line}"))


def _one_feature_tools(trained: Any) -> dict[str, list[Any]]:
    """Every one-feature counterfactual of a training run (sweep and refinement), by feature."""
    out: dict[str, list[Any]] = {}
    for edits in trained.counterfactuals.features:
        out[edits.name] = list(edits.counterfactuals)
    for c in trained.refined:
        out.setdefault(c.feature, []).append(c)
    return {k: sorted(v, key=lambda c: c.slider) for k, v in out.items()}


def _outcome_rows(env_id: str, tools: Sequence[Any], seeds: Sequence[int], store: Any,
                  executor: Any, code_version: str) -> dict[str, dict[int, Any]]:
    """Stored rollout rows ``{tool hash: {seed: row}}`` (rollouts missing from the store run)."""
    from toolanalogy_reasoner.sweeps import grid, run_sweep

    result = run_sweep(grid([env_id], list(tools), seeds=list(seeds)), store, executor,
                       code_version=code_version, progress=False)
    rows: dict[str, dict[int, Any]] = {}
    for row in result.rows:
        rows.setdefault(row.tool_hash, {})[int(row.seed)] = row
    return rows


def _sensitivity(task: str, trained: Any, config: BenchConfig, store: Any,
                 executor: Any) -> list[dict[str, Any]]:
    """Per feature: the discovery effect and its spread over bootstrap resamples of the seeds."""
    from toolanalogy_reasoner.sweeps import task_code_version

    model = trained.model
    seeds = [int(s) for s in model.meta.get("seeds", range(config.train_seeds))]
    per_feature = _one_feature_tools(trained)
    source = trained.counterfactuals.source_tool
    tools = [source, *(c.tool for cs in per_feature.values() for c in cs)]
    # The rollouts of the training itself: keyed by the code version it ran under (a file
    # edited since would otherwise make every one of them run again).
    code_version = (model.meta.get("rollouts") or {}).get("code_version") or \
        task_code_version(task)
    rows = _outcome_rows(lookup_task(task).env_id, tools, seeds, store, executor, code_version)

    def outcomes(tool: Any) -> np.ndarray:
        got = rows.get(tool.content_hash, {})
        return np.array([float(got[s].success) if s in got else np.nan for s in seeds])

    src = outcomes(source)
    rng = np.random.default_rng(config.ablation_seed)
    picks = rng.integers(0, len(seeds), size=(_BOOTSTRAP, len(seeds)))
    out = []
    for rec in model.features:
        mat = np.array([outcomes(c.tool) for c in per_feature.get(rec.name, [])])
        if mat.size == 0:
            continue
        with warnings.catch_warnings():  # all-NaN resamples (refused edits) stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            boot_src = np.nanmean(src[picks], axis=1)  # (B,) source rate per resample
            boot_vals = np.nanmean(mat[:, picks], axis=2)  # (v, B) rate per value
            boot = np.nanmax(np.abs(boot_vals - boot_src[None, :]), axis=0)  # (B,)
        out.append({"feature": rec.name, "kind": rec.kind, "unit": rec.unit,
                    "causal": bool(rec.causal), "effect": rec.effect,
                    "effect_std": float(np.nanstd(boot)) if np.isfinite(boot).any() else None,
                    "noise_floor": rec.extra.get("noise_floor"), "p_value": rec.p_value,
                    "working_range": None if rec.working_range is None else
                    list(rec.working_range), "n_values": int(mat.shape[0]),
                    "n_seeds": len(seeds)})
    return out


def _ground_truth_costs(task: str, gt: Any, store: Any, executor: Any) -> dict[str, float]:
    """Simulation wall time [s] per object, summed over its ground-truth seeds."""
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.sweeps import task_code_version

    tools = [make_tool(n) for n in gt.objects]
    seeds = sorted({s for o in gt.objects.values() for s in o.seeds})
    rows = _outcome_rows(gt.env_id, tools, seeds, store, executor, task_code_version(gt.env_id))
    return {t.name: float(sum((r.wall_time or 0.0) for r in rows.get(t.content_hash, {})
                              .values())) for t in tools}


def _rank_ours(task: str, trained: Any, candidates: Sequence[str], suitable: Sequence[str],
               config: BenchConfig, out: pathlib.Path, progress: bool) -> tuple[dict, dict]:
    """Ours on every placement seed: the row and the per-seed details."""
    model = trained.model
    causal = [f.name for f in model.causal_features]
    label = (f"Ours ({config.suggester} suggester, {config.train_seeds}-seed discovery, "
             f"Chamfer classifier '{config.classifier}'; causal: "
             f"{', '.join(causal) if causal else 'none found'})")
    model_path = out / "models" / f"{task}.json"
    jobs = [(k, name, seed) for k, (seed, name) in
            enumerate(itertools.product(range(config.seeds), candidates))]
    t0 = time.perf_counter()
    results = _assess_all(model_path, task, jobs, config, desc=f"ours {task}",
                          progress=progress)
    elapsed = time.perf_counter() - t0
    errors = [r for r in results if "error" in r]
    if errors:
        first = errors[0]
        return (_row_not_run(f"failed on {len(errors)} of {len(results)} observations; first: "
                             f"{first['error']}", label=label, seconds=elapsed,
                             baseline="ours", method="ours"),
                {"errors": [{k: e[k] for k in ("index", "error", "traceback")}
                            for e in errors[:3]]})
    per_seed, orders, per_object, reports = [], [], [], []
    for seed in range(config.seeds):
        mine = results[seed * len(candidates):(seed + 1) * len(candidates)]
        order = _rank_reports(mine)
        orders.append(order)
        per_seed.append(top_n_accuracy(order, suitable) if suitable else math.nan)
        per_object += [sum(r["seconds"].values()) for r in mine]
        reports.append({r["name"]: {k: r[k] for k in ("suitable", "score", "explanation",
                                                       "inferred", "mass", "unchecked",
                                                       "seconds")}
                        for r in mine})
    opinions = [r["second_opinion"] for r in results if r["second_opinion"]]
    if any("skipped" not in o for o in opinions):
        label += "; VLM second opinion on hollow-looking objects"
    elif opinions:
        label += "; VLM second opinion on hollow-looking objects skipped (no endpoint)"
    seconds = [sum(per_object[i * len(candidates):(i + 1) * len(candidates)])
               for i in range(config.seeds)]
    details = {"orders": orders, "reports": reports, "wall_seconds": elapsed,
               "setup_seconds": trained.timings.get("total"),
               "stage_seconds": _stage_means(results)}
    if not suitable:
        return _no_suitable_row(label, "ours", "ours", seconds), details
    return _row_ok(per_seed, label=label, seconds=seconds, per_object=per_object,
                   baseline="ours", method="ours"), details


def _stage_means(results: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    stages: dict[str, list[float]] = {}
    for r in results:
        for k, v in r["seconds"].items():
            stages.setdefault(k, []).append(v)
    return {k: float(np.mean(v)) for k, v in stages.items()}


def _no_suitable_row(label: str, baseline: str, method: str,
                     seconds: Sequence[float]) -> dict[str, Any]:
    return _row_not_run("the simulated ground truth has no suitable object for this task, so "
                        "top-n accuracy is undefined (n = 0)", label=label,
                        seconds=float(np.mean(seconds)) if len(seconds) else 0.0,
                        baseline=baseline, method=method)


def _rank_baseline(name: str, task: str, candidates: Sequence[Any], source: Any,
                   suitable: Sequence[str], config: BenchConfig, store: Any, executor: Any,
                   gt_costs: Mapping[str, float], progress: bool) -> tuple[dict, dict]:
    """One baseline on every placement seed: the row and the per-seed details."""
    from tqdm.auto import tqdm

    from toolanalogy_reasoner.baselines import make_baseline

    kwargs: dict[str, Any] = {}
    if name == "gt_object":
        kwargs = {"seeds": config.gt_seeds, "store": store, "executor": executor}
    baseline = make_baseline(name, **kwargs)
    rankings = []
    # GT-object's score is the success rate over its own seeds, the same at every placement
    # seed: it is ranked once and that ranking is scored on every seed.
    n_calls = 1 if name == "gt_object" else config.seeds
    for seed in tqdm(range(n_calls), desc=f"{name} {task}", unit="seed", disable=not progress,
                     dynamic_ncols=True):
        try:
            ranking = baseline.rank(task, list(candidates), source, seed=seed)
        except Exception as exc:  # noqa: BLE001 - a broken baseline is a "not run" row
            return (_row_not_run(f"failed at seed {seed}: {type(exc).__name__}: {exc}",
                                 baseline=name, method=getattr(baseline, "method", name)),
                    {"traceback": traceback.format_exc()})
        rankings.append(ranking)
        if not ranking.ok:  # e.g. no endpoint, or one that stopped answering
            return (_row_not_run(ranking.reason if seed == 0 else
                                 f"stopped at seed {seed}: {ranking.reason}",
                                 label=ranking.label, seconds=ranking.seconds, baseline=name,
                                 method=ranking.method), {})
    first = rankings[0]
    if name == "gt_object":
        rankings = rankings * config.seeds
    n = len(candidates)
    per_seed = [top_n_accuracy(r.order, suitable) if suitable else math.nan for r in rankings]
    seconds = [r.seconds for r in rankings]
    if name == "gt_object":
        per_object = [gt_costs[c.name] for c in candidates]
    else:
        per_object = [r.seconds / n for r in rankings]
    details = {"orders": [list(r.order) for r in rankings],
               "scores": [dict(r.scores) for r in rankings],
               "reason": first.reason}
    if not suitable:
        return _no_suitable_row(first.label, name, first.method, seconds), details
    return _row_ok(per_seed, label=first.label, seconds=seconds, per_object=per_object,
                   baseline=name, method=first.method,
                   privileged=bool(getattr(baseline, "privileged", False))), details


# ============================================================================= ablation
def _slider_bounds(rec: Any) -> tuple[float, float]:
    """The working range of a causal feature in slider units (the whole edit range if unknown)."""
    tools = rec.boundary_tools or {}
    lo = tools.get("low", {}).get("slider", -1.0)
    hi = tools.get("high", {}).get("slider", 1.0)
    return float(lo), float(hi)


#: Version of :func:`_draw_generated` and the redraw loop of :func:`_generated_objects`; bump
#: it when either changes, so cached draws are not replayed.
_DRAW_VERSION = 1


def _draw_generated(model: Any, names: Sequence[str], i: int,
                    rng: np.random.Generator) -> dict[str, float]:
    """Sliders of generated object ``i``: causal ones inside their working ranges (even ``i``)
    or with one causal feature outside (odd ``i``); non-causal ones uniform on [-1, 1]."""
    causal = [f for f in model.causal_features if f.name in names]
    sliders = {n: float(rng.uniform(-1.0, 1.0)) for n in names}
    outside = None
    if i % 2 == 1:
        roomy = [f for f in causal if _slider_bounds(f)[0] > -1.0 + 1e-6
                 or _slider_bounds(f)[1] < 1.0 - 1e-6]
        if roomy:
            outside = roomy[int(rng.integers(len(roomy)))].name
    for f in causal:
        lo, hi = _slider_bounds(f)
        if f.name != outside:
            sliders[f.name] = float(rng.uniform(lo, hi))
            continue
        below, above = max(lo + 1.0, 0.0), max(1.0 - hi, 0.0)
        u = float(rng.uniform(0.0, below + above))
        sliders[f.name] = -1.0 + u if u < below else hi + (u - below)
    return sliders


def _by_influence(model: Any) -> list[Any]:
    """Causal features with a working range, most influential first: largest discovery
    effect, then smallest p-value, then name."""
    return sorted((f for f in model.causal_features if f.working_range is not None),
                  key=lambda f: (-(f.effect or 0.0), f.p_value if f.p_value is not None
                                 else 1.0, f.name))


def _unchecked(report: Mapping[str, Any], model: Any) -> set[str]:
    """Causal features the classifier left unchecked for this object.

    The Selector's own list (``report["unchecked"]``) when the report has one. Otherwise its
    rule for a weighing that only bounded the mass from below: a lower bound under the mass
    range's low end proves nothing, so mass stays unchecked (a lower bound inside or above the
    range is checked like an estimate).
    """
    if report.get("unchecked") is not None:
        return {str(u) for u in report["unchecked"]}
    out: set[str] = set()
    mass = report.get("mass")
    if isinstance(mass, Mapping) and mass.get("lower_bound"):
        for f in model.causal_features:
            if f.kind == "physical" and f.unit == "kg" and f.working_range is not None:
                value = (report.get("inferred") or {}).get(f.name, mass.get("kg"))
                if value is None or value < f.working_range[0]:
                    out.add(f.name)
    return out


def ablation_accuracy(reports: Sequence[Mapping[str, Any]], labels: Sequence[bool],
                      model: Any) -> list[dict[str, Any]]:
    """Accuracy when only the ``k`` most influential causal features are checked.

    Args:
        reports: Per object, ``inferred`` (``{feature: value}``: Ours' fitted geometric values
            and weighed mass, or the editor's measured values) and optionally ``unchecked``
            (the features the classifier could not check), ``mass`` (the weighing report) and
            the Selector's own verdict ``suitable``.
        labels: Per object, its simulated success rate over its seeds (in [0, 1]; a bool
            label counts as 0 or 1).
        model: The causal model (working ranges; features ranked by :func:`_by_influence`).

    Returns:
        One entry per ``k = 0 .. K``: ``{k, features, accuracy, stderr, n,
        predicted_suitable, n_unchecked}``. ``accuracy`` is the mean over objects of the
        share of the object's rollouts the verdict agrees with (a suitable verdict agrees
        with each success, an unsuitable one with each failure), so seed noise costs accuracy
        exactly as it does in :func:`rollout_ceiling`; ``stderr`` is its standard error over
        objects. An object is predicted suitable when each checked
        feature with a value lies in its working range, the rule of
        :class:`~toolanalogy_reasoner.classify.ChamferClassifier`. A feature the classifier
        left unchecked for an object (:func:`_unchecked`, e.g. a mass the lift only bounded
        from below, under the range's low end) is skipped for that object, as the Selector
        does; ``n_unchecked`` counts the objects where that happened for one of the ``k``
        features. The last entry also counts ``agrees_with_selector``: how often the rule with
        every causal feature gives the Selector's verdict (they differ only where a VLM
        second opinion overruled the fit).
    """
    ranked = _by_influence(model)
    truth = np.asarray(labels, dtype=float)  # success rate per object (0/1 for a label)
    skipped = [_unchecked(r, model) for r in reports]
    out = []
    pred = np.ones(len(reports), dtype=bool)
    for k in range(len(ranked) + 1):
        used = ranked[:k]
        pred = np.array([all(f.working_range[0] <= r["inferred"][f.name] <= f.working_range[1]
                             for f in used if f.name not in skip
                             and r["inferred"].get(f.name) is not None)
                         for r, skip in zip(reports, skipped, strict=True)], dtype=bool)
        # Per object: the share of its rollouts the verdict agrees with.
        agree = np.where(pred, truth, 1.0 - truth)
        acc = float(agree.mean()) if len(truth) else None  # None: no objects
        out.append({"k": k, "features": [f.name for f in used], "accuracy": acc,
                    "stderr": None if acc is None else
                    float(agree.std() / math.sqrt(len(truth))), "n": int(len(truth)),
                    "predicted_suitable": int(pred.sum()),
                    "n_unchecked": int(sum(1 for skip in skipped
                                           if any(f.name in skip for f in used)))})
    verdicts = [r.get("suitable") for r in reports]
    if out and reports and all(v is not None for v in verdicts):
        out[-1]["agrees_with_selector"] = int(np.sum(np.array(verdicts, dtype=bool) == pred))
    return out


def _file_digest(paths: Sequence[pathlib.Path]) -> str:
    h = hashlib.sha256()
    for path in sorted(paths):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _draws_cache_path(task: str, model: Any, names: Sequence[str], source: Any,
                      config: BenchConfig) -> pathlib.Path:
    """Where the accepted slider draws of a task's generated objects are cached.

    The key covers everything the draws depend on: the task, the draw seed, the source tool,
    the edited features, the model's causal features and slider-unit working ranges, the
    editor's code and :data:`_DRAW_VERSION`. A replayed draw the editor now refuses makes the
    whole sequence be drawn again.
    """
    from toolanalogy_reasoner import counterfactuals, editing

    feats = [[f.name, f.kind, bool(f.causal),
              None if f.working_range is None else [float(v) for v in f.working_range],
              list(_slider_bounds(f)) if f.causal else None] for f in model.features]
    code = _file_digest([*pathlib.Path(editing.__file__).parent.glob("*.py"),
                         pathlib.Path(counterfactuals.__file__)])
    payload = json.dumps([task, config.ablation_seed, source.content_hash, list(names), feats,
                          code, _DRAW_VERSION], sort_keys=True)
    digest = hashlib.sha256(payload.encode()).hexdigest()[:16]
    return pathlib.Path(config.store or ".").parent / "ablation_draws" / f"{task}-{digest}.json"


def _generated_objects(task: str, model: Any, table: Mapping[str, Any], names: Sequence[str],
                       source: Any, n: int, config: BenchConfig
                       ) -> tuple[list[Any], list[dict[str, float]], int, bool]:
    """The first ``n`` generated objects: (tools, slider draws, refused draws, from cache).

    The draws are a deterministic sequence (``ablation_seed``); draws the editor refuses are
    redrawn. Most of the cost is in refused draws where features are coupled (a box's top area
    and its footprint), so the accepted draws are cached next to the store and replayed.
    """
    from toolanalogy_reasoner.counterfactuals import make_counterfactual

    path = _draws_cache_path(task, model, names, source, config)
    if path.is_file():
        try:
            cached = json.loads(path.read_text())
            if len(cached["draws"]) >= n:
                draws = [dict(d) for d in cached["draws"][:n]]
                tools = [make_counterfactual(source, d, features=table, role="generated").tool
                         for d in draws]
                refused = int(cached["refused_until"][n - 1]) if n else 0
                return tools, draws, refused, True
        except (OSError, ValueError, KeyError, ReasonerError):
            pass  # a stale or broken cache: draw again
    rng = np.random.default_rng([config.ablation_seed, TASKS.index(task)])
    tools, draws, refused_until, refused = [], [], [], 0
    seen: set[str] = set()
    while len(tools) < n and refused < 50 * n + 50:
        draw = _draw_generated(model, names, len(tools), rng)
        try:
            cf_ = make_counterfactual(source, draw, features=table, role="generated")
        except ReasonerError:
            refused += 1
            continue
        if cf_.tool.content_hash in seen:
            refused += 1
            continue
        seen.add(cf_.tool.content_hash)
        tools.append(cf_.tool)
        draws.append(draw)
        refused_until.append(refused)
    if len(tools) == n:
        with contextlib.suppress(OSError):  # a read-only cache folder only costs time
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"task": task, "draws": draws,
                                       "refused_until": refused_until}))
            os.replace(tmp, path)
    return tools, draws, refused, False


def _ablation(task: str, trained: Any, config: BenchConfig, out: pathlib.Path, store: Any,
              executor: Any, progress: bool, say: Callable[[str], None]) -> dict[str, Any]:
    """Generated objects: simulated labels, and Ours' checks with measured and inferred values.

    Every generated object is simulated on ``generated_seeds`` seeds through the sweep store
    (so an interrupted run resumes) and checked with its measured feature values (what the
    editor built: the causal model's ranges alone). The first ``generated_observed`` are also
    observed and classified by Ours from a depth view and a lift, like a library object (the
    paper's bars): the gap between the two curves on the same objects is what perception and
    the Chamfer fit cost.
    """
    from toolanalogy_reasoner.ground_truth import SUITABLE_THRESHOLD
    from toolanalogy_reasoner.sweeps import grid, run_sweep, task_code_version

    model = trained.model
    table = {e.name: e.feature for e in trained.counterfactuals.features}
    names = [f.name for f in model.features if f.name in table]
    source = trained.counterfactuals.source_tool
    n = config.n_generated(task)
    t0 = time.perf_counter()
    tools, sliders, refused, from_cache = _generated_objects(task, model, table, names, source,
                                                             n, config)
    t_generate = time.perf_counter() - t0
    n_observed = min(config.generated_observed, len(tools))
    seeds = list(range(config.generated_seeds))
    say(f"  ablation {task}: {len(tools)} generated objects ({refused} draws the editor "
        f"refused{', replayed from the cache' if from_cache else ''}), simulating "
        f"{len(seeds)} seeds each; Ours observes the first {n_observed}")
    t0 = time.perf_counter()
    result = run_sweep(grid([lookup_task(task).env_id], tools, seeds=seeds), store, executor,
                       code_version=task_code_version(task), progress=progress)
    rows: dict[str, dict[int, bool]] = {}
    for row in result.rows:
        rows.setdefault(row.tool_hash, {})[int(row.seed)] = bool(row.success)
    outcomes = np.array([[float(rows[t.content_hash][s]) for s in seeds] for t in tools])
    outcomes = outcomes.reshape(len(tools), len(seeds))
    t_sim = time.perf_counter() - t0
    labels = [bool(o.mean() >= SUITABLE_THRESHOLD) for o in outcomes]
    t0 = time.perf_counter()
    checked = [f.name for f in _by_influence(model) if f.name in table]
    measured = [{name: float(table[name].measure(tool)) for name in checked} for tool in tools]
    t_measure = time.perf_counter() - t0
    t0 = time.perf_counter()
    jobs = [(i, tools[i], i) for i in range(n_observed)]
    reports = _assess_all(out / "models" / f"{task}.json", task, jobs, config,
                          desc=f"ablation {task}", progress=progress) if jobs else []
    t_classify = time.perf_counter() - t0
    by_index = {r["index"]: r for r in reports}
    objects = []
    for i, (draw, outcome, label, values) in enumerate(zip(sliders, outcomes, labels, measured,
                                                           strict=True)):
        r = by_index.get(i)
        obj = {"sliders": draw, "outcomes": outcome.tolist(), "label": label,
               "measured": values, "observed": r is not None}
        if r is not None:
            obj.update({"suitable": r.get("suitable"), "inferred": r.get("inferred"),
                        "mass": r.get("mass"), "unchecked": r.get("unchecked"),
                        "error": r.get("error")})
        objects.append(obj)
    summary = _ablation_summary(objects, model)
    return {"n_objects": len(tools), "n_refused_draws": refused, "draws_from_cache": from_cache,
            "seeds": seeds, "n_observed": n_observed, **summary,
            "classification_errors": [r["error"] for r in reports if "error" in r][:5],
            "seconds": {"generate": t_generate, "simulate": t_sim, "measure": t_measure,
                        "classify": t_classify},
            "rollouts_run": result.n_run, "rollouts_from_store": result.n_skipped,
            "objects": objects}


def _ablation_summary(objects: Sequence[Mapping[str, Any]], model: Any) -> dict[str, Any]:
    """The ablation's curves and ceilings from its objects (also used by :func:`write_report`).

    Accuracy is per rollout (:func:`ablation_accuracy`); ``ceiling`` is
    :func:`rollout_ceiling`, the most any classifier could reach on these rollouts, and
    ``seed_agreement`` the paper's dashed line (1 - :func:`seed_disagreement`).
    ``accuracy_by_k``: Ours' inferred values on the observed objects (the paper's bars);
    ``accuracy_by_k_measured``: the measured values on every generated object;
    ``accuracy_by_k_measured_observed``: the measured values on the observed objects only (the
    same objects as ``accuracy_by_k``, so the two differ only by perception and the fit).
    """
    def ceiling(objs: Sequence[Mapping[str, Any]]) -> float | None:
        return rollout_ceiling(np.array([o["outcomes"] for o in objs])) if objs else None

    def agreement(objs: Sequence[Mapping[str, Any]]) -> float | None:
        return 1.0 - seed_disagreement(np.array([o["outcomes"] for o in objs])) if objs \
            else None

    def share(objs: Sequence[Mapping[str, Any]]) -> float | None:
        return float(np.mean([o["label"] for o in objs])) if objs else None

    def success(objs: Sequence[Mapping[str, Any]]) -> float | None:
        return float(np.mean([np.mean(o["outcomes"]) for o in objs])) if objs else None

    def rates(objs: Sequence[Mapping[str, Any]]) -> list[float]:
        return [float(np.mean(o["outcomes"])) for o in objs]

    observed = [o for o in objects if o.get("observed", True) and o.get("inferred") is not None
                and not o.get("error")]
    known = [o for o in objects if o.get("measured") is not None]  # older runs lack them
    known_obs = [o for o in observed if o.get("measured") is not None]

    def as_measured(objs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
        return [{"inferred": o["measured"], "unchecked": []} for o in objs]

    out = {"n_classified": len(observed),
           "suitable_share": share(objects), "observed_suitable_share": share(observed),
           "success_share": success(objects), "observed_success_share": success(observed),
           "ceiling": ceiling(objects), "ceiling_observed": ceiling(observed),
           "seed_agreement": agreement(objects),
           "seed_agreement_observed": agreement(observed),
           "accuracy_by_k": ablation_accuracy(observed, rates(observed), model),
           "accuracy_by_k_measured": ablation_accuracy(
               as_measured(known), rates(known), model) if known else [],
           "accuracy_by_k_measured_observed": ablation_accuracy(
               as_measured(known_obs), rates(known_obs), model) if known_obs else []}
    out["seed_disagreement"] = None if out["seed_agreement"] is None else \
        1.0 - out["seed_agreement"]
    return out


# ============================================================================= the runner
def run_benchmark(config: BenchConfig, out: str | os.PathLike[str], *, progress: bool = True,
                  log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the benchmark and write every output (see the module docstring).

    Args:
        config: The settings (:class:`BenchConfig`, or :func:`quick_config`).
        out: Output folder (created).
        progress: Show progress bars.
        log: Called with one line per stage (None: silent).

    Returns:
        ``results.json``'s content, ``{task: {method: row}}``.
    """
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.ground_truth import (
        DEFAULT_STORE,
        ground_truth,
        library_objects,
        save_ground_truth,
    )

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
                                           "python": platform.python_version()}}
    with executor_for(config.workers) as executor:
        for task in config.tasks:
            t_task = time.perf_counter()
            stage: dict[str, float] = {}
            say(f"[{task}] ground truth: {len(library_objects(task))} library objects x "
                f"{config.gt_seeds} seeds")
            t0 = time.perf_counter()
            gt = ground_truth(task, seeds=config.gt_seeds, store=store, executor=executor,
                              progress=progress)
            save_ground_truth(gt, out / "gt")
            gt_costs = _ground_truth_costs(task, gt, store, executor)
            stage["ground_truth"] = time.perf_counter() - t0
            suitable = gt.names("suitable")
            say(f"[{task}] {gt.balance_message()}")
            candidates = [make_tool(n) for n in gt.objects]
            source = make_tool(lookup_task(task).source_tool)
            rows: dict[str, Any] = {}
            info: dict[str, Any] = {"n": len(suitable), "suitable": suitable,
                                    "candidates": [c.name for c in candidates],
                                    "ground_truth": gt.to_json_dict(), "methods": {}}
            trained = None
            n_generated = config.n_generated(task)
            if "ours" in config.methods or n_generated:
                say(f"[{task}] training Ours on {source.name} ({config.train_seeds} seeds)")
                t0 = time.perf_counter()
                trained = _train(task, config, out, executor, progress, say)
                stage["train"] = time.perf_counter() - t0
                info["model"] = {"path": f"models/{task}.json",
                                 "causal": [f.name for f in trained.model.causal_features],
                                 "rollouts_run": trained.n_run,
                                 "rollouts_from_store": trained.n_skipped,
                                 "timings": dict(trained.timings)}
                t0 = time.perf_counter()
                info["sensitivity"] = _sensitivity(task, trained, config, store, executor)
                stage["sensitivity"] = time.perf_counter() - t0
            if "ours" in config.methods:
                say(f"[{task}] Ours: {len(candidates)} candidates x {config.seeds} seeds")
                t0 = time.perf_counter()
                rows["ours"], info["methods"]["ours"] = _rank_ours(
                    task, trained, [c.name for c in candidates], suitable, config, out,
                    progress)
                stage["ours"] = time.perf_counter() - t0
            for name in config.methods:
                if name == "ours":
                    continue
                t0 = time.perf_counter()
                row, extra = _rank_baseline(name, task, candidates, source, suitable, config,
                                            store, executor, gt_costs, progress)
                key = row["method"]
                rows[key] = row
                info["methods"][key] = extra
                stage[name] = time.perf_counter() - t0
                say(f"[{task}] {key}: {_cell(row)} ({stage[name]:.0f} s)")
            if n_generated and trained is not None:
                t0 = time.perf_counter()
                info["ablation"] = _ablation(task, trained, config, out, store, executor,
                                             progress, say)
                stage["ablation"] = time.perf_counter() - t0
            stage["total"] = time.perf_counter() - t_task
            info["stage_seconds"] = stage
            results[task] = rows
            details["tasks"][task] = info
            say(f"[{task}] done in {stage['total']:.0f} s: " + ", ".join(
                f"{k} {_cell(v)}" for k, v in rows.items()))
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


def _write_outputs(out: pathlib.Path, results: Mapping[str, Any],
                   details: dict[str, Any]) -> None:
    """Write ``results.json``, ``details.json``, the plots and ``results.md``.

    Called after every task as well as at the end, so a run stopped part-way leaves the
    finished tasks' results (``details["complete"]`` is False until the last task is done).
    """
    order = {t: i for i, t in enumerate(TASKS)}
    results = {t: results[t] for t in sorted(results, key=lambda t: order.get(t, len(order)))}
    details["tasks"] = {t: details["tasks"][t] for t in results if t in details["tasks"]}
    (out / "results.json").write_text(json.dumps(results, indent=2, allow_nan=False) + "\n")
    (out / "details.json").write_text(json.dumps(_json_safe(details), indent=2,
                                                 allow_nan=False) + "\n")
    plots = {"sensitivity": plot_sensitivity_bars(details, out / "sensitivity.png"),
             "ablation": plot_ablation(details, out / "ablation.png"),
             "timing": plot_timing(results, out / "timing.png")}
    (out / "results.md").write_text(results_markdown(results, details, plots))


def write_report(out: str | os.PathLike[str]) -> pathlib.Path:
    """Rebuild ``results.md`` and the plots from ``DIR/results.json`` and ``DIR/details.json``.

    Nothing is simulated or observed. The ablation curves are recomputed from the recorded
    inferred values and labels with :func:`ablation_accuracy` and the model files in
    ``DIR/models`` (so a change of the decision rule shows without a rerun).

    Returns:
        The path of ``results.md``.

    Raises:
        BenchError: ``DIR`` holds no benchmark results.
    """
    from toolanalogy_reasoner.discovery import read_model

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
            ab.update(_ablation_summary(ab["objects"], read_model(model_path)))
    (out / "details.json").write_text(json.dumps(_json_safe(details), indent=2,
                                                 allow_nan=False) + "\n")
    plots = {"sensitivity": plot_sensitivity_bars(details, out / "sensitivity.png"),
             "ablation": plot_ablation(details, out / "ablation.png"),
             "timing": plot_timing(results, out / "timing.png")}
    path = out / "results.md"
    path.write_text(results_markdown(results, details, plots))
    return path



def _json_safe(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# ============================================================================= reporting
def _pct(value: float | None) -> str:
    if value is None:
        return "-"
    text = f"{100 * value:.1f}"
    return text[:-2] if text.endswith(".0") else text


def _cell(row: Mapping[str, Any] | None) -> str:
    if row is None:
        return "-"
    if row["status"] != STATUS_OK:
        return "not run"
    return f"{_pct(row['top_n_accuracy'])} ± {_pct(row['std'])} %"


def _paper_cell(value: tuple[float, float | None] | None) -> str:
    if value is None:
        return "N/A"
    mean, std = value
    return f"{_pct(mean)} %" if std is None else f"{_pct(mean)} ± {_pct(std)} %"


def _row_for(rows: Mapping[str, Any], column: str) -> Mapping[str, Any] | None:
    for row in rows.values():
        if row.get("baseline") == column:
            return row
    return None


def results_markdown(results: Mapping[str, Any], details: Mapping[str, Any],
                     plots: Mapping[str, pathlib.Path | None]) -> str:
    """``results.md``: Table 1 with the paper's numbers, labels, reasons, checks and plots."""
    cfg = details["config"]
    lines = ["# ToolAnalogy Gym benchmark", ""]
    lines += [f"Top-n accuracy, mean ± std over {cfg['seeds']} placement seeds, where n is the "
              "number of library objects the simulated ground truth labels suitable "
              f"(>= 50 % of {cfg['gt_seeds']} rollouts with the true object). Our rows are "
              "measured in simulation; the paper's rows are its Table 1 (real robot, real "
              "ground truth)." + (" **Quick run**: reduced counts, not comparable." if
                                  cfg.get("quick") else ""), ""]
    header = ["task", "n", *(title for _c, title, _p in METHOD_COLUMNS)]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for task, rows in results.items():
        info = details["tasks"][task]
        n_text = f"{info['n']}/{len(info['candidates'])}"
        cells = [_cell(_row_for(rows, c)) for c, _t, _p in METHOD_COLUMNS]
        lines.append(f"| {task} (ours) | {n_text} | " + " | ".join(cells) + " |")
        paper = PAPER_TABLE.get(task, {})
        lines.append(f"| {task} (paper) | | " + " | ".join(
            _paper_cell(paper.get(c)) for c, _t, _p in METHOD_COLUMNS) + " |")
    lines += ["", "Paper column titles: " + ", ".join(f"{t} = {p}" for _c, t, p in
                                                       METHOD_COLUMNS if t != p) + ".", ""]
    lines += ["## What ran", ""]
    for task, rows in results.items():
        for key, row in rows.items():
            what = row["label"] or key
            if row["status"] == STATUS_OK:
                per_obj = row.get("seconds_per_object")
                timing = f"; {per_obj:.3g} s per object" if per_obj is not None else ""
                lines.append(f"- **{task} / {key}**: {what}{timing}")
            else:
                lines.append(f"- **{task} / {key}**: not run: {row['reason']}")
    lines += ["", "## Checks", ""]
    for task, rows in results.items():
        lines.append(f"- {task}: " + _checks(rows))
    lines += ["", "## Ground truth (simulated)", ""]
    for task in results:
        info = details["tasks"][task]
        gt = info["ground_truth"]
        lines.append(f"- **{task}**: suitable " + (", ".join(
            f"{n} ({100 * gt[n]['success_rate']:.0f} %)" for n in info["suitable"]) or "none")
            + "; unsuitable " + ", ".join(f"{n} ({100 * o['success_rate']:.0f} %)"
                                           for n, o in gt.items() if o["label"] != "suitable"))
    lines += ["", "## Feature sensitivity", ""]
    lines += ["| task | feature | causal | effect ± std (bootstrap over seeds) | noise floor | "
              "working range |", "|---|---|---|---|---|---|"]
    for task in results:
        for s in details["tasks"][task].get("sensitivity", []):
            eff = "-" if s["effect"] is None else f"{s['effect'] + 0.0:.2f}"  # no "-0.00"
            std = "" if s["effect_std"] is None else f" ± {s['effect_std']:.2f}"
            floor = "-" if s["noise_floor"] is None else f"{s['noise_floor']:.2f}"
            wr = "-" if s["working_range"] is None else \
                f"[{s['working_range'][0]:.3g}, {s['working_range'][1]:.3g}] {s['unit']}"
            lines.append(f"| {task} | {s['feature']} | {'yes' if s['causal'] else 'no'} | "
                         f"{eff}{std} | {floor} | {wr} |")
    lines += ["", "## Ablation: accuracy against the number of causal features checked", ""]
    for task in results:
        ab = details["tasks"][task].get("ablation")
        if not ab:
            continue
        lines.append(f"**{task}**: {ab['n_objects']} generated objects, "
                     f"{len(ab['seeds'])} seeds each: {_pct(ab['suitable_share'])} % suitable "
                     f"(>= 50 % of seeds), {_pct(ab.get('success_share'))} % of rollouts "
                     f"succeed; ceiling {_pct(ab['ceiling'])} % (the seeds of "
                     f"{_pct(ab.get('seed_disagreement'))} % of the objects disagree; the "
                     f"paper's 1 - pairwise disagreement: {_pct(ab.get('seed_agreement'))} %). "
                     f"Ours observed and classified the first {ab['n_classified']} of them "
                     f"({_pct(ab.get('observed_success_share'))} % of rollouts succeed, "
                     f"ceiling {_pct(ab.get('ceiling_observed'))} %)"
                     + (f"; {ab['n_objects'] - ab['n_classified']} checked with measured "
                        "values only" if ab['n_objects'] > ab['n_classified'] else "") + ".")
        lines.append("")
        lines.append("Accuracy per rollout (each object scores the share of its seeds its "
                     "verdict agrees with), ± its standard error over objects.")
        lines.append("")
        lines.append(f"| k | features checked | Ours, inferred ({ab['n_classified']}) | "
                     f"measured, same {ab['n_classified']} | measured, all "
                     f"{ab['n_objects']} | objects with a checked feature unchecked |")
        lines.append("|---|---|---|---|---|---|")
        meas = {e["k"]: e for e in ab.get("accuracy_by_k_measured") or []}
        meas_obs = {e["k"]: e for e in ab.get("accuracy_by_k_measured_observed") or []}

        def acc(entry: Mapping[str, Any] | None) -> str:
            if entry is None or entry.get("accuracy") is None:
                return "-"
            return f"{_pct(entry['accuracy'])} ± {_pct(entry['stderr'])} %"

        for entry in ab["accuracy_by_k"]:
            k = entry["k"]
            lines.append(f"| {k} | {', '.join(entry['features']) or '(none)'} | {acc(entry)} | "
                         f"{acc(meas_obs.get(k))} | {acc(meas.get(k))} | "
                         f"{entry.get('n_unchecked', 0)} |")
        lines.append("")
    lines += ["## Time per stage [s]", ""]
    stages = sorted({k for t in results for k in details["tasks"][t]["stage_seconds"]})
    lines.append("| task | " + " | ".join(stages) + " |")
    lines.append("|" + "---|" * (len(stages) + 1))
    for task in results:
        st = details["tasks"][task]["stage_seconds"]
        lines.append(f"| {task} | " + " | ".join(
            f"{st[k]:.0f}" if k in st else "-" for k in stages) + " |")
    done = "Whole run" if details.get("complete", True) else \
        f"**Incomplete run** (stopped after {', '.join(results)})"
    lines += ["", f"{done}: {details['seconds']:.0f} s on {details['machine']['cpus']} CPUs.",
              ""]
    for name, path in plots.items():
        if path is not None:
            lines.append(f"![{name}]({path.name})")
    lines += ["", "Settings: `" + json.dumps(cfg, sort_keys=True) + "`", ""]
    return "\n".join(lines)


def _checks(rows: Mapping[str, Any]) -> str:
    """Does Ours beat every non-privileged baseline that ran, and stay <= GT-object?"""
    ours = rows.get("ours")
    if ours is None or ours["status"] != STATUS_OK:
        return "Ours did not run"
    others = {k: r for k, r in rows.items() if k != "ours" and r["status"] == STATUS_OK}
    rivals = {k: r for k, r in others.items() if not r.get("privileged")}
    gt = next((r for r in others.values() if r.get("privileged")), None)
    parts = []
    beaten = [k for k, r in rivals.items() if ours["top_n_accuracy"] > r["top_n_accuracy"]]
    tied = [k for k, r in rivals.items() if ours["top_n_accuracy"] == r["top_n_accuracy"]]
    lost = [k for k, r in rivals.items() if ours["top_n_accuracy"] < r["top_n_accuracy"]]
    if rivals:
        parts.append(f"beats {', '.join(beaten) or 'none'}" + (f"; ties {', '.join(tied)}"
                                                               if tied else "")
                     + (f"; **below** {', '.join(lost)}" if lost else ""))
    if gt is not None:
        rel = "<=" if ours["top_n_accuracy"] <= gt["top_n_accuracy"] else "**above**"
        parts.append(f"Ours {_pct(ours['top_n_accuracy'])} % {rel} GT-object "
                     f"{_pct(gt['top_n_accuracy'])} %")
    return "; ".join(parts) or "no other method ran"


# ============================================================================= plots
def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _task_panels(details: Mapping[str, Any], key: str, width: float, height: float
                 ) -> tuple[Any, list[tuple[Any, str]]] | None:
    """A figure with one panel per task that has ``details["tasks"][task][key]``: the figure
    and its ``(axes, task)`` pairs, or None when no task has it. Panels are ``width`` [in]
    wide (the figure at least 5 in) and ``height`` [in] tall."""
    tasks = [t for t, info in details["tasks"].items() if info.get(key)]
    if not tasks:
        return None
    fig = _figure(max(width * len(tasks), 5.0), height)
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    return fig, list(zip(axes, tasks, strict=True))


_CAUSAL = "#2e6fba"  # the paper's figure: causal blue,
_NON_CAUSAL = "#e3b23c"  # non-causal yellow


def plot_sensitivity_bars(details: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Per task, each feature's effect on the success rate with its spread over seeds."""
    made = _task_panels(details, "sensitivity", 4.2, 3.8)
    if made is None:
        return None
    fig, panels = made
    for ax, task in panels:
        rows = details["tasks"][task]["sensitivity"]
        x = np.arange(len(rows))
        eff = [r["effect"] or 0.0 for r in rows]
        err = [r["effect_std"] or 0.0 for r in rows]
        colours = [_CAUSAL if r["causal"] else _NON_CAUSAL for r in rows]
        ax.bar(x, eff, yerr=err, color=colours, capsize=3, edgecolor="0.3", lw=0.6)
        floors = [r["noise_floor"] for r in rows]
        if any(f is not None for f in floors):
            ax.scatter(x, [f if f is not None else np.nan for f in floors], marker="_",
                       s=260, color="0.15", zorder=3, label="seed-noise floor")
        ax.set_xticks(x)
        ax.set_xticklabels([r["feature"] for r in rows], rotation=40, ha="right", fontsize=7)
        ax.set_ylim(0, 1.1)
        ax.set_ylabel("largest change of success rate", fontsize=8)
        ax.set_title(f"{task} ({rows[0]['n_seeds']} seeds)", fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
    from matplotlib.patches import Patch

    first = panels[0][0]
    first.legend(handles=[Patch(color=_CAUSAL, label="causal"),
                          Patch(color=_NON_CAUSAL, label="not causal"),
                          *first.get_legend_handles_labels()[0]], fontsize=7, loc="upper right")
    fig.suptitle("Feature sensitivity: one feature edited at a time\n(error bars: bootstrap "
                 "over seeds)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def plot_ablation(details: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Per task, accuracy on generated objects against the causal features checked."""
    made = _task_panels(details, "ablation", 4.4, 4.2)
    if made is None:
        return None
    fig, panels = made
    for ax, task in panels:
        ab = details["tasks"][task]["ablation"]
        curve = ab["accuracy_by_k"]
        meas = {e["k"]: e for e in ab.get("accuracy_by_k_measured") or []}
        x = np.arange(len(curve))
        width = 0.4 if meas else 0.8
        acc = [c["accuracy"] if c["accuracy"] is not None else 0.0 for c in curve]
        err = [c["stderr"] or 0.0 for c in curve]
        colours = [_NON_CAUSAL if c["k"] == 0 else _CAUSAL for c in curve]
        ax.bar(x - (width / 2 if meas else 0.0), acc, width, yerr=err, color=colours,
               capsize=3, edgecolor="0.3", lw=0.6,
               label=f"Ours, inferred ({ab['n_classified']} observed)")
        if meas:
            m_acc = [(meas.get(c["k"]) or {}).get("accuracy") or 0.0 for c in curve]
            m_err = [(meas.get(c["k"]) or {}).get("stderr") or 0.0 for c in curve]
            ax.bar(x + width / 2, m_acc, width, yerr=m_err, color="white", hatch="///",
                   capsize=3, edgecolor=_CAUSAL, lw=0.8,
                   label=f"measured values ({ab['n_objects']})")
        if ab.get("ceiling") is not None:
            ax.axhline(ab["ceiling"], color="0.2", ls="--", lw=1.2,
                       label=f"ceiling (seed noise) {100 * ab['ceiling']:.0f} %")
        if ab.get("seed_agreement") is not None:
            ax.axhline(ab["seed_agreement"], color="0.45", ls=":", lw=1.2,
                       label=f"paper's line: 1 - seed disagreement "
                       f"{100 * ab['seed_agreement']:.0f} %")
        ax.set_xticks(x)
        ax.set_xticklabels(["no causal" if c["k"] == 0 else
                            f"{c['k']}: +{c['features'][-1]}" for c in curve],
                           rotation=35, ha="right", fontsize=7)
        ax.set_ylim(0, 1.38)  # the legend sits above the bars
        ax.set_yticks(np.linspace(0.0, 1.0, 6))
        ax.set_ylabel("classification accuracy", fontsize=8)
        ax.set_title(f"{task}: {ab['n_objects']} generated objects, "
                     f"{len(ab['seeds'])} seeds", fontsize=9)
        ax.legend(fontsize=6, loc="upper center", ncol=2, frameon=False)
        ax.tick_params(axis="y", labelsize=7)
    fig.suptitle("Accuracy (per rollout) on generated objects against the causal features "
                 "checked\n(most influential first; solid: Ours from pixels, hatched: measured "
                 "values; dashed: best possible under seed noise)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def plot_timing(results: Mapping[str, Any], path: pathlib.Path) -> pathlib.Path | None:
    """Classification time per object for each method that ran, per task (log scale)."""
    keys = list(dict.fromkeys(k for rows in results.values() for k, r in rows.items()
                              if r["status"] == STATUS_OK))
    if not keys:
        return None
    tasks = list(results)
    fig = _figure(3.0 + 0.45 * len(keys) * len(tasks), 3.6)
    ax = fig.subplots()
    width = 0.8 / max(len(keys), 1)
    palette = ["#2e6fba", "#c0392b", "#27ae60", "#8e44ad", "#e67e22", "#16a085", "#7f8c8d",
               "#34495e"]
    for j, key in enumerate(keys):
        vals, errs = [], []
        for task in tasks:
            row = results[task].get(key)
            ok = row is not None and row["status"] == STATUS_OK and \
                row.get("seconds_per_object") is not None
            vals.append(row["seconds_per_object"] if ok else np.nan)
            errs.append(row.get("seconds_per_object_std") or 0.0 if ok else 0.0)
        x = np.arange(len(tasks)) + (j - (len(keys) - 1) / 2) * width
        ax.bar(x, vals, width, yerr=errs, capsize=2, label=key, color=palette[j % len(palette)])
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.set_xticks(np.arange(len(tasks)))
    ax.set_xticklabels(tasks)
    ax.set_ylabel("seconds per object (wall)", fontsize=8)
    ax.set_title("Classification time per object", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path
