"""Tests for vlm/client.py, vlm/json_extract.py and vlm/fake_server.py.

Every request goes to the scripted fake server on 127.0.0.1; nothing leaves the machine.
"""

from __future__ import annotations

import base64
import json
import time
import urllib.request
import zlib

import numpy as np
import pytest

from toolanalogy_reasoner.errors import ReasonerError
from toolanalogy_reasoner.vlm import (
    EndpointNotConfiguredError,
    MalformedReplyError,
    VLMClient,
    VLMConfig,
    VLMConnectionError,
    VLMError,
    VLMHTTPError,
    VLMTimeoutError,
    chat_messages,
    encode_png,
    extract_json,
    parse_reply,
    png_data_url,
    validate,
)
from toolanalogy_reasoner.vlm.fake_server import (
    FakeVLMServer,
    http_error,
    raw_body,
    reply,
    slow,
)

GOOD = '```json\n{"answer": 1}\n```\nBecause.'
SCHEMA = {"type": "object", "required": ["answer"], "properties": {"answer": {"type": "integer"}}}


def _png() -> bytes:
    return encode_png(np.full((4, 5, 3), 200, np.uint8))


def _messages() -> list[dict]:
    return chat_messages("You answer in JSON.", ["Look at this:", _png()])


# ----------------------------------------------------------------------------- extraction
def test_pure_json_reply_is_accepted():
    assert extract_json('  {"a": [1, 2]}\n') == {"a": [1, 2]}


def test_fenced_json_block_is_extracted_and_surrounding_prose_ignored():
    text = 'I think:\n```JSON\n{"a": true}\n```\nThat is my reasoning.'
    assert extract_json(text) == {"a": True}


@pytest.mark.parametrize("text, problem", [
    ("", "empty"),
    ("The answer is a = 1.", "no ```json fenced block"),
    ('Here {"a": 1} is inline', "no ```json fenced block"),
    ('```json\n{"a": 1,}\n```', "does not parse"),
    ('```json\n{"a": 1}\n```\n```json\n{"a": 2}\n```', "2 ```json blocks"),
    ('```python\n{"a": 1}\n```', "no ```json fenced block"),
])
def test_malformed_replies_are_rejected_not_repaired(text, problem):
    with pytest.raises(MalformedReplyError, match=problem) as info:
        extract_json(text)
    assert isinstance(info.value, ReasonerError) and isinstance(info.value, ValueError)
    assert info.value.text == text


def test_malformed_reply_message_carries_a_snippet_of_the_reply():
    with pytest.raises(MalformedReplyError) as info:
        extract_json("Sorry, I cannot help with that request today.")
    assert "Sorry, I cannot help" in str(info.value)


def test_schema_reports_every_problem_with_its_json_path():
    schema = {"type": "object", "required": ["x", "y"], "additional": False,
              "properties": {"x": {"type": "array", "items": {"type": "number"},
                                   "max_items": 2},
                             "y": {"type": "boolean"}}}
    problems = validate({"x": [1, "two", 3], "z": 0}, schema)
    text = " | ".join(problems)
    assert "$: missing required key 'y'" in text
    assert "$.x: 3 items, at most 2" in text
    assert "$.x[1]: expected number, got string" in text
    assert "unexpected key 'z'" in text


def test_schema_never_takes_a_boolean_for_a_number():
    assert validate(True, {"type": "integer"}) == ["$: expected integer, got boolean"]
    assert validate(3, {"type": "integer"}) == []


def test_parse_reply_raises_on_schema_mismatch():
    with pytest.raises(MalformedReplyError, match=r"\$.answer: expected integer"):
        parse_reply('{"answer": "one"}', SCHEMA)


# ----------------------------------------------------------------------------- config
def test_missing_endpoint_names_the_variables_to_set():
    with pytest.raises(EndpointNotConfiguredError) as info:
        VLMConfig.from_env({})
    message = str(info.value)
    for var in ("TOOLANALOGY_VLM_BASE_URL", "OPENAI_BASE_URL", "TOOLANALOGY_VLM_MODEL",
                "TOOLANALOGY_VLM_API_KEY"):
        assert var in message
    assert isinstance(info.value, ReasonerError)


def test_missing_model_alone_is_reported():
    with pytest.raises(EndpointNotConfiguredError, match="TOOLANALOGY_VLM_MODEL") as info:
        VLMConfig.from_env({"TOOLANALOGY_VLM_BASE_URL": "http://127.0.0.1:1/v1"})
    assert "set TOOLANALOGY_VLM_BASE_URL" not in str(info.value)


