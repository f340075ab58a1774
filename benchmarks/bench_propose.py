"""Time one offline proposal with extraction on a site; prints JSON (per stage, median).

    python benchmarks/bench_propose.py [--lot relation/6627217] [--style picturesque] [--repeat 5]

Stages: site context (pre-computed once per site), the style engine (placement + painting),
extraction (segmentation, watershed, instances), viewpoints, the paper's style descriptors and the
layout descriptors of ``proposal.json`` (density, canopy, clumping, symmetry, open lawn); ``total_s`` is
one proposal with extraction after the site is loaded (the issue's 3 s budget), and the site
load is reported separately.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.layout.context import main_axis
from greenscapes.layout.extract import extract_instances
from greenscapes.layout.procedural import propose
from greenscapes.layout.styles import load_styles
from greenscapes.layout.viewpoints import choose_viewpoints
from greenscapes.pipeline import load_site
from greenscapes.sim.style_metrics import layout_descriptors, style_descriptors
from greenscapes.site.raster import conditioning_image

HELSINKI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "osm" / "helsinki_center.osm.pbf"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--file", type=Path, default=HELSINKI)
    parser.add_argument("--lot", default="relation/6627217")
    parser.add_argument("--style", default="all", help="a style name, or 'all' for the slowest of all")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    t0 = time.perf_counter()
    loaded = load_site(args.file, args.lot, SiteConfig())
    load_s = time.perf_counter() - t0
    extract_instances(conditioning_image(loaded.masks))  # warm the colour table
    names = list(load_styles()) if args.style == "all" else [args.style]
    results = {}
    for name in names:
        stages: dict[str, list[float]] = {
            k: [] for k in ("context_s", "engine_s", "extract_s", "viewpoints_s", "descriptors_s", "total_s")
        }
        for _ in range(args.repeat):
            t = [time.perf_counter()]
            ctx = loaded.context()
            t.append(time.perf_counter())
            proposal = propose(ctx, conditioning_image(loaded.masks), load_styles()[name], 0)
            t.append(time.perf_counter())
            found = extract_instances(proposal.image, unknown=~loaded.masks.editable)
            t.append(time.perf_counter())
            choose_viewpoints(loaded.site, loaded.masks)
            t.append(time.perf_counter())
            xy = found.xy_m(loaded.masks.grid)
            lonlat = loaded.site.frame.local_to_lonlat(xy)
            style_descriptors(lonlat)
            axis = main_axis(loaded.site)
            layout_descriptors(xy, found.radius_m(loaded.masks.grid), found.cls, loaded.site.lot,
                               loaded.masks.grid.mask_polygon(loaded.masks.planting), lonlat,
                               (np.array(axis.point_m), axis.bearing_deg))  # fmt: skip
            t.append(time.perf_counter())
            for key, a, b in zip(stages, t, t[1:], strict=False):
                stages[key].append(b - a)
            stages["total_s"].append(t[-1] - t[0])
        results[name] = {k: round(statistics.median(v), 4) for k, v in stages.items()} | {
            "instances": len(proposal.truth),
            "extracted": len(found),
        }
    slowest = max(results, key=lambda n: results[n]["total_s"])
    print(
        json.dumps(
            {
                "benchmark": "offline_proposal_with_extraction",
                "lot": args.lot,
                "raster_px": [loaded.masks.grid.width_px, loaded.masks.grid.height_px],
                "site_load_s": round(load_s, 3),
                "slowest_style": slowest,
                "slowest_total_s": results[slowest]["total_s"],
                "target_total_s": 3.0,
                "styles": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
