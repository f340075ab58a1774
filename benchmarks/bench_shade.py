"""Time the path-shade stage of one evaluation (one core) per stage; prints JSON.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_shade.py [--repeat 7]

Scenes: the demo site (Vanha kirkkopuisto) with the agroecological layout (~300 instances) and
Kaisaniemi (relation/6627217 of ../shared/data/osm/helsinki_center.osm.pbf) with the picturesque
layout, both seed 0, plus Kaisaniemi with :data:`DENSE_N` instances placed uniformly at random on
its planting mask (seed 0; classes and radii drawn from the picturesque layout's instances) to time
a 2400-instance proposal, all under the default sun (solstice, 9–17 h apparent solar time). Stages: crown
voxelisation (:meth:`ShadeModel.voxel_weights`), propagation to the path cells
(:meth:`ShadeModel.vegetation_shadow`) and scoring (:meth:`ShadeModel.score`); the median over
``--repeat`` runs after a warm-up call that loads the numba cache. The site-only set-up
(:class:`ShadeModel`) is timed once.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.layout.context import build_context
from greenscapes.layout.procedural import propose
from greenscapes.layout.styles import load_styles
from greenscapes.pipeline import load_site
from greenscapes.plants.species import load_library
from greenscapes.scene import Scene, StaticScene, build_scene
from greenscapes.sim.shade import ShadeModel
from greenscapes.sim.sun import SunConfig, site_sun_path
from greenscapes.site.raster import conditioning_image

REPO = Path(__file__).resolve().parents[1]
HELSINKI = REPO.parent / "shared" / "data" / "osm" / "helsinki_center.osm.pbf"
#: (name, input file, lot, style, target seconds of one evaluation's shade stage)
CASES = [
    ("vanha", None, None, "agroecological", 0.040),
    ("kaisaniemi", HELSINKI, "relation/6627217", "picturesque", 0.150),
    ("kaisaniemi_dense", HELSINKI, "relation/6627217", "picturesque", 0.150),
]
#: Instances of the dense Kaisaniemi case.
DENSE_N = 2400


def _scene(path: Path | None, lot: str | None, style: str, dense: bool) -> Scene:
    loaded = load_site(path, lot, SiteConfig())
    site, masks = loaded.site, loaded.masks
    static = StaticScene(site, masks, None, load_library())  # type: ignore[arg-type]  # viewpoints unused
    truth = propose(build_context(site, masks), conditioning_image(masks), load_styles()[style], 0).truth
    xy, radius, cls = truth.xy_m(masks.grid), truth.radius_m(masks.grid), truth.cls
    if dense:
        rng = np.random.default_rng(0)
        rows, cols = np.nonzero(masks.planting)
        pick = rng.integers(0, len(rows), DENSE_N)
        xy = masks.grid.pixel_to_world_xy(np.column_stack([cols[pick] + 0.5, rows[pick] + 0.5]))
        like = rng.integers(0, len(cls), DENSE_N)
        radius, cls = radius[like], cls[like]
    return build_scene(xy, radius, cls, static, seed=0)


def _median(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    out, times = fn(), []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    results = []
    for name, path, lot, style, target in CASES:
        scene = _scene(path, lot, style, dense=name.endswith("dense"))
        t0 = time.perf_counter()
        model = ShadeModel(
            scene.static.site, scene.static.masks, site_sun_path(scene.static.site, SunConfig())
        )
        setup_s = time.perf_counter() - t0
        voxel_s, (a, bbox) = _median(partial(model.voxel_weights, scene), args.repeat)
        prop_s, s_path = _median(partial(model.vegetation_shadow, a, bbox), args.repeat)
        score_s, result = _median(partial(model.score, s_path), args.repeat)
        total_s, _ = _median(partial(model.evaluate, scene), args.repeat)
        results.append(
            {
                "site": name,
                "style": style,
                "instances": len(scene),
                "sun_hours": len(model.sun),
                "voxel_grid": [int(a.shape[0]), *model.grid.shape],
                "path_cells": len(model.path_rows),
                "setup_s": round(setup_s, 3),
                "voxelize_s": round(voxel_s, 4),
                "propagate_s": round(prop_s, 4),
                "score_s": round(score_s, 5),
                "evaluate_s": round(total_s, 4),
                "target_s": target,
                "within_target": total_s <= target,
                "path_shade": round(result.path_shade, 4),
                "shaded_fraction": round(result.shaded_fraction, 4),
            }
        )
    print(json.dumps({"numba_threads": os.environ["NUMBA_NUM_THREADS"], "cases": results}, indent=2))


if __name__ == "__main__":
    main()
