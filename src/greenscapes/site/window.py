"""Read from an OSM PBF file what a site needs, not what the file holds.

A city file holds millions of objects; a site needs the few thousand around its lot.
:func:`read_window` reads in two passes and skips everything else before Python sees it, in numba
kernels (:mod:`.pbf`, :mod:`.pbf_decode`) or in C++ (pyosmium's filters). Every block of the file
is still inflated and tested once (about 17 ms of CPU per MB, two thirds of it zlib's inflate,
spread over the cores); Python's work grows with the lot only.

1. *Locate the lot.* A ``way/ID``, ``relation/ID`` or ``node/ID`` is looked up in the blocks that
   can hold it (:meth:`~.pbf.PbfIndex.blobs_holding`); a ``key=value`` lot and the default (the
   largest ``leisure=park``) read the ways and relations through a C++ key or tag filter.
2. *Read the window*: the site box (:func:`~.site.site_frame`) padded by :data:`WINDOW_PAD_M`. Its
   nodes (:meth:`~.pbf.PbfIndex.nodes_in_box`), the ways that reference them
   (:meth:`~.pbf.PbfIndex.ways`), the multipolygons and boundaries that reference either
   (:meth:`~.pbf.PbfIndex.relations`), and what these need to be complete: the member ways of the
   relations and the nodes of every way, looked up by id.

The objects of each pass are written into a small PBF file which :func:`~.osm.read_osm` reads like
any other: a feature, its geometry and the warnings it causes are those of a full read. Files the
block reader does not handle (:class:`~.pbf.UnsupportedPbfError`) are read whole by
:func:`~.osm.read_osm`, which also raises the usual errors for a broken file.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import osmium
import shapely
from osmium.osm.types import OSMEntity
from shapely.geometry.base import BaseGeometry

from greenscapes.errors import InputError
from greenscapes.site.features import ReadResult
from greenscapes.site.lot import Lot, LotSpec, choose_lot
from greenscapes.site.osm import AREA_RELATION_TYPES, read_osm
from greenscapes.site.pbf import Box, Nodes, ObjectKind, PbfIndex, Relation, UnsupportedPbfError, Way
from greenscapes.site.site import site_frame

#: Distance [m] the window reaches beyond the site box: a way crossing the box is found through
#: a node within this distance of it (city ways have nodes every few to a few tens of metres).
WINDOW_PAD_M = 300.0
#: Distance [m] beyond the window within which nodes are kept from the sweep over all nodes:
#: most nodes of the ways found lie within it, and need no look-up then.
OUTER_PAD_M = 1500.0
#: Distance [m] beyond the site box within which a way's nodes must lie for it to be kept: a
#: segment straight in lon/lat and one straight in the local frame part by far less.
KEEP_PAD_M = 25.0
#: Metres per degree of latitude (and of longitude at the equator).
_M_PER_DEG = 111_320.0
#: Step [m] of the points along the site box edges that are projected back to lon/lat.
_EDGE_STEP_M = 10.0
#: The lot of an empty ``--lot``: the largest area with this tag.
_DEFAULT_LOT_TAG = ("leisure", "park")
_WAYS_AND_RELATIONS = osmium.osm.WAY | osmium.osm.RELATION
_RANK = {osmium.osm.Node: 0, osmium.osm.Way: 1, osmium.osm.Relation: 2}
_KINDS: dict[str, ObjectKind] = {"node": "node", "way": "way", "relation": "relation"}


@dataclass(frozen=True, slots=True)
class _Node:
    """A node to write (the attributes osmium's writer reads)."""

    id: int
    location: tuple[float, float]
    tags: dict[str, str]


@dataclass(slots=True)
class _Objects:
    """OSM objects copied out of the file, to be written into a small one."""

    nodes: Nodes
    ways: dict[int, Way]
    relations: dict[int, Relation]

    def refs(self) -> np.ndarray:
        """The node ids the ways list (with repeats)."""
        return np.fromiter(itertools.chain.from_iterable(w.nodes for w in self.ways.values()), np.int64)


def read_window(path: Path, spec: LotSpec, margin_m: float) -> ReadResult:
    """The features of a PBF file that the site of ``spec`` with ``margin_m`` needs.

    Every feature a full read (:func:`~.osm.read_osm`) gives that reaches into the site box is
    there, with the same tags and geometry; so are the lot and the skip counts of the objects read.

    Raises
    ------
    InputError
        No lot matches ``spec``, or the file cannot be parsed.
    """
    try:
        with PbfIndex(path) as pbf, tempfile.TemporaryDirectory(prefix="greenscapes-osm-") as tmp:
            reader = _Reader(pbf, Path(tmp))
            lot = reader.locate_lot(spec)
            window = reader.window_objects(
                *(site_box_deg(lot.geometry, margin_m, pad) for pad in (WINDOW_PAD_M, OUTER_PAD_M))
            )
            result = reader.read(_reaching(window, site_box_deg(lot.geometry, margin_m, KEEP_PAD_M)))
    except (UnsupportedPbfError, RuntimeError):
        return read_osm(path, "pbf")
    return ReadResult(path=path, features=result.features, warnings=result.warnings)


def site_box_deg(lot: BaseGeometry, margin_m: float, pad_m: float) -> Box:
    """(min lon, min lat, max lon, max lat) of the site box of ``lot``, widened by ``pad_m``."""
    frame, _, bounds_m = site_frame(lot, margin_m)
    edges = shapely.segmentize(shapely.box(*bounds_m), _EDGE_STEP_M)
    min_lon, min_lat, max_lon, max_lat = frame.to_lonlat(edges).bounds
    pad_lat = pad_m / _M_PER_DEG
    pad_lon = pad_lat / math.cos(math.radians(min(max(abs(min_lat), abs(max_lat)), 89.0)))
    return min_lon - pad_lon, min_lat - pad_lat, max_lon + pad_lon, max_lat + pad_lat


class _Reader:
    """The passes over one indexed PBF file; the small files of objects go to ``tmp``."""

    def __init__(self, pbf: PbfIndex, tmp: Path) -> None:
        self.pbf = pbf
        self.tmp = tmp
        self._files = 0

    def locate_lot(self, spec: LotSpec) -> Lot:
        """The lot ``spec`` names, chosen by :func:`~.lot.choose_lot` among the candidates."""
        if spec.polygon_file is not None:
            return choose_lot((), spec, self.pbf.path)
        features = self.read(self._complete(self._lot_candidates(spec))).features
        try:
            return choose_lot(features, spec, self.pbf.path)
        except InputError:
            self._check_order(spec)
            raise

    def window_objects(self, box_deg: Box, outer_box_deg: Box) -> _Objects:
        """The nodes in ``box_deg``, the ways referencing them, the area relations referencing
        either, and what they need (the nodes in ``outer_box_deg`` come along, to spare most
        look-ups)."""
        nodes = self.pbf.nodes_in_box(outer_box_deg, box_deg)
        in_box = nodes.ids[_inside(nodes, box_deg)]
        ways = self.pbf.ways(self.pbf.blobs_from("way"), nodes=in_box)
        relations = self.pbf.relations(
            self.pbf.blobs_from("relation"), nodes=in_box, ways=ways.keys(), types=AREA_RELATION_TYPES
        )
        return self._complete(_Objects(nodes, ways, relations))

    def read(self, objects: _Objects) -> ReadResult:
        """Features and skip counts of ``objects``, read as a file (:func:`~.osm.read_osm`)."""
        self._files += 1
        out = self.tmp / f"objects{self._files}.osm.pbf"
        nodes = objects.nodes
        with osmium.SimpleWriter(str(out)) as writer:
            for node_id, lon, lat in zip(
                nodes.ids.tolist(), nodes.lon_deg.tolist(), nodes.lat_deg.tolist(), strict=True
            ):
                writer.add_node(_Node(node_id, (lon, lat), nodes.tags.get(node_id, {})))
            for way_id in sorted(objects.ways):
                writer.add_way(objects.ways[way_id])
            for relation_id in sorted(objects.relations):
                writer.add_relation(objects.relations[relation_id])
        return read_osm(out, "pbf")

    def _lot_candidates(self, spec: LotSpec) -> _Objects:
        """The objects ``spec`` may name: the ref itself, or every closed way and relation with
        the tag (its value compared case-insensitively, as :func:`~.lot.choose_lot` may)."""
        found = _Objects(Nodes.empty(), {}, {})
        if spec.ref is not None:
            kind, ref_id = _parse_ref(spec.ref)
            if kind == "node":
                found.nodes = self.pbf.nodes_with_ids([ref_id])
            else:
                self._look_up(found, kind, [ref_id])
            return found
        key, value = spec.tag or _DEFAULT_LOT_TAG
        wanted = value.casefold()
        flt = osmium.filter.KeyFilter(key) if spec.tag else osmium.filter.TagFilter(_DEFAULT_LOT_TAG)
        for obj in self._objects(self.pbf.blobs_from("way"), _WAYS_AND_RELATIONS, flt, _area_relations()):
            closed = not isinstance(obj, osmium.osm.Way) or obj.is_closed()
            if closed and (obj.tags.get(key) or "").casefold() == wanted:
                _add(found, obj)
        return found

    def _complete(self, objects: _Objects) -> _Objects:
        """``objects`` with the member ways of their multipolygons and the nodes of their ways."""
        members = {
            way_id
            for r in objects.relations.values()
            if r.tags.get("type") in AREA_RELATION_TYPES
            for way_id in r.member_ways()
        }
        self._look_up(objects, "way", members - objects.ways.keys())
        missing = np.setdiff1d(objects.refs(), objects.nodes.ids)
        if missing.size:
            objects.nodes = Nodes.concat([objects.nodes, self.pbf.nodes_with_ids(missing)])
        return objects

    def _look_up(self, objects: _Objects, kind: ObjectKind, ids: Collection[int]) -> None:
        """Add the ways or relations with these ids to ``objects``, reading only their blocks."""
        if ids:
            self._add_with_ids(objects, kind, ids, self.pbf.blobs_holding(kind, ids))

    def _add_with_ids(
        self, objects: _Objects, kind: ObjectKind, ids: Collection[int], blobs: Sequence[int]
    ) -> None:
        """Add the ways or relations of ``blobs`` with these ids to ``objects``."""
        if kind == "way":
            objects.ways.update(self.pbf.ways(blobs, ids=ids))
        elif kind == "relation":
            objects.relations.update(self.pbf.relations(blobs, ids=ids))

    def _check_order(self, spec: LotSpec) -> None:
        """Raise :class:`~.pbf.UnsupportedPbfError` if a lot may have been missed because the file is
        not sorted by id within its blocks (the disorder the block index cannot see): its nodes
        are all decoded, a way or relation named by ``spec`` is looked for in every block."""
        nowhere = (0.0, 0.0, 0.0, 0.0)
        self.pbf.nodes_in_box(nowhere, nowhere)
        kind, ref_id = _parse_ref(spec.ref) if spec.ref else ("node", 0)
        found = _Objects(Nodes.empty(), {}, {})
        self._add_with_ids(found, kind, [ref_id], self.pbf.blobs_from("way"))
        if found.ways or found.relations:
            raise UnsupportedPbfError(f"{kind}s not sorted by id")

    def _objects(
        self, blobs: Collection[int], entities: osmium.osm.osm_entity_bits, *filters: osmium.BaseFilter
    ) -> Iterator[OSMEntity]:
        """The objects of ``blobs`` that pass all ``filters`` (in C++), checked to come sorted."""
        processor = osmium.FileProcessor(osmium.io.FileBuffer(self.pbf.blob_bytes(blobs), "pbf"), entities)
        for flt in filters:
            processor.with_filter(flt)
        last = (-1, -1 << 63)
        for obj in processor:
            key = (_RANK[type(obj)], obj.id)
            if key <= last:
                raise UnsupportedPbfError("objects not sorted by type, then id")
            last = key
            yield obj


def _reaching(objects: _Objects, box_deg: Box) -> _Objects:
    """The objects that may reach into ``box_deg``: the ways whose nodes' bounds meet it, the
    relations whose member ways' bounds do (a multipolygon may enclose the box), the member ways of
    these, the nodes the kept ways need and the tagged nodes inside the box."""
    bounds = _way_bounds(objects.nodes, objects.ways)
    relations = {}
    for relation_id, relation in objects.relations.items():
        rows = [bounds[i] for i in relation.member_ways() if i in bounds]
        if rows and _meets(_union(rows), box_deg):
            relations[relation_id] = relation
    members = {i for r in relations.values() for i in r.member_ways()}
    ways = {
        i: w for i, w in objects.ways.items() if i in members or (i in bounds and _meets(bounds[i], box_deg))
    }
    kept = _Objects(objects.nodes, ways, relations)
    nodes = objects.nodes
    tagged = np.isin(nodes.ids, np.fromiter(nodes.tags, np.int64, len(nodes.tags)))
    keep = np.isin(nodes.ids, kept.refs()) | (tagged & _inside(nodes, box_deg))
    ids = nodes.ids[keep]
    tags = {i: nodes.tags[i] for i in ids.tolist() if i in nodes.tags}
    kept.nodes = Nodes(ids, nodes.lon_deg[keep], nodes.lat_deg[keep], tags)
    return kept


def _way_bounds(nodes: Nodes, ways: dict[int, Way]) -> dict[int, np.ndarray]:
    """way id → (min lon, min lat, max lon, max lat) of its nodes in ``nodes``, for the ways with
    at least one of them."""
    lengths = np.fromiter((len(w.nodes) for w in ways.values()), np.int64, len(ways))
    refs = np.fromiter(itertools.chain.from_iterable(w.nodes for w in ways.values()), np.int64, lengths.sum())
    if not len(nodes) or not refs.size:
        return {}
    at = np.minimum(np.searchsorted(nodes.ids, refs), len(nodes) - 1)
    located = nodes.ids[at] == refs
    lon, lat = np.where(located, nodes.lon_deg[at], np.nan), np.where(located, nodes.lat_deg[at], np.nan)
    nonempty = lengths > 0
    starts = (np.cumsum(lengths) - lengths)[nonempty]
    with np.errstate(invalid="ignore"):
        rows = np.column_stack(
            [
                np.fmin.reduceat(lon, starts),
                np.fmin.reduceat(lat, starts),
                np.fmax.reduceat(lon, starts),
                np.fmax.reduceat(lat, starts),
            ]
        )
    way_ids = np.fromiter(ways, np.int64, len(ways))[nonempty]
    return {i: row for i, row in zip(way_ids.tolist(), rows, strict=True) if not np.isnan(row[0])}


def _union(rows: list[np.ndarray]) -> np.ndarray:
    stacked = np.vstack(rows)
    return np.concatenate([stacked[:, :2].min(axis=0), stacked[:, 2:].max(axis=0)])


def _meets(bounds: np.ndarray, box_deg: Box) -> bool:
    """Whether (min lon, min lat, max lon, max lat) ``bounds`` meet ``box_deg``."""
    x0, y0, x1, y1 = box_deg
    return bool(bounds[0] <= x1 and bounds[2] >= x0 and bounds[1] <= y1 and bounds[3] >= y0)


def _inside(nodes: Nodes, box_deg: Box) -> np.ndarray:
    x0, y0, x1, y1 = box_deg
    return (nodes.lon_deg >= x0) & (nodes.lon_deg <= x1) & (nodes.lat_deg >= y0) & (nodes.lat_deg <= y1)


def _area_relations() -> osmium.BaseFilter:
    """A filter that lets through, of the relations, only those osmium assembles into areas:
    the others give no feature."""
    flt = osmium.filter.TagFilter(*(("type", t) for t in sorted(AREA_RELATION_TYPES)))
    flt.enable_for(osmium.osm.RELATION)
    return flt


def _parse_ref(ref: str) -> tuple[ObjectKind, int]:
    """``"way/12"`` → ("way", 12)."""
    kind, ref_id = ref.split("/")
    return _KINDS[kind], int(ref_id)


def _add(objects: _Objects, obj: OSMEntity) -> None:
    """Copy a way or relation into ``objects`` (pyosmium's own objects die with the iteration)."""
    if isinstance(obj, osmium.osm.Way):
        objects.ways[obj.id] = Way(obj.id, [n.ref for n in obj.nodes], dict(obj.tags))
    elif isinstance(obj, osmium.osm.Relation):
        members = [(m.type, m.ref, m.role) for m in obj.members]
        objects.relations[obj.id] = Relation(obj.id, members, dict(obj.tags))