def test_openai_variables_are_fallbacks_and_ours_take_precedence():
    env = {"OPENAI_BASE_URL": "http://127.0.0.1:9/v1", "OPENAI_API_KEY": "k-openai",
           "TOOLANALOGY_VLM_MODEL": "m"}
    cfg = VLMConfig.from_env(env)
    assert (cfg.base_url, cfg.api_key, cfg.model) == ("http://127.0.0.1:9/v1", "k-openai", "m")
    env.update({"TOOLANALOGY_VLM_BASE_URL": "http://127.0.0.1:8/v1",
                "TOOLANALOGY_VLM_API_KEY": "k-ours", "TOOLANALOGY_VLM_TIMEOUT": "7.5"})
    cfg = VLMConfig.from_env(env)
    assert (cfg.base_url, cfg.api_key, cfg.timeout) == ("http://127.0.0.1:8/v1", "k-ours", 7.5)
    assert "k-ours" not in repr(cfg)  # the key never shows in logs


def test_bad_config_values_fail_with_the_fix():
    with pytest.raises(VLMError, match="http:// or https://"):
        VLMConfig(base_url="127.0.0.1:8000", model="m")
    with pytest.raises(VLMError, match="system_role"):
        VLMConfig(base_url="http://127.0.0.1:1", model="m", system_role="assistant")


# ----------------------------------------------------------------------------- images
def test_encode_png_round_trips_through_zlib():
    img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    png = encode_png(img)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    idat = png[png.index(b"IDAT") + 4:png.index(b"IEND") - 8]
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(2, 1 + 9)
    assert np.all(rows[:, 0] == 0) and np.array_equal(rows[:, 1:].reshape(2, 3, 3), img)


def test_image_parts_must_be_png_bytes():
    with pytest.raises(VLMError, match="PNG"):
        png_data_url(b"GIF89a....")
    url = png_data_url(_png())
    assert base64.b64decode(url.split(",", 1)[1]) == _png()


# ----------------------------------------------------------------------------- requests
def test_request_carries_prompts_image_n_temperature_and_key():
    with FakeVLMServer([reply(GOOD, fill_to_n=True)]) as server:
        client = server.client(api_key="sk-test", system_role="developer")
        completion = client.complete(_messages(), n=10, temperature=1.0, schema=SCHEMA)
    assert completion.values == ({"answer": 1},) * 10
    req = server.requests[0]
    assert req.path == "/v1/chat/completions"
    assert req.n == 10 and req.temperature == 1.0 and req.body["model"] == server.model
    assert req.headers["authorization"] == "Bearer sk-test"
    assert req.messages[0] == {"role": "developer", "content": "You answer in JSON."}
    assert req.texts() == ["You answer in JSON.", "Look at this:"]
    (url,) = req.image_urls()
    assert url == png_data_url(_png())


def test_fewer_choices_than_asked_are_topped_up_by_more_requests():
    script = [reply(*[GOOD] * 3), reply(*[GOOD] * 4), reply(*[GOOD] * 3)]
    with FakeVLMServer(script) as server:
        completion = server.client().complete(_messages(), n=10, schema=SCHEMA)
    assert len(completion.values) == 10 and completion.requests == 3
    assert [r.n for r in server.requests] == [10, 7, 3]


def test_surplus_choices_are_recorded_but_not_used():
    with FakeVLMServer([reply(GOOD, GOOD, '{"answer": 3}')]) as server:
        completion = server.client().complete(_messages(), n=2, schema=SCHEMA)
    assert completion.values == ({"answer": 1},) * 2
    assert completion.raw[-1] == '{"answer": 3}' and "surplus" in completion.rejected[0].error


def test_every_reply_is_recorded_for_audit_including_rejected_ones(tmp_path):
    bad = "no json here"
    audit = tmp_path / "audit.jsonl"
    with FakeVLMServer([reply(GOOD, bad), reply(GOOD)]) as server:
        client = server.client(audit_path=str(audit))
        completion = client.complete(_messages(), n=2, schema=SCHEMA)
    assert completion.texts == (GOOD, GOOD)
    assert completion.raw == (GOOD, bad, GOOD)
    (rejected,) = completion.rejected
    assert rejected.text == bad and "no ```json" in rejected.error
    assert client.history == list(completion.records)
    lines = [json.loads(line) for line in audit.read_text().splitlines()]
    assert [line["text"] for line in lines] == [GOOD, bad, GOOD]


