"""Tests for classify/chamfer.py (and transfer.py, which works on its results).

The objects are the real source tool, the hockey stick, edited by the real semantic editor to
random causal sliders the classifier never saw, placed on the table at a random yaw and
position, and observed from one camera through a render-free depth view
(:func:`~toolanalogy_reasoner.geometry.synthetic_view`: a point z-buffer, 1 mm noise).

Tolerance on the inferred values. A working range comes from a discovery sweep of 10 values
across the feature's edit range, so its boundaries are only known to one sweep step,
``(hi - lo) / 9``: 7.8 cm of shaft length, 17.8 deg of blade angle. An inference error below
one step can only change a suitability call for objects within one step of a boundary, where
the sweep itself cannot tell. So every held-out object must be recovered within one step, and
90% of them within half a step (the resolution of the paper's 11-value search is a fifth of
the slider range, coarser than both).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolanalogy_envs import make_tool
from toolanalogy_reasoner.classify.chamfer import (
    ChamferClassifier,
    ClassificationError,
    FitConfig,
    FitResult,
    format_range,
    format_value,
)
from toolanalogy_reasoner.discovery import CausalModel, FeatureRecord
from toolanalogy_reasoner.editing import edit, features_for
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.geometry import (
    EmptyCloudError,
    NonFiniteCloudError,
    rotation_z,
    synthetic_view,
)
from toolanalogy_reasoner.transfer import TransferError, place_keypoints, transfer_keypoints

CAMERA = np.array([1.2, -0.8, 1.0])  # [m] above and to the side of the table
CAUSAL = ("shaft_length", "blade_shaft_angle")
RANGES = {"shaft_length": (0.30, 0.70), "blade_shaft_angle": (0.60, 2.00), "mass": (0.1, 2.0)}
N_HELD_OUT = 30


@pytest.fixture(scope="module")
def stick():
    return make_tool("hockey_stick")


@pytest.fixture(scope="module")
def features(stick):
    return features_for(stick)


@pytest.fixture(scope="module")
def classifier(stick, features):
    clf = ChamferClassifier(stick, features, RANGES)
    clf.prepare()
    return clf


def _observe(tool, rng, *, noise=0.001):
    """Place ``tool`` at a random yaw and table position and take a partial view of it."""
    pose = np.eye(4)
    pose[:3, :3] = rotation_z(rng.uniform(-math.pi, math.pi))
    pose[:3, 3] = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.0]
    mesh = tool.mesh.copy()
    mesh.apply_transform(pose)
    return synthetic_view(mesh, CAMERA, 1024, rng, noise=noise), pose


@pytest.fixture(scope="module")
def held_out(stick, features):
    """30 edited sticks with sliders drawn here (seed 2024), their clouds and poses."""
    rng = np.random.default_rng(2024)
    out = []
    for _ in range(N_HELD_OUT):
        sliders = {name: float(rng.uniform(-1.0, 1.0)) for name in CAUSAL}
        truth = edit(stick, {features[n]: s for n, s in sliders.items()})
        cloud, pose = _observe(truth, rng)
        out.append((truth, cloud, pose))
    return out


@pytest.fixture(scope="module")
def held_out_results(classifier, held_out):
    return [classifier.classify(cloud, camera=CAMERA, mass=0.33) for _, cloud, _ in held_out]


def _step(feature) -> float:
    return (feature.hi - feature.lo) / 9.0


def test_fast_fit_recovers_every_causal_feature_of_held_out_tools(features, held_out,
                                                                   held_out_results):
    errors = {n: [] for n in CAUSAL}
    for (truth, _, _), result in zip(held_out, held_out_results, strict=True):
        for name in CAUSAL:
            errors[name].append(abs(result.inferred[name] - features[name].measure(truth)))
    for name in CAUSAL:
        err = np.asarray(errors[name])
        step = _step(features[name])
        assert err.max() < step, f"{name}: worst error {err.max():.4g} >= one sweep step"
        assert np.quantile(err, 0.9) < step / 2, f"{name}: 90th percentile {err} too large"


def test_joint_fit_recovers_every_causal_feature_of_held_out_tools(features, held_out,
                                                                    classifier):
    """The joint Gauss-Newton search meets the fast optimiser's tolerance on the same 30
    sticks, with far fewer live edits than the paper's search."""
    errors = {n: [] for n in CAUSAL}
    for truth, cloud, _ in held_out:
        fit = classifier.fit(cloud, camera=CAMERA, method="joint")
        assert fit.method == "joint"
        assert fit.edits < 60
        for name in CAUSAL:
            true = features[name].measure(truth)
            errors[name].append(abs(features[name].measure(fit.tool) - true))
    for name in CAUSAL:
        err = np.asarray(errors[name])
        step = _step(features[name])
        assert err.max() < step, f"{name}: worst error {err.max():.4g} >= one sweep step"
        assert np.quantile(err, 0.9) < step / 2, f"{name}: 90th percentile {err} too large"


