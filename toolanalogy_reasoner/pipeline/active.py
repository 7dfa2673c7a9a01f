"""Training the success model: its rollouts, a space-filling design, active sampling, the
default rule.

:func:`training_rows` turns every rollout a training run made of the source tool's edits (the
source, the one-at-a-time edits, the joint grid, the active samples) into one row of the
success model: the edited tool's causal feature values as the editor measures them
(``Feature.measure``, physical units) and the rollout's outcome.

:func:`sample_space` spends a rollout budget on a space-filling design: joint edits of every
edited feature (causal or not) at the points of a scrambled Sobol sequence over the slider box
``[-1, 1]^d``, one seed each. Discovery's edits lie on the axes and active samples crowd the
boundary, so without it the interior of the joint box, where most candidates fall, holds no
rollout: a model fitted there extrapolates from the axes. The features discovery found
non-causal vary too where the editor can realise the joint edit, so the model averages over
what the rule does not check, as it must for real candidates.

:func:`sample_actively` spends a rollout budget on joint edits (every causal feature's slider
drawn at once) where the current model is least sure: from a pool of uniform slider draws it
takes, batch by batch, the ones with the highest ``H(p) + 2 sd(p)``, where ``H`` is the
entropy [bits] of the predicted probability and ``sd`` the spread of a committee of 4 models
refitted on bootstrap samples of the tools, keeping picks of one batch at least
:data:`MIN_SPACING` apart. Each pick runs on one seed (the seeds cycle), since a new tool tells
more about the boundary than a repeated seed of an old one.

:func:`fit_success_model` fits the final model, cross-validates it on the training rollouts
and names the default decision rule from that evidence alone (see its docstring).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.classify.success_model import ModelInput, SuccessModel, cross_validate
from toolanalogy_reasoner.counterfactuals import Counterfactual, make_counterfactual
from toolanalogy_reasoner.editing import Feature
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.pipeline.run_state import Discovery

__all__ = ["DEFAULT_ACTIVE_BUDGET", "DEFAULT_SPACE_BUDGET", "MIN_SPACING", "ActiveRun",
           "default_space_budget", "fit_success_model", "model_inputs", "sample_actively",
           "sample_space", "training_rows"]

DEFAULT_ACTIVE_BUDGET = 200  # rollouts of joint edits near the boundary
DEFAULT_SPACE_BUDGET = 256  # space-filling rollouts (a power of 2: a balanced Sobol set)
#: Tasks whose space-filling design differs from :data:`DEFAULT_SPACE_BUDGET` (see
#: :func:`default_space_budget`).
_TASK_SPACE_BUDGET = {"pull": 128}
MIN_SPACING = 0.25  # [slider units] closest two picks of one batch may be
_BATCH = 20  # picks per batch (one rollout each)
_POOL = 2000  # uniform slider draws scored per batch
_COMMITTEE = 4  # bootstrap refits whose spread measures the model's own uncertainty
_MIN_JOINT = 20  # joint rollouts needed before the success model may be the default


@dataclasses.dataclass(frozen=True)
class ActiveRun:
    """What active sampling (or the space-filling design) simulated.

    Attributes:
        counterfactuals: The joint edits, in the order they were picked.
        seeds: The seed each was run on.
        rounds: Batches (1 for the space-filling design).
        refused: Picks the editor could not make (skipped).
        seconds: Wall time [s].
    """

    counterfactuals: tuple[Counterfactual, ...]
    seeds: tuple[int, ...]
    rounds: int
    refused: int
    seconds: float


def model_inputs(found: Discovery) -> list[ModelInput]:
    """The success model's inputs: the causal features with a working range, in suggestion
    order, with their edit scales."""
    table = found.table
    return [ModelInput(n, str(table[n].unit), float(table[n].lo), float(table[n].source),
                       float(table[n].hi)) for n in found.causal()]


def training_rows(found: Discovery, inputs: Sequence[ModelInput],
                  extra: Sequence[Counterfactual] = (),
                  cache: dict[str, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Every rollout of the run's tools as ``(x (n, k) [feature units], y (n,), roles (n,))``.

    Rows come in the order the tools were made: the source, each feature's one-at-a-time edits,
    then ``extra`` (joint and active edits). ``cache`` maps tool hashes to measured inputs.
    """
    table = found.table
    cache = {} if cache is None else cache
    tools = [("source", found.source)]
    tools += [(c.role, c.tool) for d in found.data.values() for c in d.points]
    tools += [(c.role, c.tool) for c in extra]
    xs, ys, roles, seen = [], [], [], set()
    for role, tool in tools:
        if tool.content_hash in seen:
            continue
        seen.add(tool.content_hash)
        if tool.content_hash not in cache:
            cache[tool.content_hash] = np.array([float(table[i.name].measure(tool))
                                                 for i in inputs])
        for outcome in found.runner.row(tool):
            if not math.isnan(outcome):
                xs.append(cache[tool.content_hash])
                ys.append(outcome)
                roles.append(role)
    return np.array(xs).reshape(-1, len(inputs)), np.array(ys), roles


