"""Time ``greenscapes batch`` on central Helsinki; prints JSON.

    python benchmarks/bench_batch.py [--prompt "shrub borders along the paths"] [--refine-lots 10]
        [--generations 20] [--skip-refine]

1. Placement only (``--no-refine``), every park, garden and grass area of at least 500 m² of
   ``helsinki_center.osm.pbf`` on a 2-worker LocalCluster: the plants placed (designed plants,
   the standing trees not counted), whether all pass the repair's validator, the rate in plants per
   minute of batch wall time (the read of the file, the lots, the merged outputs and the cluster's
   shutdown; the cluster start and the workers' warm-up reported apart), the per-lot time per stage
   (summed over the lots), the merge's time and the sizes of the district's scene.glb, CDSM
   (pixels and bytes) and CityJSON.
2. With refinement (G generations) on the ``--refine-lots`` largest of those lots, once on 1
   worker and once on 2: the lots' wall time, the speed-up and each lot's refined / prior cost
   ratio from summary.csv, and whether both runs wrote the same summary (``wall_s`` aside).

Each run writes into a fresh temporary folder. The load average and the time of a fixed Python
loop, alone and on two processes at once, are reported before and after (the machine is shared:
its other users' load, and the host's other tenants, slow every figure).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import rasterio

from greenscapes.batch.lots import LotQuery, select_lots
from greenscapes.batch.runner import ClusterSpec, run_batch
from greenscapes.batch.task import BATCH_RESOLUTION_M, PLACEMENT_MARGIN_M, BatchRequest
from greenscapes.config import SiteConfig
from greenscapes.export.canopy_rasters import CDSM_FILE
from greenscapes.export.cityjson import CITYJSON_FILE
from greenscapes.site.read import read_features

HELSINKI = Path(__file__).resolve().parents[2] / "shared" / "data" / "osm" / "helsinki_center.osm.pbf"
LOTS = "leisure=park,leisure=garden,landuse=grass"


def _spin(_: int) -> float:
    """Seconds [s] of a fixed pure-Python loop (10⁷ additions)."""
    t0 = time.perf_counter()
    total = 0
    for i in range(10_000_000):
        total += i
    return round(time.perf_counter() - t0, 3)


def _machine() -> dict:
    """The fixed loop alone and on two processes at once: what the shared host gives now (the load
    average does not see other tenants of the host)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        both = list(pool.map(_spin, (0, 1)))
    return {"loop_1_process_s": _spin(0), "loop_2_processes_s": both}


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def _summary(out: Path) -> list[dict[str, str]]:
    with (out / "summary.csv").open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def placement(prompt: str) -> dict:
    """Part 1 (module docstring)."""
    query = LotQuery.parse(LOTS, None, 500.0)
    config = SiteConfig(margin_m=PLACEMENT_MARGIN_M, resolution_m=BATCH_RESOLUTION_M)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "helsinki"
        result = run_batch(
            HELSINKI, query, BatchRequest(prompt, refine=False), out, config, ClusterSpec(workers=2)
        )
        rows = _summary(out)
        glb_bytes = (out / "scene.glb").stat().st_size
        with rasterio.open(out / "exports" / CDSM_FILE) as cdsm:
            cdsm_px = [cdsm.width, cdsm.height]
        cdsm_bytes = (out / "exports" / CDSM_FILE).stat().st_size
        cityjson_bytes = (out / "exports" / CITYJSON_FILE).stat().st_size
    done = [r for r in rows if r["status"] == "done"]
    plants = sum(int(r["plants"]) for r in done)
    t = result["timings_s"]
    return {
        "lots": result["lots"], "done": result["done"], "failed": result["failed"],
        "skipped": result["skipped"],
        "failures": {r["lot_id"]: r["reason"] for r in rows if r["status"] == "failed"},
        "plants": plants, "standing_trees": sum(int(r["standing_trees"]) for r in done),
        "by_class": {c: sum(int(r[c]) for r in done) for c in ("large_tree", "small_tree", "shrub")},
        "infeasible": sum(int(r["infeasible"]) for r in done),
        "all_feasible": all(r["infeasible"] == "0" for r in done),
        "batch_wall_s": round(t["total"], 3), "rate_plants_per_min": round(60.0 * plants / t["total"]),
        "cluster_start_s": round(t["cluster_start"], 3),
        "read_s": round(t["read"], 3), "prepare_s": round(t["prepare"], 3), "lots_s": round(t["lots"], 3),
        "cluster_stop_s": round(t["cluster_stop"], 3), "merge_s": round(t["merge"], 3),
        "lot_stages_s": {k: round(v, 3) for k, v in result["lot_stages_s"].items()},
        "lot_wall_s_sum": round(sum(float(r["wall_s"]) for r in done), 3),
        "city_glb_bytes": glb_bytes, "district_cdsm_px": cdsm_px, "district_cdsm_bytes": cdsm_bytes,
        "district_cityjson_bytes": cityjson_bytes,
    }  # fmt: skip


