"""A success model learned from counterfactual rollouts, and the decision rule built on it.

:class:`SuccessModel` predicts the probability that a tool succeeds at the task from its causal
feature values (geometric values [m], [rad], [m^2] and the mass [kg]), trained on the rollouts
of the source tool's counterfactual edits: the one-at-a-time edits of discovery, joint edits,
and the active samples near the decision boundary (:mod:`toolanalogy_reasoner.pipeline.active`).
Each rollout is one Bernoulli observation at its tool's measured feature values.

Why a logistic regression on spline features with pairwise products (scikit-learn's
``SplineTransformer``, ``PolynomialFeatures(interaction_only=True)``, ``LogisticRegression``):

* it is fitted by likelihood, so its probabilities are calibrated where it has data (the
  cross-validated calibration error is in ``docs/discovery.md``);
* the success region the rollouts show is nearly a box (each feature works inside an
  interval), which is an *additive* logit of per-feature spline terms, and the interactions the
  box cannot express (a longer shaft tolerates a shorter hook) are products of two features'
  terms;
* a fit takes well under a second, so the active sampler can refit after every batch and a
  Selector refits it from the model file on load. A Gaussian-process classifier was tried
  first and dropped: with one length scale per feature its marginal-likelihood fit took 36 s
  for 200 rollouts and 268 s for 1000 on the shared 2-core machine.

The L2 penalty is chosen from a small grid by grouped cross-validation (log loss, rollouts of
one tool in one fold). :func:`cross_validate` compares it, on training rollouts only, with
gradient-boosted trees calibrated by ``CalibratedClassifierCV``, a random forest and the
working-range box.

``kind="random-forest"`` (``toolanalogy train --learner random-forest``) is the alternative
with the best showing on development draws (300 generated objects per task, seed 7001, exact
feature values, the default rollouts): verdicts right on pull 89.3 against 87.0 %, scoop 84.0
against 80.7 % (paired differences +2.3 ± 1.4 and +3.3 ± 1.9 points), reach the same on 40
objects. With 1024 design points on scoop it falls behind (83.0 against 85.0 %), and its
probabilities are coarser (mean leaf rates), which the ranking of candidates by probability
feels. Cross-validated on the training rows' joint edits, which crowd the boundary, the
spline logistic is ahead (pull log loss 0.408 against 0.421), and from pixels (fitted values
of 40 pull and 60 scoop draws) the forest is not better: pull 82.5 against 90.0 %, scoop
76.7 against 75.0 %. So the spline logistic stays the default.

Inputs are mapped to slider coordinates ``u`` with each feature's edit scale (``lo -> -1``,
source ``-> 0``, ``hi -> +1``, piecewise linearly), the scale the edits were drawn on.

Support test (:meth:`SuccessModel.support`): a point is inside the data's support when each
of its coordinates lies within the values the training tools tested for that feature (per
feature, the smallest to the largest slider of any training tool; ``[-1, 1]`` when discovery
made both end edits). Outside it the rule abstains: it rejects, as the paper rejects values no
edit tested, and says so. The test is per feature, not a distance to the nearest training tool:
the training tools are placed by design (one-at-a-time edits on the axes, active samples at the
boundary), not drawn from where candidates fall, so their spacing says nothing about where the
model holds; between the axes it interpolates with the additive spline terms the box rule
uses too. A nearest-neighbour radius (the 95th percentile of the training tools' spacing) was
the first test: it abstained on 20 of the 30 joint edits of the held-out-stick test in
``tests/test_pipeline.py``, mostly interior ones the model called right, because the active
samples crowd the boundary and leave the confident interior empty.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from toolanalogy_reasoner.classify.decision import (
    Decision,
    Estimate,
    LowerBound,
    format_value,
)
from toolanalogy_reasoner.errors import ClassificationError

__all__ = [
    "RULES",
    "SCHEMA",
    "JOINT_ROLES",
    "KINDS",
    "PENALTY_GRID",
    "ModelInput",
    "SuccessModel",
    "SuccessModelRule",
    "choose_penalty",
    "cross_validate",
    "default_rule",
    "model_rule",
]

RULES = ("working-range", "success-model")  # the decision rules a model file can name

SCHEMA = 1  # version of the "success_model" section of model.json
PENALTY_GRID = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3)  # inverse L2 penalties tried
KINDS = ("logistic-spline", "boosted-trees", "random-forest")  # the learners it can be
#: Roles of the training rollouts that vary several features at once (the joint grid, the
#: space-filling design, the active samples): out of sample for the one-at-a-time ranges.
JOINT_ROLES = ("joint", "space", "active")
_KNOTS = 5  # spline knots per feature, uniform over the training sliders' span
_UNCERTAINTY_SAMPLES = 256  # draws averaged over when an estimate carries a std


@dataclasses.dataclass(frozen=True)
class ModelInput:
    """One input of the success model: a causal feature and its edit scale.

    Attributes:
        name: Feature name.
        unit: Its unit (``"m"``, ``"rad"``, ``"m^2"``, ``"kg"``).
        lo, source, hi: The edit scale: values at sliders -1, 0, +1 [unit].
    """

    name: str
    unit: str
    lo: float
    source: float
    hi: float

    def slider(self, value: np.ndarray | float) -> np.ndarray:
        """Slider coordinates of physical values (piecewise linear; beyond +-1 off the scale)."""
        v = np.asarray(value, dtype=float)
        up = (v - self.source) / max(self.hi - self.source, 1e-12)
        down = (v - self.source) / max(self.source - self.lo, 1e-12)
        return np.where(v >= self.source, up, down)

    def value(self, slider: np.ndarray | float) -> np.ndarray:
        """Physical values [unit] of slider coordinates (the inverse of :meth:`slider`)."""
        s = np.asarray(slider, dtype=float)
        return np.where(s >= 0, self.source + s * (self.hi - self.source),
                        self.source + s * (self.source - self.lo))

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return dataclasses.asdict(self)


def _learner(kind: str, c: float, seed: int = 0) -> Any:
    """An unfitted learner of :data:`KINDS`: the logistic regression on spline features with
    pairwise products (inverse L2 penalty ``c``), gradient-boosted trees calibrated by a
    sigmoid on 3-fold cross-validation, or a random forest (300 trees, at least 3 rollouts
    per leaf; its probabilities are the trees' mean leaf rates, not calibrated)."""
    if kind == "random-forest":
        from sklearn.ensemble import RandomForestClassifier

        return RandomForestClassifier(n_estimators=300, min_samples_leaf=3, n_jobs=1,
                                      random_state=seed)
    if kind == "boosted-trees":
        from sklearn.calibration import CalibratedClassifierCV
        from sklearn.ensemble import HistGradientBoostingClassifier

        return CalibratedClassifierCV(
            HistGradientBoostingClassifier(max_iter=100, max_depth=3, learning_rate=0.1,
                                           l2_regularization=1.0, random_state=seed),
            method="sigmoid", cv=3)
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import PolynomialFeatures, SplineTransformer, StandardScaler

    return make_pipeline(
        SplineTransformer(n_knots=_KNOTS, degree=3, knots="uniform", extrapolation="linear"),
        PolynomialFeatures(2, interaction_only=True, include_bias=False),
        StandardScaler(), LogisticRegression(C=float(c), max_iter=5000))


def _tool_ids(x: np.ndarray) -> np.ndarray:
    """One id per distinct input row (a tool): the rows of one tool share it."""
    return np.unique(np.round(x, 9), axis=0, return_inverse=True)[1].reshape(-1)


def _folds(ids: np.ndarray, k: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Grouped k-fold splits: every tool's rollouts in one fold (seeded shuffle of the tools)."""
    tools = np.unique(ids)
    order = np.random.default_rng(seed).permutation(tools)
    fold_of = dict(zip(order.tolist(), (np.arange(len(order)) % k).tolist(), strict=True))
    which = np.array([fold_of[i] for i in ids.tolist()])
    return [(np.flatnonzero(which != f), np.flatnonzero(which == f)) for f in range(k)]


def _log_loss(p: np.ndarray, y: np.ndarray) -> float:
    q = np.clip(p, 1e-6, 1 - 1e-6)
    return float(-np.mean(y * np.log(q) + (1 - y) * np.log(1 - q)))


def choose_penalty(u: np.ndarray, y: np.ndarray, ids: np.ndarray, *, seed: int = 0) -> float:
    """The inverse L2 penalty ``C`` of :data:`PENALTY_GRID` with the least grouped 3-fold
    cross-validated log loss on slider inputs ``u`` (n, k) and outcomes ``y`` (n,)."""
    splits = _folds(ids, min(3, len(np.unique(ids))), seed)
    best, best_loss = PENALTY_GRID[len(PENALTY_GRID) // 2], math.inf
    for c in PENALTY_GRID:
        p = np.full(len(y), np.nan)
        for train, test in splits:
            if len(np.unique(y[train])) < 2:
                p[test] = y[train].mean()
                continue
            p[test] = _learner("logistic-spline", c).fit(u[train], y[train]).predict_proba(
                u[test])[:, 1]
        loss = _log_loss(p[~np.isnan(p)], y[~np.isnan(p)])
        if loss < best_loss - 1e-9:
            best, best_loss = c, loss
    return float(best)


class SuccessModel:
    """P(success | causal feature values): a logistic regression on spline features of the
    slider coordinates, with pairwise products (see the module docstring).

    Build it from rollouts (the penalty by grouped cross-validation unless given) or with
    :meth:`from_json` (a model file: the same rollouts and penalty give the same predictions).

    Args:
        inputs: The model's inputs (k,), in order.
        x: Training inputs (n, k) [feature units], one row per rollout.
        y: Outcomes (n,) of 0/1.
        kind: The learner, one of :data:`KINDS` (the module docstring says why
            ``"logistic-spline"`` is the default).
        penalty: Inverse L2 penalty ``C`` of the logistic regression; None chooses it
            (:func:`choose_penalty`). Unused by the trees.
        seed: Seed of the cross-validation folds.
        roles: Optional (n,) label per row (``"source"``, ``"sweep"``, ``"refine"``,
            ``"bisect"``, ``"joint"``, ``"space"``, ``"active"``), kept for the model file and the
            learning curve.

    Raises:
        ClassificationError: No inputs, mismatched rows, outcomes not 0/1 or inputs not finite.
    """

    def __init__(self, inputs: Sequence[ModelInput], x: np.ndarray, y: np.ndarray, *,
                 kind: str = "logistic-spline", penalty: float | None = None, seed: int = 0,
                 roles: Sequence[str] | None = None) -> None:
        if kind not in KINDS:
            raise ClassificationError(f"unknown success-model kind {kind!r}; use one of "
                                      f"{', '.join(KINDS)}")
        self.kind = kind
        self.inputs = tuple(inputs)
        k = len(self.inputs)
        if k == 0:
            raise ClassificationError("a success model needs at least one causal feature")
        self.x = np.asarray(x, dtype=float).reshape(-1, k)
        self.y = np.asarray(y, dtype=float).reshape(-1)
        if len(self.y) != len(self.x) or len(self.y) == 0:
            raise ClassificationError(f"training rollouts: {len(self.x)} inputs for "
                                      f"{len(self.y)} outcomes; pass one outcome per rollout")
        if not np.isin(self.y, (0.0, 1.0)).all() or not np.isfinite(self.x).all():
            raise ClassificationError("training outcomes must be 0/1 and inputs finite")
        self.roles = tuple(roles) if roles is not None else ("",) * len(self.y)
        self.seed = int(seed)
        u = self.sliders(self.x)
        ids = _tool_ids(self.x)
        self.tested_lo, self.tested_hi = u.min(axis=0), u.max(axis=0)  # (k,) [slider units]
        if len(np.unique(self.y)) < 2:
            # One class only: no boundary to learn; add-one smoothed rate everywhere.
            self._constant_p: float | None = (self.y.sum() + 1.0) / (len(self.y) + 2.0)
            self.penalty = float(PENALTY_GRID[0] if penalty is None else penalty)
            self._fit = None
            return
        self._constant_p = None
        # One thread: on a few hundred rows threads do not pay, and OpenMP threads on a
        # loaded machine made a cross-validation 20 times slower.
        with threadpool_limits(limits=1):
            if penalty is None:
                penalty = choose_penalty(u, self.y, ids, seed=self.seed) \
                    if kind == "logistic-spline" else 0.0
            self.penalty = float(penalty)
            self._fit = _learner(kind, self.penalty, self.seed).fit(u, self.y)

    @property
    def names(self) -> tuple[str, ...]:
        """The input features' names."""
        return tuple(i.name for i in self.inputs)

    def sliders(self, x: np.ndarray) -> np.ndarray:
        """Slider coordinates (n, k) of physical inputs (n, k)."""
        x = np.asarray(x, dtype=float).reshape(-1, len(self.inputs))
        return np.column_stack([inp.slider(x[:, j]) for j, inp in enumerate(self.inputs)])

    def predict(self, x: np.ndarray) -> np.ndarray:
        """P(success) (n,) at physical inputs (n, k) [feature units]."""
        u = self.sliders(x)
        if self._fit is None:
            return np.full(len(u), float(self._constant_p))
        with threadpool_limits(limits=1):
            return self._fit.predict_proba(u)[:, 1]

    def support(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(inside (n,) bool, excess (n, k))``: the support test of the module docstring;
        ``excess`` [slider units] is how far each coordinate lies beyond the tested values
        (0 inside them)."""
        u = self.sliders(x)
        excess = np.maximum(np.maximum(self.tested_lo - u, u - self.tested_hi), 0.0)
        return np.all(excess <= 1e-6, axis=1), excess

    def to_json(self) -> dict[str, Any]:
        """The ``success_model`` section of a model file."""
        return {"schema": SCHEMA, "kind": self.kind, "penalty": self.penalty,
                "knots": _KNOTS, "seed": self.seed,
                "tested": {"lo": self.tested_lo.tolist(), "hi": self.tested_hi.tolist()},
                "inputs": [i.to_json() for i in self.inputs],
                "train": {"x": np.round(self.x, 9).tolist(), "y": self.y.astype(int).tolist(),
                          "roles": list(self.roles)}}

    @classmethod
    def from_json(cls, data: Any, *, origin: str = "the model file") -> SuccessModel:
        """Rebuild a model from its ``success_model`` section (refitted with its penalty).

        Raises:
            ClassificationError: The section is malformed or of another schema; the message
                names the problem and says to retrain.
        """
        where = f"{origin}: success_model"
        if not isinstance(data, Mapping):
            raise ClassificationError(f"{where} must be an object; retrain with "
                                      "`toolanalogy train`")
        if data.get("schema") != SCHEMA or data.get("knots", _KNOTS) != _KNOTS:
            raise ClassificationError(f"{where} has schema {data.get('schema')!r}; this "
                                      f"version reads {SCHEMA}. Retrain with `toolanalogy train`")
        try:
            inputs = [ModelInput(str(i["name"]), str(i["unit"]), float(i["lo"]),
                                 float(i["source"]), float(i["hi"])) for i in data["inputs"]]
            train = data["train"]
            return cls(inputs, np.asarray(train["x"], dtype=float),
                       np.asarray(train["y"], dtype=float), kind=str(data["kind"]),
                       penalty=float(data["penalty"]),
                       seed=int(data.get("seed", 0)), roles=train.get("roles"))
        except (KeyError, TypeError, ValueError) as exc:
            raise ClassificationError(f"{where} is malformed ({type(exc).__name__}: {exc}); "
                                      "retrain with `toolanalogy train`") from None


# ----------------------------------------------------------------------------- the rule
class SuccessModelRule:
    """Suitable when the predicted P(success) is at least ``threshold`` inside the support.

    The decision's ``margin`` (the ranking score) is ``p - threshold``, so candidates rank by
    predicted probability; ``probability`` and ``in_support`` are set.

    Estimates: a :class:`~toolanalogy_reasoner.classify.decision.Measured` value with a ``std``
    is averaged over (``p`` is the mean over Gaussian draws of the value). A missing feature is
    taken at the source's value and listed as unchecked. A
    :class:`~toolanalogy_reasoner.classify.decision.LowerBound` is taken at the larger of the
    bound and the source's value (as the working-range rule, a bound can show that a value is
    too large, never that it is too small), unchecked when the bound is below the source's value.

    Args:
        model: The fitted :class:`SuccessModel`.
        threshold: Probability at which a candidate is called suitable (0.5: the label's
            "succeeds on at least half of the seeds").
    """

    name = "success-model"

    def __init__(self, model: SuccessModel, *, threshold: float = 0.5) -> None:
        self.model = model
        self.threshold = float(threshold)

    def _point(self, values: Mapping[str, Estimate]) -> tuple[np.ndarray, np.ndarray,
                                                               tuple[str, ...]]:
        """The input (k,), its std (k,) and the unchecked features."""
        x, std, unchecked = [], [], []
        for inp in self.model.inputs:
            est = values.get(inp.name)
            if est is None:
                x.append(inp.source)
                std.append(0.0)
                unchecked.append(inp.name)
            elif isinstance(est, LowerBound):
                x.append(max(float(est.value), inp.source))
                std.append(0.0)
                if est.value < inp.source:
                    unchecked.append(inp.name)
            else:
                x.append(float(est.value))
                std.append(float(getattr(est, "std", 0.0) or 0.0))
        return np.array(x), np.array(std), tuple(unchecked)

    def probability(self, x: np.ndarray, std: np.ndarray | None = None) -> float:
        """P(success) at one input (k,) [feature units], averaged over Gaussian value noise
        ``std`` (k,) [feature units] when given (fixed draws, so the result is deterministic)."""
        x = np.asarray(x, dtype=float).reshape(1, -1)
        if std is None or not np.any(np.asarray(std) > 0):
            return float(self.model.predict(x)[0])
        draws = np.random.default_rng(0).standard_normal((_UNCERTAINTY_SAMPLES, x.shape[1]))
        return float(self.model.predict(x + draws * np.asarray(std)).mean())

    def decide(self, values: Mapping[str, Estimate]) -> Decision:
        """The verdict on values ``{feature: estimate}``."""
        inferred = {f: float(e.value) for f, e in values.items()}
        x, std, unchecked = self._point(values)
        inside, excess = self.model.support(x[None, :])
        # Which feature moves p most: the one whose source value would change p the most.
        # Row 0 is the point itself, row j + 1 has feature j at the source's value (one
        # predict call for all: a call costs milliseconds whatever its size).
        moved = np.repeat(x[None, :], len(x) + 1, axis=0)
        for j, inp in enumerate(self.model.inputs):
            moved[j + 1, j] = inp.source
        preds = self.model.predict(moved)
        p = float(preds[0]) if not np.any(std > 0) else self.probability(x, std)
        swaps = preds[1:] - p
        j_best = int(np.argmax(swaps)) if p < self.threshold else int(np.argmin(swaps))
        if not inside[0]:  # abstained: the feature farthest beyond its tested values decides
            j_best = int(np.argmax(excess[0]))
        deciding = self.model.inputs[j_best].name
        suitable = bool(inside[0] and p >= self.threshold)
        return Decision(suitable=suitable, inferred=inferred, violations=(),
                        unchecked=unchecked, deciding_feature=deciding,
                        margin=float(p - self.threshold),
                        explanation=self._explain(x, p, bool(inside[0]), j_best, unchecked),
                        probability=p, in_support=bool(inside[0]))

    def _explain(self, x: np.ndarray, p: float, inside: bool, j: int,
                 unchecked: Sequence[str]) -> str:
        inp = self.model.inputs[j]
        value = format_value(float(x[j]), inp.unit)
        if not inside:
            lo, hi = (format_value(float(inp.value(u)), inp.unit)
                      for u in (self.model.tested_lo[j], self.model.tested_hi[j]))
            text = (f"abstained (rejected): {inp.name} {value} lies outside the values the "
                    f"training edits tested ({lo} to {hi}); predicted success {p:.0%}, not "
                    f"trusted")
        elif p >= self.threshold:
            text = (f"suitable: predicted success {p:.0%}; the feature that lowers it most: "
                    f"{inp.name} {value} (source {format_value(inp.source, inp.unit)})")
        else:
            text = (f"rejected: predicted success {p:.0%}, mostly from {inp.name} {value} "
                    f"(source {format_value(inp.source, inp.unit)})")
        if unchecked:
            text += "; not checked (taken as the source's): " + ", ".join(unchecked)
        return text


def default_rule(model: Any) -> str:
    """The decision rule a causal model names as its default (``meta["decision"]["default"]``);
    ``"working-range"`` for model files written before the success model existed."""
    name = (model.meta.get("decision") or {}).get("default", "working-range")
    if name not in RULES:
        raise ClassificationError(f"the model file names decision rule {name!r}; known: "
                                  f"{', '.join(RULES)}. Retrain with `toolanalogy train`")
    return str(name)


def model_rule(model: Any, rule: str | None = None) -> SuccessModelRule | None:
    """The success-model rule of a causal model, or None for the working-range rule (which the
    Chamfer classifier builds from the ranges itself).

    Args:
        model: A :class:`~toolanalogy_reasoner.discovery.CausalModel`.
        rule: ``"working-range"``, ``"success-model"`` or None (the model's default,
            :func:`default_rule`).

    Raises:
        ClassificationError: An unknown rule name, or ``"success-model"`` asked of a model
            file without a success model (the message says how to make one).
    """
    name = default_rule(model) if rule is None else rule
    if name not in RULES:
        raise ClassificationError(f"unknown decision rule {name!r}; use one of "
                                  f"{', '.join(RULES)}")
    if name == "working-range":
        return None
    section = model.meta.get("success_model")
    if section is None:
        raise ClassificationError("this model file has no success model (it was trained "
                                  "before there was one, or with --active-budget 0); retrain "
                                  "with `toolanalogy train` or use the working-range rule")
    return SuccessModelRule(SuccessModel.from_json(section))


# ----------------------------------------------------------------------------- evidence
def cross_validate(model: SuccessModel, *, folds: int = 5,
                   box: Mapping[str, tuple[float, float]] | None = None,
                   seed: int = 0) -> dict[str, Any]:
    """Grouped k-fold cross-validation on a model's own training rollouts.

    Rollouts of one tool stay in one fold. Learners: ``"logistic-spline"`` (this module's
    model, with the penalty chosen on all rows, so slightly optimistic), ``"boosted-trees"``
    (``HistGradientBoostingClassifier`` calibrated by ``CalibratedClassifierCV``, sigmoid,
    3-fold), ``"random-forest"`` and, with ``box`` (``{feature: (lo, hi)}``: the working
    ranges), the working-range rule as a 0/1 prediction (its ranges come from the one-at-a-time
    edits alone, so the joint rows, :data:`JOINT_ROLES`, are out of sample for it). Scores over
    all rows and over the joint rows: log loss, Brier score, accuracy per rollout (verdict
    ``p >= 0.5``) and the expected calibration error over 10 bins.

    Returns:
        ``{"folds", "n", "n_joint", "learners": {name: {"all": scores, "joint": scores}}}``.
    """
    y = model.y
    ids = _tool_ids(model.x)
    k = min(int(folds), len(np.unique(ids)))
    joint = np.isin(np.asarray(model.roles), JOINT_ROLES)
    preds = {name: np.full(len(y), np.nan) for name in KINDS}
    for train, test in (_folds(ids, k, seed) if k >= 2 else []):
        if len(np.unique(y[train])) < 2:
            for name in preds:
                preds[name][test] = float(y[train].mean())
            continue
        for name in preds:
            fold = SuccessModel(model.inputs, model.x[train], y[train], kind=name,
                                penalty=model.penalty if name == model.kind else None,
                                seed=model.seed)
            preds[name][test] = fold.predict(model.x[test])
    if box is not None:
        inside = np.ones(len(y), dtype=bool)
        for j, inp in enumerate(model.inputs):
            if inp.name in box:
                lo, hi = box[inp.name]
                inside &= (model.x[:, j] >= lo) & (model.x[:, j] <= hi)
        preds["working-range"] = inside.astype(float)
    learners = {name: {"all": _scores(p, y), "joint": _scores(p[joint], y[joint])}
                for name, p in preds.items()}
    return {"folds": k, "n": int(len(y)), "n_joint": int(joint.sum()), "learners": learners}


def _scores(p: np.ndarray, y: np.ndarray) -> dict[str, float | None]:
    """Log loss, Brier score, accuracy per rollout (verdict p >= 0.5) and the expected
    calibration error (10 equal-width bins) of probabilities ``p`` for outcomes ``y``."""
    ok = ~np.isnan(p)
    p, y = p[ok], y[ok]
    if len(y) == 0:
        return {"n": 0, "log_loss": None, "brier": None, "accuracy": None, "ece": None}
    q = p
    bins = np.minimum((p * 10).astype(int), 9)
    ece = sum(abs(p[bins == b].mean() - y[bins == b].mean()) * np.mean(bins == b)
              for b in range(10) if np.any(bins == b))
    return {"n": int(len(y)), "log_loss": _log_loss(q, y),
            "brier": float(np.mean((p - y) ** 2)),
            "accuracy": float(np.mean((p >= 0.5) == (y == 1))),
            "ece": float(ece) if math.isfinite(ece) else None}
