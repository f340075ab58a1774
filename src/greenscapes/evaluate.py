"""The Evaluator: every surrogate of a scene in one call, with what depends on the site pre-computed.

Built once per site (:class:`Evaluator`): the buildings for the ray caster, the sun path and the
shade model (voxel frame, path cells, building shadows per hour), the acoustic model (grid, source,
receivers, the vegetation-free operator, its multigrid hierarchy and the free-field solution); the
camera rays are cached by :mod:`greenscapes.sim.views`. :meth:`Evaluator.evaluate` then computes,
for one scene:

- views at every viewpoint (:mod:`~greenscapes.sim.views`): sky view factor (fisheye) and the
  skyline flatness, periodicity and target fit (eye level), per viewpoint and as means;
- path shade and shaded fraction (:mod:`~greenscapes.sim.shade`), means over the sun hours;
- acoustic excess attenuation ΔL per receiver, and two means over the receivers
  (:mod:`~greenscapes.sim.acoustics`): ``acoustic_db_mean``, the arithmetic mean of the receivers'
  ΔL [dB] (the objective's term: every receiver counts alike), and ``acoustic_db``, the attenuation
  of the energy mean, −10·log10(Σ_r Ē_with(r) / Σ_r Ē_free(r)) [dB] (dominated by the receivers
  nearest the source);
- biomass per instance and in total (:mod:`~greenscapes.sim.biomass`), and per hectare of the lot
  (``biomass_t_per_ha``, the objective's term: a target per area carries from one lot to another).

Absent metrics. Every headline value is a finite float or ``None`` (absent), never NaN, so that
``metrics.json`` stays strict JSON: the view terms are absent without viewpoints, the path shade
terms without path cells in the lot, the acoustic terms without receivers (a lot lying wholly
within 15 m of the source; see :mod:`~greenscapes.sim.acoustics`) or without a noise source (no
road on the site and no source given: no acoustic model is built, :attr:`Metrics.acoustic` is
None and no acoustic picture is drawn).

For the refinement loop, :meth:`Evaluator.values` computes the same headline values (bit for bit)
without keeping the view buffers or fields that only feed pictures, and
:meth:`Evaluator.evaluate_arrays` does so for a candidate sent as per-instance arrays, built on
the Evaluator's own static scene and checked by the site :attr:`Evaluator.fingerprint`.

The acoustic model keeps the last scene's operator rows as working state, so an Evaluator must not
be shared between threads; give each worker its own.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.scene import Scene, StaticScene
from greenscapes.sim.acoustic_grid import AcousticConfig
from greenscapes.sim.acoustics import (
    DEFAULT_CONFIG,
    AcousticModel,
    AcousticResult,
    Crowns,
    has_noise_source,
    mean_attenuation_db,
)
from greenscapes.sim.biomass import biomass_kg
from greenscapes.sim.raycast import RayGeometry, site_buildings
from greenscapes.sim.shade import ShadeConfig, ShadeModel, ShadeResult
from greenscapes.sim.sky import disc_sky_view_factor, sky_view_factor
from greenscapes.sim.skyline import skyline_metrics
from greenscapes.sim.sun import SunConfig, site_sun_path
from greenscapes.sim.views import SiteView, render_viewpoint, site_view, view_terms

if TYPE_CHECKING:
    from greenscapes.config import SiteConfig

#: The headline metrics, in the order of the metrics table and of ``metrics.json``.
METRIC_KEYS: tuple[str, ...] = (
    "svf",
    "skyline_flatness",
    "skyline_periodicity",
    "skyline_fit",
    "path_shade",
    "shaded_fraction",
    "acoustic_db",
    "acoustic_db_mean",
    "biomass_kg",
    "biomass_t_per_ha",
)
#: The view terms (means over the viewpoints; absent without viewpoints).
VIEW_KEYS: tuple[str, ...] = ("svf", "skyline_flatness", "skyline_periodicity", "skyline_fit")
#: What each metric needs on the lot to be computed (module docstring, absent metrics).
ABSENT_NEEDS: dict[str, str] = {
    **dict.fromkeys(VIEW_KEYS, "viewpoints"),
    "path_shade": "paths in the lot",
    "shaded_fraction": "paths in the lot",
    "acoustic_db": "a road (the noise source) and receivers 15 m from it",
    "acoustic_db_mean": "a road (the noise source) and receivers 15 m from it",
}
#: Version of what :func:`site_fingerprint` hashes; bump it when that changes.
FINGERPRINT_VERSION = 1
#: The receiver terms (ΔL per receiver, energy-mean ΔL) of a site without a noise source.
_SILENT: tuple[np.ndarray, float] = (np.zeros(0), math.nan)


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
        The headline metrics (:data:`METRIC_KEYS`): means over the viewpoints for the view terms;
        each a finite float, or None when absent (module docstring).
    per_view
        Per viewpoint: ``svf``, ``skyline_flatness``, ``skyline_periodicity``,
        ``skyline_wavelength_px``, ``skyline_fit``.
    biomass_per_instance_kg
        (n,) biomass of each instance [kg].
    shade, acoustic
        The full shade and acoustic results (fields for pictures, per hour, per receiver; NaN where
        :attr:`values` has None).
    buffers
        The rendered view buffers per viewpoint (:func:`~greenscapes.sim.views.render_viewpoint`).
    timings_s
        Wall time of each stage [s] (``geometry``, ``views``, ``shade``, ``acoustics``,
        ``biomass``); not part of the deterministic output.
    """

    values: dict[str, float | None]
    per_view: list[dict[str, float]]
    biomass_per_instance_kg: np.ndarray
    shade: ShadeResult
    acoustic: AcousticResult | None
    buffers: list[dict[str, np.ndarray]]
    timings_s: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        """The headline values, per-hour shade and per-receiver attenuation (absent values: null)."""
        return {
            **self.values,
            "path_shade_by_hour": [
                {"hour_solar": float(h), "path_shade": _finite(s), "shaded_fraction": _finite(f)}
                for h, s, f in zip(self.shade.hours, self.shade.path_shade_by_hour,
                                   self.shade.shaded_fraction_by_hour, strict=True)
            ],
            "receivers": [] if self.acoustic is None else [
                {"x_m": float(p[0]), "y_m": float(p[1]), "z_m": float(p[2]), "attenuation_db": _finite(a)}
                for p, a in zip(self.acoustic.receivers_m, self.acoustic.attenuation_db, strict=True)
            ],
            "source_m": None if self.acoustic is None else [float(v) for v in self.acoustic.source_m],
        }  # fmt: skip


