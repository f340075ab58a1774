"""The blocks of an OSM PBF file, found by the ids they start with, and their objects read by place
or by id.

pyosmium reads a PBF file in C++ from its first block to its last, builds every object and has no
filter that selects by location. A site needs a few thousand objects of a city file of millions,
found by where they lie; this module gives the lot-aware reader (:mod:`greenscapes.site.window`)
what pyosmium lacks:

* the blocks (*blobs*) of the file, each with the (type, id) it starts with, so that the blocks
  which can hold given ids are found by bisection (:meth:`PbfIndex.blobs_holding`);
* the nodes inside a lon/lat box or with given ids (:meth:`PbfIndex.nodes_in_box`,
  :meth:`PbfIndex.nodes_with_ids`), the ways and relations with given ids or referencing given
  nodes and ways (:meth:`PbfIndex.ways`, :meth:`PbfIndex.relations`): every block is inflated
  (zlib) and walked by a numba kernel (:mod:`.pbf_decode`) on several threads, both releasing the
  GIL; Python builds the few objects kept.

Each pass inflates a block once. A block that holds objects of several types (the one where the
nodes end and the ways begin, a small file's only one) is kept inflated for the next pass.

Format: https://wiki.openstreetmap.org/wiki/PBF_Format. The file must be sorted by type, then id
(nodes, ways, relations), as the extracts of Geofabrik, BBBike, osmium and osmconvert are. Files
this module does not handle (unsorted, nodes not dense, blocks compressed otherwise than with zlib,
history files, truncated or corrupt blocks) raise :class:`UnsupportedPbfError`; the caller then reads
the whole file with pyosmium, which raises the usual errors for a broken one.
"""

from __future__ import annotations

import itertools
import mmap
import os
import zlib
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Literal, NamedTuple

import numpy as np

from greenscapes.site import pbf_decode as kernels

ObjectKind = Literal["node", "way", "relation"]
_KIND_RANK: dict[ObjectKind, int] = {"node": 0, "way": 1, "relation": 2}
#: PrimitiveGroup element field → rank of its type; plain nodes (1) and changesets (5) are refused.
_GROUP_RANK = {2: 0, 3: 1, 4: 2}
_PLAIN_NODES, _DENSE = 1, 2
#: Relation MemberType → the type letter pyosmium gives a member.
_MEMBER_TYPES = ("n", "w", "r")
#: Required header features this reader understands; any other (history, ...) is refused.
_KNOWN_FEATURES = frozenset({b"OsmSchema-V0.6", b"DenseNodes"})
#: Optional header feature that moves node locations into the ways: nodes may be missing.
_LOCATIONS_ON_WAYS = b"LocationsOnWays"
#: PBF coordinates are in nanodegrees; osmium keeps 1e-7 degrees (its "fixed" unit).
_FIXED_PER_DEG = 10_000_000
_DEFAULT_GRANULARITY = 100
_HEADER_LENGTH_BYTES = 4
#: Inflated bytes of a block read at a time while looking for its first id, and compressed bytes
#: fed to the inflater at a time for them.
_PROBE_BYTES = 64
_PROBE_INPUT_BYTES = 4096
#: Blob keys are ``rank << _RANK_SHIFT | id``: one integer orders (type, id).
_RANK_SHIFT = 60
_WORKERS = min(4, os.cpu_count() or 1)
#: Blobs a worker thread takes at a time: a task costs about 15 µs, a node blob 300 µs.
_BATCH_BLOBS = 8
_MIN_ID = -(1 << 59)
#: Elements a group selection has room for at first: the objects of an osmium block.
_SELECTED_ROWS = 8000
_NO_SPANS = np.empty((0, 2), np.int64)
#: A box no location is in (1e-7 degrees): min > max.
_NOWHERE = (1, 1, 0, 0)
#: What a broken or unexpected block raises while it is parsed.
_BROKEN = (IndexError, KeyError, ValueError, zlib.error)

#: An id table for the kernels (:func:`~.pbf_decode.id_bits`): (bitmap, sorted ids).
IdTable = tuple[np.ndarray, np.ndarray]
#: (min lon, min lat, max lon, max lat) [deg].
Box = tuple[float, float, float, float]


