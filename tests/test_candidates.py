"""Tests for candidates.py: candidates from library names, tool files and mesh files, and the
``toolanalogy select --objects`` path that uses them."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

import toolanalogy_envs as te
from toolanalogy_envs.errors import UnknownNameError
from toolanalogy_envs.objects import meshing as mk
from toolanalogy_reasoner.candidates import (
    CandidateError,
    candidate_scenes,
    load_candidate,
)
from toolanalogy_reasoner.cli import main
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord, write_model
from toolanalogy_reasoner.perception import IDEAL, REALISTIC, SimulatedScene, observe

ZOO_STICK = "zoo_hockey_stick"  # a real-style fused mesh (not a library or benchmark object)


@pytest.fixture(scope="module")
def zoo_stick():
    return te.make_tool(ZOO_STICK)


@pytest.fixture()
def stick_files(tmp_path, zoo_stick):
    """The zoo stick written as a user would: a millimetre, Y-up STL; a sidecar copy with
    mass and keypoints; and a tool file. Returns (bare mesh, sidecar mesh, tool file)."""
    bare = tmp_path / "bare" / "stick.stl"
    bare.parent.mkdir()
    mk.export_tool_file(zoo_stick.mesh, zoo_stick.keypoints, bare, units="mm", up="y")
    side = tmp_path / "side" / "stick.stl"
    side.parent.mkdir()
    kps = mk.export_tool_file(zoo_stick.mesh, zoo_stick.keypoints, side, units="mm", up="y")
    side.with_suffix(".json").write_text(json.dumps(
        {"mass": 0.45, "keypoints": kps, "scale": 0.001, "up": "y", "name": "my_stick"}))
    spec = tmp_path / "tool" / "stick_tool.json"
    spec.parent.mkdir()
    mk.export_tool_file(zoo_stick.mesh, zoo_stick.keypoints, spec.parent / "m.ply")
    spec.write_text(json.dumps({"mesh": "m.ply", "mass": 0.5,
                                "keypoints": {k: list(v) for k, v in
                                              zoo_stick.keypoints.items()}}))
    return bare, side, spec


def test_a_bare_mesh_is_a_weighed_candidate_with_stand_in_layout_keypoints(stick_files,
                                                                           zoo_stick):
    bare, _, _ = stick_files
    cand = load_candidate(bare, mass=0.4, scale=0.001, up="y")
    assert cand.source == "mesh file" and cand.label == "stick"
    assert cand.declared_mass is None  # the robot weighs it
    assert cand.tool.mass == pytest.approx(0.4)  # what the simulator simulates
    np.testing.assert_allclose(cand.tool.mesh.bounds, zoo_stick.mesh.bounds, atol=1e-6)
    lo, hi = cand.tool.mesh.bounds
    grasp, contact = cand.tool.keypoints["grasp"], cand.tool.keypoints["contact"]
    assert grasp[0] < lo[0] + 0.2 * (hi[0] - lo[0]) < contact[0]  # grasp end at -x
    _, dist, _ = trimesh.proximity.closest_point(cand.tool.mesh, np.array([grasp, contact]))
    assert np.all(dist < 1e-6)  # on the surface


def test_a_bare_mesh_without_a_mass_names_both_ways_to_give_one(stick_files):
    bare, _, _ = stick_files
    with pytest.raises(CandidateError, match="--mass") as err:
        load_candidate(bare, scale=0.001, up="y")
    assert "sidecar" in str(err.value)


def test_a_sidecar_or_tool_file_mass_is_used_as_stated_unless_weigh(stick_files):
    _, side, spec = stick_files
    cand = load_candidate(side)
    assert (cand.label, cand.declared_mass, cand.source) == ("my_stick", 0.45, "mesh file")
    assert load_candidate(side, weigh=True).declared_mass is None
    tool_file = load_candidate(spec)
    assert tool_file.declared_mass == 0.5 and tool_file.source == "tool file"
    assert load_candidate(spec, weigh=True).declared_mass is None
    with pytest.raises(CandidateError, match="states its mass"):
        load_candidate(spec, mass=0.3)
    with pytest.raises(CandidateError, match="states the mass"):
        load_candidate(side, mass=0.3)


def test_bad_candidates_are_refused_with_the_fix(tmp_path):
    with pytest.raises(UnknownNameError, match="hockey_stick"):
        load_candidate("hokey_stick")
    with pytest.raises(CandidateError, match="does not exist"):
        load_candidate(tmp_path / "nope.stl")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(CandidateError, match="unsupported"):
        load_candidate(tmp_path / "notes.txt")
    with pytest.raises(CandidateError, match="library object"):
        load_candidate("hockey_stick", mass=1.0)


def test_labels_are_made_unique_and_a_mass_nothing_uses_is_refused(stick_files):
    _, side, spec = stick_files
    scenes = candidate_scenes([side, side, "hockey_stick"], "pull", sensing=IDEAL)
    assert [s.label for s in scenes] == ["my_stick", "my_stick (2)", "hockey_stick"]
    with pytest.raises(CandidateError, match="no candidate"):
        candidate_scenes([spec, "hockey_stick"], "pull", mass=0.4)


def test_a_file_candidate_is_placed_and_seen_like_the_same_object_given_as_a_tool(
        stick_files, zoo_stick):
    # With its own keypoints (a sidecar), the file lays out exactly like the Tool: the two
    # realistic views agree to the file's millimetre rounding.
    _, side, _ = stick_files
    cand = load_candidate(side)
    views = []
    for tool in (cand.tool, zoo_stick):
        with SimulatedScene(tool, "pull", sensing=REALISTIC) as scene:
            views.append(observe(scene, seed=3))
    a, b = views
    assert abs(a.n_visible - b.n_visible) < 0.02 * b.n_visible
    np.testing.assert_allclose(a.camera.position, b.camera.position, atol=1e-3)
    assert abs(np.median(a.points[:, 0]) - np.median(b.points[:, 0])) < 0.005


def _toy_model(path):
    """A hand-written pull model (shaft length and mass causal), for the command line."""
    model = CausalModel("pull", "hockey_stick", "offline", (
        FeatureRecord("shaft_length", "geometric", "m", True, 1.0, 0.001, (0.3, 0.8),
                      {"low": {"value": 0.3, "slider": -0.4},
                       "high": {"value": 0.8, "slider": 1.0}}),
        FeatureRecord("mass", "physical", "kg", True, 1.0, 0.001, (0.05, 1.2),
                      {"low": {"value": 0.05, "slider": -1.0},
                       "high": {"value": 1.2, "slider": 0.3}})))
    return write_model(model, path)


def test_select_takes_mesh_and_tool_files_beside_library_names(tmp_path, stick_files,
                                                               capsys):
    bare, _, spec = stick_files
    model = _toy_model(tmp_path / "toy.json")
    code = main(["select", "--task", "pull", "--model", str(model), "--no-vlm", "--json",
                 "--full", "--objects", str(bare), str(spec), "hockey_stick",
                 "--mass", "0.4", "--scale", "0.001", "--up", "y"])
    assert code == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == {"stick", "stick_tool", "hockey_stick"}
    assert rows["stick_tool"]["mass"]["declared"] and rows["stick_tool"]["mass"]["kg"] == 0.5
    weighed = rows["stick"]["mass"]  # the bare mesh: lifted and weighed from torques
    assert "declared" not in weighed and not weighed["lower_bound"]
    assert weighed["kg"] == pytest.approx(0.4, abs=0.05)
    assert rows["stick"]["inferred"]["shaft_length"] == pytest.approx(
        rows["stick_tool"]["inferred"]["shaft_length"], abs=0.03)  # the same object, seen


def test_a_candidate_the_camera_cannot_see_is_reported_not_observed_and_ranked_last(
        tmp_path, black_object_scene):
    from toolanalogy_reasoner.perception import ObjectNotObservedError
    from toolanalogy_reasoner.pipeline import select
    from toolanalogy_reasoner.pipeline.results import NOT_OBSERVED

    unseen = black_object_scene("hockey_stick", "pull", sensing=REALISTIC, label="black_stick")
    with pytest.raises(ObjectNotObservedError, match="not visible"):
        observe(unseen, seed=0)
    selection = select(_toy_model(tmp_path / "toy.json"), objects=[unseen, "curtain_rod"],
                       seed=0, vlm=None)
    assert [c.name for c in selection.candidates] == ["curtain_rod", "black_stick"]
    last = selection.candidates[-1]
    assert not last.observed and not last.suitable and last.score == float("-inf")
    assert last.explanation.startswith(NOT_OBSERVED) and "not visible" in last.explanation
    assert last.inferred == {} and last.classification is None
    assert selection.candidates[0].observed  # the other candidate was seen and judged
    row = last.to_json(full=True)
    assert row["observed"] is False and row["score"] is None and row["chamfer"] is None
