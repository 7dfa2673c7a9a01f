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
    mean, std = bench._mean_std([1.0] * 8 + [0.5] * 2)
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
    text = bench._checks(rows)
    assert "beats magic" in text and "**below** visual_stand_in" in text
    assert "**above** GT-object" in text and "vlm_rgb" not in text


# ----------------------------------------------------------------------------- slow: --quick
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    store = os.environ.get("TOOLANALOGY_TEST_STORE") or str(out / "sweeps.sqlite")
    code = main(["bench", "--tasks", "reach", "--quick", "--out", str(out), "--store", store,
                 "--workers", "2", "--no-progress"])
    return code, out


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
    rows = results["reach"]
    assert {"ours", "gt_object", "magic", "vlm_rgb"} <= set(rows)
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
    assert 0.0 <= ab["ceiling"] <= 1.0
    assert [c["k"] for c in ab["accuracy_by_k"]] == list(range(n_causal + 1))
    assert ab["accuracy_by_k"][0]["accuracy"] == pytest.approx(ab["suitable_share"])
    assert {s["feature"] for s in info["sensitivity"]} == {f["name"] for f in
                                                           model["features"]}


@pytest.mark.slow
def test_a_rerun_reuses_every_stored_rollout(quick_run, tmp_path):
    """The second run finds every rollout in the store (only observing is repeated)."""
    _code, first = quick_run
    store = os.environ.get("TOOLANALOGY_TEST_STORE") or str(first / "sweeps.sqlite")
    code = main(["bench", "--tasks", "reach", "--quick", "--out", str(tmp_path), "--store",
                 store, "--workers", "2", "--no-progress", "--methods", "gt_object",
                 "--generated", "2"])
    assert code == 0
    info = json.loads((tmp_path / "details.json").read_text())["tasks"]["reach"]
    assert info["model"]["rollouts_run"] == 0
    assert info["ablation"]["rollouts_run"] == 0
    first_rows = json.loads((first / "results.json").read_text())["reach"]
    again = json.loads((tmp_path / "results.json").read_text())["reach"]
    assert again["gt_object"] == {**first_rows["gt_object"], "seconds":
                                  again["gt_object"]["seconds"]}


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


def test_report_only_without_results_names_the_command(tmp_path, capsys):
    assert main(["bench", "--out", str(tmp_path), "--report-only"]) == 2
    assert "toolanalogy bench --out" in capsys.readouterr().err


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