def test_the_joint_fit_is_deterministic(classifier, held_out):
    _, cloud, _ = held_out[5]
    a = classifier.fit(cloud, camera=CAMERA, method="joint")
    b = classifier.fit(cloud, camera=CAMERA, method="joint")
    assert a.sliders == b.sliders
    np.testing.assert_array_equal(a.transform, b.transform)


def test_an_editor_that_changes_the_faces_sends_the_joint_fit_to_the_sequential_search(
        stick, features, held_out):
    """The joint search's fixed samples need every edit to keep the source's faces; an editor
    that reorders them for some settings gets the sequential search (and says so)."""
    import dataclasses

    import trimesh

    def reordering(tool, sliders):
        edited = edit(tool, sliders)
        if not any(s > 0 for s in sliders.values()):
            return edited
        mesh = trimesh.Trimesh(edited.mesh.vertices, edited.mesh.faces[::-1], process=False)
        return dataclasses.replace(edited, mesh=mesh)

    clf = ChamferClassifier(stick, features, RANGES, editor=reordering)
    fit = clf.fit(held_out[0][1], camera=CAMERA, method="joint")
    assert fit.method == "sequential"


def test_suitability_agrees_with_the_true_values_away_from_boundaries(features, held_out,
                                                                      held_out_results):
    agree = 0
    for (truth, _, _), result in zip(held_out, held_out_results, strict=True):
        values = {n: features[n].measure(truth) for n in CAUSAL}
        truly = all(RANGES[n][0] <= v <= RANGES[n][1] for n, v in values.items())
        agree += truly == result.suitable
        if truly != result.suitable:  # only objects the sweep could not resolve
            near = [min(abs(v - RANGES[n][0]), abs(v - RANGES[n][1])) < _step(features[n])
                    for n, v in values.items()]
            assert any(near), f"misclassified far from every boundary: {values}"
    assert agree >= 0.9 * N_HELD_OUT


def test_explanations_name_the_deciding_feature(held_out_results):
    for result in held_out_results:
        assert result.deciding_feature in result.explanation
        if result.suitable:
            assert result.explanation.startswith("suitable:")
        else:
            v = result.violations[0]
            assert result.explanation.startswith(f"rejected: {v.feature} ")
            assert "outside the working range" in result.explanation


def test_a_bent_back_blade_is_rejected_by_its_angle(stick, features, classifier):
    truth = edit(stick, {features["blade_shaft_angle"]: -0.95})  # 0.4 rad, far below 0.6
    cloud, _ = _observe(truth, np.random.default_rng(7))
    result = classifier.classify(cloud, camera=CAMERA, mass=0.33, name="bent stick")
    assert not result.suitable
    assert result.deciding_feature == "blade_shaft_angle"
    assert result.explanation.startswith("rejected: blade_shaft_angle ")
    assert "° outside the working range 34°–115°" in result.explanation
    assert result.to_json()["name"] == "bent stick"


