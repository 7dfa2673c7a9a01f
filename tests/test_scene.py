"""Tests for perception/scene.py: the scene handle is the only thing the reasoner gets of a
candidate, so what a candidate is called or says about itself cannot change a verdict."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from toolanalogy_envs import make_tool
from toolanalogy_envs.errors import UnknownNameError
from toolanalogy_reasoner import pipeline
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord
from toolanalogy_reasoner.editing import edit, features_for
from toolanalogy_reasoner.errors import PipelineError
from toolanalogy_reasoner.perception import (
    IDEAL,
    REALISTIC,
    PerceptionError,
    SimulatedScene,
)

SEED = 4


def _model():
    """A hand-written pull model with a geometric and the physical feature causal (so every
    candidate is seen, fitted and weighed)."""
    return CausalModel("pull", "hockey_stick", "offline", (
        FeatureRecord("shaft_length", "geometric", "m", True, 1.0, 0.001, (0.3, 0.8),
                      {"low": {"value": 0.3, "slider": -0.4},
                       "high": {"value": 0.8, "slider": 1.0}}),
        FeatureRecord("mass", "physical", "kg", True, 1.0, 0.001, (0.05, 1.2),
                      {"low": {"value": 0.05, "slider": -1.0},
                       "high": {"value": 1.2, "slider": 0.3}}),
        FeatureRecord("blade_width", "geometric", "m", False, 0.0, 1.0)))


def _candidates():
    """The source stick, two of its edits and a zoo mesh (none is a library object)."""
    stick = make_tool("hockey_stick")
    table = features_for(stick)
    short_heavy = edit(stick, {table["shaft_length"]: -0.7, table["mass"]: 0.6})
    long_thin = edit(stick, {table["shaft_length"]: 0.6, table["shaft_diameter"]: -0.4})
    return [stick, short_heavy, long_thin, make_tool("zoo_hockey_stick")]


def _scrambled(tool, rng):
    word = "".join(rng.choice(list("abcdefghijklmnopqrstuvwxyz"), 12))
    return dataclasses.replace(tool, name=word, metadata={
        "role": "library", "label": "suitable" if rng.random() < 0.5 else "unsuitable",
        "task": "pull", "description": f"a {word}", "mass": float(rng.uniform(0, 9))})


def _verdicts(selector, tools, labels):
    out = []
    for tool, label in zip(tools, labels, strict=True):
        with SimulatedScene(tool, "pull", sensing=REALISTIC, label=label) as scene:
            r = selector.assess(scene, seed=SEED)
        out.append({"suitable": r.suitable, "score": r.score, "explanation": r.explanation,
                    "inferred": dict(r.inferred), "mass": r.mass, "chamfer": r.chamfer,
                    "deciding": r.deciding_feature,
                    "keypoints": {k: np.asarray(v).tolist() for k, v in r.keypoints.items()}})
    return out


@pytest.fixture(scope="module")
def selector():
    return pipeline.Selector(_model(), task="pull", vlm=None)


def test_scrambling_names_and_metadata_leaves_every_verdict_and_score_unchanged(selector):
    rng = np.random.default_rng(7)
    tools = _candidates()
    plain = _verdicts(selector, tools, [str(t.name) for t in tools])
    order = rng.permutation(len(tools))
    scrambled = [_scrambled(tools[i], rng) for i in order]
    again = _verdicts(selector, scrambled, [str(t.name) for t in scrambled])
    assert [again[list(order).index(i)] for i in range(len(tools))] == plain
    # and the comparison is not vacuous: the candidates differ in verdict or score
    assert len({(v["suitable"], v["score"]) for v in plain}) == len(tools)
    assert any(v["suitable"] for v in plain) and not all(v["suitable"] for v in plain)


def test_the_reasoner_refuses_anything_but_a_scene_handle(selector):
    for thing in (make_tool("hockey_stick"), "hockey_stick"):
        with pytest.raises(PipelineError, match="candidate_scene"):
            selector.assess(thing, seed=0)


def test_realistic_frames_carry_no_simulator_mask_and_ideal_ones_no_map():
    with SimulatedScene("hockey_stick", "pull", sensing=REALISTIC) as real, \
            SimulatedScene("hockey_stick", "pull", sensing=IDEAL) as ideal:
        r, i = real.capture(0, "overview"), ideal.capture(0, "overview")
        assert r.object_mask is None and r.reference is not None
        assert i.reference is None and i.object_mask is not None and i.object_mask.any()
        with pytest.raises(PerceptionError, match="ideal sensing"):
            real.ideal_weighing(0, np.zeros(3))
        with pytest.raises(UnknownNameError, match="overview"):
            real.capture(0, "wrist")
        with pytest.raises(PerceptionError, match="where"):
            real.capture(0, "overview", where="kitchen")


def test_the_same_shot_draws_the_same_noise_and_another_seed_other_noise():
    def shot(seed, tool="hockey_stick"):
        with SimulatedScene(tool, "pull", sensing=REALISTIC) as scene:
            return scene.capture(seed, "overview").depth

    a, b = shot(0), shot(0)
    np.testing.assert_array_equal(a, b)
    renamed = dataclasses.replace(make_tool("hockey_stick"), name="anything")
    np.testing.assert_array_equal(shot(0, renamed), a)
    c = shot(1)
    assert np.mean((a > 0) & (c > 0) & (a != c)) > 0.2


def test_a_panda_candidate_is_weighed_where_the_task_put_it():
    import gymnasium as gym

    tool = make_tool("hockey_stick")
    with SimulatedScene(tool, "pull", sensing=REALISTIC) as scene:
        assert scene.shares_weighing_frame
        env = scene._weighing_env(5)
        env.reset(seed=5)
        weigh_pose = env.tool_pose()
        env.close()
    task = gym.make("ToolPull-v0", tool=tool).unwrapped
    task.reset(seed=5)
    np.testing.assert_allclose(weigh_pose[0], task.tool_pose()[0], atol=1e-9)
    np.testing.assert_allclose(weigh_pose[1], task.tool_pose()[1], atol=1e-9)
    with SimulatedScene("step_box", "reach", sensing=REALISTIC) as reach:
        assert not reach.shares_weighing_frame
