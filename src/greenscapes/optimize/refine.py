"""CMA-ES refinement of a repaired prior (pycma, ask/tell), keeping the best feasible candidate.

Per generation: λ candidates θ are drawn (``ask``), decoded (:class:`~.encoding.Encoding`: the
species prior substitutes species, the sizes follow θ within their feasibility bounds), scored in
a batch by the caller's ``evaluate`` (an executor: serial, processes or Dask), and their costs

    E(θ) = Σ_i w_i·term_i + w_reg·reg + P·v(θ),   reg = mean_i (ln r_i/r⁰_i)² + (ln h_i/h⁰_i)²,

handed back (``tell``), with v the scale violation of a substitution (:meth:`Encoding.scale_violation`,
0 when feasible) and P = :attr:`RefineConfig.penalty`. A cost that is NaN or infinite (a metric
that could not be computed) becomes the generation's worst finite cost plus P, so CMA-ES never sees
it. The best *feasible* candidate over all generations is returned; the prior itself is the first
best, so refinement never ends worse than it started.

pycma is used with its files, console output and signals off, its own random numbers replaced by a
seeded :class:`numpy.random.Generator` (``randn`` option; ``seed`` = NaN leaves NumPy's global state
alone), the population λ = max(4, ⌊4 + 3 ln n⌋) (its default) and, for n above
:attr:`RefineConfig.diagonal_above`, the diagonal (linear-memory) covariance (``CMA_diagonal``),
since the full covariance update costs about 0.1 s per generation at n = 2000.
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
        P, the cost of one unit of scale violation (and the step above the worst finite cost).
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
    """The best feasible candidate so far: θ, decoded instances, cost, metrics, terms."""

    theta: np.ndarray
    decoded: Decoded
    cost: float
    metrics: dict[str, float | None]
    terms: dict[str, float]
    generation: int


@dataclass
class Search:
    """Everything a checkpoint holds: the optimiser, the generation reached, the best feasible
    candidate and the history rows."""

    es: Any
    generation: int
    best: Best
    history: list[dict[str, Any]] = field(default_factory=list)


def regularizer(encoding: Encoding, theta: np.ndarray) -> float:
    """reg = mean_i (ln r_i/r⁰_i)² + (ln h_i/h⁰_i)² of a candidate (0 at the prior)."""
    t = np.asarray(theta, dtype=float).reshape(len(encoding.index), -1)[:, :2] * LOG_UNIT
    return float(np.mean(np.sum(t * t, axis=1))) if len(t) else 0.0


def start(
    encoding: Encoding, objective: Objective, prior_metrics: Mapping[str, float | None], config: RefineConfig
) -> Search:
    """A new search from the prior (its metrics already computed: the first best)."""
    n = encoding.dimension
    options: dict[str, Any] = {
        "seed": math.nan,
        "randn": NormalSource(config.seed),
        "bounds": [encoding.lower.tolist(), encoding.upper.tolist()],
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
    theta0 = np.clip(encoding.theta0(), encoding.lower, encoding.upper)
    es = cma.CMAEvolutionStrategy(theta0, config.sigma0, options)
    u0 = theta0.reshape(len(encoding.index), -1)[:, 2:]
    index = encoding.index
    prior_decoded = Decoded(encoding.prior.species[index].copy(), encoding.prior.scale[index].copy(),
                            encoding.class_mu + encoding.class_sigma * u0)  # fmt: skip
    cost = objective.cost(prior_metrics, 0.0)
    best = Best(theta0, prior_decoded, cost, dict(prior_metrics), objective.term_values(prior_metrics), 0)
    return Search(es, 0, best)


def step(
    search: Search,
    encoding: Encoding,
    objective: Objective,
    evaluate: Callable[[Sequence[Decoded]], list[dict[str, float | None]]],
    config: RefineConfig,
) -> dict[str, Any]:
    """One generation: ask, decode, evaluate, tell, keep the best feasible; returns its history row."""
    t0 = time.perf_counter()
    es = search.es
    thetas = [np.asarray(x, dtype=float) for x in es.ask()]
    decoded = [encoding.decode(x) for x in thetas]
    metrics = evaluate(decoded)
    violation = np.array([encoding.scale_violation(d) for d in decoded])
    costs = np.array(
        [objective.cost(m, regularizer(encoding, x)) for m, x in zip(metrics, thetas, strict=True)]
    )
    finite = np.isfinite(costs)
    penalised = costs + config.penalty * violation
    worst = float(penalised[finite].max()) if finite.any() else 0.0
    penalised[~finite] = worst + config.penalty
    es.tell(thetas, penalised.tolist())
    search.generation += 1
    feasible = finite & (violation == 0.0)
    if feasible.any():
        k = int(np.flatnonzero(feasible)[np.argmin(costs[feasible])])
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
        "feasible": int(feasible.sum()),
        "candidates": len(thetas),
        "wall_s": time.perf_counter() - t0,
    }
    search.history.append(row)
    return row