def refinement(prompt: str, n_lots: int, generations: int) -> dict:
    """Part 2 (module docstring)."""
    read = read_features(HELSINKI)
    largest = sorted((c for c in select_lots(read, LotQuery.parse(LOTS, None, 500.0)) if not c.skipped),
                     key=lambda c: -c.area_m2)[:n_lots]  # fmt: skip
    ids = {c.lot_id for c in largest}
    # a bbox per lot is not a selection by id: select them by their 10th-largest area instead
    min_area = min(c.area_m2 for c in largest)
    query = LotQuery.parse(LOTS, None, min_area - 1e-6)
    config = SiteConfig(resolution_m=BATCH_RESOLUTION_M)
    request = BatchRequest(prompt, refine=True, generations=generations)
    runs: dict[str, dict] = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "helsinki"
            t0 = time.perf_counter()
            result = run_batch(HELSINKI, query, request, out, config, ClusterSpec(workers=workers))
            rows = _summary(out)
        runs[str(workers)] = {"lots_s": round(result["timings_s"]["lots"], 2),
                              "batch_wall_s": round(result["timings_s"]["total"], 2),
                              "cluster_start_s": round(result["timings_s"]["cluster_start"], 2),
                              "wall_s_with_start": round(time.perf_counter() - t0, 2),
                              "rows": rows}  # fmt: skip
        print(
            json.dumps({"workers": workers, **{k: v for k, v in runs[str(workers)].items() if k != "rows"}}),
            file=sys.stderr,
            flush=True,
        )  # partial figures of a long run
    one, two = runs["1"], runs["2"]
    same = [{k: v for k, v in r.items() if k != "wall_s"} for r in one["rows"]] == [
        {k: v for k, v in r.items() if k != "wall_s"} for r in two["rows"]
    ]
    return {
        "lots": sorted(ids), "generations": generations,
        "workers_1": {k: v for k, v in one.items() if k != "rows"},
        "workers_2": {k: v for k, v in two.items() if k != "rows"},
        "speed_up_lots": round(one["lots_s"] / two["lots_s"], 3),
        "speed_up_batch": round(one["batch_wall_s"] / two["batch_wall_s"], 3),
        "same_summary_1_vs_2_workers": same,
        "per_lot": [{"lot_id": r["lot_id"], "name": r["name"], "area_m2": r["area_m2"], "status": r["status"],
                     "reason": r["reason"], "plants": r["plants"], "prior_cost": r["prior_cost"],
                     "refined_cost": r["refined_cost"], "cost_ratio": r["cost_ratio"], "wall_s": r["wall_s"]}
                    for r in two["rows"]],
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--prompt", default="shrub borders along the paths")
    parser.add_argument("--refine-prompt", default="picturesque")
    parser.add_argument("--refine-lots", type=int, default=10)
    parser.add_argument("--generations", type=int, default=20)
    parser.add_argument("--skip-refine", action="store_true")
    args = parser.parse_args()
    out: dict = {"machine_cpus": os.cpu_count(), "load_before": _load(), "machine_before": _machine()}
    out["placement"] = placement(args.prompt)
    if not args.skip_refine:
        out["refinement"] = refinement(args.refine_prompt, args.refine_lots, args.generations)
    out["load_after"] = _load()
    out["machine_after"] = _machine()
    print(json.dumps(out, indent=2, ensure_ascii=False))


if __name__ == "__main__":
    main()
