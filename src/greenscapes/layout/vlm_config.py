"""VLM backend settings: model names, endpoint, timeouts, retries and the API key, checked up front.

Where each value comes from (first found wins):

- **API key**: the environment (``GEMINI_API_KEY`` for Gemini, ``OPENAI_API_KEY`` for an
  OpenAI-compatible endpoint), then ``api_key`` in the backend's table of the config file. Gemini
  and the hosted OpenAI API (no base URL) need one; an OpenAI-compatible local server usually
  does not, and gets the placeholder :data:`NO_KEY`. The key lives only in an :class:`ApiKey`,
  whose ``repr``/``str`` hide it; it is never printed, logged or written to an output or manifest.
- **Models and endpoint**: the command line (``--image-model``, ``--annotation-model``,
  ``--base-url``), then the config file, then :data:`DEFAULTS`.
- **Config file**: ``--vlm-config PATH``, else ``$GREENSCAPES_VLM_CONFIG``, else
  ``$XDG_CONFIG_HOME/greenscapes/vlm.toml`` (``~/.config/greenscapes/vlm.toml``); a missing
  default file is no error. TOML, one table per backend::

      timeout_s = 60          # per request
      attempts = 3            # per pass, including the first

      [gemini]
      api_key = "..."
      image_model = "gemini-2.5-flash-image"
      annotation_model = "gemini-2.5-flash"

      [openai]
      base_url = "http://localhost:11434/v1"   # e.g. Ollama; vLLM: http://localhost:8000/v1
      annotation_model = "qwen2.5vl:7b"
      image_edit = false      # the server implements /images/edits

Fail fast (:func:`resolve_backend`, before the site is read): the backend's SDK must be
importable (else the ``pip install 'greenscapes[vlm]'`` line), Gemini needs a key, and an
explicit base URL must accept a TCP connection within :data:`CONNECT_CHECK_S`.
"""

from __future__ import annotations

import math
import os
import socket
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from greenscapes.errors import ConfigError

BACKENDS = ("offline", "gemini", "openai")
#: Per backend: the default image-editing model, annotation model and endpoint (None: the SDK's).
DEFAULTS: Mapping[str, Mapping[str, str | None]] = {
    "gemini": {
        "image_model": "gemini-2.5-flash-image",
        "annotation_model": "gemini-2.5-flash",
        "base_url": None,
    },
    "openai": {"image_model": "gpt-image-1", "annotation_model": "gpt-4.1-mini", "base_url": None},
}
KEY_ENV = {"gemini": "GEMINI_API_KEY", "openai": "OPENAI_API_KEY"}
SDK_MODULE = {"gemini": "google.genai", "openai": "openai"}
CONFIG_ENV = "GREENSCAPES_VLM_CONFIG"
#: Sent as the key to OpenAI-compatible servers that need none (the SDK insists on one).
NO_KEY = "no-key"
#: Timeout [s] of the reachability check of an explicit base URL.
CONNECT_CHECK_S = 3.0
DEFAULT_TIMEOUT_S = 60.0
DEFAULT_ATTEMPTS = 3
INSTALL_HINT = "pip install 'greenscapes[vlm]'"


