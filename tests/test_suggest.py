"""Tests for suggest/base.py, suggest/offline.py, suggest/vlm.py and suggest/prompts.py.

The VLM suggester only ever talks to the scripted fake server on 127.0.0.1.
"""

from __future__ import annotations

import json
import pathlib
import re

import numpy as np
import pytest

from toolanalogy_envs import make_tool
from toolanalogy_reasoner.suggest import (
    OfflineSuggester,
    SuggestError,
    VLMSuggester,
    aggregate_votes,
    make_suggester,
    normalise_feature_name,
    prompts,
    render_task_image,
)
from toolanalogy_reasoner.suggest.offline import PAPER_NAMES
from toolanalogy_reasoner.vlm import (
    EndpointNotConfiguredError,
    MalformedReplyError,
    encode_png,
    extract_json,
    png_data_url,
)
from toolanalogy_reasoner.vlm.fake_server import FakeVLMServer, reply

PAPER_FEATURES = {
    "pull": {"shaft_length", "shaft_diameter", "blade_length", "blade_shaft_angle",
             "blade_thickness", "blade_width", "mass"},
    "scoop": {"handle_length", "handle_cross_section_thickness", "handle_to_head_angle",
              "head_bowl_curvature", "head_length", "head_width", "mass"},
    "reach": {"footprint_width", "footprint_depth", "overall_height", "top_surface_area",
              "center_of_mass", "mass"},
}
SOURCES = {"pull": "hockey_stick", "scoop": "wooden_spoon", "reach": "step_box"}
IMAGE = encode_png(np.full((6, 8, 3), 90, np.uint8))


@pytest.fixture(scope="module")
def stick():
    return make_tool("hockey_stick")


# ----------------------------------------------------------------------------- canned votes
# Ten replies. Final-list votes: shaft_length 10, blade_shaft_angle 9, mass 8, blade_length 6
# (mean rank 4), shaft_diameter 6 (mean rank 5), blade_thickness 5 and blade_width 5 (both
# mean rank 5: the name decides), handle_grip_width 4, tip_curvature 3, overall_length 2,
# shaft_taper 1 and blade_area 1 (same mean rank; shaft_taper is listed as a candidate more
# often). shaft_flex etc. are only ever candidates: they fall outside the 12.
_FINALS = [
    ["shaft_length", "blade_shaft_angle", "mass", "blade_length", "shaft_diameter",
     "blade_width"],
    ["shaft_length", "blade_shaft_angle", "mass", "blade_length", "shaft_diameter",
     "blade_thickness"],
    ["shaft_length", "blade_shaft_angle", "mass", "blade_length", "shaft_diameter",
     "handle_grip_width"],
    ["Shaft Length", "blade-shaft angle", "mass", "blade_length", "shaft_diameter",
     "handle_grip_width"],
    ["shaft_length", "blade_shaft_angle", "mass", "blade_length", "shaft_diameter",
     "tip_curvature"],
    ["shaft_length", "blade_shaft_angle", "mass", "blade_length", "shaft_diameter",
     "tip_curvature"],
    ["shaft_length", "blade_shaft_angle", "mass", "blade_width", "blade_thickness",
     "overall_length"],
    ["shaft_length", "blade_shaft_angle", "mass", "blade_width", "blade_thickness",
     "blade_area"],
    ["shaft_length", "blade_shaft_angle", "handle_grip_width", "blade_thickness",
     "blade_width", "shaft_taper"],
    ["shaft_length", "handle_grip_width", "tip_curvature", "overall_length",
     "blade_thickness", "blade_width"],
]
_REQUESTS = {
    "shaft_length": ("hockeystick_shaft", "scale_length"),
    "blade_shaft_angle": ("blade", "rotate"),
    "mass": (None, "mass"),
    "blade_length": ("blade", "scale_length"),
    "shaft_diameter": ("shaft", "scale_cross_section"),
    "blade_width": ("blade", "scale_width"),
    "blade_thickness": ("blade", "bevel_edges"),  # not in the editor's grammar
}


