"""Tests for editing/features.py, editing/programs.py and editing/editor.py.

Edit checks, for every source tool and every feature:

* sliders -1, -0.5, 0.5 and 1 move ``measure`` monotonically and by the documented amount
  (``feature.value(s)``) within 5% of the change;
* every part stays in contact with its parent (mesh gap < 1 mm);
* keypoints: which ones move is stated per feature in ``MOVES`` below. A keypoint not listed
  stays exactly where it was. A listed one moves either because it sits on the edited part
  (it keeps its relative position along that part and stays on it) or by propagation: it sits
  on a part that rides on the edited one (the blade on the end of a longer shaft) or that a
  constraint moves (the blade kept level with a thicker shaft's underside).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from toolanalogy_envs.assembly import Assembly, BowlShell, Box, Cylinder, Part, Sphere
from toolanalogy_envs.objects import make_tool
from toolanalogy_envs.tool import Tool
from toolanalogy_reasoner.editing import (
    EditError,
    contact_gaps,
    edit,
    editability_report,
    edited_mesh,
    feature_from_request,
    features_for,
    generic_features,
)
from toolanalogy_reasoner.errors import ReasonerError

SOURCES = ("hockey_stick", "wooden_spoon", "step_box")
SLIDERS = (-1.0, -0.5, 0.5, 1.0)
PAPER_FEATURES = {
    "hockey_stick": ["shaft_length", "shaft_diameter", "blade_length", "blade_shaft_angle",
                     "blade_thickness", "blade_width", "mass"],
    "wooden_spoon": ["handle_length", "handle_cross_section_thickness", "handle_to_head_angle",
                     "head_bowl_curvature", "head_length", "head_width", "mass"],
    "step_box": ["footprint_width", "footprint_depth", "overall_height", "top_surface_area",
                 "center_of_mass", "mass"],
}
# Keypoints each edit may move (all others must stay put), and why.
MOVES = {
    ("hockey_stick", "shaft_length"): {"grasp": "on the shaft",
                                       "contact": "blade rides on the end"},
    ("hockey_stick", "shaft_diameter"): {"contact": "blade kept level with the shaft underside"},
    ("hockey_stick", "blade_length"): {"contact": "on the blade"},
    ("hockey_stick", "blade_shaft_angle"): {"contact": "on the blade"},
    ("hockey_stick", "blade_thickness"): {"contact": "on the blade"},
    ("hockey_stick", "blade_width"): {"contact": "on the blade"},
    ("wooden_spoon", "handle_length"): {"grasp": "on the handle", "contact": "head rides on it"},
    ("wooden_spoon", "handle_to_head_angle"): {"contact": "on the head"},
    ("wooden_spoon", "head_length"): {"contact": "on the head (its tip)"},
    # The box stays centred in plan with its floor put: centred keypoints (top, contact,
    # footprint) stay unless the height changes; grasp is the middle of the near face.
    ("step_box", "footprint_depth"): {"grasp": "near face moves out"},
    ("step_box", "overall_height"): {"grasp": "mid-height of the near face",
                                     "top": "top face rises", "contact": "top face rises"},
    ("step_box", "top_surface_area"): {"grasp": "near face moves out"},
}


@pytest.fixture(scope="module")
def tools() -> dict[str, Tool]:
    return {name: make_tool(name) for name in SOURCES}


@pytest.fixture(scope="module")
def edited(tools):
    """{(tool, feature): {slider: edited tool}} for every source feature and test slider."""
    out = {}
    for name, tool in tools.items():
        for fname, feature in features_for(tool).items():
            out[(name, fname)] = {s: feature.apply(tool, s) for s in SLIDERS}
    return out


def _cases():
    return [(t, f) for t in SOURCES for f in PAPER_FEATURES[t]]


def test_source_tools_have_the_papers_feature_names(tools):
    for name, tool in tools.items():
        feats = features_for(tool)
        assert list(feats) == PAPER_FEATURES[name]
        for feature in feats.values():
            assert feature.kind in ("geometric", "physical")
            assert feature.lo < feature.hi
            assert feature.lo <= feature.source <= feature.hi
            assert feature.value(0.0) == feature.source


def test_definitions_match_the_source_geometry(tools):
    stick, spoon, box = (features_for(tools[n]) for n in SOURCES)
    assert stick["shaft_length"].source == pytest.approx(0.42)
    assert stick["shaft_diameter"].source == pytest.approx(0.024)
    assert stick["blade_shaft_angle"].source == pytest.approx(math.pi - 1.92)  # hooked back
    assert stick["blade_thickness"].source == pytest.approx(0.012)
    assert stick["blade_width"].source == pytest.approx(0.04)
    assert stick["mass"].source == pytest.approx(0.33)
    assert spoon["head_bowl_curvature"].source == pytest.approx(0.018)
    assert spoon["handle_cross_section_thickness"].source == pytest.approx(0.012)
    assert spoon["head_width"].source == pytest.approx(0.05)
    assert box["footprint_width"].source == pytest.approx(0.40)
    assert box["top_surface_area"].source == pytest.approx(0.16)
    assert box["center_of_mass"].source == pytest.approx(0.10)  # a solid box: half its height
    assert stick["blade_shaft_angle"].unit == "rad" and box["top_surface_area"].unit == "m^2"
    assert stick["mass"].kind == "physical" and stick["shaft_length"].kind == "geometric"


@pytest.mark.parametrize(("tool_name", "feature_name"), _cases())
def test_sliders_move_measure_monotonically_by_the_documented_amount(tools, edited, tool_name,
                                                                     feature_name):
    feature = features_for(tools[tool_name])[feature_name]
    measured = [feature.measure(edited[(tool_name, feature_name)][s]) for s in SLIDERS]
    values = [feature.measure(tools[tool_name])] + measured
    ordered = [measured[0], measured[1], values[0], measured[2], measured[3]]
    assert all(b > a for a, b in zip(ordered, ordered[1:], strict=False)), ordered
    for s, m in zip(SLIDERS, measured, strict=True):
        change = feature.value(s) - feature.source
        assert abs(m - feature.value(s)) <= 0.05 * abs(change), (s, m, feature.value(s))


@pytest.mark.parametrize(("tool_name", "feature_name"), _cases())
def test_parts_stay_in_contact_after_every_edit(edited, tool_name, feature_name):
    for s, tool in edited[(tool_name, feature_name)].items():
        for pair, gap in contact_gaps(tool).items():
            assert gap < 1e-3, (s, pair, gap)


@pytest.mark.parametrize(("tool_name", "feature_name"), _cases())
def test_keypoints_move_with_their_parts_and_only_them(tools, edited, tool_name, feature_name):
    source = tools[tool_name]
    moves = MOVES.get((tool_name, feature_name), {})
    for s, tool in edited[(tool_name, feature_name)].items():
        assert set(tool.keypoints) == set(source.keypoints)
        for name, point in tool.keypoints.items():
            if name not in moves:
                np.testing.assert_allclose(point, source.keypoints[name], atol=1e-9,
                                           err_msg=f"{name} moved at slider {s}")
            part, _ = tool.assembly.keypoints[name]
            mesh = tool.parts[part]
            inside = mesh.contains(point[None])[0]
            _, dist, _ = trimesh.proximity.closest_point(mesh, point[None])
            assert inside or dist[0] < 1e-6, f"{name} left its part {part!r} at slider {s}"
        for name in moves:
            assert not np.allclose(tool.keypoints[name], source.keypoints[name], atol=1e-6), \
                f"{name} should move ({moves[name]}) at slider {s}"


def test_blade_keypoint_rides_on_the_end_of_a_longer_shaft(tools):
    stick = tools["hockey_stick"]
    feature = features_for(stick)["shaft_length"]
    longer = feature.apply(stick, 0.5)
    delta = feature.value(0.5) - feature.source
    np.testing.assert_allclose(longer.keypoints["contact"] - stick.keypoints["contact"],
                               [delta, 0, 0], atol=1e-9)
    # The grasp is on the edited shaft: it keeps its fraction of the shaft's length.
    np.testing.assert_allclose(longer.keypoints["grasp"][0] / feature.value(0.5),
                               stick.keypoints["grasp"][0] / feature.source, atol=1e-9)


def test_thicker_shaft_keeps_the_blade_level_with_the_shaft_underside(tools):
    stick = tools["hockey_stick"]
    thick = edit(stick, {"shaft_diameter": 1.0})
    assert thick.parts["blade"].bounds[0, 2] == pytest.approx(thick.parts["shaft"].bounds[0, 2])
    assert thick.parts["shaft"].bounds[0, 2] == pytest.approx(-0.05)


def test_taller_box_grows_upwards_and_stays_centred(tools):
    box = tools["step_box"]
    tall = edit(box, {"overall_height": 1.0, "footprint_depth": 1.0})
    assert tall.mesh.bounds[0, 2] == pytest.approx(box.mesh.bounds[0, 2])
    assert tall.keypoints["top"][2] == pytest.approx(0.5)
    np.testing.assert_allclose(tall.mesh.bounds.mean(axis=0)[:2], box.mesh.bounds.mean(axis=0)[:2],
                               atol=1e-9)


def test_center_of_mass_edit_keeps_the_outside_and_moves_the_simulated_com(tools):
    box = tools["step_box"]
    feature = features_for(box)["center_of_mass"]
    low = feature.apply(box, -1.0)
    np.testing.assert_allclose(low.mesh.bounds, box.mesh.bounds, atol=1e-9)
    assert feature.measure(low) < feature.source - 0.02
    assert low.mass == box.mass
    com, _ = low.inertia()  # what the simulator uses (scene.add_tool)
    assert com[2] == pytest.approx(feature.value(-1.0), rel=1e-6)
    assert features_for(box)["top_surface_area"].measure(low) == pytest.approx(0.16)


def test_several_features_at_once_are_order_independent(tools):
    stick = tools["hockey_stick"]
    a = edit(stick, {"shaft_length": 0.5, "blade_shaft_angle": -0.5, "shaft_diameter": 0.3,
                     "mass": 1.0})
    b = edit(stick, {"mass": 1.0, "shaft_diameter": 0.3, "blade_shaft_angle": -0.5,
                     "shaft_length": 0.5})
    assert a.content_hash == b.content_hash
    feats = features_for(stick)
    for name, s in {"shaft_length": 0.5, "blade_shaft_angle": -0.5, "shaft_diameter": 0.3,
                    "mass": 1.0}.items():
        assert feats[name].measure(a) == pytest.approx(feats[name].value(s), rel=1e-9)
    assert a.name == "hockey_stick[shaft_length=+0.50,blade_shaft_angle=-0.50," \
                     "shaft_diameter=+0.30,mass=+1.00]"
    assert a.metadata["edits"]["mass"] == 1.0 and a.metadata["edited_from"] == "hockey_stick"


def test_top_area_wins_over_footprint_and_keeps_the_ratio(tools):
    box = tools["step_box"]
    feats = features_for(box)
    out = edit(box, {"footprint_width": 1.0, "top_surface_area": -0.5})
    assert feats["top_surface_area"].measure(out) == pytest.approx(feats["top_surface_area"]
                                                                   .value(-0.5))
    ext = out.extent
    assert ext[1] / ext[0] == pytest.approx(0.80 / 0.40)


def test_an_edited_tool_is_a_valid_simulator_tool(tools):
    spoon = tools["wooden_spoon"]
    out = edit(spoon, {"head_bowl_curvature": 1.0, "handle_to_head_angle": -1.0})
    assert out.primitives is not None and len(out.collision_shapes()) > 1
    assert out.content_hash != spoon.content_hash
    assert out.describe()["parts"] == ["handle", "head"]


def test_slider_and_value_round_trip(tools):
    feature = features_for(tools["hockey_stick"])["blade_length"]
    for s in (-1.0, -0.3, 0.0, 0.7, 1.0):
        assert feature.slider(feature.value(s)) == pytest.approx(s)
    assert feature.value(-1) == feature.lo and feature.value(1) == feature.hi
    assert feature.slider(10.0) == 1.0  # clipped to the range


# ----------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("slider", [1.5, -1.01, float("nan"), float("inf"), "0.5", True, None])
def test_a_bad_slider_is_refused(tools, slider):
    with pytest.raises(EditError, match=r"slider"):
        edit(tools["hockey_stick"], {"shaft_length": slider})


def test_edit_errors_are_reasoner_value_errors():
    assert issubclass(EditError, ReasonerError) and issubclass(EditError, ValueError)


def test_an_unknown_feature_name_lists_the_valid_ones(tools):
    with pytest.raises(EditError, match=r"no feature 'handle_length'.*shaft_length"):
        edit(tools["hockey_stick"], {"handle_length": 0.5})


def test_a_feature_on_a_missing_part_is_refused(tools):
    with pytest.raises(EditError, match=r"no part 'head'.*shaft, blade"):
        feature_from_request(tools["hockey_stick"], {"part": "head", "edit": "scale_length"})


def test_an_operation_the_shape_cannot_do_is_refused(tools):
    with pytest.raises(EditError, match=r"Cylinder.*cannot do 'bowl_depth'.*scale_length"):
        feature_from_request(tools["hockey_stick"], {"part": "shaft", "edit": "bowl_depth"})
    with pytest.raises(EditError, match=r"cannot do 'rotate'"):
        feature_from_request(tools["hockey_stick"], {"part": "shaft", "edit": "rotate"})
    with pytest.raises(EditError, match=r"unknown edit 'twist'.*scale_length"):
        feature_from_request(tools["hockey_stick"], {"part": "shaft", "edit": "twist"})


def test_a_non_finite_range_is_refused(tools):
    with pytest.raises(EditError, match=r"finite"):
        feature_from_request(tools["hockey_stick"],
                             {"part": "blade", "edit": "length", "range": [0.1, float("inf")]})


def test_a_range_that_excludes_the_source_is_refused(tools):
    with pytest.raises(EditError, match=r"source value .* must lie in its range"):
        feature_from_request(tools["hockey_stick"],
                             {"part": "blade", "edit": "length", "range": [0.3, 0.5]})


def test_a_tool_without_parts_cannot_be_edited_geometrically(tools):
    stick = tools["hockey_stick"]
    bare = Tool.from_trimesh(stick.mesh, mass=0.3, keypoints=dict(stick.keypoints), name="bare")
    with pytest.raises(EditError, match=r"no part tree.*segment"):
        feature_from_request(bare, {"part": "shaft", "edit": "length"})
    heavy = edit(bare, {feature_from_request(bare, {"edit": "mass"}): 1.0})  # mass still works
    assert heavy.mass == pytest.approx(3.0)


# ----------------------------------------------------------------------------- requests
def test_a_request_maps_to_the_tools_own_feature(tools):
    stick = tools["hockey_stick"]
    feats = features_for(stick)
    assert feature_from_request(stick, {"part": "blade", "edit": "scale_length"}) == \
        feats["blade_length"]
    assert feature_from_request(stick, {"part": "hockeystick_blade", "edit": "angle"}) == \
        feats["blade_shaft_angle"]
    text = {"part": "hockeystick_shaft", "edit_request": "Make the shaft longer along its axis"}
    assert feature_from_request(stick, text) == feats["shaft_length"]
    assert feature_from_request(stick, "blade.width") == feats["blade_width"]


def test_a_request_without_a_table_row_gets_a_default_range(tools):
    stick = tools["hockey_stick"]
    feature = feature_from_request(stick, {"part": "blade", "edit": "scale_cross_section"})
    assert feature.name == "blade_cross_section"
    assert (feature.lo, feature.hi) == pytest.approx((0.4 * 0.012, 2.5 * 0.012))
    out = feature.apply(stick, 1.0)
    assert feature.measure(out) == pytest.approx(0.03)
    assert max(contact_gaps(out).values()) < 1e-3


def test_generic_features_cover_the_part_graph(tools):
    feats = generic_features(tools["wooden_spoon"])
    assert {"handle_length", "head_bowl_curvature", "handle_to_head_angle", "mass"} <= set(feats)
    box = generic_features(tools["step_box"])
    assert {"footprint_width", "overall_height", "top_surface_area", "center_of_mass"} <= set(box)


def test_editability_report_counts_refusals_with_reasons(tools):
    requests = [
        {"part": "blade", "edit": "scale_length"},
        {"part": "shaft", "edit": "diameter"},
        {"part": "blade", "edit": "rotate"},
        {"edit": "mass"},
        {"part": "grip_tape", "edit": "scale_length"},        # no such part
        {"part": "shaft", "edit": "bowl_depth"},              # a Cylinder has no bowl
        {"part": "blade", "edit_request": "make it glow"},    # no operation
        {"tool": "wooden_spoon", "part": "head", "edit": "curvature"},
    ]
    n_ok, n_refused, rate, reasons = editability_report(requests, tools["hockey_stick"])
    assert (n_ok, n_refused) == (5, 3)
    assert rate == pytest.approx(3 / 8)
    messages = " | ".join(m for _, m in reasons)
    assert "grip_tape" in messages and "bowl_depth" in messages and "glow" in messages


def test_editability_dry_run_refuses_an_edit_the_shape_cannot_take():
    # A capsule cannot get shorter than its diameter (4 cm): a requested range reaching below
    # that cannot be realised, and the dry run says so. The default range stops short of it.
    from toolanalogy_envs.assembly import Capsule

    rod = Assembly([Part("rod", Capsule(radius=0.02, length=0.1)),
                    Part("tip", Sphere(0.02), parent="rod")],
                   {"grasp": ("rod", (0.5, 0, 0)), "contact": ("tip", (1, 0, 0))})
    tool = Tool.from_assembly(rod, mass=0.2, name="capsule_rod")
    report = editability_report([{"part": "rod", "edit": "length", "range": [0.03, 0.2]},
                                 {"part": "rod", "edit": "length"}], tool)
    assert (report.n_ok, report.n_refused) == (1, 1)
    assert "cannot realise" in report.reasons[0][1] and "shorter than its diameter" in \
        report.reasons[0][1]
    assert feature_from_request(tool, {"part": "rod", "edit": "length"}).lo > 0.04


# ----------------------------------------------------------------------------- other shapes
def test_edits_work_on_a_hand_built_tree_with_a_bowl_and_a_chain():
    """A three-part chain (handle -> neck -> bowl): edits propagate down the chain."""
    parts = [Part("handle", Cylinder(0.01, 0.2)),
             Part("neck", Box((0.05, 0.02, 0.01)), parent="handle", rpy=(0, 0.3, 0)),
             Part("bowl", BowlShell(0.08, 0.06, 0.02), parent="neck")]
    tool = Tool.from_assembly(Assembly(parts, {"grasp": ("handle", (0.3, 0, 0)),
                                               "contact": ("bowl", (1, 0, 0))}),
                              mass=0.1, name="ladle")
    feats = generic_features(tool)
    assert feats["handle_to_neck_angle"].source == pytest.approx(math.pi - 0.3)
    out = edit(tool, {"handle_length": 1.0, "neck_to_bowl_angle": -1.0, "bowl_bowl_depth": 1.0})
    assert feats["handle_length"].measure(out) == pytest.approx(feats["handle_length"].hi)
    assert feats["neck_to_bowl_angle"].measure(out) == pytest.approx(
        feats["neck_to_bowl_angle"].lo)
    assert max(contact_gaps(out).values()) < 1e-3
    # The straight neck->bowl joint bends about the fallback hinge (parent z).
    bowl_axis = out.assembly.world_transforms()["bowl"][:3, 0]
    neck_axis = out.assembly.world_transforms()["neck"][:3, 0]
    assert np.dot(bowl_axis, neck_axis) == pytest.approx(math.cos(math.pi - feats[
        "neck_to_bowl_angle"].lo))


def test_measures_work_from_named_meshes_without_a_tree(tools):
    stick = tools["hockey_stick"]
    bare = Tool.from_trimesh(stick.mesh, mass=0.3, keypoints=dict(stick.keypoints), name="bare",
                             parts=dict(stick.parts))
    feats = features_for(stick)
    assert feats["shaft_length"].measure(bare) == pytest.approx(0.42, abs=2e-3)
    assert feats["blade_shaft_angle"].measure(bare) == pytest.approx(math.pi - 1.92, abs=0.02)
    assert feats["blade_width"].measure(bare) == pytest.approx(0.04, abs=1e-3)


def test_reach_measures_agree_with_the_librarys_ground_truth(tools):
    """The box features measure any platform the way the library's ground truth does."""
    from toolanalogy_reasoner.segmentation import library_tools

    platforms = library_tools("reach")
    if not platforms:
        pytest.skip("the object library is not available")
    feats = features_for(tools["step_box"])
    for tool in platforms:
        truth = tool.metadata["ground_truth"]
        for name, feature in feats.items():
            assert feature.measure(tool) == pytest.approx(truth[name], rel=1e-6, abs=1e-9), \
                (tool.name, name)


@pytest.mark.parametrize("name", ["hockey_stick", "wooden_spoon", "step_box"])
def test_edited_mesh_is_the_edited_tools_surface(name):
    """The search's cheap path (no Tool built) gives exactly the edited tool's vertices and
    faces, for single and combined edits of every feature, and refuses what edit() refuses."""
    tool = make_tool(name)
    table = features_for(tool)
    rng = np.random.default_rng(3)
    geometric = [f for f in table.values() if f.kind == "geometric"]
    settings = [[(f, s)] for f in geometric for s in (-1.0, 0.5)]
    settings += [[(f, float(rng.uniform(-1, 1))) for f in geometric[:4]] for _ in range(5)]
    for items in settings:
        try:
            edited = edit(tool, dict(items))
        except ReasonerError as exc:
            with pytest.raises(type(exc)):
                edited_mesh(tool, items)
            continue
        mesh = edited_mesh(tool, items)
        assert np.array_equal(mesh.faces, edited.mesh.faces)
        assert np.array_equal(mesh.vertices, edited.mesh.vertices)
    # A mass edit leaves the surface as it is.
    mass = next(f for f in table.values() if f.operation == "mass")
    assert edited_mesh(tool, [(mass, 0.5)]) is tool.mesh
