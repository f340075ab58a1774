"""Experiment 4, the method paper's Fig. 14: do the styles separate in (orientation entropy, linearity)?

Formal, picturesque and modernist layouts of the offline engine on every shared OSM site × S seeds
(:mod:`greenscapes.pipeline.survey`: the lot's mapped trees removed, the proposal repaired), their
orientation entropy H (nearest-neighbour bearings mod 180°, 36 bins, natural log) and linearity (the
percentage of trees whose two nearest neighbours are collinear with it within 5°), in EPSG:3857 as
the paper computes them; the mapped trees of the real parks drawn beside them; and the
leave-one-out nearest-centroid accuracy of the style from (H, linearity), standardised.
"""

from __future__ import annotations

from typing import Any

from common import OSM, Units, mean_std
from context import Context
from greenscapes.pipeline.survey import SurveySite, feature_matrix, loo_accuracy, survey, survey_sites

NAME = "styles"
STYLES = ("formal", "picturesque", "modernist")
FEATURES = ("orientation_entropy", "linearity_pct")
COLOURS = {"formal": "#1f77b4", "picturesque": "#2ca02c", "modernist": "#d62728"}


def settings(ctx: Context) -> dict[str, Any]:
    """Seeds per site and style; the sites (quick: two)."""
    sites = [s.name for s in survey_sites(OSM)]
    return {"seeds": ctx.pick(2, 10), "sites": ctx.pick(["demo", "esplanadi"], sites)}


def figure(ctx: Context, rows: list[dict[str, Any]], real: dict[str, Any]) -> str:
    """``fig14_styles.png``: H vs linearity per style, the real parks as black stars."""
    from greenscapes.report.legend import save_figure
    from greenscapes.report.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
    for style in STYLES:
        pts = [
            (r["descriptors"]["orientation_entropy"], r["descriptors"]["linearity_pct"])
            for r in rows
            if r["style"] == style and all(r["descriptors"].get(f) is not None for f in FEATURES)
        ]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=18, alpha=0.7, color=COLOURS[style], label=style)
    for site, d in real.items():
        if all(d.get(f) is not None for f in FEATURES):
            ax.scatter(
                d["orientation_entropy"], d["linearity_pct"], marker="*", s=160, color="black", zorder=5
            )
            ax.annotate(
                f"{site} (mapped)",
                (d["orientation_entropy"], d["linearity_pct"]),
                xytext=(5, 4),
                textcoords="offset points",
                fontsize=8,
            )
    ax.set_xlabel("orientation entropy H [nats] (max ln 36 ≈ 3.58)")
    ax.set_ylabel("linearity [% of trees]")
    ax.legend(title="generated", fontsize=8)
    save_figure(fig, ctx.figure("fig14_styles.png"))
    return "fig14_styles.png"


def _survey(site: SurveySite, seeds: int) -> dict[str, Any]:
    rows, real = survey([site], STYLES, seeds)
    return {"rows": rows, "real": real}


def run(ctx: Context) -> dict[str, Any]:
    """The survey per site (one resumable unit each), the per-style summary, accuracy, figure."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    rows: list[dict[str, Any]] = []
    real: dict[str, Any] = {}
    for site in survey_sites(OSM):
        if site.name not in conf["sites"]:
            continue
        part = units.get(
            site.name,
            _survey,
            site,
            conf["seeds"],
        )
        rows += part["rows"]
        real |= part["real"]
    x, labels, usable = feature_matrix(rows, FEATURES)
    per_style = {
        style: {f: mean_std([r["descriptors"][f] for r in usable if r["style"] == style]) for f in FEATURES}
        for style in STYLES
    }
    out = {
        "settings": conf,
        "samples": len(usable),
        "loo_accuracy": loo_accuracy(x, labels),
        "chance": 1.0 / len(STYLES),
        "per_style": per_style,
        "real_parks": {k: {f: v.get(f) for f in FEATURES} for k, v in real.items()},
        "figure": figure(ctx, rows, real),
        "rows": rows,
    }
    units.clear()
    return out
