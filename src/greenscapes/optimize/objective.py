"""The refinement's objective: five weighted terms and a regulariser, read from TOML.

E(θ) = Σ_i w_i·term_i(m(θ)) + w_reg·reg(θ), over the terms i of :data:`TERMS`, each on one
metric m_i of the :class:`~greenscapes.evaluate.Evaluator` (the skyline term on the flatness,
the periodicity or the fit to a target profile, chosen per objective), with a mode:

- ``target``: ((m_i − t_i)/s_i)², the squared distance to a target t_i in units of the term's
  scale s_i;
- ``raise``: −m_i/s_i; ``lower``: +m_i/s_i (the normalised value, to push up or down).

The regulariser keeps the sizes near the prior's: reg = mean over the refined instances of
(ln s_xy − ln s⁰_xy)² + (ln s_z − ln s⁰_z)², the squared log-deviation of the scale
multipliers from their initial values (0 at the prior; 0.2 for a crown 1.56× or 0.64× as wide).

Objectives are data: a TOML file with ``name``, ``summary``, one ``[terms.NAME]`` table per term
(``mode``, ``weight``, ``scale``, ``target`` for ``target``, ``metric`` for the skyline, and a
``rationale`` sentence for every number) and a ``[regularizer]`` table (``weight``,
``rationale``). The presets live beside this module (``greenscapes presets`` lists them).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from greenscapes.errors import ConfigError

#: The terms, in the order of tables and history.csv.
TERMS: tuple[str, ...] = ("svf", "skyline", "path_shade", "acoustic", "biomass")
#: The metric each term reads (the skyline's is chosen by ``metric``).
TERM_METRIC: Mapping[str, str] = {
    "svf": "svf",
    "path_shade": "path_shade",
    "acoustic": "acoustic_db_mean",
    "biomass": "biomass_t_per_ha",
}
SKYLINE_METRICS: Mapping[str, str] = {
    "flatness": "skyline_flatness",
    "periodicity": "skyline_periodicity",
    "fit": "skyline_fit",
}
MODES: tuple[str, ...] = ("target", "raise", "lower")
_PRESETS = files("greenscapes.optimize") / "presets"


@dataclass(frozen=True, slots=True)
class Term:
    """One term: its metric, mode, weight w, scale s and target t (``target`` mode only)."""

    name: str
    metric: str
    mode: str
    weight: float
    scale: float
    target: float | None
    rationale: str

    def value(self, metric_value: float) -> float:
        """The unweighted term of a metric value (module docstring)."""
        if self.mode == "target":
            assert self.target is not None
            return ((metric_value - self.target) / self.scale) ** 2
        sign = -1.0 if self.mode == "raise" else 1.0
        return sign * metric_value / self.scale

    def to_json(self) -> dict[str, Any]:
        return {"metric": self.metric, "mode": self.mode, "weight": self.weight, "scale": self.scale,
                "target": self.target, "rationale": self.rationale}  # fmt: skip


@dataclass(frozen=True, slots=True)
class Objective:
    """A named objective: its terms (weight 0 terms are reported, not counted) and regulariser."""

    name: str
    summary: str
    terms: tuple[Term, ...]
    reg_weight: float
    reg_rationale: str
    source: str

    def metrics_needed(self) -> tuple[str, ...]:
        """The metrics of the terms."""
        return tuple(t.metric for t in self.terms)

    def term_values(self, metrics: Mapping[str, float | None]) -> dict[str, float]:
        """Each term's unweighted value from the metrics (NaN where a metric is missing or NaN)."""
        out = {}
        for t in self.terms:
            v = metrics.get(t.metric)
            out[t.name] = t.value(float(v)) if v is not None and math.isfinite(v) else math.nan
        return out

    def absent_terms(self, metrics: Mapping[str, float | None]) -> list[Term]:
        """The weighted terms whose metric is missing or not finite."""
        values = self.term_values(metrics)
        return [t for t in self.terms if t.weight != 0.0 and not math.isfinite(values[t.name])]

    def without(self, names: Sequence[str]) -> Objective:
        """The objective with the terms ``names`` weighted 0 (still reported, no longer counted)."""
        terms = tuple(dataclasses.replace(t, weight=0.0) if t.name in names else t for t in self.terms)
        return dataclasses.replace(self, terms=terms)

    def cost(self, metrics: Mapping[str, float | None], regularizer: float = 0.0) -> float:
        """E = Σ w_i·term_i + w_reg·reg; ``inf`` when a weighted term cannot be computed."""
        values = self.term_values(metrics)
        total = self.reg_weight * regularizer
        for t in self.terms:
            if t.weight == 0.0:
                continue
            v = values[t.name]
            if not math.isfinite(v):
                return math.inf
            total += t.weight * v
        return float(total)

    def to_json(self) -> dict[str, Any]:
        """The resolved objective, for manifests and metrics.json."""
        return {"name": self.name, "summary": self.summary, "source": self.source,
                "terms": {t.name: t.to_json() for t in self.terms},
                "regularizer": {"weight": self.reg_weight, "rationale": self.reg_rationale}}  # fmt: skip


