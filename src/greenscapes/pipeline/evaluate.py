"""``greenscapes evaluate``: every surrogate of a layout on its site, with pictures."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenscapes.errors import InputError
from greenscapes.export.manifest import manifest
from greenscapes.export.outdir import check_output_dir, staged_output, write_json
from greenscapes.pipeline.binding import BINDING_KEY, resolve_site
from greenscapes.pipeline.site import LoadedSite, load_site
from greenscapes.progress import QUIET, Progress


@dataclass(frozen=True)
class EvaluateRequest:
    """What ``greenscapes evaluate`` asks for: the layout; its site, lot and margin when the layout
    records none (or to check the recorded ones); an optional skyline target profile file, source
    point (x_m, y_m) and date (ISO)."""

    layout: Path
    site: Path | None = None
    lot: str | None = None
    margin_m: float | None = None
    skyline_target: Path | None = None
    source_m: tuple[float, float] | None = None
    date: str | None = None


def read_profile(path: Path) -> tuple[float, ...]:
    """Numbers from a text file (separated by commas, blanks or new lines) or a JSON list."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read the target profile ({exc.strerror})") from None
    try:
        values = json.loads(text) if text.lstrip().startswith("[") else text.replace(",", " ").split()
        numbers = tuple(float(v) for v in values)
    except (ValueError, TypeError):
        raise InputError(f"{path}: the target profile must be a list of numbers") from None
    if len(numbers) < 2 or not all(math.isfinite(v) for v in numbers):
        raise InputError(f"{path}: the target profile needs at least two finite numbers")
    return numbers


def _check_source(request: EvaluateRequest, loaded: LoadedSite) -> None:
    """``--source`` must lie within the site (lot + margin)."""
    if request.source_m is None:
        return
    x, y = request.source_m
    x0, y0, x1, y1 = loaded.site.bounds_m
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        raise InputError(
            f"--source ({x:.1f}, {y:.1f}) m lies outside the site: x {x0:.0f} … {x1:.0f} m, "
            f"y {y0:.0f} … {y1:.0f} m in the lot's local frame"
        )


def run_evaluate(
    request: EvaluateRequest, out_dir: Path, overwrite: bool = False, progress: Progress = QUIET
) -> dict[str, Any]:
    """``greenscapes evaluate``: every surrogate of a layout on its own site (metrics.json) and the
    pictures: per viewpoint the fisheye and eye-level views (segmentation and shaded), the
    path-shade map and the acoustic ear-height slice.

    The site comes from the layout's record (:mod:`greenscapes.pipeline.binding`), checked
    against ``request.site`` / ``lot`` / ``margin_m`` when those are given.
    """
    from greenscapes.evaluate import Evaluator, EvaluatorConfig
    from greenscapes.layout.from_layout import layout_scene, read_layout_file
    from greenscapes.layout.viewpoints import choose_viewpoints
    from greenscapes.plants.species import load_library
    from greenscapes.report.evaluate_pictures import evaluate_pictures
    from greenscapes.scene import StaticScene
    from greenscapes.sim.sun import SunConfig

    check_output_dir(out_dir, "evaluate", overwrite)
    target = None if request.skyline_target is None else read_profile(request.skyline_target)
    eval_config = EvaluatorConfig(sun=SunConfig(date=request.date), source_m=request.source_m,
                                  skyline_target=target)  # fmt: skip
    layout = read_layout_file(request.layout)
    bound = resolve_site(request.layout, layout.members.get(BINDING_KEY), request.site, request.lot,
                         request.margin_m)  # fmt: skip
    with progress.step("site and layout read") as info:  # every input is checked in this step
        loaded = load_site(bound.path, bound.lot, bound.config)
        _check_source(request, loaded)
        static = StaticScene(
            loaded.site, loaded.masks, choose_viewpoints(loaded.site, loaded.masks), load_library()
        )
        scene = layout_scene(layout, static)
        info["detail"] = f"{loaded.describe()}; {len(scene)} plants"
    with progress.step("evaluator set up: sun path, shade, acoustic multigrid"):
        evaluator = Evaluator(static, eval_config)
    with progress.step("scene evaluated"):
        result = evaluator.evaluate(scene)
    vp = static.viewpoints
    metrics: dict[str, Any] = result.to_json() | {"instances": len(scene), "viewpoints": [
        {"index": i, "x_m": float(xy[0]), "y_m": float(xy[1]), "azimuth_deg": float(az), **v}
        for i, (xy, az, v) in enumerate(zip(vp.xy_m, vp.azimuth_deg, result.per_view, strict=True))
    ]}  # fmt: skip
    inputs = [
        loaded.site.source,
        request.layout,
        *([request.skyline_target] if request.skyline_target else []),
    ]
    with staged_output(out_dir, "evaluate", overwrite) as stage:
        with progress.step("pictures drawn"):
            evaluate_pictures(stage, evaluator, scene, result, target)
        write_json(stage / "metrics.json", metrics)
        record = manifest("evaluate", {"site": loaded.config, "evaluator": eval_config}, inputs)
        record["site"] = layout.members.get(BINDING_KEY) or {"file": str(loaded.site.source),
                                                             "lot_id": loaded.site.lot_id}  # fmt: skip
        write_json(stage / "manifest.json", record)
    return metrics
