"""Tests for discovery/ (stats.py, ranges.py, model_file.py, plot.py).

Outcomes are synthetic Bernoulli draws from seeded Generators, with known success
probabilities per edit value, so the right answers are known: a feature whose success
probability falls from 0.95 to 0.05 across its range is causal; one whose probability is the
same everywhere is not.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolanalogy_reasoner.discovery import (
    CausalModel,
    DiscoveryError,
    FeatureRecord,
    ModelFileError,
    ModelTaskMismatchError,
    SuccessCurve,
    causal_test,
    discover,
    feature_record,
    joint_grid,
    plot_sensitivity,
    read_model,
    working_range,
    write_model,
)
from toolanalogy_reasoner.errors import ReasonerError

SEEDS = 10
VALUES = np.linspace(0.10, 0.80, 10)  # [m] a shaft length sweep
SOURCE = 0.42


def _curve(name: str, probs: np.ndarray, seed: int, *, source_p: float = 0.95,
           unit: str = "m", kind: str = "geometric") -> SuccessCurve:
    rng = np.random.default_rng(seed)
    outcomes = (rng.random((len(probs), SEEDS)) < probs[:, None]).astype(float)
    source = (rng.random(SEEDS) < source_p).astype(float)
    return SuccessCurve(name, VALUES, outcomes, SOURCE, source_outcomes=source, unit=unit,
                        kind=kind, sliders=np.linspace(-1, 1, len(probs)))


def _causal_curve(seed: int = 0) -> SuccessCurve:
    # Too short to reach behind the puck below ~0.3 m: success collapses.
    probs = np.where(VALUES < 0.3, 0.05, 0.95)
    return _curve("shaft_length", probs, seed)


def _null_curve(seed: int = 1) -> SuccessCurve:
    return _curve("blade_width", np.full(len(VALUES), 0.8), seed, source_p=0.8)


# ----------------------------------------------------------------------------- the test
def test_a_feature_with_a_real_effect_is_significant_and_causal():
    result = causal_test(_causal_curve(), rng=np.random.default_rng(10))
    assert result.p_value < 0.05
    assert result.effect >= 0.7 and result.max_drop == result.effect
    assert result.causal
    assert "permutation" in result.test


def test_a_feature_without_an_effect_is_not_significant():
    result = causal_test(_null_curve(), rng=np.random.default_rng(11))
    assert result.p_value > 0.05
    assert not result.causal


@pytest.mark.parametrize("seed", range(5))
def test_the_verdicts_hold_over_independent_draws(seed):
    assert causal_test(_causal_curve(100 + seed), rng=np.random.default_rng(seed)).causal
    assert not causal_test(_null_curve(200 + seed), rng=np.random.default_rng(seed)).causal


def test_the_test_is_deterministic_for_a_seeded_generator():
    a = causal_test(_causal_curve(), rng=np.random.default_rng(3))
    b = causal_test(_causal_curve(), rng=np.random.default_rng(3))
    assert a == b


def test_hard_seeds_alone_do_not_make_a_feature_causal():
    # Seeds 0-4 always fail and 5-9 always succeed, whatever the edit: a seed effect, not a
    # feature effect. Permuting within seeds keeps it; the statistic is exactly zero.
    outcomes = np.tile((np.arange(SEEDS) >= 5).astype(float), (len(VALUES), 1))
    curve = SuccessCurve("blade_width", VALUES, outcomes, SOURCE)
    result = causal_test(curve, rng=np.random.default_rng(4))
    assert result.statistic == 0.0 and result.p_value == 1.0 and not result.causal


def test_one_stray_failure_is_below_the_noise_floor():
    outcomes = np.ones((len(VALUES), SEEDS))
    outcomes[3, 7] = 0.0
    curve = SuccessCurve("blade_width", VALUES, outcomes, SOURCE, source_outcomes=np.ones(SEEDS))
    result = causal_test(curve, rng=np.random.default_rng(5))
    assert result.effect == pytest.approx(0.1)
    assert result.effect < result.noise_floor
    assert not result.causal


def test_missing_outcomes_are_left_out():
    curve = _causal_curve()
    outcomes = curve.outcomes.copy()
    outcomes[0, :] = np.nan  # an edit the editor refused
    outcomes[5, 2] = np.nan  # one crashed rollout
    damaged = SuccessCurve("shaft_length", VALUES, outcomes, SOURCE,
                           source_outcomes=curve.source_outcomes)
    assert damaged.counts[0] == 0 and damaged.counts[5] == SEEDS - 1
    assert np.isnan(damaged.rates[0])
    result = causal_test(damaged, rng=np.random.default_rng(6))
    assert result.causal and np.isfinite(result.p_value)


def test_discover_corrects_for_the_number_of_features():
    curves = [_causal_curve(), _null_curve(), _curve("mass", np.linspace(0.95, 0.0, 10), 7)]
    holm = discover(curves, rng=np.random.default_rng(8))
    assert [t.causal for t in holm.values()] == [True, False, True]
    assert sorted(t.alpha for t in holm.values()) == pytest.approx([0.05 / 3, 0.025, 0.05])
    bonf = discover(curves, rng=np.random.default_rng(8), correction="bonferroni")
    assert all(t.alpha == pytest.approx(0.05 / 3) for t in bonf.values())
    none = discover(curves, rng=np.random.default_rng(8), correction="none")
    assert all(t.alpha == 0.05 for t in none.values())
    with pytest.raises(DiscoveryError, match="holm, bonferroni, none"):
        discover(curves, rng=np.random.default_rng(8), correction="fdr")


def test_bad_curves_and_generators_fail_clearly():
    with pytest.raises(DiscoveryError, match=r"shape \(values, seeds\)"):
        SuccessCurve("x", VALUES, np.ones((3, SEEDS)), SOURCE)
    with pytest.raises(DiscoveryError, match="0, 1 or NaN"):
        SuccessCurve("x", VALUES, np.full((len(VALUES), SEEDS), 0.5), SOURCE)
    with pytest.raises(DiscoveryError, match="same seeds"):
        SuccessCurve("x", VALUES, np.ones((len(VALUES), SEEDS)), SOURCE,
                     source_outcomes=np.ones(3))
    with pytest.raises(DiscoveryError, match="default_rng"):
        causal_test(_null_curve(), rng=0)  # type: ignore[arg-type]
    assert issubclass(DiscoveryError, ReasonerError)


# ----------------------------------------------------------------------------- ranges
def test_the_working_range_contains_the_source_value_and_ends_at_working_tools():
    curve = _causal_curve()
    wr = working_range(curve)
    assert wr is not None and wr.contains(SOURCE)
    rates = dict(zip(curve.values, curve.rates, strict=True))
    assert rates[wr.lo] >= 0.5 and rates[wr.hi] >= 0.5
    below = [v for v in curve.values if v < wr.lo]
    assert below and rates[max(below)] < 0.5  # the next value down failed
    assert wr.high_open and not wr.low_open
    assert wr.boundary_tools["low"]["value"] == wr.lo
    assert wr.boundary_tools["low"]["slider"] == pytest.approx(
        curve.sliders[list(curve.values).index(wr.lo)])


def test_the_working_range_does_not_jump_over_a_failing_value():
    outcomes = np.ones((len(VALUES), SEEDS))
    outcomes[6] = 0.0  # value 0.567 fails; 0.644 and above work again
    curve = SuccessCurve("shaft_length", VALUES, outcomes, SOURCE, source_outcomes=np.ones(SEEDS))
    wr = working_range(curve)
    assert wr.hi == pytest.approx(VALUES[5]) and not wr.high_open


def test_no_working_range_when_the_source_fails():
    outcomes = np.ones((len(VALUES), SEEDS))
    curve = SuccessCurve("x", VALUES, outcomes, SOURCE, source_outcomes=np.zeros(SEEDS))
    assert working_range(curve) is None


def test_the_joint_grid_is_whole_under_the_cap():
    grid = joint_grid(["a", "b"], [[-1, 0, 1], [-0.5, 0, 0.5]], rng=np.random.default_rng(0))
    assert len(grid) == 9 and not grid.sampled
    np.testing.assert_array_equal(grid.sliders[0], [0.0, 0.0])
    assert len({tuple(r) for r in grid.sliders}) == 9


def test_the_joint_grid_is_sampled_evenly_over_the_cap():
    grid = joint_grid(["a", "b", "c"], 10, cap=256, rng=np.random.default_rng(1))
    assert grid.sampled and grid.full_size == 1000 and len(grid) == 256
    np.testing.assert_array_equal(grid.sliders[0], [0.0, 0.0, 0.0])  # the source first
    assert len({tuple(r) for r in grid.sliders}) == 256
    levels = np.linspace(-1, 1, 10)
    for j in range(3):
        counts = np.array([np.sum(np.isclose(grid.sliders[1:, j], lv)) for lv in levels])
        assert counts.min() >= 22 and counts.max() <= 30  # 255 / 10 each, give or take
    again = joint_grid(["a", "b", "c"], 10, cap=256, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(grid.sliders, again.sliders)


# ----------------------------------------------------------------------------- model.json
def _model() -> CausalModel:
    c1, c2 = _causal_curve(), _null_curve()
    tests = discover([c1, c2], rng=np.random.default_rng(9))
    return CausalModel("pull", "hockey_stick", "offline",
                       (feature_record(c1, tests[c1.feature], working_range(c1)),
                        feature_record(c2, tests[c2.feature], working_range(c2))),
                       meta={"alpha": 0.05, "seeds": SEEDS})


def test_model_json_round_trips(tmp_path):
    model = _model()
    path = write_model(model, tmp_path / "model.json")
    data = json.loads(path.read_text())
    assert {"task", "source_tool", "suggester", "features"} <= set(data)
    for feat in data["features"]:
        assert {"name", "kind", "unit", "causal", "effect", "p_value", "working_range",
                "boundary_tools"} <= set(feat)
    assert data["features"][1]["working_range"] is None  # not causal
    back = read_model(path, task="pull")
    assert back == model
    assert back.working_ranges() == {"shaft_length": model.features[0].working_range}


def test_a_model_for_another_task_is_refused_by_name(tmp_path):
    path = write_model(_model(), tmp_path / "model.json")
    with pytest.raises(ModelTaskMismatchError, match="task 'pull', not 'scoop'") as info:
        read_model(path, task="scoop")
    assert "toolanalogy train --task scoop" in str(info.value)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.pop("task"), "lacks the field"),
    (lambda d: d["features"][0].update(kind="magic"), "kind must be one of"),
    (lambda d: d["features"][0].update(p_value=1.5), r"p_value must be in \[0, 1\]"),
    (lambda d: d["features"][0].update(working_range=[0.7, 0.3]), "lo > hi"),
    (lambda d: d["features"][0].update(causal="yes"), "causal must be true or false"),
    (lambda d: d.update(schema_version=99), "schema_version"),
])
def test_malformed_model_files_name_the_field(tmp_path, edit, message):
    data = _model().to_json()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match=message):
        read_model(path)


def test_unreadable_model_files_fail_clearly(tmp_path):
    with pytest.raises(ModelFileError, match="toolanalogy train --task pull"):
        read_model(tmp_path / "missing.json", task="pull")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        read_model(tmp_path / "broken.json")


def test_records_keep_unknown_fields():
    rec = FeatureRecord("mass", "physical", "kg", True, 0.8, 0.001, (0.05, 2.0),
                        extra={"source_value": 0.33})
    model = CausalModel("pull", "hockey_stick", "offline", (rec,))
    assert CausalModel.from_json(model.to_json()).features[0].extra == {"source_value": 0.33}


# ----------------------------------------------------------------------------- plot
def test_the_sensitivity_plot_is_written(tmp_path):
    curves = [_causal_curve(), _null_curve(),
              _curve("blade_shaft_angle", np.full(10, 0.9), 3, unit="rad")]
    tests = discover(curves, rng=np.random.default_rng(12))
    ranges = {c.feature: working_range(c) for c in curves}
    out = plot_sensitivity(curves, tmp_path / "sensitivity.png", tests=tests, ranges=ranges,
                           title="pull")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with pytest.raises(DiscoveryError, match="nothing to plot"):
        plot_sensitivity([], tmp_path / "empty.png")
