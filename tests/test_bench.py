"""Tests for bench.py (and the ``toolanalogy bench`` command).

Fast tests check the metric, the seed-disagreement ceiling, the ablation's decision rule and
the report on hand-made inputs. One slow test runs ``toolanalogy bench --quick`` for real on
the reaching task and checks the shape and sanity of what it writes.

Why one task in the slow test: a cold ``--quick`` run of one task simulates about 150 rollouts
(ground truth, training, generated objects) and observes about 20 objects, 2-3 minutes on 2
cores; all three tasks would take three times that. Reaching is the task whose simulated ground
truth has suitable and unsuitable objects at the time of writing, and it also exercises a
"not run" row that does not depend on the machine (MAGIC has no keypoints to transfer there).
"""

from __future__ import annotations

import json
import math
import os
import pathlib

import numpy as np
import pytest

import toolanalogy_envs as te
from toolanalogy_reasoner import bench
from toolanalogy_reasoner.bench import (
    PAPER_TABLE,
    BenchConfig,
    BenchError,
    ablation_accuracy,
    quick_config,
    seed_disagreement,
    top_n_accuracy,
)
from toolanalogy_reasoner.benchmark import ablation, ours, report
from toolanalogy_reasoner.cli import main
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord


# ----------------------------------------------------------------------------- metric
def test_top_n_accuracy_counts_the_suitable_objects_among_the_first_n():
    assert top_n_accuracy(["a", "b", "c", "d"], ["a", "b"]) == 1.0
    assert top_n_accuracy(["a", "c", "b", "d"], ["a", "b"]) == 0.5
    assert top_n_accuracy(["c", "d", "a", "b"], ["a", "b"]) == 0.0
    assert top_n_accuracy(["b", "x", "y"], ["b", "x", "z"]) == pytest.approx(2 / 3)


def test_top_n_accuracy_is_undefined_without_suitable_objects():
    with pytest.raises(BenchError, match="undefined"):
        top_n_accuracy(["a", "b"], [])


def test_the_spread_over_seeds_is_the_population_std_as_in_the_paper():
    # The paper's pull row for Ours, 90 +- 20 %, is eight seeds at 100 % and two at 50 %.
    mean, std = bench.mean_std([1.0] * 8 + [0.5] * 2)
    assert (mean, std) == (pytest.approx(0.9), pytest.approx(0.2))


def test_seed_disagreement_is_the_mean_share_of_seed_pairs_that_differ():
    same = np.array([[1, 1, 1], [0, 0, 0]])
    assert seed_disagreement(same) == 0.0
    # One object with outcomes 1, 1, 0: two of its three pairs differ.
    assert seed_disagreement(np.array([[1, 1, 0]])) == pytest.approx(2 / 3)
    assert seed_disagreement(np.array([[1, 0], [1, 1]])) == pytest.approx(0.5)
    with pytest.raises(BenchError, match="2 seeds"):
        seed_disagreement(np.array([[1], [0]]))


# ----------------------------------------------------------------------------- ablation rule
def _model() -> CausalModel:
    length = FeatureRecord("length", "geometric", "m", True, effect=1.0, p_value=0.001,
                           working_range=(0.3, 0.8))
    angle = FeatureRecord("angle", "geometric", "rad", True, effect=0.6, p_value=0.001,
                          working_range=(1.0, 2.0))
    mass = FeatureRecord("mass", "physical", "kg", True, effect=0.6, p_value=0.01,
                         working_range=(0.0, 0.5))
    width = FeatureRecord("width", "geometric", "m", False, effect=0.0, p_value=1.0)
    return CausalModel("pull", "hockey_stick", "offline", (length, angle, mass, width))


def _report(length, angle, mass, lower_bound=False):
    return {"inferred": {"length": length, "angle": angle, "mass": mass},
            "mass": {"kg": mass, "lower_bound": lower_bound}}


def test_ablation_checks_the_most_influential_causal_features_first():
    reports = [_report(0.5, 1.5, 0.3), _report(0.1, 1.5, 0.3), _report(0.5, 0.2, 0.3),
               _report(0.5, 1.5, 0.9)]
    labels = [True, False, False, False]
    curve = ablation_accuracy(reports, labels, _model())
    assert [c["features"] for c in curve] == [[], ["length"], ["length", "angle"],
                                              ["length", "angle", "mass"]]
    # Nothing checked: everything predicted suitable, accuracy = share of suitable labels.
    assert curve[0]["accuracy"] == 0.25 and curve[0]["predicted_suitable"] == 4
    assert [c["accuracy"] for c in curve] == [0.25, 0.5, 0.75, 1.0]
    assert all(c["n"] == 4 for c in curve)


def test_a_mass_lower_bound_is_checked_like_an_estimate_as_the_selector_does():
    reports = [_report(0.5, 1.5, 0.2, lower_bound=True), _report(0.5, 1.5, 0.9, True)]
    curve = ablation_accuracy(reports, [True, True], _model())
    assert curve[2]["accuracy"] == 1.0  # length and angle only
    assert curve[3]["accuracy"] == 0.5  # a lower bound above the range rejects


