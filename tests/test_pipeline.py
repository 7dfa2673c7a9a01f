"""Tests for pipeline.py (and counterfactuals.py, which feeds it).

Two kinds of tests live here.

* **Fast** ones check the bookkeeping of the pipeline (counterfactual generation, the model
  file, resuming from the store, bad input) without physics. Where a rollout function is
  needed they use :func:`stub_rollout`, a deterministic stand-in that reads nothing but the
  tool's bounding box; it exists only to exercise the store and the files, and no physical
  claim is tested with it.
* **Slow** ones (``@pytest.mark.slow``) run the real thing: causal discovery with MuJoCo
  rollouts, and classification of held-out edited tools observed by the depth camera and
  weighed by the arm. Their rollouts are kept in a result store (``$TOOLANALOGY_TEST_STORE``,
  default ``~/.cache/toolanalogy/sweeps.sqlite``, the CLI's default), keyed by the simulator's
  source digest, so a rerun with unchanged simulator code simulates nothing again; a fresh
  run of the pull discovery takes about 10-15 minutes on 2 cores.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import platform
import subprocess
import sys

import numpy as np
import pytest

from toolanalogy_envs import make_tool
from toolanalogy_reasoner import pipeline
from toolanalogy_reasoner.cli import main
from toolanalogy_reasoner.counterfactuals import (
    CounterfactualError,
    default_sliders,
    generate_counterfactuals,
)
from toolanalogy_reasoner.discovery import (
    CausalModel,
    FeatureRecord,
    ModelTaskMismatchError,
    read_model,
    write_model,
)
from toolanalogy_reasoner.editing import features_for
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.geometry import EmptyCloudError
from toolanalogy_reasoner.perception import IDEAL, SimulatedScene
from toolanalogy_reasoner.pipeline.active import default_space_budget
from toolanalogy_reasoner.suggest import EditRequest, OfflineSuggester, Suggestion

STORE = pathlib.Path(os.environ.get("TOOLANALOGY_TEST_STORE", "~/.cache/toolanalogy/"
                                    "sweeps.sqlite")).expanduser()
N_HELD_OUT = 30
N_OUTCOME_SEEDS = 10  # seeds per held-out tool, as in discovery (suitable at >= 50%)
# The pull model's working ranges as sliders (its boundary tools), as a fresh discovery finds
# them at f60039d; the held-out sliders are drawn on these. Pinned rather than read from the
# trained model so that every machine draws the same 30 sticks: a range end is set by the
# marginal rollouts of tools near 50 % success, and those flip with last-bit differences
# (with OPENBLAS_CORETYPE=Prescott 7 of 70 boundary-tool rollouts flipped, one of them a seed
# of shaft_length=-0.55). The model in docs/results_run, from the same simulator code, has that
# end at -0.55, not -0.5; drawn on it, every stick moved and the largest error went from 1.01
# to 0.68 sweep steps.
HELD_OUT_SLIDERS = {"shaft_length": (-0.5, 1.0), "blade_shaft_angle": (-0.45, 0.5),
                    "mass": (-1.0, 0.15), "blade_length": (-0.55, 1.0),
                    "shaft_diameter": (-0.65, 0.65)}
CLEAR_MARGIN = 0.3  # a 10-seed success rate this far from 0.5 or more is a clear label
MAX_OFF_TOOLS = 3  # held-out sticks allowed a causal value more than one sweep step off
MAX_MEDIAN_STEPS = 0.1  # [sweep steps] largest allowed median error of the fitted values
MAX_P90_STEPS = 0.5  # [sweep steps] largest allowed 90th percentile of those errors


def stub_rollout(task, tool, *, seed, mass=None):
    """Bookkeeping stand-in for the simulator: 'succeeds' when the tool is long and light.

    Used only by the fast tests of the store and the model file; never for a physical claim.
    """
    length = float(tool.extent[0])
    kg = tool.mass if mass is None else mass
    return {"success": bool(length > 0.40 + 0.01 * (seed % 3) and kg < 0.7), "unstable": False,
            "metrics": {"length": length}}


# ----------------------------------------------------------------------------- counterfactuals
def test_default_sliders_are_five_on_each_side_of_the_source_with_both_ends():
    sliders = default_sliders(10)
    assert len(sliders) == 10 and 0.0 not in sliders
    assert sliders[0] == -1.0 and sliders[-1] == 1.0
    assert sum(s < 0 for s in sliders) == sum(s > 0 for s in sliders) == 5
    with pytest.raises(CounterfactualError, match="n_values"):
        default_sliders(1)


def test_each_suggested_pull_feature_gets_ten_edits_that_measure_as_requested():
    stick = make_tool("hockey_stick")
    suggestion = OfflineSuggester().suggest("pull", stick)
    cfs = generate_counterfactuals(stick, suggestion)
    assert cfs.suggester == "offline"
    assert [f.name for f in cfs.features] == list(suggestion.final)
    assert cfs.n_tools == 10 * len(suggestion.final) and cfs.uneditable_rate == 0.0
    table = features_for(stick)
    for edits in cfs.features:
        values = [c.value for c in edits.counterfactuals]
        assert values == sorted(values) and len(set(values)) == 10
        assert edits.counterfactuals[0].value == pytest.approx(edits.feature.lo)
        assert edits.counterfactuals[-1].value == pytest.approx(edits.feature.hi)
        for cf in edits.counterfactuals:
            assert table[edits.name].measure(cf.tool) == pytest.approx(cf.value, abs=1e-6)
    # Mass edits act in the simulator only: same geometry, another mass.
    for cf in cfs.feature("mass").counterfactuals:
        assert np.array_equal(cf.tool.mesh.vertices, stick.mesh.vertices)
        assert cf.tool.mass == pytest.approx(cf.value)
    assert len({t.content_hash for t in cfs.tools()}) == 1 + cfs.n_tools


def test_uneditable_features_are_recorded_with_the_reason_and_their_rate():
    stick = make_tool("hockey_stick")
    requests = (EditRequest("shaft_length", "shaft", "scale_length"),
                EditRequest("handle_curvature", "handle", "scale_length"),  # no such part
                EditRequest("shaft_bowl_depth", "shaft", "bowl_depth"))  # a box cannot do it
    suggestion = Suggestion(task="pull", source_tool="hockey_stick", suggester="test",
                            candidates=(), final=tuple(r.feature for r in requests),
                            edit_requests=requests)
    cfs = generate_counterfactuals(stick, suggestion)
    assert [f.name for f in cfs.features] == ["shaft_length"]
    assert [u.name for u in cfs.uneditable] == ["handle_curvature", "shaft_bowl_depth"]
    assert "handle" in cfs.uneditable[0].reason and "shaft" in cfs.uneditable[0].reason
    assert "bowl_depth" in cfs.uneditable[1].reason
    assert cfs.uneditable_rate == pytest.approx(2 / 3)
    assert cfs.to_json()["uneditable_rate"] == pytest.approx(2 / 3)


# ----------------------------------------------------------------------------- train (bookkeeping)
@pytest.mark.parametrize("procedure", ["exhaustive", "sequential"])
def test_train_writes_the_model_and_plot_and_a_rerun_simulates_nothing(tmp_path, procedure):
    out, store = tmp_path / "pull.json", tmp_path / "sweeps.sqlite"
    kwargs = dict(seeds=3, out=out, store=store, workers=0, rollout_fn=stub_rollout,
                  progress=False, joint_cap=12, procedure=procedure, active_budget=20)
    first = pipeline.train("pull", **kwargs)
    assert first.n_run > 0 and first.n_skipped == 0
    assert out.is_file() and pipeline.plot_path_for(out).is_file()
    assert pipeline.plot_path_for(out).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(out.read_text())
    assert {"task", "source_tool", "suggester", "features"} <= set(data)
    assert (data["task"], data["source_tool"], data["suggester"]) == ("pull", "hockey_stick",
                                                                       "offline")
    for feature in data["features"]:
        assert {"name", "kind", "unit", "causal", "effect", "p_value", "working_range",
                "boundary_tools"} <= set(feature)
        assert feature["kind"] in ("geometric", "physical")
        if feature["causal"]:
            lo, hi = feature["working_range"]
            assert lo <= feature["source_value"] <= hi
            assert set(feature["boundary_tools"]) == {"low", "high"}
    counts = data["counterfactuals"]
    n_sweep = 70 if procedure == "exhaustive" else 14  # sequential: the scale's two ends
    assert counts["n_sweep_tools"] == n_sweep and counts["uneditable_rate"] == 0.0
    assert data["procedure"]["name"] == procedure
    assert counts["n_tools"] == 1 + n_sweep + counts["n_refine_tools"] + counts["n_joint_tools"]
    assert counts["n_joint_tools"] <= 12
    assert {"suggest", "counterfactuals", "sweep", "discovery", "total"} <= set(data["timings"])
    # No space_budget given: the task's own design size.
    assert data["space_design"]["rollouts"] == default_space_budget("pull") == 128
    joint = data["joint_grid"]
    assert joint["rule"]["n_settings"] == counts["n_joint_tools"]
    assert set(joint["conditional"]) <= {f["name"] for f in data["features"] if f["causal"]}

    again = pipeline.train("pull", **kwargs)
    assert again.n_run == 0 and again.n_skipped == first.n_run + first.n_skipped
    assert read_model(out).features == first.model.features


def test_the_space_filling_design_spans_every_edited_feature_once_per_rollout(tmp_path):
    from toolanalogy_reasoner.pipeline.active import sample_space
    from toolanalogy_reasoner.pipeline.run_state import Discovery, Runner
    from toolanalogy_reasoner.sweeps import SerialExecutor

    stick = make_tool("hockey_stick")
    cfs = generate_counterfactuals(stick, OfflineSuggester().suggest("pull", stick),
                                   sliders=(-1.0, 1.0))
    store = tmp_path / "s.sqlite"

    def design():
        runner = Runner("ToolPull-v0", range(4), store, SerialExecutor(), stub_rollout, None,
                        False)
        return runner, sample_space(Discovery(runner, stick, cfs, alpha=0.05, threshold=0.5,
                                              seed=0), 32, seed=0)

    runner, run = design()
    names = [f.name for f in cfs.features]
    assert len(run.counterfactuals) == 32 and runner.n_run == 32  # one rollout each
    assert list(run.seeds) == [i % 4 for i in range(32)]
    assert {cf.role for cf in run.counterfactuals} == {"space"}
    sliders = np.array([[cf.sliders[n] for n in names] for cf in run.counterfactuals])
    # Every edited feature, causal or not, moves in every edit, over both halves of its scale.
    assert (np.abs(sliders) > 0).all()
    assert ((sliders < 0).sum(axis=0) >= 8).all() and ((sliders > 0).sum(axis=0) >= 8).all()
    # Space-filling: no two edits closer than a uniform draw's typical nearest neighbour.
    gaps = np.linalg.norm(sliders[:, None] - sliders[None], axis=2) + 9 * np.eye(32)
    assert gaps.min() > 0.2
    again_runner, again = design()  # the same design, from the store
    assert [cf.tool.content_hash for cf in again.counterfactuals] == \
        [cf.tool.content_hash for cf in run.counterfactuals]
    assert again_runner.n_run == 0 and again_runner.n_skipped == 32
    # A smaller budget is the same design's first points, so its rollouts are in the store.
    runner_16 = Runner("ToolPull-v0", range(4), store, SerialExecutor(), stub_rollout, None,
                       False)
    first_16 = sample_space(Discovery(runner_16, stick, cfs, alpha=0.05, threshold=0.5, seed=0),
                            16, seed=0)
    assert [cf.tool.content_hash for cf in first_16.counterfactuals] == \
        [cf.tool.content_hash for cf in run.counterfactuals[:16]]
    assert runner_16.n_run == 0


@pytest.mark.distributed
def test_train_runs_on_a_local_ray_from_the_command_line_and_writes_the_serial_model(
        tmp_path, capsys):
    """``train --executor ray`` starts a local Ray with two actors, simulates every rollout
    there (none come from a store) and writes the model a serial run writes (small settings:
    2 edits per feature on 2 seeds, no joint grid, no success-model sampling)."""
    ray = pytest.importorskip("ray", reason="Ray is not installed "
                              "(pip install toolanalogy[distributed])")
    small = ["--task", "pull", "--procedure", "exhaustive", "--values", "2", "--seeds", "2",
             "--refine", "0", "--joint-cap", "0", "--active-budget", "0", "--space-budget", "0",
             "--no-progress"]
    models = {}
    for executor in ("ray", "serial"):
        args = ["--executor", "ray", "--workers", "2"] if executor == "ray" else ["--workers", "0"]
        out = tmp_path / f"{executor}.json"
        code = main(["train", *small, *args, "--store", str(tmp_path / f"{executor}.sqlite"),
                     "--out", str(out)])
        assert code == 0
        assert "30 run, 0 from the store" in capsys.readouterr().out  # 1 + 7 x 2 tools x 2 seeds
        models[executor] = read_model(out)
    assert not ray.is_initialized()
    assert models["ray"].features == models["serial"].features


def test_vlm_suggester_without_an_endpoint_names_the_variables_before_simulating(
        tmp_path, monkeypatch, capsys):
    for var in ("TOOLANALOGY_VLM_BASE_URL", "TOOLANALOGY_VLM_MODEL", "OPENAI_BASE_URL",
                "TOOLANALOGY_VLM_API_KEY", "OPENAI_API_KEY"):
        monkeypatch.delenv(var, raising=False)
    store = tmp_path / "sweeps.sqlite"
    code = main(["train", "--task", "pull", "--suggester", "vlm", "--store", str(store),
                 "--out", str(tmp_path / "m.json"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert "TOOLANALOGY_VLM_BASE_URL" in err and "TOOLANALOGY_VLM_MODEL" in err
    assert not store.exists() and not (tmp_path / "m.json").exists()


# ----------------------------------------------------------------------------- select (input)
def _toy_model(task="pull", source="hockey_stick"):
    """A hand-written causal model (no discovery run) for input checks."""
    return CausalModel(task, source, "offline", (
        FeatureRecord("shaft_length", "geometric", "m", True, 1.0, 0.001, (0.3, 0.8),
                      {"low": {"value": 0.3, "slider": -0.4}, "high": {"value": 0.8,
                                                                       "slider": 1.0}}),
        FeatureRecord("blade_width", "geometric", "m", False, 0.0, 1.0)))


def test_each_task_gets_its_fit_settings_and_a_bad_task_name_is_refused():
    # Reach boxes are fitted without foreshortening (measured: it lets a box turn a quarter
    # turn); thin tools with it. Env ids resolve like task names.
    assert pipeline.default_fit_config("pull").foreshortening
    assert pipeline.default_fit_config("ToolScoop-v0").foreshortening
    assert not pipeline.default_fit_config("reach").foreshortening
    assert all(pipeline.default_fit_config(t).nuisance for t in ("pull", "scoop", "reach"))
    with pytest.raises(pipeline.PipelineError, match="pull"):
        pipeline.default_fit_config("pulling")


def test_an_empty_point_cloud_is_refused_with_a_clear_message():
    with pytest.raises(EmptyCloudError, match="empty"):
        pipeline.classify_points(_toy_model(), np.zeros((0, 3)))


def test_a_model_file_for_another_task_is_refused(tmp_path, capsys):
    path = write_model(_toy_model("reach", "step_box"), tmp_path / "reach.json")
    with pytest.raises(ModelTaskMismatchError, match="'reach'.*'pull'|'pull'.*'reach'"):
        pipeline.select(path, task="pull")
    with pytest.raises(ModelTaskMismatchError, match="reach"):
        pipeline.Selector(_toy_model("reach", "step_box"), task="pull")
    assert main(["select", "--task", "pull", "--model", str(path)]) == 2
    err = capsys.readouterr().err
    assert "reach" in err and "pull" in err and "toolanalogy train --task pull" in err


def test_a_missing_model_file_names_the_command_that_makes_one(tmp_path):
    with pytest.raises(ReasonerError, match="toolanalogy train"):
        pipeline.load_model(tmp_path / "nope.json", task="pull")


# ----------------------------------------------------------------------------- slow: physics
@pytest.fixture(scope="module")
def pull_training():
    return pipeline.train("pull", store=STORE, progress=False)


@pytest.fixture(scope="module")
def reach_training():
    return pipeline.train("reach", store=STORE, progress=False)


class _TwoFeatures:
    """A suggester that proposes two pull features only (keeps the physics check cheap)."""

    def suggest(self, task, tool):
        return Suggestion(task=task, source_tool="hockey_stick", suggester="test",
                          candidates=(), final=("shaft_length", "blade_width"),
                          edit_requests=())


@pytest.mark.slow
def test_sequential_discovery_on_real_rollouts_bisects_the_short_shaft_end(tmp_path):
    """Real pull rollouts, two features, at most 4 seeds an edit: a too-short shaft fails (the
    low end is closed and bisected), blade width changes nothing, and far fewer rollouts run
    than the exhaustive grid's 2 x 10 edits x 4 seeds."""
    result = pipeline.train("pull", suggester=_TwoFeatures(), seeds=4, batch=2,
                            resolution=0.25, active_budget=0, space_budget=0,
                            store=tmp_path / "s.sqlite", workers=2, progress=False)
    model = result.model
    shaft, blade = model.feature("shaft_length"), model.feature("blade_width")
    assert shaft.causal and not blade.causal
    assert shaft.working_range[0] <= shaft.extra["source_value"] <= shaft.working_range[1]
    low = model.meta["procedure"]["searches"]["shaft_length"]["low"]
    assert not low["open"] and len(low["tested"]) >= 2  # the end failed, then halvings
    assert -1.0 < shaft.boundary_tools["low"]["slider"] < 0.0
    assert result.n_run < 2 * 10 * 4


