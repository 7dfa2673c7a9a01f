"""A scripted, local stand-in for an OpenAI-compatible chat endpoint, for tests.

:class:`FakeVLMServer` listens on ``127.0.0.1`` only, on a port the OS picks, in a background
thread. Each ``POST .../chat/completions`` request it receives is recorded
(:attr:`FakeVLMServer.requests`) and answered by the next :class:`FakeReply` of its script:
canned good replies, malformed replies, slow replies (it waits before answering, so a client
with a shorter timeout gives up), HTTP errors, or a raw body that is not a valid response. The
server shuts itself down after ``lifetime`` seconds even if nobody closes it, and a slow reply
in progress is cut short when it does.

Nothing produced through this server comes from a model: it exists for tests and examples.

Example:
    >>> from toolanalogy_reasoner.vlm import VLMClient, chat_messages
    >>> from toolanalogy_reasoner.vlm.fake_server import FakeVLMServer, reply
    >>> with FakeVLMServer([reply('{"ok": true}')]) as server:
    ...     client = VLMClient(server.config())
    ...     client.complete(chat_messages("sys", "hi")).values
    ({'ok': True},)
"""

from __future__ import annotations

import dataclasses
import http.server
import itertools
import json
import threading
from collections.abc import Callable, Sequence
from typing import Any

from toolanalogy_reasoner.vlm.client import VLMClient, VLMConfig

__all__ = [
    "FakeReply",
    "FakeVLMServer",
    "RecordedRequest",
    "http_error",
    "raw_body",
    "reply",
    "slow",
]

_HOST = "127.0.0.1"  # loopback only: tests never leave the machine


@dataclasses.dataclass(frozen=True)
class FakeReply:
    """How the fake server answers one request.

    Attributes:
        contents: The text of each choice returned.
        status: HTTP status; anything but 200 sends an OpenAI-style error body.
        body: A raw response body sent instead of a chat-completion envelope.
        delay: Time to wait before answering [s].
        fill_to_n: Repeat ``contents`` cyclically to the number of choices requested.
    """

    contents: tuple[str, ...] = ()
    status: int = 200
    body: str | None = None
    delay: float = 0.0
    fill_to_n: bool = False


def reply(*contents: str, fill_to_n: bool = False) -> FakeReply:
    """A 200 answer with one choice per content string."""
    return FakeReply(contents=tuple(contents), fill_to_n=fill_to_n)


def slow(delay: float, *contents: str) -> FakeReply:
    """An answer sent only after ``delay`` seconds [s]."""
    return FakeReply(contents=tuple(contents), delay=float(delay))


def http_error(status: int = 500, message: str = "internal server error") -> FakeReply:
    """An HTTP error with an OpenAI-style JSON error body."""
    return FakeReply(status=int(status), body=json.dumps({"error": {"message": message,
                                                                     "type": "fake_error"}}))


def raw_body(body: str, status: int = 200) -> FakeReply:
    """A response whose body is ``body`` verbatim (e.g. not JSON at all)."""
    return FakeReply(status=int(status), body=body)


@dataclasses.dataclass(frozen=True)
class RecordedRequest:
    """One request the fake server received.

    Attributes:
        path: The request path, e.g. ``/v1/chat/completions``.
        headers: Request headers (names lower-cased).
        body: The parsed JSON body (None if it did not parse).
    """

    path: str
    headers: dict[str, str]
    body: dict[str, Any] | None

    @property
    def n(self) -> int | None:
        """The ``n`` requested."""
        return None if self.body is None else self.body.get("n")

    @property
    def temperature(self) -> float | None:
        """The ``temperature`` requested."""
        return None if self.body is None else self.body.get("temperature")

    @property
    def messages(self) -> list[dict[str, Any]]:
        """The chat messages sent."""
        return [] if self.body is None else list(self.body.get("messages", []))

    def texts(self) -> list[str]:
        """Every text in the messages: string contents and text parts, in order."""
        out = []
        for message in self.messages:
            content = message.get("content")
            if isinstance(content, str):
                out.append(content)
            elif isinstance(content, list):
                out += [p.get("text", "") for p in content if p.get("type") == "text"]
        return out

    def image_urls(self) -> list[str]:
        """The URL of every image part, in order."""
        out = []
        for message in self.messages:
            content = message.get("content")
            if isinstance(content, list):
                out += [p["image_url"]["url"] for p in content if p.get("type") == "image_url"]
        return out


