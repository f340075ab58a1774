"""Does ``site`` cost what the lot needs, not what the file holds? Prints JSON.

    python benchmarks/bench_site_large.py [--extra-mb 50] [--repeat 3] [--threads-ab]

Writes (once, cached by size in the temp folder) a merged PBF: the Helsinki extract plus at least
``--extra-mb`` MB of synthetic city blocks 6-60 km north of it (buildings with addresses, courtyard
multipolygons, streets, footways, parks with lawns, trees with species: tags the reader's filters
must keep), their ids interleaved with the extract's as in a real city file. Then times ``site``
on the plain and on the merged file for two lots, a way (Vanha kirkkopuisto) and a multipolygon
relation (Kaisaniemen puisto): read + build + rasterise in this process (median over repeats) and
the whole ``greenscapes site`` command in a fresh process (median over as many runs), plain and
merged runs alternated, each with the load average it met. The target is merged <= 1.5 x plain for
both lots. ``--threads-ab`` also times the command with the PBF reader on one thread.
"""

from __future__ import annotations

import argparse
import datetime as dt
import heapq
import json
import math
import os
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import osmium

from greenscapes.config import SiteConfig
from greenscapes.site.lot import LotSpec
from greenscapes.site.raster import rasterize_site
from greenscapes.site.read import read_site_features
from greenscapes.site.site import build_site

HELSINKI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "osm" / "helsinki_center.osm.pbf"
LOTS = ("way/28238099", "relation/6627217")
TARGET_RATIO = 1.5
#: ``python -c`` program: ``greenscapes`` with the PBF reader on one thread (cli first: it sets the
#: BLAS threads before NumPy loads).
ONE_THREAD = (
    "from greenscapes.cli import main; import greenscapes.site.pbf as pbf; pbf._WORKERS = 1; "
    "raise SystemExit(main())"
)

#: South-west corner of the synthetic city [deg]: 6 km north of the Helsinki extract.
CITY_ORIGIN_LONLAT = (24.75, 60.235)
#: Side of one synthetic city block [m] and blocks per row (a 54 km wide city).
BLOCK_M = 120.0
BLOCKS_PER_ROW = 450
#: Ids reserved per block and type (more than a block uses).
IDS_PER_BLOCK = {"node": 128, "way": 32, "relation": 4}
#: Compressed PBF bytes one synthetic block takes, measured; sizes the first attempt.
BYTES_PER_BLOCK = 270
METERS_PER_DEG_LAT = 111_320.0
TIMESTAMP = dt.datetime(2019, 4, 1, tzinfo=dt.UTC)


@dataclass(frozen=True, slots=True)
class _Node:
    """A node to write: the attributes osmium's writer reads."""

    id: int
    location: tuple[float, float]
    tags: dict[str, str]
    version: int = 0
    changeset: int = 0
    timestamp: dt.datetime | None = None


@dataclass(frozen=True, slots=True)
class _Way:
    """A way to write."""

    id: int
    nodes: list[int]
    tags: dict[str, str]
    version: int = 0
    changeset: int = 0
    timestamp: dt.datetime | None = None


@dataclass(frozen=True, slots=True)
class _Relation:
    """A relation to write; members are (type, ref, role)."""

    id: int
    members: list[tuple[str, int, str]]
    tags: dict[str, str]
    version: int = 0


_Object = _Node | _Way | _Relation


@dataclass(frozen=True)
class _IdLayout:
    """Where the synthetic ids go: spread over the plain file's id range of each type.

    A real city file holds a park's objects among all others (their ids come from every year of
    mapping), so every block of the merged file holds objects of the plain file and synthetic
    ones. Ids of the plain file are skipped.
    """

    blocks: int
    low: dict[str, int]
    step: dict[str, float]
    taken: dict[str, frozenset[int]]

    @classmethod
    def over(cls, plain: dict[str, list[_Object]], blocks: int) -> _IdLayout:
        low = {kind: objs[0].id for kind, objs in plain.items()}
        step = {kind: (objs[-1].id - objs[0].id) / blocks for kind, objs in plain.items()}
        if any(step[kind] < IDS_PER_BLOCK[kind] for kind in step):
            raise ValueError("the plain file's id ranges are too narrow for this many blocks")
        return cls(blocks, low, step, {kind: frozenset(o.id for o in objs) for kind, objs in plain.items()})

    def first_ids(self, index: int) -> dict[str, int]:
        """First id of each type for block ``index``."""
        return {kind: self.low[kind] + int(index * self.step[kind]) for kind in self.low}


