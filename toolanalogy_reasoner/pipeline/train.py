"""Training: discover which features of a task's source tool cause success, and write the model.

:func:`train` runs the stages in order: suggest features, edit the source tool along each
(counterfactuals), simulate them through the resumable sweep runner (sequentially: bisected
range ends with sequential seeds, :mod:`.sequential_discovery`; or exhaustively: a grid of
edits on every seed, refined), test each feature for a causal effect and find its working
range, optionally sample the joint grid, run a space-filling design over the joint edit box and
spend the active-sampling budget near the success model's boundary and fit it
(:mod:`.active`), and write ``model.json`` with its sensitivity plot. The model's contents are
assembled in :mod:`.model_build`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import pathlib
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from toolanalogy_envs import make_tool
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.classify.success_model import KINDS, SuccessModel
from toolanalogy_reasoner.counterfactuals import (
    Counterfactual,
    CounterfactualSet,
    generate_counterfactuals,
    make_counterfactual,
)
from toolanalogy_reasoner.discovery import (
    JointGrid,
    SequentialTest,
    WorkingRange,
    joint_grid,
    plot_sensitivity,
    write_model,
)
from toolanalogy_reasoner.errors import PipelineError, ReasonerError
from toolanalogy_reasoner.ground_truth import DEFAULT_STORE
from toolanalogy_reasoner.pipeline.active import (
    DEFAULT_ACTIVE_BUDGET,
    ActiveRun,
    default_space_budget,
    fit_success_model,
    model_inputs,
    sample_actively,
    sample_space,
)
from toolanalogy_reasoner.pipeline.model_build import build_model
from toolanalogy_reasoner.pipeline.models import plot_path_for
from toolanalogy_reasoner.pipeline.results import TrainResult
from toolanalogy_reasoner.pipeline.run_state import Discovery, FeatureData, JointRun, Runner
from toolanalogy_reasoner.pipeline.sequential_discovery import (
    DEFAULT_RESOLUTION,
    SequentialRun,
    discover_sequentially,
)
from toolanalogy_reasoner.suggest import FeatureSuggester, Suggestion, make_suggester
from toolanalogy_reasoner.sweeps import Executor, ResultStore, executor_for
from toolanalogy_reasoner.sweeps.code_version import task_code_version
from toolanalogy_reasoner.tasks import lookup_task

__all__ = ["DEFAULT_JOINT_CAP", "DEFAULT_PROCEDURE", "DEFAULT_REFINE_STEPS", "PROCEDURES",
           "train"]

PROCEDURES = ("sequential", "exhaustive")
DEFAULT_PROCEDURE = "sequential"  # bisected range ends with sequential seeds (one pool)
DEFAULT_REFINE_STEPS = 2  # exhaustive: bisection steps per working-range boundary
DEFAULT_JOINT_CAP = 48  # exhaustive: most joint-grid settings simulated
_JOINT_OVERSAMPLE = 4  # joint-grid design rows drawn per setting kept (infeasible ones skipped)

Say = Callable[[str], None]


@dataclasses.dataclass(frozen=True)
class Learned:
    """The success model of a run, the evidence naming the default rule, the space-filling
    design and the active run."""

    model: SuccessModel
    decision: dict[str, Any]
    active: ActiveRun | None
    space: ActiveRun | None = None


def _bisections(data: FeatureData, rng_: WorkingRange | None) -> list[float]:
    """Sliders halfway between each end of a working range and the first tested setting beyond
    it (which failed); none on a side where the range reaches the last tested setting."""
    if rng_ is None or rng_.lo_slider is None or rng_.hi_slider is None:
        return []
    tested = data.tested_sliders()
    out = []
    below = [s for s in tested if s < rng_.lo_slider - 1e-12]
    if below and not rng_.low_open:
        out.append(0.5 * (below[-1] + rng_.lo_slider))
    above = [s for s in tested if s > rng_.hi_slider + 1e-12]
    if above and not rng_.high_open:
        out.append(0.5 * (rng_.hi_slider + above[0]))
    return [float(s) for s in out if abs(s) > 1e-9]


def _joint_levels(data: FeatureData, rng_: WorkingRange | None) -> list[float]:
    """A causal feature's joint-grid sliders: its tested settings inside the working range
    (the source's 0 included) and the first tested setting beyond each end."""
    tested = data.tested_sliders()
    if rng_ is None or rng_.lo_slider is None or rng_.hi_slider is None:
        return [0.0]
    i = tested.index(min(tested, key=lambda s: abs(s - rng_.lo_slider)))
    j = tested.index(min(tested, key=lambda s: abs(s - rng_.hi_slider)))
    return tested[max(i - 1, 0):j + 2]


def train(
    task: str,
    *,
    suggester: str | FeatureSuggester = "offline",
    seeds: int = 10,
    out: str | pathlib.Path | None = None,
    store: ResultStore | str | pathlib.Path | None = None,
    executor: Executor | None = None,
    workers: int | None = None,
    n_values: int = 10,
    refine_steps: int = DEFAULT_REFINE_STEPS,
    joint_cap: int | None = None,
    seed: int = 0,
    alpha: float = 0.05,
    threshold: float = 0.5,
    procedure: str = DEFAULT_PROCEDURE,
    active_budget: int = DEFAULT_ACTIVE_BUDGET,
    space_budget: int | None = None,
    learner: str = "logistic-spline",
    batch: int = 3,
    resolution: float = DEFAULT_RESOLUTION,
    progress: bool = True,
    log: Say | None = None,
    rollout_fn: Callable[..., Any] | None = None,
) -> TrainResult:
    """Discover which features of the task's source tool cause success, and write the model.

    Stages (each logged through ``log``):

    1. **Suggest** features (``suggester``: ``"offline"``, ``"vlm"`` or a suggester object).
    2. **Counterfactuals**: per feature the edit scale's two ends (sequential) or ``n_values``
       edits (exhaustive; :func:`~toolanalogy_reasoner.counterfactuals.generate_counterfactuals`).
    3. **Sweep** through :func:`~toolanalogy_reasoner.sweeps.run_sweep` (resumable: finished
       rollouts come from ``store``). Sequential (the default): each side of every feature is
       bisected from its end until the last working and the first failing slider are at most
       ``resolution`` apart, each edit's seeds run in batches of ``batch`` and stop once the
       truncated SPRT (:class:`~toolanalogy_reasoner.discovery.SequentialTest`, at most
       ``seeds``) is sure of its verdict, and every round sends all features' batches to the
       one executor. Exhaustive: the source and every edit on seeds ``0..seeds-1``.
    4. **Discovery**: a seed-stratified permutation test per feature with a Holm correction
       (:func:`~toolanalogy_reasoner.discovery.stats.discover`), then each causal feature's
       working range (:func:`~toolanalogy_reasoner.discovery.ranges.working_range`).
    5. **Refinement** (exhaustive): ``refine_steps`` rounds of bisection between each end of a
       causal working range and the first failing setting beyond it; the curves, tests and
       ranges are recomputed after every round.
    6. **Joint grid** over the causal features, on their working levels plus the first failing
       level beyond each end, capped at ``joint_cap`` settings (default 48 exhaustive, 0
       sequential; :func:`~toolanalogy_reasoner.discovery.ranges.joint_grid`); its
       conditional success table goes into the model.
    7. **Success model**: ``space_budget`` rollouts of a space-filling design over every
       edited feature's slider (:func:`~toolanalogy_reasoner.pipeline.active.sample_space`),
       then ``active_budget`` rollouts of joint edits near its boundary
       (:func:`~toolanalogy_reasoner.pipeline.active.sample_actively`), then the model fitted
       on every rollout of the run and the default decision rule chosen by cross-validation on
       those rollouts (:func:`~toolanalogy_reasoner.pipeline.active.fit_success_model`).
    8. **Write** ``out`` (``model.json``) and the sensitivity plot next to it
       (``<stem>_sensitivity.png``).

    The options stay separate keywords (no settings object) because the command line and the
    benchmark read their defaults from this signature.

    Args:
        task: ``"pull"``, ``"scoop"``, ``"reach"`` or their env ids.
        suggester: Suggester kind or object.
        seeds: Rollouts per counterfactual (seeds 0..seeds-1; sequential: the most per edit).
        out: Path of the model file; None writes nothing.
        store: Result store path or :class:`~toolanalogy_reasoner.sweeps.ResultStore`;
            default ``~/.cache/toolanalogy/sweeps.sqlite``.
        executor: Where rollouts run; default a local process pool of ``workers``.
        workers: Worker processes (default all CPUs; 0 runs in this process).
        n_values: Exhaustive: edit values per feature.
        refine_steps: Exhaustive: bisection rounds per working-range boundary (0: none).
        joint_cap: Most joint-grid settings (0: no joint grid; None: 48 exhaustive, 0
            sequential).
        seed: Seed of the permutation test's and the joint-grid sampler's Generators.
        alpha: Family-wise significance level of the causal tests.
        threshold: Success rate at which a counterfactual counts as working.
        procedure: ``"sequential"`` (the default) or ``"exhaustive"`` (see stage 3).
        active_budget: Rollouts of active sampling for the success model (0: none; then the
            working-range rule stays the default).
        space_budget: Rollouts of the space-filling design (0: none), run before active
            sampling when the task has a causal feature; None: the task's default
            (:func:`~toolanalogy_reasoner.pipeline.active.default_space_budget`, 128 for pull,
            256 for the other tasks).
        learner: The success model's learner, one of
            :data:`~toolanalogy_reasoner.classify.success_model.KINDS` (the module docstring
            compares them); the active sampler uses the default learner whatever it is.
        batch: Sequential: seeds per batch.
        resolution: Sequential: widest interval [slider] left between a working and a
            failing edit at a range end.
        progress: Show progress bars.
        log: Called with one line per stage (None: silent).
        rollout_fn: Rollout function for the sweeps (default ``toolanalogy_envs.rollout``).

    Returns:
        The :class:`TrainResult`.

    Raises:
        EndpointNotConfiguredError: ``suggester="vlm"`` without an endpoint (the message names
            the environment variables), before anything is simulated.
        PipelineError: Bad arguments (an unknown task raises its UnknownTaskError subclass).
    """
    say = log or (lambda _line: None)
    started = time.perf_counter()
    timings: dict[str, float] = {}
    spec = lookup_task(task)
    if procedure not in PROCEDURES:
        raise PipelineError(f"unknown discovery procedure {procedure!r}; use one of "
                            f"{', '.join(PROCEDURES)}")
    if learner not in KINDS:
        raise PipelineError(f"unknown success-model learner {learner!r}; use one of "
                            f"{', '.join(KINDS)}")
    sequential = procedure == "sequential"
    if joint_cap is None:
        joint_cap = 0 if sequential else DEFAULT_JOINT_CAP
    if space_budget is None:
        space_budget = default_space_budget(spec.name)
    _check_counts(seeds=seeds, joint_cap=joint_cap, refine_steps=refine_steps, batch=batch,
                  active_budget=active_budget, space_budget=space_budget)
    test = SequentialTest(threshold=threshold, batch=batch, max_seeds=seeds) if sequential \
        else None
    suggester_obj = make_suggester(suggester) if isinstance(suggester, str) else suggester
    source, suggestion, cfs = _suggest_and_edit(spec.name, suggester_obj, n_values, timings,
                                                say, ends_only=sequential)
    store = DEFAULT_STORE if store is None else store
    if not hasattr(store, "done_keys"):
        pathlib.Path(store).expanduser().parent.mkdir(parents=True, exist_ok=True)
    code_version = task_code_version(spec.name) if rollout_fn is None else None
    searched: SequentialRun | None = None
    with contextlib.ExitStack() as stack:
        if executor is None:
            executor = stack.enter_context(executor_for(workers))
        runner = Runner(spec.env_id, range(seeds), store, executor, rollout_fn, code_version,
                        progress)
        found = Discovery(runner, source, cfs, alpha=alpha, threshold=threshold, seed=seed)
        if sequential:
            assert test is not None
            searched = discover_sequentially(found, test=test, resolution=resolution, say=say)
            refined = [c for d in found.data.values() for c in d.points if c.role == "bisect"]
            timings["sweep"], timings["refine"] = runner.seconds, 0.0
        else:
            runner.run(cfs.tools())
            timings["sweep"] = runner.seconds
            say(f"sweep: {len(cfs.tools())} tools x {seeds} seeds ({runner.n_run} run, "
                f"{runner.n_skipped} from the store) in {runner.seconds:.1f} s")
            found.analyse()
            refined = _refine(found, refine_steps, timings, say)
        joint = _joint(found, joint_cap, timings, say)
        learned = _learn(found, joint, active_budget, seed, timings, say,
                         space_budget=space_budget, learner=learner)
    timings["discovery"] = found.seconds
    return _finish(spec.name, source, suggestion, cfs, found, refined, joint, timings, out,
                   started, say, searched, learned)


def _check_counts(**counts: int) -> None:
    lows = {"seeds": 2, "joint_cap": 0, "refine_steps": 0, "batch": 1, "active_budget": 0,
            "space_budget": 0}
    why = {"seeds": " (the causal test compares seeds)"}
    for name, value in counts.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < lows[name]:
            raise PipelineError(f"{name} must be an integer >= {lows[name]}"
                                f"{why.get(name, '')}, got {value!r}")


def _suggest_and_edit(task: str, suggester: FeatureSuggester, n_values: int,
                      timings: dict[str, float], say: Say, *, ends_only: bool = False
                      ) -> tuple[Tool, Suggestion, CounterfactualSet]:
    """Stages 1 and 2: the suggested features and their one-at-a-time edits (``n_values`` per
    feature, or only the edit scale's two ends for the sequential search)."""
    t0 = time.perf_counter()
    source = make_tool(lookup_task(task).source_tool)
    suggestion = suggester.suggest(task, source)
    timings["suggest"] = time.perf_counter() - t0
    say(f"suggest ({suggestion.suggester}): {', '.join(suggestion.final)}")
    t0 = time.perf_counter()
    cfs = generate_counterfactuals(source, suggestion, n_values=n_values,
                                   sliders=(-1.0, 1.0) if ends_only else None)
    timings["counterfactuals"] = time.perf_counter() - t0
    say(f"counterfactuals: {cfs.n_tools} tools over {len(cfs.features)} features; "
        f"uneditable {len(cfs.uneditable)}/{cfs.n_suggested} ({cfs.uneditable_rate:.0%})")
    return source, suggestion, cfs


def _refine(found: Discovery, steps: int, timings: dict[str, float],
            say: Say) -> list[Counterfactual]:
    """Stage 5: bisect each causal range's ends ``steps`` times, re-analysing after each."""
    refined: list[Counterfactual] = []
    t_refine = time.perf_counter()
    table = found.table
    for step in range(steps):
        new = []
        for name, d in found.data.items():
            if not found.tests[name].causal:
                continue
            for slider in _bisections(d, found.ranges[name]):
                try:
                    cf = make_counterfactual(found.source, {name: slider}, features=table,
                                             role="refine")
                except ReasonerError:
                    continue
                new.append(cf)
        if not new:
            break
        found.runner.run(cf.tool for cf in new)
        for cf in new:
            found.data[cf.feature].points.append(cf)
        refined += new
        found.analyse()
        say(f"refine {step + 1}/{steps}: {len(new)} boundary tools")
    timings["refine"] = time.perf_counter() - t_refine
    return refined


def _joint(found: Discovery, cap: int, timings: dict[str, float], say: Say) -> JointRun:
    """Stage 6: sample the causal features' joint grid (at most ``cap`` settings) and run it."""
    t_joint = time.perf_counter()
    causal = found.causal()
    joint: list[Counterfactual] = []
    grid_: JointGrid | None = None
    n_refused = 0
    if cap and len(causal) >= 2:
        levels = [_joint_levels(found.data[n], found.ranges[n]) for n in causal]
        # Oversample the (randomly ordered) design and keep the first cap settings the editor
        # can realise: some combinations are not (a top-area edit rescales the footprint
        # another feature sets), and they would otherwise shrink the sample.
        grid_ = joint_grid(causal, levels, cap=_JOINT_OVERSAMPLE * cap + 1,
                           rng=np.random.default_rng(found.seed + 1), include_source=True)
        table = found.table
        for combo in grid_.combos():
            if len(joint) >= cap:
                break
            moved = {k: v for k, v in combo.items() if abs(v) > 1e-12}
            if len(moved) < 2:
                continue  # the source or a one-feature edit: already simulated
            try:
                joint.append(make_counterfactual(found.source, moved, features=table,
                                                 role="joint"))
            except ReasonerError:
                n_refused += 1
        found.runner.run(cf.tool for cf in joint)
        say(f"joint grid: {len(joint)} settings over {', '.join(causal)} "
            f"(full grid {grid_.full_size}, cap {cap}; {n_refused} combinations the "
            "editor cannot realise skipped)")
    timings["joint"] = time.perf_counter() - t_joint
    return JointRun(tuple(joint), grid_, cap, n_refused)


def _learn(found: Discovery, joint: JointRun, budget: int, seed: int,
           timings: dict[str, float], say: Say, *, space_budget: int = 0,
           learner: str = "logistic-spline") -> Learned | None:
    """Stage 7: the space-filling design, active sampling near the boundary, then the success
    model and the evidence that names the default decision rule (None without a causal
    feature)."""
    inputs = model_inputs(found)
    if not inputs:
        return None
    t0 = time.perf_counter()
    space = sample_space(found, space_budget, seed=seed, say=say) if space_budget else None
    timings["space"] = time.perf_counter() - t0
    known = [*joint.counterfactuals, *(space.counterfactuals if space else ())]
    t0 = time.perf_counter()
    active = sample_actively(found, inputs, budget, seed=seed, joint=known,
                             say=say) if budget else None
    timings["active"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    extra = [*known, *(active.counterfactuals if active else ())]
    model, decision = fit_success_model(found, inputs, extra, seed=seed, kind=learner)
    timings["success_model"] = time.perf_counter() - t0
    say(f"success model on {len(model.y)} rollouts; default rule {decision['default']} "
        f"({decision['why']})")
    return Learned(model, decision, active, space)


def _finish(task: str, source: Tool, suggestion: Suggestion, cfs: CounterfactualSet,
            found: Discovery, refined: Sequence[Counterfactual], joint: JointRun,
            timings: dict[str, float], out: str | pathlib.Path | None, started: float,
            say: Say, searched: SequentialRun | None = None,
            learned: Learned | None = None) -> TrainResult:
    """Stage 7: build the model, write it with its plot, and report the timings."""
    t0 = time.perf_counter()
    timings["total"] = time.perf_counter() - started  # updated once the files are written
    model = build_model(task, source, suggestion, cfs, found, refined, joint, timings,
                        searched)
    if learned is not None:
        model.meta["success_model"] = learned.model.to_json()
        model.meta["decision"] = learned.decision
        for key, run in (("space_design", learned.space), ("active_sampling", learned.active)):
            if run is not None:
                model.meta[key] = {"rollouts": len(run.counterfactuals), "rounds": run.rounds,
                                   "refused": run.refused, "seconds": run.seconds}
    model_path = plot_path = None
    if out is not None:
        path = pathlib.Path(out)
        plot_path = plot_sensitivity(
            found.curves, plot_path_for(path), tests=found.tests, ranges=found.ranges,
            threshold=float(model.meta.get("threshold", 0.5)),
            title=f"{model.task}: success rate per feature edit ({model.source_tool}, "
                  f"{len(model.meta['seeds'])} seeds, suggester {model.suggester})")
        model.meta["plot"] = plot_path.name
        written = dict(model.meta["timings"])  # the final timings, total included
        written["write"] = time.perf_counter() - started - written["total"]
        written["total"] = time.perf_counter() - started
        model.meta["timings"] = written
        model_path = write_model(model, path)
        say(f"wrote {model_path} and {plot_path}")
    timings.update(model.meta["timings"])
    timings["write"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - started
    model.meta["timings"] = dict(timings)
    return TrainResult(model=model, model_path=model_path, plot_path=plot_path,
                       suggestion=suggestion, counterfactuals=cfs, refined=tuple(refined),
                       joint=joint.counterfactuals, n_run=found.runner.n_run,
                       n_skipped=found.runner.n_skipped, timings=dict(timings))
