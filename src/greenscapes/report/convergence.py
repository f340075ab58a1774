"""convergence.png: the refinement's cost per generation and the terms of the best so far."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.ticker import MaxNLocator

from greenscapes.report.plots import pyplot


def convergence_picture(history: list[dict[str, Any]], prior_cost: float, path: Path) -> None:
    """Best-so-far and generation-mean cost against the generation (the prior's cost dashed), and
    below it each term of the best so far."""
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    gens = [r["generation"] for r in history]
    top.plot(gens, [r["best_cost"] for r in history], color="tab:green", lw=2, label="best so far")
    top.plot(gens, [r["mean_cost"] for r in history], color="tab:grey", lw=1, label="mean of the generation")
    top.axhline(prior_cost, color="black", ls="--", lw=1, label=f"prior {prior_cost:.3g}")
    top.set_ylabel("cost E(θ)")
    top.set_title(f"CMA-ES refinement: {len(history)} generations")
    top.legend(loc="upper right", fontsize=8)
    terms = [k for k in (history[0] if history else {}) if k.startswith("term_")]
    for key in terms:
        bottom.plot(gens, [r[key] for r in history], lw=1.2, label=key.removeprefix("term_"))
    bottom.set_xlabel("generation")
    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))  # no generation 1.25 on short runs
    bottom.set_ylabel("term of the best (unweighted)")
    if terms:
        bottom.legend(loc="upper right", fontsize=8, ncol=len(terms))
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)
