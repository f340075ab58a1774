"""Read OSM XML (plain, gzip, bzip2) and PBF files with pyosmium.

Closed ways and multipolygon relations are assembled into areas by osmium's area assembler.
Features are kept when the tag table can use them (lines, points) and every tagged area is kept
(any of them may be chosen as the lot). Broken features are warnings and counted by reason.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import osmium
import shapely
from osmium.geom import WKBFactory
from shapely.geometry.base import BaseGeometry

from greenscapes.errors import InputError
from greenscapes.site.classes import RULES, is_line_candidate, is_point_candidate
from greenscapes.site.features import Feature, ReadResult
from greenscapes.site.sniff import Format

#: Relation types that osmium assembles into areas.
AREA_RELATION_TYPES = frozenset({"multipolygon", "boundary"})


def polygonal(geom: BaseGeometry) -> BaseGeometry | None:
    """The valid polygonal part of ``geom`` (``make_valid`` first), or ``None`` if empty."""
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    if geom.geom_type == "GeometryCollection":
        parts = [g for g in geom.geoms if g.geom_type in ("Polygon", "MultiPolygon")]
        geom = shapely.union_all(parts) if parts else shapely.Polygon()
    if geom.geom_type not in ("Polygon", "MultiPolygon") or geom.is_empty or geom.area <= 0:
        return None
    return geom


def read_osm(path: Path, fmt: Format) -> ReadResult:
    """All usable features of an OSM file.

    Parameters
    ----------
    path
        The file.
    fmt
        Its sniffed format (``"osm"``, ``"osm.gz"``, ``"osm.bz2"`` or ``"pbf"``).

    Raises
    ------
    InputError
        The file cannot be parsed (truncated, invalid XML, unsupported version, ...).
    """
    wkb = WKBFactory()
    features: list[Feature] = []
    warnings: Counter[str] = Counter()
    area_relations: set[int] = set()
    assembled_relations: set[int] = set()
    processor = osmium.FileProcessor(osmium.io.File(str(path), fmt)).with_locations().with_areas()
    for flt in _candidate_filters():
        processor.with_filter(flt)
    try:
        for obj in processor:
            tags = {t.k: t.v for t in obj.tags}
            if not tags:
                continue
            if isinstance(obj, osmium.osm.Node):
                if is_point_candidate(tags):
                    if obj.location.valid():
                        features.append(
                            Feature(
                                f"node/{obj.id}",
                                "point",
                                tags,
                                shapely.Point(obj.location.lon, obj.location.lat),
                            )
                        )
                    else:
                        warnings["node without a valid location"] += 1
            elif isinstance(obj, osmium.osm.Way):
                if is_line_candidate(tags):
                    line = _line(obj, warnings)
                    if line is not None:
                        features.append(Feature(f"way/{obj.id}", "line", tags, line))
            elif isinstance(obj, osmium.osm.Relation):
                if tags.get("type") in AREA_RELATION_TYPES and len(tags) > 1:
                    area_relations.add(obj.id)
            elif isinstance(obj, osmium.osm.Area):
                ref = f"way/{obj.orig_id()}" if obj.from_way() else f"relation/{obj.orig_id()}"
                if not obj.from_way():
                    assembled_relations.add(obj.orig_id())
                area = _area(obj, wkb, warnings)
                if area is not None:
                    features.append(Feature(ref, "area", tags, area))
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"{path}: cannot read OSM data: {_one_line(exc)}") from None
    missing = len(area_relations - assembled_relations)
    if missing:
        warnings["multipolygon relation that could not be assembled (missing members or open rings)"] += (
            missing
        )
    return ReadResult(path=path, features=tuple(features), warnings=warnings)


def _candidate_filters() -> list[osmium.BaseFilter]:
    """C++ filters that drop the objects :func:`read_osm` would skip before Python sees them.

    Untagged objects, nodes and ways without a key of the tag table's point or line rows
    (:data:`~greenscapes.site.classes.RULES`), relations without a type. Areas pass all but the
    first: every tagged area is a feature.
    """
    keep: list[osmium.BaseFilter] = [osmium.filter.EmptyTagFilter()]
    for entity, keys in (
        (osmium.osm.NODE, {r.key for r in RULES if r.kind == "point"}),
        (osmium.osm.WAY, {r.key for r in RULES if r.kind == "line"}),
        (osmium.osm.RELATION, {"type"}),
    ):
        flt = osmium.filter.KeyFilter(*sorted(keys))
        flt.enable_for(entity)
        keep.append(flt)
    return keep


def _line(way: osmium.osm.Way, warnings: Counter[str]) -> BaseGeometry | None:
    """The way as a line; nodes missing from the file split it into its mapped runs.

    Extracts cut at a bounding box hold ways with nodes outside it: the runs of consecutive
    located nodes are kept (as a MultiLineString when there are several).
    """
    runs: list[list[tuple[float, float]]] = [[]]
    missing = 0
    for node in way.nodes:
        loc = node.location
        if loc.valid():
            xy = (loc.lon, loc.lat)
            if not runs[-1] or runs[-1][-1] != xy:
                runs[-1].append(xy)
        else:
            missing += 1
            if runs[-1]:
                runs.append([])
    parts = [r for r in runs if len(r) >= 2]
    if not parts:
        reason = "way with missing nodes" if missing else "way with fewer than two distinct nodes"
        warnings[reason] += 1
        return None
    if missing:
        warnings["way with missing nodes, mapped part kept"] += 1
    return shapely.LineString(parts[0]) if len(parts) == 1 else shapely.MultiLineString(parts)


def _area(area: osmium.osm.Area, wkb: WKBFactory, warnings: Counter[str]) -> BaseGeometry | None:
    try:
        geom = shapely.from_wkb(wkb.create_multipolygon(area))
    except (RuntimeError, osmium.InvalidLocationError):
        warnings["invalid area geometry"] += 1
        return None
    valid = polygonal(geom)
    if valid is None:
        warnings["invalid area geometry"] += 1
    elif not geom.is_valid:
        warnings["self-intersecting area repaired"] += 1
    return valid


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
