"""The blocks of an OSM PBF file, found by the ids they start with, and their nodes read by place.

pyosmium reads a PBF file in C++ from its first block to its last, and none of its filters selects
by location. A site needs a few thousand objects of a city file of millions, found by where they
lie; this module gives the lot-aware reader (:mod:`greenscapes.site.window`) what pyosmium lacks:

* the blocks (*blobs*) of the file, each with the (type, id) it starts with, so that the blocks
  which can hold given ids are found by bisection and handed to pyosmium alone
  (:meth:`PbfIndex.blobs_holding`, :meth:`PbfIndex.blob_bytes`);
* the ids, locations and tags of the nodes inside a lon/lat box, or of given ids, decoded with
  numpy from the dense-node arrays, a block per thread
  (:meth:`PbfIndex.nodes_in_box`, :meth:`PbfIndex.nodes_with_ids`).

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

ObjectKind = Literal["node", "way", "relation"]
_KIND_RANK: dict[ObjectKind, int] = {"node": 0, "way": 1, "relation": 2}
#: PrimitiveGroup field → rank of the objects it holds (1 plain nodes, 2 dense nodes).
_GROUP_RANK = {1: 0, 2: 0, 3: 1, 4: 2}
#: Required header features this reader understands; any other (history, ...) is refused.
_KNOWN_FEATURES = frozenset({b"OsmSchema-V0.6", b"DenseNodes"})
#: Optional header feature that moves node locations into the ways: nodes may be missing.
_LOCATIONS_ON_WAYS = b"LocationsOnWays"
#: PBF coordinates are in nanodegrees; osmium keeps 1e-7 degrees (its "fixed" unit).
_NANODEG_PER_FIXED = 100
_FIXED_PER_DEG = 10_000_000
_HEADER_LENGTH_BYTES = 4
#: Inflated bytes of a block read at a time while looking for its first id.
_PROBE_BYTES = 64
#: Blob keys are ``rank << _RANK_SHIFT | id``: one integer orders (type, id).
_RANK_SHIFT = 60
_WORKERS = min(4, os.cpu_count() or 1)
_MIN_ID = -(1 << 59)
#: What a broken or unexpected block raises while it is parsed.
_BROKEN = (IndexError, KeyError, ValueError, zlib.error)

#: Bits of the sketch of the node ids of one blob (a Bloom filter with two hashes): 8 KiB, about
#: one byte per node, 5 % false positives for the 8000 nodes of a block.
_SKETCH_BITS = 1 << 16
_HASH_MULTIPLIER = np.uint64(0x9E3779B97F4A7C15)


class Selection(NamedTuple):
    """Which nodes of a block to keep, and of those, whose tags to read (bool arrays)."""

    keep: np.ndarray
    with_tags: np.ndarray


#: ``select(ids, lon_fixed, lat_fixed)`` → the :class:`Selection` of these nodes.
NodeSelector = Callable[[np.ndarray, np.ndarray, np.ndarray], Selection]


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


class _Blob(NamedTuple):
    start: int  # offset of the length prefix that opens the blob
    data: int  # offset of the Blob message
    end: int  # offset after the blob


class _Field(NamedTuple):
    number: int
    value: int  # the varint, or the start of a length-delimited field
    end: int  # the end of a length-delimited field, or the offset after the varint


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
            _check_header(_inflate(self._map[header.data : header.end]))
            self._keys = np.array([_first_key(self._map[b.data : b.end]) for b in self._blobs], np.int64)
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

    def __enter__(self) -> PbfIndex:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Unmap the file."""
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

    def nodes_in_box(
        self, box_deg: tuple[float, float, float, float], tags_box_deg: tuple[float, float, float, float]
    ) -> Nodes:
        """Every node inside ``box_deg`` (min lon, min lat, max lon, max lat, edges included),
        with the tags of those inside ``tags_box_deg``.

        Decodes every node blob, and keeps a sketch of the ids each holds: a later
        :meth:`nodes_with_ids` skips the blobs that cannot hold an id (a way of a cut extract
        lists nodes the file lacks).
        """
        keep, tagged = _in_box(box_deg), _in_box(tags_box_deg)

        def inside(ids: np.ndarray, lon: np.ndarray, lat: np.ndarray) -> Selection:
            return Selection(keep(lon, lat), tagged(lon, lat))

        indices = range(self._first_starting_with("way"))
        nodes, sketches = self._nodes(indices, inside, sketch=True)
        self._sketches.update(zip(indices, sketches, strict=True))
        return nodes

    def nodes_with_ids(self, ids: Collection[int]) -> Nodes:
        """The nodes with these ids that the file holds, with their tags."""
        wanted = np.unique(np.fromiter(ids, np.int64, len(ids)))
        blobs = self._blob_of("node", wanted)
        for i in np.unique(blobs).tolist():
            if i in self._sketches:
                of_blob = np.flatnonzero(blobs == i)
                blobs[of_blob[~_may_hold(self._sketches[i], wanted[of_blob])]] = -1
        wanted = wanted[blobs >= 0]

        def listed(node_ids: np.ndarray, lon: np.ndarray, lat: np.ndarray) -> Selection:
            found = np.isin(node_ids, wanted, assume_unique=True)
            return Selection(found, found)

        return self._nodes(np.unique(blobs[blobs >= 0]).tolist(), listed, sketch=False)[0]

    def _nodes(
        self, indices: Sequence[int], select: NodeSelector, sketch: bool
    ) -> tuple[Nodes, list[np.ndarray]]:
        """The nodes ``select`` keeps of the blobs ``indices``, decoded on several threads, and
        (``sketch``) the sketch of the ids of each blob."""

        def decode(i: int) -> tuple[Nodes, list[tuple[int, int]], np.ndarray | None]:
            return _block_nodes(_inflate(self._map[self._blobs[i].data : self._blobs[i].end]), select, sketch)

        try:
            with ThreadPoolExecutor(min(_WORKERS, max(len(indices), 1))) as pool:
                parts = list(pool.map(decode, indices))
        except _BROKEN as exc:
            raise UnsupportedPbfError(f"unreadable node block ({exc})") from None
        spans = [span for _, block_spans, _ in parts for span in block_spans]
        if any(b[0] <= a[1] for a, b in itertools.pairwise(spans)):
            raise UnsupportedPbfError("nodes not sorted by id")
        sketches = [s for _, _, s in parts if s is not None]
        return Nodes.concat([nodes for nodes, _, _ in parts]), sketches


