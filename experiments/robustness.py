"""Experiment 1, the method paper's Table 1: robustness of the refinement over independent priors.

The reference layout is a real park as mapped: Kaisaniemen puisto's 183 ``natural=tree`` nodes
(``--prior existing``), scored with every surrogate. On each site, N independent proposals of the
README's prompt (seeds 0 … N − 1, standing trees kept) are refined with the ``targets`` preset
(:data:`PRESET`) for G generations. Per target term i and run, the absolute deviation |m_i − t_i|
of its metric from the target; the table gives μ ± σ over the runs for the real park, the priors
and the optimised layouts, and the total cost E = Σ w_i·((m_i − t_i)/s_i)² + w_reg·reg of each.
The demo site's mapped state has no trees, so its "real park" column is the bare lot.
"""

from __future__ import annotations

from typing import Any

from common import DEMO, KAISANIEMI, PROMPT, SiteSpec, Units, deviations, mean_std, prepare, refine
from context import Context
from greenscapes.optimize.objective import preset
from greenscapes.optimize.refine import RefineConfig
from greenscapes.pipeline.propose import ProposeRequest

NAME = "robustness"
#: The objective every run is refined toward and scored with.
PRESET = "targets"


def settings(ctx: Context) -> dict[str, Any]:
    """N and G per site (full: the 90-minute budget, README of the experiments)."""
    return {
        "demo": {"runs": ctx.pick(2, 30), "generations": ctx.pick(2, 25), "popsize": None},
        "kaisaniemi": {"runs": ctx.pick(2, 5), "generations": ctx.pick(1, 12), "popsize": ctx.pick(4, None)},
        "executor": ctx.executor,
        "preset": PRESET,
    }


def _executor(ctx: Context, site: SiteSpec) -> str:
    # the quick run's Kaisaniemi runs are a handful of candidates: starting workers costs more
    return "serial" if ctx.quick and site is KAISANIEMI else ctx.executor


def reference(site: SiteSpec) -> dict[str, Any]:
    """The mapped trees of the site as the layout, scored."""
    prep = prepare(site, ProposeRequest("", prior="existing"))
    goal = preset(PRESET)
    return {
        "instances": len(prep.prior),
        "metrics": prep.metrics,
        "terms": goal.term_values(prep.metrics),
        "cost": goal.cost(prep.metrics),
        "deviations": deviations(goal, prep.metrics),
    }


def one_run(ctx: Context, site: SiteSpec, seed: int, generations: int, popsize: int | None) -> dict[str, Any]:
    """One prior (seed) refined with ``targets``."""
    goal = preset(PRESET)
    prep = prepare(site, ProposeRequest(PROMPT, seed=seed))
    config = RefineConfig(generations=generations, seed=seed, popsize=popsize)
    record, _ = refine(prep, goal, config, _executor(ctx, site), ctx.workers)
    record["prior_deviations"] = deviations(goal, record["prior_metrics"])
    record["refined_deviations"] = deviations(goal, record["refined_metrics"])
    return record


def summarise(runs: list[dict[str, Any]], real: dict[str, Any]) -> dict[str, Any]:
    """Per term and for the cost: the real park's value and μ ± σ of the priors and the optimised."""
    terms = list(real["deviations"])
    table = {
        t: {
            "real": real["deviations"][t],
            "prior": mean_std([r["prior_deviations"][t] for r in runs]),
            "optimised": mean_std([r["refined_deviations"][t] for r in runs]),
        }
        for t in terms
    }
    table["cost"] = {
        "real": real["cost"],
        "prior": mean_std([r["prior_cost"] for r in runs]),
        "optimised": mean_std([r["refined_cost"] for r in runs]),
    }
    ratios = [r["refined_cost"] / r["prior_cost"] for r in runs if r["prior_cost"]]
    return {"table": table, "ratio": mean_std(ratios), "worst_ratio": max(ratios) if ratios else None}


def run(ctx: Context) -> dict[str, Any]:
    """Both sites: the reference, N refined priors, the summary table."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    out: dict[str, Any] = {"settings": conf, "sites": {}}
    for site in (DEMO, KAISANIEMI):
        s = conf[site.name]
        real = units.get(f"{site.name}_reference", reference, site)
        runs = [
            units.get(
                f"{site.name}_seed{seed}",
                one_run,
                ctx,
                site,
                seed,
                s["generations"],
                s["popsize"],
            )
            for seed in range(s["runs"])
        ]
        out["sites"][site.name] = {
            "title": site.title,
            "reference": real,
            "runs": runs,
            **summarise(runs, real),
        }
    units.clear()
    return out