class Evaluator:
    """Pre-computes the site-only parts of every surrogate (module docstring); not thread-safe.

    Parameters
    ----------
    static
        The site, masks, viewpoints and species library the scenes stand on.
    config
        Cameras, sun, shade and acoustic constants.
    site_config
        How the site was cut out and rasterised, when known: it enters :attr:`fingerprint` (which
        holds the raster grid and a digest of the masks in any case).
    """

    def __init__(
        self,
        static: StaticScene,
        config: EvaluatorConfig | None = None,
        site_config: SiteConfig | None = None,
    ) -> None:
        self.static = static
        self.config = config = EvaluatorConfig() if config is None else config
        self.site_config = site_config
        site, masks = static.site, static.masks
        self.buildings = site_buildings(site)
        self.sun = site_sun_path(site, config.sun)
        self.shade_model = ShadeModel(site, masks, self.sun, config.shade)
        self.acoustic_model = (AcousticModel(site, masks, config.acoustic, source=config.source_m)
                               if has_noise_source(site, config.source_m) else None)  # fmt: skip
        self._target = None if config.skyline_target is None else np.asarray(config.skyline_target, float)
        self._lot_ha = site.lot_area_m2 / 1e4

    @cached_property
    def fingerprint(self) -> str:
        """Hex SHA-256 of everything a scene's per-instance arrays are evaluated against: the site
        file's SHA-256, the lot, the site bounds, the site configuration (when given), the raster
        grid and a digest of the masks, the viewpoints, the species library and the
        :class:`EvaluatorConfig` (:func:`site_fingerprint`). Two Evaluators of the same site, loaded
        separately (in two processes), have the same fingerprint."""
        return site_fingerprint(self.static, self.config, self.site_config)

    @cached_property
    def _site_views(self) -> list[SiteView]:
        """Per viewpoint, what the site's buildings and ground do to its views (:func:`site_view`)."""
        rings, heights = self.buildings
        empty = np.zeros((0, 3))
        alone = RayGeometry.from_arrays(empty, empty, np.zeros(0), np.zeros(0), np.zeros(0), rings, heights)
        v, vp = self.config.views, self.static.viewpoints
        camera = (v.fisheye_px, v.eye_px, v.projection, v.hfov_deg)
        return [site_view(alone, xy, vp.eye_height_m, float(az), *camera)
                for xy, az in zip(vp.xy_m, vp.azimuth_deg, strict=True)]  # fmt: skip

    def anchor(self, scene: Scene) -> None:
        """Start every later acoustic solve from this scene's solution
        (:meth:`~greenscapes.sim.acoustics.AcousticModel.anchor`): for refining it, whose candidates
        lie near it. The metrics of a scene then depend on the anchor within the solver's stop (about
        0.01 dB), never on the order of evaluation; every Evaluator of one refinement anchors on the
        same prior."""
        self._check_site(scene)
        if self.acoustic_model is not None and len(self.acoustic_model.receivers_m):
            self.acoustic_model.anchor(Crowns.from_scene(scene))

    def evaluate(self, scene: Scene) -> Metrics:
        """All terms of ``scene`` (which must stand on this Evaluator's site), with every view buffer
        and field for pictures."""
        self._check_site(scene)
        clock = _Clock()
        geom = RayGeometry.from_scene(scene, buildings=self.buildings)
        clock.lap("geometry")
        v = self.config.views
        vp = self.static.viewpoints
        buffers, per_view = [], []
        for xy, az in zip(vp.xy_m, vp.azimuth_deg, strict=True):
            b = render_viewpoint(geom, xy, vp.eye_height_m, float(az), v.fisheye_px, v.eye_px, v.projection,
                                 v.hfov_deg)  # fmt: skip
            buffers.append(b)
            svf = sky_view_factor(b["fisheye_transmittance"], v.projection)
            per_view.append(self._view_metrics(svf, b["eye_cls"]))
        clock.lap("views")
        shade = self.shade_model.evaluate(scene)
        clock.lap("shade")
        acoustic = None if self.acoustic_model is None else self.acoustic_model.evaluate(scene)
        clock.lap("acoustics")
        biomass = biomass_kg(scene)
        clock.lap("biomass")
        heard = _SILENT if acoustic is None else (acoustic.attenuation_db, acoustic.acoustic_db)
        values = self._headline(per_view, (shade.path_shade, shade.shaded_fraction), heard, biomass)
        return Metrics(values, per_view, biomass, shade, acoustic, buffers, clock.laps)

    def values(self, scene: Scene) -> dict[str, float | None]:
        """The headline values of :meth:`evaluate` (:data:`METRIC_KEYS`, bit for bit), without what only
        feeds pictures: no instance or distance buffers, no shade field, no ear-height slices or
        foliage cover. The views splat the plants over what the site alone does to each viewpoint,
        computed once (:func:`~greenscapes.sim.views.view_terms`). Terms that are absent (module
        docstring) are not computed."""
        self._check_site(scene)
        plants = RayGeometry.from_scene(scene, buildings=([], []))
        v = self.config.views
        vp = self.static.viewpoints
        per_view = []
        for xy, az, site in zip(vp.xy_m, vp.azimuth_deg, self._site_views, strict=True):
            disc, eye_cls = view_terms(plants, site, xy, vp.eye_height_m, float(az), v.fisheye_px,
                                       v.eye_px, v.projection, v.hfov_deg)  # fmt: skip
            svf = disc_sky_view_factor(disc, v.fisheye_px, v.projection)
            per_view.append(self._view_metrics(svf, eye_cls))
        shade = self.shade_model.values(scene) if self.shade_model.has_paths else (math.nan, math.nan)
        acoustic = _SILENT if self.acoustic_model is None else self.acoustic_model.attenuation(scene)
        return self._headline(per_view, shade, acoustic, biomass_kg(scene))

    def scene_from_arrays(
        self,
        xy_m: np.ndarray,
        cls: np.ndarray,
        species: np.ndarray,
        z0: np.ndarray,
        scale: np.ndarray,
        existing: np.ndarray | None = None,
        *,
        fingerprint: str,
    ) -> Scene:
        """A :class:`~greenscapes.scene.Scene` of n instances on this Evaluator's own static scene.

        Parameters
        ----------
        xy_m, cls, species, z0, scale, existing
            The scene's per-instance arrays (:class:`~greenscapes.scene.Scene`; :func:`scene_arrays`
            gives them): (n, 2) positions [m], (n,) class and species indices, (n, 6) initial
            attribute vectors, (n, 2) scale multipliers (used as given), (n,) bool standing trees.
        fingerprint
            The :attr:`fingerprint` of the Evaluator the arrays were made for.

        Raises
        ------
        ValueError
            Another fingerprint (another site file, lot, margin, raster, viewpoints, library or
            configuration), or arrays of inconsistent shapes or out-of-range indices.
        """
        if fingerprint != self.fingerprint:
            raise ValueError(
                f"the arrays were made for another site or configuration (fingerprint {fingerprint[:12]}…) "
                f"than this Evaluator's ({self.static.site.lot_id} of {Path(self.static.site.source).name}, "
                f"fingerprint {self.fingerprint[:12]}…)"
            )
        n = len(np.asarray(xy_m))
        arrays = {
            "xy_m": np.asarray(xy_m, dtype=float),
            "cls": np.asarray(cls, dtype=np.int64),
            "species": np.asarray(species, dtype=np.int64),
            "z0": np.asarray(z0, dtype=float),
            "scale": np.asarray(scale, dtype=float),
            "existing": np.zeros(n, dtype=bool) if existing is None else np.asarray(existing, dtype=bool),
        }
        shapes = {"xy_m": (n, 2), "z0": (n, 6), "scale": (n, 2)}
        for name, array in arrays.items():
            if array.shape != shapes.get(name, (n,)):
                raise ValueError(
                    f"{name}: shape {array.shape}, expected {shapes.get(name, (n,))} for {n} instances"
                )
        for name, count in (("species", len(self.static.library)), ("cls", len(PLANT_CLASSES))):
            if np.any((arrays[name] < 0) | (arrays[name] >= count)):
                raise ValueError(f"{name}: indices must lie in [0, {count})")
        return Scene(static=self.static, **arrays)

    def evaluate_arrays(
        self,
        xy_m: np.ndarray,
        cls: np.ndarray,
        species: np.ndarray,
        z0: np.ndarray,
        scale: np.ndarray,
        existing: np.ndarray | None = None,
        *,
        fingerprint: str,
    ) -> dict[str, float | None]:
        """:meth:`values` of the scene of :meth:`scene_from_arrays` (a candidate sent to a worker as
        arrays; the same arguments and errors)."""
        return self.values(
            self.scene_from_arrays(xy_m, cls, species, z0, scale, existing, fingerprint=fingerprint)
        )

    def _check_site(self, scene: Scene) -> None:
        """The scene must stand on this Evaluator's site: the same static parts, or a static scene of
        the same :attr:`fingerprint` (a site loaded again)."""
        own, other = self.static, scene.static
        if other is own or (
            other.site is own.site and other.masks is own.masks and other.library is own.library
        ):
            return
        if site_fingerprint(other, self.config, self.site_config) != self.fingerprint:
            raise ValueError(
                f"the scene stands on another site than this Evaluator's ({other.site.lot_id} of "
                f"{Path(other.site.source).name} vs {own.site.lot_id} of {Path(own.site.source).name}, "
                "or another raster, viewpoints or library)"
            )

    def _view_metrics(self, svf: float, eye_cls: np.ndarray) -> dict[str, float]:
        """The view terms of one viewpoint from its sky view factor and eye-level classes."""
        sky = skyline_metrics(eye_cls, self._target)
        return {
            "svf": svf,
            "skyline_flatness": sky["flatness"],
            "skyline_periodicity": sky["periodicity"],
            "skyline_wavelength_px": sky["wavelength_px"],
            "skyline_fit": sky["fit"],
        }

    def _headline(
        self,
        per_view: list[dict[str, float]],
        shade: tuple[float, float],
        acoustic: tuple[np.ndarray, float],
        biomass: np.ndarray,
    ) -> dict[str, float | None]:
        """The :data:`METRIC_KEYS` values, None where absent (module docstring)."""
        values: dict[str, float | None] = {
            key: _finite(float(np.mean([p[key] for p in per_view]))) if per_view else None
            for key in VIEW_KEYS
        }
        paths = self.shade_model.has_paths
        attenuation, energy_db = acoustic
        heard = len(attenuation) > 0
        values |= {
            "path_shade": _finite(shade[0]) if paths else None,
            "shaded_fraction": _finite(shade[1]) if paths else None,
            "acoustic_db": _finite(energy_db) if heard else None,
            "acoustic_db_mean": _finite(mean_attenuation_db(attenuation)) if heard else None,
            "biomass_kg": _finite(biomass.sum()),
            "biomass_t_per_ha": _finite(biomass.sum() / 1000.0 / self._lot_ha),
        }
        return values