class UnsupportedPbfError(Exception):
    """The file is not one this reader handles (or is broken): read it whole instead."""


@dataclass(frozen=True, slots=True)
class Nodes:
    """Nodes of a file: ids (sorted, unique), locations [deg] and the tags of the tagged ones."""

    ids: np.ndarray
    lon_deg: np.ndarray
    lat_deg: np.ndarray
    tags: dict[int, dict[str, str]]

    @classmethod
    def empty(cls) -> Nodes:
        """No nodes."""
        return cls(np.empty(0, np.int64), np.empty(0), np.empty(0), {})

    @classmethod
    def concat(cls, parts: Sequence[Nodes]) -> Nodes:
        """All nodes of ``parts``, sorted by id; a node found twice is kept once."""
        if not parts:
            return cls.empty()
        ids, first = np.unique(np.concatenate([p.ids for p in parts]), return_index=True)
        tags = {k: v for p in parts for k, v in p.tags.items()}
        lon = np.concatenate([p.lon_deg for p in parts])[first]
        lat = np.concatenate([p.lat_deg for p in parts])[first]
        return cls(ids, lon, lat, tags)

    def __len__(self) -> int:
        return int(self.ids.size)


@dataclass(frozen=True, slots=True)
class Way:
    """A way of the file (the attributes osmium's writer reads)."""

    id: int
    nodes: list[int]
    tags: dict[str, str]


@dataclass(frozen=True, slots=True)
class Relation:
    """A relation of the file: members are (type letter ``n``/``w``/``r``, ref, role)."""

    id: int
    members: list[tuple[str, int, str]]
    tags: dict[str, str]

    def member_ways(self) -> Iterator[int]:
        """The ids of the member ways."""
        return (ref for kind, ref, _ in self.members if kind == "w")


def id_table(ids: Collection[int] | np.ndarray) -> IdTable:
    """The id table of ``ids`` that the kernels look ids up in."""
    unique = np.unique(np.fromiter(ids, np.int64, len(ids)))
    return kernels.id_bits(unique), unique


class _Blob(NamedTuple):
    start: int  # offset of the length prefix that opens the blob
    data: int  # offset of the Blob message
    end: int  # offset after the blob


class _Field(NamedTuple):
    number: int
    value: int  # the varint, or the start of a length-delimited field
    end: int  # the end of a length-delimited field, or the offset after the varint


class _Group(NamedTuple):
    """A PrimitiveGroup of a block: the rank of the type of its elements and its span."""

    rank: int
    start: int
    end: int


class _Span(NamedTuple):
    """A group seen by a pass: its rank and, if it was decoded, its first and last id."""

    rank: int
    first: int | None = None
    last: int | None = None


class _Decoded(NamedTuple):
    """What a pass keeps of one block, and the groups it saw."""

    items: list
    spans: list[_Span]


class _FixedNodes(NamedTuple):
    """Nodes of one DenseNodes group: ids, locations in osmium's 1e-7 degrees, tags of the tagged."""

    ids: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    tags: dict[int, dict[str, str]]


class _BlobNodes(NamedTuple):
    """The nodes a pass keeps of one blob, and the sketch of all its node ids (if asked for)."""

    parts: list[_FixedNodes]
    sketch: np.ndarray | None


