"""Read a ``layout.geojson`` (as written by ``greenscapes propose``) back into a Scene.

Each point needs ``species`` (a library name) or ``class``; ``crown_radius_a_m``,
``crown_radius_b_m`` and ``height_m`` set the scales: s_xy = (a + b)/(a_j + b_j) and
s_z = c / c_j against the species' mean vector (clamped like every scene scale); ``source``
``"existing"`` marks a mapped tree kept standing. A layout without points is the bare site.
Every point must stand inside the lot (within :data:`LOT_TOLERANCE_M`): a layout from another
site is refused, not scored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from greenscapes.errors import InputError
from greenscapes.export.geojson import EXISTING_SOURCE
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.scene import Scene, StaticScene, build_scene, height_scale
from greenscapes.site.classes import parse_number
from greenscapes.site.features import Feature
from greenscapes.site.geojson import geojson_features, load_json

#: How far [m] outside the lot a layout point may lie (GeoJSON's 7 decimals round to ≈ 1 cm; a
#: repaired centre keeps ≥ 1 m inside).
LOT_TOLERANCE_M = 0.5


@dataclass(frozen=True)
class LayoutFile:
    """A layout file's points and its foreign members (such as its site record)."""

    path: Path
    points: tuple[Feature, ...]
    members: dict[str, Any]


def read_layout_file(path: Path) -> LayoutFile:
    """The points and foreign members of a layout GeoJSON.

    Raises
    ------
    InputError
        Missing, unreadable or not GeoJSON; features that are not points.
    """
    if not path.exists():
        raise InputError(f"{path}: no such file")
    doc = load_json(path)
    features = geojson_features(doc, path).features
    points = tuple(f for f in features if f.kind == "point")
    if len(points) < len(features):
        raise InputError(
            f"{path}: {len(features) - len(points)} features are not points; expected a layout.geojson "
            "from 'greenscapes propose'"
        )
    members = {k: v for k, v in doc.items() if k not in ("type", "features")} if isinstance(doc, dict) else {}
    return LayoutFile(path, points, members)


def layout_scene(layout: LayoutFile, static: StaticScene, seed: int = 0) -> Scene:
    """The scene of a layout on the given site.

    Raises
    ------
    InputError
        A point without a known species or class, or outside the lot.
    """
    path, points = layout.path, layout.points
    lib = static.library
    species = np.full(len(points), -1, dtype=np.int64)
    cls = np.zeros(len(points), dtype=np.int64)
    for i, f in enumerate(points):
        if f.tags.get("species"):
            species[i] = lib.index(f.tags["species"])
            cls[i] = lib.class_index[species[i]]
        elif f.tags.get("class") in PLANT_CLASSES:
            cls[i] = PLANT_CLASSES.index(f.tags["class"])
        else:
            raise InputError(f"{path}: feature {f.ref}: needs a 'species' or a 'class' property")
    lon = np.array([f.geometry.x for f in points])
    lat = np.array([f.geometry.y for f in points])
    xy = static.site.frame.lonlat_to_local(lon, lat).reshape(-1, 2)
    outside = ~shapely.covers(static.site.lot.buffer(LOT_TOLERANCE_M), shapely.points(xy))
    if outside.any():
        raise InputError(
            f"{path}: {int(outside.sum())} of {len(points)} plants lie outside lot {static.site.lot_id} "
            f"({static.site.lot_name or 'unnamed'}); is this the layout's site?"
        )

    def column(key: str) -> np.ndarray:
        return np.array([parse_number(f.tags.get(key, "")) or np.nan for f in points], dtype=float)

    a, b, height = column("crown_radius_a_m"), column("crown_radius_b_m"), column("height_m")
    radius = np.where(np.isfinite(a) & np.isfinite(b), 0.5 * (a + b), np.nan)
    existing = np.array([f.tags.get("source") == EXISTING_SOURCE for f in points], dtype=bool)
    scene = build_scene(xy, np.nan_to_num(radius, nan=1.0), cls, static, seed, species, existing)
    mean_r = 0.5 * (scene.z0[:, 0] + scene.z0[:, 1])
    s_xy = np.where(np.isfinite(radius), radius / mean_r, 1.0)
    s_z = np.where(np.isfinite(height), height / scene.z0[:, 2], height_scale(s_xy))
    return scene.with_scales(np.column_stack([s_xy, s_z]))
