"""CMA-ES refinement of a repaired prior (pycma, ask/tell), keeping the best candidate.

Per generation: λ candidates θ are drawn (``ask``), decoded (:class:`~.encoding.Encoding`: the
species prior substitutes species, the sizes follow θ clamped to their feasibility box, so every
candidate is feasible), scored in a batch by the caller's ``evaluate`` (an executor: serial,
processes or Dask), and their costs

    E(θ) = Σ_i w_i·term_i + w_reg·reg,   reg = mean_i (ln r_i/r⁰_i)² + (ln h_i/h⁰_i)²

(:func:`regularizer`, taken before the clamp) handed back (``tell``). A cost that is NaN or
infinite (a metric that could not be computed) becomes the generation's worst finite cost plus
P = :attr:`RefineConfig.penalty`, so CMA-ES never sees it, and such a candidate is never kept. The
best candidate over all generations is returned; the prior itself is the first best, so
refinement never ends worse than it started.

pycma is used with its files, console output and signals off, its own random numbers replaced by a
seeded :class:`numpy.random.Generator` (``randn`` option; ``seed`` = NaN leaves NumPy's global state
alone), the population λ = max(4, ⌊4 + 3 ln n⌋) (its default) and, for n above
:attr:`RefineConfig.diagonal_above`, the diagonal (linear-memory) covariance (``CMA_diagonal``),
since the full covariance update costs about 0.1 s per generation at n = 2000. The bounds are the
encoding's (a sum θ_i + g_c is bounded, not a coordinate), so pycma runs unbounded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cma
import numpy as np

from greenscapes.optimize.encoding import LOG_UNIT, Decoded, Encoding
from greenscapes.optimize.objective import Objective


@dataclass(frozen=True)
class RefineConfig:
    """The search's settings.

    Attributes
    ----------
    generations
        G, the generation budget.
    sigma0
        Initial step in θ units (0.5: half a class spread in z′, a size factor of about 1.13).
    seed
        Seeds the candidates' random numbers.
    popsize
        λ; None for pycma's default max(4, ⌊4 + 3 ln n⌋).
    diagonal_above
        Search dimensions n above which the covariance is diagonal.
    penalty
        P, the step above the generation's worst finite cost given to a candidate whose cost is not
        finite.
    """

    generations: int = 100
    sigma0: float = 0.5
    seed: int = 0
    popsize: int | None = None
    diagonal_above: int = 400
    penalty: float = 10.0

    def __post_init__(self) -> None:
        if self.generations < 1:
            raise ValueError(f"generations must be at least 1, got {self.generations}")
        if not self.sigma0 > 0 or not self.penalty > 0:
            raise ValueError("sigma0 and penalty must be > 0")
        if self.popsize is not None and self.popsize < 2:
            raise ValueError(f"popsize must be at least 2, got {self.popsize}")


class NormalSource:
    """pycma's ``randn(lam, n)`` from a seeded Generator (picklable, so a checkpoint holds it)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0x43_4D_41]))  # "CMA"

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


@dataclass
class Best:
    """The best candidate so far: θ, decoded instances, cost, metrics, terms."""

    theta: np.ndarray
    decoded: Decoded
    cost: float
    metrics: dict[str, float | None]
    terms: dict[str, float]
    generation: int


@dataclass
class Search:
    """Everything a checkpoint holds: the optimiser, the generation reached, the best candidate,
    the history rows and the trajectory: per generation (the prior first) the z′ (m, 6) of the
    search distribution's mean, float32."""

    es: Any
    generation: int
    best: Best
    history: list[dict[str, Any]] = field(default_factory=list)
    trajectory: list[np.ndarray] = field(default_factory=list)


def regularizer(encoding: Encoding, theta: np.ndarray) -> float:
    """reg = mean_i (λρ_i)² + (λη_i)² of a candidate, the size coordinates before their clamp:
    mean_i (ln r_i/r⁰_i)² + (ln h_i/h⁰_i)² inside the box (0 at the prior), growing on beyond it."""
    t = encoding.effective(theta)[:, :2] * LOG_UNIT
    return float(np.mean(np.sum(t * t, axis=1))) if len(t) else 0.0


def start(
    encoding: Encoding, objective: Objective, prior_metrics: Mapping[str, float | None], config: RefineConfig
) -> Search:
    """A new search from the prior (its metrics already computed: the first best); without a
    dimension to search (n = 0) its optimiser is None and the prior stays the best."""
    n = encoding.dimension
    options: dict[str, Any] = {
        "seed": math.nan,
        "randn": NormalSource(config.seed),
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
        "verb_filenameprefix": "",
        "CMA_diagonal": n > config.diagonal_above,
        "tolfun": 0.0,
        "tolx": 0.0,
        "tolfunhist": 0.0,
        "tolflatfitness": config.generations + 1,
        "tolstagnation": config.generations + 1,
        "maxiter": config.generations,
    }
    if config.popsize is not None:
        options["popsize"] = config.popsize
    theta0 = encoding.theta0()
    # nothing to refine (every plant standing, or none at all): no search, the prior is the best
    es = cma.CMAEvolutionStrategy(theta0, config.sigma0, options) if n else None
    cost = objective.cost(prior_metrics, 0.0)
    best = Best(
        theta0, encoding.prior_decoded(), cost, dict(prior_metrics), objective.term_values(prior_metrics), 0
    )
    return Search(es, 0, best, trajectory=[encoding.z_prime(theta0).astype(np.float32)])


def step(
    search: Search,
    encoding: Encoding,
    objective: Objective,
    evaluate: Callable[[Sequence[Decoded]], list[dict[str, float | None]]],
    config: RefineConfig,
) -> dict[str, Any]:
    """One generation: ask, decode, evaluate, tell, keep the best; returns its history row."""
    t0 = time.perf_counter()
    es = search.es
    thetas = [np.asarray(x, dtype=float) for x in es.ask()]
    decoded = [encoding.decode(x) for x in thetas]
    metrics = evaluate(decoded)
    costs = np.array(
        [objective.cost(m, regularizer(encoding, x)) for m, x in zip(metrics, thetas, strict=True)]
    )
    finite = np.isfinite(costs)
    told = costs.copy()
    told[~finite] = (float(costs[finite].max()) if finite.any() else 0.0) + config.penalty
    es.tell(thetas, told.tolist())
    search.generation += 1
    search.trajectory.append(encoding.z_prime(es.mean).astype(np.float32))
    if finite.any():
        k = int(np.flatnonzero(finite)[np.argmin(costs[finite])])
        if costs[k] < search.best.cost:
            search.best = Best(thetas[k], decoded[k], float(costs[k]), dict(metrics[k]),
                               objective.term_values(metrics[k]), search.generation)  # fmt: skip
    prior_species = encoding.prior.species[encoding.index]
    row: dict[str, Any] = {
        "generation": search.generation,
        "best_cost": search.best.cost,
        "mean_cost": float(np.mean(costs[finite])) if finite.any() else math.nan,
        **{f"term_{k}": v for k, v in search.best.terms.items()},
        "substitutions": int(np.count_nonzero(search.best.decoded.species != prior_species)),
        "feasible": int(finite.sum()),
        "candidates": len(thetas),
        "wall_s": time.perf_counter() - t0,
    }
    search.history.append(row)
    return row
