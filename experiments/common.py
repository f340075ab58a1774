"""What the experiments share: the sites, one refinement run, the per-unit resume cache, statistics.

A *refinement run* is what ``greenscapes design`` does between the proposal and its files
(:func:`prepare`: propose, repair, score the prior; :func:`refine`: CMA-ES on an executor), without
the output folder, so that an experiment can run dozens of them and keep only their numbers.

A *unit* is one resumable piece of an experiment (a seed, a preset, a scene): its JSON record is
written under ``OUT/results/.partial/EXPERIMENT/`` as soon as it is done, keyed by the experiment's
settings, so a killed run restarted with the same command and settings resumes after the last
finished unit; the folder is removed when the experiment's own JSON is written.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.evaluate import Evaluator, EvaluatorConfig
from greenscapes.export.outdir import write_json
from greenscapes.layout.repair import RepairField
from greenscapes.optimize.encoding import Encoding
from greenscapes.optimize.objective import Objective, load_objective
from greenscapes.optimize.refine import RefineConfig, start, step
from greenscapes.parallel import EvaluationJob, make_executor, one_blas_thread
from greenscapes.pipeline.propose import RANDOM_PRIOR, Proposals, ProposeRequest, make_proposals
from greenscapes.pipeline.scenes import standing_as_design
from greenscapes.scene import Scene
from greenscapes.site.geojson import load_json

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("GREENSCAPES_SHARED_DATA", REPO.parent / "shared" / "data"))
OSM = SHARED_DATA / "osm"
#: The README's prompt: the style every styled proposal of the experiments uses.
PROMPT = "picturesque clumps and open lawns"
#: Custom objectives of the experiments (TOML in the presets' form, every number with its rationale).
OBJECTIVES = Path(__file__).resolve().parent / "objectives"


@dataclass(frozen=True)
class SiteSpec:
    """A site as ``greenscapes`` reads it: the OSM file (None: the embedded demo) and the lot."""

    name: str
    title: str
    path: Path | None
    lot: str | None


DEMO = SiteSpec("demo", "Vanha kirkkopuisto (demo)", None, None)
KAISANIEMI = SiteSpec("kaisaniemi", "Kaisaniemen puisto", OSM / "helsinki_center.osm.pbf", "relation/6627217")


def objective(name: str) -> Objective:
    """An experiment's own objective, ``experiments/objectives/NAME.toml``."""
    return load_objective(OBJECTIVES / f"{name}.toml")


@dataclass
class Prepared:
    """A scored prior: the proposal, its scene, the Evaluator anchored on it, its encoding and
    metrics, and the set-up time [s]."""

    site: SiteSpec
    made: Proposals
    prior: Scene
    evaluator: Evaluator
    encoding: Encoding
    metrics: dict[str, float | None]
    setup_s: float


def prepare(
    site: SiteSpec, request: ProposeRequest, scene: Callable[[Scene], Scene] | None = None
) -> Prepared:
    """Propose and repair as ``greenscapes design`` does (with ``--prior existing``, its standing
    trees refined: :func:`~greenscapes.pipeline.scenes.standing_as_design`), build the Evaluator,
    score the prior. ``scene`` may replace the proposal's scene by another on the same site (a
    subset, for timing)."""
    t0 = time.perf_counter()
    made = make_proposals(site.path, site.lot, request, SiteConfig())
    prior = made.built[0].scene if scene is None else scene(made.built[0].scene)
    if request.prior not in (None, RANDOM_PRIOR):
        prior, field = standing_as_design(prior, made.loaded)
    else:
        field = RepairField.from_masks(made.loaded.masks)
    with one_blas_thread():
        evaluator = Evaluator(prior.static, EvaluatorConfig())
        evaluator.anchor(prior)
        metrics = dict(evaluator.values(prior))
    encoding = Encoding.of(prior, field)
    return Prepared(site, made, prior, evaluator, encoding, metrics, time.perf_counter() - t0)