class PbfIndex:
    """A PBF file sorted by type then id: its blobs and the (type rank, id) each starts with.

    Use as a context manager; the file is memory-mapped while it is open.

    Raises
    ------
    UnsupportedPbfError
        The file is not sorted, uses features or compressions this reader does not handle, or is
        truncated.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        with path.open("rb") as fh:
            self._map = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            header, *self._blobs = _scan_blobs(self._map)
            self._header_bytes = self._map[header.start : header.end]
            _check_header(_inflate(self._map, header))
            self._keys = np.array([_first_key(self._map, b) for b in self._blobs], np.int64)
        except _BROKEN as exc:
            self.close()
            raise UnsupportedPbfError(f"unreadable block structure ({exc})") from None
        except UnsupportedPbfError:
            self.close()
            raise
        if np.any(self._keys[1:] <= self._keys[:-1]):
            self.close()
            raise UnsupportedPbfError("blocks not sorted by type, then id")
        self._sketches: dict[int, np.ndarray] = {}  # blob → sketch of its node ids, from a sweep
        self._mixed: dict[int, _Block] = {}  # blob → its block, if it holds several types

    def __enter__(self) -> PbfIndex:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Unmap the file."""
        self._mixed.clear()
        self._map.close()

    def _first_starting_with(self, kind: ObjectKind) -> int:
        """Index of the first blob whose first object is of ``kind`` or of a later kind."""
        return int(np.searchsorted(self._keys, _key(_KIND_RANK[kind], _MIN_ID)))

    def blobs_from(self, kind: ObjectKind) -> range:
        """Indices of the blobs that can hold objects of ``kind`` or of a later kind.

        The blob before the first that starts with ``kind`` is included: it may end with some.
        """
        return range(max(self._first_starting_with(kind) - 1, 0), len(self._blobs))

    def blobs_holding(self, kind: ObjectKind, ids: Collection[int]) -> list[int]:
        """Indices of the blobs that hold the objects of ``kind`` with these ids, if they exist."""
        found = self._blob_of(kind, np.fromiter(ids, np.int64, len(ids)))
        return np.unique(found[found >= 0]).tolist()

    def _blob_of(self, kind: ObjectKind, ids: np.ndarray) -> np.ndarray:
        """Index of the blob that holds each object of ``kind`` if it exists (-1: none can)."""
        return np.searchsorted(self._keys, _key(_KIND_RANK[kind], ids), side="right") - 1

    def blob_bytes(self, indices: Iterable[int]) -> bytes:
        """The file header and the blobs ``indices`` (verbatim): a PBF file for pyosmium alone."""
        return self._header_bytes + b"".join(
            self._map[self._blobs[i].start : self._blobs[i].end] for i in indices
        )

    def nodes_in_box(self, box_deg: Box, tags_box_deg: Box) -> Nodes:
        """Every node inside ``box_deg`` (min lon, min lat, max lon, max lat, edges included),
        with the tags of those inside ``tags_box_deg``.

        Decodes every node blob, and keeps a sketch of the ids each holds: a later
        :meth:`nodes_with_ids` skips the blobs that cannot hold an id (a way of a cut extract
        lists nodes the file lacks).
        """
        boxes = np.array([_fixed_box(box_deg), _fixed_box(tags_box_deg)], np.int64)
        select = _NodeSelection(boxes, np.empty(0, np.int64))
        indices = range(self._first_starting_with("way"))
        parts = self._pass(indices, lambda block: _block_nodes(block, select, sketch=True))
        self._sketches.update((i, blob.sketch) for i, (blob,) in zip(indices, parts, strict=True))
        return _to_nodes([part for (blob,) in parts for part in blob.parts])

    def nodes_with_ids(self, ids: Collection[int] | np.ndarray) -> Nodes:
        """The nodes with these ids that the file holds, with their tags."""
        wanted = np.unique(np.fromiter(ids, np.int64, len(ids)))
        blobs = self._blob_of("node", wanted)
        for i in np.unique(blobs).tolist():
            if i in self._sketches:
                of_blob = np.flatnonzero(blobs == i)
                blobs[of_blob[~kernels.may_hold(self._sketches[i], wanted[of_blob])]] = -1
        select = _NodeSelection(np.array([_NOWHERE, _NOWHERE], np.int64), wanted[blobs >= 0])
        indices = np.unique(blobs[blobs >= 0]).tolist()
        parts = self._pass(indices, lambda block: _block_nodes(block, select, sketch=False))
        return _to_nodes([part for (blob,) in parts for part in blob.parts])

    def ways(
        self, blobs: Sequence[int], ids: Collection[int] = (), nodes: Collection[int] | np.ndarray = ()
    ) -> dict[int, Way]:
        """id → way, of the ways of ``blobs`` with these ``ids`` or referencing these ``nodes``."""
        by_id, by_ref = id_table(ids), id_table(nodes)
        parts = self._pass(blobs, lambda block: _block_ways(block, by_id, by_ref))
        return {way.id: way for part in parts for way in part}

    def relations(
        self,
        blobs: Sequence[int],
        ids: Collection[int] = (),
        nodes: Collection[int] | np.ndarray = (),
        ways: Collection[int] = (),
        types: Collection[str] | None = None,
    ) -> dict[int, Relation]:
        """id → relation, of the relations of ``blobs`` with these ``ids`` or with a member among
        these ``nodes`` or ``ways``, and (unless ``types`` is ``None``) a ``type`` tag among
        ``types``: the members of the others are not decoded (a bus route has hundreds)."""
        tables = id_table(ids), id_table(nodes), id_table(ways)
        parts = self._pass(blobs, lambda block: _block_relations(block, *tables, types))
        return {relation.id: relation for part in parts for relation in part}

    def _pass(self, indices: Sequence[int], decode: Callable[[_Block], _Decoded]) -> list[list]:
        """What ``decode`` keeps of each of the blobs ``indices``, inflated and decoded on several
        threads, after checking that the groups seen come sorted by type, then id."""
        batches = [indices[i : i + _BATCH_BLOBS] for i in range(0, len(indices), _BATCH_BLOBS)]

        def run(batch: Sequence[int]) -> list[_Decoded]:
            return [decode(self._block(i)) for i in batch]

        try:
            with ThreadPoolExecutor(min(_WORKERS, max(len(batches), 1))) as pool:
                parts = [part for done in pool.map(run, batches) for part in done]
        except _BROKEN as exc:
            raise UnsupportedPbfError(f"unreadable block ({exc})") from None
        _check_sorted([span for part in parts for span in part.spans])
        return [part.items for part in parts]

    def _block(self, index: int) -> _Block:
        """Blob ``index`` inflated; kept for the next pass if it holds several types."""
        if index in self._mixed:
            return self._mixed[index]
        block = _Block(_inflate(self._map, self._blobs[index]))
        if len({g.rank for g in block.groups}) > 1:
            self._mixed[index] = block
        return block


