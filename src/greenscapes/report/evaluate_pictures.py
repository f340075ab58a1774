"""The pictures of ``greenscapes evaluate``, drawn from an evaluation's own view buffers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from greenscapes.evaluate import Evaluator, Metrics
from greenscapes.scene import Scene


def evaluate_pictures(
    stage: Path, evaluator: Evaluator, scene: Scene, result: Metrics, target: tuple[float, ...] | None
) -> None:
    """Write into ``stage``, per viewpoint, ``fisheye_K.png`` (segmentation | shaded),
    ``eye_K.png`` (segmentation with the skyline and its target) and ``eye_K_shaded.png``; and
    ``path_shade.png`` and ``acoustic.png``, from the evaluation's own view buffers."""
    from PIL import Image

    from greenscapes.report.acoustic_plots import acoustic_slice_picture
    from greenscapes.report.plots import eye_level_picture, segmentation_picture
    from greenscapes.report.shade_plots import path_shade_picture
    from greenscapes.report.shaded_views import shaded_view
    from greenscapes.sim.raycast import RayGeometry
    from greenscapes.sim.skyline import detrend, skyline_profile, target_profile, user_target
    from greenscapes.sim.views import eye_level_rays, fisheye_rays

    vp, views = evaluator.static.viewpoints, evaluator.config.views
    geom = RayGeometry.from_scene(scene, buildings=evaluator.buildings)
    lib = evaluator.static.library
    foliage = np.array([lib.species[j].foliage_rgb for j in scene.species], dtype=float).reshape(-1, 3)
    sun = evaluator.sun.vectors[int(np.argmax(evaluator.sun.elevation_deg))]
    dirs, valid, _ = fisheye_rays(views.fisheye_px, views.projection)
    for i, (xy, az, b) in enumerate(zip(vp.xy_m, vp.azimuth_deg, result.buffers, strict=True)):
        origin = np.array([xy[0], xy[1], vp.eye_height_m])
        seg = segmentation_picture(b["fisheye_cls"], b["fisheye_instance"])
        shaded = shaded_view(b, "fisheye", dirs, origin, geom, foliage, sun)
        shaded[~valid.reshape(seg.shape[:2])] = 255
        Image.fromarray(np.concatenate([seg, shaded], axis=1)).save(stage / f"fisheye_{i}.png")
        y = skyline_profile(b["eye_cls"])
        goal = target_profile(y) if target is None else detrend(user_target(np.asarray(target), y.size))
        title = f"viewpoint {i}: SVF {result.per_view[i]['svf']:.2f}"
        eye_level_picture(b["eye_cls"], b["eye_instance"], y, y - detrend(y) + goal, stage / f"eye_{i}.png",
                          title=title)  # fmt: skip
        eye = eye_level_rays(views.eye_px[0], views.eye_px[1], views.hfov_deg, float(az))
        Image.fromarray(shaded_view(b, "eye", eye, origin, geom, foliage, sun)).save(
            stage / f"eye_{i}_shaded.png"
        )
    v = result.values
    title = f"biomass {v['biomass_kg']:,.0f} kg in {len(scene)} instances"
    path_shade_picture(result.shade, scene, stage / "path_shade.png", title=title)
    title = f"excess attenuation at 2 m, energy mean {v['acoustic_db']:.2f} dB"
    acoustic_slice_picture(result.acoustic, stage / "acoustic.png", title=title)
