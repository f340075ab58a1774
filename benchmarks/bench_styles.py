"""Do the styles read as themselves? Layout descriptors of the default proposals; prints JSON.

    python benchmarks/bench_styles.py [--styles formal,picturesque,modernist,woodland] [--seeds 10]

For every shared OSM site (the lot's mapped trees removed, so that the layout is the style's own)
and seed: :func:`~greenscapes.sim.style_metrics.layout_descriptors` of each style's repaired
proposal (:func:`greenscapes.pipeline.survey.survey`), the per-style means and ranges, whether each
style lands inside its template's ``[aims]``, and the leave-one-out nearest-centroid classification
accuracy of the style from (orientation entropy, linearity, Clark–Evans R, mirror symmetry, trees
per ha), each feature standardised over all samples (the issue's bar: ≥ 90 %). The mapped trees of
the Helsinki parks are described too, as the real parks beside the generated ones.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from greenscapes.layout.styles import load_styles
from greenscapes.pipeline.survey import feature_matrix, loo_accuracy, survey, survey_sites

OSM = Path(__file__).resolve().parents[2] / "shared" / "data" / "osm"
FEATURES = ("orientation_entropy", "linearity_pct", "clark_evans_r", "mirror_symmetry", "trees_per_ha")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--styles", default="formal,picturesque,modernist,woodland")
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    t0 = time.perf_counter()
    styles = args.styles.split(",")
    rows, real = survey(survey_sites(OSM), styles, args.seeds)
    aims = {style: load_styles()[style].aims for style in styles}
    for r in rows:
        d = r["descriptors"]
        r["aim_misses"] = [k for k, (lo, hi) in aims[r["style"]].items()
                           if d.get(k) is None or not lo <= d[k] <= hi]  # fmt: skip
    x, labels, usable = feature_matrix(rows, FEATURES)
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
        "loo_nearest_centroid_accuracy": round(loo_accuracy(x, labels), 3),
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