class ApiKey:
    """An API key that does not show itself: ``repr`` and ``str`` print ``ApiKey(***)``."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        """The key itself, for the SDK client only."""
        return self._value

    def __repr__(self) -> str:
        return "ApiKey(***)"

    __str__ = __repr__


@dataclass(frozen=True, slots=True)
class VlmSettings:
    """What the command line asks of the proposer backend (no key: see :class:`ApiKey`).

    Attributes
    ----------
    backend
        ``offline`` (default), ``gemini`` or ``openai``.
    image_model, annotation_model, base_url
        Overrides of the config file and :data:`DEFAULTS`; None keeps them.
    image_edit
        OpenAI-compatible endpoint: use its ``/images/edits`` (None: the config file, else off).
    timeout_s, attempts
        Per-request timeout [s] and attempts per pass; None: the config file, else the defaults.
    config_file
        The config file; None: ``$GREENSCAPES_VLM_CONFIG`` or the default location.
    """

    backend: str = "offline"
    image_model: str | None = None
    annotation_model: str | None = None
    base_url: str | None = None
    image_edit: bool | None = None
    timeout_s: float | None = None
    attempts: int | None = None
    config_file: Path | None = None


@dataclass(frozen=True, slots=True)
class Backend:
    """A checked backend, ready to build a client (see :func:`resolve_backend`)."""

    name: str
    image_model: str
    annotation_model: str
    base_url: str | None
    image_edit: bool
    timeout_s: float
    attempts: int
    key: ApiKey

    def describe(self) -> dict[str, Any]:
        """The settings for a manifest: everything but the key."""
        return {
            "backend": self.name,
            "image_model": self.image_model if self.image_edit else None,
            "annotation_model": self.annotation_model,
            "base_url": self.base_url,
            "timeout_s": self.timeout_s,
            "attempts": self.attempts,
        }


def config_path(settings: VlmSettings, env: Mapping[str, str]) -> tuple[Path, bool]:
    """The config file to read and whether it was named explicitly (then it must exist)."""
    if settings.config_file is not None:
        return settings.config_file, True
    if env.get(CONFIG_ENV):
        return Path(env[CONFIG_ENV]), True
    base = Path(env["XDG_CONFIG_HOME"]) if env.get("XDG_CONFIG_HOME") else Path.home() / ".config"
    return base / "greenscapes" / "vlm.toml", False


def read_config(path: Path, required: bool) -> dict[str, Any]:
    """The parsed config file ({} when an implicit default is missing).

    Raises
    ------
    ConfigError
        A named file that is missing, or a file that is not valid TOML.
    """
    if not path.is_file():
        if required:
            raise ConfigError(f"{path}: VLM config file not found")
        return {}
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the VLM config ({type(exc).__name__})") from None


def check_reachable(base_url: str, timeout_s: float = CONNECT_CHECK_S) -> None:
    """Open (and close) a TCP connection to the host of ``base_url``.

    Raises
    ------
    ConfigError
        A URL without http(s) scheme or host, or no connection within ``timeout_s``.
    """
    parts = urlsplit(base_url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ConfigError(f"--base-url {base_url!r}: expected http(s)://host[:port]/path")
    port = parts.port or (443 if parts.scheme == "https" else 80)
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ConfigError(
            f"--base-url {base_url}: endpoint unreachable ({exc.strerror or type(exc).__name__}); "
            "start the server or correct the URL"
        ) from None


def _number(value: Any, name: str, integer: bool) -> float:
    ok = isinstance(value, int if integer else int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or value <= 0:
        kind = "integer" if integer else "number"
        raise ConfigError(f"VLM {name} must be a positive {kind}, got {value!r}")
    return float(value)


def resolve_backend(settings: VlmSettings, env: Mapping[str, str] | None = None) -> Backend | None:
    """Check the requested backend before any work; None for the offline engine.

    Raises
    ------
    ConfigError
        An unknown backend, the ``[vlm]`` extra not installed, no Gemini key, an unreadable config
        file, an invalid timeout or attempt count, or an unreachable explicit base URL.
    """
    env = os.environ if env is None else env
    name = settings.backend
    if name not in BACKENDS:
        raise ConfigError(f"--backend {name!r}: choose one of {', '.join(BACKENDS)}")
    if name == "offline":
        return None
    if _missing(SDK_MODULE[name]):
        raise ConfigError(f"--backend {name} needs the VLM extra: {INSTALL_HINT}")
    path, required = config_path(settings, env)
    data = read_config(path, required)
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{name}] must be a table")
    key = env.get(KEY_ENV[name]) or table.get("api_key")
    if not key and name == "gemini":
        raise ConfigError(
            f"--backend gemini needs an API key: set {KEY_ENV[name]} or api_key in [gemini] of {path}"
        )
    if key is not None and not isinstance(key, str):
        raise ConfigError(f"{path}: [{name}] api_key must be a string")

    def pick(field: str, given: str | None) -> Any:
        return given or table.get(field) or DEFAULTS[name][field]

    timeout_s = data.get("timeout_s", DEFAULT_TIMEOUT_S) if settings.timeout_s is None else settings.timeout_s
    attempts = data.get("attempts", DEFAULT_ATTEMPTS) if settings.attempts is None else settings.attempts
    image_edit = table.get("image_edit", False) if settings.image_edit is None else settings.image_edit
    backend = Backend(
        name=name,
        image_model=str(pick("image_model", settings.image_model)),
        annotation_model=str(pick("annotation_model", settings.annotation_model)),
        base_url=pick("base_url", settings.base_url),
        image_edit=True if name == "gemini" else bool(image_edit),
        timeout_s=_number(timeout_s, "timeout_s", integer=False),
        attempts=int(_number(attempts, "attempts", integer=True)),
        key=ApiKey(key or NO_KEY),
    )
    if backend.base_url is None and not key:
        raise ConfigError(
            f"--backend {name} without --base-url needs an API key: set {KEY_ENV[name]} or api_key "
            f"in [{name}] of {path}"
        )
    if backend.base_url is not None:
        check_reachable(str(backend.base_url))
    return backend


def _missing(module: str) -> bool:
    """Whether importing ``module`` fails (its package may exist without it)."""
    try:
        __import__(module)
    except ImportError:
        return True
    return False