def scale_regularizer(scale: np.ndarray, scale0: np.ndarray) -> float:
    """reg = mean_i Σ_k (ln s_ik − ln s⁰_ik)² over (n, 2) scales (0 for no instance)."""
    if not len(scale):
        return 0.0
    d = np.log(np.asarray(scale, float)) - np.log(np.asarray(scale0, float))
    return float(np.mean(np.sum(d * d, axis=1)))


def _number(where: str, table: Mapping[str, Any], key: str, positive: bool = False) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if value < 0 or (positive and value == 0):
        raise ConfigError(f"{where}: '{key}' must be {'> 0' if positive else '>= 0'}, got {value!r}")
    return float(value)


def _rationale(where: str, table: Mapping[str, Any]) -> str:
    text = table.get("rationale")
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{where}: every number needs a 'rationale' sentence")
    return " ".join(text.split())


def _term(source: str, name: str, table: Any) -> Term:
    where = f"{source}: [terms.{name}]"
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table")
    unknown = set(table) - {"mode", "weight", "scale", "target", "metric", "rationale"}
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}")
    mode = table.get("mode")
    if mode not in MODES:
        raise ConfigError(f"{where}: 'mode' must be one of {', '.join(MODES)}, got {mode!r}")
    if name == "skyline":
        choice = table.get("metric")
        if choice not in SKYLINE_METRICS:
            raise ConfigError(
                f"{where}: 'metric' must be one of {', '.join(SKYLINE_METRICS)}, got {choice!r}"
            )
        metric = SKYLINE_METRICS[str(choice)]
    elif "metric" in table:
        raise ConfigError(f"{where}: only the skyline term chooses its 'metric'")
    else:
        metric = TERM_METRIC[name]
    target = _number(where, table, "target") if mode == "target" else None
    if mode != "target" and "target" in table:
        raise ConfigError(f"{where}: 'target' is only for mode 'target'")
    weight, scale = _number(where, table, "weight"), _number(where, table, "scale", positive=True)
    return Term(name, metric, str(mode), weight, scale, target, _rationale(where, table))


def parse_objective(doc: Mapping[str, Any], source: str) -> Objective:
    """An :class:`Objective` from a parsed TOML document; ``source`` names it in messages.

    Raises
    ------
    ConfigError
        A missing or unknown term, mode or key, a number that is not finite or out of range, a
        number without its rationale, no term with a weight.
    """
    name, summary = doc.get("name"), doc.get("summary")
    if not isinstance(name, str) or not name or not isinstance(summary, str):
        raise ConfigError(f"{source}: needs 'name' and 'summary' strings")
    terms = doc.get("terms")
    if not isinstance(terms, dict):
        raise ConfigError(f"{source}: needs a [terms.NAME] table for each of {', '.join(TERMS)}")
    missing, unknown = set(TERMS) - set(terms), set(terms) - set(TERMS)
    if missing or unknown:
        raise ConfigError(f"{source}: terms must be exactly {', '.join(TERMS)} (missing {sorted(missing)}, "
                          f"unknown {sorted(unknown)})")  # fmt: skip
    parsed = tuple(_term(source, t, terms[t]) for t in TERMS)
    if not any(t.weight > 0 for t in parsed):
        raise ConfigError(f"{source}: every term has weight 0; nothing to optimise")
    reg = doc.get("regularizer")
    if not isinstance(reg, dict):
        raise ConfigError(f"{source}: needs a [regularizer] table with 'weight' and 'rationale'")
    where = f"{source}: [regularizer]"
    extra = set(doc) - {"name", "summary", "terms", "regularizer"}
    if extra:
        raise ConfigError(f"{source}: unknown keys {sorted(extra)}")
    return Objective(name, " ".join(summary.split()), parsed, _number(where, reg, "weight"),
                     _rationale(where, reg), source)  # fmt: skip


def load_objective(path: Path) -> Objective:
    """Read an objective TOML file (``--objective``)."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file (given as --objective)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the objective ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    return parse_objective(doc, str(path))


@cache
def presets() -> dict[str, Objective]:
    """The packaged presets by name, in file-name order."""
    out = {}
    for item in sorted(_PRESETS.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            objective = parse_objective(
                tomllib.loads(item.read_text(encoding="utf-8")), f"preset {item.name}"
            )
            out[objective.name] = objective
    return out


def preset(name: str) -> Objective:
    """A packaged preset; an unknown name is a ConfigError listing the presets."""
    known = presets()
    if name not in known:
        raise ConfigError(f"--preset {name!r}: no such preset; choose one of {', '.join(known)}")
    return known[name]
