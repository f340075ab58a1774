"""``city_map.png``: the district's lots coloured by one metric of summary.csv, its plants drawn.

Each designed lot is filled by its value of the metric (viridis, with a colour bar; a lot without
a value is white), failed lots are hatched red, skipped (nested) lots outlined in grey. Every plant
is a dot at its position, of its class's colour and of an area that grows with its crown radius.
Coordinates are the district's frame [m] (:func:`~greenscapes.batch.lots.district_frame`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.geo import LocalFrame
from greenscapes.plants.species import PLANT_CLASSES

#: The metric the map colours lots by when none is asked for.
DEFAULT_MAP_METRIC = "plants_per_ha"
_CLASS_COLOURS = {"large_tree": "#1b5e20", "small_tree": "#00897b", "shrub": "#8e24aa"}


def map_value(row: dict[str, Any], metric: str) -> float | None:
    """The value of ``metric`` for a lot's summary row: a column of it, or ``plants_per_ha``
    (designed plants per hectare of lot)."""
    if metric == DEFAULT_MAP_METRIC:
        area = row.get("area_m2")
        return row["plants"] / (area / 1e4) if area and row.get("plants") is not None else None
    value = row.get(metric)
    return float(value) if isinstance(value, int | float) else None


def _patches(geometry: BaseGeometry) -> list[np.ndarray]:
    """The exterior rings [m] of a (multi)polygon, for filled patches."""
    return [shapely.get_coordinates(p.exterior) for p in shapely.get_parts(geometry) if not p.is_empty]


def city_map_picture(
    lots: list[tuple[dict[str, Any], BaseGeometry]],
    plants: list[dict[str, Any]],
    frame: LocalFrame,
    metric: str,
    path: Path,
) -> None:
    """Draw the map (module docstring) into ``path``.

    Parameters
    ----------
    lots
        (summary row, lot polygon in EPSG:4326) of every lot.
    plants
        The plants, GeoJSON point features with ``class`` and ``crown_radius_a_m``.
    frame
        The district's frame.
    metric
        A summary.csv column or ``plants_per_ha``.
    """
    from matplotlib.colors import Normalize
    from matplotlib.patches import Polygon

    from greenscapes.report.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10.0, 8.0))
    values = [map_value(row, metric) for row, _ in lots if row["status"] == "done"]
    finite = [v for v in values if v is not None and np.isfinite(v)]
    norm = (
        Normalize(min(finite), max(finite) if max(finite) > min(finite) else min(finite) + 1)
        if finite
        else None
    )
    cmap = plt.get_cmap("viridis")
    for row, geometry in lots:
        value = map_value(row, metric)
        style: dict[str, Any]
        if row["status"] == "done":
            fill = "white" if value is None or norm is None else cmap(norm(value))
            style = {"facecolor": fill, "edgecolor": "#222222", "lw": 0.6}
        elif row["status"] == "failed":
            style = {"facecolor": "none", "edgecolor": "#c62828", "hatch": "////", "lw": 0.6}
        else:
            style = {"facecolor": "none", "edgecolor": "#9e9e9e", "lw": 0.6, "ls": "--"}
        for ring in _patches(frame.to_local(geometry)):
            ax.add_patch(Polygon(ring, closed=True, **style))
    if plants:
        lonlat = np.array([f["geometry"]["coordinates"][:2] for f in plants], dtype=float)
        xy = frame.lonlat_to_local(lonlat[:, 0], lonlat[:, 1])
        cls = np.array([f["properties"]["class"] for f in plants])
        radius = np.array([f["properties"]["crown_radius_a_m"] for f in plants], dtype=float)
        for name in PLANT_CLASSES:
            mine = cls == name
            if mine.any():
                ax.scatter(xy[mine, 0], xy[mine, 1], s=0.6 * radius[mine] ** 2, c=_CLASS_COLOURS[name],
                           linewidths=0, label=f"{name.replace('_', ' ')} ({int(mine.sum())})")  # fmt: skip
        ax.legend(loc="upper right", fontsize=8, markerscale=3)
    if norm is not None:
        fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.7, label=metric)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    done = sum(row["status"] == "done" for row, _ in lots)
    ax.set_title(f"{done} lots designed, {len(plants)} plants; lots coloured by {metric}")
    fig.subplots_adjust(left=0.08, right=0.97, bottom=0.07, top=0.95)  # fixed: a tight layout draws twice
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
