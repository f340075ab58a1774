"""Style templates (data files) and the resolution of a free-text prompt to one of them.

Each ``templates/<name>.toml`` holds a style: its title and one-line summary, the VLM prompt, the
words that name it (``synonyms``, whole phrases) and weighted ``keywords`` (word prefixes), crown
sizes per class, an optional symmetry, the planting's ``[irregularity]`` (:class:`Irregularity`), the
ranges of the layout descriptors it ``[aims]`` for (:func:`greenscapes.sim.style_metrics.layout_descriptors`,
checked by the tests on every shared site), and the ordered planting ``layers`` (each a generator
``kind`` from :mod:`greenscapes.layout.primitives` with its numbers and a rationale).
``templates/annotation.toml`` holds the instructions a VLM gets for returning boxes.

Prompt → style (deterministic): the prompt is lower-cased and split into words (hyphens split); a
style scores 3 for each synonym phrase found, unless it lies inside a longer phrase found ("modernist"
in "post modernist"), and w for each keyword that begins a word outside the phrases found for other
styles; the highest score wins, ties going to the earlier style in :data:`STYLE_ORDER`; a prompt
that names no style falls back to ``semi_random`` (reported as unmatched). Explicit parameters
override the template: a density factor multiplies every layer's ``density_per_ha`` and ``count``;
a spacing replaces the ``spacing_m`` of every tree layer; a class mix replaces every layer's ``mix``.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from importlib.resources import files
from pathlib import Path
from types import MappingProxyType
from typing import Any

from greenscapes.errors import ConfigError
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.raster import PALETTE_RGB

#: ``{grass}``, ``{large_tree}`` … in template prompts become the palette's hex colours.
PALETTE_HEX: Mapping[str, str] = {k: "#{:02X}{:02X}{:02X}".format(*v) for k, v in PALETTE_RGB.items()}

TEMPLATE_DIR = Path(str(files("greenscapes") / "layout" / "templates"))
STYLE_ORDER: tuple[str, ...] = (
    "formal",
    "picturesque",
    "modernist",
    "allee",
    "border",
    "garden_rooms",
    "semi_random",
    "boundary_band",
    "clustered",
    "agroecological",
    "east_asian",
    "infrastructural",
    "post_modernist",
    "memorial",
    "woodland",
    "parkland",
    "shade_paths",
)
FALLBACK_STYLE = "semi_random"
#: Default crown radii [m] per class: mature urban crowns (cf. the species table's a, b).
DEFAULT_SIZES_M: Mapping[str, tuple[float, float]] = {
    "large_tree": (5.0, 7.0),
    "small_tree": (3.0, 4.5),
    "shrub": (1.2, 2.0),
}
_SYNONYM_SCORE = 3.0


@dataclass(frozen=True)
class Layer:
    """One planting layer: a generator kind and its parameters."""

    kind: str
    params: Mapping[str, Any]


@dataclass(frozen=True)
class Irregularity:
    """How far a planting departs from its drawing, as real plantings do (a style's
    ``[irregularity]``; a layer with ``regular = true``, a clipped hedge say, keeps its drawing).

    Attributes
    ----------
    tolerance_m
        σ of the planting position error [m]: each plant moves by a normal (σ, σ) offset, a mirrored
        partner independently of its twin.
    missing
        Fraction of the planted positions left empty (losses not replaced), in [0, 1): each
        candidate (a mirrored pair together) is dropped with this probability.
    age_spread
        σ of ln(crown radius): plants of mixed ages, each crown radius multiplied by exp(σ·N(0, 1)),
        clipped to ×[0.6, 1.4] (:data:`~greenscapes.layout.procedural.MAX_AGE_FACTOR`).
    """

    tolerance_m: float = 0.0
    missing: float = 0.0
    age_spread: float = 0.0

    def __post_init__(self) -> None:
        if not (self.tolerance_m >= 0 and 0 <= self.missing < 1 and self.age_spread >= 0):
            raise ValueError(f"irregularity out of range: {self}")


@dataclass(frozen=True)
class Style:
    """A resolved style template (see the module docstring)."""

    name: str
    title: str
    summary: str
    prompt: str
    synonyms: tuple[str, ...]
    keywords: Mapping[str, float]
    sizes_m: Mapping[str, tuple[float, float]]
    layers: tuple[Layer, ...]
    symmetry: str | None = None
    irregularity: Irregularity = Irregularity()
    aims: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    density_factor: float = 1.0
    spacing_m: float | None = None
    mix: Mapping[str, float] | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def layer_params(self, layer: Layer) -> dict[str, Any]:
        """A layer's parameters with the explicit overrides applied."""
        p = dict(layer.params)
        for key in ("density_per_ha", "count"):
            if key in p and self.density_factor != 1.0:
                p[key] = p[key] * self.density_factor
        if self.spacing_m is not None and "spacing_m" in p and p.get("class") != "shrub":
            p["spacing_m"] = self.spacing_m
        if self.mix is not None and "mix" in p:
            p["mix"] = dict(self.mix)
        return p

    def to_json(self) -> dict[str, Any]:
        """The resolved style for proposal.json."""
        return {
            "name": self.name,
            "title": self.title,
            "summary": self.summary,
            "symmetry": self.symmetry,
            "irregularity": dataclasses.asdict(self.irregularity),
            "aims": {k: list(v) for k, v in self.aims.items()},
            "overrides": dict(self.overrides),
            "prompt": self.prompt,
        }


