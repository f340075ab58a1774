"""Time the acoustic model per stage on two sites (one core); prints JSON.

    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_acoustics.py

Scenes as ``bench_evaluate``: the demo site (Vanha kirkkopuisto) with the agroecological proposal
and Kaisaniemen puisto (relation/6627217 of the Helsinki extract) with the proposal for "picturesque
clumps and open lawns", both seed 0, repaired. Per scene: the site set-up (:class:`AcousticModel`,
once, computed: the on-disk cache is not read) and, per evaluation, the stages voxelise (crowns →
vegetation voxels and coefficients), assemble (restore the previous rows, write the new ones),
solve (PCG from the free field) and
receivers (interpolation, ΔL, slices); min and median over ``--repeat`` evaluations after one
warm-up; the accuracy ``max_receiver_error_db`` = max_r |ΔL_r − ΔL_r,tight| [dB] against a solve to
relative residual 10⁻¹⁰ (and receiver changes ≤ 10⁻⁶ dB). Targets for one evaluation:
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

from greenscapes.scene import Scene
from greenscapes.sim.acoustic_grid import AcousticConfig, Crowns, vegetation_fields
from greenscapes.sim.acoustics import AcousticModel

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_evaluate import HELSINKI, _scene

TARGETS_S = {"vanha_kirkkopuisto": 0.060, "kaisaniemi": 0.250}
#: Reference solve: relative residual and receiver tolerance [dB].
TIGHT_RTOL, TIGHT_TOL_DB = 1e-10, 1e-6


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
    model = AcousticModel(scene.static.site, scene.static.masks, AcousticConfig(), cache=False)
    setup_s = time.perf_counter() - t0
    model.evaluate(scene)
    totals = [_evaluate_s(model, scene) for _ in range(repeat)]
    stages = [_stages(model, scene) for _ in range(repeat)]
    result = model.evaluate(scene)
    tight = model.result(*model.solve_loaded(rtol=TIGHT_RTOL, tol_db=TIGHT_TOL_DB))
    error_db = float(np.max(np.abs(result.attenuation_db - tight.attenuation_db)))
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
        "evaluate_min_s": round(min(totals), 4),
        "stages_s": {k: round(statistics.median(s[0][k] for s in stages), 4) for k in stages[0][0]},
        "iterations": stages[0][1],
        "tight_iterations": tight.iterations,
        "max_receiver_error_db": round(error_db, 5),
        "acoustic_db_error": round(abs(result.acoustic_db - tight.acoustic_db), 6),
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
        "vanha_kirkkopuisto": _scene(None, None, "agroecological"),
        "kaisaniemi": _scene(HELSINKI, "relation/6627217", "picturesque clumps and open lawns"),
    }
    out = [bench(name, scene, args.repeat) for name, scene in scenes.items()]
    print(json.dumps({"numpy": np.__version__, "results": out}, indent=2))


if __name__ == "__main__":
    main()
