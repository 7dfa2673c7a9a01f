"""Tests for classify/vlm_boundary.py.

The classifier only ever talks to the scripted fake server on 127.0.0.1.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolanalogy_reasoner.classify.vlm_boundary import (
    BoundaryInputError,
    VLMBoundaryClassifier,
    align_cloud,
    render_boundary_panel,
)
from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.vlm import MalformedReplyError, encode_png
from toolanalogy_reasoner.vlm.fake_server import FakeVLMServer, reply

FEATURES = ("shaft_length", "blade_shaft_angle")


def _stick(length: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, length, 400)
    return np.column_stack([x, rng.normal(0, 0.01, 400), rng.normal(0, 0.01, 400)])


@pytest.fixture(scope="module")
def clouds():
    candidate = _stick(0.5, 0)
    boundary = {"shaft_length": (_stick(0.3, 1), _stick(0.8, 2)),
                "blade_shaft_angle": (_stick(0.4, 3), _stick(0.45, 4))}
    return candidate, boundary


def _cheap_panel(feature, low, candidate, high, **_kwargs) -> bytes:
    """A stand-in renderer for tests about voting: a tiny PNG per feature (the real renderer
    is tested on its own and in the request test)."""
    return encode_png(np.full((2, 2, 3), len(feature), np.uint8))


def _classifier(server, **kwargs) -> VLMBoundaryClassifier:
    client = server.client(**{k: kwargs.pop(k) for k in ("max_retries",) if k in kwargs})
    return VLMBoundaryClassifier(client, renderer=_cheap_panel, **kwargs)


def _vote(length_ok: bool, angle_ok: bool, overall: bool | None = None) -> str:
    overall = (length_ok and angle_ok) if overall is None else overall
    body = {"feature_judgements": {
        "shaft_length": {"within_range": length_ok, "reason": "length compared"},
        "blade_shaft_angle": {"within_range": angle_ok, "reason": "angle compared"}},
        "overall_suitable": overall, "explanation": "both checked"}
    return "```json\n" + json.dumps(body) + "\n```"


def test_panel_is_a_png_of_the_three_clouds():
    png = render_boundary_panel("shaft_length", _stick(0.3, 1), _stick(0.5, 0), _stick(0.8, 2),
                                size=(6.0, 2.0), dpi=50)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")) == (300, 100)


def test_panel_rendering_is_deterministic():
    args = ("shaft_length", _stick(0.3, 1), _stick(0.5, 0), _stick(0.8, 2))
    assert render_boundary_panel(*args, dpi=40) == render_boundary_panel(*args, dpi=40)


def test_alignment_centres_and_turns_the_main_axis_onto_x():
    angle = 0.7
    stick = _stick(0.6, 5)
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                    [0, 0, 1]])
    aligned = align_cloud(stick @ rot.T + [1.0, 2.0, 0.3])
    extent = np.ptp(aligned, axis=0)
    assert extent[0] == pytest.approx(np.ptp(stick[:, 0]), rel=0.02)
    assert extent[1] < 0.1 and extent[2] == pytest.approx(np.ptp(stick[:, 2]))
    assert np.allclose((aligned.min(axis=0) + aligned.max(axis=0)) / 2, 0.0)


def test_majority_of_ten_votes_decides_each_feature(clouds):
    votes = [_vote(True, True)] * 7 + [_vote(False, True)] * 3
    with FakeVLMServer([reply(*votes)]) as server:
        verdict = _classifier(server, task="pull").classify(*clouds)
    assert verdict.suitable
    length = verdict.per_feature["shaft_length"]
    assert (length.yes, length.no, length.within_range) == (7, 3, True)
    assert (verdict.overall_yes, verdict.overall_no) == (7, 3)
    assert len(verdict.votes) == 10 and verdict.raw == tuple(votes)
    assert verdict.classifier == f"vlm-boundary:{server.model}"
    assert verdict.explanation.startswith("suitable")


def test_one_feature_out_of_range_rejects_and_the_explanation_names_it(clouds):
    votes = [_vote(True, False)] * 6 + [_vote(True, True)] * 4
    with FakeVLMServer([reply(*votes)]) as server:
        verdict = _classifier(server, task="pull").classify(*clouds)
    assert not verdict.suitable and verdict.outside == ("blade_shaft_angle",)
    assert "blade_shaft_angle judged outside its working range by 6 of 10 votes" in \
        verdict.explanation


def test_a_tied_vote_counts_as_outside(clouds):
    votes = [_vote(True, True)] * 5 + [_vote(False, True)] * 5
    with FakeVLMServer([reply(*votes)]) as server:
        verdict = _classifier(server).classify(*clouds)
    assert not verdict.suitable and verdict.outside == ("shaft_length",)


def test_request_carries_one_image_per_feature_and_the_colour_code(clouds):
    with FakeVLMServer([reply(_vote(True, True), fill_to_n=True)]) as server:
        VLMBoundaryClassifier(server.client(), task="reach").classify(
            *clouds, ranges={"shaft_length": (0.3, 0.8, "m"),
                             "blade_shaft_angle": (0.6, 2.5, "rad")})
    (request,) = server.requests
    assert request.n == 10 and request.temperature == 1.0
    urls = request.image_urls()
    assert len(urls) == len(FEATURES) and all(u.startswith("data:image/png;base64,")
                                              for u in urls)
    system = request.texts()[0]
    for word in ("BLUE", "GREEN", "RED", "smallest", "largest", *FEATURES):
        assert word in system
    assert "0.3 to 0.8 m" in system and "degrees" in system  # angles quoted in degrees
    captions = request.texts()[2:]
    assert [c.split()[3] for c in captions] == list(FEATURES)


def test_a_vote_that_skips_a_feature_is_malformed_and_retried(clouds):
    partial = json.dumps({"feature_judgements": {"shaft_length": {"within_range": True,
                                                                  "reason": "ok"}},
                          "overall_suitable": True, "explanation": "x"})
    with FakeVLMServer([reply(partial, *[_vote(True, True)] * 9),
                        reply(_vote(True, True))]) as server:
        verdict = _classifier(server).classify(*clouds)
    assert len(verdict.votes) == 10 and partial in verdict.raw
    assert [r.n for r in server.requests] == [10, 1]


def test_persistently_malformed_votes_raise(clouds):
    with FakeVLMServer([reply("suitable, I think", fill_to_n=True)] * 3) as server:
        with pytest.raises(MalformedReplyError, match="suitable, I think"):
            _classifier(server, max_retries=1).classify(*clouds)


@pytest.mark.parametrize("candidate, boundary, match", [
    (np.zeros((0, 3)), None, "candidate cloud is empty"),
    (np.zeros((5, 2)), None, r"shape \(n, 3\)"),
    (np.full((5, 3), np.nan), None, "NaN"),
    (None, {}, "boundary_clouds is empty"),
    (None, {"shaft_length": (np.zeros((0, 3)), np.ones((4, 3)))}, "smallest working cloud"),
    (None, {"shaft_length": (np.ones((4, 3)),)}, "must be a pair"),
])
def test_bad_input_fails_clearly_before_any_request(clouds, candidate, boundary, match):
    with FakeVLMServer([]) as server:
        clf = _classifier(server)
        with pytest.raises(BoundaryInputError, match=match) as info:
            clf.classify(clouds[0] if candidate is None else candidate,
                         clouds[1] if boundary is None else boundary)
    assert server.requests == [] and isinstance(info.value, ReasonerError)
