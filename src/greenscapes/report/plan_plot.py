"""The plans of the prior and the refined layout, side by side: every crown a circle of its plan
radius in metres on the site's muted context, filled by species in the same colour on both plans,
the standing trees ringed, the viewpoints marked; below them a legend of the species by class with
their counts (prior → refined).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np
from shapely.geometry.base import BaseGeometry

from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.report.plan_data import Plants
from greenscapes.report.plots import pyplot

#: Muted fills of the site's classes under the plants (absent classes are not drawn).
_CONTEXT_FILL = {
    "grass": "#e3efd6",
    "wood_scrub": "#dfe8cf",
    "water": "#cfe3f5",
    "pitch": "#f3e3d3",
    "plaza": "#efe9de",
    "parking": "#e4e4e8",
    "road": "#d6d6d6",
    "path": "#f6f1cf",
    "building": "#b9b2b2",
}
_LOT_FILL = "#f3f7ee"
_LOT_EDGE = "#222222"
_EXISTING_EDGE = "#5a3200"  # the palette's existing_tree brown
_VIEWPOINT = "#d62728"
#: The grey pair of tab20.
_GREYS = (14, 15)
#: Legend rows per column (at most), columns (at most), the height of one row [in]; a plan's width [in].
_ROWS_PER_COLUMN = 14
_MAX_COLUMNS = 5
_ROW_IN = 0.2
_PANEL_IN = 5.6


def species_colours(layouts: Sequence[Plants]) -> dict[str, Any]:
    """One colour per species over all ``layouts``, in the legend's order (class, then most plants
    first, then name) so that a species has the same colour on every plan: first the strong colours
    of tab20, then its light ones, then tab20b and tab20c (54 colours: their greys left out, as
    they read as context)."""
    from matplotlib import colormaps

    tab20, tab20b, tab20c = (colormaps[name] for name in ("tab20", "tab20b", "tab20c"))
    strong, light = ([tab20(i) for i in range(first, 20, 2) if i not in _GREYS] for first in (0, 1))
    palette = strong + light + [tab20b(i) for i in range(20)] + [tab20c(i) for i in range(16)]
    order = _legend_order(layouts)
    return {sp: palette[i % len(palette)] for i, (_, sp) in enumerate(order)}


def _legend_order(layouts: Sequence[Plants]) -> list[tuple[str, str]]:
    """(class, species) pairs: class in PLANT_CLASSES order, then most plants, then name."""
    counts: Counter[tuple[str, str]] = Counter()
    for plants in layouts:
        counts.update(zip(plants.cls, plants.species, strict=True))
    rank = {c: i for i, c in enumerate(PLANT_CLASSES)}
    return sorted(counts, key=lambda k: (rank.get(k[0], len(rank)), -counts[k], k[1]))


def _draw_context(ax: Any, context: Sequence[tuple[str, BaseGeometry]]) -> None:
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    def patch(geom: BaseGeometry, **style: Any) -> None:
        for poly in getattr(geom, "geoms", [geom]):
            if poly.geom_type != "Polygon" or poly.is_empty:
                continue
            rings = [poly.exterior, *poly.interiors]
            verts = np.vstack([np.asarray(r.coords)[:, :2] for r in rings])
            codes = np.concatenate([[MplPath.MOVETO] + [MplPath.LINETO] * (len(r.coords) - 2)
                                    + [MplPath.CLOSEPOLY] for r in rings])  # fmt: skip
            ax.add_patch(PathPatch(MplPath(verts, codes), **style))

    for c, geom in context:
        if c == "lot":
            patch(geom, facecolor=_LOT_FILL, edgecolor="none", zorder=0.5)
    for rank, cls in enumerate(_CONTEXT_FILL):
        for c, geom in context:
            if c == cls:
                patch(geom, facecolor=_CONTEXT_FILL[cls], edgecolor="none", zorder=1 + 0.01 * rank)
    for c, geom in context:
        if c == "lot":
            patch(geom, facecolor="none", edgecolor=_LOT_EDGE, lw=1.2, zorder=2)


def _draw_plants(ax: Any, plants: Plants, colours: dict[str, Any]) -> None:
    from matplotlib.collections import EllipseCollection

    for rank, cls in enumerate(PLANT_CLASSES):  # large trees below small trees below shrubs
        sel = plants.cls == cls
        if not sel.any():
            continue
        d = 2.0 * plants.radius_m[sel]
        edges = np.where(plants.existing[sel], _EXISTING_EDGE, "#333333")
        ax.add_collection(EllipseCollection(
            d, d, np.zeros_like(d), units="xy", offsets=plants.xy_m[sel], offset_transform=ax.transData,
            facecolors=[colours[s] for s in plants.species[sel]], edgecolors=list(edges),
            linewidths=np.where(plants.existing[sel], 1.6, 0.4), alpha=0.88, zorder=3 + rank,
        ))  # fmt: skip
    ax.scatter(plants.xy_m[:, 0], plants.xy_m[:, 1], s=1.5, color="black", lw=0, zorder=6)


def _draw_viewpoints(ax: Any, viewpoints: np.ndarray) -> None:
    if not len(viewpoints):
        return
    ax.scatter(viewpoints[:, 0], viewpoints[:, 1], marker="^", s=38, color=_VIEWPOINT,
               edgecolor="white", lw=0.6, zorder=8)  # fmt: skip
    for k, (x, y) in enumerate(viewpoints):
        ax.annotate(str(k), (x, y), xytext=(4, 3), textcoords="offset points", fontsize=7,
                    color=_VIEWPOINT, weight="bold", zorder=9)  # fmt: skip


def _legend_entries(
    layouts: Sequence[Plants], colours: dict[str, Any], viewpoints: bool
) -> tuple[list[Any], list[str], set[int]]:
    """The legend's handles and labels, and the indices of its headings (a class with its counts,
    then its species with theirs, one count per layout in order: prior → refined for two; then the
    marks)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    counts = [Counter(zip(p.cls, p.species, strict=True)) for p in layouts]
    handles: list[Any] = []
    labels: list[str] = []
    headings: set[int] = set()

    def heading(text: str) -> None:
        headings.add(len(labels))
        handles.append(Patch(visible=False))
        labels.append(text)

    order = _legend_order(layouts)
    for cls in PLANT_CLASSES:
        rows = [k for k in order if k[0] == cls]
        if rows:
            heading(f"{cls.replace('_', ' ')}s: " + " → ".join(str(sum(c[k] for k in rows)) for c in counts))
        for key in rows:
            handles.append(Patch(facecolor=colours[key[1]], edgecolor="#333333", lw=0.4))
            labels.append(f"{key[1]}  " + " → ".join(str(c[key]) for c in counts))
    heading("marks")
    if any(p.existing.any() for p in layouts):
        handles.append(Patch(facecolor="white", edgecolor=_EXISTING_EDGE, lw=1.6))
        labels.append("standing tree (kept)")
    handles.append(Line2D([], [], color=_LOT_EDGE, lw=1.2))
    labels.append("lot outline")
    if viewpoints:
        handles.append(Line2D([], [], marker="^", ls="none", color=_VIEWPOINT, markersize=6))
        labels.append("viewpoint (Fig. 6, 7)")
    return handles, labels, headings


