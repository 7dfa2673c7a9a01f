"""Tests for segmentation/segmenter.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from toolanalogy_envs.assembly import Assembly, Box, Cylinder, Part, Sphere
from toolanalogy_envs.objects import make_tool
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing import edit, generic_features
from toolanalogy_reasoner.segmentation import (
    SegmentationError,
    ground_truth_classes,
    role_class,
    score_segmentation,
    score_tool,
    segment_mesh,
    segment_tool,
    segmentation_accuracy,
)


@pytest.fixture(scope="module")
def stick() -> Tool:
    return make_tool("hockey_stick")


@pytest.fixture(scope="module")
def spoon() -> Tool:
    return make_tool("wooden_spoon")


def _tool(parts, keypoints, name, roles=None) -> Tool:
    tool = Tool.from_assembly(Assembly(parts, keypoints), mass=1.0, name=name)
    if roles:
        import dataclasses

        tool = dataclasses.replace(tool, metadata={"part_roles": roles})
    return tool


# ----------------------------------------------------------------------------- the sources
def test_hockey_stick_splits_into_shaft_and_blade_at_the_heel(stick):
    seg = segment_mesh(stick.mesh, grasp=stick.keypoints["grasp"])
    assert seg.roles == ["shaft", "blade"] and seg.kind == "stick"
    assert seg.boundary_t == pytest.approx(0.42, abs=0.03)  # the shaft is 42 cm long
    score = score_tool(stick)
    assert score.correct and score.true_classes == ("handle", "head")
    assert min(score.iou.values()) > 0.85


def test_wooden_spoon_splits_into_handle_and_head(spoon):
    seg = segment_mesh(spoon.mesh, grasp=spoon.keypoints["grasp"])
    assert seg.roles == ["handle", "head"]
    score = score_tool(spoon)
    assert score.correct and min(score.iou.values()) > 0.85


def test_the_grasp_keypoint_is_optional_and_the_result_deterministic(stick):
    a = segment_mesh(stick.mesh)
    b = segment_mesh(stick.mesh)
    assert a.roles == ["shaft", "blade"]
    assert np.array_equal(a.labels, b.labels)


def test_a_segmented_bare_mesh_can_be_edited(stick):
    bare = Tool.from_trimesh(stick.mesh, mass=stick.mass, keypoints=dict(stick.keypoints),
                             name="downloaded_stick")
    assert not bare.parts
    tool = segment_tool(bare)
    assert set(tool.parts) == {"shaft", "blade"}
    np.testing.assert_allclose(tool.assembly.keypoints_in_tool_frame()["contact"],
                               stick.keypoints["contact"], atol=1e-9)
    feats = generic_features(tool)
    assert feats["shaft_length"].source == pytest.approx(0.42, abs=0.02)
    assert feats["shaft_to_blade_angle"].source == pytest.approx(math.pi - 1.92, abs=0.1)
    longer = edit(tool, {"shaft_length": 1.0})
    assert feats["shaft_length"].measure(longer) == pytest.approx(feats["shaft_length"].hi)


# ----------------------------------------------------------------------------- other shapes
def test_an_l_hook_of_square_bars_is_a_shaft_and_a_blade():
    parts = [Part("bar", Box((0.5, 0.02, 0.02))),
             Part("hook", Box((0.15, 0.02, 0.02)), parent="bar", rpy=(0, 0, math.pi / 2))]
    tool = _tool(parts, {"grasp": ("bar", (0.1, 0, 0)), "contact": ("hook", (1, 0, 0))}, "hook",
                 roles={"bar": "shaft", "hook": "hook"})
    assert score_tool(tool).correct
    assert segment_mesh(tool.mesh).roles == ["shaft", "blade"]


def test_a_straight_rod_with_knobs_is_one_handle():
    parts = [Part("rod", Cylinder(0.008, 0.8)),
             Part("knob_a", Sphere(0.02), parent="rod", anchor=(0, 0, 0), offset=(-0.04, 0, 0)),
             Part("knob_b", Sphere(0.02), parent="rod")]
    tool = _tool(parts, {"grasp": ("rod", (0.1, 0, 0)), "contact": ("rod", (1, 0, 0))}, "rod",
                 roles={"rod": "rod", "knob_a": "finial", "knob_b": "finial"})
    seg = segment_mesh(tool.mesh)
    assert seg.roles == ["handle"] and seg.kind == "rod"
    assert score_tool(tool).correct


def test_a_table_is_a_top_on_legs():
    top = Part("top", Box((0.6, 0.4, 0.03)), offset=(-0.3, 0, 0.385))  # z in [0.37, 0.40]
    legs = [Part(f"leg{i}", Box((0.04, 0.04, 0.37)), parent="top", anchor=(0, 0, 0),
                 offset=(x0 + 0.3, yc, 0.185 - 0.385))
            for i, (x0, yc) in enumerate([(-0.3, -0.18), (-0.3, 0.18), (0.26, -0.18),
                                          (0.26, 0.18)])]
    tool = _tool([top, *legs], {"grasp": ("top", (0, 0, 0)), "contact": ("top", (0.5, 0, 1))},
                 "table", roles={"top": "top", **{f"leg{i}": "leg" for i in range(4)}})
    seg = segment_mesh(tool.mesh)
    assert set(seg.roles) == {"top", "legs"} and seg.kind == "platform"
    assert score_tool(tool).correct


def test_an_open_box_is_a_floor_and_walls_and_a_closed_one_a_body():
    t, size = 0.01, (0.4, 0.3, 0.25)
    floor = Part("floor", Box((size[0], size[1], t)), offset=(-size[0] / 2, 0, t / 2))
    walls = [Part("wall_l", Box((size[0], t, size[2] - t)), "floor", anchor=(0, 1, 1),
                  offset=(0, -t / 2, (size[2] - t) / 2)),
             Part("wall_r", Box((size[0], t, size[2] - t)), "floor", anchor=(0, -1, 1),
                  offset=(0, t / 2, (size[2] - t) / 2)),
             Part("wall_n", Box((t, size[1] - 2 * t, size[2] - t)), "floor", anchor=(0, 0, 1),
                  offset=(0, 0, (size[2] - t) / 2)),
             Part("wall_f", Box((t, size[1] - 2 * t, size[2] - t)), "floor", anchor=(1, 0, 1),
                  offset=(-t, 0, (size[2] - t) / 2))]
    kps = {"grasp": ("wall_n", (0.5, 0, 0)), "contact": ("floor", (0.5, 0, 1))}
    crate = _tool([floor, *walls], kps, "crate",
                  roles={"floor": "floor", **{w.name: "wall" for w in walls}})
    seg = segment_mesh(crate.mesh)
    assert set(seg.roles) == {"floor", "walls"} and seg.kind == "container"
    assert score_tool(crate).correct
    block = _tool([Part("box", Box(size), offset=(-0.2, 0, size[2] / 2))],
                  {"grasp": ("box", (0, 0, 0)), "contact": ("box", (0.5, 0, 1))}, "block")
    assert segment_mesh(block.mesh).roles == ["body"]
    assert score_tool(block).correct


# ----------------------------------------------------------------------------- the score
def test_the_score_of_a_hand_labelled_case():
    truth = np.array(["handle"] * 6 + ["head"] * 4, dtype=object)
    pred = np.array(["handle"] * 5 + ["head"] * 5, dtype=object)
    score = score_segmentation(truth, pred)
    assert score.iou == pytest.approx({"handle": 5 / 6, "head": 4 / 5})
    assert score.correct
    # A missing class is wrong however good the overlap.
    assert not score_segmentation(truth, np.array(["handle"] * 10, dtype=object)).correct
    # The right classes with a poor overlap are wrong: head IoU = 1 / 7.
    pred = np.array(["handle"] * 3 + ["head"] * 3 + ["handle"] * 3 + ["head"], dtype=object)
    bad = score_segmentation(truth, pred)
    assert bad.iou["head"] == pytest.approx(1 / 7) and not bad.correct
    with pytest.raises(SegmentationError, match="two"):
        score_segmentation(truth, pred[:5])


def test_role_names_map_to_classes():
    assert role_class("shaft") == role_class("handle") == "handle"
    assert role_class("blade") == role_class("crook") == role_class("hook_3") == "head"
    assert role_class("leg") == "legs" and role_class("ferrule") == "ferrule"


def test_ground_truth_merges_details_and_tiny_parts_into_their_parents():
    shaft = Part("shaft", Cylinder(0.01, 0.5))
    parts = [shaft,
             Part("ferrule", Cylinder(0.011, 0.03), parent="shaft", anchor=(0, 0, 0)),
             Part("blade", Box((0.2, 0.01, 0.04)), parent="shaft", rpy=(0, 0, 2.0)),
             Part("tag", Box((0.01, 0.01, 0.01)), parent="blade", anchor=(0.5, 1, 0))]
    roles = {"shaft": "shaft", "ferrule": "ferrule", "blade": "blade", "head": "head",
             "tag": "head"}
    tool = _tool(parts, {"grasp": ("shaft", (0.1, 0, 0)), "contact": ("blade", (1, 0, 0))},
                 "stick", roles=roles)
    points, classes = ground_truth_classes(tool)
    assert set(classes) == {"handle", "head"}  # the ferrule (a detail) joined the shaft
    near_ferrule = points[:, 0] < 0.02
    assert set(classes[near_ferrule]) == {"handle"}


def test_accuracy_is_the_fraction_segmented_correctly(stick):
    # A plain rod whose "true" parts claim a blade: the segmenter (rightly) sees one handle,
    # so this object counts as wrong and the accuracy over the two is 1/2.
    rod = _tool([Part("shaft", Cylinder(0.01, 0.3)),
                 Part("blade", Cylinder(0.01, 0.3), parent="shaft")],
                {"grasp": ("shaft", (0.1, 0, 0)), "contact": ("blade", (1, 0, 0))}, "rod")
    accuracy, scores = segmentation_accuracy([stick, rod])
    assert accuracy == 0.5
    assert [s.correct for s in scores] == [True, False]
    assert scores[1].predicted_classes == ("handle",)


def test_bad_meshes_are_refused():
    with pytest.raises(SegmentationError, match="empty"):
        segment_mesh(trimesh.Trimesh())
    mesh = trimesh.creation.box()
    mesh.vertices[0] = np.nan
    with pytest.raises(SegmentationError, match="NaN"):
        segment_mesh(mesh)
    with pytest.raises(SegmentationError, match="no tools"):
        segmentation_accuracy([])
