"""Time the refinement of ``greenscapes design``; prints JSON.

    python benchmarks/bench_design.py [--style picturesque] [--generations 10] [--executors serial,processes]
        [--full]

Per executor: the site set-up (load, propose, repair, Evaluator, prior scored), the executor's
start, the wall time of each generation (median, min, max) and where a generation's time goes
(ask + decode, the batch of evaluations, tell), for the demo site's README prompt (picturesque) by
default. ``--full`` also runs 100 generations on the processes executor, set-up included (the
issue's 3-minute budget), and the agroecological style (313 instances on Vanha, n ≈ 2,500).
Run on a quiet machine; the load average is reported before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from greenscapes.config import SiteConfig
from greenscapes.evaluate import Evaluator, EvaluatorConfig
from greenscapes.layout.repair import RepairField
from greenscapes.optimize.encoding import Encoding
from greenscapes.optimize.objective import preset
from greenscapes.optimize.refine import RefineConfig, start, step
from greenscapes.parallel import EvaluationJob, make_executor
from greenscapes.pipeline import load_site, style_scene


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def run(style: str, executor: str, generations: int, workers: int | None) -> dict:
    """One timed refinement."""
    t0 = time.perf_counter()
    loaded = load_site(None, None, SiteConfig())
    prior = style_scene(loaded, style, 0, repaired=True)
    evaluator = Evaluator(prior.static, EvaluatorConfig())
    evaluator.anchor(prior)
    prior_metrics = dict(evaluator.evaluate(prior).values)
    encoding = Encoding.of(prior, RepairField.from_masks(loaded.masks))
    objective = preset("targets")
    config = RefineConfig(generations=generations, seed=0)
    search = start(encoding, objective, prior_metrics, config)
    setup_s = time.perf_counter() - t0
    job = EvaluationJob.of(
        prior, None, None, SiteConfig(), EvaluatorConfig(), encoding.index, evaluator.fingerprint
    )
    t1 = time.perf_counter()
    pool = make_executor(executor, job, workers)
    pool.evaluate(
        [encoding.decode(encoding.theta0())] * (workers or os.cpu_count() or 1)
    )  # warm every worker
    start_s = time.perf_counter() - t1
    batch_s: list[float] = []

    def timed(decoded):
        t = time.perf_counter()
        out = pool.evaluate(decoded)
        batch_s.append(time.perf_counter() - t)
        return out

    rows = [step(search, encoding, objective, timed, config) for _ in range(generations)]
    pool.close()
    walls = [r["wall_s"] for r in rows]
    return {
        "style": style,
        "executor": executor,
        "workers": workers or os.cpu_count(),
        "instances": len(prior),
        "dimension": encoding.dimension,
        "population": int(search.es.popsize),
        "setup_s": round(setup_s, 3),
        "executor_start_s": round(start_s, 3),
        "generation_s": {
            "median": round(statistics.median(walls), 3),
            "min": round(min(walls), 3),
            "max": round(max(walls), 3),
        },
        "evaluation_batch_s_median": round(statistics.median(batch_s), 3),
        "ask_decode_tell_s_median": round(
            statistics.median(w - b for w, b in zip(walls, batch_s, strict=True)), 3
        ),
        "total_s": round(time.perf_counter() - t0, 2),
        "prior_cost": round(objective.cost(prior_metrics), 4),
        "best_cost": round(search.best.cost, 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--style", default="picturesque")
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--executors", default="serial,processes")
    parser.add_argument("--workers", type=int)
    parser.add_argument("--full", action="store_true")
    args = parser.parse_args()
    out: dict = {"load_before": _load(), "cpus": os.cpu_count(), "runs": []}
    for executor in args.executors.split(","):
        out["runs"].append(run(args.style, executor, args.generations, args.workers))
    medians = {r["executor"]: r["generation_s"]["median"] for r in out["runs"]}
    if "serial" in medians and "processes" in medians:
        out["speedup_processes_over_serial"] = round(medians["serial"] / medians["processes"], 2)
    if args.full:
        out["demo_100_generations"] = run(args.style, "processes", 100, args.workers)
        out["agroecological"] = run("agroecological", "processes", args.generations, args.workers)
    out["load_after"] = _load()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