def test_mass_is_checked_separately_from_the_cloud(stick, classifier):
    cloud, _ = _observe(stick, np.random.default_rng(8))
    heavy = classifier.classify(cloud, camera=CAMERA, mass=6.0)
    assert not heavy.suitable
    assert heavy.deciding_feature == "mass"
    assert "mass 6.00 kg outside the working range 0.10–2.00 kg" in heavy.explanation
    unknown = classifier.classify(cloud, camera=CAMERA)
    assert unknown.suitable and unknown.unchecked == ("mass",)
    assert "not checked: mass" in unknown.explanation


def test_sequential_search_is_the_paper_procedure_and_slower(stick, features, classifier,
                                                             held_out):
    truth, cloud, _ = held_out[0]
    fast = classifier.fit(cloud, camera=CAMERA, method="fast")
    slow = classifier.fit(cloud, camera=CAMERA, method="sequential")
    cfg = classifier.config
    # One live edit per candidate: the paper's grid for each feature, twice.
    assert slow.edits >= cfg.passes * len(CAUSAL) * (cfg.grid_values - 1)
    # The fast optimiser edits live only in its short final refinement.
    assert fast.edits < slow.edits / 3
    for name in CAUSAL:
        err = abs(features[name].measure(slow.tool) - features[name].measure(truth))
        assert err < 2 * _step(features[name])


def test_the_fast_lattice_spans_the_judged_sliders_only(stick, features, classifier):
    """With nuisance sliders, the fast optimiser's lattice spans the judged sliders and holds
    the nuisance ones at the source value, as the sequential search's start lattice does. Over
    all six fitted sliders the node cap would leave two levels per slider, the edit range's
    ends, and no node near the source. Sticks edited in their causal sliders (drawn here, seed
    31) are found within a sweep step."""
    clf = ChamferClassifier(stick, features, RANGES, config=FitConfig(nuisance=True),
                            nuisance_features=("blade_length", "shaft_diameter",
                                               "blade_width", "blade_thickness"))
    np.testing.assert_array_equal(clf.lattice_levels(), classifier.lattice_levels())
    rng = np.random.default_rng(31)
    for _ in range(3):
        truth = edit(stick, {features[n]: float(rng.uniform(-1.0, 1.0)) for n in CAUSAL})
        cloud, _ = _observe(truth, rng)
        fit = clf.fit(cloud, camera=CAMERA, method="fast")
        for name in CAUSAL:
            err = abs(features[name].measure(fit.tool) - features[name].measure(truth))
            assert err < _step(features[name]), (name, err)


def test_nuisance_sliders_keep_a_different_blade_from_biasing_the_causal_values(stick,
                                                                               features):
    """Sticks that also differ from the source in two non-causal features (blade length and
    shaft diameter, drawn over their whole edit range): held at the source value, those
    leave the causal sliders to absorb the difference; fitted as nuisance sliders they do
    not. The median causal error must halve and stay under 0.15 sweep steps, and every fit
    must match its cloud better. (One of the six sticks, a 3 cm blade, ends in a wrong
    valley either way: 2.6 / 5.0 steps off without nuisance sliders, 1.5 / 4.1 with.)"""
    rng = np.random.default_rng(77)
    nuisance = ("blade_length", "shaft_diameter")
    plain = ChamferClassifier(stick, features, RANGES)
    fitted = ChamferClassifier(stick, features, RANGES, nuisance_features=nuisance)
    assert fitted.fit_features == (*CAUSAL, *nuisance)
    errors: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(6):
        sliders = {name: float(rng.uniform(-1.0, 1.0)) for name in (*CAUSAL, *nuisance)}
        truth = edit(stick, {features[n]: s for n, s in sliders.items()})
        cloud, pose = _observe(truth, rng)
        support = float(truth.mesh.copy().apply_transform(pose).bounds[0, 2])
        costs = []
        for with_nuisance, clf in ((False, plain), (True, fitted)):
            fit = clf.fit(cloud, camera=CAMERA, method="sequential", support_height=support)
            costs.append(fit.chamfer)
            errors[with_nuisance] += [
                abs(features[n].measure(fit.tool) - features[n].measure(truth)) / _step(features[n])
                for n in CAUSAL]
            assert set(clf.decide(fit, mass=0.33).inferred) == {*CAUSAL, "mass"}  # judged
        assert costs[1] < costs[0]
    before, after = np.median(errors[False]), np.median(errors[True])
    assert after < 0.5 * before and after < 0.15, (before, after)


