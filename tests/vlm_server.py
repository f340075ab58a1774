"""A local HTTP server that speaks the Gemini and OpenAI wire formats with scripted replies.

Routes: ``POST /v1beta/models/{model}:generateContent`` (Gemini), ``POST /v1/chat/completions``
and ``POST /v1/images/edits`` (OpenAI). Each request is classified by what it asks for (``edit``,
``boxes``, ``dots`` or ``viewpoints``, from the image-edit route or modality and the prompt) and
answered from that kind's queue of :class:`Reply`; the last reply of a queue repeats. Every
request is logged with its path, headers and body.
"""

from __future__ import annotations

import base64
import json
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


@dataclass(frozen=True)
class Reply:
    """One scripted answer: an image or a text (as the API wraps it), or a raw error."""

    image_png: bytes | None = None
    text: str | None = None
    status: int = 200
    error: dict[str, Any] | None = None
    headers: dict[str, str] = field(default_factory=dict)
    delay_s: float = 0.0


@dataclass
class Logged:
    """A request the server received."""

    kind: str
    path: str
    headers: dict[str, str]
    body: bytes


def gemini_error(code: int, status: str, retry_delay: str | None = None) -> dict[str, Any]:
    """A Gemini error body, with a google.rpc.RetryInfo when ``retry_delay`` is given ("0.2s")."""
    error: dict[str, Any] = {"code": code, "message": status.lower(), "status": status}
    if retry_delay is not None:
        error["details"] = [{"@type": "type.googleapis.com/google.rpc.RetryInfo", "retryDelay": retry_delay}]
    return {"error": error}


def openai_error(message: str, kind: str) -> dict[str, Any]:
    """An OpenAI error body."""
    return {"error": {"message": message, "type": kind, "param": None, "code": None}}


def _kind(path: str, body: bytes) -> str:
    """What a request asks for: an image edit or one of the annotation passes."""
    if path.endswith("/images/edits"):
        return "edit"
    data = json.loads(body)
    if "generationConfig" in data and "IMAGE" in data["generationConfig"].get("responseModalities", []):
        return "edit"
    text = json.dumps(data)
    if "box_2d" in text:
        return "boxes"
    if "azimuth_deg" in text:
        return "viewpoints"
    return "dots"


class VlmServer:
    """The scripted server; ``replies[kind]`` holds the queue of each kind."""

    def __init__(self) -> None:
        self.replies: dict[str, list[Reply]] = {}
        self.log: list[Logged] = []
        self._lock = threading.Lock()
        self._http = ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self._http.daemon_threads = True
        self.port = self._http.server_address[1]

    @property
    def url(self) -> str:
        """The server's base URL."""
        return f"http://127.0.0.1:{self.port}"

    def script(self, **queues: list[Reply]) -> None:
        """Replace the queues of the named kinds and clear the log."""
        with self._lock:
            self.replies.update(queues)
            self.log.clear()

    def kinds(self) -> list[str]:
        """The kinds of the logged requests, in order."""
        return [r.kind for r in self.log]

    def _next(self, kind: str) -> Reply:
        with self._lock:
            queue = self.replies.get(kind) or [Reply(status=404, error=openai_error("no reply", "test"))]
            return queue.pop(0) if len(queue) > 1 else queue[0]

    def _answer(self, path: str, reply: Reply) -> dict[str, Any]:
        """The wire body of a successful reply."""
        if path.endswith(":generateContent"):
            if reply.image_png is not None:
                part: dict[str, Any] = {
                    "inlineData": {
                        "mimeType": "image/png",
                        "data": base64.b64encode(reply.image_png).decode(),
                    }
                }
            else:
                part = {"text": reply.text}
            return {
                "candidates": [{"content": {"role": "model", "parts": [part]}, "finishReason": "STOP"}],
                "modelVersion": path.split("/")[-1].split(":")[0],
            }
        if path.endswith("/images/edits"):
            data = base64.b64encode(reply.image_png).decode() if reply.image_png is not None else None
            return {"created": 0, "data": [{"b64_json": data}]}
        message = {"role": "assistant", "content": reply.text}
        return {
            "id": "chatcmpl-test",
            "object": "chat.completion",
            "created": 0,
            "model": "test-model",
            "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
        }

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:
                """Quiet."""

            def do_POST(self) -> None:
                body = self.rfile.read(int(self.headers.get("content-length", 0)))
                kind = _kind(self.path, body)
                with server._lock:
                    server.log.append(Logged(kind, self.path, dict(self.headers.items()), body))
                reply = server._next(kind)
                time.sleep(reply.delay_s)
                payload = reply.error if reply.status != 200 else server._answer(self.path, reply)
                data = json.dumps(payload).encode()
                try:
                    self.send_response(reply.status)
                    self.send_header("content-type", "application/json")
                    self.send_header("content-length", str(len(data)))
                    for key, value in reply.headers.items():
                        self.send_header(key, value)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a timeout test)

        return Handler

    @contextmanager
    def running(self) -> Iterator[VlmServer]:
        """Serve in a daemon thread until the block ends."""
        thread = threading.Thread(
            target=self._http.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        thread.start()
        try:
            yield self
        finally:
            self._http.shutdown()
            self._http.server_close()