def _style(path: Path) -> Style:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        sizes = {**DEFAULT_SIZES_M, **{k: tuple(v) for k, v in data.get("sizes_m", {}).items()}}
        layers = tuple(
            Layer(d["kind"], {k: v for k, v in d.items() if k not in ("kind", "rationale")})
            for d in data["layers"]
        )
        return Style(
            name=data["name"],
            title=data["title"],
            summary=data["summary"],
            prompt=data["prompt"].strip().format(**PALETTE_HEX),
            synonyms=tuple(s.lower() for s in data.get("synonyms", [])),
            keywords={k.lower(): float(v) for k, v in data.get("keywords", {}).items()},
            sizes_m=sizes,
            layers=layers,
            symmetry=data.get("symmetry"),
            irregularity=Irregularity(
                **{k: float(v) for k, v in data.get("irregularity", {}).items() if k != "rationale"}
            ),
            aims={k: (float(v[0]), float(v[1])) for k, v in data.get("aims", {}).items() if k != "rationale"},
        )
    except (OSError, KeyError, TypeError, ValueError, IndexError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: invalid style template ({exc})") from None


@lru_cache(maxsize=1)
def load_styles() -> dict[str, Style]:
    """All style templates, in :data:`STYLE_ORDER`."""
    return {name: _style(TEMPLATE_DIR / f"{name}.toml") for name in STYLE_ORDER}


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower().replace("é", "e").replace("-", " "))


@lru_cache(maxsize=64)
def score_styles(prompt: str) -> Mapping[str, float]:
    """The score of every style for a prompt (see the module docstring), read-only: kept per
    prompt, since a batch resolves its one prompt for every lot (2 ms each)."""
    words = _words(prompt)
    styles = load_styles()
    # every occurrence of every synonym phrase: (word span, style)
    found = []
    for name, style in styles.items():
        for syn in style.synonyms:
            phrase = _words(syn)
            for i in range(len(words) - len(phrase) + 1):
                if words[i : i + len(phrase)] == phrase:
                    found.append((range(i, i + len(phrase)), name))
    # a phrase inside a longer matched phrase ("modernist" in "post modernist") does not count
    kept = [
        (span, name)
        for span, name in found
        if not any(len(o) > len(span) and o.start <= span.start and span.stop <= o.stop for o, _ in found)
    ]
    scores: dict[str, float] = {}
    for name, style in styles.items():
        # nor do the words of another style's phrase for this style's keywords
        free = [w for i, w in enumerate(words) if not any(i in span for span, n in kept if n != name)]
        score = _SYNONYM_SCORE * sum(n == name for _, n in kept)
        score += sum(w for kw, w in style.keywords.items() if any(word.startswith(kw) for word in free))
        scores[name] = score
    return MappingProxyType(scores)


@dataclass(frozen=True)
class Resolution:
    """The chosen style, whether the prompt named one, and the scores."""

    style: Style
    matched: bool
    scores: Mapping[str, float]


def resolve_style(
    prompt: str,
    density_factor: float | None = None,
    spacing_m: float | None = None,
    mix: Mapping[str, float] | None = None,
) -> Resolution:
    """The style a prompt names, with explicit parameters applied (see the module docstring)."""
    scores = score_styles(prompt)
    best = max(STYLE_ORDER, key=lambda n: (scores[n], -STYLE_ORDER.index(n)))
    matched = scores[best] > 0
    style = load_styles()[best if matched else FALLBACK_STYLE]
    overrides: dict[str, Any] = {}
    if density_factor is not None:
        if not density_factor > 0:
            raise ConfigError(f"--density must be a positive factor, got {density_factor}")
        style = replace(style, density_factor=density_factor)
        overrides["density_factor"] = density_factor
    if spacing_m is not None:
        if not spacing_m > 0:
            raise ConfigError(f"--spacing must be a positive number of metres, got {spacing_m}")
        style = replace(style, spacing_m=spacing_m)
        overrides["spacing_m"] = spacing_m
    if mix is not None:
        unknown = set(mix) - set(PLANT_CLASSES)
        if unknown or not mix or any(v < 0 for v in mix.values()) or sum(mix.values()) <= 0:
            raise ConfigError(f"--mix: expected fractions of {', '.join(PLANT_CLASSES)}, got {dict(mix)}")
        style = replace(style, mix=dict(mix))
        overrides["mix"] = dict(mix)
    return Resolution(style=replace(style, overrides=overrides), matched=matched, scores=scores)


def parse_mix(text: str) -> dict[str, float]:
    """``large_tree=0.5,shrub=0.5`` → {"large_tree": 0.5, "shrub": 0.5}."""
    out = {}
    for part in text.split(","):
        key, _, value = part.partition("=")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise ConfigError(
                f"--mix {text!r}: expected class=fraction pairs, e.g. large_tree=0.6,shrub=0.4"
            ) from None
    return out
