"""Experiment 6: time per generation, per 100 generations, and its growth with the number of plants.

- Demo site and Kaisaniemen puisto, the README's prompt (seed 0), ``targets``: the wall time of each
  generation (ask, decode, the λ evaluations on the executor, tell) of a G-generation run, its
  median, and 100 generations estimated as the site set-up + the executor's start + 100 × the median.
- Growth: on Kaisaniemen puisto, the first m plants of the offline engine's densest proposal (the
  agroecological style, with the standing trees) for increasing m; the median generation of a short
  run for each. The paper: 23 s a generation and 38 min per 100 on a laptop GPU.
"""

from __future__ import annotations

import dataclasses
import statistics
from typing import Any

from common import DEMO, KAISANIEMI, PROMPT, SiteSpec, Units, prepare, refine
from context import Context
from greenscapes.optimize.objective import preset
from greenscapes.optimize.refine import RefineConfig
from greenscapes.pipeline.propose import ProposeRequest
from greenscapes.scene import Scene

NAME = "runtime"
DENSE_PROMPT = "agroecological"


def settings(ctx: Context) -> dict[str, Any]:
    """Generations per timed run, the plant counts of the growth curve, λ (quick: 4) and executor."""
    return {
        "generations": ctx.pick(1, 4),
        "sizes": ctx.pick([100, 300], [100, 300, 1000, 3000]),
        "popsize": ctx.pick(4, None),
        "executor": ctx.pick("serial", ctx.executor),
    }


def _first(m: int) -> Any:
    def cut(scene: Scene) -> Scene:
        keep = slice(0, min(m, len(scene)))
        return dataclasses.replace(
            scene,
            xy_m=scene.xy_m[keep],
            cls=scene.cls[keep],
            species=scene.species[keep],
            z0=scene.z0[keep],
            scale=scene.scale[keep],
            existing=scene.existing[keep],
        )

    return cut


def timed(
    ctx: Context, site: SiteSpec, prompt: str, conf: dict[str, Any], size: int | None = None
) -> dict[str, Any]:
    """One short run: its per-generation wall times and what 100 generations take."""
    prep = prepare(site, ProposeRequest(prompt), None if size is None else _first(size))
    config = RefineConfig(generations=conf["generations"], seed=0, popsize=conf["popsize"])
    record, _ = refine(prep, preset("targets"), config, conf["executor"], ctx.workers)
    median = statistics.median(record["generation_s"])
    return {
        "plants": record["instances"],
        "dimension": record["dimension"],
        "population": record["population"],
        "generation_s": record["generation_s"],
        "median_generation_s": median,
        "setup_s": record["setup_s"],
        "executor_start_s": record["executor_start_s"],
        "per_100_s": record["setup_s"] + record["executor_start_s"] + 100 * median,
    }


def figure(ctx: Context, growth: list[dict[str, Any]]) -> str:
    """``runtime_growth.png``: seconds per generation against plants (log–log), λ annotated."""
    from greenscapes.report.legend import save_figure
    from greenscapes.report.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.6, 4.0), layout="constrained")
    n = [g["plants"] for g in growth]
    t = [g["median_generation_s"] for g in growth]
    ax.loglog(n, t, "o-")
    for g in growth:
        ax.annotate(
            f"λ={g['population']}",
            (g["plants"], g["median_generation_s"]),
            xytext=(4, -10),
            textcoords="offset points",
            fontsize=8,
        )
    ax.set_xlabel("plants in the scene (Kaisaniemen puisto)")
    ax.set_ylabel("wall time per generation [s]")
    save_figure(fig, ctx.figure("runtime_growth.png"))
    return "runtime_growth.png"


def run(ctx: Context) -> dict[str, Any]:
    """Both sites, then the growth curve."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    sites = {s.name: units.get(s.name, timed, ctx, s, PROMPT, conf) for s in (DEMO, KAISANIEMI)}
    growth = [units.get(f"plants_{m}", timed, ctx, KAISANIEMI, DENSE_PROMPT, conf, m) for m in conf["sizes"]]
    out = {"settings": conf, "sites": sites, "growth": growth, "figure": figure(ctx, growth)}
    units.clear()
    return out