@pytest.mark.slow
def test_pull_discovery_finds_shaft_length_angle_and_mass_causal_but_not_blade_width(
        pull_training):
    model = pull_training.model
    assert model.suggester == "offline"
    causal = {f.name for f in model.features if f.causal}
    assert {"shaft_length", "blade_shaft_angle", "mass"} <= causal
    assert not model.feature("blade_width").causal
    for f in model.causal_features:
        lo, hi = f.working_range
        assert lo <= f.extra["source_value"] <= hi, f.name
        assert f.p_value < f.extra["alpha"] and f.effect > f.extra["noise_floor"]
    # Sequential discovery searches both ends of every feature's range: each side tests its
    # end edit at least, so every feature adds two tools or more, and it stops early where
    # the ends are settled, so it runs fewer tools than the 10-per-feature exhaustive grid.
    procedure = model.meta["procedure"]
    searches = procedure["searches"]
    assert set(searches) == {f.name for f in model.features}
    for name, sides in searches.items():
        assert sides["low"]["tested"] and sides["high"]["tested"], name
    assert pull_training.n_tools >= 1 + 2 * len(searches)
    exhaustive = 10 * len(searches) * procedure["test"]["max_seeds"]  # 10 edits per feature
    assert procedure["seeds_per_edit"]["total"] < exhaustive / 2