def test_racing_the_starts_finds_spoons_whose_best_start_node_misleads():
    """Spoons that differ from the source in the causal and the nuisance sliders (drawn here,
    seed 5). The lattice nodes hold the nuisance sliders at the source value, so the node with
    the lowest aligned cost can lie far from the object's causal sliders; the race (one short
    refinement of the best 24 nodes, ``FitConfig.race_starts``) ranks them after that
    refinement. Measured on two of the five: without it 6.9 sweep steps off (bowl curvature),
    with it 0.6-0.7 steps, at a lower cost."""
    spoon = make_tool("wooden_spoon")
    feats = features_for(spoon)
    causal = ("head_bowl_curvature", "handle_to_head_angle", "handle_length",
              "handle_cross_section_thickness")
    nuisance = ("head_width", "head_length")
    ranges = {n: (feats[n].lo, feats[n].hi) for n in causal}
    rng = np.random.default_rng(5)
    views = []
    for _ in range(5):
        sliders = {n: float(rng.uniform(-1.0, 1.0)) for n in (*causal, *nuisance)}
        truth = edit(spoon, {feats[n]: s for n, s in sliders.items()})
        pose = np.eye(4)
        pose[:3, :3] = rotation_z(rng.uniform(-math.pi, math.pi))
        mesh = truth.mesh.copy()
        mesh.apply_transform(pose)
        views.append((truth, synthetic_view(mesh, CAMERA, 1024, rng, noise=0.001),
                      float(mesh.bounds[0, 2])))
    for truth, cloud, support in views[3:]:
        result = {}
        for race in (0, FitConfig().race_starts):
            clf = ChamferClassifier(spoon, feats, ranges, nuisance_features=nuisance,
                                    config=FitConfig(race_starts=race))
            fit = clf.fit(cloud, camera=CAMERA, method="sequential", support_height=support)
            error = max(abs(feats[n].measure(fit.tool) - feats[n].measure(truth))
                        / ((feats[n].hi - feats[n].lo) / 10) for n in causal)
            result[race] = (fit.chamfer, error)
        (plain_cost, plain_error), (raced_cost, raced_error) = result.values()
        assert plain_error > 3.0 and raced_error < 1.0, result
        assert raced_cost < plain_cost


def test_the_fit_is_deterministic(classifier, held_out):
    _, cloud, _ = held_out[3]
    a = classifier.fit(cloud, camera=CAMERA)
    b = classifier.fit(cloud, camera=CAMERA)
    assert a.sliders == b.sliders
    np.testing.assert_array_equal(a.transform, b.transform)


def test_without_a_camera_or_with_a_completed_cloud_the_fit_still_works(stick, features,
                                                                       classifier):
    truth = edit(stick, {features["shaft_length"]: 0.5})
    rng = np.random.default_rng(9)
    cloud, _ = _observe(truth, rng)
    blind = classifier.fit(cloud)  # reverse term down-weighted
    err = abs(features["shaft_length"].measure(blind.tool) - features["shaft_length"].value(0.5))
    assert err < _step(features["shaft_length"])
    full = truth.mesh.copy()
    full.apply_transform(np.eye(4))
    complete = np.asarray(full.sample(2000, seed=3))
    fitted = classifier.fit(complete, completed=True)
    err = abs(features["shaft_length"].measure(fitted.tool) -
              features["shaft_length"].value(0.5))
    assert err < _step(features["shaft_length"]) / 2


