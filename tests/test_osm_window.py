"""The lot-aware read of a PBF file gives what the full read gives, inside the site box."""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import osmium
import pytest
import shapely

from greenscapes.config import SiteConfig
from greenscapes.errors import InputError
from greenscapes.site import pbf as pbf_module
from greenscapes.site.features import Feature, ReadResult
from greenscapes.site.lot import LotSpec
from greenscapes.site.pbf import PbfIndex, Relation, Way
from greenscapes.site.read import read_features, read_site_features
from greenscapes.site.site import Site, build_site
from tests.paths import HELSINKI, OSM_DIR

MONACO = OSM_DIR / "monaco.osm.pbf"
LONDON = OSM_DIR / "london_moorgate.osm.pbf"
LOTS = [
    (HELSINKI, "way/28238099"),  # Vanha kirkkopuisto
    (HELSINKI, "relation/6627217"),  # Kaisaniemen puisto, a multipolygon
    (HELSINKI, "name=vanha KIRKKOpuisto"),  # a tag, matched case-insensitively
    (MONACO, None),  # the largest leisure=park: Parc paysager de Fontvieille
    (LONDON, "way/23105395"),  # Finsbury Circus Gardens, in an extract cut at its box
]
CONFIG = SiteConfig()
TOLERANCE_DEG = 1e-9


@pytest.fixture(scope="module")
def full_reads() -> dict[Path, ReadResult]:
    return {path: read_features(path) for path in {p for p, _ in LOTS}}


def _in_box(read: ReadResult, site: Site) -> dict[tuple[str, str], Feature]:
    """(ref, kind) → feature, of the features reaching into the site box."""
    box = shapely.box(*site.bounds_m)
    return {(f.ref, f.kind): f for f in read.features if site.frame.to_local(f.geometry).intersects(box)}


def _site_content(site: Site) -> tuple:
    regions = [(r.ref, r.cls, r.geometry.wkb, r.width_m, r.height_m) for r in site.regions]
    return site.lot_id, site.lot.wkb, site.bounds_m, regions, site.trees


@pytest.mark.parametrize(("path", "lot"), LOTS, ids=lambda v: v.name if isinstance(v, Path) else str(v))
def test_window_read_equals_the_full_read_in_the_site_box(
    path: Path, lot: str | None, full_reads: dict[Path, ReadResult]
) -> None:
    spec = LotSpec.parse(lot)
    full = full_reads[path]
    window = read_site_features(path, spec, CONFIG.margin_m)
    site = build_site(full, spec, CONFIG)
    expected, got = _in_box(full, site), _in_box(window, site)
    assert got.keys() == expected.keys()
    for key, feature in expected.items():
        assert got[key].tags == feature.tags, key
        assert shapely.equals_exact(got[key].geometry, feature.geometry, TOLERANCE_DEG), key
    assert len(window.features) < len(full.features)
    assert _site_content(build_site(window, spec, CONFIG)) == _site_content(site)
    for reason, count in window.warnings.items():
        assert count <= full.warnings[reason]


def test_a_read_pickles_to_the_same_features_and_warnings(full_reads: dict[Path, ReadResult]) -> None:
    """A batch sends each lot's window of features to a worker as one WKB array: the copy has the
    same refs, kinds, tags and warnings, the same geometry types and the same doubles (WKB bytes);
    an empty read pickles too."""
    import pickle

    types = set()
    for read in full_reads.values():
        copy = pickle.loads(pickle.dumps(read))
        assert copy.path == read.path and copy.warnings == read.warnings
        assert len(copy.features) == len(read.features) > 100
        types |= {f.geometry.geom_type for f in copy.features}
        for got, expected in zip(copy.features, read.features, strict=True):
            assert (got.ref, got.kind, got.tags) == (expected.ref, expected.kind, expected.tags)
            assert got.geometry.wkb == expected.geometry.wkb
    assert {"Point", "LineString", "MultiPolygon"} <= types
    empty = ReadResult(Path("x.osm"), ())
    assert pickle.loads(pickle.dumps(empty)) == empty


@pytest.mark.parametrize(
    "lot", ["way/1", "relation/1", "node/25291537", "name=Nowhere Park", "leisure=nothing"]
)
def test_a_lot_matching_nothing_gives_the_same_error(lot: str, full_reads: dict[Path, ReadResult]) -> None:
    spec = LotSpec.parse(lot)
    with pytest.raises(InputError) as full_error:
        build_site(full_reads[HELSINKI], spec, CONFIG)
    with pytest.raises(InputError) as window_error:
        read_site_features(HELSINKI, spec, CONFIG.margin_m)
    assert str(window_error.value) == str(full_error.value)
    assert len(str(window_error.value).splitlines()) == 1


