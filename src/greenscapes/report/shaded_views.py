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
    through = np.zeros(len(d), dtype=bool)
    if f"{prefix}_transmittance" in buffers:
        trans = np.nan_to_num(buffers[f"{prefix}_transmittance"].ravel(), nan=1.0)
        through = (cls == VEGETATION) & (trans > 0.0)
    colour = np.empty((len(d), 3))
    # the sky where a ray escapes or shows through the crowns
    open_sky = ~hit | through
    elevation = np.clip(d[open_sky, 2], 0.0, 1.0)[:, None]
    sky = (1.0 - elevation) * HORIZON_RGB + elevation * ZENITH_RGB
    colour[open_sky] = sky
    # the surfaces, computed on the hit rays only
    dh, th, ch, ih = d[hit], t[hit], cls[hit], inst[hit]
    p = np.asarray(origin_m, dtype=float) + th[:, None] * dh
    normal = np.zeros_like(dh)
    normal[:, 2] = 1.0
    base = np.empty_like(dh)
    base[:] = GROUND_RGB
    veg = ch == VEGETATION
    i = ih[veg]
    pv = p[veg]
    trunk = pv[:, 2] < geom.trunk_top_m[i]
    rel = pv - geom.crown_centre_m[i]
    crown_n = rel / geom.crown_axes_m[i] ** 2
    rel[:, 2] = 0.0
    normal[veg] = np.where(trunk[:, None], rel, crown_n)
    base[veg] = np.where(trunk[:, None], TRUNK_RGB, np.asarray(foliage_rgb, dtype=float)[i])
    bld = ch == BUILDING
    wall = p[bld, 2] < geom.building_height_m[ih[bld]] - ROOF_TOL_M
    facing = -dh[bld]
    facing[:, 2] = 0.0
    normal[bld] = np.where(wall[:, None], facing, [0.0, 0.0, 1.0])
    base[bld] = BUILDING_RGB
    length = np.sqrt(np.einsum("ij,ij->i", normal, normal))[:, None]
    up = np.zeros_like(normal)
    up[:, 2] = 1.0
    normal = np.divide(normal, length, out=up, where=length > 0)
    light = AMBIENT + (1.0 - AMBIENT) * np.clip(normal @ np.asarray(sun_vector, dtype=float), 0.0, None)
    haze = 1.0 - np.exp(-th / HAZE_M)[:, None]
    colour[hit] = (1.0 - haze) * base * light[:, None] + haze * HORIZON_RGB
    if through.any():
        tr = trans[through, None]
        colour[through] = tr * sky[through[open_sky]] + (1.0 - tr) * colour[through]
    return np.clip(colour, 0, 255).astype(np.uint8).reshape(*shape, 3)