def scene_arrays(scene: Scene) -> dict[str, np.ndarray]:
    """The per-instance arrays of a scene, as the keyword arguments of
    :meth:`Evaluator.evaluate_arrays` (``xy_m``, ``cls``, ``species``, ``z0``, ``scale``,
    ``existing``)."""
    return {"xy_m": scene.xy_m, "cls": scene.cls, "species": scene.species, "z0": scene.z0,
            "scale": scene.scale, "existing": scene.existing}  # fmt: skip


def site_fingerprint(
    static: StaticScene, config: EvaluatorConfig, site_config: SiteConfig | None = None
) -> str:
    """Hex SHA-256 over a canonical JSON record of: the site file's SHA-256
    (:func:`~greenscapes.export.manifest.sha256_file`), the lot id, the site bounds [m], the
    :class:`~greenscapes.config.SiteConfig` (null when not given), the raster grid (transform and
    shape) with a SHA-256 of every mask's bytes (so that setbacks, resolution and the standing
    trees count even without the site configuration), the viewpoints, the species library (every
    species record) and the :class:`EvaluatorConfig`; :data:`FINGERPRINT_VERSION` first."""
    from greenscapes.export.manifest import sha256_file

    site, masks, vp = static.site, static.masks, static.viewpoints
    digest = hashlib.sha256()
    for name in ("classes", "lot", "editable", "planting", "exclusion", "paths", "standing"):
        a = np.ascontiguousarray(getattr(masks, name))
        digest.update(f"{name}:{a.dtype.str}:{a.shape}:".encode())
        digest.update(a.tobytes())
    t = masks.grid.transform
    record = {
        "version": FINGERPRINT_VERSION,
        "site": {"file_sha256": sha256_file(Path(site.source)), "lot_id": site.lot_id,
                 "bounds_m": [float(b) for b in site.bounds_m]},
        "site_config": None if site_config is None else _plain(site_config),
        "raster": {"transform": [float(c) for c in (t.a, t.b, t.c, t.d, t.e, t.f)],
                   "shape": [int(s) for s in masks.grid.shape], "masks_sha256": digest.hexdigest()},
        "viewpoints": {"xy_m": np.asarray(vp.xy_m, float).tolist(),
                       "azimuth_deg": np.asarray(vp.azimuth_deg, float).tolist(),
                       "eye_height_m": float(vp.eye_height_m)},
        "library": [s.to_json() for s in static.library.species],
        "evaluator": _plain(config),
    }  # fmt: skip
    text = json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(value: Any) -> Any:
    """A configuration as JSON-able plain values (dataclasses, mappings, sequences, paths)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if hasattr(value, "items"):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _finite(value: float) -> float | None:
    """``value`` as a float, or None when it is not finite (an absent metric)."""
    x = float(value)
    return x if math.isfinite(x) else None


class _Clock:
    """Wall-time laps [s] by stage name."""

    def __init__(self) -> None:
        self.laps: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = now - self._t
        self._t = now
