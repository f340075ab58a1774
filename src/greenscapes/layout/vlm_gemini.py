"""Gemini through the google-genai SDK: image editing and the annotation passes.

One ``generateContent`` request per call (``POST {base_url}/v1beta/models/{model}:generateContent``,
the key in the ``x-goog-api-key`` header): the conditioning image as inline PNG data and the
prompt text. An edit asks for ``response_modalities=["IMAGE"]`` and takes the first
``inline_data`` image part of the first candidate; an annotation asks for
``response_mime_type="application/json"`` and returns the text parts (validated by the caller).
The SDK's own retries are off (no ``retry_options``): :mod:`greenscapes.layout.vlm_retry` retries.
Errors become :class:`~greenscapes.layout.vlm_retry.TransientError` (timeouts, connection errors,
HTTP 429 and 5xx, with the server's retry delay), :class:`~greenscapes.layout.vlm_retry.PermanentError`
(other HTTP errors) or :class:`~greenscapes.layout.vlm_retry.ReplyError` (an unreadable reply).
"""

from __future__ import annotations

import importlib
from typing import Any

from greenscapes.layout.vlm_config import Backend
from greenscapes.layout.vlm_retry import (
    RETRIED_STATUS,
    PermanentError,
    ReplyError,
    TransientError,
    retry_after_s,
)

#: The Gemini API version of the requests (image output is documented for v1beta).
API_VERSION = "v1beta"


def _transport_errors() -> tuple[type[BaseException], ...]:
    """The HTTP client's transport errors (timeouts, refused connections): httpx or httpx2."""
    found: list[type[BaseException]] = []
    for name in ("httpx", "httpx2"):
        try:
            found.append(importlib.import_module(name).TransportError)
        except (ImportError, AttributeError):
            continue
    return tuple(found)


class GeminiClient:
    """Edit and annotate through Gemini (see the module docstring)."""

    name = "gemini"
    can_edit = True

    def __init__(self, backend: Backend) -> None:
        from google import genai
        from google.genai import errors, types

        self._types, self._api_error = types, errors.APIError
        self._transport = _transport_errors()
        self.image_model, self.annotation_model = backend.image_model, backend.annotation_model
        self.timeout_s = backend.timeout_s
        http = types.HttpOptions(
            base_url=backend.base_url, api_version=API_VERSION, timeout=round(backend.timeout_s * 1000)
        )
        self._client = genai.Client(api_key=backend.key.reveal(), http_options=http)

    def _generate(self, model: str, png: bytes, prompt: str, config: Any) -> Any:
        """One generateContent request; SDK errors mapped as in the module docstring."""
        image: Any = self._types.Part.from_bytes(data=png, mime_type="image/png")
        try:
            return self._client.models.generate_content(model=model, contents=[image, prompt], config=config)
        except self._api_error as exc:
            reason = f"HTTP {exc.code} {exc.status or ''}".strip()
            if exc.code in RETRIED_STATUS:
                headers = getattr(exc.response, "headers", None)
                raise TransientError(reason, retry_after_s(headers, exc.details)) from None
            raise PermanentError(f"{reason}: {exc.message or 'request refused'}") from None
        except self._transport as exc:
            kind = "timed out" if "timeout" in type(exc).__name__.lower() else "connection failed"
            detail = f"{type(exc).__name__}, timeout {self.timeout_s:g} s"
            raise TransientError(f"request {kind} ({detail})") from None
        except ValueError as exc:
            raise ReplyError(f"unreadable reply ({type(exc).__name__})") from None

    @staticmethod
    def _parts(response: Any) -> list[Any]:
        candidates = response.candidates or []
        content = candidates[0].content if candidates else None
        return list(content.parts or []) if content is not None else []

    def edit(self, png: bytes, prompt: str, seed: int) -> bytes:
        """The edited image's bytes for the conditioning image ``png`` and the style prompt."""
        config = self._types.GenerateContentConfig(response_modalities=["IMAGE"], seed=seed)
        response = self._generate(self.image_model, png, prompt, config)
        for part in self._parts(response):
            blob = part.inline_data
            if blob is not None and blob.data and (blob.mime_type or "").startswith("image/"):
                return bytes(blob.data)
        reason = response.candidates[0].finish_reason if response.candidates else "no candidates"
        raise ReplyError(f"the reply holds no image (finish reason {reason})")

    def annotate(self, png: bytes, prompt: str, seed: int) -> str:
        """The JSON text of an annotation pass over the image ``png``."""
        config = self._types.GenerateContentConfig(response_mime_type="application/json", seed=seed)
        response = self._generate(self.annotation_model, png, prompt, config)
        return "".join(part.text for part in self._parts(response) if part.text)