def test_bad_clouds_fail_clearly(classifier):
    with pytest.raises(EmptyCloudError, match="empty"):
        classifier.classify(np.zeros((0, 3)), camera=CAMERA)
    cloud = np.random.default_rng(10).random((50, 3))
    cloud[4] = np.inf
    with pytest.raises(NonFiniteCloudError, match="non-finite|NaN or infinite"):
        classifier.classify(cloud, camera=CAMERA)
    with pytest.raises(ClassificationError, match="method"):
        classifier.fit(np.random.default_rng(0).random((50, 3)), method="gradient")
    assert issubclass(ClassificationError, ReasonerError)


def test_setup_errors_name_the_fix(stick, features):
    with pytest.raises(ClassificationError, match="unknown feature 'handle_length'"):
        ChamferClassifier(stick, features, {"handle_length": (0.1, 0.2)})
    with pytest.raises(ClassificationError, match="no working range"):
        ChamferClassifier(stick, features, {"shaft_length": None})
    with pytest.raises(ClassificationError, match="not geometric"):
        ChamferClassifier(stick, features, {"mass": (0.1, 1.0)}, fit_features=["mass"])
    model = CausalModel("scoop", "wooden_spoon", "offline", (
        FeatureRecord("handle_length", "geometric", "m", True, 0.5, 0.001, (0.1, 0.3)),))
    with pytest.raises(ClassificationError, match="'wooden_spoon'.*'hockey_stick'"):
        ChamferClassifier.from_model(model, stick)
    with pytest.raises(ClassificationError, match="FitConfig.mode"):
        FitConfig(mode="se4")

    def refusing(tool, sliders):
        raise ReasonerError("these two sliders edit the same dimension")

    with pytest.raises(ClassificationError, match="refuses the source tool itself"):
        ChamferClassifier(stick, features, RANGES, editor=refusing).start_nodes()


def test_from_model_uses_the_causal_features_and_their_ranges(stick):
    model = CausalModel("pull", "hockey_stick", "offline", (
        FeatureRecord("shaft_length", "geometric", "m", True, 0.9, 0.0002, (0.3, 0.7)),
        FeatureRecord("blade_width", "geometric", "m", False, 0.1, 0.6, None),
        FeatureRecord("mass", "physical", "kg", True, 0.8, 0.0002, (0.05, 2.0)),
    ))
    clf = ChamferClassifier.from_model(model, stick, config=FitConfig(lattice_cap=9))
    assert clf.fit_features == ("shaft_length",)
    assert clf.working_ranges == {"shaft_length": (0.3, 0.7), "mass": (0.05, 2.0)}
    # with nuisance sliders: the model's non-causal geometric features are fitted after the
    # causal ones, and never judged
    both = ChamferClassifier.from_model(model, stick, config=FitConfig(lattice_cap=9,
                                                                       nuisance=True))
    assert both.fit_features == ("shaft_length", "blade_width")
    assert both.judged_features == ("shaft_length",)
    assert both.nuisance_features == ("blade_width",)
    starts = both.start_nodes()  # the multi-start lattice spans the causal slider only
    assert len(starts) == 3 and all(c.sliders[1] == 0.0 for c in starts)


def test_units_are_formatted_for_people():
    assert format_value(math.radians(3.0), "rad") == "3°"
    assert format_range(math.radians(35), math.radians(110), "rad") == "35°–110°"
    assert format_range(0.3, 0.7, "m") == "30.0–70.0 cm"
    assert format_value(1.25, "m") == "1.25 m"
    assert format_value(0.05, "kg") == "50 g"
    assert format_range(0.03, 0.48, "m^2") == "300–4800 cm²"


