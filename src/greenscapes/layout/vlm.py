"""Layout proposers: the offline style engine and the VLM route, with fallback and K per site.

Both implement :class:`Proposer`: ``propose(inputs, seed) → Candidate`` (a painted image, its
instances in pixel space, optional viewpoints, a record for the manifest). K proposals of a site
are K calls with seeds seed, seed + 1, … (:func:`propose_many`).

The VLM route (:class:`VlmProposer`), one proposal:

1. **Edit**: the conditioning image (PNG) and the style's prompt go to the image model; the reply
   is validated and restored (:func:`~greenscapes.layout.vlm_validate.check_edit`). An endpoint
   without image editing (OpenAI-compatible, ``image_edit`` off) annotates the offline engine's
   painted image instead (recorded as the edit's backend ``offline``).
2. **Instances**: the accepted image is annotated with the annotation template: boxes, or dots when
   extraction from the image finds more than :data:`DOTS_ABOVE` instances (a large site, where a
   box list would run into the reply's token limit). A valid reply gives the instances; otherwise
   the instances are extracted from the image itself (the edit stands).
3. **Viewpoints**: the accepted image with the viewpoint template; a valid reply (at least 4 points
   on or snapped to the paths) gives the viewpoints, otherwise they come from the path network.

Every pass is retried as :mod:`greenscapes.layout.vlm_retry` says. When the edit fails or is
rejected on every attempt, a one-line warning names the backend and the reason and the whole
proposal comes from the offline engine with the same seed. The record of each proposal holds the
requested and the used backend, per pass the model, prompt, attempts, errors and validation
figures, where the instances came from, and the fallback reason. No record holds the key.
"""

from __future__ import annotations

import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any, Protocol

import numpy as np

from greenscapes.layout.context import SiteContext
from greenscapes.layout.extract import extract_instances
from greenscapes.layout.instances import Instances
from greenscapes.layout.procedural import propose
from greenscapes.layout.styles import PALETTE_HEX, TEMPLATE_DIR, Style
from greenscapes.layout.vlm_config import Backend
from greenscapes.layout.vlm_retry import PassFailedError, PassLog, RetryPolicy, run_pass
from greenscapes.layout.vlm_validate import (
    EditLimits,
    ViewpointRules,
    boxes_from_reply,
    check_edit,
    dots_from_reply,
    encode_png,
    parse_json,
    viewpoints_from_reply,
)
from greenscapes.site.raster import Masks
from greenscapes.viewpoint import Viewpoints

#: Above this many instances (extracted from the edited image) the dot variant replaces boxes.
DOTS_ABOVE = 150


@dataclass(frozen=True)
class ProposalInputs:
    """What a proposer sees of a site: its masks, conditioning image, context and the style."""

    masks: Masks
    base: np.ndarray
    context: SiteContext
    style: Style


@dataclass(frozen=True)
class Candidate:
    """One proposal: painted image, instances [px], viewpoints (None: from the path network),
    the offline engine's layer counts (None for a VLM edit) and the proposer record."""

    image: np.ndarray
    instances: Instances
    viewpoints: Viewpoints | None
    layer_counts: tuple[tuple[str, int], ...] | None
    record: dict[str, Any]


class Proposer(Protocol):
    """Anything that turns a site and a seed into a :class:`Candidate`."""

    def propose(self, inputs: ProposalInputs, seed: int) -> Candidate:
        """One proposal for ``inputs`` with ``seed``."""
        ...


class VlmClient(Protocol):
    """A VLM endpoint: :class:`~greenscapes.layout.vlm_gemini.GeminiClient` or
    :class:`~greenscapes.layout.vlm_openai.OpenAIClient`."""

    name: str
    can_edit: bool
    image_model: str
    annotation_model: str

    def edit(self, png: bytes, prompt: str, seed: int) -> bytes:
        """The edited image's bytes."""
        ...

    def annotate(self, png: bytes, prompt: str, seed: int) -> str:
        """The reply text of an annotation pass."""
        ...


@cache
def annotation_prompts() -> dict[str, str]:
    """The annotation template's prompts (``boxes``, ``dots``, ``viewpoints``), colours filled in."""
    data = tomllib.loads((TEMPLATE_DIR / "annotation.toml").read_text(encoding="utf-8"))
    keys = {"boxes": "prompt", "dots": "dots_prompt", "viewpoints": "viewpoints_prompt"}
    return {kind: str(data[key]).strip().format(**PALETTE_HEX) for kind, key in keys.items()}


class OfflineProposer:
    """The offline style engine (:func:`~greenscapes.layout.procedural.propose`) and extraction."""

    def propose(self, inputs: ProposalInputs, seed: int) -> Candidate:
        """Paint the style with ``seed`` and extract the instances from the painted image."""
        proposal = propose(inputs.context, inputs.base, inputs.style, seed)
        instances = extract_instances(proposal.image, unknown=~inputs.masks.editable)
        record = {"requested_backend": "offline", "backend": "offline", "seed": seed, "fallback_reason": None}
        return Candidate(proposal.image, instances, None, proposal.layer_counts, record)


@dataclass
class _Pass:
    """The record of one pass."""

    backend: str
    model: str | None
    prompt: str
    log: PassLog = field(default_factory=PassLog)
    status: str = "failed"
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "model": self.model,
            "prompt": self.prompt,
            "attempts": self.log.attempts,
            "errors": self.log.errors,
            "status": self.status,
            **self.details,
        }


