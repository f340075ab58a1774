"""Time the acoustic model per stage on two sites (one core); prints JSON.

    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_acoustics.py

Scenes: the demo site (Vanha kirkkopuisto) with the "agroecological" layout and Kaisaniemen puisto
(relation/6627217 of the Helsinki extract) with the "picturesque" layout, both seed 0 (built like
``bench_views._scene``). Per scene: the site set-up (:class:`AcousticModel`, once) and, per
evaluation, the stages voxelise (crowns → vegetation voxels and coefficients), assemble (restore the
previous rows, write the new ones), solve (PCG from the free field) and receivers (interpolation,
ΔL, slices); medians over ``--repeat`` evaluations after one warm-up. Targets for one evaluation:
:data:`TARGETS_S`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.pipeline import load_site, style_scene
from greenscapes.scene import Scene
from greenscapes.sim.acoustic_grid import AcousticConfig, Crowns, vegetation_fields
from greenscapes.sim.acoustics import AcousticModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.paths import HELSINKI

TARGETS_S = {"vanha_kirkkopuisto": 0.060, "kaisaniemi": 0.250}


def _stages(model: AcousticModel, scene: Scene) -> tuple[dict[str, float], int]:
    """One evaluation split into the steps of ``AcousticModel.evaluate``."""
    t0 = time.perf_counter()
    fields = vegetation_fields(Crowns.from_scene(scene), model.grid, model.building, model.config)
    t1 = time.perf_counter()
    model.load_fields(*fields)
    t2 = time.perf_counter()
    field, iterations = model.solve_loaded()
    t3 = time.perf_counter()
    model.result(field, iterations)
    t4 = time.perf_counter()
    names = ("voxelise_s", "assemble_s", "solve_s", "receivers_s")
    return dict(zip(names, np.diff([t0, t1, t2, t3, t4]).tolist(), strict=True)), iterations


def _evaluate_s(model: AcousticModel, scene: Scene) -> float:
    t0 = time.perf_counter()
    model.evaluate(scene)
    return time.perf_counter() - t0


def bench(name: str, scene: Scene, repeat: int) -> dict[str, object]:
    t0 = time.perf_counter()
    model = AcousticModel(scene.static.site, scene.static.masks, AcousticConfig())
    setup_s = time.perf_counter() - t0
    model.evaluate(scene)
    totals = [_evaluate_s(model, scene) for _ in range(repeat)]
    stages = [_stages(model, scene) for _ in range(repeat)]
    result = model.evaluate(scene)
    cells = vegetation_fields(Crowns.from_scene(scene), model.grid, model.building, model.config)[0]
    median = statistics.median(totals)
    return {
        "site": name,
        "instances": len(scene),
        "grid_shape_zyx": list(model.grid.shape),
        "unknowns": model.unknowns,
        "vegetation_voxels": len(cells),
        "setup_s": round(setup_s, 3),
        "evaluate_s": round(median, 4),
        "stages_s": {k: round(statistics.median(s[0][k] for s in stages), 4) for k in stages[0][0]},
        "iterations": stages[0][1],
        "acoustic_db": round(result.acoustic_db, 4),
        "attenuation_db": [round(float(v), 3) for v in result.attenuation_db],
        "target_s": TARGETS_S[name],
        "within_target": median <= TARGETS_S[name],
        "source_m": [round(float(v), 2) for v in result.source_m],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    scenes = {
        "vanha_kirkkopuisto": style_scene(load_site(None, None, SiteConfig()), "agroecological"),
        "kaisaniemi": style_scene(load_site(HELSINKI, "relation/6627217", SiteConfig()), "picturesque"),
    }
    out = [bench(name, scene, args.repeat) for name, scene in scenes.items()]
    print(json.dumps({"numpy": np.__version__, "results": out}, indent=2))


if __name__ == "__main__":
    main()
