"""The feature ablation on generated objects: accuracy against the causal features checked.

``generated`` new objects per task (default 1000, the paper's count; ``generated_by_task``
overrides it per task): the source tool with every suggested feature edited at once. Causal
sliders are drawn inside their working ranges for half of them and with one causal feature
outside its range for the other half; non-causal sliders are uniform over the whole edit range.
The accepted draws are cached next to the store and replayed (drawing is cheap except where
coupled features make the editor refuse most draws). Each object is simulated on
``generated_seeds`` seeds (label: suitable at >= 50 %) through the sweep store, and checked
with the causal model's rule on the editor's measured values (every object) and on Ours' own
classification from one depth view and a lift (the first ``generated_observed``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import pathlib
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner import counterfactuals, editing
from toolanalogy_reasoner.benchmark.config import TASKS, BenchConfig
from toolanalogy_reasoner.benchmark.metrics import rollout_ceiling, seed_disagreement
from toolanalogy_reasoner.benchmark.ours import Assessment, assess_all
from toolanalogy_reasoner.classify.decision import (
    Estimate,
    FeatureRange,
    LowerBound,
    Measured,
    WorkingRangeRule,
)
from toolanalogy_reasoner.counterfactuals import make_counterfactual
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord
from toolanalogy_reasoner.editing import Feature
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.ground_truth import SUITABLE_THRESHOLD
from toolanalogy_reasoner.pipeline import TrainResult
from toolanalogy_reasoner.sweeps import Executor, SweepResult, grid, run_sweep, task_code_version
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["ablation_accuracy", "ablation_summary", "by_influence", "generated_objects",
           "learning_curve", "results_entry", "rule_accuracy", "run_ablation",
           "simulated_outcomes"]


def _slider_bounds(rec: FeatureRecord) -> tuple[float, float]:
    """The working range of a causal feature in slider units (the whole edit range if unknown)."""
    tools = rec.boundary_tools or {}
    lo = tools.get("low", {}).get("slider", -1.0)
    hi = tools.get("high", {}).get("slider", 1.0)
    return float(lo), float(hi)


#: Version of :func:`_draw_generated` and the redraw loop of :func:`_generated_objects`; bump
#: it when either changes, so cached draws are not replayed.
_DRAW_VERSION = 1


def _draw_generated(model: CausalModel, names: Sequence[str], i: int,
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


def by_influence(model: CausalModel) -> list[FeatureRecord]:
    """Causal features with a working range, most influential first: largest discovery
    effect, then smallest p-value, then name."""
    return sorted((f for f in model.causal_features if f.working_range is not None),
                  key=lambda f: (-(f.effect or 0.0), f.p_value if f.p_value is not None
                                 else 1.0, f.name))


def _estimates(report: Mapping[str, Any], model: CausalModel) -> dict[str, Estimate]:
    """The causal values one report gives the decision rule.

    Features the classifier said it left unchecked (``report["unchecked"]``) get none. Without
    such a list, a mass the weighing only bounded from below (``report["mass"]["lower_bound"]``)
    is a :class:`LowerBound`, which the rule leaves unchecked below the range's low end, as the
    Selector does.
    """
    inferred = report.get("inferred") or {}
    told = report.get("unchecked")
    mass = report.get("mass")
    bound = told is None and isinstance(mass, Mapping) and bool(mass.get("lower_bound"))
    out: dict[str, Estimate] = {}
    for f in model.causal_features:
        value = inferred.get(f.name)
        if value is None or (told is not None and f.name in told):
            continue
        is_mass = f.kind == "physical" and f.unit == "kg"
        out[f.name] = LowerBound(float(value)) if bound and is_mass else Measured(float(value))
    return out


def _feature_range(rec: FeatureRecord) -> FeatureRange:
    assert rec.working_range is not None  # by_influence keeps features with a range only
    lo, hi = rec.working_range
    return FeatureRange(lo, hi, rec.unit)


def ablation_accuracy(reports: Sequence[Mapping[str, Any]], labels: Sequence[float],
                      model: CausalModel) -> list[dict[str, Any]]:
    """Accuracy when only the ``k`` most influential causal features are checked.

    Args:
        reports: Per object, ``inferred`` (``{feature: value}``: Ours' fitted geometric values
            and weighed mass, or the editor's measured values) and optionally ``unchecked``
            (the features the classifier could not check), ``mass`` (the weighing report) and
            the Selector's own verdict ``suitable``.
        labels: Per object, its simulated success rate over its seeds (in [0, 1]; a bool
            label counts as 0 or 1).
        model: The causal model (working ranges; features ranked by :func:`by_influence`).

    Returns:
        One entry per ``k = 0 .. K``: ``{k, features, accuracy, stderr, n,
        predicted_suitable, n_unchecked}``. ``accuracy`` is the mean over objects of the
        share of the object's rollouts the verdict agrees with (a suitable verdict agrees
        with each success, an unsuitable one with each failure), so seed noise costs accuracy
        exactly as it does in :func:`rollout_ceiling`; ``stderr`` is its standard error over
        objects. The verdict is the working-range rule
        (:class:`~toolanalogy_reasoner.classify.decision.WorkingRangeRule`) over the ``k``
        features, on the values :func:`_estimates` gives it; ``n_unchecked`` counts the objects
        where one of the ``k`` features could not be checked. The last entry also counts
        ``agrees_with_selector``: how often the rule with every causal feature gives the
        Selector's verdict (they differ only where a VLM second opinion overruled the fit).
    """
    ranked = by_influence(model)
    truth = np.asarray(labels, dtype=float)  # success rate per object (0/1 for a label)
    values = [_estimates(r, model) for r in reports]
    out = []
    pred = np.ones(len(reports), dtype=bool)
    for k in range(len(ranked) + 1):
        used = ranked[:k]
        rule = WorkingRangeRule({f.name: _feature_range(f) for f in used})
        decisions = [rule.decide(v) for v in values]
        pred = np.array([d.suitable for d in decisions], dtype=bool)
        # Per object: the share of its rollouts the verdict agrees with.
        agree = np.where(pred, truth, 1.0 - truth)
        acc = float(agree.mean()) if len(truth) else None  # None: no objects
        out.append({"k": k, "features": [f.name for f in used], "accuracy": acc,
                    "stderr": None if acc is None else
                    float(agree.std() / math.sqrt(len(truth))), "n": int(len(truth)),
                    "predicted_suitable": int(pred.sum()),
                    "n_unchecked": int(sum(1 for d in decisions if d.unchecked))})
    verdicts = [r.get("suitable") for r in reports]
    if out and reports and all(v is not None for v in verdicts):
        out[-1]["agrees_with_selector"] = int(np.sum(np.array(verdicts, dtype=bool) == pred))
    return out


def _agreement(pred: np.ndarray, rates: np.ndarray) -> tuple[float | None, float | None]:
    """Accuracy per rollout of verdicts ``pred`` (n,) against success rates ``rates`` (n,),
    and its standard error over objects."""
    if len(rates) == 0:
        return None, None
    agree = np.where(pred, rates, 1.0 - rates)
    return float(agree.mean()), float(agree.std() / math.sqrt(len(agree)))


def rule_accuracy(reports: Sequence[Mapping[str, Any]], labels: Sequence[float],
                  model: CausalModel, rejected: Sequence[float] = ()) -> dict[str, Any]:
    """Accuracy per rollout of each decision rule with every causal feature.

    Args:
        reports: Per object ``inferred`` values (and optionally ``unchecked``, ``mass``), as
            for :func:`ablation_accuracy`.
        labels: Per object, its simulated success rate.
        model: The causal model (its working ranges, and its success model if it has one).
        rejected: Success rates of further objects that every rule rejects (objects Ours
            could not observe: the benchmark counts them as rejections).

    Returns:
        ``{"default": rule name, "working-range": {accuracy, stderr, n, predicted_suitable,
        not_observed}, "success-model": {..., "abstained": objects outside the support}}``
        (no ``"success-model"`` entry for a model file without one).
    """
    from toolanalogy_reasoner.classify.success_model import default_rule, model_rule

    rates = np.asarray(labels, dtype=float)
    values = [_estimates(r, model) for r in reports]
    ranges = WorkingRangeRule({f.name: _feature_range(f) for f in by_influence(model)})
    out: dict[str, Any] = {"default": default_rule(model)}
    rules: dict[str, Any] = {"working-range": ranges}
    if model.meta.get("success_model") is not None:
        rules["success-model"] = model_rule(model, "success-model")
    extra = np.asarray(rejected, dtype=float)
    for name, rule in rules.items():
        decisions = [rule.decide(v) for v in values]
        pred = np.array([d.suitable for d in decisions], dtype=bool)
        acc, err = _agreement(np.concatenate([pred, np.zeros(len(extra), dtype=bool)]),
                              np.concatenate([rates, extra]))
        out[name] = {"accuracy": acc, "stderr": err, "n": int(len(rates) + len(extra)),
                     "predicted_suitable": int(pred.sum()), "not_observed": int(len(extra))}
        if name == "success-model":
            out[name]["abstained"] = int(sum(d.in_support is False for d in decisions))
    return out


def learning_curve(objects: Sequence[Mapping[str, Any]], model: CausalModel, *,
                   points: int = 8) -> list[dict[str, Any]]:
    """Accuracy of the success model against the training rollouts it had, on fixed objects.

    The model file keeps its training rollouts in the order they were made (discovery's
    edits first, then the joint grid and the active samples), so the model that existed after
    the first ``n`` of them can be refitted exactly (the final penalty kept). It is scored on
    the objects' measured values; nothing is fitted to them.

    Args:
        objects: Generated objects with ``measured`` values and ``outcomes`` (as
            :func:`run_ablation` records them).
        model: A causal model with a ``success_model`` section.
        points: Checkpoints between the end of discovery and all rollouts.

    Returns:
        ``[{"rollouts", "joint_rollouts", "space_design_end", "accuracy", "stderr",
        "abstained"}]``, ascending; ``space_design_end`` marks the checkpoint right after the
        space-filling design's rows (one is always included when the model has them).
    """
    from toolanalogy_reasoner.classify.decision import Measured
    from toolanalogy_reasoner.classify.success_model import (
        JOINT_ROLES,
        SuccessModel,
        SuccessModelRule,
    )

    section = model.meta.get("success_model")
    known = [o for o in objects if o.get("measured") is not None]
    if section is None or not known:
        return []
    full = SuccessModel.from_json(section)
    roles = np.asarray(full.roles)
    joint_rows = np.flatnonzero(np.isin(roles, JOINT_ROLES))
    first_joint = int(joint_rows[0]) if len(joint_rows) else len(roles)
    space = np.flatnonzero(roles == "space")
    design_end = int(space[-1]) + 1 if len(space) else None  # rows after the space design
    sizes = sorted({int(round(v)) for v in np.linspace(first_joint, len(roles), points + 1)
                    if v >= 1} | ({design_end} if design_end else set()))
    rates = np.array([float(np.mean(o["outcomes"])) for o in known])
    curve = []
    for n in sizes:
        y = full.y[:n]
        part = SuccessModel(full.inputs, full.x[:n], y, kind=full.kind, penalty=full.penalty,
                            seed=full.seed, roles=full.roles[:n])
        rule = SuccessModelRule(part)
        decisions = [rule.decide({i.name: Measured(float(o["measured"][i.name]))
                                  for i in full.inputs if i.name in o["measured"]})
                     for o in known]
        pred = np.array([d.suitable for d in decisions], dtype=bool)
        acc, err = _agreement(pred, rates)
        curve.append({"rollouts": n, "joint_rollouts": int(max(n - first_joint, 0)),
                      "space_design_end": n == design_end,
                      "accuracy": acc, "stderr": err,
                      "abstained": int(sum(d.in_support is False for d in decisions))})
    return curve


def results_entry(ab: Mapping[str, Any]) -> dict[str, float | None]:
    """``results.json[task]["ablation"]``: accuracies in [0, 1] of the default rule with every
    causal feature: ``ceiling`` (seed noise), ``measured`` (exact feature values, every
    generated object) and ``inferred`` (Ours from pixels on the objects it was shown, those
    it could not observe counted as rejections, as Table 1 counts them; None when none were
    observed)."""
    rules = ab.get("rules") or {}
    inferred = ab.get("rules_inferred") or {}
    default = rules.get("default", "working-range")
    return {"ceiling": ab.get("ceiling"),
            "measured": (rules.get(default) or {}).get("accuracy"),
            "inferred": (inferred.get(default) or {}).get("accuracy"),
            "rule": default}


def _file_digest(paths: Sequence[pathlib.Path]) -> str:
    h = hashlib.sha256()
    for path in sorted(paths):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _draws_cache_path(task: str, model: CausalModel, names: Sequence[str], source: Tool,
                      config: BenchConfig) -> pathlib.Path:
    """Where the accepted slider draws of a task's generated objects are cached.

    The key covers everything the draws depend on: the task, the draw seed, the source tool,
    the edited features, the model's causal features and slider-unit working ranges, the
    editor's code and :data:`_DRAW_VERSION`. A replayed draw the editor now refuses makes the
    whole sequence be drawn again.
    """
    feats = [[f.name, f.kind, bool(f.causal),
              None if f.working_range is None else [float(v) for v in f.working_range],
              list(_slider_bounds(f)) if f.causal else None] for f in model.features]
    code = _file_digest([*pathlib.Path(editing.__file__).parent.glob("*.py"),
                         pathlib.Path(counterfactuals.__file__)])
    payload = json.dumps([task, config.ablation_seed, source.content_hash, list(names), feats,
                          code, _DRAW_VERSION], sort_keys=True)
    digest = hashlib.sha256(payload.encode()).hexdigest()[:16]
    return pathlib.Path(config.store or ".").parent / "ablation_draws" / f"{task}-{digest}.json"


def generated_objects(task: str, model: CausalModel, table: Mapping[str, Feature],
                      names: Sequence[str], source: Tool, n: int, config: BenchConfig
                      ) -> tuple[list[Tool], list[dict[str, float]], int, bool]:
    """The first ``n`` generated objects: (tools, slider draws, refused draws, from cache).

    The draws are a deterministic sequence (``ablation_seed``); draws the editor refuses are
    redrawn. Most of the cost is in refused draws where features are coupled (a box's top area
    and its footprint), so the accepted draws are cached next to the store and replayed.
    """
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


def run_ablation(task: str, trained: TrainResult, config: BenchConfig, out: pathlib.Path,
                 store: str, executor: Executor, progress: bool,
                 say: Callable[[str], None]) -> dict[str, Any]:
    """Generated objects: simulated labels, and Ours' checks with measured and inferred values.

    Every generated object is simulated on ``generated_seeds`` seeds through the sweep store
    (so an interrupted run resumes) and checked with its measured feature values (what the
    editor built: the causal model's ranges alone). The first ``generated_observed`` are also
    observed and classified by Ours from a depth view and a lift, like a library object (the
    paper's bars): the gap between the two curves on the same objects is what perception and
    the Chamfer fit cost.
    """
    model = trained.model
    table = {e.name: e.feature for e in trained.counterfactuals.features}
    names = [f.name for f in model.features if f.name in table]
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    tools, sliders, refused, from_cache = generated_objects(
        task, model, table, names, trained.counterfactuals.source_tool,
        config.n_generated(task), config)
    seconds["generate"] = time.perf_counter() - t0
    n_observed = min(config.generated_observed, len(tools))
    seeds = list(range(config.generated_seeds))
    say(f"  ablation {task}: {len(tools)} generated objects ({refused} draws the editor "
        f"refused{', replayed from the cache' if from_cache else ''}), simulating "
        f"{len(seeds)} seeds each; Ours observes the first {n_observed}")
    t0 = time.perf_counter()
    outcomes, result = simulated_outcomes(task, tools, seeds, store, executor, progress)
    seconds["simulate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    checked = [f.name for f in by_influence(model) if f.name in table]
    measured = [{name: float(table[name].measure(tool)) for name in checked} for tool in tools]
    seconds["measure"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    jobs = [(i, tools[i], i) for i in range(n_observed)]
    reports = assess_all(out / "models" / f"{task}.json", task, jobs,
                         method=config.classifier, vlm=config.vlm_second_opinion,
                         executor=executor, desc=f"ablation {task}",
                         progress=progress, ideal_sensing=config.ideal_sensing,
                         store=store if config.reuse_assessments else None) if jobs else []
    seconds["classify"] = time.perf_counter() - t0
    objects = _objects(sliders, outcomes, measured, {r.index: r for r in reports})
    return {"n_objects": len(tools), "n_refused_draws": refused, "draws_from_cache": from_cache,
            "seeds": seeds, "n_observed": n_observed, **ablation_summary(objects, model),
            "classification_errors": [r.error for r in reports if r.error is not None][:5],
            "seconds": seconds, "assessments_replayed": sum(r.replayed for r in reports),
            "rollouts_run": result.n_run,
            "rollouts_from_store": result.n_skipped, "objects": objects}


def simulated_outcomes(task: str, tools: Sequence[Tool], seeds: Sequence[int], store: str,
                       executor: Executor, progress: bool) -> tuple[np.ndarray, SweepResult]:
    """Outcomes (objects, seeds) of 0/1 of the generated objects, through the sweep store."""
    result = run_sweep(grid([lookup_task(task).env_id], tools, seeds=seeds), store, executor,
                       code_version=task_code_version(task), progress=progress)
    rows: dict[str, dict[int, bool]] = {}
    for row in result.rows:
        rows.setdefault(row.tool_hash, {})[int(row.seed)] = bool(row.success)
    outcomes = np.array([[float(rows[t.content_hash][s]) for s in seeds] for t in tools])
    return outcomes.reshape(len(tools), len(seeds)), result


def _objects(sliders: Sequence[dict[str, float]], outcomes: np.ndarray,
             measured: Sequence[dict[str, float]],
             observed: Mapping[int, Assessment]) -> list[dict[str, Any]]:
    """Per generated object: its draw, outcomes, label, measured values and Ours' report."""
    objects = []
    for i, (draw, outcome, values) in enumerate(zip(sliders, outcomes, measured,
                                                    strict=True)):
        r = observed.get(i)
        obj = {"sliders": draw, "outcomes": outcome.tolist(),
               "label": bool(outcome.mean() >= SUITABLE_THRESHOLD), "measured": values,
               "observed": r is not None}
        if r is not None and (r.error is not None or not r.observed):
            # No inferred values: kept out of the from-pixels curve by k; the rules' accuracy
            # from pixels counts it as a rejection (ablation_summary).
            obj.update({"suitable": None, "inferred": None, "mass": None, "unchecked": None,
                        "error": r.error or r.explanation})
        elif r is not None:
            obj.update({"suitable": r.suitable, "inferred": dict(r.inferred), "mass": r.mass,
                        "unchecked": list(r.unchecked), "error": None})
        objects.append(obj)
    return objects


def ablation_summary(objects: Sequence[Mapping[str, Any]], model: CausalModel) -> dict[str, Any]:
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
    unseen = [o for o in objects if o.get("observed") and (o.get("inferred") is None
                                                          or o.get("error"))]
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
               as_measured(known_obs), rates(known_obs), model) if known_obs else [],
           "rules": rule_accuracy(as_measured(known), rates(known), model) if known else {},
           "rules_inferred": rule_accuracy(observed, rates(observed), model,
                                           rejected=rates(unseen)) if observed else {},
           "learning_curve": learning_curve(known, model)}
    out["seed_disagreement"] = None if out["seed_agreement"] is None else \
        1.0 - out["seed_agreement"]
    return out
