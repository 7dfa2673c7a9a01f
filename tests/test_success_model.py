"""Tests for classify/success_model.py: calibration on synthetic rollouts, the support test,
the decision rule and the model-file section (no physics)."""

from __future__ import annotations

import numpy as np
import pytest

from toolanalogy_reasoner.classify.decision import LowerBound, Measured
from toolanalogy_reasoner.classify.success_model import (
    ModelInput,
    SuccessModel,
    SuccessModelRule,
    cross_validate,
    default_rule,
    model_rule,
)
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord
from toolanalogy_reasoner.errors import ClassificationError

INPUTS = (ModelInput("length", "m", 0.1, 0.4, 0.8), ModelInput("mass", "kg", 0.05, 0.3, 6.0))


def _truth(u: np.ndarray) -> np.ndarray:
    """P(success) on slider coordinates (n, 2): long enough and not too heavy, with a shift
    of the mass limit with length (an interaction a box cannot hold)."""
    logit = 6.0 * (u[:, 0] + 0.4) - 8.0 * (u[:, 1] - 0.2 - 0.3 * u[:, 0])
    return 1.0 / (1.0 + np.exp(-np.clip(logit, -30, 30)))


def _values(u: np.ndarray) -> np.ndarray:
    return np.column_stack([inp.value(u[:, j]) for j, inp in enumerate(INPUTS)])


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, (600, 2))
    y = (rng.random(600) < _truth(u)).astype(float)
    return SuccessModel(INPUTS, _values(u), y, roles=["active"] * 600), rng


def test_the_probabilities_are_calibrated_on_fresh_synthetic_rollouts(synthetic):
    model, rng = synthetic
    u = rng.uniform(-1, 1, (4000, 2))
    p = model.predict(_values(u))
    y = rng.random(4000) < _truth(u)
    assert np.mean(np.abs(p - _truth(u))) < 0.05
    # Reliability: the observed frequency per probability bin. With 600 rollouts of this steep
    # boundary the middle bins run 6-8 points low; 10 points is the bound.
    for lo in np.arange(0.0, 1.0, 0.2):
        in_bin = (p >= lo) & (p < lo + 0.2)
        if in_bin.sum() > 100:
            assert abs(y[in_bin].mean() - p[in_bin].mean()) < 0.10


def test_a_constant_model_is_flagged_as_worse_by_cross_validation(synthetic):
    model, _rng = synthetic
    cv = cross_validate(model)
    ours = cv["learners"]["logistic-spline"]["all"]
    base_rate = model.y.mean()
    constant_loss = -(base_rate * np.log(base_rate) + (1 - base_rate) * np.log(1 - base_rate))
    assert ours["log_loss"] < constant_loss - 0.2 and ours["ece"] < 0.08
    assert cv["learners"]["boosted-trees"]["all"]["n"] == len(model.y)


def test_values_beyond_what_any_rollout_tested_are_outside_the_support():
    rng = np.random.default_rng(1)
    u = np.column_stack([rng.uniform(-1, 0, 300), rng.uniform(-1, 0, 300)])  # one quadrant
    model = SuccessModel(INPUTS, _values(u), (rng.random(300) < _truth(u)).astype(float))
    inside, excess = model.support(_values(np.array([[-0.5, -0.5], [0.8, 0.8], [1.4, -0.5],
                                                    [-0.9, -0.1]])))
    assert inside.tolist() == [True, False, False, True]
    assert excess[0].tolist() == [0.0, 0.0] and excess[3].tolist() == [0.0, 0.0]
    assert excess[1] == pytest.approx([0.8 - u[:, 0].max(), 0.8 - u[:, 1].max()], abs=1e-9)
    assert excess[2, 1] == 0.0 and excess[2, 0] >= 1.4 - 1e-9
    rule = SuccessModelRule(model)
    far = rule.decide({"length": Measured(float(INPUTS[0].value(0.8))),
                       "mass": Measured(float(INPUTS[1].value(0.8)))})
    assert not far.suitable and far.in_support is False and "abstained" in far.explanation
    assert far.deciding_feature in far.explanation


