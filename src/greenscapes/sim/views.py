"""Cameras at the viewpoints: an upward fisheye and a level pinhole view, rendered by ray casting.

Frame: local metres, x east, y north, z up; azimuths [°] clockwise from north (0 = +y, 90 = +x).

- Fisheye (hemisphere above the eye, zenith at the image centre): pixel centres
  (u, v) ∈ [−1, 1]² with u = (2·col + 1)/N − 1 to the east and v = 1 − (2·row + 1)/N to the north,
  r = √(u² + v²) = R(θ) with θ the zenith angle, R = sin θ (orthographic, equal-projected-area: the
  disc is the sky-view-factor weighting) or R = √2·sin(θ/2) (equisolid, equal solid angle); the
  azimuth of a pixel is atan2(u, v). The image is north up, east right, i.e. the sky as a map seen
  from above (a photograph taken upward is mirrored: east left). Pixels with r > 1 are invalid:
  they are not cast and hold class SKY, instance −1, transmittance NaN.
- Eye level: pinhole camera with its axis horizontal (pitch 0) at the view azimuth, focal length
  f = (w/2)/tan(hfov/2) [px]; pixel (row, col) looks along f·F + (col + ½ − w/2)·R + (h/2 − row − ½)·U
  (F forward, R right, U up), so the horizon lies at the image's vertical centre, columns go left to
  right and rows top to bottom.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from greenscapes.sim.column_cast import cast_columns, column_slopes
from greenscapes.sim.ray_primitives import BUILDING
from greenscapes.sim.raycast import SKY, RayGeometry, cast_rays, ray_sectors, reach_table
from greenscapes.sim.splat import splat_eye_classes, splat_fisheye
from greenscapes.viewpoint import Viewpoints

PROJECTIONS = ("orthographic", "equisolid")


def fisheye_theta(r: np.ndarray, projection: str = "orthographic") -> np.ndarray:
    """Zenith angle θ [rad] at normalised image radius r ∈ [0, 1]: arcsin r or 2·arcsin(r/√2)."""
    r = np.clip(np.asarray(r, dtype=float), 0.0, 1.0)
    if projection == "orthographic":
        return np.arcsin(r)
    if projection == "equisolid":
        return 2.0 * np.arcsin(r / np.sqrt(2.0))
    raise ValueError(f"unknown projection {projection!r}; expected one of {PROJECTIONS}")


@lru_cache(maxsize=8)
def fisheye_rays(
    size_px: int = 256, projection: str = "orthographic"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Directions (N², 3), validity (N²,) and zenith angle θ (N²,) [rad] of an N × N upward fisheye,
    row-major (see the module docstring); read-only, cached per setting."""
    c = (2.0 * np.arange(size_px) + 1.0) / size_px - 1.0
    u, v = np.meshgrid(c, -c)
    r = np.hypot(u, v).ravel()
    valid = r <= 1.0
    theta = fisheye_theta(r, projection)
    phi = np.arctan2(u.ravel(), v.ravel())
    dirs = np.column_stack([np.sin(theta) * np.sin(phi), np.sin(theta) * np.cos(phi), np.cos(theta)])
    for a in (dirs, valid, theta):
        a.flags.writeable = False
    return dirs, valid, theta


@lru_cache(maxsize=8)
def _valid_rays(size_px: int, projection: str) -> tuple[np.ndarray, np.ndarray]:
    """The directions of the valid pixels of :func:`fisheye_rays`, (k, 3) C-contiguous, and their
    azimuth sectors, cached."""
    dirs, valid, _ = fisheye_rays(size_px, projection)
    sel = np.ascontiguousarray(dirs[valid])
    sectors = ray_sectors(sel)
    sel.flags.writeable = sectors.flags.writeable = False
    return sel, sectors


