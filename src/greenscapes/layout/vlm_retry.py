"""Bounded retries of one VLM pass: request, parse and validate, with exponential back-off.

A pass is retried when the request fails transiently (timeout, connection error, HTTP 429, 5xx:
:class:`TransientError`) or the reply does not validate (:class:`ReplyError`); any other HTTP
error (:class:`PermanentError`: 400, 401, 403, 404, …) ends the pass at once. Before attempt
n + 1 (n = 1, 2, …) the pass waits

    delay_s = min(base_delay_s · 2^(n − 1), max_delay_s)

after a transient error, or the server's ``Retry-After`` (header, or Gemini's ``RetryInfo``)
when it is given, capped at ``max_delay_s``; an invalid reply is retried at once. No jitter, so
a run is reproducible. The SDKs' own retries are switched off (Gemini: no ``retry_options``;
OpenAI: ``max_retries=0``): this module is the only retry mechanism, so attempts never multiply.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

from greenscapes.errors import ProposerError

T = TypeVar("T")
#: HTTP statuses retried as transient: timeout, too many requests, server errors.
RETRIED_STATUS = (408, 429, 500, 502, 503, 504)


class TransientError(Exception):
    """A request that may succeed when repeated; ``retry_after_s`` is the server's hint, if any."""

    def __init__(self, reason: str, retry_after_s: float | None = None) -> None:
        super().__init__(reason)
        self.retry_after_s = retry_after_s


class PermanentError(Exception):
    """A request that will fail again (authentication, unknown model, bad request)."""


class ReplyError(Exception):
    """A reply that arrived but does not validate (garbage, wrong size, off palette, …)."""


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """Attempts per pass and the back-off (see the module docstring).

    Attributes
    ----------
    attempts
        Attempts per pass, the first included (≥ 1).
    base_delay_s
        Wait [s] before the second attempt after a transient error; doubles each time.
    max_delay_s
        Cap [s] of every wait, the server's ``Retry-After`` included.
    """

    attempts: int = 3
    base_delay_s: float = 1.0
    max_delay_s: float = 20.0

    def delay_s(self, attempt: int, retry_after_s: float | None) -> float:
        """Wait [s] after failed attempt ``attempt`` (1-based) with a transient error."""
        wanted = self.base_delay_s * 2 ** (attempt - 1) if retry_after_s is None else retry_after_s
        return min(max(wanted, 0.0), self.max_delay_s)


@dataclass
class PassLog:
    """What happened in a pass: attempts made and one reason per failed attempt."""

    attempts: int = 0
    errors: list[str] = field(default_factory=list)


class PassFailedError(ProposerError):
    """A pass that failed on every attempt (or permanently); ``log`` says how."""

    def __init__(self, reason: str, log: PassLog) -> None:
        super().__init__(reason)
        self.log = log


def run_pass(
    attempt: Callable[[], T], policy: RetryPolicy, log: PassLog, sleep: Callable[[float], None] = time.sleep
) -> T:
    """Call ``attempt`` until it returns, at most ``policy.attempts`` times.

    Raises
    ------
    PassFailedError
        Every attempt failed, or one failed permanently; the message is the last reason.
    """
    while True:
        log.attempts += 1
        try:
            return attempt()
        except (TransientError, ReplyError, PermanentError) as exc:
            log.errors.append(str(exc))
            if isinstance(exc, PermanentError) or log.attempts >= policy.attempts:
                tries = f"{log.attempts} attempt{'s' if log.attempts > 1 else ''}"
                raise PassFailedError(f"{exc} (after {tries})", log) from None
            if isinstance(exc, TransientError):
                sleep(policy.delay_s(log.attempts, exc.retry_after_s))


def retry_after_s(headers: Any, details: Any) -> float | None:
    """The server's retry delay [s]: a numeric ``Retry-After`` header, else Gemini's
    ``google.rpc.RetryInfo`` ``retryDelay`` ("5s"); None when neither is given."""
    value = headers.get("retry-after") if headers is not None else None
    if value is not None:
        try:
            return float(value)
        except ValueError:
            pass
    error = details.get("error", {}) if isinstance(details, dict) else {}
    for detail in error.get("details", []) if isinstance(error, dict) else []:
        delay = detail.get("retryDelay") if isinstance(detail, dict) else None
        if isinstance(delay, str) and delay.endswith("s"):
            try:
                return float(delay[:-1])
            except ValueError:
                continue
    return None