@pytest.mark.slow
def test_reach_discovery_finds_overall_height_and_footprint_width_causal(reach_training):
    causal = {f.name for f in reach_training.model.features if f.causal}
    assert {"overall_height", "footprint_width"} <= causal
    for f in reach_training.model.causal_features:
        assert f.working_range[0] <= f.extra["source_value"] <= f.working_range[1]


def _sweep_step(feature, value):
    """One step of the discovery sweep (0.2 of a slider) in physical units, on value's side."""
    half = (feature.hi - feature.source) if value >= feature.source else (feature.source
                                                                          - feature.lo)
    return 0.2 * half


def _draw_held_out(rng):
    """Sliders for :data:`HELD_OUT_SLIDERS`: half the tools inside every interval, half with
    one feature (chosen at random) outside its interval; each slider uniform on its interval."""
    names = list(HELD_OUT_SLIDERS)
    draws = []
    for i in range(N_HELD_OUT):
        outside = None if i % 2 == 0 else names[int(rng.integers(len(names)))]
        sliders = {}
        for name, (lo_s, hi_s) in HELD_OUT_SLIDERS.items():
            if name != outside:
                sliders[name] = float(rng.uniform(lo_s, hi_s))
                continue
            below, above = lo_s + 1.0, 1.0 - hi_s  # room outside the range on each side
            u = float(rng.uniform(0.0, below + above))
            sliders[name] = -1.0 + u if u < below else hi_s + (u - below)
        draws.append(sliders)
    return draws