def refine(
    prep: Prepared,
    goal: Objective,
    config: RefineConfig,
    executor: str,
    workers: int | None = None,
) -> tuple[dict[str, Any], Scene]:
    """CMA-ES from a prepared prior (:mod:`greenscapes.optimize.refine`); returns the run's record
    (prior and refined metrics, terms and costs, substitutions, the best generation, the wall time
    of every generation [s] and of the executor's start [s]) and the refined scene."""
    loaded = prep.made.loaded
    search = start(prep.encoding, goal, prep.metrics, config)
    lot = loaded.lot_spec.describe() if prep.site.lot else None
    job = EvaluationJob.of(
        prep.prior,
        prep.site.path,
        lot,
        SiteConfig(),
        prep.evaluator.config,
        prep.encoding.index,
        prep.evaluator.fingerprint,
    )
    t0 = time.perf_counter()
    pool = make_executor(executor, job, workers)
    start_s = time.perf_counter() - t0
    try:
        rows = [step(search, prep.encoding, goal, pool.evaluate, config) for _ in range(config.generations)]
    finally:
        pool.close()
    refined = prep.encoding.scene(search.best.decoded)
    record = {
        "instances": len(prep.prior),
        "refined_instances": len(prep.encoding.index),
        "dimension": prep.encoding.dimension,
        "population": int(search.es.popsize),
        "generations": config.generations,
        "seed": config.seed,
        "prior_metrics": prep.metrics,
        "refined_metrics": search.best.metrics,
        "prior_terms": goal.term_values(prep.metrics),
        "refined_terms": search.best.terms,
        "prior_cost": goal.cost(prep.metrics),
        "refined_cost": search.best.cost,
        "best_generation": search.best.generation,
        "substitutions": int(rows[-1]["substitutions"]),
        "setup_s": prep.setup_s,
        "executor_start_s": start_s,
        "generation_s": [float(r["wall_s"]) for r in rows],
    }
    return record, refined


def deviations(goal: Objective, metrics: Mapping[str, float | None]) -> dict[str, float | None]:
    """|m_i − t_i| of every ``target`` term of ``goal`` (None where the metric is absent)."""
    out: dict[str, float | None] = {}
    for term in goal.terms:
        if term.mode == "target" and term.target is not None:
            value = metrics.get(term.metric)
            out[term.name] = None if value is None else abs(float(value) - term.target)
    return out


def mean_std(values: Sequence[float | None]) -> dict[str, float | int | None]:
    """μ and the sample σ of the finite values, and how many there were (σ None below two)."""
    v = [float(x) for x in values if x is not None and math.isfinite(x)]
    return {
        "mean": statistics.fmean(v) if v else None,
        "std": statistics.stdev(v) if len(v) > 1 else None,
        "n": len(v),
    }


def r2_bias(surrogate: np.ndarray, reference: np.ndarray) -> dict[str, float | int]:
    """Agreement of a surrogate with its reference over paired samples: R² = 1 − SS_res/SS_tot
    (about the reference's mean; 1 − Σ(s − r)²/Σ(r − r̄)²), bias = mean(s − r), RMSE, Pearson r."""
    s, r = np.asarray(surrogate, float).ravel(), np.asarray(reference, float).ravel()
    d = s - r
    ss_tot = float(np.sum((r - r.mean()) ** 2))
    corr = float(np.corrcoef(s, r)[0, 1]) if len(s) > 1 and s.std() > 0 and r.std() > 0 else math.nan
    return {
        "n": len(s),
        "r2": 1.0 - float(np.sum(d * d)) / ss_tot if ss_tot > 0 else math.nan,
        "bias": float(d.mean()),
        "rmse": float(np.sqrt(np.mean(d * d))),
        "pearson_r": corr,
    }


def plain(value: Any) -> Any:
    """A JSON-ready copy: NumPy scalars and arrays as Python numbers and lists, NaN and ±inf as None."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


class Units:
    """The resume cache of one experiment (module docstring)."""

    def __init__(self, out: Path, name: str, settings: Mapping[str, Any]) -> None:
        key = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]
        self.folder = out / "results" / ".partial" / name / key

    def get(self, unit: str, compute: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
        """The unit's record: read back when a killed run finished it, else ``compute(*args)``, saved."""
        path = self.folder / f"{unit}.json"
        if path.is_file():
            record: dict[str, Any] = load_json(path)
            return record
        record = plain(compute(*args))
        self.folder.mkdir(parents=True, exist_ok=True)
        write_json(path, record)
        return record

    def clear(self) -> None:
        """Forget the units (the experiment's JSON is written)."""
        import shutil

        shutil.rmtree(self.folder.parent, ignore_errors=True)