class VlmProposer:
    """The VLM route (see the module docstring).

    Parameters
    ----------
    client
        The endpoint.
    policy
        Retries per pass.
    warn
        Receives the one-line warnings (fallbacks, failed annotation passes).
    limits, viewpoint_rules
        Validation tolerances (None: the defaults).
    sleep
        Waits between attempts [s].
    """

    def __init__(
        self,
        client: VlmClient,
        policy: RetryPolicy,
        warn: Callable[[str], None],
        limits: EditLimits | None = None,
        viewpoint_rules: ViewpointRules | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.client, self.policy, self.warn, self.sleep = client, policy, warn, sleep
        self.limits, self.viewpoint_rules = limits or EditLimits(), viewpoint_rules or ViewpointRules()
        self.offline = OfflineProposer()

    def _run(self, record: _Pass, attempt: Callable[[], Any], what: str, seed: int, instead: str) -> Any:
        """Run a pass with retries; on failure warn (what failed, why, what is done ``instead``)
        and return None."""
        try:
            result = run_pass(attempt, self.policy, record.log, self.sleep)
        except PassFailedError as exc:
            self.warn(f"{self.client.name}: proposal with seed {seed}: {what} failed: {exc}; {instead}")
            return None
        record.status = "accepted"
        return result

    def propose(self, inputs: ProposalInputs, seed: int) -> Candidate:
        """One proposal through the VLM, falling back to the offline engine when the edit fails."""
        masks, client = inputs.masks, self.client
        record: dict[str, Any] = {"requested_backend": client.name, "backend": client.name, "seed": seed}
        layer_counts = None
        if client.can_edit:
            edit = _Pass(client.name, client.image_model, inputs.style.prompt)
            png = encode_png(inputs.base)
            checked = self._run(
                edit,
                lambda: check_edit(
                    client.edit(png, edit.prompt, seed), inputs.base, masks.editable, self.limits
                ),
                "image edit",
                seed,
                "using the offline engine",
            )
            record["edit"] = edit.to_json() | ({"validation": checked.to_json()} if checked else {})
            if checked is None:
                fallback = self.offline.propose(inputs, seed)
                reason = f"image edit failed: {edit.log.errors[-1]}"
                return Candidate(
                    fallback.image,
                    fallback.instances,
                    None,
                    fallback.layer_counts,
                    fallback.record | record | {"backend": "offline", "fallback_reason": reason},
                )
            image = checked.image
            from_image = extract_instances(image, unknown=~masks.editable)
        else:
            offline = self.offline.propose(inputs, seed)
            image, from_image, layer_counts = offline.image, offline.instances, offline.layer_counts
            record["edit"] = {"backend": "offline", "status": "image editing not enabled for this endpoint"}
        instances, source = self._annotate(image, from_image, seed, record)
        viewpoints = self._viewpoints(image, masks, seed, record)
        record |= {"instances_from": source, "fallback_reason": None}
        return Candidate(image, instances, viewpoints, layer_counts, record)

    def _annotate(
        self, image: np.ndarray, from_image: Instances, seed: int, record: dict[str, Any]
    ) -> tuple[Instances, str]:
        """Instances from the box (or dot) pass, else from the image; updates ``record``."""
        kind = "dots" if len(from_image) > DOTS_ABOVE else "boxes"
        read = dots_from_reply if kind == "dots" else boxes_from_reply
        annotation = _Pass(self.client.name, self.client.annotation_model, annotation_prompts()[kind])
        png, shape = encode_png(image), image.shape[:2]

        def attempt() -> tuple[Instances, dict[str, int]]:
            return read(parse_json(self.client.annotate(png, annotation.prompt, seed)), shape)

        result = self._run(annotation, attempt, f"{kind} annotation", seed, "extracting from the image")
        if result is not None:
            annotation.details = result[1]
        record["annotation"] = annotation.to_json() | {"kind": kind}
        return (result[0], kind) if result is not None else (from_image, "image")

    def _viewpoints(
        self, image: np.ndarray, masks: Masks, seed: int, record: dict[str, Any]
    ) -> Viewpoints | None:
        """Viewpoints from the viewpoint pass, or None (the path network's); updates ``record``."""
        viewpoints = _Pass(self.client.name, self.client.annotation_model, annotation_prompts()["viewpoints"])
        png = encode_png(image)

        def attempt() -> tuple[Viewpoints, dict[str, int]]:
            text = self.client.annotate(png, viewpoints.prompt, seed)
            return viewpoints_from_reply(parse_json(text), masks, self.viewpoint_rules)

        result = self._run(
            viewpoints, attempt, "viewpoint annotation", seed, "viewpoints from the path network"
        )
        if result is not None:
            viewpoints.details = result[1]
        record["viewpoints"] = viewpoints.to_json()
        return result[0] if result is not None else None


def make_proposer(backend: Backend | None, warn: Callable[[str], None]) -> Proposer:
    """The offline engine (``backend`` None) or the VLM route through the named backend."""
    if backend is None:
        return OfflineProposer()
    client: VlmClient
    if backend.name == "gemini":
        from greenscapes.layout.vlm_gemini import GeminiClient

        client = GeminiClient(backend)
    else:
        from greenscapes.layout.vlm_openai import OpenAIClient

        client = OpenAIClient(backend)
    return VlmProposer(client, RetryPolicy(attempts=backend.attempts), warn)


def propose_many(proposer: Proposer, inputs: ProposalInputs, seed: int, k: int) -> list[Candidate]:
    """K proposals side by side, with seeds ``seed``, ``seed + 1``, …, ``seed + k − 1``."""
    return [proposer.propose(inputs, seed + i) for i in range(k)]