def _true_causal_values(tool, model, table):
    """``{feature: value}`` of a tool's causal features as the editor measures them, and its
    true mass [kg] for the physical one."""
    return {f.name: float(tool.mass if f.kind == "physical" else table[f.name].measure(tool))
            for f in model.causal_features}


def _held_out_tools(table):
    """The 30 held-out sticks (:func:`_draw_held_out` with the test's seed) and their sliders."""
    from toolanalogy_reasoner.editing import edit

    stick = make_tool("hockey_stick")
    draws = _draw_held_out(np.random.default_rng(20260512))
    return [edit(stick, {table[k]: v for k, v in s.items()}) for s in draws], draws


@pytest.mark.slow
def test_held_out_edited_tools_are_recovered_and_judged_like_the_simulator(pull_training):
    """30 edited hockey sticks, sliders drawn here: the classifier sees each one only through
    one depth view and a lift; its suitability call matches the simulated outcome (>= 50% of 10
    seeds) on >= 80% of the sticks with a clear label (at least 8 of the 10 seeds agree; at
    least half the sticks), and its causal values are close to the truth.

    Why only clear labels: a stick at 3-7 of 10 seeds sits on the boundary within seed noise,
    so either call is as good, and 30 sticks are too few for an overall rate to tell rules
    apart: a rule right on 86 % of sticks, as in the next test, falls below 24 of 30 on
    about one draw in nine (binomial). This criterion was set after the space-filling design
    (docs/discovery.md) gave a model whose calls with exact values agreed on 22 of these 30
    sticks overall against 26 for the model before it, while on 300 sticks of the same
    generator with another seed it agreed on 86.3 % against 78.7 % (docs/status.md).

    Tolerance on the values, in sweep steps (0.2 of the slider; a working range's ends are
    known to one step before refinement). It comes from 7 draws of 30 sticks (this seed and
    5 others on these intervals, this seed on the docs/results_run model's), not from one:
    per draw 0-2 sticks had a value more than a step off; the fitted (geometric) values had a
    median error of 0.04-0.06 steps and a 90th percentile of 0.24-0.43; the worst value ranged
    from 0.68 to 7.1 steps (a stick fitted in the wrong basin now and then). So: at most
    :data:`MAX_OFF_TOOLS` sticks more than a step off, median within :data:`MAX_MEDIAN_STEPS`,
    90th percentile within :data:`MAX_P90_STEPS`. On this draw (3ceacac: nuisance sliders and
    the raced multi-start): no stick more than a step off, median 0.07, 90th percentile 0.30,
    21 of 24 clear labels agreed (before the nuisance sliders: 1 stick, 13, with blade_length
    1.01 steps off; median 0.06, 90th percentile 0.30). Broken fits fail it: from the source
    alone (``start_levels=0``) 4 sticks and a 90th percentile of 1.61; without the continuous
    refinement (``refine_steps=()``) a median of 0.10.

    Across machines: the fit's decisions do not depend on numpy's BLAS kernel or threads
    (the next test), but the depth image depends on the renderer's CPU features (llvmpipe
    limited to SSE4.1: most pixels a float32 ulp off), which moved single values by up to
    0.31 steps here and left the figures of this draw unchanged to 0.01.
    """
    from toolanalogy_reasoner.sweeps import LocalProcessExecutor, grid, run_sweep

    model = pull_training.model
    table = features_for(make_tool("hockey_stick"))
    tools, _ = _held_out_tools(table)
    with LocalProcessExecutor(n_workers=2) as executor:
        outcome = run_sweep(grid(["pull"], tools, seeds=range(N_OUTCOME_SEEDS)), STORE,
                            executor, code_version=pipeline.task_code_version("pull"),
                            progress=False)
    rates = {row.tool_hash: row.success_rate for row in outcome.summary()}
    selector = pipeline.Selector(model, task="pull", vlm=None)
    agree, clear, steps, bad_bounds = 0, 0, [], []
    for i, tool in enumerate(tools):
        with SimulatedScene(tool, "pull", sensing=IDEAL) as scene:  # the figures below
            report = selector.assess(scene, seed=i)
        rate = rates[tool.content_hash]
        if abs(rate - 0.5) >= CLEAR_MARGIN:  # a clear label: 8 or more of the 10 seeds agree
            clear += 1
            agree += report.suitable == (rate >= 0.5)
        assert report.deciding_feature in report.explanation
        truths = _true_causal_values(tool, model, table)
        for f in model.causal_features:
            truth = truths[f.name]
            got = report.inferred[f.name]
            if f.name == "mass" and report.mass["lower_bound"]:
                if got > truth * 1.05:  # a lower bound must not exceed the truth
                    bad_bounds.append((i, round(got, 3), round(truth, 3)))
                continue
            steps.append((i, f.name, abs(got - truth) / _sweep_step(table[f.name], truth)))
    off = [(i, name, round(s, 2)) for i, name, s in steps if s > 1.0]
    fitted = [s for _, name, s in steps if table[name].kind == "geometric"]  # as measured
    median, p90 = (float(q) for q in np.quantile(fitted, [0.5, 0.9]))
    # Every check is reported together, so one failure does not hide the others.
    summary = (f"agreement {agree}/{clear} clear labels; values off by more than one sweep step "
               f"(tool, feature, steps): {off}; fitted values' median {median:.3f} and 90th "
               f"percentile {p90:.2f} steps; mass lower bounds above the truth (tool, "
               f"estimate, truth): {bad_bounds}")
    assert clear >= N_HELD_OUT // 2 and agree >= math.ceil(0.8 * clear), summary
    assert len({i for i, _, _ in off}) <= MAX_OFF_TOOLS, summary
    assert median <= MAX_MEDIAN_STEPS and p90 <= MAX_P90_STEPS, summary
    assert not bad_bounds, summary


