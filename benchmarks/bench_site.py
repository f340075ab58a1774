"""Time loading and rasterising a site from the Helsinki PBF; prints JSON.

    python benchmarks/bench_site.py [--lot relation/6627217] [--repeat 5]

Per stage (median over repeats, seconds): read (what the lot needs, areas assembled), build (lot choice,
projection, classification, clipping), rasterise (classes, masks, setbacks); plus the whole
``greenscapes site`` command in a fresh process, outputs written (cold, includes imports).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from greenscapes.config import SiteConfig
from greenscapes.site.lot import LotSpec
from greenscapes.site.raster import rasterize_site
from greenscapes.site.read import read_site_features
from greenscapes.site.site import build_site

HELSINKI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "osm" / "helsinki_center.osm.pbf"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--file", type=Path, default=HELSINKI)
    parser.add_argument("--lot", default="relation/6627217")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    config = SiteConfig()
    times: dict[str, list[float]] = {"read_s": [], "build_s": [], "rasterize_s": [], "total_s": []}
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        read = read_site_features(args.file, LotSpec.parse(args.lot), config.margin_m)
        t1 = time.perf_counter()
        site = build_site(read, LotSpec.parse(args.lot), config)
        t2 = time.perf_counter()
        masks = rasterize_site(site, config)
        t3 = time.perf_counter()
        for key, value in zip(times, (t1 - t0, t2 - t1, t3 - t2, t3 - t0), strict=True):
            times[key].append(value)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        command = ["site", str(args.file), "--lot", args.lot, "--out", tmp + "/o", "-q"]
        subprocess.run([sys.executable, "-m", "greenscapes", *command], check=True)
        cold = time.perf_counter() - t0
    result = {
        "benchmark": "site_load_and_rasterize",
        "file": args.file.name,
        "lot": args.lot,
        "lot_area_m2": round(site.lot_area_m2, 1),
        "raster_px": [masks.grid.width_px, masks.grid.height_px],
        "resolution_m": masks.grid.resolution_m,
        "features_read": len(read.features),
        "repeat": args.repeat,
        **{k: round(statistics.median(v), 4) for k, v in times.items()},
        "cli_cold_with_outputs_s": round(cold, 3),
        "target_total_s": 3.0,
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