def _fixed_box(box_deg: Box) -> tuple[int, int, int, int]:
    """A box in osmium's 1e-7 degrees."""
    x0, y0, x1, y1 = (round(v * _FIXED_PER_DEG) for v in box_deg)
    return x0, y0, x1, y1


def _check_sorted(spans: Sequence[_Span]) -> None:
    """Raise :class:`UnsupportedPbfError` unless the groups come by type, and the decoded groups of
    one type by increasing ids."""
    if any(b.rank < a.rank for a, b in itertools.pairwise(spans)):
        raise UnsupportedPbfError("objects not sorted by type")
    decoded = [s for s in spans if s.first is not None]
    if any(
        a.rank == b.rank and a.last is not None and b.first is not None and b.first <= a.last
        for a, b in itertools.pairwise(decoded)
    ):
        raise UnsupportedPbfError("objects not sorted by id")


class _Block:
    """An inflated PrimitiveBlock: its bytes, its groups, the scale of its node coordinates and,
    decoded as they are asked for, its strings."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.buf = np.frombuffer(data, np.uint8)
        self.groups: list[_Group] = []
        granularity, lat_offset, lon_offset = _DEFAULT_GRANULARITY, 0, 0
        self._table: _Field | None = None
        for f in _fields(data):  # 1 stringtable, 2 primitivegroup, 17 granularity, 19/20 offsets
            if f.number == 1:
                self._table = f
            elif f.number == 2 and f.end > f.value:
                self.groups.append(_Group(_group_rank(data, f.value), f.value, f.end))
            elif f.number == 17:
                granularity = f.value
            elif f.number == 19:
                lat_offset = _signed(f.value)
            elif f.number == 20:
                lon_offset = _signed(f.value)
        #: granularity [nanodegrees], lat_offset, lon_offset [nanodegrees] (:func:`~.pbf_decode.dense_nodes`)
        self.scale = np.array([granularity, lat_offset, lon_offset], np.int64)
        self._spans: np.ndarray | None = None  # [start, end) of each string, once one is asked for
        self._strings: dict[int, str] = {}

    def string(self, index: int) -> str:
        """String ``index`` of the block's string table."""
        if index not in self._strings:
            if self._spans is None:
                table = self._table
                self._spans = kernels.string_spans(self.buf, table.value, table.end) if table else _NO_SPANS
            if not 0 <= index < len(self._spans):
                raise IndexError(f"string {index} of {len(self._spans)}")
            start, end = self._spans[index].tolist()
            self._strings[index] = self.data[start:end].decode()
        return self._strings[index]

    def tags(self, keys: np.ndarray, vals: np.ndarray) -> dict[str, str]:
        """Tags from their key and value string indices."""
        if keys.size != vals.size:
            raise ValueError("keys and values of different lengths")
        return {self.string(k): self.string(v) for k, v in zip(keys.tolist(), vals.tolist(), strict=True)}


