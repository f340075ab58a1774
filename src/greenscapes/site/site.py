"""The Site: the lot and its classified context in the local metric frame."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.config import SiteConfig
from greenscapes.geo import LocalFrame
from greenscapes.site.classes import EXISTING_TREE, Classified, classify, parse_length_m
from greenscapes.site.features import Feature, ReadResult
from greenscapes.site.lot import LotSpec, choose_lot
from greenscapes.site.osm import polygonal


@dataclass(frozen=True, slots=True)
class Region:
    """One classified feature, clipped to the site extent, in local metres.

    Attributes
    ----------
    ref, cls, name
        Source reference, region class (:data:`~greenscapes.site.classes.REGION_CLASSES` or
        ``tree_row``), ``name`` tag.
    geometry
        As mapped: polygon for areas, centreline for lines.
    footprint
        Polygon covered on the ground: the area itself, or the line buffered by ``width_m / 2``.
    width_m, height_m, road_class
        Corridor width of lines, height of buildings, highway / railway value of roads.
    """

    ref: str
    cls: str
    name: str | None
    geometry: BaseGeometry
    footprint: BaseGeometry
    width_m: float | None = None
    height_m: float | None = None
    road_class: str | None = None


@dataclass(frozen=True, slots=True)
class ExistingTree:
    """A mapped tree (``natural=tree`` node) with what its tags tell, in local metres."""

    ref: str
    x_m: float
    y_m: float
    species: str | None
    genus: str | None
    height_m: float | None
    crown_diameter_m: float | None


@dataclass(frozen=True, slots=True)
class Site:
    """A lot and its context within a margin, in the lot's local UTM frame.

    Attributes
    ----------
    source
        Input file.
    lot_id, lot_name, lot_tags
        The chosen lot.
    frame
        Local frame (UTM zone of the lot centroid, origin at the centroid).
    lot
        Lot (Multi)Polygon [m].
    bounds_m
        (minx, miny, maxx, maxy) of lot + margin [m]; everything is clipped to it.
    regions
        Classified features inside ``bounds_m``.
    trees
        Existing trees inside ``bounds_m``.
    warnings
        Reason → number of features skipped or repaired while reading and building.
    """

    source: Path
    lot_id: str
    lot_name: str | None
    lot_tags: Mapping[str, str]
    frame: LocalFrame
    lot: BaseGeometry
    bounds_m: tuple[float, float, float, float]
    regions: tuple[Region, ...]
    trees: tuple[ExistingTree, ...]
    warnings: Mapping[str, int]

    @property
    def lot_area_m2(self) -> float:
        """Area of the lot [m²] in the UTM frame."""
        return float(self.lot.area)

    def regions_of(self, cls: str) -> tuple[Region, ...]:
        """The regions of one class."""
        return tuple(r for r in self.regions if r.cls == cls)


def build_site(read: ReadResult, lot_spec: LotSpec, config: SiteConfig) -> Site:
    """Choose the lot, set up its frame and classify its context.

    Parameters
    ----------
    read
        Features of the input file.
    lot_spec
        Which lot (``--lot``).
    config
        Margin and the other site settings.
    """
    lot = choose_lot(read.features, lot_spec, read.path)
    frame, lot_m, bounds = site_frame(lot.geometry, config.margin_m)
    regions, trees = _classify_within(read.features, frame, bounds)
    return Site(
        source=read.path,
        lot_id=lot.lot_id,
        lot_name=lot.name,
        lot_tags=lot.tags,
        frame=frame,
        lot=lot_m,
        bounds_m=bounds,
        regions=regions,
        trees=trees,
        warnings=dict(read.warnings),
    )


def site_frame(
    lot: BaseGeometry, margin_m: float
) -> tuple[LocalFrame, BaseGeometry, tuple[float, float, float, float]]:
    """The local frame of a lot (EPSG:4326), the lot in it, and the site box [m]: the lot's bounds
    widened by ``margin_m``. Everything of the site is clipped to that box."""
    centroid = lot.centroid
    frame = LocalFrame.for_lonlat(centroid.x, centroid.y)
    lot_m = polygonal(frame.to_local(lot))
    if lot_m is None:  # pragma: no cover - choose_lot only returns valid polygons
        raise AssertionError("lot polygon vanished in projection")
    minx, miny, maxx, maxy = lot_m.bounds
    return frame, lot_m, (minx - margin_m, miny - margin_m, maxx + margin_m, maxy + margin_m)


def _classify_within(
    features: tuple[Feature, ...],
    frame: LocalFrame,
    bounds: tuple[float, float, float, float],
) -> tuple[tuple[Region, ...], tuple[ExistingTree, ...]]:
    """Classify, project and clip every feature; all projections in one vectorised call.

    The lot's own feature is classified like any other: a lot tagged ``amenity=parking`` is
    parking, not lawn.
    """
    kept: list[tuple[Feature, Classified]] = []
    for f in features:
        c = classify(f.tags, f.kind)
        if c is not None:
            kept.append((f, c))
    if not kept:
        return (), ()
    local = frame.to_local(np.array([f.geometry for f, _ in kept], dtype=object))
    box = shapely.box(*bounds)
    inside = shapely.intersects(local, box)
    regions: list[Region] = []
    trees: list[ExistingTree] = []
    for (f, c), geom, ok in zip(kept, local, inside, strict=True):
        if not ok:
            continue
        if c.cls == EXISTING_TREE:
            trees.append(_tree(f, geom))
            continue
        clipped = shapely.intersection(geom, box)
        if f.kind == "area":
            clipped = polygonal(clipped)
            if clipped is None:
                continue
            footprint = clipped
        else:
            if clipped.is_empty or clipped.length <= 0:
                continue
            assert c.width_m is not None
            footprint = shapely.buffer(clipped, c.width_m / 2.0, quad_segs=4)
        regions.append(
            Region(
                ref=f.ref,
                cls=c.cls,
                name=f.tags.get("name"),
                geometry=clipped,
                footprint=footprint,
                width_m=c.width_m,
                height_m=c.height_m,
                road_class=c.road_class,
            )
        )
    return tuple(regions), tuple(trees)


def _tree(f: Feature, geom: BaseGeometry) -> ExistingTree:
    crown = parse_length_m(f.tags.get("diameter_crown"))
    return ExistingTree(
        ref=f.ref,
        x_m=float(shapely.get_x(geom)),
        y_m=float(shapely.get_y(geom)),
        species=f.tags.get("species") or f.tags.get("species:en"),
        genus=f.tags.get("genus"),
        height_m=parse_length_m(f.tags.get("height")),
        crown_diameter_m=crown,
    )
