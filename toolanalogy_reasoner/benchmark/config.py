"""The benchmark's settings: :class:`BenchConfig`, and what ``--quick`` changes."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from typing import Any

from toolanalogy_reasoner import ground_truth as _ground_truth
from toolanalogy_reasoner import pipeline as _pipeline
from toolanalogy_reasoner.baselines import BASELINE_NAMES
from toolanalogy_reasoner.errors import BenchError
from toolanalogy_reasoner.tasks import TASK_NAMES, lookup_task

__all__ = ["METHOD_NAMES", "QUICK", "TASKS", "BenchConfig", "default_classifier", "quick_config"]

TASKS = TASK_NAMES
METHOD_NAMES: tuple[str, ...] = ("ours", *BASELINE_NAMES)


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
        procedure: Discovery procedure of the training (``"sequential"`` or
            ``"exhaustive"``; default :func:`~toolanalogy_reasoner.pipeline.train`'s).
        active_budget: Active-sampling rollouts of the training (the success model's joint
            edits; default :func:`~toolanalogy_reasoner.pipeline.train`'s).
        space_budget: Rollouts of the training's space-filling design over the joint edit box
            (default None: each task's own, as :func:`~toolanalogy_reasoner.pipeline.train`
            picks it; 128 for pull, 256 otherwise).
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
        executor: ``"local"`` (processes here) or ``"ray"`` (Ray actors; see
            :func:`~toolanalogy_reasoner.sweeps.executor_for`).
        ray_address: With ``"ray"``: the cluster to join (``"auto"``, ``"ray://host:10001"``);
            None starts a local Ray.
        store: Result store path (None: the default ``~/.cache/toolanalogy/sweeps.sqlite``).
        suggester: Feature suggester of the training (``"offline"`` or ``"vlm"``).
        classifier: Chamfer optimiser of Ours, ``"fast"``, ``"sequential"`` or ``"joint"``
            (default: the Selector's, see above).
        vlm_second_opinion: Let Ours ask the VLM boundary classifier about hollow-looking
            objects when an endpoint is configured.
        ablation_seed: Seed of the generated objects' slider draws.
        ideal_sensing: Ours sees exact depth, the simulator's object mask and weighs with the
            privileged weighing (the behaviour before realistic sensing); default realistic
            sensing (:mod:`~toolanalogy_reasoner.perception.sensors`).
        object_set: The candidates: ``"library"`` (the library objects, the paper's Table 1),
            ``"heldout"`` (the held-out set of ``toolanalogy_envs.objects.heldout``, 30
            objects per task, nothing tuned on them) or ``"validation"`` (30 more of the same
            grammar, other seeds: where settings may be chosen); a key of
            :data:`~toolanalogy_reasoner.ground_truth.OBJECT_SETS`.
        reuse_assessments: Keep Ours' finished assessments in the store's assessment table
            and replay them where the code, the model, the object and the seed are the same
            (:mod:`~toolanalogy_reasoner.benchmark.assessment_store`): a killed run resumes,
            a repeated one redoes nothing. False recomputes every one (and keeps none).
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
    procedure: str = dataclasses.field(default_factory=lambda: str(_train_default("procedure")))
    active_budget: int = dataclasses.field(
        default_factory=lambda: int(_train_default("active_budget")))
    space_budget: int | None = None
    generated: int = 1000
    generated_by_task: Mapping[str, int] = dataclasses.field(default_factory=dict)
    generated_seeds: int = 2
    generated_observed: int = 200
    methods: tuple[str, ...] = METHOD_NAMES
    workers: int | None = None
    executor: str = "local"
    ray_address: str | None = None
    store: str | None = None
    suggester: str = dataclasses.field(
        default_factory=lambda: str(_train_default("suggester")))
    classifier: str = dataclasses.field(default_factory=default_classifier)
    vlm_second_opinion: bool = True
    ablation_seed: int = 0
    ideal_sensing: bool = False
    object_set: str = "library"
    reuse_assessments: bool = True
    quick: bool = False

    def __post_init__(self) -> None:
        tasks = [lookup_task(t).name for t in self.tasks]
        if not tasks:
            raise BenchError("no tasks given; pass e.g. --tasks pull,scoop,reach")
        object.__setattr__(self, "tasks", tuple(dict.fromkeys(tasks)))
        bad = [m for m in self.methods if m not in METHOD_NAMES]
        if bad:
            raise BenchError(f"unknown method(s) {bad}; valid: {', '.join(METHOD_NAMES)}")
        object.__setattr__(self, "methods", tuple(dict.fromkeys(self.methods)))
        for name, low in (("seeds", 1), ("gt_seeds", 1), ("train_seeds", 2), ("n_values", 2),
                          ("refine_steps", 0), ("joint_cap", 0), ("active_budget", 0),
                          ("space_budget", 0), ("generated", 0),
                          ("generated_seeds", 2), ("generated_observed", 0)):
            value = getattr(self, name)
            if name == "space_budget" and value is None:  # each task's default
                continue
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
        if self.executor not in ("local", "ray"):
            raise BenchError(f"executor must be 'local' or 'ray', got {self.executor!r}")
        if self.ray_address is not None and self.executor != "ray":
            raise BenchError(f"a Ray address ({self.ray_address!r}) needs executor='ray'")
        if self.object_set not in _ground_truth.OBJECT_SETS:
            raise BenchError(f"unknown object set {self.object_set!r}; valid: "
                             f"{', '.join(_ground_truth.OBJECT_SETS)}")
        if self.classifier not in ("fast", "sequential", "joint"):
            raise BenchError(f"classifier must be 'fast', 'sequential' or 'joint', got "
                             f"{self.classifier!r}")

    def n_generated(self, task: str) -> int:
        """Generated objects for ``task``'s ablation (``generated_by_task``, else ``generated``)."""
        return int(self.generated_by_task.get(task, self.generated))

    def train_settings(self) -> dict[str, Any]:
        """The keyword arguments of :func:`~toolanalogy_reasoner.pipeline.train` these
        settings fix (suggester, seeds, edit values, refinement, joint grid, procedure and the
        success model's budgets)."""
        return {"suggester": self.suggester, "seeds": self.train_seeds,
                "n_values": self.n_values, "refine_steps": self.refine_steps,
                "joint_cap": self.joint_cap, "procedure": self.procedure,
                "active_budget": self.active_budget, "space_budget": self.space_budget}

    def to_json(self) -> dict[str, Any]:
        """The settings as a JSON-ready dict."""
        return {k: list(v) if isinstance(v, tuple) else dict(v) if isinstance(v, Mapping)
                else v for k, v in dataclasses.asdict(self).items()}


#: What ``--quick`` changes (every other setting keeps its full-run value). Four training seeds
#: are the fewest with which the causal test can reach significance after the Holm correction
#: over six or seven features (three seeds give p >= 0.008 on a clean step).
QUICK = {"seeds": 2, "gt_seeds": 3, "train_seeds": 4, "n_values": 4, "refine_steps": 0,
         "joint_cap": 0, "active_budget": 20, "space_budget": 20, "generated": 6,
         "generated_seeds": 2, "generated_observed": 6}


def quick_config(**overrides: Any) -> BenchConfig:
    """The ``--quick`` settings (:data:`QUICK`), with explicit overrides on top."""
    return BenchConfig(**{**QUICK, **overrides, "quick": True})
