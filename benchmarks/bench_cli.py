"""Whole-process wall time of the cold commands on the demo site; prints JSON.

    python benchmarks/bench_cli.py [--repeat 5] [--threads both|default|one] [--no-profile]

Commands, each in a fresh process (the ``greenscapes`` script of this interpreter, else
``python -m greenscapes``), one warm-up run of each first (numba's and greenscapes' disk caches,
the page cache), then ``--repeat`` timed runs:

- ``propose --prompt "picturesque clumps and open lawns" --out TMP``
- ``evaluate TMP/layout.geojson --out TMP2``
- ``site --out TMP3``

``--threads one`` runs them with ``NUMBA_NUM_THREADS=OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=1``,
``default`` with the environment as it is, ``both`` (the default) one after the other. Per
command: the runs [s], their median and min, the target (:data:`TARGETS_S`), and the load average
before and after (other processes on the machine lengthen the runs). Then, per command, a breakdown
from one profiled run in the same environment: the imports from ``python -X importtime`` (total
self time and the heaviest top-level packages, with the greenscapes module that first pulled each
in), and the cumulative time of each stage function from a ``cProfile`` run (:data:`STAGES`; a
stage includes the modules it imports lazily; cProfile slows Python-heavy code, so read the shares,
not the absolute values, and ``profiled_wall_s`` for scale).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import os
import pstats
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

PROMPT = "picturesque clumps and open lawns"
#: Targets for the median wall time [s], caches warm.
TARGETS_S = {"propose": 3.0, "evaluate": 4.0, "site": None}
ONE_THREAD = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
#: Stage functions per command: (label, module, qualified name); indented labels (leading blanks)
#: are parts of the stage above. Missing functions are skipped.
STAGES: dict[str, list[tuple[str, str, str]]] = {
    "propose": [
        ("site", "greenscapes.pipeline.site", "load_site"),
        ("proposals", "greenscapes.pipeline.propose", "_propose_instances"),
        ("viewpoints", "greenscapes.layout.viewpoints", "choose_viewpoints"),
        ("repair field", "greenscapes.layout.repair", "RepairField.from_masks"),
        ("repair and scene", "greenscapes.pipeline.propose", "_build"),
        ("writing site files", "greenscapes.pipeline.site", "write_site"),
        ("writing proposal files", "greenscapes.pipeline.propose", "_write_proposal"),
        ("  scene.glb", "greenscapes.export.gltf", "write_scene_glb"),
        ("  overlay picture", "greenscapes.export.pictures", "overlay_picture"),
    ],
    "evaluate": [
        ("site", "greenscapes.pipeline.site", "load_site"),
        ("viewpoints", "greenscapes.layout.viewpoints", "choose_viewpoints"),
        ("evaluator set-up", "greenscapes.evaluate", "Evaluator.__init__"),
        ("  sun path", "greenscapes.sim.sun", "site_sun_path"),
        ("  shade set-up", "greenscapes.sim.shade", "ShadeModel.__init__"),
        ("  acoustic set-up", "greenscapes.sim.acoustics", "AcousticModel.__init__"),
        ("evaluation", "greenscapes.evaluate", "Evaluator.evaluate"),
        ("pictures", "greenscapes.report.evaluate_pictures", "evaluate_pictures"),
        ("writing json", "greenscapes.export.outdir", "write_json"),
    ],
    "site": [
        ("site", "greenscapes.pipeline.site", "load_site"),
        ("writing", "greenscapes.pipeline.site", "write_site"),
    ],
}


def _command() -> list[str]:
    script = Path(sys.executable).with_name("greenscapes")
    return [str(script)] if script.exists() else [sys.executable, "-m", "greenscapes"]


def _argv(name: str, tmp: Path) -> list[str]:
    return {
        "propose": ["propose", "-q", "--prompt", PROMPT, "--out", str(tmp / "p")],
        "evaluate": ["evaluate", "-q", str(tmp / "p" / "layout.geojson"), "--out", str(tmp / "e")],
        "site": ["site", "-q", "--out", str(tmp / "s")],
    }[name]


def _run(argv: list[str], env: dict[str, str], out: Path, prefix: list[str] | None = None) -> float:
    """Wall time [s] of one run; the output folder is removed first (every run writes anew)."""
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    done = subprocess.run([*(prefix or _command()), *argv], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({done.returncode}):\n{done.stderr}")
    return wall


def _out_of(argv: list[str]) -> Path:
    return Path(argv[argv.index("--out") + 1])


def _imports(argv: list[str], env: dict[str, str], top: int = 12) -> dict[str, Any]:
    """Total import self time and the heaviest top-level packages, from ``-X importtime``."""
    shutil.rmtree(_out_of(argv), ignore_errors=True)
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "greenscapes", *argv], env=env,
                          capture_output=True, text=True, check=True)  # fmt: skip
    rows = []
    for line in done.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if m:
            rows.append((int(m[1]), int(m[2]), len(m[3]) // 2, m[4]))
    # post-order: a row's parent is the next row with a smaller depth
    parent: list[int | None] = [None] * len(rows)
    pending: list[int] = []
    for i, (_, _, depth, _) in enumerate(rows):
        while pending and rows[pending[-1]][2] > depth:
            parent[pending.pop()] = i
        pending.append(i)
    packages: dict[str, float] = {}
    via: dict[str, tuple[float, str]] = {}
    for i, (_, cumulative, _, name) in enumerate(rows):
        package = name.split(".")[0]
        p = parent[i]
        if package == "greenscapes" or (p is not None and rows[p][3].split(".")[0] == package):
            continue
        packages[package] = packages.get(package, 0.0) + cumulative / 1e6
        j: int | None = i
        while j is not None and not rows[j][3].startswith("greenscapes"):
            j = parent[j]
        if cumulative / 1e6 > via.get(package, (-1.0, ""))[0]:
            via[package] = (cumulative / 1e6, rows[j][3] if j is not None else "-")
    heaviest = sorted(packages.items(), key=lambda kv: -kv[1])[:top]
    return {
        "imports_s": round(sum(r[0] for r in rows) / 1e6, 3),
        "heaviest": {k: {"s": round(v, 3), "via": via[k][1]} for k, v in heaviest},
    }


def _code_key(module: str, qualname: str) -> tuple[str, int, str] | None:
    try:
        obj: Any = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        return None
    code = inspect.unwrap(obj).__code__
    return (code.co_filename, code.co_firstlineno, code.co_name)


def _stages(name: str, argv: list[str], env: dict[str, str]) -> dict[str, Any]:
    """Cumulative time of each stage function in one cProfile run."""
    with tempfile.TemporaryDirectory() as tmp:
        prof = Path(tmp) / "run.prof"
        wall = _run(argv, env, _out_of(argv), [sys.executable, "-m", "cProfile", "-o", str(prof), "-m",
                                                "greenscapes"])  # fmt: skip
        stats: Any = pstats.Stats(str(prof)).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    by_name = {(Path(f).name, n): v for (f, _, n), v in stats.items() if f.startswith("<frozen")}
    imports = by_name.get(("<frozen importlib._bootstrap>", "_find_and_load"))
    out: dict[str, Any] = {"profiled_wall_s": round(wall, 3)}
    if imports is not None:
        out["imports_s"] = round(imports[3], 3)
    for label, module, qualname in STAGES[name]:
        key = _code_key(module, qualname)
        if key is not None and key in stats:
            out[label] = round(stats[key][3], 3)
    return out


def bench(repeat: int, env: dict[str, str], profile: bool) -> dict[str, Any]:
    """Warm-up and timed runs of the three commands in ``env``; optionally their breakdowns."""
    result: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        names = ("propose", "evaluate", "site")
        for name in names:  # warm-up, in order: evaluate reads propose's layout
            _run(_argv(name, tmp), env, _out_of(_argv(name, tmp)))
        for name in names:
            argv = _argv(name, tmp)
            load_before = os.getloadavg()[0]
            runs = [_run(argv, env, _out_of(argv)) for _ in range(repeat)]
            median = statistics.median(runs)
            target = TARGETS_S[name]
            result[name] = {
                "argv": ["greenscapes", *argv],
                "runs_s": [round(r, 3) for r in runs],
                "median_s": round(median, 3),
                "min_s": round(min(runs), 3),
                "target_s": target,
                "within_target": None if target is None else median <= target,
                "loadavg_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
            }
        if profile:
            for name in names:
                argv = _argv(name, tmp)
                result[name]["breakdown"] = {
                    "imports": _imports(argv, env),
                    "stages_s": _stages(name, argv, env),
                }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--threads", choices=("both", "default", "one"), default="both")
    parser.add_argument("--no-profile", dest="profile", action="store_false")
    args = parser.parse_args()
    envs = {"default": dict(os.environ), "one": dict(os.environ) | ONE_THREAD}
    chosen = ("default", "one") if args.threads == "both" else (args.threads,)
    out = {
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
        "command": _command(),
        "cache_dir": os.environ.get("GREENSCAPES_CACHE_DIR"),
        "threads": {
            ("default" if t == "default" else "NUMBA/OMP/OPENBLAS_NUM_THREADS=1"): bench(
                args.repeat, envs[t], args.profile
            )
            for t in chosen
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