def _reply(i: int, finals: list[str]) -> str:
    fillers = ["shaft_flex", "heel_radius", "toe_shape", "grip_texture", "blade_curve",
               "shaft_taper" if i < 5 else "paint_colour"]
    names = finals + [f for f in fillers if f not in finals][:12 - len(finals)]
    requests = []
    for name in finals:
        part, op = _REQUESTS.get(normalise_feature_name(name), ("shaft", "scale_length"))
        if normalise_feature_name(name) == "blade_shaft_angle" and i in (1, 2):
            part = "shaft"  # a minority proposes the other part
        requests.append({"feature": name, "part": part, "operation": op,
                         "rationale": f"reply {i} on {name}"})
    body = {"candidate_features": [{"name": n, "kind": "physical" if n == "mass" else
                                    "geometric", "why": "it matters"} for n in names],
            "final_features": finals, "shape_edit_requests": requests}
    return f"My reasoning first.\n```json\n{json.dumps(body)}\n```\nI picked these because..."


CANNED = [_reply(i, f) for i, f in enumerate(_FINALS)]


def test_vote_aggregation_keeps_the_top_6_of_12():
    replies = [extract_json(t) for t in CANNED]
    candidates, final, requests = aggregate_votes(replies, n_candidates=12, n_final=6)
    assert [c.name for c in candidates] == [
        "shaft_length", "blade_shaft_angle", "mass", "blade_length", "shaft_diameter",
        "blade_thickness", "blade_width", "handle_grip_width", "tip_curvature",
        "overall_length", "shaft_taper", "blade_area"]
    assert [c.votes for c in candidates] == [10, 9, 8, 6, 6, 5, 5, 4, 3, 2, 1, 1]
    assert final == ("shaft_length", "blade_shaft_angle", "mass", "blade_length",
                     "shaft_diameter", "blade_thickness")
    assert candidates[3].mean_rank == 4.0 and candidates[4].mean_rank == 5.0
    assert candidates[10].mentions == 6 and candidates[11].mentions == 1
    assert candidates[2].kind == "physical"
    angle = requests["blade_shaft_angle"]
    assert (angle.part, angle.operation, angle.votes) == ("blade", "rotate", 7)
    assert angle.rationale == "reply 0 on blade_shaft_angle"
    assert requests["mass"].part is None


def test_fewer_voted_features_than_n_final_selects_only_the_voted_ones():
    body = {"candidate_features": [{"name": "a", "kind": "geometric", "why": ""},
                                   {"name": "b", "kind": "geometric", "why": ""}],
            "final_features": ["a"], "shape_edit_requests": []}
    candidates, final, _ = aggregate_votes([body, body], n_candidates=12, n_final=6)
    assert final == ("a",) and [c.name for c in candidates] == ["a", "b"]


def test_feature_names_are_normalised_but_never_guessed():
    assert normalise_feature_name(" Blade-Shaft  Angle ") == "blade_shaft_angle"
    assert normalise_feature_name("Centre of Mass") == "center_of_mass"
    assert normalise_feature_name("shaft_len") != normalise_feature_name("shaft_length")


# ----------------------------------------------------------------------------- VLM suggester
def test_vlm_suggester_sends_image_part_tree_and_sampling_settings(stick):
    with FakeVLMServer([reply(*CANNED)]) as server:
        result = VLMSuggester(server.client()).suggest("pull", stick, image=IMAGE)
    (request,) = server.requests
    assert request.n == 10 and request.temperature == 1.0
    assert request.image_urls() == [png_data_url(IMAGE)]
    system, user = request.texts()
    tree = extract_json(user)  # the user prompt's one fenced JSON block is the part tree
    expected = stick.assembly.to_json()
    assert [{k: node[k] for k in expected[0]} for node in tree] == expected
    assert {node["name"]: node["keypoints"] for node in tree} == {"shaft": ["grasp"],
                                                                  "blade": ["contact"]}
    assert "rotate" in tree[1]["operations"]
    from toolanalogy_reasoner.editing import OPERATIONS
    for operation in OPERATIONS:
        assert f"- {operation} [" in system  # the editor's grammar, with its real names
    assert "puck" in user and "grasp keypoint" in user and "contact keypoint" in user
    assert "12" in system and "6" in system
    assert result.suggester == f"vlm:{server.model}" and result.uses_model


