"""A simple shaded picture of a rendered view: Lambert shading under the sun, distance haze, sky.

From a view's first-hit class, instance and distance buffers and its ray directions, the hit point
is p = o + t·d and its normal n is

- crown (vegetation hit above the crown base): the ellipsoid gradient ((p − c)/a², (…)/b², (…)/h²);
- trunk (vegetation hit below the crown base): the horizontal radial direction from the axis;
- roof (building hit within :data:`ROOF_TOL_M` of the roof height): up; wall: the horizontal
  direction back to the eye (the wall segment is not kept by the ray caster, so every wall is lit as
  if it faced the viewer);
- ground: up.

Colour = base · (A + (1 − A)·max(n·ŝ, 0)) with ambient A = :data:`AMBIENT` and ŝ the unit vector
toward the sun, then blended toward the horizon colour by 1 − exp(−t/:data:`HAZE_M`). Crowns take
their species' foliage colour; in a fisheye, a ray through crowns with transmittance T shows
T·sky + (1 − T)·surface. The sky is a vertical gradient from :data:`HORIZON_RGB` to
:data:`ZENITH_RGB` with the elevation of the ray.
"""

from __future__ import annotations

import numpy as np

from greenscapes.sim.raycast import BUILDING, SKY, VEGETATION, RayGeometry

#: Ambient share of the lighting [-].
AMBIENT = 0.35
#: Distance over which the haze reaches 1 − 1/e [m].
HAZE_M = 400.0
#: Height tolerance of a roof hit [m].
ROOF_TOL_M = 1e-3
HORIZON_RGB = np.array([215.0, 228.0, 240.0])
ZENITH_RGB = np.array([95.0, 150.0, 215.0])
TRUNK_RGB = np.array([110.0, 85.0, 60.0])
BUILDING_RGB = np.array([205.0, 190.0, 175.0])
GROUND_RGB = np.array([150.0, 170.0, 110.0])


def shaded_view(
    buffers: dict[str, np.ndarray],
    prefix: str,
    directions: np.ndarray,
    origin_m: np.ndarray,
    geom: RayGeometry,
    foliage_rgb: np.ndarray,
    sun_vector: np.ndarray,
) -> np.ndarray:
    """(h, w, 3) uint8 shaded picture of the ``prefix`` view (``"fisheye"`` or ``"eye"``) of a
    :func:`~greenscapes.sim.views.render_viewpoint` result.

    ``directions`` are the view's (h·w, 3) ray directions (invalid fisheye pixels may hold anything),
    ``foliage_rgb`` (n, 3) the crown colours per instance and ``sun_vector`` the unit vector toward
    the sun (x east, y north, z up).
    """
    cls = buffers[f"{prefix}_cls"]
    shape = cls.shape
    cls, inst = cls.ravel(), buffers[f"{prefix}_instance"].ravel()
    t = buffers[f"{prefix}_distance_m"].ravel()
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    hit = np.isfinite(t) & (cls != SKY)
    p = np.asarray(origin_m, dtype=float) + np.where(hit, t, 0.0)[:, None] * d
    normal = np.zeros_like(d)
    normal[:, 2] = 1.0
    base = np.tile(GROUND_RGB, (len(d), 1))
    veg = hit & (cls == VEGETATION)
    i = inst[veg]
    trunk = p[veg, 2] < geom.trunk_top_m[i]
    crown_n = (p[veg] - geom.crown_centre_m[i]) / geom.crown_axes_m[i] ** 2
    radial = p[veg] - geom.crown_centre_m[i]
    radial[:, 2] = 0.0
    normal[veg] = np.where(trunk[:, None], radial, crown_n)
    base[veg] = np.where(trunk[:, None], TRUNK_RGB, np.asarray(foliage_rgb, dtype=float)[i])
    bld = hit & (cls == BUILDING)
    wall = p[bld, 2] < geom.building_height_m[inst[bld]] - ROOF_TOL_M
    facing = -d[bld]
    facing[:, 2] = 0.0
    normal[bld] = np.where(wall[:, None], facing, [0.0, 0.0, 1.0])
    base[bld] = BUILDING_RGB
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.tile([0.0, 0.0, 1.0], (len(d), 1)), where=length > 0)
    light = AMBIENT + (1.0 - AMBIENT) * np.clip(normal @ np.asarray(sun_vector, dtype=float), 0.0, None)
    elevation = np.clip(d[:, 2], 0.0, 1.0)[:, None]
    sky = (1.0 - elevation) * HORIZON_RGB + elevation * ZENITH_RGB
    haze = 1.0 - np.exp(-np.where(hit, t, 0.0) / HAZE_M)[:, None]
    surface = (1.0 - haze) * base * light[:, None] + haze * HORIZON_RGB
    colour = np.where(hit[:, None], surface, sky)
    if f"{prefix}_transmittance" in buffers:
        trans = np.nan_to_num(buffers[f"{prefix}_transmittance"].ravel(), nan=1.0)
        through = (cls == VEGETATION) & (trans > 0.0)
        colour[through] = trans[through, None] * sky[through] + (1.0 - trans[through, None]) * colour[through]
    return np.clip(colour, 0, 255).astype(np.uint8).reshape(*shape, 3)
