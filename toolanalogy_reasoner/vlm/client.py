"""A standard-library client for OpenAI-compatible chat-completion endpoints.

It talks to any server that implements ``POST <base_url>/chat/completions`` (OpenAI, Azure
OpenAI's compatible route, vLLM, Ollama, LM Studio, llama.cpp's server, ...), using only
``urllib``. The endpoint comes from environment variables (:meth:`VLMConfig.from_env`):

=============================== ============================================ ===================
variable                        meaning                                      fallback
=============================== ============================================ ===================
``TOOLANALOGY_VLM_BASE_URL``    base URL, e.g. ``https://api.openai.com/v1`` ``OPENAI_BASE_URL``
``TOOLANALOGY_VLM_MODEL``       model name, e.g. ``gpt-4o``                  none
``TOOLANALOGY_VLM_API_KEY``     bearer token (optional for local servers)    ``OPENAI_API_KEY``
``TOOLANALOGY_VLM_TIMEOUT``     seconds per HTTP request (default 120)       none
``TOOLANALOGY_VLM_SYSTEM_ROLE`` ``system`` (default) or ``developer``        none
=============================== ============================================ ===================

One :meth:`VLMClient.complete` call asks for ``n`` replies. It sends ``n`` in the request; if
the server returns fewer choices (many ignore ``n``) it asks again for the rest. Every reply
is parsed strictly (:mod:`~toolanalogy_reasoner.vlm.json_extract`); a malformed reply is
recorded and replaced by a fresh one. Timeouts, connection failures, HTTP 408/429/5xx and
malformed replies count against ``max_retries`` and are retried with exponential backoff;
other HTTP errors (400, 401, 403, 404, ...) fail at once, since repeating them cannot help.
Every reply's raw text, good or bad, is kept in :attr:`Completion.records` and in
:attr:`VLMClient.history` for audit, and optionally appended to a JSONL file.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import os
import struct
import time
import urllib.error
import urllib.request
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolanalogy_reasoner.vlm.json_extract import (
    MalformedReplyError,
    Schema,
    VLMError,
    parse_reply,
    snippet,
)

__all__ = [
    "ENV_API_KEY",
    "ENV_BASE_URL",
    "ENV_MODEL",
    "Completion",
    "EndpointNotConfiguredError",
    "ReplyRecord",
    "VLMClient",
    "VLMConfig",
    "VLMConnectionError",
    "VLMHTTPError",
    "VLMTimeoutError",
    "chat_messages",
    "encode_png",
    "image_part",
    "png_data_url",
    "text_part",
]

ENV_BASE_URL = "TOOLANALOGY_VLM_BASE_URL"
ENV_MODEL = "TOOLANALOGY_VLM_MODEL"
ENV_API_KEY = "TOOLANALOGY_VLM_API_KEY"
ENV_TIMEOUT = "TOOLANALOGY_VLM_TIMEOUT"
ENV_SYSTEM_ROLE = "TOOLANALOGY_VLM_SYSTEM_ROLE"
FALLBACK_BASE_URL = "OPENAI_BASE_URL"
FALLBACK_API_KEY = "OPENAI_API_KEY"

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_RETRYABLE_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504})
_USER_AGENT = "toolanalogy-vlm-client/0.1 (urllib)"
_NO_CONTENT = "<no text content in this choice>"  # stands in for a choice without text


# ----------------------------------------------------------------------------- errors
class EndpointNotConfiguredError(VLMError, LookupError):
    """No VLM endpoint is configured; the message names the environment variables to set."""


class VLMTimeoutError(VLMError, TimeoutError):
    """The server did not answer within the configured timeout (after all retries)."""


class VLMConnectionError(VLMError, ConnectionError):
    """The server could not be reached (refused, DNS failure, reset), after all retries."""


class VLMHTTPError(VLMError):
    """The server answered with an HTTP error status.

    Attributes:
        status: The HTTP status code.
        body: The start of the response body (the server's error message).
    """

    def __init__(self, message: str, status: int, body: str = "") -> None:
        super().__init__(message)
        self.status = status
        self.body = body


# ----------------------------------------------------------------------------- config
@dataclasses.dataclass(frozen=True)
class VLMConfig:
    """Where and how to reach a chat-completion endpoint.

    Attributes:
        base_url: Base URL up to the API version, e.g. ``https://api.openai.com/v1``;
            requests go to ``<base_url>/chat/completions``.
        model: Model name sent in every request.
        api_key: Bearer token; None sends no ``Authorization`` header (local servers).
        timeout: Limit for one HTTP request, connect and read [s].
        max_retries: Failed attempts (a timeout, an unreachable server, HTTP 408/429/5xx, a
            malformed reply) one :meth:`VLMClient.complete` call tolerates; one more raises.
        backoff: Delay before the first retry [s]; it doubles with every further retry.
        max_backoff: Upper bound on one retry delay [s].
        system_role: Role of the instruction message: ``"system"`` (understood by every
            compatible server) or ``"developer"`` (OpenAI's newer name for it).
        max_choices_per_request: Largest ``n`` sent in one request; None sends the whole
            remainder. Set 1 for servers that reject ``n > 1``.
        max_tokens: ``max_tokens`` sent with every request; None leaves it to the server.
        audit_path: JSONL file every reply record is appended to; None keeps them in memory
            only (:attr:`VLMClient.history`).
    """

    base_url: str
    model: str
    api_key: str | None = dataclasses.field(default=None, repr=False)
    timeout: float = 120.0
    max_retries: int = 3
    backoff: float = 2.0
    max_backoff: float = 30.0
    system_role: str = "system"
    max_choices_per_request: int | None = None
    max_tokens: int | None = None
    audit_path: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.base_url, str) or not self.base_url.startswith(("http://",
                                                                               "https://")):
            raise VLMError(f"VLM base URL {self.base_url!r} must start with http:// or https:// "
                           f"(set {ENV_BASE_URL}, e.g. https://api.openai.com/v1)")
        if not isinstance(self.model, str) or not self.model.strip():
            raise VLMError(f"VLM model name {self.model!r} is empty; set {ENV_MODEL}")
        if not (isinstance(self.timeout, (int, float)) and math.isfinite(self.timeout)
                and self.timeout > 0):
            raise VLMError(f"VLM timeout must be a positive number of seconds, got "
                           f"{self.timeout!r} (check {ENV_TIMEOUT})")
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise VLMError(f"max_retries must be an integer >= 0, got {self.max_retries!r}")
        if self.backoff < 0 or self.max_backoff < 0:
            raise VLMError("backoff and max_backoff must be >= 0 seconds")
        if self.system_role not in ("system", "developer"):
            raise VLMError(f"system_role must be 'system' or 'developer', got "
                           f"{self.system_role!r} (check {ENV_SYSTEM_ROLE})")
        if self.max_choices_per_request is not None and self.max_choices_per_request < 1:
            raise VLMError("max_choices_per_request must be >= 1 or None")

    @property
    def endpoint(self) -> str:
        """The full chat-completions URL."""
        return self.base_url.rstrip("/") + "/chat/completions"

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> VLMConfig:
        """The configuration from environment variables (see the module docstring).

        Args:
            environ: Mapping to read instead of ``os.environ`` (tests).
            **overrides: Field values that take precedence over the environment.

        Raises:
            EndpointNotConfiguredError: The base URL or the model is missing; the message
                names the variables to set.
        """
        env = os.environ if environ is None else environ
        base_url = overrides.pop("base_url", None) or env.get(ENV_BASE_URL) or env.get(
            FALLBACK_BASE_URL)
        model = overrides.pop("model", None) or env.get(ENV_MODEL)
        missing = []
        if not base_url:
            missing.append(f"{ENV_BASE_URL} (or {FALLBACK_BASE_URL})")
        if not model:
            missing.append(ENV_MODEL)
        if missing:
            raise EndpointNotConfiguredError(
                "no VLM endpoint is configured: set " + " and ".join(missing) + f", and "
                f"{ENV_API_KEY} (or {FALLBACK_API_KEY}) if the server needs a key; e.g. "
                f"export {ENV_BASE_URL}=https://api.openai.com/v1 {ENV_MODEL}=gpt-4o "
                f"{ENV_API_KEY}=sk-... Or use the offline suggester (--suggester offline), "
                "which needs no model")
        if "api_key" in overrides:
            api_key = overrides.pop("api_key")
        else:
            api_key = env.get(ENV_API_KEY) or env.get(FALLBACK_API_KEY) or None
        kwargs: dict[str, Any] = {}
        if env.get(ENV_TIMEOUT):
            try:
                kwargs["timeout"] = float(env[ENV_TIMEOUT])
            except ValueError:
                raise VLMError(f"{ENV_TIMEOUT}={env[ENV_TIMEOUT]!r} is not a number of "
                               "seconds") from None
        if env.get(ENV_SYSTEM_ROLE):
            kwargs["system_role"] = env[ENV_SYSTEM_ROLE]
        kwargs.update(overrides)
        return cls(base_url=str(base_url), model=str(model), api_key=api_key, **kwargs)


# ----------------------------------------------------------------------------- messages
def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an 8-bit image, with ``zlib`` only (no imaging library needed).

    Args:
        image: (h, w) grey, (h, w, 3) RGB or (h, w, 4) RGBA array; uint8, or floats in
            [0, 1] (scaled and rounded).

    Returns:
        A complete PNG file.
    """
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.floating):
            raise VLMError(f"image must be uint8 or float in [0, 1], got dtype {arr.dtype}")
        arr = np.clip(np.round(np.nan_to_num(arr) * 255.0), 0, 255).astype(np.uint8)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 3, 4) or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise VLMError(f"image must have shape (h, w), (h, w, 3) or (h, w, 4), got {arr.shape}")
    h, w, c = arr.shape
    colour_type = {1: 0, 3: 2, 4: 6}[c]
    rows = np.concatenate([np.zeros((h, 1), np.uint8), arr.reshape(h, w * c)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
    return (_PNG_SIGNATURE + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + chunk(b"IEND", b""))


def png_data_url(png: bytes) -> str:
    """A ``data:image/png;base64,...`` URL of PNG bytes (checked by their signature)."""
    if not isinstance(png, (bytes, bytearray)) or not bytes(png[:8]) == _PNG_SIGNATURE:
        raise VLMError("images must be PNG file bytes (they start with the PNG signature); "
                       "encode arrays with toolanalogy_reasoner.vlm.encode_png")
    return "data:image/png;base64," + base64.b64encode(bytes(png)).decode("ascii")


def text_part(text: str) -> dict[str, Any]:
    """A text content part."""
    return {"type": "text", "text": str(text)}


def image_part(png: bytes, detail: str | None = None) -> dict[str, Any]:
    """An image content part (``{"type": "image_url"}``) carrying PNG bytes as a data URL.

    Args:
        png: PNG file bytes.
        detail: Optional OpenAI ``detail`` hint (``"low"``, ``"high"``, ``"auto"``).
    """
    url: dict[str, Any] = {"url": png_data_url(png)}
    if detail is not None:
        url["detail"] = detail
    return {"type": "image_url", "image_url": url}


def chat_messages(
    system: str,
    user: str | Sequence[str | bytes],
    *,
    system_role: str = "system",
) -> list[dict[str, Any]]:
    """An instruction message and one user message of text and images.

    Args:
        system: The instruction (system or developer) prompt.
        user: The user message: a string, or a sequence of strings (text parts) and PNG
            bytes (image parts), kept in order.
        system_role: ``"system"`` or ``"developer"``.

    Returns:
        Messages in the chat-completions format.
    """
    parts = [user] if isinstance(user, str) else list(user)
    content = [image_part(p) if isinstance(p, (bytes, bytearray)) else text_part(p)
               for p in parts]
    return [{"role": system_role, "content": system}, {"role": "user", "content": content}]


# ----------------------------------------------------------------------------- results
@dataclasses.dataclass(frozen=True)
class ReplyRecord:
    """One reply (or one failed request) of a :meth:`VLMClient.complete` call, for audit.

    Attributes:
        text: The reply's raw content; None when the request failed before any reply.
        ok: The reply parsed and passed the checks.
        error: Why it was rejected (or why the request failed); None when ``ok``.
        request: Index of the HTTP request within the call (0, 1, ...).
        choice: Index of the choice within that request's response (-1 for a failed request).
        finish_reason: The server's ``finish_reason`` (``"stop"``, ``"length"``, ...).
        latency: Time from sending the request to having its response [s].
        model: The model the server says answered (or the configured one).
    """

    text: str | None
    ok: bool
    error: str | None
    request: int
    choice: int
    finish_reason: str | None
    latency: float
    model: str

    def to_json(self) -> dict[str, Any]:
        """The record as a JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Completion:
    """The outcome of one :meth:`VLMClient.complete` call.

    Attributes:
        values: The ``n`` accepted replies' parsed JSON values, in arrival order.
        texts: The raw text of those replies.
        records: Every reply and failed request of the call, accepted or not.
        model: The configured model name.
        requests: Number of HTTP requests made.
    """

    values: tuple[Any, ...]
    texts: tuple[str, ...]
    records: tuple[ReplyRecord, ...]
    model: str
    requests: int

    @property
    def raw(self) -> tuple[str, ...]:
        """Raw text of every reply received, the rejected ones included."""
        return tuple(r.text for r in self.records if r.text is not None)

    @property
    def rejected(self) -> tuple[ReplyRecord, ...]:
        """Records of the replies and requests that failed."""
        return tuple(r for r in self.records if not r.ok)


# ----------------------------------------------------------------------------- client
class VLMClient:
    """Ask an OpenAI-compatible endpoint for ``n`` strictly parsed JSON replies.

    Args:
        config: The endpoint; see :meth:`VLMConfig.from_env`.
        sleep: Function used to wait between retries (tests pass a no-op).

    Example:
        >>> client = VLMClient(VLMConfig.from_env())                      # doctest: +SKIP
        >>> messages = chat_messages("Answer in JSON.", ["Describe:", png])  # doctest: +SKIP
        >>> client.complete(messages, n=10, temperature=1.0).values      # doctest: +SKIP
    """

    def __init__(self, config: VLMConfig, *, sleep: Callable[[float], None] = time.sleep):
        if not isinstance(config, VLMConfig):
            raise VLMError(f"VLMClient needs a VLMConfig, got {type(config).__name__}; use "
                           "VLMClient.from_env() or VLMClient(VLMConfig(base_url=..., model=...))")
        self.config = config
        self._sleep = sleep
        self.history: list[ReplyRecord] = []

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> VLMClient:
        """A client for the endpoint named by the environment (see :meth:`VLMConfig.from_env`)."""
        return cls(VLMConfig.from_env(environ, **overrides))

    @property
    def model(self) -> str:
        """The configured model name."""
        return self.config.model

    def complete(
        self,
        messages: Sequence[Mapping[str, Any]],
        *,
        n: int = 1,
        temperature: float = 1.0,
        schema: Schema | None = None,
        check: Callable[[Any], list[str]] | None = None,
        extra_body: Mapping[str, Any] | None = None,
    ) -> Completion:
        """Collect ``n`` replies whose JSON passes ``schema`` and ``check``.

        Args:
            messages: Chat messages (see :func:`chat_messages`); a ``system`` or ``developer``
                message is sent with the configured :attr:`VLMConfig.system_role`.
            n: Number of accepted replies wanted.
            temperature: Sampling temperature sent with every request.
            schema: Shape every reply's JSON must have (see
                :mod:`~toolanalogy_reasoner.vlm.json_extract`).
            check: Extra check of a parsed reply, returning problem strings.
            extra_body: Further request fields (e.g. ``{"seed": 0}``); they cannot override
                ``model``, ``messages``, ``n`` or ``temperature``.

        Returns:
            The accepted replies and the audit records.

        Raises:
            MalformedReplyError: Replies kept coming back malformed beyond ``max_retries``.
            VLMTimeoutError, VLMConnectionError, VLMHTTPError: The server kept failing beyond
                ``max_retries``, or answered with a status that retrying cannot fix.
        """
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise VLMError(f"n must be a positive integer, got {n!r}")
        if not (isinstance(temperature, (int, float)) and 0.0 <= temperature <= 2.0):
            raise VLMError(f"temperature must be in [0, 2], got {temperature!r}")
        reserved = {"model", "messages", "n", "temperature"} & set(extra_body or {})
        if reserved:
            raise VLMError(f"extra_body may not set {sorted(reserved)}; pass them as arguments")
        # The instruction message's role is the configured one, whatever the caller used.
        sent = [dict(m, role=self.config.system_role) if m.get("role") in ("system",
                                                                           "developer")
                else dict(m) for m in messages]
        values: list[Any] = []
        texts: list[str] = []
        records: list[ReplyRecord] = []
        failures = 0
        request = 0
        last_error: VLMError | None = None
        while len(values) < n:
            want = n - len(values)
            if self.config.max_choices_per_request is not None:
                want = min(want, self.config.max_choices_per_request)
            body: dict[str, Any] = {"model": self.config.model, "messages": sent,
                                    "n": want, "temperature": float(temperature)}
            if self.config.max_tokens is not None:
                body["max_tokens"] = self.config.max_tokens
            body.update(extra_body or {})
            start = time.monotonic()
            try:
                choices, served_by = self._post(body)
            except (VLMTimeoutError, VLMConnectionError, VLMHTTPError,
                    MalformedReplyError) as exc:
                retryable = not isinstance(exc, VLMHTTPError) or exc.status in _RETRYABLE_STATUS
                records.append(self._record(ReplyRecord(
                    text=getattr(exc, "text", None) or None, ok=False, error=str(exc),
                    request=request, choice=-1, finish_reason=None,
                    latency=time.monotonic() - start, model=self.config.model)))
                request += 1
                if not retryable:
                    raise
                failures += 1
                last_error = exc
                retry_after = getattr(exc, "retry_after", None)
                if failures > self.config.max_retries:
                    raise self._exhausted(exc, failures) from exc
                self._sleep(self._delay(failures, retry_after))
                continue
            latency = time.monotonic() - start
            bad_in_round = 0
            for index, (text, finish) in enumerate(choices):
                if len(values) >= n:  # a server that sent more than asked: record, don't use
                    records.append(self._record(ReplyRecord(
                        text=text, ok=False, error="surplus choice: more than requested",
                        request=request, choice=index, finish_reason=finish, latency=latency,
                        model=served_by)))
                    continue
                try:
                    value = parse_reply(text, schema, check)
                except MalformedReplyError as exc:
                    bad_in_round += 1
                    last_error = exc
                    records.append(self._record(ReplyRecord(
                        text=text, ok=False, error=exc.problem, request=request, choice=index,
                        finish_reason=finish, latency=latency, model=served_by)))
                    continue
                values.append(value)
                texts.append(text)
                records.append(self._record(ReplyRecord(
                    text=text, ok=True, error=None, request=request, choice=index,
                    finish_reason=finish, latency=latency, model=served_by)))
            request += 1
            if not choices:
                bad_in_round = 1
                last_error = MalformedReplyError("the server's response has an empty "
                                                 "'choices' list", "")
            if bad_in_round:
                failures += bad_in_round
                if failures > self.config.max_retries:
                    assert last_error is not None
                    raise self._exhausted(last_error, failures) from last_error
                self._sleep(self._delay(failures, None))
        return Completion(values=tuple(values), texts=tuple(texts), records=tuple(records),
                          model=self.config.model, requests=request)

    # ------------------------------------------------------------------ internals
    def _record(self, record: ReplyRecord) -> ReplyRecord:
        self.history.append(record)
        if self.config.audit_path:
            with open(self.config.audit_path, "a", encoding="utf-8") as fh:
                fh.write(json.dumps({"time": time.time(), **record.to_json()}) + "\n")
        return record

    def _delay(self, failures: int, retry_after: float | None) -> float:
        delay = min(self.config.backoff * 2.0 ** (failures - 1), self.config.max_backoff)
        if retry_after is not None:
            delay = min(max(delay, retry_after), self.config.max_backoff)
        return delay

    def _exhausted(self, exc: VLMError, failures: int) -> VLMError:
        """A copy of the last error saying that the retries ran out."""
        note = (f" (gave up after {failures} failed attempts, max_retries="
                f"{self.config.max_retries}; raise max_retries or the timeout, or check the "
                f"server at {self.config.endpoint})")
        if isinstance(exc, MalformedReplyError):
            return MalformedReplyError(exc.problem + note, exc.text)
        if isinstance(exc, VLMHTTPError):
            return VLMHTTPError(str(exc) + note, exc.status, exc.body)
        return type(exc)(str(exc) + note)

    def _post(self, body: Mapping[str, Any]) -> tuple[list[tuple[str, str | None]], str]:
        """Send one request; return ``[(content, finish_reason)]`` and the answering model."""
        data = json.dumps(body).encode("utf-8")
        headers = {"Content-Type": "application/json", "Accept": "application/json",
                   "User-Agent": _USER_AGENT}
        if self.config.api_key:
            headers["Authorization"] = f"Bearer {self.config.api_key}"
        req = urllib.request.Request(self.config.endpoint, data=data, headers=headers,
                                     method="POST")
        url = self.config.endpoint
        try:
            with urllib.request.urlopen(req, timeout=self.config.timeout) as resp:
                raw = resp.read()
        except urllib.error.HTTPError as exc:
            text = _read_error_body(exc)
            raise _http_error(exc.code, text, url, exc.headers) from None
        except TimeoutError as exc:
            raise VLMTimeoutError(f"no answer from {url} within {self.config.timeout:g} s; "
                                  f"raise {ENV_TIMEOUT} if the model is slow") from exc
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise VLMTimeoutError(f"no connection to {url} within "
                                      f"{self.config.timeout:g} s; check {ENV_BASE_URL}") from exc
            raise VLMConnectionError(f"cannot reach {url}: {exc.reason}; check {ENV_BASE_URL} "
                                     "and that the server is running") from exc
        except (ConnectionError, OSError) as exc:
            raise VLMConnectionError(f"connection to {url} failed: {exc}; check that the "
                                     "server is running") from exc
        return _parse_envelope(raw, self.config.model)


def _read_error_body(exc: urllib.error.HTTPError) -> str:
    try:
        return exc.read().decode("utf-8", "replace")
    except Exception:  # noqa: BLE001 - the body is only used for the message
        return ""


def _http_error(status: int, body: str, url: str, headers: Any) -> VLMHTTPError:
    hints = {
        400: "the server rejected the request; if it does not support n > 1 set "
             "max_choices_per_request=1, if it has no vision support use a vision model",
        401: f"the key was refused; set {ENV_API_KEY} (or {FALLBACK_API_KEY})",
        403: f"the key may not use this model; check {ENV_API_KEY} and {ENV_MODEL}",
        404: f"no such route or model; check {ENV_BASE_URL} (it should end in the API version, "
             f"e.g. /v1) and {ENV_MODEL}",
        429: "rate limited; the request is retried after a pause",
    }
    hint = hints.get(status, "server error; the request is retried" if status >= 500 else
                     "check the request")
    err = VLMHTTPError(f"HTTP {status} from {url}: {snippet(body, 300)!r}; {hint}", status,
                       snippet(body, 2000))
    retry_after = headers.get("Retry-After") if headers is not None else None
    try:
        err.retry_after = float(retry_after) if retry_after is not None else None  # type: ignore[attr-defined]
    except ValueError:
        err.retry_after = None  # type: ignore[attr-defined]
    return err


def _parse_envelope(raw: bytes, model: str) -> tuple[list[tuple[str, str | None]], str]:
    """The choices of a chat-completion response body, or MalformedReplyError."""
    text = raw.decode("utf-8", "replace")
    try:
        envelope = json.loads(text)
    except json.JSONDecodeError:
        raise MalformedReplyError("the server's response body is not JSON", text) from None
    if not isinstance(envelope, dict) or not isinstance(envelope.get("choices"), list):
        raise MalformedReplyError("the server's response has no 'choices' list", text)
    out: list[tuple[str, str | None]] = []
    for choice in envelope["choices"]:
        message = choice.get("message") if isinstance(choice, dict) else None
        content = message.get("content") if isinstance(message, dict) else None
        if isinstance(content, list):  # some servers return content parts
            content = "".join(p.get("text", "") for p in content
                              if isinstance(p, dict) and p.get("type") in ("text", "output_text"))
        if not isinstance(content, str):
            refusal = message.get("refusal") if isinstance(message, dict) else None
            content = None if refusal is None else _NO_CONTENT + f" (refusal: {refusal})"
        finish = choice.get("finish_reason") if isinstance(choice, dict) else None
        out.append((content if content is not None else _NO_CONTENT,
                    finish if isinstance(finish, str) else None))
    reported = envelope.get("model")
    return out, reported if isinstance(reported, str) else model