@pytest.mark.slow
def test_the_default_rule_calls_fresh_joint_edits_like_the_simulator(pull_training):
    """300 joint edits of the hockey stick from the held-out sticks' generator (a seed of their
    own, never used for anything else), simulated on 2 seeds each and judged from their exact
    causal values: the default rule (the success model) is right on >= 80 % of the rollouts and
    beats the working-range box, whose independent ranges cannot hold the interactions. On
    this draw: 87.0 % (89.3 % with 256 design points, before pull's default became 128) against
    the box's 82.0 %. A model without interior data fails it: the
    success model trained without the space-filling design (``space_budget=0``) scores 79.0 %.
    """
    from toolanalogy_reasoner.benchmark.ablation import rule_accuracy
    from toolanalogy_reasoner.editing import edit
    from toolanalogy_reasoner.sweeps import LocalProcessExecutor, grid, run_sweep

    model = pull_training.model
    stick = make_tool("hockey_stick")
    table = features_for(stick)
    rng = np.random.default_rng(20261224)
    draws = [d for _ in range(10) for d in _draw_held_out(rng)]
    tools = [edit(stick, {table[k]: v for k, v in d.items()}) for d in draws]
    with LocalProcessExecutor(n_workers=2) as executor:
        outcome = run_sweep(grid(["pull"], tools, seeds=range(2)), STORE, executor,
                            code_version=pipeline.task_code_version("pull"), progress=False)
    rates = {row.tool_hash: row.success_rate for row in outcome.summary()}
    rules = rule_accuracy([{"inferred": _true_causal_values(t, model, table), "unchecked": []}
                           for t in tools], [rates[t.content_hash] for t in tools], model)
    accuracy = {name: rules[name]["accuracy"] for name in ("success-model", "working-range")}
    assert len(tools) == 300
    assert rules["default"] == "success-model"
    assert accuracy["success-model"] >= 0.8, accuracy
    assert accuracy["success-model"] > accuracy["working-range"], accuracy


