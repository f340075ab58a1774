"""Run the method paper's experiments and write docs/RESULTS.md with its figures under docs/results/.

    python experiments/run.py [--quick] [--out DIR] [--executor processes|serial] [--workers N] [NAME ...]

NAME: any of robustness, ablation, objectives, styles, surrogates, acoustics, runtime (default: all,
in that order). Each experiment writes ``DIR/results/NAME.json`` and its figures; RESULTS.md is then
rendered from every record in ``DIR/results/``, so an experiment run alone updates its section and
keeps the others. A killed run, restarted with the same command, resumes each experiment after its
last finished unit (``common.Units``). ``--quick`` runs every experiment small (N = 2, a few
generations: the CI test). The wall time of the invocation is printed and written into RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from types import ModuleType

sys.path.insert(0, str(Path(__file__).resolve().parent))

import ablation
import acoustic_belt
import objectives
import render
import robustness
import runtime
import styles
import surrogates
from common import plain
from context import Context

EXPERIMENTS: dict[str, ModuleType] = {
    "robustness": robustness,
    "ablation": ablation,
    "objectives": objectives,
    "styles": styles,
    "surrogates": surrogates,
    "acoustics": acoustic_belt,
    "runtime": runtime,
}
DOCS = Path(__file__).resolve().parents[1] / "docs"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="experiments/run.py", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME")
    parser.add_argument("--quick", action="store_true", help="every experiment small (the CI test)")
    parser.add_argument("--out", type=Path, default=DOCS, help="folder of RESULTS.md (default: docs/)")
    parser.add_argument("--executor", default="processes", choices=("processes", "serial"))
    parser.add_argument("--workers", type=int)
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in EXPERIMENTS]
    if unknown:
        print(
            f"experiments/run.py: unknown experiment {unknown[0]!r}; choose from {', '.join(EXPERIMENTS)}",
            file=sys.stderr,
        )
        return 2
    ctx = Context(args.out, args.quick, args.executor, args.workers)
    t0 = time.perf_counter()
    walls = {}
    for name in args.names or list(EXPERIMENTS):
        t = time.perf_counter()
        print(f"{name} …", file=sys.stderr, flush=True)
        record = EXPERIMENTS[name].run(ctx)
        walls[name] = time.perf_counter() - t
        record |= {"wall_s": walls[name], "quick": args.quick}
        ctx.save(EXPERIMENTS[name].NAME, plain(record))
        print(f"{name}: {walls[name]:.0f} s", file=sys.stderr, flush=True)
    total = time.perf_counter() - t0
    ctx.save("run", {"wall_s": total, "experiments": walls, "quick": args.quick})
    path = render.write(ctx)
    print(
        json.dumps(
            {
                "results": str(path),
                "wall_s": round(total, 1),
                "experiments_s": {k: round(v, 1) for k, v in walls.items()},
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
