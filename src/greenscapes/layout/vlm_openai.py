"""An OpenAI-compatible endpoint (OpenAI, vLLM, Ollama, LM Studio …) through the openai SDK.

Annotation passes: ``POST {base_url}/chat/completions`` with one user message holding the
prompt and the image as a base64 PNG data URL; the reply's ``choices[0].message.content`` is the
JSON text (validated by the caller). Image editing, only where enabled (``image_edit``; many
local servers lack it): ``POST {base_url}/images/edits`` (multipart: the PNG and the prompt), the
reply's ``data[0].b64_json``. The SDK's own retries are off (``max_retries=0``):
:mod:`greenscapes.layout.vlm_retry` retries. Errors map as for Gemini: timeouts, connection
errors, 408, 429 and 5xx are transient (with ``Retry-After``), other statuses permanent.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Callable
from typing import Any, TypeVar

from greenscapes.layout.vlm_config import Backend
from greenscapes.layout.vlm_retry import (
    RETRIED_STATUS,
    PermanentError,
    ReplyError,
    TransientError,
    retry_after_s,
)

T = TypeVar("T")


class OpenAIClient:
    """Annotate (and, where enabled, edit) through an OpenAI-compatible endpoint."""

    name = "openai"

    def __init__(self, backend: Backend) -> None:
        import openai

        self._openai = openai
        self.image_model, self.annotation_model = backend.image_model, backend.annotation_model
        self.can_edit = backend.image_edit
        self.timeout_s = backend.timeout_s
        self._client = openai.OpenAI(
            api_key=backend.key.reveal(), base_url=backend.base_url, timeout=backend.timeout_s, max_retries=0
        )

    def _call(self, request: Callable[[], T]) -> T:
        """One request; SDK errors mapped as in the module docstring."""
        openai = self._openai
        try:
            return request()
        except openai.APITimeoutError:
            raise TransientError(f"request timed out (timeout {self.timeout_s:g} s)") from None
        except openai.APIConnectionError as exc:
            raise TransientError(f"connection failed ({type(exc.__cause__ or exc).__name__})") from None
        except openai.APIStatusError as exc:
            if exc.status_code in RETRIED_STATUS:
                raise TransientError(
                    f"HTTP {exc.status_code}", retry_after_s(exc.response.headers, None)
                ) from None
            raise PermanentError(f"HTTP {exc.status_code}: {exc.message}") from None
        except (openai.APIError, ValueError) as exc:
            raise ReplyError(f"unreadable reply ({type(exc).__name__})") from None

    def edit(self, png: bytes, prompt: str, seed: int) -> bytes:
        """The edited image's bytes (``seed`` is not part of the images API)."""
        reply: Any = self._call(
            lambda: self._client.images.edit(
                model=self.image_model, image=("site.png", png, "image/png"), prompt=prompt, n=1
            )
        )
        data = reply.data[0].b64_json if reply.data else None
        if not data:
            raise ReplyError("the reply holds no base64 image (b64_json)")
        try:
            return base64.b64decode(data, validate=True)
        except (binascii.Error, ValueError):
            raise ReplyError("the reply's b64_json is not base64") from None

    def annotate(self, png: bytes, prompt: str, seed: int) -> str:
        """The JSON text of an annotation pass over the image ``png``."""
        url = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        content = [{"type": "text", "text": prompt}, {"type": "image_url", "image_url": {"url": url}}]
        messages: Any = [{"role": "user", "content": content}]
        reply: Any = self._call(
            lambda: self._client.chat.completions.create(
                model=self.annotation_model, messages=messages, seed=seed
            )
        )
        if not reply.choices:
            raise ReplyError("the reply holds no choices")
        return reply.choices[0].message.content or ""
