"""Read GeoJSON (RFC 7946, EPSG:4326) features as tagged features.

Tags are the feature's string-valued properties, or its ``tags`` object when there is one (the
shape that osmtogeojson and Overpass exports use). The reference is the feature's ``id`` (or the
``@id`` / ``id`` property), else ``feature/<index>``.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import shape

from greenscapes.errors import InputError
from greenscapes.site.classes import Kind
from greenscapes.site.features import Feature, ReadResult
from greenscapes.site.osm import polygonal

_KIND: dict[str, Kind] = {
    "Polygon": "area", "MultiPolygon": "area",
    "LineString": "line", "MultiLineString": "line",
    "Point": "point",
}  # fmt: skip
_WGS84_NAMES = {"urn:ogc:def:crs:OGC:1.3:CRS84", "urn:ogc:def:crs:EPSG::4326", "EPSG:4326"}


def load_json(path: Path) -> Any:
    """Parse a JSON file; any failure is an :class:`InputError` naming the file."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{path}: invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None


def read_geojson(path: Path) -> ReadResult:
    """All features of a GeoJSON FeatureCollection, Feature or bare geometry in EPSG:4326."""
    return geojson_features(load_json(path), path)


def geojson_features(doc: Any, path: Path) -> ReadResult:
    """The features of a parsed GeoJSON document ``doc`` read from ``path`` (see
    :func:`read_geojson`)."""
    if not isinstance(doc, dict) or "type" not in doc:
        raise InputError(f"{path}: not a GeoJSON object (no 'type' member)")
    crs_name = (doc.get("crs") or {}).get("properties", {}).get("name")
    if crs_name is not None and crs_name not in _WGS84_NAMES:
        raise InputError(f"{path}: GeoJSON must be in EPSG:4326 (lon/lat), found crs {crs_name!r}")
    if doc["type"] == "FeatureCollection":
        items = doc.get("features")
        if not isinstance(items, list):
            raise InputError(f"{path}: FeatureCollection without a 'features' list")
    elif doc["type"] == "Feature":
        items = [doc]
    else:
        items = [{"type": "Feature", "geometry": doc, "properties": {}}]
    features: list[Feature] = []
    warnings: Counter[str] = Counter()
    for index, item in enumerate(items):
        feature = _feature(item, index, warnings)
        if feature is not None:
            features.append(feature)
    return ReadResult(path=path, features=tuple(features), warnings=warnings)


def _feature(item: Any, index: int, warnings: Counter[str]) -> Feature | None:
    if not isinstance(item, dict) or not isinstance(item.get("geometry"), dict):
        warnings["GeoJSON feature without a geometry"] += 1
        return None
    kind = _KIND.get(item["geometry"].get("type", ""))
    if kind is None:
        warnings["GeoJSON feature of an unsupported geometry type"] += 1
        return None
    try:
        geom = shape(item["geometry"])
    except (ValueError, TypeError, AttributeError, IndexError, shapely.errors.GEOSException):
        warnings["GeoJSON feature with invalid coordinates"] += 1
        return None
    if kind == "area":
        valid = polygonal(geom)
        if valid is None:
            warnings["invalid area geometry"] += 1
            return None
        geom = valid
    elif geom.is_empty:
        warnings["GeoJSON feature with invalid coordinates"] += 1
        return None
    props = item.get("properties") or {}
    raw_tags: dict[str, Any] = props["tags"] if isinstance(props.get("tags"), dict) else props
    tags = {
        str(k): str(v)
        for k, v in raw_tags.items()
        if isinstance(v, (str, int, float)) and not isinstance(v, bool)
    }
    ref = item.get("id") or props.get("@id") or props.get("id") or f"feature/{index}"
    return Feature(str(ref), kind, tags, geom)