def test_the_rule_ranks_by_probability_and_names_the_feature(synthetic):
    model, _rng = synthetic
    rule = SuccessModelRule(model)
    good = rule.decide({"length": Measured(0.45), "mass": Measured(0.3)})
    heavy = rule.decide({"length": Measured(0.45), "mass": Measured(5.5)})
    assert good.suitable and not heavy.suitable
    assert good.margin == pytest.approx(good.probability - 0.5)
    assert heavy.deciding_feature == "mass" and "mass" in heavy.explanation
    # A lower bound can show too heavy, never too light: below the source it is unchecked.
    bound = rule.decide({"length": Measured(0.45), "mass": LowerBound(0.0)})
    assert bound.suitable and bound.unchecked == ("mass",)
    assert not rule.decide({"length": Measured(0.45), "mass": LowerBound(5.5)}).suitable


def test_a_value_uncertainty_is_averaged_over(synthetic):
    model, _rng = synthetic
    rule = SuccessModelRule(model)
    edge = float(INPUTS[0].value(-0.4))  # the length where p crosses 1/2 at the source mass
    sharp = rule.decide({"length": Measured(0.75), "mass": Measured(0.3)}).probability
    blurred = rule.decide({"length": Measured(0.75, std=0.3), "mass": Measured(0.3)})
    assert blurred.probability < sharp  # part of the spread falls below the edge
    assert edge < 0.75


def test_the_model_file_section_round_trips_and_names_the_default(synthetic):
    model, _rng = synthetic
    again = SuccessModel.from_json(model.to_json())
    x = _values(np.array([[0.1, 0.1], [-0.9, 0.9]]))
    assert np.allclose(again.predict(x), model.predict(x))
    base = CausalModel("pull", "hockey_stick", "offline",
                       (FeatureRecord("length", "geometric", "m", True, 1.0, 0.001, (0.3, 0.8)),))
    assert default_rule(base) == "working-range" and model_rule(base) is None  # an old file
    with pytest.raises(ClassificationError, match="no success model"):
        model_rule(base, "success-model")
    new = CausalModel("pull", "hockey_stick", "offline", base.features,
                      {"success_model": model.to_json(), "decision": {"default":
                                                                      "success-model"}})
    assert isinstance(model_rule(new), SuccessModelRule)
    with pytest.raises(ClassificationError, match="schema"):
        SuccessModel.from_json({**model.to_json(), "schema": 99})


def test_a_random_forest_learns_the_boundary_and_survives_its_model_file(synthetic):
    """The alternative learner (``kind="random-forest"``): its verdicts agree with the truth
    away from the boundary, the model file rebuilds the same predictions, and cross-validation
    scores it beside the default."""
    model, rng = synthetic
    forest = SuccessModel(INPUTS, model.x, model.y, kind="random-forest")
    u = rng.uniform(-1, 1, (2000, 2))
    truth = _truth(u)
    clear = np.abs(truth - 0.5) > 0.3
    p = forest.predict(_values(u))
    assert np.mean((p[clear] >= 0.5) == (truth[clear] >= 0.5)) > 0.95
    again = SuccessModel.from_json(forest.to_json())
    assert again.kind == "random-forest"
    np.testing.assert_array_equal(again.predict(_values(u)), p)
    cv = cross_validate(forest)
    assert cv["learners"]["random-forest"]["all"]["n"] == len(model.y)


def test_an_unknown_learner_is_refused_before_anything_is_simulated():
    from toolanalogy_reasoner.errors import PipelineError
    from toolanalogy_reasoner.pipeline import train

    with pytest.raises(PipelineError, match="learner 'svm'.*random-forest"):
        train("pull", learner="svm", rollout_fn=lambda *a, **k: 1 / 0)


def test_the_train_command_offers_every_learner():
    from toolanalogy_reasoner.classify.success_model import KINDS
    from toolanalogy_reasoner.cli import build_parser

    args = build_parser().parse_args(["train", "--task", "pull", "--out", "m.json"])
    assert args.learner == KINDS[0]
    for kind in KINDS:
        assert build_parser().parse_args(["train", "--task", "pull", "--out", "m.json",
                                          "--learner", kind]).learner == kind
