"""Tests for baselines/ (base.py, render.py, vlm_rank.py, dino.py, magic.py, cotdet.py,
gt_object.py).

VLM requests go only to the scripted fake server on 127.0.0.1. The DINO tests build tiny,
randomly initialised DINOv2/DINOv3 models, save them and load them back through the real
loader; no weights are downloaded. Renders and rollouts are real MuJoCo, kept to two pull
candidates and two seeds.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from toolanalogy_envs import Tool, make_tool
from toolanalogy_envs.objects.appearance import Appearance, Finish
from toolanalogy_reasoner.baselines import (
    BASELINE_NAMES,
    Baseline,
    BaselineError,
    BaselineUnavailable,
    CoTDetBaseline,
    DinoBaseline,
    GTObjectBaseline,
    MagicBaseline,
    Ranking,
    StandInDescriptor,
    TopView,
    VLMRankBaseline,
    WeightsNotFoundError,
    load_dino,
    make_baseline,
)
from toolanalogy_reasoner.baselines.dino import cosine_similarity
from toolanalogy_reasoner.baselines.magic import (
    contour_curvature,
    refine_contact,
    transfer_keypoints,
)
from toolanalogy_reasoner.baselines.render import lineup_image, render_tool_views
from toolanalogy_reasoner.baselines.vlm_rank import borda_scores, default_images, parse_ranking
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.sweeps import SerialExecutor
from toolanalogy_reasoner.vlm import encode_png
from toolanalogy_reasoner.vlm.fake_server import FakeVLMServer, reply

TASK, SOURCE, SEED = "pull", "hockey_stick", 0
CANDIDATES = ["shepherd_cane", "walking_cane"]
NAMES = ["alpha", "beta", "gamma"]


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def gt_store(tmp_path_factory):
    return tmp_path_factory.mktemp("gt") / "sweeps.sqlite"


@pytest.fixture(scope="module")
def tiny_dinov2(tmp_path_factory):
    torch = pytest.importorskip("torch")
    transformers = pytest.importorskip("transformers")
    torch.manual_seed(0)
    config = transformers.Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
                                       intermediate_size=64, patch_size=14, image_size=224)
    path = tmp_path_factory.mktemp("dinov2_tiny")
    transformers.Dinov2Model(config).save_pretrained(path)
    return path


def _stub_images(task, candidates, source, seed):
    png = encode_png(np.full((8, 8, 3), 128, np.uint8))
    return {"task_png": png, "lineup_png": png, "poses": {}}


def _tools(names):
    """Tools named ``names`` (copies of a library stick; the VLM never sees their geometry)."""
    return [make_tool("walking_cane").with_name(n) for n in names]


def _vote(*names, prose="Because."):
    return "```json\n" + json.dumps({"tool_ranking": list(names)}) + "\n```\n" + prose


def _vlm(server, **kwargs):
    kwargs.setdefault("images", _stub_images)
    return VLMRankBaseline(client=server.client(max_retries=4), **kwargs)


def _L_shape(size=224):
    """An L: a long arm along +u and a short arm up at its right end; outer elbow corner at
    the bottom right."""
    mask = np.zeros((size, size), bool)
    mask[120:136, 50:170] = True
    mask[60:136, 154:170] = True
    rgb = np.full((size, size, 3), 255, np.uint8)
    rgb[mask] = (150, 90, 50)
    keypoints = {"contact": np.array([169.0, 135.0]), "grasp": np.array([55.0, 128.0])}
    return rgb, mask, keypoints


# ----------------------------------------------------------------------------- contract
def test_ranking_orders_by_score_and_breaks_ties_deterministically():
    r = Ranking.from_scores("m", {"b": 0.5, "a": 0.5, "c": 0.9}, label="x")
    assert r.order == ("c", "a", "b") and r.ok and r.top(2) == ("c", "a")
    r = Ranking.from_scores("m", {"b": 0.5, "a": 0.5}, label="x", tie_break=lambda n: n != "b")
    assert r.order == ("b", "a")


@pytest.mark.parametrize("kwargs, problem", [
    ({"scores": {"a": 1.0}, "order": ("a",), "status": "not run", "reason": "r"}, "no scores"),
    ({"scores": {}, "order": (), "status": "not run", "reason": " "}, "needs a reason"),
    ({"scores": {"a": 1.0, "b": 0.0}, "order": ("a",)}, "not a permutation"),
    ({"scores": {"a": 0.0, "b": 1.0}, "order": ("a", "b")}, "does not follow"),
    ({"scores": {"a": float("nan")}, "order": ("a",)}, "non-finite"),
    ({"scores": {}, "order": (), "status": "maybe"}, "status must be"),
])
def test_ranking_refuses_made_up_or_inconsistent_numbers(kwargs, problem):
    with pytest.raises(BaselineError, match=problem):
        Ranking(method="m", **kwargs)


def test_not_run_ranking_serialises_without_numbers():
    data = Ranking.not_run("vlm_rgb", "no endpoint").to_json()
    assert data["status"] == "not run" and data["scores"] is None and data["order"] == []
    assert json.loads(json.dumps(data)) == data


class _Partial(Baseline):
    method = "partial"

    def _rank(self, task, candidates, source, *, seed):
        return Ranking.from_scores(self.method, {candidates[0].name: 1.0}, label="bad")


class _Unavailable(Baseline):
    method = "unavailable"

    def _rank(self, task, candidates, source, *, seed):
        raise BaselineUnavailable("needs a thing that is not here", label="thing")


def test_rank_rejects_a_ranking_that_leaves_candidates_out():
    with pytest.raises(BaselineError, match="scored"):
        _Partial().rank(TASK, CANDIDATES, SOURCE, seed=SEED)


def test_unavailable_baseline_becomes_a_not_run_row_with_its_reason():
    r = _Unavailable().rank("ToolPull-v0", CANDIDATES, SOURCE, seed=SEED)
    assert (r.status, r.reason, r.label, r.scores, r.order) == (
        "not run", "needs a thing that is not here", "thing", {}, ())
    assert r.seconds >= 0


@pytest.mark.parametrize("args, problem", [
    (("lift", CANDIDATES, SOURCE), "unknown task 'lift'; valid: pull"),
    ((TASK, ["walking_cane", "walking_cane"], SOURCE), "must be unique"),
    ((TASK, [], SOURCE), "no candidates"),
    ((TASK, "walking_cane", SOURCE), "must be a list"),
])
def test_bad_arguments_raise_clear_errors(args, problem):
    with pytest.raises(BaselineError, match=problem) as info:
        _Unavailable().rank(*args, seed=SEED)
    assert isinstance(info.value, ReasonerError) and isinstance(info.value, ValueError)


def test_make_baseline_knows_every_name_and_lists_them_on_a_typo():
    for name in BASELINE_NAMES:
        assert isinstance(make_baseline(name), Baseline)
    with pytest.raises(BaselineError, match="vlm_rgb, vlm_tobj, dino, magic, cotdet, gt_object"):
        make_baseline("dinov9")


@pytest.mark.parametrize("name", BASELINE_NAMES)
def test_every_baseline_scores_all_candidates_or_says_why_not(name, gt_store, monkeypatch):
    monkeypatch.setenv("TOOLANALOGY_DINO_MODEL", "/nonexistent/dino")  # never a real model here
    kwargs = {"environ": {}} if name in ("vlm_rgb", "vlm_tobj", "cotdet") else {}
    if name == "gt_object":
        kwargs = {"seeds": 2, "store": gt_store, "executor": SerialExecutor()}
    r = make_baseline(name, **kwargs).rank(TASK, CANDIDATES, SOURCE, seed=SEED)
    if r.ok:
        assert set(r.scores) == set(CANDIDATES) and sorted(r.order) == sorted(CANDIDATES)
        assert all(np.isfinite(v) for v in r.scores.values()) and r.label
    else:
        assert r.status == "not run" and r.reason and not r.scores and not r.order
    expected_ok = {"vlm_rgb": False, "vlm_tobj": False, "cotdet": False, "dino": True,
                   "magic": True, "gt_object": True}
    assert r.ok == expected_ok[name], r.reason
    if name == "dino":  # no weights: the stand-in ran, under its own name
        assert r.method == "visual_stand_in" and r.label.startswith("visual-similarity (stand-in")
    if name == "magic":  # the same for MAGIC's stand-in local features
        assert r.method == "magic_stand_in" and "local features: stand-in" in r.label
    if name in ("vlm_rgb", "vlm_tobj"):
        assert "TOOLANALOGY_VLM_BASE_URL" in r.reason and "TOOLANALOGY_VLM_MODEL" in r.reason
    if name == "cotdet":
        assert "COCO-Tasks" in r.reason


# ----------------------------------------------------------------------------- render
def test_views_isolate_the_tool_and_project_its_keypoints_onto_it():
    views = render_tool_views(TASK, SOURCE, seed=SEED)
    assert set(views) == {"top", "oblique"}
    tool = make_tool(SOURCE)
    for view in views.values():
        assert view.rgb.shape == (224, 224, 3) and view.rgb.dtype == np.uint8
        assert 200 < view.mask.sum() < 0.5 * view.mask.size  # the tool, and nothing else
        assert (view.rgb[~view.mask] == 255).all()
        assert np.isfinite(view.depth[view.mask]).all() and np.isinf(view.depth[~view.mask]).all()
        grasp = view.keypoints_px["grasp"]
        assert view.mask[int(round(grasp[1])), int(round(grasp[0]))]
        # back through the depth map into the tool frame: within the shaft's radius
        back = view.world_to_tool(view.pixel_to_world(grasp))
        assert np.linalg.norm(back - tool.keypoints["grasp"]) < 0.03
    # world +x runs to the right of the top view, +y to its top
    top = views["top"]
    pix, _ = top.camera.project(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]))
    assert pix[1, 0] > pix[0, 0] and abs(pix[1, 1] - pix[0, 1]) < 1e-6
    assert pix[2, 1] < pix[0, 1]


def test_lineup_and_default_vlm_images_are_pngs():
    views = {n: render_tool_views(TASK, n, seed=SEED)["oblique"].rgb for n in CANDIDATES}
    grid = lineup_image(views, title="candidates")
    assert grid.ndim == 3 and grid.shape[2] == 3 and grid.shape[1] >= 2 * 200
    images = default_images(TASK, [make_tool(n) for n in CANDIDATES], make_tool(SOURCE), SEED)
    for key in ("task_png", "lineup_png"):
        assert images[key][:8] == b"\x89PNG\r\n\x1a\n"
    assert set(images["poses"]) == {SOURCE, *CANDIDATES}


# ----------------------------------------------------------------------------- VLM ranking
def test_borda_count_gives_every_vote_its_points_and_splits_unranked_places():
    votes = [["alpha", "beta", "gamma"]] * 6 + [["gamma", "beta", "alpha"]] * 4
    assert borda_scores(votes, NAMES) == pytest.approx({"alpha": 0.6, "beta": 0.5, "gamma": 0.4})
    # a partial vote: the two it leaves out share the points of places 2 and 3 (1 + 0)
    assert borda_scores([["beta"]], NAMES) == pytest.approx(
        {"beta": 1.0, "alpha": 0.25, "gamma": 0.25})


def test_reply_names_are_matched_loosely_but_never_invented():
    ranked, problems = parse_ranking({"tool_ranking": ["Alpha", {"name": "GAMMA"}]}, NAMES)
    assert ranked == ["alpha", "gamma"] and not problems
    _, problems = parse_ranking({"tool_ranking": ["alpha", "delta", "alpha"]}, NAMES)
    assert any("'delta' is not one of" in p for p in problems)
    assert any("repeats 'alpha'" in p for p in problems)


@pytest.mark.parametrize("aggregation, expected", [
    ("borda", ("beta", "gamma", "alpha")),  # beta: 4+6+3 = 13, gamma 9, alpha 8 points
    ("mode", ("alpha", "beta", "gamma")),   # the ranking given most often (4 of 10)
])
def test_ten_votes_at_temperature_one_are_aggregated(aggregation, expected):
    votes = ([_vote("alpha", "beta", "gamma")] * 4 + [_vote("beta", "gamma", "alpha")] * 3
             + [_vote("gamma", "beta", "alpha")] * 3)
    with FakeVLMServer([reply(*votes)]) as server:
        r = _vlm(server, aggregation=aggregation).rank(TASK, _tools(NAMES), SOURCE, seed=SEED)
    assert r.ok and r.method == "vlm_rgb" and r.order == expected
    assert "fake-vlm" in r.label and f"{aggregation} aggregation" in r.label
    assert len(r.details["votes"]) == 10
    request = server.requests[0]
    assert request.n == 10 and request.temperature == 1.0 and len(request.image_urls()) == 2
    text = "\n".join(request.texts())
    assert all(f"- {n}" in text for n in NAMES) and "grasp keypoint" in text
    assert "vertices" not in text  # RGB only: no geometry


def test_tobj_prompt_adds_mesh_geometry_of_source_and_candidates():
    with FakeVLMServer([reply(_vote(*NAMES), fill_to_n=True)]) as server:
        r = _vlm(server, mode="tobj").rank(TASK, _tools(NAMES), SOURCE, seed=SEED)
    assert r.ok and r.method == "vlm_tobj" and r.order == tuple(NAMES)
    text = "\n".join(server.requests[0].texts())
    assert text.count("vertices") == 4 and f"{SOURCE}: bounding box" in text


def test_malformed_replies_are_rejected_and_asked_again_never_counted():
    good = [_vote("gamma", "alpha", "beta")] * 7
    bad = ["I would pick gamma.",                       # no JSON
           _vote("gamma", "delta"),                     # a name that is not a candidate
           '```json\n{"tool_ranking": ["gamma",]}\n```']  # JSON that does not parse
    script = [reply(*good, *bad), reply(*[_vote("beta", "alpha", "gamma")] * 3)]
    with FakeVLMServer(script) as server:
        r = _vlm(server).rank(TASK, _tools(NAMES), SOURCE, seed=SEED)
    assert r.ok and len(r.details["votes"]) == 10
    assert server.requests[1].n == 3  # only the missing votes are asked for again
    rejected = [x for x in r.details["replies"] if not x["ok"]]
    assert len(rejected) == 3 and any("'delta' is not one of" in x["error"] for x in rejected)
    assert r.order[0] == "gamma"


def test_a_model_that_never_answers_properly_gives_a_not_run_row():
    with FakeVLMServer([reply("no idea", fill_to_n=True)] * 6) as server:
        r = _vlm(server).rank(TASK, _tools(NAMES), SOURCE, seed=SEED)
    assert r.status == "not run" and not r.scores and "malformed" in r.reason


def test_llm_aggregation_asks_the_model_for_the_most_common_ranking():
    votes = [_vote("alpha", "beta", "gamma")] * 6 + [_vote("gamma", "alpha", "beta")] * 4
    with FakeVLMServer([reply(*votes), reply(_vote("alpha", "beta"))]) as server:
        r = _vlm(server, aggregation="llm").rank(TASK, _tools(NAMES), SOURCE, seed=SEED)
    assert r.ok and r.order == ("alpha", "beta", "gamma")  # gamma, left out, comes last
    second = server.requests[1]
    assert second.n == 1 and second.texts()[1].count('"tool_ranking"') >= 10
    assert r.scores == pytest.approx({"alpha": 1.0, "beta": 0.5, "gamma": 0.0})


def test_cotdet_style_scores_are_the_models_confidences():
    answer = ('```json\n{"typical_objects": ["rake"], "affordance_cues": ["long", "hooked"], '
              '"confidence": {"alpha": 0.2, "Beta": 0.9, "gamma": 0.5}}\n```')
    missing = '```json\n{"confidence": {"alpha": 0.2}}\n```'
    with FakeVLMServer([reply(missing), reply(answer)]) as server:
        base = CoTDetBaseline(client=server.client(max_retries=2), images=_stub_images)
        r = base.rank(TASK, _tools(NAMES), SOURCE, seed=SEED)
    assert r.ok and r.order == ("beta", "gamma", "alpha")
    assert r.label.startswith("CoTDet-style (LLM reasoning only, no detector)")
    assert server.requests[0].temperature == 0.0


# ----------------------------------------------------------------------------- DINO
@pytest.mark.parametrize("version", ["v2", "v3"])
def test_tiny_random_dino_loads_through_the_real_loader(version, tiny_dinov2, tmp_path):
    transformers = pytest.importorskip("transformers")
    if version == "v2":
        path, kind, grid = tiny_dinov2, "DINOv2", 16
    else:
        config = transformers.DINOv3ViTConfig(hidden_size=32, num_hidden_layers=1,
                                              num_attention_heads=2, intermediate_size=64,
                                              patch_size=16, num_register_tokens=4)
        transformers.DINOv3ViTModel(config).save_pretrained(tmp_path)
        path, kind, grid = tmp_path, "DINOv3", 14
    backbone = load_dino(path)
    assert backbone.kind == kind and backbone.label == f"{kind} ({path})"
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (224, 224, 3), dtype=np.uint8) for _ in range(2)]
    cls_tok, patches = backbone.tokens(images)
    assert cls_tok.shape == (2, 32) and patches.shape == (2, grid, grid, 32)
    for pooling in ("cls", "mean"):
        feats = backbone.global_features([images[0], images[0], images[1]], pooling=pooling)
        assert feats.shape == (3, 32)
        sims = cosine_similarity(feats[:1], feats)[0]
        assert sims[1] == pytest.approx(1.0, abs=1e-6) and sims[2] < 1.0 - 1e-4
    points = np.array([[0.0, 0.0], [111.5, 111.5], [223.0, 100.0]])
    local = backbone.point_features(images[0], np.ones((224, 224), bool), points)
    assert local.shape == (3, 32) and np.allclose(np.linalg.norm(local, axis=1), 1.0)


def test_dino_baseline_with_loaded_weights_reports_dino(tiny_dinov2):
    r = DinoBaseline(tiny_dinov2).rank(TASK, CANDIDATES, SOURCE, seed=SEED)
    assert r.ok and r.method == "dino" and r.label.startswith(f"DINOv2 ({tiny_dinov2})")
    assert set(r.details["per_view"]) == {"top", "oblique"}
    assert all(-1.0 <= s <= 1.0 for s in r.scores.values())


def test_magic_matches_dino_patch_features_when_weights_are_loaded(tiny_dinov2):
    backbone = load_dino(tiny_dinov2)
    rgb, mask, kps = _L_shape()
    same = transfer_keypoints(TopView(rgb, mask, kps), TopView(rgb, mask), backbone,
                              rotations=4, mirror=False)
    assert same.rotation_deg == 0.0 and not same.mirrored and same.iou == pytest.approx(1.0)
    assert same.keypoint_similarity["grasp"] > 0.99  # the nearest sampled pixel to the anchor
    r = MagicBaseline(features=backbone, rotations=4, mirror=False).rank(
        TASK, CANDIDATES, SOURCE, seed=SEED)
    assert r.ok and r.details["features"] == "dino" and r.method == "magic"
    assert r.label.startswith(f"MAGIC-style (local features: DINOv2 ({tiny_dinov2}); 4 rotations;")


def test_missing_or_foreign_weights_are_not_dino(tmp_path):
    with pytest.raises(WeightsNotFoundError, match="no DINOv2/DINOv3 weights"):
        load_dino(tmp_path / "absent")
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "vit"}))
    with pytest.raises(WeightsNotFoundError, match="not DINOv2"):
        load_dino(tmp_path)
    r = DinoBaseline(tmp_path / "absent", allow_stand_in=False).rank(
        TASK, CANDIDATES, SOURCE, seed=SEED)
    assert r.status == "not run" and "no DINOv2/DINOv3 weights" in r.reason and not r.scores


def test_stand_in_descriptor_finds_an_image_identical_to_itself():
    rgb, mask, _ = _L_shape()
    other = np.full_like(rgb, 255)
    other[40:60, 20:200] = (30, 30, 200)
    d = StandInDescriptor()
    feats = d.global_features([rgb, rgb, other], [mask, mask, other[..., 2] == 200])
    sims = cosine_similarity(feats[:1], feats)[0]
    assert sims[1] == pytest.approx(1.0) and sims[2] < 0.9


# ----------------------------------------------------------------------------- MAGIC
@pytest.mark.parametrize("k, rotation", [(1, 270.0), (2, 180.0), (3, 90.0)])
def test_rotation_search_recovers_a_known_rotation_of_an_L(k, rotation):
    rgb, mask, kps = _L_shape()
    size = mask.shape[0]
    source = TopView(rgb, mask, kps)
    candidate = TopView(np.rot90(rgb, k).copy(), np.rot90(mask, k).copy())

    def rotate(p):  # where np.rot90 (counter-clockwise as displayed) moves pixel (u, v)
        u, v = p
        for _ in range(k):
            u, v = v, size - 1 - u
        return np.array([u, v])

    result = transfer_keypoints(source, candidate, StandInDescriptor())
    assert result.rotation_deg == rotation and not result.mirrored
    assert result.iou > 0.95 and result.confidence > 0.9
    for name in ("contact", "grasp"):
        assert np.linalg.norm(result.keypoints_px[name] - rotate(kps[name])) < 3.0


def test_mirror_search_recognises_a_mirrored_L():
    rgb, mask, kps = _L_shape()
    source = TopView(rgb, mask, kps)
    candidate = TopView(np.fliplr(rgb).copy(), np.fliplr(mask).copy())
    mirrored = transfer_keypoints(source, candidate, StandInDescriptor(), mirror=True)
    plain = transfer_keypoints(source, candidate, StandInDescriptor(), mirror=False)
    assert mirrored.mirrored and mirrored.rotation_deg == 0.0 and mirrored.iou > 0.95
    assert plain.confidence < mirrored.confidence - 0.1


def test_curvature_is_convex_positive_and_concave_negative():
    _rgb, mask, _ = _L_shape()
    pts, kappa = contour_curvature(mask, sigma=3.0)
    at = lambda u, v: kappa[np.argmin(np.linalg.norm(pts - (u, v), axis=1))]  # noqa: E731
    assert at(169.5, 135.5) > 0.5      # outer elbow corner: convex
    assert at(153.5, 119.5) < -0.5     # inner elbow corner: concave
    assert abs(at(100.0, 135.5)) < 0.02  # straight edge
    yy, xx = np.mgrid[:224, :224]
    disk = (xx - 112) ** 2 + (yy - 112) ** 2 <= 40 ** 2
    _pts, k_disk = contour_curvature(disk, sigma=3.0)  # curvature x sigma of a disk: 3/40
    assert (k_disk > 0).all() and abs(k_disk.mean() - 3.0 / 40) < 0.003
    assert k_disk.std() < 0.025  # what is left of the pixel staircase


def test_curvature_refinement_moves_the_contact_point_to_the_corner():
    _rgb, mask, kps = _L_shape()
    pts, kappa = contour_curvature(mask)
    corner_kappa = kappa[np.argmin(np.linalg.norm(pts - kps["contact"], axis=1))]
    start = np.array([157.0, 135.5])  # on the bottom edge, 12 px short of the corner
    refined, k = refine_contact(mask, start, corner_kappa)
    assert np.linalg.norm(refined - (169.5, 135.5)) < 1.5
    assert k == pytest.approx(corner_kappa, abs=0.05)


def test_magic_transfers_a_tools_keypoints_onto_its_own_render(monkeypatch):
    monkeypatch.setenv("TOOLANALOGY_DINO_MODEL", "/nonexistent/dino")
    source = make_tool(SOURCE)
    r = MagicBaseline().rank(TASK, [source.with_name("copy"), *CANDIDATES], source, seed=SEED)
    assert r.ok and r.order[0] == "copy"
    assert "stand-in" in r.label and r.details["features"] == "stand-in"
    mine = r.details["transfers"]["copy"]
    assert mine["rotation_deg"] == 0.0 and not mine["mirrored"]
    for name in ("contact", "grasp"):
        assert np.linalg.norm(np.array(mine["keypoints_tool"][name])
                              - source.keypoints[name]) < 0.03
    for name in CANDIDATES:
        assert set(r.details["transfers"][name]["keypoints_world"]) == {"contact", "grasp"}


def _half_size_stick() -> Tool:
    """The hockey stick with every dimension halved (exact primitives, no decomposition)."""
    from toolanalogy_envs.objects.sources import hockey_stick_assembly

    half = hockey_stick_assembly(shaft_length=0.21, shaft_radius=0.006, blade_length=0.10,
                                 blade_thickness=0.006, blade_height=0.02, grasp_from_end=0.025)
    return Tool.from_assembly(half, mass=0.1, name="half_stick")


@pytest.mark.parametrize("scale", ["pair", "fit"])
def test_magic_keeps_size_at_metric_scale_and_loses_it_when_fitted(scale, monkeypatch):
    monkeypatch.setenv("TOOLANALOGY_DINO_MODEL", "/nonexistent/dino")
    source = make_tool(SOURCE)
    copy = dataclasses.replace(source, name="copy")
    r = MagicBaseline(scale=scale, rotations=4, mirror=False).rank(
        TASK, [copy, _half_size_stick()], source, seed=SEED)
    gap = r.scores["copy"] - r.scores["half_stick"]
    iou = r.details["transfers"]["half_stick"]["iou"]
    if scale == "pair":  # the half-size stick covers a quarter of the source's silhouette
        assert r.method == "magic_stand_in" and "metric scale" in r.label
        assert iou < 0.5 and gap > 0.2
    else:  # fitted to its own image, a half-size copy looks the same
        assert r.method == "magic_stand_in_fit" and "no scale" in r.label
        assert iou > 0.7 and abs(gap) < 0.1


def test_renders_show_the_colours_the_names_say():
    def mean_colour(name):
        view = render_tool_views(TASK, name, seed=SEED, views=("top",))["top"]
        return view.rgb[view.mask].mean(axis=0) / 255.0

    blue = mean_colour("blue_iron_crowbar")
    pink = mean_colour("shepherd_cane")
    assert blue[2] > blue[0] + 0.15 and pink[0] > pink[1] + 0.15
    plain = render_tool_views(TASK, dataclasses.replace(make_tool("shepherd_cane"),
                                                        name="plain", metadata={}),
                              seed=SEED, views=("top",))["top"]
    assert plain.rgb[plain.mask].mean(axis=0)[2] < pink[2] * 255 - 40  # the default brown
    cane = make_tool("shepherd_cane")  # the same name in another colour is not a cached render
    green = Appearance(Finish((0.1, 0.8, 0.1)))
    repainted = dataclasses.replace(cane, metadata={**cane.metadata, "appearance": green.to_json()})
    again = render_tool_views(TASK, repainted, seed=SEED, views=("top",))["top"]
    assert again.rgb[again.mask].mean(axis=0)[1] > pink[1] * 255 + 40


def test_magic_is_not_run_on_reaching_which_has_no_keypoints_to_transfer():
    r = MagicBaseline().rank("reach", ["step_stool"], "step_box", seed=SEED)
    assert r.status == "not run" and "reaching" in r.reason and not r.scores


# ----------------------------------------------------------------------------- GT-object
def test_gt_object_scores_by_simulated_success_and_resumes_from_the_store(gt_store):
    base = GTObjectBaseline(seeds=2, store=gt_store, executor=SerialExecutor())
    # the source tool is not a library object (sweep path); the cane is (ground_truth path)
    candidates = [make_tool(SOURCE).with_name("source_copy"), "shepherd_cane"]
    first = base.rank(TASK, candidates, SOURCE, seed=SEED)
    assert first.ok and first.details["privileged"] and "privileged" in first.label
    for name, successes in first.details["successes"].items():
        assert len(successes) == 2 and first.scores[name] == sum(successes) / 2
    assert first.scores["source_copy"] == 1.0  # the skill works with the tool it was made for
    again = base.rank(TASK, candidates, SOURCE, seed=SEED + 1)
    assert again.details["rollouts_run"] == 0 and again.details["rollouts_from_store"] == 4
    assert again.scores == first.scores
