"""What the refinement achieves, run through ``greenscapes design`` as a user runs it; prints JSON.

    python benchmarks/bench_refine.py [--generations 100] [--seeds 0,1,2,3,4] [--sites demo,kaisaniemi]
        [--presets] [--executor processes] [--keep DIR]

- ``targets`` on every site and seed: the prior's and the refined cost and their ratio (the issue's
  bar: refined ≤ 0.25 × prior on every seed; the method's paper reports 0.40 → 0.05), the terms of
  both, the generation of the best and the wall time of the command.
- ``--presets``: every dominant-term preset on the demo site (seed 0): the preset's dominant term
  (the metric it raises, lowers or pulls to a target) prior vs refined, its change relative to the
  prior's value, and the substitutions in history.csv (the bar: 10 % of the prior's value, or
  1 dB / 0.02 SVF, the right way).

Each run writes its folder under ``--keep`` (default: a temporary folder, removed).
Kaisaniemen puisto is read from ``../shared/data/osm/helsinki_center.osm.pbf`` (relation 6627217).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from greenscapes.optimize.objective import presets

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "osm"
SITES = {
    "demo": [],
    "kaisaniemi": [str(SHARED / "helsinki_center.osm.pbf"), "--lot", "relation/6627217"],
}
PROMPT = "picturesque clumps and open lawns"
#: The metric each dominant-term preset moves, and the way (+1 up, −1 down), from its TOML.
DOMINANT = {
    "skyline-sine": ("skyline_fit", 1),
    "open-sky": ("svf", 1),
    "least-shade": ("path_shade", -1),
    "shade-paths": ("path_shade", 1),
    "quiet": ("acoustic_db_mean", 1),
    "most-biomass": ("biomass_t_per_ha", 1),
}
#: Absolute moves that count as enough when 10 % of the prior's value is more (the issue's bar).
ABSOLUTE = {"acoustic_db_mean": 1.0, "svf": 0.02}


def design(site: str, seed: int, preset: str, generations: int, executor: str, out: Path) -> dict:
    """One ``greenscapes design`` run; its metrics.json with the wall time and history.csv rows."""
    cmd = [sys.executable, "-m", "greenscapes", "design", *SITES[site], "--prompt", PROMPT, "--seed",
           str(seed), "--preset", preset, "--generations", str(generations), "--executor", executor, "-q",
           "--out", str(out), "--overwrite"]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    record = json.loads((out / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "history.csv").open()))
    return {"record": record, "rows": rows, "wall_s": round(wall, 1)}


def targets_runs(sites: list[str], seeds: list[int], generations: int, executor: str, keep: Path) -> list:
    """The targets preset per site and seed."""
    out = []
    for site in sites:
        for seed in seeds:
            run = design(site, seed, "targets", generations, executor, keep / f"{site}_targets_s{seed}")
            prior, refined = run["record"]["prior"], run["record"]["refined"]
            out.append({
                "site": site, "seed": seed, "instances": prior["instances"],
                "search_dimension": run["record"]["search_dimension"],
                "prior_cost": round(prior["cost"], 4), "refined_cost": round(refined["cost"], 4),
                "ratio": round(refined["cost"] / prior["cost"], 3) if prior["cost"] else None,
                "best_generation": refined["generation"],
                "prior_terms": {k: round(v, 4) for k, v in prior["terms"].items()},
                "refined_terms": {k: round(v, 4) for k, v in refined["terms"].items()},
                "substitutions": int(run["rows"][-1]["substitutions"]), "wall_s": run["wall_s"],
            })  # fmt: skip
            print(json.dumps(out[-1]), file=sys.stderr, flush=True)
    return out


def preset_runs(generations: int, executor: str, keep: Path) -> list:
    """Every dominant-term preset on the demo site, seed 0."""
    out = []
    assert set(DOMINANT) <= set(presets()), "a preset was renamed"
    for preset, (metric, way) in DOMINANT.items():
        run = design("demo", 0, preset, generations, executor, keep / f"demo_{preset}")
        before = run["record"]["prior"]["metrics"][metric]
        after = run["record"]["refined"]["metrics"][metric]
        change = after - before
        needed = min(0.1 * abs(before), ABSOLUTE.get(metric, float("inf")))
        out.append({
            "preset": preset, "metric": metric, "prior": round(before, 4), "refined": round(after, 4),
            "change": round(change, 4), "relative_change": round(change / before, 3) if before else None,
            "needed": round(way * needed, 4), "moved_enough": bool(way * change >= needed),
            "substitutions": int(run["rows"][-1]["substitutions"]), "wall_s": run["wall_s"],
        })  # fmt: skip
        print(json.dumps(out[-1]), file=sys.stderr, flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--generations", type=int, default=100)
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--sites", default="demo,kaisaniemi")
    parser.add_argument("--presets", action="store_true")
    parser.add_argument("--executor", default="processes")
    parser.add_argument("--keep", type=Path)
    args = parser.parse_args()
    keep = args.keep or Path(tempfile.mkdtemp(prefix="bench_refine_"))
    t0 = time.perf_counter()
    result: dict = {"load_before": [round(v, 2) for v in os.getloadavg()], "generations": args.generations}
    seeds = [int(s) for s in args.seeds.split(",") if s]
    sites = [s for s in args.sites.split(",") if s]
    result["targets"] = targets_runs(sites, seeds, args.generations, args.executor, keep)
    result["worst_ratio"] = {s: max(r["ratio"] for r in result["targets"] if r["site"] == s) for s in sites}
    if args.presets:
        result["presets"] = preset_runs(args.generations, args.executor, keep)
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    result["load_after"] = [round(v, 2) for v in os.getloadavg()]
    if args.keep is None:
        shutil.rmtree(keep)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
