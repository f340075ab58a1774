"""The pictures of ``greenscapes evaluate``, drawn from an evaluation's own view buffers.

Every picture is drawn with PIL (legends, skyline lines, axes, colour bars and captions included);
matplotlib is imported only for its colour-map tables, and no figure is made. Every PNG is written
without metadata, so the same evaluation gives the same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from greenscapes.evaluate import Evaluator, Metrics
from greenscapes.scene import Scene


def evaluate_pictures(
    stage: Path, evaluator: Evaluator, scene: Scene, result: Metrics, target: tuple[float, ...] | None
) -> None:
    """Write into ``stage``, per viewpoint, ``fisheye_K.png`` (segmentation | shaded),
    ``eye_K.png`` (segmentation with the skyline and its target) and ``eye_K_shaded.png``; and
    ``path_shade.png`` and ``acoustic.png`` (none without a noise source), from the evaluation's own
    view buffers."""
    from PIL import Image

    from greenscapes.report.acoustic_plots import acoustic_slice_picture
    from greenscapes.report.legend import save_png
    from greenscapes.report.plots import eye_level_picture, fisheye_pair_picture
    from greenscapes.report.shade_plots import path_shade_picture
    from greenscapes.report.shaded_views import shaded_view
    from greenscapes.sim.raycast import RayGeometry
    from greenscapes.sim.skyline import detrend, skyline_profile, target_profile, user_target
    from greenscapes.sim.views import eye_level_rays, fisheye_rays

    vp, views = evaluator.static.viewpoints, evaluator.config.views
    geom = RayGeometry.from_scene(scene, buildings=evaluator.buildings)
    lib = evaluator.static.library
    foliage = np.array([lib.species[j].foliage_rgb for j in scene.species], dtype=float).reshape(-1, 3)
    plant_class = np.asarray(scene.cls, dtype=np.int64)
    sun = evaluator.sun.vectors[int(np.argmax(evaluator.sun.elevation_deg))]
    dirs, valid, _ = fisheye_rays(views.fisheye_px, views.projection)
    for i, (xy, az, b) in enumerate(zip(vp.xy_m, vp.azimuth_deg, result.buffers, strict=True)):
        origin = np.array([xy[0], xy[1], vp.eye_height_m])
        inside = valid.reshape(b["fisheye_cls"].shape)
        shaded = shaded_view(b, "fisheye", dirs, origin, geom, foliage, sun)
        shaded[~inside] = 255
        svf = result.per_view[i]["svf"]
        fisheye_title = f"viewpoint {i}: upward fisheye, sky view factor {svf:.2f}"
        fisheye_pair_picture(
            b["fisheye_cls"], b["fisheye_instance"], shaded, inside, stage / f"fisheye_{i}.png",
            title=fisheye_title, plant_class=plant_class,
        )  # fmt: skip
        y = skyline_profile(b["eye_cls"])
        goal = target_profile(y) if target is None else detrend(user_target(np.asarray(target), y.size))
        title = _eye_title(i, float(az), result.per_view[i])
        eye_level_picture(b["eye_cls"], b["eye_instance"], y, y - detrend(y) + goal, stage / f"eye_{i}.png",
                          title=title, plant_class=plant_class)  # fmt: skip
        eye = eye_level_rays(views.eye_px[0], views.eye_px[1], views.hfov_deg, float(az))
        save_png(
            Image.fromarray(shaded_view(b, "eye", eye, origin, geom, foliage, sun)),
            stage / f"eye_{i}_shaded.png",
        )
    v = result.values
    title = f"biomass {v['biomass_kg']:,.0f} kg in {len(scene)} plants"
    path_shade_picture(result.shade, scene, stage / "path_shade.png", title=title)
    mean = v.get("acoustic_db_mean")  # None: no receivers (NaN, not the mean of nothing)
    if result.acoustic is not None:  # None: no noise source on the site
        acoustic_slice_picture(result.acoustic, stage / "acoustic.png",
                               arithmetic_mean_db=math.nan if mean is None else float(mean))  # fmt: skip


def _eye_title(i: int, azimuth_deg: float, view: dict[str, float]) -> str:
    """The eye-level picture's title: the viewpoint, its direction and its view metrics."""
    names = {"svf": "sky view factor", "skyline_flatness": "skyline flatness", "skyline_fit": "skyline fit"}
    metrics = ", ".join(f"{words} {view[key]:.2f}" for key, words in names.items() if key in view)
    return f"viewpoint {i}, looking {azimuth_deg:.0f}° from north: {metrics}"
