"""A dependency-free client for OpenAI-compatible vision-language chat endpoints.

* :class:`VLMClient` / :class:`VLMConfig`: requests with text and PNG images, ``n`` samples,
  timeouts, retries with backoff, strict JSON replies and an audit trail of every reply.
* :mod:`~toolanalogy_reasoner.vlm.json_extract`: the strict extraction and schema checks.
* :mod:`~toolanalogy_reasoner.vlm.fake_server`: a scripted loopback server for tests (import
  it explicitly; it is not loaded here).

Configure the endpoint with ``TOOLANALOGY_VLM_BASE_URL``, ``TOOLANALOGY_VLM_MODEL`` and
``TOOLANALOGY_VLM_API_KEY`` (see :mod:`~toolanalogy_reasoner.vlm.client`).
"""

from toolanalogy_reasoner.vlm.client import (
    ENV_API_KEY,
    ENV_BASE_URL,
    ENV_MODEL,
    Completion,
    EndpointNotConfiguredError,
    ReplyRecord,
    VLMClient,
    VLMConfig,
    VLMConnectionError,
    VLMHTTPError,
    VLMTimeoutError,
    chat_messages,
    encode_png,
    image_part,
    png_data_url,
    text_part,
)
from toolanalogy_reasoner.vlm.json_extract import (
    MalformedReplyError,
    VLMError,
    extract_json,
    parse_reply,
    validate,
)

__all__ = [
    "ENV_API_KEY",
    "ENV_BASE_URL",
    "ENV_MODEL",
    "Completion",
    "EndpointNotConfiguredError",
    "MalformedReplyError",
    "ReplyRecord",
    "VLMClient",
    "VLMConfig",
    "VLMConnectionError",
    "VLMError",
    "VLMHTTPError",
    "VLMTimeoutError",
    "chat_messages",
    "encode_png",
    "extract_json",
    "image_part",
    "parse_reply",
    "png_data_url",
    "text_part",
    "validate",
]
