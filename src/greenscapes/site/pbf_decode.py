"""numba kernels that decode the PrimitiveBlocks of an OSM PBF file straight from their bytes.

A block is a protobuf message (https://protobuf.dev/programming-guides/encoding/): fields of a key
varint ``number << 3 | wire type``, then a varint (wire type 0), a length varint and that many
bytes (2), or 8 or 4 fixed bytes (1, 5). Varints hold 7 bits a byte, low bits first, the high bit
set on every byte but the last. The PBF format (https://wiki.openstreetmap.org/wiki/PBF_Format)
packs its arrays (ids, coordinates, references, string indices) as such varints one after another;
ids, coordinates and references are sint64: zigzag-coded (0, -1, 1, -2 → 0, 1, 2, 3) and
delta-coded (each the difference to the one before).

A city block holds 8000 objects; NumPy needs several passes and temporaries per array to decode
them, Python objects cost a microsecond each. Each kernel here walks the bytes once, decodes and
tests every object in the same loop, and returns only what it keeps (about 1 ns per byte: 0.07 ms
for the 8000 nodes of a block, 0.4 ms for its 8000 ways, a quarter and a half of inflating it). The
kernels release the GIL (``nogil``), so that blocks are decoded on several threads, and check every
offset against the end of its field: a broken block raises ``ValueError`` instead of reading past
its bytes. The small helpers are inlined into the loops (``inline="always"``): called, each varint
costs a call and an error check, and the loops run 3 times slower.

Ids are looked up in an *id table* (:func:`id_bits`): the sorted ids and a bitmap of one hash of
each, so that most ids absent from the table are told in a few nanoseconds, before a bisection.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Multiplier of the multiplicative hash of an id (2^64 / golden ratio).
_HASH_MULTIPLIER = np.uint64(0x9E3779B97F4A7C15)
#: Bits per id of an id table's bitmap (at least): about 1/64 of the absent ids pass the bitmap.
_TABLE_BITS_PER_ID = 64
#: Bytes of the sketch of the node ids of one block (a Bloom filter with two hashes): 8 KiB, about
#: one byte per node, 5 % false positives for the 8000 nodes of a block.
SKETCH_BYTES = 1 << 13
_SKETCH_SHIFT = 48  # 64 - log2(8 * SKETCH_BYTES): the high hash bits give the first position
_LOW_63 = 0x7FFF_FFFF_FFFF_FFFF
_WIRE_VARINT, _WIRE_FIXED64, _WIRE_BYTES, _WIRE_FIXED32 = 0, 1, 2, 5
#: Field numbers (PrimitiveGroup: ways, relations; Way and Relation: their arrays; StringTable).
_WAY, _RELATION = 3, 4
_ID, _KEYS, _VALS = 1, 2, 3
_REFS, _ROLES, _MEMIDS, _TYPES = 8, 8, 9, 10
_STRING = 1
_DENSE_IDS, _DENSE_LATS, _DENSE_LONS, _DENSE_KEYS_VALS = 1, 8, 9, 10
#: Relation member types (MemberType) that id tables are given for.
_NODE_MEMBER, _WAY_MEMBER = 0, 1


@njit(cache=True, nogil=True, inline="always")
def _varint(buf: np.ndarray, pos: int, end: int) -> tuple[int, int]:  # pragma: no cover - numba
    """The varint at ``pos`` (as int64: a uint64 wraps to its two's complement) and the offset
    after it. One byte (most keys, lengths and deltas) is the first test."""
    if pos < end and buf[pos] < 0x80:
        return int(buf[pos]), pos + 1
    value = 0
    shift = 0
    while pos < end and shift <= 63:
        byte = int(buf[pos])
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7
    raise ValueError("truncated or overlong varint")


@njit(cache=True, nogil=True, inline="always")
def _zigzag(value: int) -> int:  # pragma: no cover - numba
    """sint64 from its zigzag code (the shift is a logical one)."""
    return ((value >> 1) & _LOW_63) ^ -(value & 1)


@njit(cache=True, nogil=True, inline="always")
def _field(buf: np.ndarray, pos: int, end: int) -> tuple[int, int, int, int]:  # pragma: no cover - numba
    """The field at ``pos`` of a message ending at ``end``: (number, value, value end, next offset).

    ``value`` is the varint of a wire type 0 field (its value end is -1), the start of a
    length-delimited one; fixed-width fields are skipped (value 0).
    """
    key, pos = _varint(buf, pos, end)
    wire = key & 7
    if wire == _WIRE_VARINT:
        value, pos = _varint(buf, pos, end)
        return key >> 3, value, -1, pos
    if wire == _WIRE_BYTES:
        length, pos = _varint(buf, pos, end)
        if length < 0 or pos + length > end:
            raise ValueError("field past the end of its message")
        return key >> 3, pos, pos + length, pos + length
    width = 8 if wire == _WIRE_FIXED64 else 4
    if wire not in (_WIRE_FIXED64, _WIRE_FIXED32) or pos + width > end:
        raise ValueError("unknown wire type or field past the end of its message")
    return key >> 3, 0, -1, pos + width


@njit(cache=True, nogil=True, inline="always")
def _packed_span(value: int, value_end: int) -> tuple[int, int]:  # pragma: no cover - numba
    """[start, end) of a packed repeated field from :func:`_field`. Protobuf also allows one
    varint field per element (unpacked), which no PBF writer uses: refused, not misread."""
    if value_end < 0:
        raise ValueError("a repeated field not packed")
    return value, value_end


@njit(cache=True, nogil=True, inline="always")
def _id(value: int, value_end: int) -> int:  # pragma: no cover - numba
    """An element's id from :func:`_field`: a varint."""
    if value_end >= 0:
        raise ValueError("an id not a varint")
    return value


@njit(cache=True, nogil=True, inline="always")
def _packed(buf: np.ndarray, start: int, end: int, deltas: bool) -> np.ndarray:  # pragma: no cover
    """The varints packed in ``buf[start:end]``; ``deltas``: zigzag deltas, summed up."""
    out = np.empty(end - start, np.int64)
    count = 0
    total = 0
    pos = start
    while pos < end:
        value, pos = _varint(buf, pos, end)
        if deltas:
            total += _zigzag(value)
            value = total
        out[count] = value
        count += 1
    return out[:count]


@njit(cache=True, nogil=True, inline="always")
def _hash(object_id: int) -> int:  # pragma: no cover - numba
    """A multiplicative hash of an id; its high bits are the well-mixed ones (int64 bits: numba
    indexes and shifts int64 several times faster than uint64)."""
    return int(np.int64(np.uint64(object_id) * _HASH_MULTIPLIER))


@njit(cache=True, nogil=True, inline="always")
def _high_bits(h: int, shift: int) -> int:  # pragma: no cover - numba
    """``h >> shift`` as a logical shift (0 < shift < 64)."""
    return (h >> shift) & ((1 << (64 - shift)) - 1)


@njit(cache=True, nogil=True, inline="always")
def _table_shift(bits: np.ndarray) -> int:  # pragma: no cover - numba
    """Right shift of a hash that leaves a bit position of the bitmap ``bits`` (2^k int64 words)."""
    log2_size = 6
    while 1 << log2_size < bits.size * 64:
        log2_size += 1
    return 64 - log2_size


@njit(cache=True, nogil=True)
def id_bits(ids: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """The bitmap of an id table of ``ids`` (sorted, unique int64): 2^k int64 words."""
    words = 1
    while words * 64 < ids.size * _TABLE_BITS_PER_ID:
        words *= 2
    bits = np.zeros(words, np.int64)
    shift = _table_shift(bits)
    for object_id in ids:
        at = _high_bits(_hash(object_id), shift)
        bits[at >> 6] |= np.int64(1) << (at & 63)
    return bits


@njit(cache=True, nogil=True, inline="always")
def _has(bits: np.ndarray, shift: int, ids: np.ndarray, object_id: int) -> bool:  # pragma: no cover
    """Whether ``object_id`` is in the id table (``bits``, ``ids``); ``shift``: :func:`_table_shift`."""
    if ids.size == 0:
        return False
    at = _high_bits(_hash(object_id), shift)
    if (bits[at >> 6] >> (at & 63)) & 1 == 0:
        return False
    i = np.searchsorted(ids, object_id)
    return bool(i < ids.size and ids[i] == object_id)


@njit(cache=True, nogil=True, inline="always")
def _sketch_positions(object_id: int) -> tuple[int, int]:  # pragma: no cover - numba
    """Two bit positions in a sketch (:data:`SKETCH_BYTES`) of an id."""
    h = _hash(object_id)
    return _high_bits(h, _SKETCH_SHIFT), _high_bits(h, 32) & 0xFFFF


@njit(cache=True, nogil=True)
def may_hold(sketch: np.ndarray, ids: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """Whether each of ``ids`` may be among those of the block ``sketch`` was made of (``False``:
    surely not)."""
    out = np.empty(ids.size, np.bool_)
    for i, object_id in enumerate(ids):
        first, second = _sketch_positions(object_id)
        out[i] = (sketch[first >> 3] >> (first & 7)) & (sketch[second >> 3] >> (second & 7)) & 1 == 1
    return out


@njit(cache=True, nogil=True, inline="always")
def _fixed(raw: int, granularity: int, offset: int) -> int:  # pragma: no cover - numba
    """A PBF coordinate (units of ``granularity`` nanodegrees from ``offset``) in osmium's 1e-7
    degrees, divided truncating towards zero as libosmium does."""
    nanodeg = raw * granularity + offset
    return nanodeg // 100 if nanodeg >= 0 else -(-nanodeg // 100)


@njit(cache=True, nogil=True)
def _dense_spans(
    buf: np.ndarray, start: int, end: int
) -> tuple[int, int, int, int, int, int, int, int]:  # pragma: no cover
    """[start, end) of the packed ids, lats, lons and keys_vals of the DenseNodes message
    ``buf[start:end]`` (empty if missing). Not inlined: inlined, it slows the loop of
    :func:`dense_nodes` by half."""
    ids_pos = ids_end = lat_pos = lat_end = lon_pos = lon_end = kv_pos = kv_end = 0
    pos = start
    while pos < end:
        number, value, value_end, pos = _field(buf, pos, end)
        if number == _DENSE_IDS:
            ids_pos, ids_end = _packed_span(value, value_end)
        elif number == _DENSE_LATS:
            lat_pos, lat_end = _packed_span(value, value_end)
        elif number == _DENSE_LONS:
            lon_pos, lon_end = _packed_span(value, value_end)
        elif number == _DENSE_KEYS_VALS:
            kv_pos, kv_end = _packed_span(value, value_end)
    return ids_pos, ids_end, lat_pos, lat_end, lon_pos, lon_end, kv_pos, kv_end


@njit(cache=True, nogil=True)
def dense_nodes(
    buf: np.ndarray,
    start: int,
    end: int,
    scale: np.ndarray,
    boxes: np.ndarray,
    listed: np.ndarray,
    sketch: np.ndarray,
) -> tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int, int, int, int
]:  # pragma: no cover - numba
    """The nodes of the DenseNodes message ``buf[start:end]`` that lie in a box or are listed.

    Parameters
    ----------
    buf
        The inflated PrimitiveBlock (uint8).
    start, end
        The DenseNodes message in ``buf``.
    scale
        granularity [nanodegrees], lat_offset and lon_offset [nanodegrees] of the block.
    boxes
        The box whose nodes are kept and the box whose nodes' tags are wanted, each (min lon,
        min lat, max lon, max lat) in 1e-7 degrees, edges included (int64, 2 × 4).
    listed
        Ids (sorted) kept, with their tags, wherever they lie.
    sketch
        :data:`SKETCH_BYTES` bytes in which the ids of all the group's nodes are marked, or none.

    Returns
    -------
    rows, ids, lon, lat, tagged, count, first, last, keys_vals_start, keys_vals_end
        Of the kept nodes: their indices in the group, ids, locations (1e-7 degrees) and whether
        their tags are wanted; then the number of nodes in the group, its first and last id and
        the span of its keys_vals (for :func:`dense_tags`).

    Raises
    ------
    ValueError
        The arrays are broken or of different lengths, or the ids not increasing.
    """
    ids_pos, ids_end, lat_pos, lat_end, lon_pos, lon_end, kv_pos, kv_end = _dense_spans(buf, start, end)
    granularity, lat_offset, lon_offset = scale[0], scale[1], scale[2]
    x0, y0, x1, y1 = boxes[0, 0], boxes[0, 1], boxes[0, 2], boxes[0, 3]  # scalars: a row view per
    tx0, ty0, tx1, ty1 = boxes[1, 0], boxes[1, 1], boxes[1, 2], boxes[1, 3]  # node costs 4x the loop
    size = ids_end - ids_pos
    rows, ids = np.empty(size, np.int64), np.empty(size, np.int64)
    lons, lats, tagged = np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size, np.bool_)
    node_id = lat_raw = lon_raw = 0
    first = count = kept = 0
    while ids_pos < ids_end:
        delta, ids_pos = _varint(buf, ids_pos, ids_end)
        delta = _zigzag(delta)
        if count and delta <= 0:
            raise ValueError("nodes not sorted by id")
        node_id += delta
        first = node_id if count == 0 else first
        value, lat_pos = _varint(buf, lat_pos, lat_end)
        lat_raw += _zigzag(value)
        value, lon_pos = _varint(buf, lon_pos, lon_end)
        lon_raw += _zigzag(value)
        lon = _fixed(lon_raw, granularity, lon_offset)
        lat = _fixed(lat_raw, granularity, lat_offset)
        at = np.searchsorted(listed, node_id) if listed.size else 0
        is_listed = at < listed.size and listed[at] == node_id
        if is_listed or (x0 <= lon <= x1 and y0 <= lat <= y1):
            rows[kept], ids[kept], lons[kept], lats[kept] = count, node_id, lon, lat
            tagged[kept] = is_listed or (tx0 <= lon <= tx1 and ty0 <= lat <= ty1)
            kept += 1
        if sketch.size:
            a, b = _sketch_positions(node_id)
            sketch[a >> 3] |= np.uint8(1 << (a & 7))
            sketch[b >> 3] |= np.uint8(1 << (b & 7))
        count += 1
    if lat_pos != lat_end or lon_pos != lon_end:
        raise ValueError("dense node arrays of different lengths")
    return (
        rows[:kept],
        ids[:kept],
        lons[:kept],
        lats[:kept],
        tagged[:kept],
        count,
        first,
        node_id,
        kv_pos,
        kv_end,
    )


@njit(cache=True, nogil=True)
def dense_tags(
    buf: np.ndarray, start: int, end: int, rows: np.ndarray, count: int
) -> np.ndarray:  # pragma: no cover
    """(row, key, value) string indices of the tags of the nodes ``rows`` (sorted indices into a
    DenseNodes group of ``count`` nodes) from its keys_vals ``buf[start:end]``.

    keys_vals lists, node after node, its (key, value) string indices and then a 0.

    Raises
    ------
    ValueError
        keys_vals does not list every node of the group.
    """
    out = np.empty((max(end - start, 1) // 2, 3), np.int64)
    found = node = wanted = 0
    pos = start
    while pos < end:
        key, pos = _varint(buf, pos, end)
        if key == 0:
            node += 1
            continue
        value, pos = _varint(buf, pos, end)
        while wanted < rows.size and rows[wanted] < node:
            wanted += 1
        if wanted < rows.size and rows[wanted] == node:
            out[found, 0], out[found, 1], out[found, 2] = node, key, value
            found += 1
    if node != count:
        raise ValueError("keys_vals does not list every node")
    return out[:found]


@njit(cache=True, nogil=True)
def string_spans(buf: np.ndarray, start: int, end: int) -> np.ndarray:  # pragma: no cover - numba
    """[start, end) in ``buf`` of each string of the StringTable ``buf[start:end]`` (n × 2)."""
    out = np.empty((end - start, 2), np.int64)
    count = 0
    pos = start
    while pos < end:
        number, value, value_end, pos = _field(buf, pos, end)
        if number == _STRING and value_end >= 0:
            out[count, 0], out[count, 1] = value, value_end
            count += 1
    return out[:count]


@njit(cache=True, nogil=True, inline="always")
def _any_ref_in(
    buf: np.ndarray, start: int, end: int, bits: np.ndarray, shift: int, ids: np.ndarray
) -> bool:  # pragma: no cover - numba
    """Whether any of the delta-coded ids packed in ``buf[start:end]`` is in the id table
    (``bits``, ``ids``; ``shift``: :func:`_table_shift`)."""
    if ids.size == 0:
        return False
    ref = 0
    pos = start
    while pos < end:
        value, pos = _varint(buf, pos, end)
        ref += _zigzag(value)
        if _has(bits, shift, ids, ref):
            return True
    return False


@njit(cache=True, nogil=True, inline="always")
def _any_member_in(
    buf: np.ndarray,
    members: tuple[int, int, int, int],
    nodes: tuple[np.ndarray, int, np.ndarray],
    ways: tuple[np.ndarray, int, np.ndarray],
) -> bool:  # pragma: no cover - numba
    """Whether a relation's members (``members``: the spans in ``buf`` of their packed ids and
    types) name a node of the table ``nodes`` or a way of the table ``ways`` (each (bitmap,
    shift, ids))."""
    ref = 0
    pos, ids_end, type_pos, types_end = members
    while pos < ids_end:
        value, pos = _varint(buf, pos, ids_end)
        ref += _zigzag(value)
        kind, type_pos = _varint(buf, type_pos, types_end)
        if (kind == _NODE_MEMBER and _has(nodes[0], nodes[1], nodes[2], ref)) or (
            kind == _WAY_MEMBER and _has(ways[0], ways[1], ways[2], ref)
        ):
            return True
    return False


@njit(cache=True, nogil=True, inline="always")
def _element(buf: np.ndarray, pos: int, end: int, number: int) -> tuple[int, int]:  # pragma: no cover
    """(start, end) of the element at ``pos`` of a PrimitiveGroup of elements of field ``number``."""
    field_number, start, stop, _ = _field(buf, pos, end)
    if field_number != number or stop < 0:
        raise ValueError("a group mixing ways, relations or others")
    return start, stop


@njit(cache=True, nogil=True)
def select_ways(
    buf: np.ndarray,
    start: int,
    end: int,
    by_id: tuple[np.ndarray, np.ndarray],
    by_ref: tuple[np.ndarray, np.ndarray],
    out: np.ndarray,
) -> tuple[int, int, int]:  # pragma: no cover - numba
    """The ways of the PrimitiveGroup ``buf[start:end]`` whose id is in the id table ``by_id`` or
    one of whose nodes is in ``by_ref`` (each (bitmap, ids), :func:`id_bits`).

    ``out`` (n × 2) receives [start, end) of the Way messages kept, as many as it holds: the
    caller passes a larger one again if they did not fit. (An array grown inside the loop would
    be reference-counted on every element, and halve the speed.)

    Returns
    -------
    kept, first, last
        The number of ways kept; the first and last way id of the group.

    Raises
    ------
    ValueError
        The group is broken, holds other elements than ways or its ids do not increase.
    """
    id_bits_, id_ids = by_id
    ref_bits, ref_ids = by_ref
    id_shift, ref_shift = _table_shift(id_bits_), _table_shift(ref_bits)
    kept = count = first = last = 0
    pos = start
    while pos < end:
        way_start, pos = _element(buf, pos, end, _WAY)
        way_id = refs_start = refs_end = 0
        at = way_start
        while at < pos:
            number, value, value_end, at = _field(buf, at, pos)
            if number == _ID:
                way_id = _id(value, value_end)
            elif number == _REFS:
                refs_start, refs_end = _packed_span(value, value_end)
        if count and way_id <= last:
            raise ValueError("ways not sorted by id")
        first = way_id if count == 0 else first
        last = way_id
        count += 1
        if _has(id_bits_, id_shift, id_ids, way_id) or _any_ref_in(
            buf, refs_start, refs_end, ref_bits, ref_shift, ref_ids
        ):
            if kept < out.shape[0]:
                out[kept, 0], out[kept, 1] = way_start, pos
            kept += 1
    return kept, first, last


@njit(cache=True, nogil=True)
def select_relations(
    buf: np.ndarray,
    start: int,
    end: int,
    by_id: tuple[np.ndarray, np.ndarray],
    nodes: tuple[np.ndarray, np.ndarray],
    ways: tuple[np.ndarray, np.ndarray],
    out: np.ndarray,
) -> tuple[int, int, int]:  # pragma: no cover - numba
    """The relations of the PrimitiveGroup ``buf[start:end]`` whose id is in the id table
    ``by_id``, or with a node member in ``nodes`` or a way member in ``ways``.

    Returns and raises as :func:`select_ways` does, for Relation messages.
    """
    id_bits_, id_ids = by_id
    id_shift = _table_shift(id_bits_)
    node_table = (nodes[0], _table_shift(nodes[0]), nodes[1])
    way_table = (ways[0], _table_shift(ways[0]), ways[1])
    kept = count = first = last = 0
    pos = start
    while pos < end:
        rel_start, pos = _element(buf, pos, end, _RELATION)
        rel_id = memids_start = memids_end = types_start = types_end = 0
        at = rel_start
        while at < pos:
            number, value, value_end, at = _field(buf, at, pos)
            if number == _ID:
                rel_id = _id(value, value_end)
            elif number == _MEMIDS:
                memids_start, memids_end = _packed_span(value, value_end)
            elif number == _TYPES:
                types_start, types_end = _packed_span(value, value_end)
        if count and rel_id <= last:
            raise ValueError("relations not sorted by id")
        first = rel_id if count == 0 else first
        last = rel_id
        count += 1
        members = (memids_start, memids_end, types_start, types_end)
        if _has(id_bits_, id_shift, id_ids, rel_id) or _any_member_in(buf, members, node_table, way_table):
            if kept < out.shape[0]:
                out[kept, 0], out[kept, 1] = rel_start, pos
            kept += 1
    return kept, first, last


@njit(cache=True, nogil=True)
def way_fields(
    buf: np.ndarray, start: int, end: int
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """(id, key string indices, value string indices, node ids) of the Way message
    ``buf[start:end]``."""
    empty = np.empty(0, np.int64)
    way_id, keys, vals, refs = 0, empty, empty, empty
    pos = start
    while pos < end:
        number, value, value_end, pos = _field(buf, pos, end)
        if number == _ID:
            way_id = _id(value, value_end)
        elif number in (_KEYS, _VALS, _REFS):
            array_start, array_end = _packed_span(value, value_end)
            array = _packed(buf, array_start, array_end, number == _REFS)
            if number == _KEYS:
                keys = array
            elif number == _VALS:
                vals = array
            else:
                refs = array
    return way_id, keys, vals, refs


@njit(cache=True, nogil=True)
def relation_fields(
    buf: np.ndarray, start: int, end: int
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """(id, key and value string indices, member role string indices, member ids, member types)
    of the Relation message ``buf[start:end]``."""
    empty = np.empty(0, np.int64)
    rel_id, keys, vals, roles, memids, types = 0, empty, empty, empty, empty, empty
    pos = start
    while pos < end:
        number, value, value_end, pos = _field(buf, pos, end)
        if number == _ID:
            rel_id = _id(value, value_end)
        elif number in (_KEYS, _VALS, _ROLES, _MEMIDS, _TYPES):
            array_start, array_end = _packed_span(value, value_end)
            array = _packed(buf, array_start, array_end, number == _MEMIDS)
            if number == _KEYS:
                keys = array
            elif number == _VALS:
                vals = array
            elif number == _ROLES:
                roles = array
            elif number == _MEMIDS:
                memids = array
            else:
                types = array
    return rel_id, keys, vals, roles, memids, types