@dataclass(frozen=True, slots=True)
class _Node:
    id: int
    location: tuple[float, float]
    tags: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class _Way:
    id: int
    nodes: list[int]
    tags: dict[str, str]


@dataclass(frozen=True, slots=True)
class _Relation:
    id: int
    members: list[tuple[str, int, str]]
    tags: dict[str, str]


_Object = _Node | _Way | _Relation


def _copies(path: Path) -> Iterator[tuple[str, list[_Object]]]:
    """The objects of a small file, copied, per type, in file order."""
    by_type: dict[str, list[_Object]] = {"n": [], "w": [], "r": []}
    for obj in osmium.FileProcessor(str(path)):
        tags = dict(obj.tags)
        if isinstance(obj, osmium.osm.Node):
            by_type["n"].append(_Node(obj.id, (obj.location.lon, obj.location.lat), tags))
        elif isinstance(obj, osmium.osm.Way):
            by_type["w"].append(_Way(obj.id, [n.ref for n in obj.nodes], tags))
        elif isinstance(obj, osmium.osm.Relation):
            by_type["r"].append(_Relation(obj.id, [(m.type, m.ref, m.role) for m in obj.members], tags))
    yield from by_type.items()


def _far_objects(kind: str, count: int, taken: set[int]) -> Iterator[_Object]:
    """``count`` parks (a closed way of four nodes and a tree each) 20 km north of Helsinki, their
    ids spread over the ids of the extract so that its blocks mix both."""
    ids = (i for i in itertools.count(25_000_000, 9_973) if i not in taken)
    for k in range(count):
        lon, lat = 24.9 + 0.002 * (k % 100), 60.35 + 0.002 * (k // 100)
        corners = [(lon, lat), (lon + 0.001, lat), (lon + 0.001, lat + 0.0005), (lon, lat + 0.0005)]
        first = next(ids)
        if kind == "n":
            for j, xy in enumerate(corners):
                yield _Node(first + j, xy)
            yield _Node(first + 4, (lon, lat), {"natural": "tree", "genus": "Tilia"})
        elif kind == "w":
            yield _Way(first, [first + j for j in (0, 1, 2, 3, 0)], {"leisure": "park"})


def _merged(tmp_path: Path, count: int) -> Path:
    """The Helsinki extract with ``count`` far-away parks, ids interleaved, sorted."""
    out = tmp_path / "merged.osm.pbf"
    with osmium.SimpleWriter(str(out)) as writer:
        for kind, objects in _copies(HELSINKI):
            taken = {o.id for o in objects}
            for obj in heapq.merge(objects, _far_objects(kind, count, taken), key=lambda o: o.id):
                writer.add(obj)
    return out


def test_far_away_objects_change_nothing(tmp_path: Path) -> None:
    merged = _merged(tmp_path, 1000)
    spec = LotSpec.parse("relation/6627217")
    plain = read_site_features(HELSINKI, spec, CONFIG.margin_m)
    window = read_site_features(merged, spec, CONFIG.margin_m)
    assert {f.ref for f in window.features} == {f.ref for f in plain.features}
    assert window.warnings == plain.warnings
    assert _site_content(build_site(window, spec, CONFIG)) == _site_content(build_site(plain, spec, CONFIG))


def _reordered(tmp_path: Path, reverse: str) -> Path:
    """The London extract with the objects of the types in ``reverse`` written in reverse order."""
    out = tmp_path / f"reversed_{reverse}.osm.pbf"
    with osmium.SimpleWriter(str(out)) as writer:
        for kind, objects in _copies(LONDON):
            for obj in reversed(objects) if kind in reverse else objects:
                writer.add(obj)
    return out


def test_a_file_with_unsorted_nodes_is_read_whole(tmp_path: Path) -> None:
    path = _reordered(tmp_path, "n")
    spec = LotSpec.parse("way/23105395")
    window = read_site_features(path, spec, CONFIG.margin_m)
    assert [f.ref for f in window.features] == [f.ref for f in read_features(path).features]


def test_a_file_with_unsorted_ways_fails_as_the_full_read_does(tmp_path: Path) -> None:
    path = _reordered(tmp_path, "nwr")
    with pytest.raises(InputError) as full_error:
        read_features(path)
    with pytest.raises(InputError) as window_error:
        read_site_features(path, LotSpec.parse("way/23105395"), CONFIG.margin_m)
    assert str(window_error.value) == str(full_error.value)


@pytest.mark.parametrize("path", [HELSINKI, MONACO, LONDON], ids=lambda p: p.name)
def test_block_reader_decodes_nodes_as_pyosmium(path: Path) -> None:
    expected = {
        n.id: (n.location.lon, n.location.lat, dict(n.tags))
        for n in osmium.FileProcessor(str(path), osmium.osm.NODE)
        if isinstance(n, osmium.osm.Node)
    }
    with PbfIndex(path) as pbf:
        world = (-180.0, -90.0, 180.0, 90.0)
        nodes = pbf.nodes_in_box(world, world)
        some = list(expected)[::97]
        assert pbf.nodes_with_ids(some).ids.tolist() == some
    assert nodes.ids.tolist() == list(expected)
    lonlat = zip(nodes.ids.tolist(), nodes.lon_deg.tolist(), nodes.lat_deg.tolist(), strict=True)
    assert all(expected[i][:2] == (lon, lat) for i, lon, lat in lonlat)
    assert all(nodes.tags.get(i, {}) == tags for i, (_, _, tags) in expected.items())


def _pyosmium_ways_and_relations(path: Path) -> tuple[dict[int, Way], dict[int, Relation]]:
    ways, relations = {}, {}
    for obj in osmium.FileProcessor(str(path), osmium.osm.WAY | osmium.osm.RELATION):
        if isinstance(obj, osmium.osm.Way):
            ways[obj.id] = Way(obj.id, [n.ref for n in obj.nodes], dict(obj.tags))
        elif isinstance(obj, osmium.osm.Relation):
            members = [(m.type, m.ref, m.role) for m in obj.members]
            relations[obj.id] = Relation(obj.id, members, dict(obj.tags))
    return ways, relations


@pytest.mark.parametrize("rows", [pbf_module._SELECTED_ROWS, 7], ids=["room", "no room"])
@pytest.mark.parametrize("path", [HELSINKI, MONACO, LONDON], ids=lambda p: p.name)
def test_block_reader_decodes_ways_and_relations_as_pyosmium(
    path: Path, rows: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(pbf_module, "_SELECTED_ROWS", rows)  # a selection that does not fit is rerun
    ways, relations = _pyosmium_ways_and_relations(path)
    with PbfIndex(path) as pbf:
        assert pbf.ways(pbf.blobs_from("way"), ids=list(ways)) == ways
        assert pbf.relations(pbf.blobs_from("relation"), ids=list(relations)) == relations
        some = list(ways)[::41]
        assert pbf.ways(pbf.blobs_holding("way", some), ids=some) == {i: ways[i] for i in some}


@pytest.mark.parametrize("path", [HELSINKI, MONACO, LONDON], ids=lambda p: p.name)
def test_block_reader_selects_by_place_and_reference_as_pyosmium(path: Path) -> None:
    nodes = [
        (n.id, n.location.x, n.location.y)
        for n in osmium.FileProcessor(str(path), osmium.osm.NODE)
        if isinstance(n, osmium.osm.Node)
    ]
    xs, ys = sorted(x for _, x, _ in nodes), sorted(y for _, _, y in nodes)
    box_fixed = (xs[len(xs) // 3], ys[len(ys) // 3], xs[len(xs) // 2], ys[len(ys) // 2])
    inside = [
        i for i, x, y in nodes if box_fixed[0] <= x <= box_fixed[2] and box_fixed[1] <= y <= box_fixed[3]
    ]
    ways, relations = _pyosmium_ways_and_relations(path)
    in_box = set(inside)
    referencing = {i: w for i, w in ways.items() if in_box.intersection(w.nodes)}
    members = {("n", i) for i in in_box} | {("w", i) for i in referencing}
    holding = {i: r for i, r in relations.items() if any((t, ref) in members for t, ref, _ in r.members)}
    with PbfIndex(path) as pbf:
        x0, y0, x1, y1 = (v / 10_000_000 for v in box_fixed)
        found = pbf.nodes_in_box((x0, y0, x1, y1), (x0, y0, x1, y1))
        assert found.ids.tolist() == sorted(inside)
        assert pbf.ways(pbf.blobs_from("way"), nodes=inside) == referencing
        found_relations = pbf.relations(pbf.blobs_from("relation"), nodes=inside, ways=list(referencing))
        assert found_relations == holding
        multipolygons = {i: r for i, r in holding.items() if r.tags.get("type") == "multipolygon"}
        assert (
            pbf.relations(
                pbf.blobs_from("relation"), ways=list(referencing), nodes=inside, types={"multipolygon"}
            )
            == multipolygons
        )
    assert referencing and holding and multipolygons