def _model_with_mass_floor() -> CausalModel:
    model = _model()
    length, angle, mass, width = model.features
    heavy = FeatureRecord("mass", "physical", "kg", True, effect=0.6, p_value=0.01,
                          working_range=(0.3, 0.5))
    return CausalModel("pull", "hockey_stick", "offline", (length, angle, heavy, width))


def test_features_the_classifier_left_unchecked_are_skipped_not_counted():
    # The Selector's own list: mass was not checked, so 0.9 kg cannot reject the object.
    told = {**_report(0.5, 1.5, 0.9), "unchecked": ["mass"]}
    # Its rule without a list: a lower bound under the range's low end proves nothing ...
    floor = _report(0.5, 1.5, 0.1, lower_bound=True)
    # ... while a measured 0.1 kg is an estimate, below the range, and rejects.
    measured = _report(0.5, 1.5, 0.1)
    curve = ablation_accuracy([told, floor, measured], [True, True, False],
                              _model_with_mass_floor())
    last = curve[-1]
    assert last["features"] == ["length", "angle", "mass"]
    assert last["predicted_suitable"] == 2 and last["accuracy"] == 1.0
    assert last["n_unchecked"] == 2
    assert curve[2]["n_unchecked"] == 0  # mass not among the first two features


def test_an_empty_ablation_has_no_accuracy_rather_than_nan():
    curve = ablation_accuracy([], [], _model())
    assert all(c["accuracy"] is None and c["stderr"] is None and c["n"] == 0 for c in curve)


def _objects():
    # Two objects Ours observed (one misjudged by the fit), two checked with measured values.
    def obj(length, outcomes, inferred=None):
        o = {"measured": {"length": length, "angle": 1.5, "mass": 0.3}, "outcomes": outcomes,
             "label": float(np.mean(outcomes)) >= 0.5, "observed": inferred is not None}
        if inferred is not None:
            o.update(inferred={"length": inferred, "angle": 1.5, "mass": 0.3}, unchecked=[],
                     mass={"kg": 0.3, "lower_bound": False})
        return o

    return [obj(0.5, [1, 1], inferred=0.5), obj(0.1, [0, 0], inferred=0.5),
            obj(0.6, [1, 0]), obj(0.2, [0, 0])]


def test_the_ablation_summary_separates_inferred_and_measured_values():
    summary = ablation.ablation_summary(_objects(), _model())
    assert summary["n_classified"] == 2
    assert summary["suitable_share"] == 0.5 and summary["observed_suitable_share"] == 0.5
    assert summary["success_share"] == pytest.approx(3 / 8)
    # One of four objects has seeds that disagree (1, 0): whatever the verdict, it agrees with
    # one of its two rollouts, so the best possible accuracy is (1 + 1 + 0.5 + 1) / 4.
    assert summary["ceiling"] == pytest.approx(0.875) and summary["ceiling_observed"] == 1.0
    assert summary["seed_agreement"] == pytest.approx(0.75)  # the paper's line: 1 - d
    assert summary["seed_disagreement"] == pytest.approx(0.25)
    inferred = {c["k"]: c["accuracy"] for c in summary["accuracy_by_k"]}
    measured = {c["k"]: c["accuracy"] for c in summary["accuracy_by_k_measured"]}
    same = {c["k"]: c["accuracy"] for c in summary["accuracy_by_k_measured_observed"]}
    assert inferred[1] == 0.5  # the fit put the short stick's length inside the range
    assert same[1] == 1.0  # its measured length is outside: the gap is perception's
    # Nothing checked: every rollout success counts, 3 of 8. With length: the (1, 0) object
    # is called suitable and scores 0.5, the others are right.
    assert measured[0] == pytest.approx(3 / 8) and measured[1] == pytest.approx(0.875)
    assert measured[1] <= summary["ceiling"]
    assert all(c["n"] == 4 for c in summary["accuracy_by_k_measured"])


def test_objects_ours_could_not_observe_count_as_rejections_from_pixels():
    """Table 1 rejects a candidate the camera could not see; the ablation's from-pixels
    accuracy counts it the same way: a not-observed object scores its rollouts' failures."""
    objects = _objects()
    unseen = {**objects[2], "observed": True, "suitable": None, "inferred": None,
              "error": "not observed (rejected): the object is not visible"}  # outcomes (1, 0)
    failing = {**objects[3], "observed": True, "suitable": None, "inferred": None,
               "error": "not observed (rejected)"}  # outcomes (0, 0)
    summary = ablation.ablation_summary([objects[0], objects[1], unseen, failing], _model())
    seen_only = ablation.ablation_summary(objects[:2], _model())
    inferred = summary["rules_inferred"]["working-range"]
    before = seen_only["rules_inferred"]["working-range"]
    assert summary["n_classified"] == 2 and inferred["not_observed"] == 2
    assert inferred["n"] == 4 and before["n"] == 2
    # The two observed objects score as before; the unseen ones 0.5 and 1.0 as rejections.
    assert inferred["accuracy"] == pytest.approx((2 * before["accuracy"] + 0.5 + 1.0) / 4)
    assert ablation.results_entry(summary)["inferred"] == inferred["accuracy"]


