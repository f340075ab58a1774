"""GeoJSON (RFC 7946) writers: EPSG:4326, counter-clockwise exterior rings, 7 decimals.

A FeatureCollection is written one feature a line (:func:`feature_collection_text`): json's C
encoder writes that, where an indented file goes through its pure-Python encoder, ten times
slower on the thousands of plants of a district.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry

from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.scene import Scene
from greenscapes.sim.biomass import biomass_kg
from greenscapes.site.site import Site

_DECIMALS = 7  # ≈ 1 cm


def feature(geom_lonlat: BaseGeometry, properties: dict[str, Any]) -> dict[str, Any]:
    """A GeoJSON Feature of a lon/lat geometry, oriented per RFC 7946 §3.1.6."""
    geom = shapely.orient_polygons(shapely.set_precision(geom_lonlat, 10.0**-_DECIMALS))
    return {"type": "Feature", "properties": properties, "geometry": mapping(geom)}


def _json(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def feature_collection_text(features: Iterable[dict[str, Any]], members: dict[str, Any] | None = None) -> str:
    """A FeatureCollection as UTF-8 JSON text: the ``type`` and the foreign ``members`` (RFC 7946
    §6.1) on the first line, then one feature a line, keys in insertion order."""
    head = _json({"type": "FeatureCollection", **(members or {})})[:-1]
    body = ",\n".join(_json(f) for f in features)
    return f'{head}, "features": [\n{body}\n]}}\n' if body else f'{head}, "features": []}}\n'


def write_feature_collection(
    path: Path, features: list[dict[str, Any]], members: dict[str, Any] | None = None
) -> None:
    """Write :func:`feature_collection_text` of ``features`` and ``members`` to ``path``."""
    path.write_text(feature_collection_text(features, members), encoding="utf-8")


def site_features(site: Site) -> list[dict[str, Any]]:
    """The lot, every classified region and every existing tree, each with a ``class`` property."""
    fr = site.frame
    out = [feature(fr.to_lonlat(site.lot), {"class": "lot", "ref": site.lot_id, "name": site.lot_name})]
    for r in site.regions:
        props: dict[str, Any] = {"class": r.cls, "ref": r.ref, "name": r.name}
        if r.width_m is not None:
            props["width_m"] = r.width_m
        if r.height_m is not None:
            props["height_m"] = r.height_m
        if r.road_class is not None:
            props["road_class"] = r.road_class
        out.append(feature(fr.to_lonlat(r.geometry), props))
    for t in site.trees:
        props = {
            "class": "existing_tree", "ref": t.ref, "species": t.species, "genus": t.genus,
            "height_m": t.height_m, "crown_diameter_m": t.crown_diameter_m,
        }  # fmt: skip
        out.append(feature(fr.to_lonlat(shapely.Point(t.x_m, t.y_m)), props))
    return out


def instance_features(
    lonlat: np.ndarray, cls: np.ndarray, radius_m: np.ndarray, source: str
) -> list[dict[str, Any]]:
    """Extracted instances as EPSG:4326 points with ``class``, ``radius_m`` and ``source``."""
    return [
        feature(shapely.Point(lon, lat), {"class": PLANT_CLASSES[int(c)], "radius_m": round(float(r), 3),
                                          "source": source})
        for (lon, lat), c, r in zip(lonlat, cls, radius_m, strict=True)
    ]  # fmt: skip


#: ``source`` of a layout point: a mapped tree kept standing, or a plant of the design.
EXISTING_SOURCE, DESIGN_SOURCE = "existing", "design"


def layout_features(scene: Scene) -> list[dict[str, Any]]:
    """The scene's instances as EPSG:4326 points with class, species, crown radii, height,
    biomass and ``source`` (:data:`EXISTING_SOURCE` or :data:`DESIGN_SOURCE`) (``layout.geojson``)."""
    if not len(scene):
        return []
    lonlat = scene.static.site.frame.local_to_lonlat(scene.xy_m)
    # what feature() does to a point, for all of them at once: snap to the 7-decimal grid
    points = shapely.set_precision(shapely.points(lonlat), 10.0**-_DECIMALS)
    coordinates = shapely.get_coordinates(points).tolist()
    names = [s.name for s in scene.static.library.species]
    return [
        {
            "type": "Feature",
            "properties": {
                "class": PLANT_CLASSES[c],
                "species": names[j],
                "crown_radius_a_m": round(a, 3),
                "crown_radius_b_m": round(b, 3),
                "height_m": round(h, 3),
                "biomass_kg": round(m, 1),
                "source": EXISTING_SOURCE if e else DESIGN_SOURCE,
            },
            "geometry": {"type": "Point", "coordinates": xy},
        }
        for xy, c, j, (a, b, h), m, e in zip(coordinates, scene.cls.tolist(), scene.species.tolist(),
                                             scene.z[:, :3].tolist(), biomass_kg(scene).tolist(),
                                             scene.existing.tolist(), strict=True)
    ]  # fmt: skip
