"""What the report's plans draw, read from a run folder into the lot's local metres: the plants of a
layout (``layout_prior.geojson``, ``layout.geojson``), the site's context (``site.geojson``) and the
viewpoints (``viewpoints.geojson``).

The frame is the run's own (:class:`~greenscapes.geo.LocalFrame`: ``site.json``'s ``crs`` and
``origin_utm_m``), so that the plans share the metres of every other picture; a folder without
``site.json`` falls back to the UTM zone of the plants' mean position.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import shape
from shapely.geometry.base import BaseGeometry

from greenscapes.errors import InputError
from greenscapes.geo import LocalFrame
from greenscapes.site.geojson import load_json

#: The properties every plant of a greenscapes layout has.
_PLANT_KEYS = ("class", "species", "crown_radius_a_m", "crown_radius_b_m")


@dataclass(frozen=True, slots=True)
class Plants:
    """A layout's plants in local metres.

    Attributes
    ----------
    xy_m : (n, 2)
        Trunk positions [m], x east, y north.
    radius_m : (n,)
        Plan crown radius (a + b)/2 [m], as :meth:`greenscapes.scene.Scene.crown_radius_m`.
    cls, species : (n,)
        Class and scientific name of each plant.
    existing : (n,)
        The plant is a standing tree (``source: existing``).
    """

    xy_m: np.ndarray
    radius_m: np.ndarray
    cls: np.ndarray
    species: np.ndarray
    existing: np.ndarray


def _features(path: Path) -> list[dict[str, Any]]:
    record = load_json(path)
    features = record.get("features") if isinstance(record, dict) else None
    if not isinstance(features, list):
        raise InputError(f"{path}: not a GeoJSON FeatureCollection")
    return features


def _lonlat(feature: dict[str, Any], path: Path) -> tuple[float, float]:
    geometry = feature.get("geometry") or {}
    coords = geometry.get("coordinates")
    if geometry.get("type") != "Point" or not isinstance(coords, list) or len(coords) < 2:
        raise InputError(f"{path}: a feature is not a point with coordinates")
    return float(coords[0]), float(coords[1])


def run_frame(site: dict[str, Any], layout: Path) -> LocalFrame:
    """The run's local frame from ``site.json``'s record, else one at the mean position of the
    plants of ``layout`` (a GeoJSON of points)."""
    crs, origin = site.get("crs"), site.get("origin_utm_m")
    if isinstance(crs, str) and crs.upper().startswith("EPSG:") and isinstance(origin, list):
        return LocalFrame(epsg=int(crs.split(":")[1]), origin_xy_m=(float(origin[0]), float(origin[1])))
    lonlat = np.array([_lonlat(f, layout) for f in _features(layout)], dtype=float).reshape(-1, 2)
    centre = lonlat.mean(axis=0) if len(lonlat) else np.zeros(2)
    return LocalFrame.for_lonlat(float(centre[0]), float(centre[1]))


def read_plants(path: Path, frame: LocalFrame) -> Plants:
    """The plants of a layout GeoJSON (points with ``class``, ``species``, crown radii, ``source``).

    Raises
    ------
    InputError
        The file is not JSON, not a FeatureCollection, or a feature lacks its point or properties.
    """
    features = _features(path)
    lonlat = np.array([_lonlat(f, path) for f in features], dtype=float).reshape(-1, 2)
    props = [f.get("properties") or {} for f in features]
    missing = next((k for p in props for k in _PLANT_KEYS if k not in p), None)
    if missing is not None:
        raise InputError(f"{path}: a plant has no '{missing}'; expected a greenscapes layout")
    return Plants(
        xy_m=frame.lonlat_to_local(lonlat[:, 0], lonlat[:, 1]),
        radius_m=np.array([0.5 * (p["crown_radius_a_m"] + p["crown_radius_b_m"]) for p in props], float),
        cls=np.array([str(p["class"]) for p in props], dtype=object),
        species=np.array([str(p["species"]) for p in props], dtype=object),
        existing=np.array([p.get("source") == "existing" for p in props], dtype=bool),
    )


def read_context(path: Path | None, frame: LocalFrame) -> list[tuple[str, BaseGeometry]]:
    """The site's features as (class, geometry in local metres); lines buffered to their
    ``width_m``, points dropped. An absent file gives no context."""
    if path is None:
        return []
    out = []
    for feature in _features(path):
        props = feature.get("properties") or {}
        try:
            geom = frame.to_local(shape(feature["geometry"]))
        except (KeyError, TypeError, ValueError, AttributeError, shapely.errors.GEOSException):
            raise InputError(f"{path}: a feature has no valid geometry") from None
        if geom.geom_type in ("Point", "MultiPoint"):
            continue
        if geom.geom_type in ("LineString", "MultiLineString"):
            geom = geom.buffer(0.5 * float(props.get("width_m") or 1.0), cap_style="flat")
        out.append((str(props.get("class")), geom))
    return out


def read_viewpoints(path: Path | None, frame: LocalFrame) -> np.ndarray:
    """(k, 2) viewpoint positions [m] in index order; none when the file is absent."""
    if path is None:
        return np.zeros((0, 2))
    lonlat = np.array([_lonlat(f, path) for f in _features(path)], dtype=float).reshape(-1, 2)
    return frame.lonlat_to_local(lonlat[:, 0], lonlat[:, 1]) if len(lonlat) else np.zeros((0, 2))


def plan_extent(
    context: Sequence[tuple[str, BaseGeometry]], layouts: Sequence[Plants], pad_m: float = 6.0
) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) [m]: the lot (else the plants' crowns) with ``pad_m`` around it."""
    lots = [g for c, g in context if c == "lot"]
    if lots:
        x0, y0, x1, y1 = shapely.union_all(lots).bounds
    else:
        boxes = [np.column_stack([p.xy_m - p.radius_m[:, None], p.xy_m + p.radius_m[:, None]])
                 for p in layouts if len(p.xy_m)]  # fmt: skip
        if not boxes:
            return (-50.0, 50.0, -50.0, 50.0)
        allb = np.vstack(boxes)
        x0, y0 = allb[:, :2].min(axis=0)
        x1, y1 = allb[:, 2:].max(axis=0)
    return (float(x0) - pad_m, float(x1) + pad_m, float(y0) - pad_m, float(y1) + pad_m)
