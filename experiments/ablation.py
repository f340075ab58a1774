"""Experiment 2, the method paper's Table 2: which component does the work.

Four arms on the demo site, N seeds each, one objective (``objectives/shade-biomass.toml``: the
weighted squared distance E = ((shade − 0.30)/0.10)² + ((biomass − 24 t/ha)/9)² + w_reg·reg to a
path-shade and a biomass target):

- random: the style's plants placed uniformly on the planting mask and repaired (``--prior random``);
- random + CMA-ES: that layout refined for G generations;
- prior: the style's proposal (the layout prior);
- prior + CMA-ES: the proposal refined for G generations.

Reported: the cost E of each arm, μ ± σ over the seeds, and the ratio of the two refined arms.
"""

from __future__ import annotations

from typing import Any

from common import DEMO, PROMPT, Units, mean_std, objective, prepare, refine
from context import Context
from greenscapes.optimize.refine import RefineConfig
from greenscapes.pipeline.propose import RANDOM_PRIOR, ProposeRequest

NAME = "ablation"
OBJECTIVE = "shade-biomass"


def settings(ctx: Context) -> dict[str, Any]:
    """N seeds and G generations (full: inside the 90-minute budget)."""
    return {"seeds": ctx.pick(2, 10), "generations": ctx.pick(2, 25), "executor": ctx.executor}


def one_arm(ctx: Context, init: str | None, seed: int, generations: int) -> dict[str, Any]:
    """An initialisation (None: the prior; ``random``) and its refinement, one seed."""
    goal = objective(OBJECTIVE)
    prep = prepare(DEMO, ProposeRequest(PROMPT, seed=seed, prior=init))
    record, _ = refine(
        prep, goal, RefineConfig(generations=generations, seed=seed), ctx.executor, ctx.workers
    )
    return record


def run(ctx: Context) -> dict[str, Any]:
    """Every arm over the seeds."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    runs: dict[str, list[dict[str, Any]]] = {}
    for label, init in (("random", RANDOM_PRIOR), ("prior", None)):
        runs[label] = [
            units.get(
                f"{label}_seed{seed}",
                one_arm,
                ctx,
                init,
                seed,
                conf["generations"],
            )
            for seed in range(conf["seeds"])
        ]
    arms = {
        "random": mean_std([r["prior_cost"] for r in runs["random"]]),
        "random_cma": mean_std([r["refined_cost"] for r in runs["random"]]),
        "prior": mean_std([r["prior_cost"] for r in runs["prior"]]),
        "prior_cma": mean_std([r["refined_cost"] for r in runs["prior"]]),
    }
    ratio = None
    if arms["prior_cma"]["mean"] and arms["random_cma"]["mean"] is not None:
        ratio = arms["random_cma"]["mean"] / arms["prior_cma"]["mean"]
    terms = {
        arm: {
            t: mean_std([r[f"{side}_metrics"][m] for r in runs[init]])
            for t, m in (("path_shade", "path_shade"), ("biomass", "biomass_t_per_ha"))
        }
        for arm, init, side in (
            ("random", "random", "prior"),
            ("random_cma", "random", "refined"),
            ("prior", "prior", "prior"),
            ("prior_cma", "prior", "refined"),
        )
    }
    out = {
        "settings": conf,
        "objective": objective(OBJECTIVE).to_json(),
        "arms": arms,
        "metrics": terms,
        "random_over_prior_refined": ratio,
        "runs": runs,
        "prior_cma_below_prior": all(r["refined_cost"] < r["prior_cost"] for r in runs["prior"]),
    }
    units.clear()
    return out
