"""``greenscapes evaluate``: every surrogate of a layout on its site, with pictures."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenscapes.config import SiteConfig
from greenscapes.errors import InputError
from greenscapes.export.manifest import manifest
from greenscapes.export.outdir import check_output_dir, staged_output, write_json
from greenscapes.pipeline.site import load_site


@dataclass(frozen=True)
class EvaluateRequest:
    """What ``greenscapes evaluate`` asks for besides the site: the layout, an optional skyline
    target profile file, an optional source point (x_m, y_m) and an optional date (ISO)."""

    layout: Path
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


def run_evaluate(
    request: EvaluateRequest, path: Path | None, lot: str | None, out_dir: Path, config: SiteConfig
) -> dict[str, Any]:
    """``greenscapes evaluate``: every surrogate of a layout on its site (metrics.json) and the
    pictures: per viewpoint the fisheye and eye-level views (segmentation and shaded), the path-shade
    map and the acoustic ear-height slice."""
    from greenscapes.evaluate import Evaluator, EvaluatorConfig
    from greenscapes.layout.from_layout import read_layout
    from greenscapes.layout.viewpoints import choose_viewpoints
    from greenscapes.plants.species import load_library
    from greenscapes.report.evaluate_pictures import evaluate_pictures
    from greenscapes.scene import StaticScene
    from greenscapes.sim.sun import SunConfig

    check_output_dir(out_dir)
    target = None if request.skyline_target is None else read_profile(request.skyline_target)
    loaded = load_site(path, lot, config)
    static = StaticScene(
        loaded.site, loaded.masks, choose_viewpoints(loaded.site, loaded.masks), load_library()
    )
    scene = read_layout(request.layout, static)
    eval_config = EvaluatorConfig(sun=SunConfig(date=request.date), source_m=request.source_m,
                                  skyline_target=target)  # fmt: skip
    evaluator = Evaluator(static, eval_config)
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
    with staged_output(out_dir) as stage:
        evaluate_pictures(stage, evaluator, scene, result, target)
        write_json(stage / "metrics.json", metrics)
        write_json(
            stage / "manifest.json", manifest("evaluate", {"site": config, "evaluator": eval_config}, inputs)
        )
    return metrics