def _group_rank(data: bytes, start: int) -> int:
    """Rank of the type of the elements of the PrimitiveGroup at ``start`` (its first field's)."""
    key, _ = _varint(data, start)
    element = key >> 3
    if element == _PLAIN_NODES:
        raise UnsupportedPbfError("nodes not dense")
    if element not in _GROUP_RANK:
        raise UnsupportedPbfError(f"a group of element field {element} (changesets?)")
    return _GROUP_RANK[element]


class _NodeSelection(NamedTuple):
    """Which nodes a pass keeps: those in ``boxes[0]`` or ``listed``; the tags of those in
    ``boxes[1]`` or listed (:func:`~.pbf_decode.dense_nodes`)."""

    boxes: np.ndarray
    listed: np.ndarray


def _block_nodes(block: _Block, select: _NodeSelection, sketch: bool) -> _Decoded:
    """The nodes ``select`` keeps of a block (one :class:`_BlobNodes`, with the sketch of all its
    node ids if ``sketch``)."""
    parts, spans = [], []
    marks = np.zeros(kernels.SKETCH_BYTES if sketch else 0, np.uint8)
    for group in block.groups:
        if group.rank != 0:
            spans.append(_Span(group.rank))
            continue
        for dense in _fields(block.data, group.start, group.end):
            if dense.number != _DENSE:
                raise UnsupportedPbfError("nodes not dense")
            rows, ids, lon, lat, tagged, count, first, last, kv_start, kv_end = kernels.dense_nodes(
                block.buf, dense.value, dense.end, block.scale, select.boxes, select.listed, marks
            )
            if count:
                spans.append(_Span(0, first, last))
                with_tags = tagged.any() and kv_end > kv_start  # else no node of the block has tags
                tags = (
                    _node_tags(block, (kv_start, kv_end), rows[tagged], ids[tagged], count)
                    if with_tags
                    else {}
                )
                parts.append(_FixedNodes(ids, lon, lat, tags))
    return _Decoded([_BlobNodes(parts, marks if sketch else None)], spans)


def _to_nodes(parts: Sequence[_FixedNodes]) -> Nodes:
    """The nodes of ``parts``, in degrees, sorted by id; a node found twice is kept once."""
    if not parts:
        return Nodes.empty()
    ids, first = np.unique(np.concatenate([p.ids for p in parts]), return_index=True)
    lon = np.concatenate([p.lon for p in parts])[first] / _FIXED_PER_DEG
    lat = np.concatenate([p.lat for p in parts])[first] / _FIXED_PER_DEG
    return Nodes(ids, lon, lat, {k: v for p in parts for k, v in p.tags.items()})


def _node_tags(
    block: _Block, keys_vals: tuple[int, int], rows: np.ndarray, ids: np.ndarray, count: int
) -> dict[int, dict[str, str]]:
    """id → tags of the nodes ``rows`` (with ``ids``) of a DenseNodes group of ``count`` nodes
    that have tags; ``keys_vals``: the span of the group's keys_vals."""
    node_ids = dict(zip(rows.tolist(), ids.tolist(), strict=True))
    out: dict[int, dict[str, str]] = {}
    for row, key, value in kernels.dense_tags(block.buf, *keys_vals, rows, count).tolist():
        out.setdefault(node_ids[row], {})[block.string(key)] = block.string(value)
    return out


def _select(
    kernel: Callable[..., tuple[int, int, int]], block: _Block, group: _Group, *tables: IdTable
) -> tuple[list[list[int]], int, int]:
    """([start, end) of each element ``kernel`` keeps of ``group``, its first id, its last id):
    :func:`~.pbf_decode.select_ways` or :func:`~.pbf_decode.select_relations`, run again with room
    for all if they did not fit."""
    out = np.empty((_SELECTED_ROWS, 2), np.int64)
    kept, first, last = kernel(block.buf, group.start, group.end, *tables, out)
    if kept > len(out):
        out = np.empty((kept, 2), np.int64)
        kernel(block.buf, group.start, group.end, *tables, out)
    return out[:kept].tolist(), first, last


