"""Do the styles read as themselves? Layout descriptors of the default proposals; prints JSON.

    python benchmarks/bench_styles.py [--styles formal,picturesque,modernist,woodland] [--seeds 10]

For every shared OSM site (the lot's mapped trees removed, so that the layout is the style's own)
and seed: :func:`~greenscapes.sim.style_metrics.layout_descriptors` of each style's repaired
proposal, the per-style means and ranges, whether each style lands inside its template's
``[aims]``, and the leave-one-out nearest-centroid classification accuracy of the style from
(orientation entropy, linearity, Clark–Evans R, mirror symmetry, trees per ha), each feature
standardised over all samples (the issue's bar: ≥ 90 %). The mapped trees of the Helsinki parks are
described too, as the real parks beside the generated ones.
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
from greenscapes.layout.styles import load_styles
from greenscapes.pipeline import load_site, style_scene
from greenscapes.sim.style_metrics import layout_descriptors

OSM = Path(__file__).resolve().parents[2] / "shared" / "data" / "osm"
SITES = {
    "demo": (None, None),
    "kaisaniemi": (OSM / "helsinki_center.osm.pbf", "relation/6627217"),
    "esplanadi": (OSM / "helsinki_center.osm.pbf", "way/28328802"),
    "monaco": (OSM / "monaco.osm.pbf", None),
    "finsbury": (OSM / "london_moorgate.osm.pbf", "way/23105395"),
}
FEATURES = ("orientation_entropy", "linearity_pct", "clark_evans_r", "mirror_symmetry", "trees_per_ha")


def loo_accuracy(x: np.ndarray, labels: list[str]) -> float:
    """Leave-one-out nearest-centroid accuracy on standardised features."""
    z = (x - x.mean(axis=0)) / np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    lab = np.array(labels)
    right = 0
    for i in range(len(z)):
        rest = np.arange(len(z)) != i
        names = sorted(set(lab[rest]))
        centroids = np.array([z[rest & (lab == n)].mean(axis=0) for n in names])
        right += names[int(np.argmin(np.linalg.norm(centroids - z[i], axis=1)))] == lab[i]
    return right / len(z)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--styles", default="formal,picturesque,modernist,woodland")
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    t0 = time.perf_counter()
    styles = args.styles.split(",")
    rows, real = [], {}
    for site, (path, lot) in SITES.items():
        loaded = load_site(path, lot, SiteConfig(existing_trees="remove"))
        lot_m, frame = loaded.context().lot, loaded.site.frame
        axis = main_axis(loaded.site)
        axis_line = (np.array(axis.point_m), axis.bearing_deg)
        planting = loaded.masks.grid.mask_polygon(loaded.masks.planting)
        kept = load_site(path, lot, SiteConfig()).existing
        if len(kept) >= 10:
            real[site] = layout_descriptors(kept.xy_m, kept.radius_m, kept.cls, lot_m, None,
                                            frame.local_to_lonlat(kept.xy_m), axis_line)  # fmt: skip
        for style in styles:
            for seed in range(args.seeds):
                scene = style_scene(loaded, style, seed, repaired=True)
                d = layout_descriptors(scene.xy_m, scene.crown_radius_m(), scene.cls, lot_m, planting,
                                       frame.local_to_lonlat(scene.xy_m), axis_line)  # fmt: skip
                aims = load_styles()[style].aims
                misses = [k for k, (lo, hi) in aims.items() if d.get(k) is None or not lo <= d[k] <= hi]
                rows.append(
                    {"site": site, "style": style, "seed": seed, "descriptors": d, "aim_misses": misses}
                )
    usable = [r for r in rows if all(r["descriptors"][f] is not None for f in FEATURES)]
    x = np.array([[r["descriptors"][f] for f in FEATURES] for r in usable])
    summary = {
        style: {
            f: [round(min(v), 3), round(statistics.mean(v), 3), round(max(v), 3)]
            for f in FEATURES
            if (v := [r["descriptors"][f] for r in usable if r["style"] == style])
        }
        for style in styles
    }
    out = {
        "features": FEATURES,
        "samples": len(usable),
        "loo_nearest_centroid_accuracy": round(loo_accuracy(x, [r["style"] for r in usable]), 3),
        "per_style_min_mean_max": summary,
        "aim_misses": [
            f"{r['site']} {r['style']} seed {r['seed']}: {r['aim_misses']}" for r in rows if r["aim_misses"]
        ],
        "real_parks_mapped_trees": real,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