def test_a_range_end_that_is_only_the_edit_scales_end_does_not_cut_the_margin(stick, features):
    """A value at the end of the edit scale is not near a tested failure: its margin counts only
    the other end. A value beyond such an end is still rejected."""
    shaft = features["shaft_length"]
    long_stick = edit(stick, {shaft: 1.0})  # the longest shaft the editor makes
    fit = FitResult({"shaft_length": 1.0, "blade_shaft_angle": 0.0}, long_stick, np.eye(4),
                    0.0, 0.0, 0, 0, "sequential")
    angle = (0.6, 2.0)
    closed = ChamferClassifier(stick, features, {"shaft_length": (0.3, shaft.hi + 0.01),
                                                 "blade_shaft_angle": angle})
    open_ = ChamferClassifier(stick, features, {"shaft_length": (0.3, shaft.hi),
                                                "blade_shaft_angle": angle})
    assert open_.open_ends("shaft_length") == (False, True)
    assert closed.open_ends("shaft_length") == (False, False)
    at_closed, at_open = closed.decide(fit, mass=0.3), open_.decide(fit, mass=0.3)
    assert at_closed.suitable and at_open.suitable
    assert at_closed.deciding_feature == "shaft_length" and at_closed.margin < 0.05
    # With the open end ignored the blade-shaft angle (inside its range) decides instead.
    assert at_open.deciding_feature == "blade_shaft_angle"
    assert at_open.margin > 0.2 and "closest to a tested bound: blade_shaft_angle" in (
        at_open.explanation)
    beyond = ChamferClassifier(stick, features, {"shaft_length": (0.3, shaft.hi),
                                                 "mass": (0.2, features["mass"].hi)})
    assert beyond.open_ends("mass") == (False, True)
    assert not beyond.decide(fit, mass=features["mass"].hi * 2).suitable


# ----------------------------------------------------------------------------- transfer
def test_transfer_puts_keypoints_on_the_cloud_near_the_true_ones(held_out, held_out_results):
    for (truth, cloud, pose), result in list(zip(held_out, held_out_results, strict=True))[:8]:
        moved = transfer_keypoints(result.fitted_tool, result.transform, cloud)
        assert set(moved.keypoints) >= {"grasp", "contact"}
        for name, point in moved.keypoints.items():
            # On the cloud: it is one of the observed points.
            assert np.any(np.all(cloud == point, axis=1))
            true = pose[:3, :3] @ truth.keypoints[name] + pose[:3, 3]
            assert np.linalg.norm(point - true) < 0.05, name
            assert moved.distances[name] < 0.03


def test_placed_keypoints_keep_the_fit_where_it_agrees_and_snap_where_it_does_not(
        held_out, held_out_results):
    kept_closer = 0
    for (truth, cloud, pose), result in list(zip(held_out, held_out_results, strict=True))[:8]:
        placed = place_keypoints(result.fitted_tool, result.transform, cloud)
        moved = transfer_keypoints(result.fitted_tool, result.transform, cloud)
        # The grasp lies on the shaft's axis, inside the fitted tool: the fit agrees with the
        # cloud there, so the mapped point is kept rather than snapped to the visible side.
        assert np.array_equal(placed["grasp"], moved.mapped["grasp"])
        true = pose[:3, :3] @ truth.keypoints["grasp"] + pose[:3, 3]
        kept_closer += (np.linalg.norm(placed["grasp"] - true)
                        < np.linalg.norm(moved.keypoints["grasp"] - true))
    assert kept_closer >= 6
    # Where the fit does not match the cloud (the cloud moved 20 cm away), every keypoint snaps
    # onto an observed point.
    _, cloud, _ = held_out[0]
    away = cloud + np.array([0.2, 0.0, 0.0])
    placed = place_keypoints(held_out_results[0].fitted_tool, held_out_results[0].transform, away)
    for point in placed.values():
        assert np.any(np.all(away == point, axis=1))


