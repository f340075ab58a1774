"""The Evaluator: every surrogate of a scene in one call, with what depends on the site pre-computed.

Built once per site (:class:`Evaluator`): the buildings for the ray caster, the sun path and the
shade model (voxel frame, path cells, building shadows per hour), the acoustic model (grid, source,
receivers, the vegetation-free operator, its multigrid hierarchy and the free-field solution); the
camera rays are cached by :mod:`greenscapes.sim.views`. :meth:`Evaluator.evaluate` then computes,
for one scene:

- views at every viewpoint (:mod:`~greenscapes.sim.views`): sky view factor (fisheye) and the
  skyline flatness, periodicity and target fit (eye level), per viewpoint and as means;
- path shade and shaded fraction (:mod:`~greenscapes.sim.shade`), means over the sun hours;
- acoustic excess attenuation per receiver and its energy mean (:mod:`~greenscapes.sim.acoustics`);
- biomass per instance and in total (:mod:`~greenscapes.sim.biomass`).

The acoustic model keeps the last scene's operator rows as working state, so an Evaluator must not
be shared between threads; give each worker its own.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from greenscapes.scene import Scene, StaticScene
from greenscapes.sim.acoustic_grid import AcousticConfig
from greenscapes.sim.acoustics import DEFAULT_CONFIG, AcousticModel, AcousticResult
from greenscapes.sim.biomass import biomass_kg
from greenscapes.sim.raycast import RayGeometry, site_buildings
from greenscapes.sim.shade import ShadeConfig, ShadeModel, ShadeResult
from greenscapes.sim.sky import sky_view_factor
from greenscapes.sim.skyline import skyline_metrics
from greenscapes.sim.sun import SunConfig, site_sun_path
from greenscapes.sim.views import render_all

#: The headline metrics, in the order of the metrics table and of ``metrics.json``.
METRIC_KEYS: tuple[str, ...] = (
    "svf",
    "skyline_flatness",
    "skyline_periodicity",
    "skyline_fit",
    "path_shade",
    "shaded_fraction",
    "acoustic_db",
    "biomass_kg",
)


@dataclass(frozen=True)
class ViewConfig:
    """Cameras: fisheye size [px] and projection, eye-level (width, height) [px] and horizontal field
    of view [°] (see :mod:`greenscapes.sim.views`)."""

    fisheye_px: int = 256
    eye_px: tuple[int, int] = (512, 128)
    projection: str = "orthographic"
    hfov_deg: float = 90.0


@dataclass(frozen=True)
class EvaluatorConfig:
    """Everything the Evaluator needs besides the site: cameras, sun path, shade and acoustic
    constants, an optional source point (x_m, y_m) and an optional skyline target profile (numbers,
    see :func:`~greenscapes.sim.skyline.user_target`)."""

    views: ViewConfig = field(default_factory=ViewConfig)
    sun: SunConfig = field(default_factory=SunConfig)
    shade: ShadeConfig = field(default_factory=ShadeConfig)
    acoustic: AcousticConfig = DEFAULT_CONFIG
    source_m: tuple[float, float] | None = None
    skyline_target: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Metrics:
    """All terms of one scene.

    Attributes
    ----------
    values
        The headline metrics (:data:`METRIC_KEYS`): means over the viewpoints for the view terms.
    per_view
        Per viewpoint: ``svf``, ``skyline_flatness``, ``skyline_periodicity``,
        ``skyline_wavelength_px``, ``skyline_fit``.
    biomass_per_instance_kg
        (n,) biomass of each instance [kg].
    shade, acoustic
        The full shade and acoustic results (fields for pictures, per hour, per receiver).
    buffers
        The rendered view buffers per viewpoint (:func:`~greenscapes.sim.views.render_viewpoint`).
    timings_s
        Wall time of each stage [s] (``geometry``, ``views``, ``shade``, ``acoustics``,
        ``biomass``); not part of the deterministic output.
    """

    values: dict[str, float]
    per_view: list[dict[str, float]]
    biomass_per_instance_kg: np.ndarray
    shade: ShadeResult
    acoustic: AcousticResult
    buffers: list[dict[str, np.ndarray]]
    timings_s: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        """The headline values, per-viewpoint values, per-hour shade and per-receiver attenuation."""
        return {
            **self.values,
            "path_shade_by_hour": [
                {"hour_solar": float(h), "path_shade": float(s), "shaded_fraction": float(f)}
                for h, s, f in zip(self.shade.hours, self.shade.path_shade_by_hour,
                                   self.shade.shaded_fraction_by_hour, strict=True)
            ],
            "receivers": [
                {"x_m": float(p[0]), "y_m": float(p[1]), "z_m": float(p[2]), "attenuation_db": float(a)}
                for p, a in zip(self.acoustic.receivers_m, self.acoustic.attenuation_db, strict=True)
            ],
            "source_m": [float(v) for v in self.acoustic.source_m],
        }  # fmt: skip


class Evaluator:
    """Pre-computes the site-only parts of every surrogate (module docstring); not thread-safe."""

    def __init__(self, static: StaticScene, config: EvaluatorConfig | None = None) -> None:
        self.static = static
        self.config = config = EvaluatorConfig() if config is None else config
        site, masks = static.site, static.masks
        self.buildings = site_buildings(site)
        self.sun = site_sun_path(site, config.sun)
        self.shade_model = ShadeModel(site, masks, self.sun, config.shade)
        self.acoustic_model = AcousticModel(site, masks, config.acoustic, source=config.source_m)
        self._target = None if config.skyline_target is None else np.asarray(config.skyline_target, float)

    def evaluate(self, scene: Scene) -> Metrics:
        """All terms of ``scene`` (which must stand on this Evaluator's site)."""
        if scene.static.site is not self.static.site:
            raise ValueError("the scene stands on another site than this Evaluator's")
        clock = _Clock()
        geom = RayGeometry.from_scene(scene, buildings=self.buildings)
        clock.lap("geometry")
        v = self.config.views
        buffers = render_all(geom, self.static.viewpoints, v.fisheye_px, v.eye_px, v.projection, v.hfov_deg)
        per_view = []
        for b in buffers:
            sky = skyline_metrics(b["eye_cls"], self._target)
            per_view.append({
                "svf": sky_view_factor(b["fisheye_transmittance"], v.projection),
                "skyline_flatness": sky["flatness"],
                "skyline_periodicity": sky["periodicity"],
                "skyline_wavelength_px": sky["wavelength_px"],
                "skyline_fit": sky["fit"],
            })  # fmt: skip
        clock.lap("views")
        shade = self.shade_model.evaluate(scene)
        clock.lap("shade")
        acoustic = self.acoustic_model.evaluate(scene)
        clock.lap("acoustics")
        biomass = biomass_kg(scene)
        clock.lap("biomass")
        values = {
            key: float(np.mean([p[key] for p in per_view])) if per_view else float("nan")
            for key in ("svf", "skyline_flatness", "skyline_periodicity", "skyline_fit")
        }
        values |= {
            "path_shade": float(shade.path_shade),
            "shaded_fraction": float(shade.shaded_fraction),
            "acoustic_db": float(acoustic.acoustic_db),
            "biomass_kg": float(biomass.sum()),
        }
        return Metrics(values, per_view, biomass, shade, acoustic, buffers, clock.laps)


class _Clock:
    """Wall-time laps [s] by stage name."""

    def __init__(self) -> None:
        self.laps: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = now - self._t
        self._t = now