def _heavy_needs_length(length: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Synthetic truth: suitable when longer than 0.3 m [m] and lighter than 1.5 kg/m times the
    length less 0.15 kg [kg] (0.3 kg at 0.3 m), a joint boundary no box of ranges follows."""
    return (length > 0.3) & (mass < 1.5 * length - 0.15)


def _learned_model() -> CausalModel:
    """:func:`_model` (working ranges length 0.3-0.8 m, mass 0-0.5 kg: what one-at-a-time
    edits at the source's 0.3 kg find) with a success model trained on rollouts of
    :func:`_heavy_needs_length`: 40 one-at-a-time rows, then 200 joint ones (100 of a
    space-filling design, 100 active samples). The penalty is the one grouped
    cross-validation picks on these rows (0.1), passed to skip its 18 fits."""
    from toolanalogy_reasoner.classify.success_model import ModelInput, SuccessModel

    rng = np.random.default_rng(4)
    inputs = [ModelInput("length", "m", 0.1, 0.4, 0.8),
              ModelInput("angle", "rad", 0.5, 1.5, 2.5),
              ModelInput("mass", "kg", 0.05, 0.3, 1.0)]
    axis = np.repeat(np.array([[v, 1.5, 0.3] for v in np.linspace(0.1, 0.8, 8)]), 5, axis=0)
    joint = np.column_stack([rng.uniform(0.1, 0.8, 200), rng.uniform(0.5, 2.5, 200),
                             rng.uniform(0.05, 1.0, 200)])
    x = np.vstack([axis, joint])
    y = _heavy_needs_length(x[:, 0], x[:, 2]).astype(float)
    learned = SuccessModel(inputs, x, y, penalty=0.1,
                           roles=["sweep"] * len(axis) + ["space"] * 100 + ["active"] * 100)
    base = _model()
    return CausalModel(base.task, base.source_tool, base.suggester, base.features,
                       {"success_model": learned.to_json(),
                        "decision": {"default": "success-model"}})


def test_each_rule_is_scored_and_the_results_entry_is_the_default_rules():
    model = _learned_model()
    rng = np.random.default_rng(5)
    length, mass = rng.uniform(0.1, 0.8, 60), rng.uniform(0.05, 1.0, 60)
    truth = _heavy_needs_length(length, mass)
    objects = [{"measured": {"length": float(le), "angle": 1.5, "mass": float(m)},
                "outcomes": [float(ok)] * 2, "label": bool(ok), "observed": False}
               for le, m, ok in zip(length, mass, truth, strict=True)]
    summary = ablation.ablation_summary(objects, model)
    rules = summary["rules"]
    assert rules["default"] == "success-model"
    # The box rule's accuracy, counted here from its ranges: it misses the joint boundary.
    box = (length >= 0.3) & (length <= 0.8) & (mass <= 0.5)
    assert rules["working-range"]["accuracy"] == pytest.approx(np.mean(box == truth))
    assert rules["working-range"]["accuracy"] < 0.9
    assert rules["success-model"]["accuracy"] >= 0.9
    entry = ablation.results_entry(summary)
    assert entry["rule"] == "success-model"
    assert entry["measured"] == rules["success-model"]["accuracy"]
    assert entry["ceiling"] == 1.0 and entry["inferred"] is None  # nothing observed
    curve = summary["learning_curve"]
    assert [c["rollouts"] for c in curve] == sorted(c["rollouts"] for c in curve)
    assert curve[0]["rollouts"] == 40 and curve[-1]["rollouts"] == 240
    assert curve[0]["joint_rollouts"] == 0 and curve[-1]["joint_rollouts"] == 200
    # One checkpoint sits right after the space-filling design's rows.
    assert [c["rollouts"] for c in curve if c["space_design_end"]] == [140]
    # With the length-axis rows only, no rollout tested another mass than the source's:
    # objects of other masses lie outside the support, and the rule abstains.
    assert curve[0]["abstained"] > curve[-1]["abstained"]
    # The last point is the model in the file, refitted from its own rows.
    assert curve[-1]["accuracy"] == pytest.approx(rules["success-model"]["accuracy"])


def test_the_rollout_ceiling_bounds_any_one_verdict_per_object():
    from toolanalogy_reasoner.bench import rollout_ceiling

    outcomes = np.array([[1, 1, 0], [0, 0, 0], [1, 0, 1], [0, 1, 0]])
    best = rollout_ceiling(outcomes)
    assert best == pytest.approx((2 / 3 + 1 + 2 / 3 + 2 / 3) / 4)
    rng = np.random.default_rng(0)
    rates = outcomes.mean(axis=1)
    for _ in range(20):  # no verdicts do better
        verdict = rng.integers(0, 2, size=4).astype(bool)
        assert np.mean(np.where(verdict, rates, 1 - rates)) <= best + 1e-12
    # With two seeds it is 1 - d / 2, d the share of objects whose seeds disagree.
    two = np.array([[1, 0], [1, 1], [0, 0], [0, 1]])
    assert rollout_ceiling(two) == pytest.approx(1 - seed_disagreement(two) / 2)


def test_generated_objects_are_drawn_once_and_replayed_from_the_cache(tmp_path):
    from toolanalogy_envs import make_tool
    from toolanalogy_reasoner.editing import features_for

    source = make_tool("hockey_stick")
    table = features_for(source)
    length = FeatureRecord("shaft_length", "geometric", "m", True, effect=1.0, p_value=0.001,
                           working_range=(0.3, 0.5),
                           boundary_tools={"low": {"slider": -0.4}, "high": {"slider": 0.5}})
    blade = FeatureRecord("blade_width", "geometric", "m", False, effect=0.0, p_value=1.0)
    model = CausalModel("pull", "hockey_stick", "offline", (length, blade))
    config = BenchConfig(tasks=("pull",), store=str(tmp_path / "sweeps.sqlite"))
    names = ["shaft_length", "blade_width"]
    tools, draws, _refused, cached = ablation.generated_objects("pull", model, table, names,
                                                              source, 4, config)
    assert not cached and len(tools) == 4 and len({t.content_hash for t in tools}) == 4
    # Even draws keep the causal slider inside its working range, odd ones put it outside.
    inside = [-0.4 <= d["shaft_length"] <= 0.5 for d in draws]
    assert inside == [True, False, True, False]
    again, draws2, _r, cached = ablation.generated_objects("pull", model, table, names, source,
                                                         3, config)
    assert cached and draws2 == draws[:3]
    assert [t.content_hash for t in again] == [t.content_hash for t in tools[:3]]
    assert list((tmp_path / "ablation_draws").glob("pull-*.json"))


def test_the_rule_with_every_feature_is_compared_with_the_selectors_verdict():
    reports = [{**_report(0.5, 1.5, 0.3), "suitable": True},
               {**_report(0.1, 1.5, 0.3), "suitable": True}]  # e.g. a VLM overruled the fit
    curve = ablation_accuracy(reports, [True, False], _model())
    assert curve[-1]["agrees_with_selector"] == 1
    assert "agrees_with_selector" not in curve[0]


# ----------------------------------------------------------------------------- config, report
def test_config_refuses_unknown_tasks_methods_and_bad_counts():
    with pytest.raises(BenchError, match="unknown task"):
        BenchConfig(tasks=("push",))
    with pytest.raises(BenchError, match="unknown method"):
        BenchConfig(methods=("ours", "clip"))
    with pytest.raises(BenchError, match="generated_seeds"):
        BenchConfig(generated_seeds=1)
    assert BenchConfig(tasks=("ToolReach-v0",)).tasks == ("reach",)
    with pytest.raises(BenchError, match="executor must be"):
        BenchConfig(executor="dask")
    with pytest.raises(BenchError, match="needs executor='ray'"):
        BenchConfig(ray_address="auto")
    with pytest.raises(BenchError, match="classifier must be"):
        BenchConfig(classifier="gradient")
    with pytest.raises(BenchError, match="unknown object set 'zoo'.*heldout"):
        BenchConfig(object_set="zoo")
    from toolanalogy_reasoner.cli import OBJECT_SET_NAMES
    from toolanalogy_reasoner.ground_truth import OBJECT_SETS

    assert OBJECT_SET_NAMES == tuple(OBJECT_SETS)  # the CLI's --set offers every set
    assert BenchConfig(classifier="joint", executor="ray").to_json()["executor"] == "ray"


def test_defaults_come_from_the_commands_they_belong_to(monkeypatch):
    import inspect

    from toolanalogy_reasoner import ground_truth, pipeline

    config = BenchConfig()
    assert config.classifier == inspect.signature(pipeline.Selector).parameters[
        "method"].default
    train = inspect.signature(pipeline.train).parameters
    assert (config.train_seeds, config.n_values, config.refine_steps) == (
        train["seeds"].default, train["n_values"].default, train["refine_steps"].default)
    assert config.gt_seeds == inspect.signature(ground_truth.ground_truth).parameters[
        "seeds"].default
    assert (config.space_budget, config.active_budget) == (
        train["space_budget"].default, train["active_budget"].default)

    class Other:  # the Selector with another default: the bench follows it
        def __init__(self, model, *, method="fast"):
            pass

    monkeypatch.setattr(pipeline, "Selector", Other)
    assert BenchConfig().classifier == "fast"


def test_generated_counts_can_differ_per_task():
    config = BenchConfig(generated=1000, generated_by_task={"ToolScoop-v0": 150})
    assert config.n_generated("scoop") == 150 and config.n_generated("pull") == 1000
    assert config.to_json()["generated_by_task"] == {"scoop": 150}
    with pytest.raises(BenchError, match="unknown task"):
        BenchConfig(generated_by_task={"push": 3})
    with pytest.raises(BenchError, match="generated_observed"):
        BenchConfig(generated_observed=-1)


def test_the_generated_flag_takes_one_count_or_counts_per_task():
    from toolanalogy_reasoner.cli import _parse_generated

    assert _parse_generated("1000") == {"generated": 1000}
    assert _parse_generated("pull=1000, scoop=150") == {
        "generated_by_task": {"pull": 1000, "scoop": 150}}
    assert _parse_generated("500,scoop=100") == {"generated": 500,
                                                 "generated_by_task": {"scoop": 100}}
    with pytest.raises(BenchError, match="task=N"):
        _parse_generated("many")


def test_ours_ranks_with_the_shared_rule_of_toolanalogy_select():
    reports = [{"name": "b", "suitable": False, "score": 0.9},
               {"name": "a", "suitable": True, "score": 0.1},
               {"name": "c", "suitable": True, "score": float("inf")}]
    assert ours.rank_reports(reports) == ["c", "a", "b"]


def test_quick_shrinks_the_counts_and_keeps_explicit_overrides():
    full, quick = BenchConfig(), quick_config(seeds=3)
    assert full.generated == 1000 and full.seeds == 10 and not full.quick
    assert quick.quick and quick.seeds == 3 and quick.generated < 50
    assert quick.train_seeds >= 4  # fewer seeds cannot make any feature causal


def test_the_paper_table_holds_table_1_of_the_paper():
    assert PAPER_TABLE["pull"]["ours"] == (0.90, 0.20)
    assert PAPER_TABLE["scoop"]["gt_object"] == (0.50, None)
    assert PAPER_TABLE["reach"]["dino"] is None and PAPER_TABLE["reach"]["magic"] is None
    assert PAPER_TABLE["reach"]["cotdet"] == (0.667, None)


def test_checks_name_the_baselines_ours_loses_to_and_a_gt_object_below_ours():
    rows = {"ours": {"status": "ok", "top_n_accuracy": 0.5},
            "visual_stand_in": {"status": "ok", "top_n_accuracy": 0.75},
            "magic": {"status": "ok", "top_n_accuracy": 0.25},
            "vlm_rgb": {"status": "not run", "top_n_accuracy": None},
            "gt_object": {"status": "ok", "top_n_accuracy": 0.4, "privileged": True}}
    text = report.checks(rows)
    assert "beats magic" in text and "**below** visual_stand_in" in text
    assert "**above** GT-object" in text and "vlm_rgb" not in text


def test_stand_in_columns_carry_the_stand_ins_names_not_the_methods_they_replace():
    def row(baseline, method, status="ok"):
        return {"baseline": baseline, "method": method, "status": status,
                "top_n_accuracy": 0.5 if status == "ok" else None, "std": 0.0}

    results = {"pull": {"visual_stand_in": row("dino", "visual_stand_in"),
                        "magic_stand_in": row("magic", "magic_stand_in")},
               "reach": {"visual_stand_in": row("dino", "visual_stand_in"),
                         "magic": row("magic", "magic", "not run")}}
    assert report.column_title("dino", results) == "visual similarity (DINO stand-in)"
    assert report.column_title("magic", results) == "MAGIC stand-in (metric)"
    assert report.column_title("vlm_rgb", results) == "VLM (RGB)"  # ran nowhere: its own name
    real = {"pull": {"dino": row("dino", "dino"), "magic": row("magic", "magic")}}
    assert report.column_title("dino", real) == "DINO"
    assert report.column_title("magic", real) == "MAGIC (metric)"
    for method, title in report.METHOD_TITLES.items():  # a stand-in's title says so
        assert ("stand-in" in title) == ("stand_in" in method), method


# ----------------------------------------------------------------------------- slow: --quick
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    store = os.environ.get("TOOLANALOGY_TEST_STORE") or str(out / "sweeps.sqlite")
    code = main(["bench", "--tasks", "reach", "--quick", "--out", str(out), "--store", store,
                 "--workers", "2", "--no-progress"])
    return code, out


@pytest.mark.slow
def test_bench_on_the_held_out_set_ranks_its_objects_against_their_simulated_labels(tmp_path):
    store = os.environ.get("TOOLANALOGY_TEST_STORE") or str(tmp_path / "sweeps.sqlite")
    code = main(["bench", "--tasks", "reach", "--set", "heldout", "--methods", "dino",
                 "--seeds", "1", "--gt-seeds", "1", "--generated", "0", "--out",
                 str(tmp_path), "--store", store, "--workers", "2", "--no-progress"])
    assert code == 0
    details = json.loads((tmp_path / "details.json").read_text())
    reach = details["tasks"]["reach"]
    assert reach["candidates"] == te.tool_names(task="reach", role="heldout")
    assert set(reach["suitable"]) <= set(reach["candidates"])
    assert (tmp_path / "gt" / "heldout_reach.json").is_file()
    assert "held-out objects the simulated ground truth labels suitable" in (
        tmp_path / "results.md").read_text()


@pytest.mark.slow
def test_quick_bench_writes_results_tables_and_plots(quick_run):
    code, out = quick_run
    assert code == 0
    for name in ("results.json", "results.md", "details.json", "sensitivity.png",
                 "ablation.png", "models/reach.json", "gt/gt_reach.json"):
        assert (out / name).is_file(), name
    text = (out / "results.md").read_text()
    assert "| reach (ours) |" in text and "| reach (paper) |" in text
    assert "66.7 ± 25.8 %" in text  # the paper's number for Ours beside ours


@pytest.mark.slow
def test_quick_bench_results_json_is_sane(quick_run):
    _code, out = quick_run
    results = json.loads((out / "results.json").read_text())
    assert list(results) == ["reach"]
    rows = dict(results["reach"])
    ablation = rows.pop("ablation")  # issue 10's format: the default rule's accuracies
    assert set(ablation) >= {"ceiling", "measured", "inferred"}
    assert all(ablation[k] is None or 0.0 <= ablation[k] <= 1.0
               for k in ("ceiling", "measured", "inferred"))
    assert ablation["measured"] <= ablation["ceiling"] + 1e-9
    assert {"ours", "gt_object", "magic", "vlm_rgb"} <= set(rows)
    from toolanalogy_reasoner.benchmark.provenance import source_commit

    assert ablation["commit"] == source_commit()  # every row names the code it ran on
    assert all(row["commit"] == source_commit() for row in rows.values())
    for key, row in rows.items():
        assert {"top_n_accuracy", "std", "status", "seconds", "label"} <= set(row), key
        assert row["status"] in ("ok", "not run"), key
        if row["status"] == "ok":
            assert 0.0 <= row["top_n_accuracy"] <= 1.0, key
            assert 0.0 <= row["std"] <= 0.5, key
            assert all(0.0 <= v <= 1.0 for v in row["per_seed"]), key
            assert math.isfinite(row["seconds"]) and row["seconds"] >= 0, key
        else:  # no made-up numbers
            assert row["top_n_accuracy"] is None and row["std"] is None, key
            assert row["reason"].strip(), key
    assert rows["magic"]["status"] == "not run"  # no keypoints on the reaching task
    details = json.loads((out / "details.json").read_text())
    n = details["tasks"]["reach"]["n"]
    if n:
        gt = rows["gt_object"]
        assert gt["status"] == "ok" and gt["privileged"]
        assert all(gt["top_n_accuracy"] >= r["top_n_accuracy"] for r in rows.values()
                   if r["status"] == "ok")
        assert rows["ours"]["status"] == "ok"
    else:
        assert all(r["status"] == "not run" for r in rows.values())


@pytest.mark.slow
def test_quick_bench_ablation_has_a_ceiling_and_one_bar_per_causal_feature(quick_run):
    _code, out = quick_run
    details = json.loads((out / "details.json").read_text())
    info = details["tasks"]["reach"]
    model = json.loads((out / "models" / "reach.json").read_text())
    n_causal = sum(1 for f in model["features"] if f["causal"] and f["working_range"])
    ab = info["ablation"]
    assert ab["n_objects"] == details["config"]["generated"]
    assert ab["n_observed"] == min(details["config"]["generated_observed"], ab["n_objects"])
    assert 0.0 <= ab["ceiling"] <= 1.0
    assert [c["k"] for c in ab["accuracy_by_k"]] == list(range(n_causal + 1))
    assert [c["k"] for c in ab["accuracy_by_k_measured"]] == list(range(n_causal + 1))
    # Nothing checked calls everything suitable: the accuracy is the share of successful
    # rollouts (of the objects Ours classified, which excludes any whose observation failed).
    assert ab["accuracy_by_k"][0]["accuracy"] == pytest.approx(ab["observed_success_share"])
    assert ab["accuracy_by_k_measured"][0]["accuracy"] == pytest.approx(ab["success_share"])
    assert all(c["accuracy"] <= ab["ceiling"] + 1e-9 for c in ab["accuracy_by_k_measured"])
    assert all(len(o["outcomes"]) == len(ab["seeds"]) for o in ab["objects"])
    assert {s["feature"] for s in info["sensitivity"]} == {f["name"] for f in
                                                           model["features"]}


@pytest.mark.slow
def test_a_rerun_reuses_every_stored_rollout_and_assessment(quick_run, tmp_path):
    """The second run finds every rollout and every one of Ours' assessments in the store
    (the model, retrained from the same rollouts, is the same), and ranks as the first did;
    with --recompute-assessments Ours observes and fits again (one seed), to the same order."""
    _code, first = quick_run
    store = os.environ.get("TOOLANALOGY_TEST_STORE") or str(first / "sweeps.sqlite")
    args = ["bench", "--tasks", "reach", "--quick", "--store", store, "--workers", "2",
            "--no-progress", "--methods", "gt_object,ours", "--generated", "2"]
    assert main([*args, "--out", str(tmp_path / "again")]) == 0
    info = json.loads((tmp_path / "again" / "details.json").read_text())["tasks"]["reach"]
    assert info["model"]["rollouts_run"] == 0
    assert info["ablation"]["rollouts_run"] == 0
    first_rows = json.loads((first / "results.json").read_text())["reach"]
    again = json.loads((tmp_path / "again" / "results.json").read_text())["reach"]
    assert again["gt_object"] == {**first_rows["gt_object"],
                                  "seconds": again["gt_object"]["seconds"]}
    for key in ("top_n_accuracy", "std", "status", "per_seed"):
        assert again["ours"].get(key) == first_rows["ours"].get(key), key
    ours = info["methods"]["ours"]
    n_jobs = len(info["candidates"]) * len(ours["orders"])
    assert ours["assessments_replayed"] == n_jobs
    assert info["ablation"]["assessments_replayed"] == info["ablation"]["n_observed"] == 2
    first_ours = json.loads((first / "details.json").read_text())["tasks"]["reach"]
    assert ours["orders"] == first_ours["methods"]["ours"]["orders"]

    assert main([*args, "--methods", "ours", "--recompute-assessments", "--seeds", "1",
                 "--generated", "0", "--out", str(tmp_path / "fresh")]) == 0
    fresh = json.loads((tmp_path / "fresh" / "details.json").read_text())["tasks"]["reach"]
    assert fresh["methods"]["ours"]["assessments_replayed"] == 0
    assert fresh["methods"]["ours"]["orders"] == ours["orders"][:1]


@pytest.mark.slow
def test_report_only_rebuilds_the_report_from_the_json_files(quick_run, tmp_path, capsys):
    _code, out = quick_run
    for name in ("results.json", "details.json"):
        (tmp_path / name).write_text((out / name).read_text())
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "reach.json").write_text((out / "models" / "reach.json").read_text())
    assert main(["bench", "--out", str(tmp_path), "--report-only"]) == 0
    # The report quotes the run's configuration verbatim (its store path may lie under either
    # directory), so compare with both output directories masked.
    def masked(text: str) -> str:
        return text.replace(str(tmp_path), "<OUT>").replace(str(out), "<OUT>")

    assert masked((tmp_path / "results.md").read_text()) == masked((out / "results.md").read_text())
    assert (tmp_path / "ablation.png").is_file()
    rebuilt = json.loads((tmp_path / "results.json").read_text())["reach"]["ablation"]
    # The same numbers, and the commit the row was measured on kept.
    assert rebuilt == json.loads((out / "results.json").read_text())["reach"]["ablation"]
    assert "commit" in rebuilt


def test_report_only_without_results_names_the_command(tmp_path, capsys):
    assert main(["bench", "--out", str(tmp_path), "--report-only"]) == 2
    assert "toolanalogy bench --out" in capsys.readouterr().err


def test_the_training_budgets_reach_the_benchmark_from_the_command_line(tmp_path, monkeypatch,
                                                                        capsys):
    seen = []

    def fake_run(config, out, **_kwargs):
        seen.append(config)
        return {}

    monkeypatch.setattr(bench, "run_benchmark", fake_run)
    for extra, quick in (([], False), (["--quick"], True)):
        args = ["bench", "--tasks", "pull", "--out", str(tmp_path), "--space-budget", "64",
                "--active-budget", "10", *extra]
        assert main(args) == 0
        assert (seen[-1].space_budget, seen[-1].active_budget, seen[-1].quick) == (64, 10, quick)
        assert seen[-1].train_settings()["space_budget"] == 64
    assert main(["bench", "--tasks", "pull", "--out", str(tmp_path)]) == 0
    assert seen[-1].space_budget is None  # each task's own design size
    assert main(["bench", "--tasks", "pull", "--out", str(tmp_path), "--space-budget", "-1"]) == 2
    assert "space_budget must be an integer >= 0, got -1" in capsys.readouterr().err


def test_bench_help_lists_the_options(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = capsys.readouterr().out
    for flag in ("--tasks", "--seeds", "--out", "--quick", "--workers", "--store",
                 "--generated"):
        assert flag in text


def test_module_docstring_names_the_outputs():
    doc = bench.__doc__
    for name in ("results.json", "results.md", "sensitivity.png", "ablation.png",
                 "timing.png"):
        assert name in doc
    assert pathlib.Path(bench.__file__).name == "bench.py"


def test_an_object_the_scene_cannot_see_is_rejected_and_ranked_last_not_an_error(
        tmp_path, monkeypatch, black_object_scene):
    from toolanalogy_reasoner.discovery import write_model
    from toolanalogy_reasoner.perception import PerceptionError

    model = CausalModel("pull", "hockey_stick", "offline", (
        FeatureRecord("shaft_length", "geometric", "m", True, 1.0, 0.001, (0.3, 0.8)),
        FeatureRecord("blade_width", "geometric", "m", False, 0.0, 1.0)))
    path = write_model(model, tmp_path / "pull.json")

    monkeypatch.setattr(ours, "candidate_scene",  # a black object: no depth return
                        lambda obj, task, sensing: black_object_scene(obj, task, sensing=sensing))
    out = ours.AssessJob(str(path), "sequential", False)("pull", "curtain_rod", seed=0)
    assert out["success"] is False and out["metrics"].get("error") is None
    assessment = ours.Assessment(index=0, **out["metrics"])
    assert assessment.name == "curtain_rod" and not assessment.suitable
    assert not assessment.observed and assessment.inferred == {}
    assert assessment.explanation.startswith(ours.NOT_OBSERVED)
    assert "not visible" in assessment.explanation
    seen = ours.Assessment(index=1, name="hockey_stick", suitable=False, score=-0.2)
    assert ours.rank_reports([assessment, seen]) == ["hockey_stick", "curtain_rod"]
    method = ours.OursMethod(path, label="Ours", method="sequential", vlm=False, executor=None)
    rankings = method._rankings([0], 2, [seen, assessment], 1.0)
    assert "1 of 2 observations found the object unobservable" in rankings.rankings[0].label

    for failure in (RuntimeError("a bug"), PerceptionError("n_points must be >= 1")):
        def broken(obj, task, exc=failure, **_kw):
            raise exc

        monkeypatch.setattr(ours, "candidate_scene", broken)
        out = ours.AssessJob(str(path), "sequential", False)("pull", "curtain_rod", seed=0)
        assert out["metrics"]["error"] == f"{type(failure).__name__}: {failure}"  # errors stay


def _fake_run(folder, results, *, commit=None, object_set="library", ideal=False):
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(json.dumps(results))
    (folder / "details.json").write_text(json.dumps(
        {"machine": {"commit": commit},
         "config": {"object_set": object_set, "ideal_sensing": ideal}}))
    return folder


def _row(acc, **extra):
    return {"top_n_accuracy": acc, "std": 0.1, "status": "ok", "seconds": 2.0,
            "label": "x", "per_seed": [acc], **extra}


def test_merged_results_hold_every_run_in_the_issue_format_with_each_rows_commit(tmp_path,
                                                                                 capsys):
    import subprocess
    import sys

    from toolanalogy_reasoner.benchmark.merge import merge_runs
    from toolanalogy_reasoner.errors import BenchError

    ablation = {"ceiling": 0.9, "measured": 0.8, "inferred": 0.7, "rule": "success-model"}
    lib = _fake_run(tmp_path / "lib", {"pull": {"ours": _row(0.9), "dino": _row(0.3),
                                                "ablation": ablation}}, commit="aaaaaaa")
    held = _fake_run(tmp_path / "held", {"pull": {"ours": _row(0.4), "dino": _row(0.5)}},
                     object_set="heldout")  # an old run: no commit recorded
    ideal = _fake_run(tmp_path / "ideal", {"pull": {"ours": _row(1.0, commit="ccccccc")}},
                      ideal=True)
    rerun = _fake_run(tmp_path / "rerun", {"pull": {"ours": _row(0.45)}}, commit="ddddddd",
                      object_set="heldout")
    merged = merge_runs({"library": lib, "heldout": held, "ideal_library": ideal},
                        commits={"heldout": "bbbbbbb"})
    pull = merged["pull"]
    assert pull["ours"]["top_n_accuracy"] == 0.9 and pull["ours"]["commit"] == "aaaaaaa"
    assert pull["ablation"] == {**ablation, "commit": "aaaaaaa"}
    assert pull["held_out"]["ours"] == {"top_n_accuracy": 0.4, "std": 0.1, "status": "ok",
                                        "seconds": 2.0, "commit": "bbbbbbb"}
    assert pull["ideal_sensing"]["library"]["ours"]["commit"] == "ccccccc"  # the row's own
    again = merge_runs({"library": lib, "heldout": held},
                       replace={"heldout/pull/ours": rerun})
    assert again["pull"]["held_out"]["ours"]["top_n_accuracy"] == 0.45
    assert again["pull"]["held_out"]["ours"]["commit"] == "ddddddd"
    assert again["pull"]["held_out"]["dino"]["commit"] is None  # unknown, not made up
    with pytest.raises(BenchError, match="--set heldout"):
        merge_runs({"library": held})
    with pytest.raises(BenchError, match="ideal-sensing"):
        merge_runs({"library": lib, "ideal_heldout": held})
    with pytest.raises(BenchError, match="does not exist"):
        merge_runs({"library": tmp_path / "nowhere"})
    script = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "merge_results.py"
    out = tmp_path / "merged.json"
    done = subprocess.run([sys.executable, str(script), "--library", str(lib), "--heldout",
                           str(held), "--commit", "heldout=bbbbbbb", "--out", str(out)],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["pull"]["held_out"]["ours"]["commit"] == "bbbbbbb"
    bad = subprocess.run([sys.executable, str(script), "--library", str(held), "--out",
                          str(out)], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "--set heldout" in bad.stderr