def test_vlm_suggester_result_holds_votes_requests_and_raw_replies(stick):
    with FakeVLMServer([reply(*CANNED)]) as server:
        result = VLMSuggester(server.client()).suggest("ToolPull-v0", stick, image=IMAGE)
    assert result.task == "pull" and result.source_tool == "hockey_stick"
    assert len(result.candidates) == 12 and len(result.final) == 6
    assert result.final[:3] == ("shaft_length", "blade_shaft_angle", "mass")
    assert result.raw_replies == tuple(CANNED)
    by_name = {r.feature: r for r in result.edit_requests}
    assert by_name["shaft_length"].editable is True  # "hockeystick_shaft" names the shaft
    assert by_name["blade_thickness"].editable is False
    assert "bevel_edges" in by_name["blade_thickness"].problem
    assert result.uneditable_rate == pytest.approx(1 / 6)
    assert json.loads(json.dumps(result.to_json()))["suggester"] == result.suggester


def test_vlm_suggester_retries_a_reply_whose_final_features_are_not_candidates(stick):
    bad = extract_json(CANNED[0])
    bad["final_features"][5] = "invented_feature"
    bad_text = "```json\n" + json.dumps(bad) + "\n```"
    with FakeVLMServer([reply(bad_text, *CANNED[1:]), reply(CANNED[0])]) as server:
        result = VLMSuggester(server.client()).suggest("pull", stick, image=IMAGE)
    assert [r.n for r in server.requests] == [10, 1]
    assert bad_text in result.raw_replies and len(result.raw_replies) == 11
    assert any("rejected" in note for note in result.notes)


def test_vlm_suggester_gives_up_on_persistently_malformed_replies(stick):
    with FakeVLMServer([reply("not json", fill_to_n=True)] * 3) as server:
        with pytest.raises(MalformedReplyError, match="not json"):
            VLMSuggester(server.client(max_retries=1)).suggest("pull", stick, image=IMAGE)