def _block_ways(block: _Block, by_id: IdTable, by_ref: IdTable) -> _Decoded:
    """The ways of a block with an id in ``by_id`` or a node in ``by_ref``."""
    ways, spans = [], []
    for group in block.groups:
        if group.rank != 1:
            spans.append(_Span(group.rank))
            continue
        found, first, last = _select(kernels.select_ways, block, group, by_id, by_ref)
        spans.append(_Span(1, first, last))
        for start, end in found:
            way_id, keys, vals, refs = kernels.way_fields(block.buf, start, end)
            ways.append(Way(way_id, refs.tolist(), block.tags(keys, vals)))
    return _Decoded(ways, spans)


def _block_relations(
    block: _Block, by_id: IdTable, nodes: IdTable, ways: IdTable, types: Collection[str] | None
) -> _Decoded:
    """The relations of a block with an id in ``by_id`` or a member in ``nodes`` or ``ways``, of
    these ``types`` (any if ``None``)."""
    relations, spans = [], []
    for group in block.groups:
        if group.rank != 2:
            spans.append(_Span(group.rank))
            continue
        found, first, last = _select(kernels.select_relations, block, group, by_id, nodes, ways)
        spans.append(_Span(2, first, last))
        for start, end in found:
            rel_id, keys, vals, roles, refs, kinds = kernels.relation_fields(block.buf, start, end)
            tags = block.tags(keys, vals)
            if types is not None and tags.get("type") not in types:
                continue
            if not roles.size == refs.size == kinds.size:
                raise ValueError("relation member arrays of different lengths")
            members = [
                (_MEMBER_TYPES[k], ref, block.string(role))
                for role, ref, k in zip(roles.tolist(), refs.tolist(), kinds.tolist(), strict=True)
            ]
            relations.append(Relation(rel_id, members, tags))
    return _Decoded(relations, spans)


def _key(rank: int, object_id: int | np.ndarray) -> int | np.ndarray:
    """One integer that orders objects by type, then id."""
    return (rank << _RANK_SHIFT) + object_id


