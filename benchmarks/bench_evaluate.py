"""Time one full evaluation (views + shade + acoustics + biomass) per scene on one core; prints JSON.

    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_evaluate.py

Scenes: the demo site (Vanha kirkkopuisto) with the agroecological proposal (~300 instances, target
:data:`TARGETS_S`), and Kaisaniemen puisto (from ../shared/data, or $GREENSCAPES_SHARED_DATA) with its
proposal for the README's prompt ("picturesque clumps and open lawns"). Both seed 0. The Evaluator is
built once (its site-only set-up is timed apart), warmed up with one call (numba caches), then
:meth:`Evaluator.evaluate` is timed ``--repeat`` times; medians of the whole call and of each stage;
and :meth:`Evaluator.values` (the values-only mode of the refinement loop), ``--repeat`` times.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from greenscapes.config import SiteConfig
from greenscapes.evaluate import Evaluator
from greenscapes.layout.styles import resolve_style
from greenscapes.pipeline import load_site, style_scene
from greenscapes.scene import Scene

SHARED = Path(
    os.environ.get("GREENSCAPES_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
HELSINKI = SHARED / "osm" / "helsinki_center.osm.pbf"
#: Targets of the issue for one evaluation [s].
TARGETS_S = {"vanha_kirkkopuisto": 0.150, "kaisaniemi": 0.600}


def _scene(path: Path | None, lot: str | None, prompt: str) -> Scene:
    return style_scene(load_site(path, lot, SiteConfig()), resolve_style(prompt).style.name, repaired=True)


def _bench(name: str, scene: Scene, repeat: int) -> dict[str, object]:
    t0 = time.perf_counter()
    evaluator = Evaluator(scene.static)
    setup_s = time.perf_counter() - t0
    evaluator.evaluate(scene)
    totals, stages = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        m = evaluator.evaluate(scene)
        totals.append(time.perf_counter() - t0)
        stages.append(m.timings_s)
    total = statistics.median(totals)
    lean = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        values = evaluator.values(scene)
        lean.append(time.perf_counter() - t0)
    assert values == m.values
    return {
        "site": name,
        "instances": len(scene),
        "setup_s": round(setup_s, 3),
        "evaluate_s": round(total, 4),
        "values_s": round(statistics.median(lean), 4),
        "stages_s": {k: round(statistics.median(s[k] for s in stages), 4) for k in stages[0]},
        "target_s": TARGETS_S[name],
        "within_target": total <= TARGETS_S[name],
        "metrics": {k: None if v is None else round(v, 4) for k, v in m.values.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    runs = [
        _bench("vanha_kirkkopuisto", _scene(None, None, "agroecological"), args.repeat),
        _bench(
            "kaisaniemi",
            _scene(HELSINKI, "relation/6627217", "picturesque clumps and open lawns"),
            args.repeat,
        ),
    ]
    print(json.dumps(runs, indent=2))


if __name__ == "__main__":
    main()