def test_vlm_suggester_without_endpoint_names_the_variables(monkeypatch):
    for var in ("TOOLANALOGY_VLM_BASE_URL", "TOOLANALOGY_VLM_MODEL", "TOOLANALOGY_VLM_API_KEY",
                "OPENAI_BASE_URL", "OPENAI_API_KEY"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(EndpointNotConfiguredError, match="TOOLANALOGY_VLM_BASE_URL"):
        VLMSuggester()
    with pytest.raises(EndpointNotConfiguredError, match="TOOLANALOGY_VLM_MODEL"):
        make_suggester("vlm")


def test_render_task_image_gives_a_png_of_the_scene():
    png = render_task_image("pull", "hockey_stick", width=160, height=120)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert (width, height) == (160, 120)


# ----------------------------------------------------------------------------- offline
@pytest.mark.parametrize("task", ["pull", "scoop", "reach"])
def test_offline_suggester_is_deterministic_and_says_offline(task):
    a = OfflineSuggester().suggest(task, SOURCES[task])
    b = OfflineSuggester().suggest(task, make_tool(SOURCES[task]))
    assert a == b and a.to_json() == b.to_json()
    assert a.suggester == "offline" and not a.uses_model and a.raw_replies == ()
    assert PAPER_FEATURES[task] <= set(a.final)
    assert all(r.editable for r in a.edit_requests)


def test_offline_pull_ranks_held_length_angle_and_mass_first():
    result = OfflineSuggester().suggest("pull", "hockey_stick")
    assert result.final[:3] == ("shaft_length", "blade_shaft_angle", "mass")
    assert {"shaft_length", "blade_shaft_angle", "mass", "blade_width"} <= set(result.final)
    assert set(result.final) == PAPER_FEATURES["pull"]
    scores = [c.score for c in result.candidates]
    assert scores == sorted(scores, reverse=True)
    angle = result.request_for("blade_shaft_angle")
    assert (angle.part, angle.operation) == ("blade", "rotate") and "puck" in angle.rationale


def test_offline_reach_proposes_whole_platform_features():
    result = OfflineSuggester().suggest("reach")
    assert set(result.final) == PAPER_FEATURES["reach"]
    assert result.final[0] == "overall_height"


def test_offline_top_k_limits_the_selection_not_the_ranking():
    result = OfflineSuggester(top_k=3).suggest("scoop", "wooden_spoon")
    assert len(result.final) == 3 and len(result.candidates) > 3
    assert result.final == tuple(c.name for c in result.candidates[:3])
    with pytest.raises(SuggestError, match="top_k"):
        OfflineSuggester(top_k=0)


def test_offline_names_other_tools_generically():
    result = OfflineSuggester().suggest("pull", "pull_straight_rod")
    assert result.final == ("shaft_length", "mass", "shaft_cross_section")


def test_paper_names_agree_with_the_editor_tables():
    from toolanalogy_reasoner.editing import SOURCE_PROGRAMS

    for (tool, part, operation), name in PAPER_NAMES.items():
        specs = {s.name: s for s in SOURCE_PROGRAMS[tool].features}
        assert (specs[name].part, specs[name].operation) == (part, operation)


def test_bad_task_or_tool_fails_clearly():
    with pytest.raises(SuggestError, match="valid tasks: pull, scoop, reach"):
        OfflineSuggester().suggest("hammer", "hockey_stick")
    with pytest.raises(SuggestError, match="Tool or a registered tool name"):
        OfflineSuggester().suggest("pull", 42)
    with pytest.raises(SuggestError, match="unknown suggester"):
        make_suggester("oracle")


# ----------------------------------------------------------------------------- prompts
def test_grammar_descriptions_cover_exactly_the_editor_operations():
    from toolanalogy_reasoner.editing import OPERATIONS

    assert set(prompts.OPERATION_DESCRIPTIONS) == set(OPERATIONS)
    assert prompts.EDITOR_OPERATIONS == {k: unit for k, (unit, _) in OPERATIONS.items()}


def test_prompts_are_our_own_words_not_the_papers():
    papers = sorted((pathlib.Path(__file__).resolve().parents[2] / "shared" / "paper")
                    .glob("*.txt"))
    if not papers:
        pytest.skip("the paper is not on this machine")
    words = re.findall(r"[a-z0-9]+", papers[0].read_text().lower())
    k = 6  # six words in a row shared with the paper count as copied
    shingles = {tuple(words[i:i + k]) for i in range(len(words) - k)}
    texts = [prompts.suggester_instructions()]
    texts += [prompts.suggester_user_prompt(t, make_tool(n)) for t, n in SOURCES.items()]
    texts += [prompts.boundary_instructions(t, sorted(PAPER_FEATURES[t])) for t in SOURCES]
    copied = set()
    for text in texts:
        # Feature names and the JSON keys the format prescribes are shared on purpose: cut
        # the text at every snake_case identifier and compare only the prose between them.
        for segment in re.split(r"\b\w+_\w+\b|\btrue\b|\bfalse\b", text.lower()):
            ours = re.findall(r"[a-z0-9]+", segment)
            copied |= {" ".join(ours[i:i + k]) for i in range(len(ours) - k + 1)
                       if tuple(ours[i:i + k]) in shingles}
    assert not copied, f"phrases copied from the paper: {sorted(copied)}"