class _Block:
    """One synthetic city block: its objects, with ids from the block's reserved ranges."""

    def __init__(self, index: int, ids: _IdLayout) -> None:
        self.rng = random.Random(index)
        self.taken = ids.taken
        row, col = divmod(index, BLOCKS_PER_ROW)
        lon0, lat0 = CITY_ORIGIN_LONLAT
        self.deg_per_m = (1.0 / (METERS_PER_DEG_LAT * math.cos(math.radians(lat0))), 1.0 / METERS_PER_DEG_LAT)
        self.origin = (lon0 + col * BLOCK_M * self.deg_per_m[0], lat0 + row * BLOCK_M * self.deg_per_m[1])
        self.street = f"Synteettinen katu {row}"
        self.next_id = ids.first_ids(index)
        self.nodes: list[_Node] = []
        self.ways: list[_Way] = []
        self.relations: list[_Relation] = []
        self._fill(index)

    def _id(self, kind: str) -> int:
        self.next_id[kind] += 1
        while self.next_id[kind] in self.taken[kind]:
            self.next_id[kind] += 1
        return self.next_id[kind]

    def _node(self, x_m: float, y_m: float, tags: dict[str, str] | None = None) -> int:
        jitter = self.rng.uniform(-0.3, 0.3)
        lon = self.origin[0] + (x_m + jitter) * self.deg_per_m[0]
        lat = self.origin[1] + (y_m - jitter) * self.deg_per_m[1]
        node_id = self._id("node")
        self.nodes.append(_Node(node_id, (lon, lat), tags or {}, 2, 60_000_000, TIMESTAMP))
        return node_id

    def _way(self, xy_m: list[tuple[float, float]], tags: dict[str, str], closed: bool) -> int:
        refs = [self._node(x, y) for x, y in xy_m]
        way_id = self._id("way")
        self.ways.append(_Way(way_id, refs + refs[:1] if closed else refs, tags, 3, 60_000_001, TIMESTAMP))
        return way_id

    @staticmethod
    def _rect(x_m: float, y_m: float, w_m: float, h_m: float) -> list[tuple[float, float]]:
        return [(x_m, y_m), (x_m + w_m, y_m), (x_m + w_m, y_m + h_m), (x_m, y_m + h_m)]

    def _fill(self, index: int) -> None:
        self._way(
            [(0.0, 2.0), (60.0, 2.5), (BLOCK_M, 2.0)], {"highway": "residential", "name": self.street}, False
        )
        for k in range(6):
            x, y = 8.0 + (k % 3) * 36.0, 12.0 + (k // 3) * 50.0
            tags = {
                "building": self.rng.choice(("apartments", "residential", "house", "yes", "commercial")),
                "building:levels": str(self.rng.randint(1, 8)),
                "addr:street": self.street,
                "addr:housenumber": str(index % 97 + k),
                "addr:postcode": f"00{index % 900 + 100}",
                "addr:city": "Synteettinen",
            }
            self._way(self._rect(x, y, 26.0, 18.0 + self.rng.uniform(0, 8)), tags, True)
        for k in range(2):
            y = 40.0 + 50.0 * k
            self._way(
                [(0.0, y), (40.0, y + 1.0), (80.0, y - 1.0), (BLOCK_M, y)], {"highway": "footway"}, False
            )
        for k in range(8):
            tags = {"natural": "tree", "genus": "Tilia", "species": "Tilia x europaea", "height": "14"}
            self._node(5.0 + 14.0 * k, 8.0, tags)
        if index % 4 == 0:
            outer = self._way(self._rect(10.0, 95.0, 40.0, 20.0), {}, True)
            inner = self._way(self._rect(20.0, 100.0, 15.0, 8.0), {}, True)
            members = [("w", outer, "outer"), ("w", inner, "inner")]
            tags = {"type": "multipolygon", "building": "apartments", "building:levels": "5"}
            self.relations.append(_Relation(self._id("relation"), members, tags, 1))
        if index % 10 == 0:
            ring = [
                (60.0 + 25.0 * math.cos(a / 6 * math.pi), 100.0 + 15.0 * math.sin(a / 6 * math.pi))
                for a in range(12)
            ]
            self._way(ring, {"leisure": "park", "name": f"Synteettinen puisto {index}"}, True)
            self._way(self._rect(50.0, 95.0, 15.0, 8.0), {"landuse": "grass"}, True)


def _synthetic(kind: str, ids: _IdLayout) -> Iterator[_Object]:
    for index in range(ids.blocks):
        block = _Block(index, ids)
        objects: dict[str, list[_Node] | list[_Way] | list[_Relation]] = {
            "node": block.nodes,
            "way": block.ways,
            "relation": block.relations,
        }
        yield from objects[kind]


def _copies(path: Path) -> dict[str, list[_Object]]:
    """The objects of a (small) file, copied by type, in file order."""
    out: dict[str, list[_Object]] = {"node": [], "way": [], "relation": []}
    for obj in osmium.FileProcessor(str(path)):
        tags = dict(obj.tags)
        if isinstance(obj, osmium.osm.Node):
            out["node"].append(_Node(obj.id, (obj.location.lon, obj.location.lat), tags))
        elif isinstance(obj, osmium.osm.Way):
            out["way"].append(_Way(obj.id, [n.ref for n in obj.nodes], tags))
        elif isinstance(obj, osmium.osm.Relation):
            out["relation"].append(_Relation(obj.id, [(m.type, m.ref, m.role) for m in obj.members], tags))
    return out


def write_merged(plain: Path, out: Path, blocks: int) -> None:
    """Write ``plain`` and ``blocks`` synthetic city blocks into one sorted PBF ``out``, their ids
    interleaved (:class:`_IdLayout`)."""
    objects = _copies(plain)
    ids = _IdLayout.over(objects, blocks)
    with osmium.SimpleWriter(str(out), overwrite=True) as writer:
        for kind, objs in objects.items():
            for obj in heapq.merge(objs, _synthetic(kind, ids), key=lambda o: o.id):
                writer.add(obj)


def merged_file(plain: Path, extra_mb: float) -> Path:
    """The cached merged file with at least ``extra_mb`` MB more than ``plain``; written if missing."""
    folder = Path(tempfile.gettempdir()) / "greenscapes_bench"
    folder.mkdir(exist_ok=True)
    out = folder / f"{plain.name.split('.')[0]}_plus_{extra_mb:g}MB_interleaved.osm.pbf"
    extra_bytes = extra_mb * 1e6
    if out.exists() and out.stat().st_size - plain.stat().st_size >= extra_bytes:
        return out
    blocks = math.ceil(extra_bytes / BYTES_PER_BLOCK)
    while True:
        write_merged(plain, out, blocks)
        written = out.stat().st_size - plain.stat().st_size
        if written >= extra_bytes:
            return out
        blocks = math.ceil(blocks * extra_bytes / written * 1.02)


def _load() -> float:
    """The 1-minute load average: wall times follow it on a shared machine."""
    return round(os.getloadavg()[0], 2)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _cli(path: Path, lot: str, one_thread: bool) -> dict[str, float]:
    """Wall and CPU time [s] of ``greenscapes site`` on ``path`` in a fresh process, outputs
    written; ``one_thread``: the PBF reader on one thread (its ``_WORKERS``)."""
    with tempfile.TemporaryDirectory() as tmp:
        load, t0, c0 = _load(), time.perf_counter(), _children_cpu_s()
        command = ["site", str(path), "--lot", lot, "--out", tmp + "/o", "-q"]
        entry = ["-c", ONE_THREAD, *command] if one_thread else ["-m", "greenscapes", *command]
        subprocess.run([sys.executable, *entry], check=True)
        return {"wall_s": time.perf_counter() - t0, "cpu_s": _children_cpu_s() - c0, "load": load}


def _in_process(path: Path, lot: str) -> dict[str, float]:
    """Read / build / rasterise wall times [s] of one lot in this process, the CPU time of all
    three (all threads) and the features read."""
    config, spec = SiteConfig(), LotSpec.parse(lot)
    load, c0, t0 = _load(), time.process_time(), time.perf_counter()
    read = read_site_features(path, spec, config.margin_m)
    t1 = time.perf_counter()
    site = build_site(read, spec, config)
    t2 = time.perf_counter()
    rasterize_site(site, config)
    t3, c3 = time.perf_counter(), time.process_time()
    return {
        "features_read": len(read.features),
        "read_s": t1 - t0,
        "build_s": t2 - t1,
        "rasterize_s": t3 - t2,
        "total_s": t3 - t0,
        "total_cpu_s": c3 - c0,
        "load": load,
    }


def _medians(runs: list[dict[str, float]]) -> dict[str, float | list[float]]:
    """Median of each figure over ``runs``; the load average of each run."""
    out: dict[str, float | list[float]] = {
        key: round(statistics.median(run[key] for run in runs), 4) for key in runs[0] if key != "load"
    }
    out["load_1min"] = [run["load"] for run in runs]
    return out


def time_lot(files: dict[str, Path], lot: str, repeat: int, threads_ab: bool) -> dict[str, dict]:
    """Medians of ``repeat`` runs of one lot on each of ``files``, in this process and as a
    command (and, ``threads_ab``, as a command with the reader on one thread), the files
    alternated run by run so that a change of the machine's load falls on both."""
    for path in files.values():
        read_site_features(path, LotSpec.parse(lot), SiteConfig().margin_m)  # numba's cache loaded
    kinds = ("in_process", "cli", "cli_one_thread") if threads_ab else ("in_process", "cli")
    runs: dict[str, dict[str, list]] = {name: {kind: [] for kind in kinds} for name in files}
    for _ in range(repeat):
        for name, path in files.items():
            runs[name]["in_process"].append(_in_process(path, lot))
    for _ in range(repeat):
        for name, path in files.items():
            runs[name]["cli"].append(_cli(path, lot, one_thread=False))
            if threads_ab:
                runs[name]["cli_one_thread"].append(_cli(path, lot, one_thread=True))
    result: dict[str, dict] = {
        name: {kind: _medians(r) for kind, r in by_kind.items()} for name, by_kind in runs.items()
    }
    plain, merged = result["plain"], result["merged"]
    result["merged_over_plain"] = {
        f"{kind}.{key}": round(merged[kind][key] / plain[kind][key], 2)
        for kind in kinds
        for key in (("total_s", "total_cpu_s") if kind == "in_process" else ("wall_s", "cpu_s"))
    }
    return result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--file", type=Path, default=HELSINKI)
    parser.add_argument("--extra-mb", type=float, default=50.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--threads-ab", action="store_true", help="also time the command with the reader on one thread"
    )
    args = parser.parse_args()
    t0 = time.perf_counter()
    merged = merged_file(args.file, args.extra_mb)
    prepare = time.perf_counter() - t0
    files = {"plain": args.file, "merged": merged}
    lots = {lot: time_lot(files, lot, args.repeat, args.threads_ab) for lot in LOTS}
    result = {
        "benchmark": "site_large_file",
        "plain_file": args.file.name,
        "plain_mb": round(args.file.stat().st_size / 1e6, 2),
        "merged_file": str(merged),
        "merged_mb": round(merged.stat().st_size / 1e6, 2),
        "prepare_s": round(prepare, 1),
        "repeat": args.repeat,
        "cpus": os.cpu_count(),
        "lots": lots,
        "target_merged_over_plain": TARGET_RATIO,
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