class FakeVLMServer:
    """A loopback chat-completions server that answers from a script (see the module docstring).

    Args:
        script: The answers, one per request in order; or a function from the
            :class:`RecordedRequest` to its answer.
        lifetime: The server stops itself this long after starting [s].
        model: Model name the server reports and :meth:`config` uses.
        when_exhausted: Answer once the script has run out; default HTTP 500 saying so.
    """

    def __init__(
        self,
        script: Sequence[FakeReply] | Callable[[RecordedRequest], FakeReply],
        *,
        lifetime: float = 30.0,
        model: str = "fake-vlm",
        when_exhausted: FakeReply | None = None,
    ) -> None:
        if callable(script):
            self._next: Callable[[RecordedRequest], FakeReply] = script
        else:
            items = iter(list(script))
            fallback = when_exhausted or http_error(500, "fake server: script exhausted")
            self._next = lambda _req: next(items, fallback)
        self.lifetime = float(lifetime)
        self.model = model
        self.requests: list[RecordedRequest] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._counter = itertools.count()
        self._httpd: http.server.ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._timer: threading.Timer | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> FakeVLMServer:
        """Start serving (idempotent); returns self."""
        if self._httpd is not None:
            return self
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                pass  # keep test output clean

            def do_POST(self) -> None:  # noqa: N802 - http.server's naming
                server._handle(self)

            def do_GET(self) -> None:  # noqa: N802
                self.send_error(405, "only POST .../chat/completions is served")

        self._httpd = http.server.ThreadingHTTPServer((_HOST, 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        kwargs={"poll_interval": 0.05}, daemon=True,
                                        name="fake-vlm-server")
        self._thread.start()
        self._timer = threading.Timer(self.lifetime, self.close)
        self._timer.daemon = True
        self._timer.start()
        return self

    def close(self) -> None:
        """Stop serving and release the port (idempotent; slow replies are cut short)."""
        self._stop.set()
        with self._lock:
            httpd, self._httpd = self._httpd, None
        if httpd is not None:
            httpd.shutdown()
            httpd.server_close()
        if self._timer is not None and self._timer is not threading.current_thread():
            self._timer.cancel()

    @property
    def running(self) -> bool:
        """The server is accepting requests."""
        return self._httpd is not None

    def __enter__(self) -> FakeVLMServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ helpers
    @property
    def port(self) -> int:
        """The port the server listens on."""
        if self._httpd is None:
            raise RuntimeError("the fake server is not running; call start() or use `with`")
        return int(self._httpd.server_address[1])

    @property
    def base_url(self) -> str:
        """``http://127.0.0.1:<port>/v1``."""
        return f"http://{_HOST}:{self.port}/v1"

    def config(self, **overrides: Any) -> VLMConfig:
        """A client configuration for this server: short timeout, quick retries, no key."""
        kwargs: dict[str, Any] = {"base_url": self.base_url, "model": self.model,
                                  "api_key": "fake-key", "timeout": 5.0, "max_retries": 2,
                                  "backoff": 0.01, "max_backoff": 0.05}
        kwargs.update(overrides)
        return VLMConfig(**kwargs)

    def client(self, **overrides: Any) -> VLMClient:
        """A :class:`VLMClient` for this server (see :meth:`config`)."""
        return VLMClient(self.config(**overrides))

    # ------------------------------------------------------------------ serving
    def _handle(self, handler: http.server.BaseHTTPRequestHandler) -> None:
        length = int(handler.headers.get("Content-Length") or 0)
        raw = handler.rfile.read(length) if length else b""
        try:
            body = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            body = None
        request = RecordedRequest(path=handler.path,
                                  headers={k.lower(): v for k, v in handler.headers.items()},
                                  body=body if isinstance(body, dict) else None)
        with self._lock:
            self.requests.append(request)
        if not handler.path.rstrip("/").endswith("/chat/completions"):
            self._send(handler, 404, json.dumps({"error": {"message": "unknown route"}}))
            return
        with self._lock:
            action = self._next(request)
        if action.delay > 0 and self._stop.wait(action.delay):
            return  # shutting down: drop the connection without an answer
        if action.body is not None or action.status != 200:
            self._send(handler, action.status, action.body if action.body is not None else "")
            return
        contents = list(action.contents)
        wanted = request.n if isinstance(request.n, int) and request.n > 0 else 1
        if action.fill_to_n and contents:
            contents = [contents[i % len(contents)] for i in range(wanted)]
        envelope = {
            "id": f"fake-{next(self._counter)}",
            "object": "chat.completion",
            "created": 0,
            "model": self.model,
            "choices": [{"index": i, "message": {"role": "assistant", "content": c},
                         "finish_reason": "stop"} for i, c in enumerate(contents)],
            "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0},
        }
        self._send(handler, 200, json.dumps(envelope))

    @staticmethod
    def _send(handler: http.server.BaseHTTPRequestHandler, status: int, body: str) -> None:
        data = body.encode("utf-8")
        try:
            handler.send_response(status)
            handler.send_header("Content-Type", "application/json")
            handler.send_header("Content-Length", str(len(data)))
            handler.end_headers()
            handler.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up (timed out) before the answer