_FIT_IN_SUBPROCESS = """
import hashlib, json, sys
from toolanalogy_envs import make_tool
from toolanalogy_reasoner.classify import ChamferClassifier
from toolanalogy_reasoner.editing import edit, features_for
from toolanalogy_reasoner.perception import observe_object
from toolanalogy_reasoner.pipeline import default_fit_config
stick = make_tool("hockey_stick")
table = features_for(stick)
sliders, seed = json.loads(sys.argv[1]), int(sys.argv[2])
obs = observe_object("pull", edit(stick, {table[k]: v for k, v in sliders.items()}), seed=seed)
fitted = [k for k in sliders if table[k].kind == "geometric"]
clf = ChamferClassifier(stick, table, {k: (table[k].lo, table[k].hi) for k in fitted},
                        config=default_fit_config("pull"))
fit = clf.fit(obs.points, camera=obs.camera.position, method="sequential",
              support_height=obs.support_height)
print(json.dumps({"points": hashlib.sha256(obs.points.tobytes()).hexdigest(),
                  "sliders": fit.sliders}))
"""


@pytest.mark.slow
@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="OPENBLAS_CORETYPE names x86-64 kernels")
def test_the_fit_of_a_held_out_stick_does_not_depend_on_the_blas_kernel():
    """The same observation fitted with numpy's OpenBLAS on its own kernel and on the SSE3
    one (``OPENBLAS_CORETYPE=Prescott``, a kernel any x86-64 CPU runs) gives the same sliders
    to the last bit, although the clouds differ in the last bits (matrix products in the
    editor and the back-projection round differently). Measured on all 30 held-out sticks
    with the Sandybridge, Nehalem and Prescott kernels and OPENBLAS_NUM_THREADS 1 and 2:
    every slider identical.
    """
    _, draws = _held_out_tools(features_for(make_tool("hockey_stick")))
    args = [sys.executable, "-c", _FIT_IN_SUBPROCESS, json.dumps(draws[13]), "13"]
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    runs = [subprocess.Popen(args, env={**env, **extra}, stdout=subprocess.PIPE, text=True)
            for extra in ({}, {"OPENBLAS_CORETYPE": "Prescott"})]
    own, sse3 = (json.loads(run.communicate(timeout=600)[0].strip().splitlines()[-1])
                 for run in runs)
    if own["points"] == sse3["points"]:
        pytest.skip("both kernels gave the same cloud to the last bit: nothing was compared")
    assert own["sliders"] == sse3["sliders"]