def plans_figure(
    layouts: Sequence[Plants],
    titles: Sequence[str],
    context: Sequence[tuple[str, BaseGeometry]],
    viewpoints: np.ndarray,
    extent: tuple[float, float, float, float],
) -> Any:
    """The figure of the plans of ``layouts`` (prior, refined; or more, in a row) over ``extent``
    (x0, x1, y0, y1) [m], north up, equal scale, with the species legend below (counts per layout,
    in their order)."""
    plt = pyplot()
    colours = species_colours(layouts)
    handles, labels, headings = _legend_entries(layouts, colours, bool(len(viewpoints)))
    ncol = min(_MAX_COLUMNS, math.ceil(len(labels) / _ROWS_PER_COLUMN))
    legend_in = _ROW_IN * math.ceil(len(labels) / ncol) + 0.45
    x0, x1, y0, y1 = extent
    aspect = min(max((y1 - y0) / max(x1 - x0, 1e-9), 0.45), 1.6)
    size = (len(layouts) * _PANEL_IN + 0.6, _PANEL_IN * aspect + 0.45 + legend_in)
    fig, axes = plt.subplots(1, len(layouts), figsize=size, layout="constrained", sharex=True, sharey=True)
    for ax, plants, title in zip(np.atleast_1d(axes), layouts, titles, strict=True):
        _draw_context(ax, context)
        _draw_plants(ax, plants, colours)
        _draw_viewpoints(ax, viewpoints)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("x east [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    np.atleast_1d(axes)[0].set_ylabel("y north [m]", fontsize=8)
    counts = "prior → refined" if len(layouts) == 2 else "counts per plan, left to right"
    legend = fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8.5, frameon=False,
                        handlelength=1.2, columnspacing=1.6, title=f"species: {counts}",
                        title_fontproperties={"weight": "bold", "size": 9.5})  # fmt: skip
    for i, text in enumerate(legend.get_texts()):
        if i in headings:
            text.set_weight("bold")
    return fig