def _scores(model: SuccessModel, committee: Sequence[SuccessModel],
            x: np.ndarray) -> np.ndarray:
    """``H(p) + 2 sd(p)`` (n,) of candidate inputs (n, k)."""
    p = np.clip(model.predict(x), 1e-9, 1 - 1e-9)
    entropy = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
    spread = np.std([m.predict(x) for m in committee], axis=0) if committee else 0.0
    return entropy + 2.0 * spread


def _committee(model: SuccessModel, rng: np.random.Generator) -> list[SuccessModel]:
    """Refits on bootstrap samples of the tools (the same penalty)."""
    ids = np.unique(np.round(model.x, 9), axis=0, return_inverse=True)[1].reshape(-1)
    tools = np.unique(ids)
    out = []
    for _ in range(_COMMITTEE):
        pick = rng.choice(tools, size=len(tools), replace=True)
        rows = np.concatenate([np.flatnonzero(ids == t) for t in pick])
        if len(np.unique(model.y[rows])) == 2:
            out.append(SuccessModel(model.inputs, model.x[rows], model.y[rows],
                                    penalty=model.penalty, seed=model.seed))
    return out


def default_space_budget(task: str) -> int:
    """The space-filling design's rollouts for ``task``: 128 for pull, 256 otherwise.

    Pull's was chosen on 300 development draws of the ablation's generator (seed 7001; never
    the library, the held-out set or the benchmark's draw), judged from their exact feature
    values with 200 active samples: its success model is right on 87.0 % of their rollouts
    with 128 design points or 256 (64: 84.7 %), so pull trains on 128 fewer rollouts (458
    instead of 586). Scoop's was chosen on the validation split of the held-out grammar
    (30 objects, 10 seeds each, realistic sensing; ``--set validation``): with 256 points Ours'
    top-n accuracy there is 75.9 % and its verdicts are right on 61.7 % of object-seeds,
    against 70.6 % and 51.3 % with 1024 points, which the generator's draws had preferred
    (85.0 against 80.7 % with exact values; docs/discovery.md, "What limits the success
    model"). A smaller design's points are the first points of a larger one (one Sobol
    sequence), so a store filled with either reuses them.
    """
    return _TASK_SPACE_BUDGET.get(task, DEFAULT_SPACE_BUDGET)


def sample_space(found: Discovery, budget: int, *, seed: int = 0,
                 say: Callable[[str], None] = lambda _line: None) -> ActiveRun:
    """Spend ``budget`` rollouts on a space-filling design over every edited feature's slider
    (module docstring): the first points of a scrambled Sobol sequence on ``[-1, 1]^d``
    (seeded by ``seed``), in order, one rollout each with the seeds cycling. A point the editor
    cannot realise is tried with its causal coordinates alone (the other features at the
    source); if that fails too it is skipped and the next one taken, up to four times the
    budget.
    """
    from scipy.stats import qmc

    started = time.perf_counter()
    table: Mapping[str, Feature] = found.table
    names = list(table)
    picked: list[Counterfactual] = []
    refused = 0
    if budget > 0 and names:
        sobol = qmc.Sobol(d=len(names), scramble=True,
                          seed=np.random.default_rng([int(seed), 20261]))
        points = 2.0 * sobol.random_base2(max(1, math.ceil(math.log2(4 * budget)))) - 1.0
        causal = set(found.causal()) if found.tests else set()  # none before the analysis
        for point in points:
            if len(picked) >= budget:
                break
            draw = dict(zip(names, point.tolist(), strict=True))
            # Coupled features (a box's top area and its footprint) make many joint draws of
            # every feature unrealisable; then the causal ones alone, the rest at the source.
            tries = [draw] + ([{n: v for n, v in draw.items() if n in causal}] if causal else [])
            for sliders in tries:
                try:
                    picked.append(make_counterfactual(found.source, sliders, features=table,
                                                      role="space"))
                    break
                except ReasonerError:
                    continue
            else:
                refused += 1
    n_seeds = len(found.runner.seeds)
    seeds = [found.runner.seeds[i % n_seeds] for i in range(len(picked))]
    found.runner.run_seeds((cf.tool, [s]) for cf, s in zip(picked, seeds, strict=True))
    run = ActiveRun(tuple(picked), tuple(seeds), 1 if picked else 0, refused,
                    time.perf_counter() - started)
    say(f"space-filling design: {len(picked)} joint edits of {len(names)} features "
        f"({refused} the editor refused) in {run.seconds:.1f} s")
    return run