@lru_cache(maxsize=64)
def _eye_columns(
    width_px: int, height_px: int, hfov_deg: float, azimuth_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`eye_level_rays` as an (h, w, 3) image and its :func:`column_slopes`, cached."""
    dirs = eye_level_rays(width_px, height_px, hfov_deg, azimuth_deg).reshape(height_px, width_px, 3)
    slopes = column_slopes(dirs)
    slopes.flags.writeable = False
    return dirs, slopes


@lru_cache(maxsize=64)
def eye_level_rays(
    width_px: int = 512, height_px: int = 128, hfov_deg: float = 90.0, azimuth_deg: float = 0.0
) -> np.ndarray:
    """Unit directions (w·h, 3), row-major, of a level pinhole camera (see the module docstring);
    read-only, cached per setting."""
    f = 0.5 * width_px / np.tan(np.radians(hfov_deg) / 2.0)
    az = np.radians(azimuth_deg)
    fwd = np.array([np.sin(az), np.cos(az), 0.0])
    right = np.array([np.cos(az), -np.sin(az), 0.0])
    x = np.arange(width_px) + 0.5 - 0.5 * width_px
    y = 0.5 * height_px - (np.arange(height_px) + 0.5)
    xx, yy = np.meshgrid(x, y)
    d = f * fwd + xx.reshape(-1, 1) * right + yy.reshape(-1, 1) * np.array([0.0, 0.0, 1.0])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d.flags.writeable = False
    return d


def _fisheye_cast(
    geom: RayGeometry, origin: np.ndarray, fisheye_px: int, projection: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Class, instance, transmittance and first-hit distance of the valid fisheye pixels."""
    reach = reach_table(geom, origin)
    sel, sectors = _valid_rays(fisheye_px, projection)
    dist = np.empty(len(sel))
    cls, inst, trans = cast_rays(geom, origin, sel, reach=reach, sectors=sectors, distance_m=dist)
    return cls, inst, trans, dist


def _scatter(values: np.ndarray, valid: np.ndarray, fill: float, dtype: Any, size_px: int) -> np.ndarray:
    """The (size, size) image of the valid pixels' values, ``fill`` elsewhere."""
    full = np.full(len(valid), fill, dtype=dtype)
    full[valid] = values
    return full.reshape(size_px, size_px)


def render_viewpoint(
    geom: RayGeometry,
    xy_m: np.ndarray,
    eye_height_m: float,
    azimuth_deg: float,
    fisheye_px: int = 256,
    eye_px: tuple[int, int] = (512, 128),
    projection: str = "orthographic",
    hfov_deg: float = 90.0,
) -> dict[str, np.ndarray]:
    """Buffers ``fisheye_cls``, ``fisheye_instance``, ``fisheye_transmittance`` (N × N) and
    ``eye_cls``, ``eye_instance`` (h × w) seen from (x, y, eye height) [m], and
    ``fisheye_distance_m``, ``eye_distance_m``, the first-hit distances [m] (∞: sky or invalid).

    ``eye_px`` is (width, height); see :func:`~greenscapes.sim.raycast.cast_rays` for the buffers.
    The eye-level view is a segmentation (the skyline needs no transmittance), cast first-hit only,
    one traversal per image column (:func:`~greenscapes.sim.column_cast.cast_columns`). The
    transmittance of the pixels the cast finds open (T > 0) is splatted (:func:`fisheye_transmittance`),
    as :func:`view_terms` computes it: the two agree bit for bit.
    """
    origin = np.array([float(xy_m[0]), float(xy_m[1]), float(eye_height_m)])
    _, valid, _ = fisheye_rays(fisheye_px, projection)
    cls, inst, trans, dist = _fisheye_cast(geom, origin, fisheye_px, projection)
    n = fisheye_px
    trans = fisheye_transmittance(geom, origin, _scatter(trans > 0.0, valid, False, bool, n).ravel(), n,
                                  projection)  # fmt: skip
    out: dict[str, Any] = {
        "fisheye_cls": _scatter(cls, valid, SKY, np.uint8, n),
        "fisheye_instance": _scatter(inst, valid, -1, np.int32, n),
        "fisheye_transmittance": _scatter(trans, valid, np.nan, np.float32, n),
        "fisheye_distance_m": _scatter(dist, valid, np.inf, np.float64, n),
    }
    w, h = eye_px
    eye, slopes = _eye_columns(w, h, float(hfov_deg), float(azimuth_deg))
    out["eye_cls"], out["eye_instance"], out["eye_distance_m"] = cast_columns(geom, origin, eye, slopes)
    return out


@dataclass(frozen=True)
class SiteView:
    """What the site alone, buildings and ground, does to one viewpoint's views (:func:`site_view`).

    Attributes
    ----------
    open_px
        (N²,) bool, row-major: the valid fisheye pixels whose rays hit no building.
    eye_cls, eye_distance_m
        (h, w) first-hit class (BUILDING, GROUND or SKY) and distance [m] (∞: sky) of the eye-level
        view without plants.
    """

    open_px: np.ndarray
    eye_cls: np.ndarray
    eye_distance_m: np.ndarray


def site_view(
    buildings: RayGeometry,
    xy_m: np.ndarray,
    eye_height_m: float,
    azimuth_deg: float,
    fisheye_px: int = 256,
    eye_px: tuple[int, int] = (512, 128),
    projection: str = "orthographic",
    hfov_deg: float = 90.0,
) -> SiteView:
    """The :class:`SiteView` of the viewpoint at (x, y, eye height) [m] looking along ``azimuth_deg``,
    from a geometry of the site's buildings alone; it does not depend on the planting.

    A ray that hits an opaque surface has transmittance 0 whatever else it crosses
    (:mod:`~greenscapes.sim.raycast`), so the fisheye's blocked pixels read 0 for every planting; at
    eye level a plant shows where it stands before the site's own first hit (:func:`view_terms`).
    """
    origin = np.array([float(xy_m[0]), float(xy_m[1]), float(eye_height_m)])
    _, valid, _ = fisheye_rays(fisheye_px, projection)
    hits = _fisheye_cast(buildings, origin, fisheye_px, projection)[0]
    is_open = _scatter(hits != BUILDING, valid, False, bool, fisheye_px).ravel()
    w, h = eye_px
    eye, slopes = _eye_columns(w, h, float(hfov_deg), float(azimuth_deg))
    cls, _, dist = cast_columns(buildings, origin, eye, slopes)
    for a in (is_open, cls, dist):
        a.flags.writeable = False
    return SiteView(is_open, cls, dist)


def fisheye_transmittance(
    geom: RayGeometry, origin_m: np.ndarray, open_px: np.ndarray, fisheye_px: int, projection: str
) -> np.ndarray:
    """(k,) float32 transmittance of the valid pixels (row-major) of the fisheye from ``origin_m``:
    the crowns and trunks of ``geom`` splatted on the (N²,) ``open_px``
    (:func:`~greenscapes.sim.splat.splat_fisheye`), 0 elsewhere."""
    dirs, valid, _ = fisheye_rays(fisheye_px, projection)
    full = splat_fisheye(geom, origin_m, dirs, open_px, fisheye_px, projection == "equisolid")
    return full[valid]


def view_terms(
    geom: RayGeometry,
    site: SiteView,
    xy_m: np.ndarray,
    eye_height_m: float,
    azimuth_deg: float,
    fisheye_px: int = 256,
    eye_px: tuple[int, int] = (512, 128),
    projection: str = "orthographic",
    hfov_deg: float = 90.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Only what the view metrics read: the (k,) ``fisheye_transmittance`` of the valid pixels
    (:func:`fisheye_rays`, row-major) and the (h, w) ``eye_cls`` of :func:`render_viewpoint` (the same
    values, bit for bit), without the instance and distance buffers and without a ray walk.

    ``site`` is this viewpoint's :func:`site_view`. The plants of ``geom`` (its buildings are not
    read) are splatted on the fisheye pixels that miss every building
    (:func:`fisheye_transmittance`) and over the site's eye-level first hits
    (:func:`~greenscapes.sim.splat.splat_eye_classes`).
    """
    origin = np.array([float(xy_m[0]), float(xy_m[1]), float(eye_height_m)])
    trans = fisheye_transmittance(geom, origin, site.open_px, fisheye_px, projection)
    w, h = eye_px
    eye, slopes = _eye_columns(w, h, float(hfov_deg), float(azimuth_deg))
    return trans, splat_eye_classes(geom, origin, eye, slopes, site.eye_cls, site.eye_distance_m)


def render_all(
    geom: RayGeometry,
    viewpoints: Viewpoints,
    fisheye_px: int = 256,
    eye_px: tuple[int, int] = (512, 128),
    projection: str = "orthographic",
    hfov_deg: float = 90.0,
) -> list[dict[str, np.ndarray]]:
    """:func:`render_viewpoint` at every viewpoint (camera rays are cached across calls)."""
    return [
        render_viewpoint(
            geom, xy, viewpoints.eye_height_m, float(az), fisheye_px, eye_px, projection, hfov_deg
        )
        for xy, az in zip(viewpoints.xy_m, viewpoints.azimuth_deg, strict=True)
    ]