@pytest.mark.slow
def test_every_library_explanation_names_the_deciding_feature(pull_training):
    selection = pipeline.select(pull_training.model, task="pull", vlm=None)
    assert len(selection.candidates) >= 5
    for report in selection.candidates:
        assert report.deciding_feature is not None
        assert report.deciding_feature in report.explanation
        # An unsuitable call is a rejection, or an abstention (outside the rollouts' support).
        starts = ("suitable",) if report.suitable else ("rejected", "abstained (rejected)")
        assert report.explanation.startswith(starts), report.explanation
    rows = selection.to_json()
    assert [set(r) for r in rows] == [{"name", "suitable", "score", "explanation",
                                       "inferred"}] * len(rows)
    scores = [r["score"] for r in rows if r["suitable"]]
    assert scores == sorted(scores, reverse=True)


@pytest.mark.slow
def test_execute_runs_the_best_candidate_and_moves_on_after_a_failure(pull_training):
    """Execution tries suitable candidates in rank order and stops at the first success."""
    selection = pipeline.select(pull_training.model, task="pull", vlm=None,
                                objects=["hockey_stick", "walking_cane", "curtain_rod"])
    executed = pipeline.execute(selection)
    names = [e.name for e in executed.executions]
    assert names == [c.name for c in selection.suitable][:len(names)]
    assert all(not e.success for e in executed.executions[:-1])
    if executed.chosen is not None:
        assert executed.executions[-1].success
    transferred = dataclasses.asdict(executed.executions[0]) if names else {}
    assert not names or set(transferred["keypoints"]) >= {"grasp", "contact"}