def sample_actively(found: Discovery, inputs: Sequence[ModelInput], budget: int, *,
                    seed: int = 0, joint: Sequence[Counterfactual] = (),
                    say: Callable[[str], None] = lambda _line: None) -> ActiveRun:
    """Spend ``budget`` rollouts on joint edits near the model's boundary (module docstring).

    ``joint`` (the joint grid's edits, if any) joins the training rows. Picks the editor
    refuses are skipped; the budget counts rollouts run.
    """
    started = time.perf_counter()
    rng = np.random.default_rng([int(seed), 20260])
    table: Mapping[str, Feature] = found.table
    names = [i.name for i in inputs]
    picked: list[Counterfactual] = []
    seeds: list[int] = []
    cache: dict[str, np.ndarray] = {}
    penalty = None
    refused = rounds = 0
    while len(picked) < budget:
        x, y, _roles = training_rows(found, inputs, [*joint, *picked], cache)
        model = SuccessModel(inputs, x, y, penalty=penalty, seed=seed)
        penalty = model.penalty  # chosen once, on the first batch's data
        pool = rng.uniform(-1.0, 1.0, (_POOL, len(inputs)))
        values = np.column_stack([inp.value(pool[:, j]) for j, inp in enumerate(inputs)])
        order = np.argsort(-_scores(model, _committee(model, rng), values), kind="stable")
        batch: list[Counterfactual] = []
        chosen: list[np.ndarray] = []
        for i in order:
            if len(batch) >= min(_BATCH, budget - len(picked)):
                break
            if chosen and np.min(np.linalg.norm(np.array(chosen) - pool[i], axis=1)) \
                    < MIN_SPACING:
                continue
            try:
                cf = make_counterfactual(found.source, dict(zip(names, pool[i].tolist(),
                                                                strict=True)),
                                         features=table, role="active")
            except ReasonerError:
                refused += 1
                continue
            chosen.append(pool[i])
            batch.append(cf)
        if not batch:
            break
        batch_seeds = [(len(picked) + j) % len(found.runner.seeds) for j in range(len(batch))]
        found.runner.run_seeds((cf.tool, [found.runner.seeds[s]])
                               for cf, s in zip(batch, batch_seeds, strict=True))
        picked += batch
        seeds += [found.runner.seeds[s] for s in batch_seeds]
        rounds += 1
    run = ActiveRun(tuple(picked), tuple(seeds), rounds, refused, time.perf_counter() - started)
    say(f"active sampling: {len(picked)} joint edits near the boundary in {rounds} batches "
        f"({refused} the editor refused) in {run.seconds:.1f} s")
    return run


def fit_success_model(found: Discovery, inputs: Sequence[ModelInput],
                      extra: Sequence[Counterfactual], *, seed: int = 0,
                      kind: str = "logistic-spline"
                      ) -> tuple[SuccessModel, dict[str, Any]]:
    """The final success model and the evidence that names the default decision rule.

    The default is the success model when, in grouped 5-fold cross-validation on the training
    rollouts (the penalty chosen once on all rows, then kept in every fold), its accuracy per
    rollout on the joint rows (joint grid and active samples, which the working ranges never
    saw) is at least the working-range rule's on the same rows, and there are at least 20
    such rows; else the working-range rule. Nothing but training rollouts enters the choice.
    ``kind`` is the learner (:data:`~toolanalogy_reasoner.classify.success_model.KINDS`); the
    active sampler chose its rollouts with the default learner whatever it is.

    Returns:
        ``(model, {"default": rule name, "why": text, "cross_validation": ...})``.
    """
    x, y, roles = training_rows(found, inputs, extra)
    model = SuccessModel(inputs, x, y, kind=kind, seed=seed, roles=roles)
    box = {n: (r.lo, r.hi) for n, r in found.ranges.items() if r is not None and
           n in model.names}
    cv = cross_validate(model, box=box, seed=seed)
    learned = cv["learners"][kind]["joint"]
    rule = cv["learners"]["working-range"]["joint"]
    ok = (cv["n_joint"] >= _MIN_JOINT and learned["accuracy"] is not None
          and learned["accuracy"] >= rule["accuracy"])
    why = (f"cross-validated on {cv['n_joint']} joint training rollouts: success model "
           f"accuracy {_pct(learned['accuracy'])}, working-range rule {_pct(rule['accuracy'])}")
    if cv["n_joint"] < _MIN_JOINT:
        why = (f"only {cv['n_joint']} joint training rollouts (at least {_MIN_JOINT} are needed "
               "to compare the rules); the working-range rule stays the default")
    return model, {"default": "success-model" if ok else "working-range", "why": why,
                   "cross_validation": cv}


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"