def _varint(buf: bytes | mmap.mmap, pos: int) -> tuple[int, int]:
    """The varint at ``pos`` and the offset after it."""
    value = shift = 0
    while True:
        byte = buf[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7


def _fields(buf: bytes, start: int = 0, end: int | None = None) -> Iterator[_Field]:
    """The fields of the protobuf message ``buf[start:end]``."""
    pos, end = start, len(buf) if end is None else end
    while pos < end:
        key, pos = _varint(buf, pos)
        wire = key & 7
        if wire == 0:
            value, pos = _varint(buf, pos)
            yield _Field(key >> 3, value, pos)
        elif wire == 2:
            length, pos = _varint(buf, pos)
            if pos + length > end:
                raise ValueError("field past the end of its message")
            yield _Field(key >> 3, pos, pos + length)
            pos += length
        elif wire in (1, 5):
            pos += 8 if wire == 1 else 4
        else:
            raise ValueError(f"wire type {wire}")


def _scan_blobs(data: mmap.mmap) -> list[_Blob]:
    """The blobs of the file: an OSMHeader blob, then OSMData blobs."""
    blobs: list[_Blob] = []
    pos, size = 0, len(data)
    while pos < size:
        header_end = (
            pos + _HEADER_LENGTH_BYTES + int.from_bytes(data[pos : pos + _HEADER_LENGTH_BYTES], "big")
        )
        header = data[pos + _HEADER_LENGTH_BYTES : header_end]
        fields = {f.number: f for f in _fields(header)}
        kind = header[fields[1].value : fields[1].end]
        end = header_end + fields[3].value
        if end > size:
            raise ValueError("truncated blob")
        if kind != (b"OSMHeader" if not blobs else b"OSMData"):
            raise UnsupportedPbfError(f"unexpected blob {kind!r}")
        blobs.append(_Blob(pos, header_end, end))
        pos = end
    return blobs


def _payload(data: mmap.mmap, blob: _Blob) -> tuple[bool, int, int]:
    """(compressed?, start, end) in ``data`` of the content of a Blob message: raw or zlib data.

    Read in place: the fields before it are varints (raw_size), the content itself is not copied.
    """
    pos = blob.data
    while pos < blob.end:
        key, pos = _varint(data, pos)
        if key & 7 == 0:
            _, pos = _varint(data, pos)
            continue
        if key & 7 != 2:
            raise ValueError(f"wire type {key & 7}")
        length, pos = _varint(data, pos)
        if pos + length > blob.end:
            raise ValueError("field past the end of its message")
        if key >> 3 in (1, 3):
            return key >> 3 == 3, pos, pos + length
        pos += length
    raise UnsupportedPbfError("blob compressed otherwise than with zlib")


def _inflate(data: mmap.mmap, blob: _Blob) -> bytes:
    """The content of a Blob message."""
    compressed, start, end = _payload(data, blob)
    return zlib.decompress(data[start:end]) if compressed else data[start:end]


def _check_header(block: bytes) -> None:
    """Refuse files that need features this reader does not handle."""
    for f in _fields(block):
        value = block[f.value : f.end]
        if (f.number == 4 and value not in _KNOWN_FEATURES) or (
            f.number == 5 and value == _LOCATIONS_ON_WAYS
        ):
            raise UnsupportedPbfError(f"feature {value.decode(errors='replace')}")


class _Prefix:
    """The content of a Blob message, inflated only as far as it is read: its compressed bytes
    are copied out of the file :data:`_PROBE_INPUT_BYTES` at a time."""

    def __init__(self, data: mmap.mmap, blob: _Blob) -> None:
        compressed, self._next, self._end = _payload(data, blob)
        self._data = data
        self._inflater = zlib.decompressobj() if compressed else None
        self._tail = b""  # input the inflater has not used yet
        self.content = b"" if compressed else data[self._next : self._end]

    def upto(self, size: int) -> bytes:
        """At least ``size`` bytes of content (fewer at its end)."""
        while self._inflater and len(self.content) < size and (self._tail or self._next < self._end):
            stop = min(self._next + _PROBE_INPUT_BYTES, self._end)
            chunk = self._tail + self._data[self._next : stop]
            self._next = stop
            self.content += self._inflater.decompress(chunk, size - len(self.content))
            self._tail = self._inflater.unconsumed_tail
        return self.content


def _first_key(data: mmap.mmap, blob: _Blob) -> int:
    """Key (:func:`_key`) of the first object of a PrimitiveBlock, inflating no further than it."""
    prefix = _Prefix(data, blob)
    pos = 0
    while True:
        content = prefix.upto(pos + _PROBE_BYTES)
        key, pos = _varint(content, pos)
        if key & 7 == 0:
            _, pos = _varint(content, pos)
            continue
        length, pos = _varint(content, pos)
        if key >> 3 == 2:  # the first PrimitiveGroup
            return _group_first_key(prefix.upto(pos + _PROBE_BYTES), pos)
        pos += length


def _group_first_key(data: bytes, pos: int) -> int:
    """Key (:func:`_key`) of the first object of the PrimitiveGroup whose content starts at ``pos``.

    Every element opens with its id (field 1): a Way's or a Relation's as a plain varint;
    DenseNodes open with the packed id deltas, the first being the id as a zigzag varint.
    """
    rank = _group_rank(data, pos)
    _, pos = _varint(data, pos)  # the element's key
    _, pos = _varint(data, pos)  # and length
    element_key, pos = _varint(data, pos)
    if element_key != (0x0A if rank == 0 else 0x08):
        raise UnsupportedPbfError("element without a leading id")
    if rank == 0:
        _, pos = _varint(data, pos)  # length of the packed ids
    value, _ = _varint(data, pos)
    return int(_key(rank, _zigzag(value) if rank == 0 else _signed(value)))


def _zigzag(value: int) -> int:
    return (value >> 1) ^ -(value & 1)


def _signed(value: int) -> int:
    """A varint read as int64 (two's complement)."""
    return value - (1 << 64) if value >= 1 << 63 else value