def test_transfer_onto_a_mesh_and_its_errors(held_out, held_out_results):
    truth, _, pose = held_out[0]
    result = held_out_results[0]
    mesh = truth.mesh.copy()
    mesh.apply_transform(pose)
    moved = transfer_keypoints(result.fitted_tool, result.transform, mesh, names=["contact"])
    assert list(moved.keypoints) == ["contact"] and moved.indices["contact"] == -1
    assert moved.distances["contact"] < 0.03
    with pytest.raises(TransferError, match="no keypoint"):
        transfer_keypoints(result.fitted_tool, result.transform, mesh, names=["tip"])
    with pytest.raises(TransferError, match=r"\(4, 4\)"):
        transfer_keypoints(result.fitted_tool, np.eye(3), mesh)


def test_an_occlusion_test_that_hides_nothing_changes_nothing(classifier, held_out):
    _, cloud, _ = held_out[5]
    plain = classifier.fit(cloud, camera=CAMERA)
    see_all = classifier.fit(cloud, camera=CAMERA,
                             visibility=lambda pts: np.ones(len(pts), dtype=bool))
    assert plain.sliders == see_all.sliders and plain.chamfer == see_all.chamfer
    with pytest.raises(ClassificationError, match="camera"):
        classifier.fit(cloud, visibility=lambda pts: np.ones(len(pts), dtype=bool))


@pytest.mark.parametrize("method", ["sequential", "joint"])
def test_a_blade_longer_than_the_shaft_is_found_with_the_base_pinned_to_the_table(stick,
                                                                                  features,
                                                                                  method):
    """PCA takes the longer blade for the shaft; the multi-start must still find the stick.

    A 25 cm shaft with a 35 cm blade at 100 deg (the source: 42 cm and 20 cm). Fitted with
    the support height under it, each of the four geometric features must come back within
    one sweep step (0.2 of its slider side), the thin shaft's diameter included.
    """
    names = ("shaft_length", "blade_shaft_angle", "blade_length", "shaft_diameter")
    truth = edit(stick, {features["shaft_length"]: -0.53, features["blade_shaft_angle"]: -0.1,
                         features["blade_length"]: 0.75, features["shaft_diameter"]: -0.4})
    ranges = {n: (features[n].lo, features[n].hi) for n in names}
    clf = ChamferClassifier(stick, features, ranges)
    rng = np.random.default_rng(7)
    cloud, pose = _observe(truth, rng)
    mesh = truth.mesh.copy()
    mesh.apply_transform(pose)
    fit = clf.fit(cloud, camera=CAMERA, method=method,
                  support_height=float(mesh.bounds[0, 2]))
    for name in names:
        f = features[name]
        true = f.measure(truth)
        half = (f.hi - f.source) if true >= f.source else (f.source - f.lo)
        assert abs(f.measure(fit.tool) - true) <= 0.2 * half, name
    # The base is where it was told to be: the fitted tool's lowest point on the support.
    placed = fit.tool.mesh.copy()
    placed.apply_transform(fit.transform)
    assert placed.bounds[0, 2] == pytest.approx(mesh.bounds[0, 2], abs=1e-9)


def test_decide_on_a_fit_gives_the_same_call_as_classify(classifier, stick, features):
    truth = edit(stick, {features["shaft_length"]: 0.3})
    cloud, _ = _observe(truth, np.random.default_rng(3))
    whole = classifier.classify(cloud, camera=CAMERA, mass=0.4, method="fast")
    fit = classifier.fit(cloud, camera=CAMERA, method="fast")
    again = classifier.decide(fit, mass=0.4)
    assert (again.suitable, again.inferred, again.explanation) == (
        whole.suitable, whole.inferred, whole.explanation)


def test_a_support_height_needs_the_table_top_mode(stick, features):
    clf = ChamferClassifier(stick, features, RANGES, config=FitConfig(mode="se3"))
    with pytest.raises(ClassificationError, match="se2z"):
        clf.fit(np.random.default_rng(0).normal(size=(50, 3)), support_height=0.0)