def test_malformed_then_good_succeeds_on_retry():
    with FakeVLMServer([reply("```json\n{oops}\n```"), reply(GOOD)]) as server:
        completion = server.client().complete(_messages(), n=1, schema=SCHEMA)
    assert completion.values == ({"answer": 1},) and len(server.requests) == 2


def test_schema_mismatch_counts_as_malformed_and_is_retried():
    with FakeVLMServer([reply('{"answer": "one"}'), reply(GOOD)]) as server:
        completion = server.client().complete(_messages(), schema=SCHEMA)
    assert completion.values == ({"answer": 1},)
    assert "expected integer" in completion.rejected[0].error


def test_persistently_malformed_replies_raise_after_the_retries():
    with FakeVLMServer([reply("I refuse.", fill_to_n=True)] * 5) as server:
        with pytest.raises(MalformedReplyError, match="gave up after 3 failed attempts") as info:
            server.client(max_retries=2).complete(_messages(), schema=SCHEMA)
    assert "I refuse." in str(info.value)
    assert len(server.requests) == 3


def test_malformed_response_envelope_is_retried():
    with FakeVLMServer([raw_body("<html>bad gateway</html>"), reply(GOOD)]) as server:
        completion = server.client().complete(_messages(), schema=SCHEMA)
    assert completion.values == ({"answer": 1},)
    assert "not JSON" in completion.rejected[0].error


def test_slow_reply_times_out_then_the_retry_succeeds():
    with FakeVLMServer([slow(3.0, GOOD), reply(GOOD)]) as server:
        start = time.monotonic()
        completion = server.client(timeout=0.3).complete(_messages(), schema=SCHEMA)
        elapsed = time.monotonic() - start
    assert completion.values == ({"answer": 1},)
    assert "no answer" in completion.rejected[0].error and elapsed < 2.5


def test_persistently_slow_server_raises_a_timeout_error():
    with FakeVLMServer([slow(3.0, GOOD)] * 3) as server:
        with pytest.raises(VLMTimeoutError, match="TOOLANALOGY_VLM_TIMEOUT"):
            server.client(timeout=0.2, max_retries=1).complete(_messages())
    assert len(server.requests) == 2


def test_http_500_is_retried_with_backoff():
    delays = []
    with FakeVLMServer([http_error(500), http_error(503), reply(GOOD)]) as server:
        client = VLMClient(server.config(backoff=0.5, max_backoff=10.0), sleep=delays.append)
        completion = client.complete(_messages(), schema=SCHEMA)
    assert completion.values == ({"answer": 1},)
    assert delays == [0.5, 1.0]


def test_persistent_http_500_raises_after_the_retries():
    with FakeVLMServer([http_error(500, "boom")] * 4) as server:
        with pytest.raises(VLMHTTPError, match="HTTP 500") as info:
            server.client(max_retries=2).complete(_messages())
    assert info.value.status == 500 and "boom" in info.value.body


def test_http_401_is_not_retried_and_names_the_key_variable():
    with FakeVLMServer([http_error(401, "bad key"), reply(GOOD)]) as server:
        with pytest.raises(VLMHTTPError, match="TOOLANALOGY_VLM_API_KEY"):
            server.client().complete(_messages())
    assert len(server.requests) == 1


def test_unreachable_server_raises_a_connection_error():
    server = FakeVLMServer([]).start()
    config = server.config(max_retries=1)
    server.close()  # the port is now closed
    with pytest.raises(VLMConnectionError, match="cannot reach"):
        VLMClient(config).complete(_messages())


def test_bad_arguments_fail_before_any_request():
    client = VLMClient(VLMConfig(base_url="http://127.0.0.1:1/v1", model="m"))
    with pytest.raises(VLMError, match="n must be"):
        client.complete(_messages(), n=0)
    with pytest.raises(VLMError, match="extra_body may not set"):
        client.complete(_messages(), extra_body={"n": 3})


# ----------------------------------------------------------------------------- fake server
def test_fake_server_listens_on_loopback_only_and_stops_by_itself():
    server = FakeVLMServer([], lifetime=0.3).start()
    assert server.base_url.startswith("http://127.0.0.1:")
    deadline = time.monotonic() + 3.0
    while server.running and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not server.running


def test_fake_server_answers_500_once_its_script_is_exhausted():
    with FakeVLMServer([]) as server:
        req = urllib.request.Request(server.base_url + "/chat/completions", data=b"{}",
                                     method="POST")
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(req, timeout=2)
    assert info.value.code == 500