def _in_box(box_deg: tuple[float, float, float, float]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Which of the locations (osmium's 1e-7 degrees) lie inside ``box_deg``, edges included."""
    x0, y0, x1, y1 = (round(v * _FIXED_PER_DEG) for v in box_deg)

    def inside(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        return (lon >= x0) & (lon <= x1) & (lat >= y0) & (lat <= y1)

    return inside


def _hashes(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two bit positions in a sketch per id (multiplicative hashing)."""
    h = ids.astype(np.uint64) * _HASH_MULTIPLIER
    return (h >> np.uint64(48)).astype(np.intp), ((h >> np.uint64(32)) & np.uint64(0xFFFF)).astype(np.intp)


def _sketch(ids: np.ndarray) -> np.ndarray:
    """A Bloom filter of ``ids`` (:data:`_SKETCH_BITS` bits, packed)."""
    bits = np.zeros(_SKETCH_BITS, bool)
    for positions in _hashes(ids):
        bits[positions] = True
    return np.packbits(bits)


def _may_hold(sketch: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Whether each id may be among those sketched (``False``: surely not)."""
    bits = np.unpackbits(sketch).view(bool)
    first, second = _hashes(ids)
    return bits[first] & bits[second]


def _key(rank: int, object_id: int | np.ndarray) -> int | np.ndarray:
    """One integer that orders objects by type, then id."""
    return (rank << _RANK_SHIFT) + object_id


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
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


def _blob_payload(blob: bytes) -> tuple[bool, bytes]:
    """(compressed?, bytes) of a Blob message: raw data or zlib data."""
    for f in _fields(blob):
        if f.number in (1, 3):
            return f.number == 3, blob[f.value : f.end]
    raise UnsupportedPbfError("blob compressed otherwise than with zlib")


def _inflate(blob: bytes) -> bytes:
    """The content of a Blob message."""
    compressed, payload = _blob_payload(blob)
    return zlib.decompress(payload) if compressed else payload


def _check_header(block: bytes) -> None:
    """Refuse files that need features this reader does not handle."""
    for f in _fields(block):
        value = block[f.value : f.end]
        if (f.number == 4 and value not in _KNOWN_FEATURES) or (
            f.number == 5 and value == _LOCATIONS_ON_WAYS
        ):
            raise UnsupportedPbfError(f"feature {value.decode(errors='replace')}")


class _Prefix:
    """The content of a Blob message, inflated only as far as it is read."""

    def __init__(self, blob: bytes) -> None:
        compressed, self._payload = _blob_payload(blob)
        self._inflater = zlib.decompressobj() if compressed else None
        self.data = b"" if compressed else self._payload

    def upto(self, size: int) -> bytes:
        """At least ``size`` bytes of content (fewer at its end)."""
        while self._inflater is not None and len(self.data) < size and self._payload:
            self.data += self._inflater.decompress(self._payload, size - len(self.data))
            self._payload = self._inflater.unconsumed_tail
        return self.data


def _first_key(blob: bytes) -> int:
    """Key (:func:`_key`) of the first object of a PrimitiveBlock, inflating no further than it."""
    prefix = _Prefix(blob)
    pos = 0
    while True:
        data = prefix.upto(pos + _PROBE_BYTES)
        key, pos = _varint(data, pos)
        if key & 7 == 0:
            _, pos = _varint(data, pos)
            continue
        length, pos = _varint(data, pos)
        if key >> 3 == 2:  # the first PrimitiveGroup
            return _group_first_key(prefix.upto(pos + _PROBE_BYTES), pos)
        pos += length


def _group_first_key(data: bytes, pos: int) -> int:
    """Key (:func:`_key`) of the first object of the PrimitiveGroup at ``pos``.

    Every element opens with its id (field 1): a Node's as a zigzag varint, a Way's or a
    Relation's as a plain one; DenseNodes open with the packed id deltas, the first being the id.
    """
    key, pos = _varint(data, pos)
    group = key >> 3
    if group not in _GROUP_RANK:
        raise UnsupportedPbfError("changesets")
    _, pos = _varint(data, pos)
    element_key, pos = _varint(data, pos)
    if element_key != (0x0A if group == 2 else 0x08):
        raise UnsupportedPbfError("element without a leading id")
    if group == 2:
        _, pos = _varint(data, pos)  # length of the packed ids
    value, _ = _varint(data, pos)
    object_id = _zigzag(value) if group in (1, 2) else _signed(value)
    return int(_key(_GROUP_RANK[group], object_id))


def _zigzag(value: int) -> int:
    return (value >> 1) ^ -(value & 1)


def _signed(value: int) -> int:
    """A varint read as int64 (two's complement)."""
    return value - (1 << 64) if value >= 1 << 63 else value


def _uvarints(buf: np.ndarray) -> np.ndarray:
    """The unsigned varints packed in ``buf`` (uint8), as uint64."""
    if buf.size and buf[-1] >= 0x80:
        raise ValueError("truncated packed varints")
    last = buf < 0x80
    if last.all():
        return buf.astype(np.uint64)
    ends = np.flatnonzero(last)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    lengths = ends - starts + 1
    low = (buf & 0x7F).astype(np.uint64)
    values = low[starts]
    for k in range(1, int(lengths.max())):
        longer = np.flatnonzero(lengths > k)
        values[longer] |= low[starts[longer] + k] << np.uint64(7 * k)
    return values


def _delta_sums(buf: np.ndarray) -> np.ndarray:
    """Zigzag-coded deltas packed in ``buf`` (uint8), summed up: the values (int64)."""
    v = _uvarints(buf)
    return np.cumsum((v >> np.uint64(1)).view(np.int64) ^ -(v & np.uint64(1)).view(np.int64))


@dataclass(frozen=True, slots=True)
class _DenseGroup:
    """The DenseNodes of one PrimitiveBlock, as spans of its inflated bytes."""

    block: bytes
    fields: dict[int, _Field]  # 1 ids, 8 lat, 9 lon, 10 keys_vals
    strings: _Field | None
    granularity: int
    lat_offset: int
    lon_offset: int

    def span(self, number: int) -> np.ndarray:
        f = self.fields[number]
        return np.frombuffer(self.block, np.uint8, f.end - f.value, f.value)

    def fixed(self, raw: np.ndarray, offset: int) -> np.ndarray:
        """PBF coordinates (units of ``granularity`` nanodegrees) → osmium's 1e-7 degrees,
        divided truncating towards zero as libosmium does."""
        if self.granularity == _NANODEG_PER_FIXED and offset == 0:
            return raw
        nanodeg = raw * self.granularity + offset
        return np.sign(nanodeg) * (np.abs(nanodeg) // _NANODEG_PER_FIXED)

    def tags(self, rows: np.ndarray, ids: np.ndarray) -> dict[int, dict[str, str]]:
        """id → tags of the nodes ``rows`` (indices into this group) that have tags.

        keys_vals lists, node after node, its (key, value) string indices and then a 0. A varint
        0 is the byte 0 and no other varint holds that byte last, so the nodes are told apart
        without decoding the list; only the pairs of ``rows`` are decoded.
        """
        if 10 not in self.fields or self.strings is None:
            return {}
        kv = self.span(10)
        ends = np.flatnonzero(kv == 0)
        if ends.size != ids.size:
            raise ValueError("keys_vals does not list every node")
        starts = np.concatenate(([0], ends[:-1] + 1))
        tagged = rows[ends[rows] > starts[rows]]
        if not tagged.size:
            return {}
        table = [
            self.block[f.value : f.end] for f in _fields(self.block, self.strings.value, self.strings.end)
        ]
        out = {}
        for i in tagged.tolist():
            pairs = _uvarints(kv[starts[i] : ends[i]]).tolist()
            out[int(ids[i])] = {
                table[k].decode(): table[v].decode() for k, v in zip(pairs[::2], pairs[1::2], strict=True)
            }
        return out


def _dense_groups(block: bytes) -> list[_DenseGroup]:
    """The DenseNodes groups of an inflated PrimitiveBlock (ways and relations are skipped)."""
    granularity, lat_offset, lon_offset = 100, 0, 0
    strings: _Field | None = None
    dense: list[dict[int, _Field]] = []
    for f in _fields(block):
        if f.number == 1:
            strings = f
        elif f.number == 2:
            for g in _fields(block, f.value, f.end):
                if g.number == 1:
                    raise UnsupportedPbfError("nodes not dense")
                if g.number == 2:
                    dense.append({d.number: d for d in _fields(block, g.value, g.end)})
        elif f.number == 17:
            granularity = f.value
        elif f.number == 19:
            lat_offset = _signed(f.value)
        elif f.number == 20:
            lon_offset = _signed(f.value)
    return [_DenseGroup(block, d, strings, granularity, lat_offset, lon_offset) for d in dense if 1 in d]


def _block_nodes(
    block: bytes, select: NodeSelector, sketch: bool
) -> tuple[Nodes, list[tuple[int, int]], np.ndarray | None]:
    """The nodes ``select`` keeps of an inflated PrimitiveBlock, (first id, last id) of each
    group, and (``sketch``) the sketch of all its node ids."""
    parts, spans, all_ids = [], [], []
    for group in _dense_groups(block):
        ids = _delta_sums(group.span(1))
        if np.any(ids[1:] <= ids[:-1]):
            raise UnsupportedPbfError("nodes not sorted by id")
        lat = group.fixed(_delta_sums(group.span(8)), group.lat_offset)
        lon = group.fixed(_delta_sums(group.span(9)), group.lon_offset)
        if not ids.size == lat.size == lon.size:
            raise ValueError("dense node arrays of different lengths")
        selection = select(ids, lon, lat)
        keep = np.flatnonzero(selection.keep)
        with_tags = np.flatnonzero(selection.keep & selection.with_tags)
        tags = group.tags(with_tags, ids) if with_tags.size else {}
        parts.append(Nodes(ids[keep], lon[keep] / _FIXED_PER_DEG, lat[keep] / _FIXED_PER_DEG, tags))
        spans.append((int(ids[0]), int(ids[-1])))
        all_ids.append(ids)
    sketched = _sketch(np.concatenate([np.empty(0, np.int64), *all_ids])) if sketch else None
    return Nodes.concat(parts), spans, sketched
