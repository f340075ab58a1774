"""Views by splatting the crowns and trunks onto the image, object by object.

Casting each ray of a view through the grid of :class:`~greenscapes.sim.raycast.RayGeometry` visits
many cells whose crowns the ray misses. The views a refinement scores are recast for every candidate
while the site's buildings and ground stay put, so here the loop is turned around: what the
buildings and the ground do to each pixel is computed once per viewpoint, and then, for each crown
and each trunk, only the pixels of its bounding region are tested, with the ray caster's own
primitive tests (:mod:`~greenscapes.sim.ray_primitives`). The set of crowns a pixel crosses and the
first hit's class are therefore those of the ray caster; the work is the sum of the objects' pixel
areas instead of every ray's walk.

**Fisheye transmittance** (:func:`splat_fisheye`). T = ∏ τ_i over the crowns a pixel's ray crosses,
or 0 when it hits an opaque surface (:mod:`~greenscapes.sim.raycast`): the pixels whose rays reach a
building are given (``open_px``), the trunks zero the others they hit. An object inside a sphere of
centre c and radius ρ, seen from the eye o at distance d = |c − o| > ρ, lies in the cone of
directions within α = arcsin(ρ/d) of ĉ = (c − o)/d. With θ_c the zenith angle of ĉ and φ_c its
azimuth (clockwise from north), a direction of the cone has

    θ ∈ [θ_c − α, θ_c + α],   |φ − φ_c| ≤ Δφ = arcsin(sin α / sin θ_c)

unless the cone holds the zenith (θ_c ≤ α) or the nadir (θ_c ≥ π − α), when every azimuth occurs.
The image radius R(θ) (sin θ or √2·sin(θ/2), :func:`~greenscapes.sim.views.fisheye_theta`) grows
with θ, so the cone's pixels lie in the bounding box of the polar sector
{R(θ_min) ≤ r ≤ R(θ_max), |φ − φ_c| ≤ Δφ} with u = r·sin φ, v = r·cos φ, padded by one pixel; an eye
inside the sphere tests the whole image. Crowns are bounded by the sphere of their largest semi-axis,
trunks (upward rays from the eye reach only their part above it) by the sphere around the cylinder
from the eye's height to their top. A pixel's product runs over its crowns in instance order, as in
:func:`~greenscapes.sim.raycast.cast_rays_reference` (the grid kernel multiplies in traversal order,
which agrees to rounding).

**Eye-level classes** (:func:`splat_eye_classes`). The level pinhole camera's first hit is
VEGETATION when a crown is entered before the static hit (building or ground, at distance t_s per
pixel, ∞ for sky) or a trunk is hit no later than it (the ray caster's tie order), else the static
class. Every row of a column shares the horizontal direction ĥ of the column, so an object bounded
horizontally by a circle of radius ρ (max(a, b) for a crown, the trunk's radius) and vertically by
z − o_z ∈ [k0, k1] meets column ĥ only if the circle cuts the half-line o + s·ĥ, s ∈ [s0, s1], and
then only in the rows whose slope lies in the range of
:func:`~greenscapes.sim.column_cast.cast_columns`. The columns are bounded first: in the camera's
right/forward frame the circle's centre (X, Z) subtends the angles atan2(X, Z) ± arcsin(ρ/√(X² + Z²)),
whose tangents (clipped to the half-space ahead) bound the columns' x/z, which grows from the first
column to the last.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from greenscapes.sim.column_cast import row_range, slope_range
from greenscapes.sim.ray_primitives import VEGETATION, crown_entry, trunk_entry
from greenscapes.sim.raycast import RayGeometry

#: Relative and absolute padding of the bounding-sphere radii [-, m]: the box only has to hold every
#: pixel that can hit, the exact tests decide.
SPHERE_PAD = (1e-9, 1e-6)


def splat_fisheye(
    geom: RayGeometry,
    origin_m: np.ndarray,
    directions: np.ndarray,
    open_px: np.ndarray,
    size_px: int,
    equisolid: bool = False,
) -> np.ndarray:
    """(N²,) float32 transmittance of the pixels of an N × N upward fisheye from ``origin_m`` (x, y, z)
    [m], over the crowns and trunks of ``geom`` (its buildings are not read; module docstring).

    Parameters
    ----------
    geom
        The scene's ray geometry; only its crowns (centres, semi-axes, τ) and trunks are splatted.
    origin_m
        (3,) eye position [m].
    directions
        (N², 3) unit ray directions of the pixels, row-major (:func:`~greenscapes.sim.views.fisheye_rays`).
    open_px
        (N²,) bool, the pixels to compute: valid pixels whose ray reaches no building. The others
        read 0.
    size_px
        N.
    equisolid
        The lens projection: R(θ) = √2·sin(θ/2) instead of sin θ.
    """
    n = int(size_px)
    d = np.ascontiguousarray(directions, dtype=np.float64)
    mask = np.ascontiguousarray(open_px, dtype=np.bool_)
    if d.shape != (n * n, 3) or mask.shape != (n * n,):
        raise ValueError(f"a {n} px fisheye needs ({n * n}, 3) directions and ({n * n},) open pixels, "
                         f"got {d.shape} and {mask.shape}")  # fmt: skip
    o = np.asarray(origin_m, dtype=np.float64).reshape(3)
    out = mask.astype(np.float64)
    g = geom
    plants = (g.crown_centre_m, g.crown_axes_m, g.crown_tau, g.trunk_radius_m, g.trunk_top_m)
    _fisheye_kernel(float(o[0]), float(o[1]), float(o[2]), *plants, d, mask, n, bool(equisolid), out)
    return out.astype(np.float32)


@njit(cache=True, fastmath=False)
def _radius(theta: float, equisolid: bool) -> float:  # pragma: no cover
    """Image radius R(θ) of a zenith angle θ ∈ [0, π/2]."""
    return math.sqrt(2.0) * math.sin(0.5 * theta) if equisolid else math.sin(theta)


@njit(cache=True, fastmath=False)
def _pixel_box(
    ex: float, ey: float, ez: float, rho: float, n: int, equisolid: bool
) -> tuple[int, int, int, int]:  # pragma: no cover
    """Rows r0..r1 and columns c0..c1 of the pixels whose rays can meet the sphere of radius ρ at
    offset (ex, ey, ez) from the eye (module docstring); r0 > r1 when none can."""
    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
    if dist <= rho:
        return 0, n - 1, 0, n - 1
    alpha = math.asin(rho / dist)
    theta_c = math.acos(min(1.0, max(-1.0, ez / dist)))
    if theta_c - alpha >= 0.5 * math.pi:
        return 0, -1, 0, -1
    r_max = _radius(min(theta_c + alpha, 0.5 * math.pi), equisolid)
    if theta_c <= alpha or theta_c >= math.pi - alpha:
        u0, u1, v0, v1 = -r_max, r_max, -r_max, r_max
    else:
        r_min = _radius(theta_c - alpha, equisolid)
        half = math.asin(min(1.0, math.sin(alpha) / math.sin(theta_c)))
        phi_c = math.atan2(ex, ey)
        u0 = v0 = math.inf
        u1 = v1 = -math.inf
        for r in (r_min, r_max):
            for phi in (phi_c - half, phi_c + half):
                u, v = r * math.sin(phi), r * math.cos(phi)
                u0, u1, v0, v1 = min(u0, u), max(u1, u), min(v0, v), max(v1, v)
        # the sector's extreme points on the axes, at φ = 0, π/2, π, 3π/2 (mod 2π)
        for k in range(-4, 5):
            phi = 0.5 * math.pi * k
            if phi_c - half <= phi <= phi_c + half:
                u, v = r_max * math.sin(phi), r_max * math.cos(phi)
                u0, u1, v0, v1 = min(u0, u), max(u1, u), min(v0, v), max(v1, v)
    # pixel centres: u = (2·col + 1)/N − 1, v = 1 − (2·row + 1)/N
    c0 = max(math.floor(((u0 + 1.0) * n - 1.0) / 2.0) - 1, 0)
    c1 = min(math.ceil(((u1 + 1.0) * n - 1.0) / 2.0) + 1, n - 1)
    r0 = max(math.floor(((1.0 - v1) * n - 1.0) / 2.0) - 1, 0)
    r1 = min(math.ceil(((1.0 - v0) * n - 1.0) / 2.0) + 1, n - 1)
    return r0, r1, c0, c1


@njit(cache=True, fastmath=False)
def _fisheye_kernel(
    ox, oy, oz, centre, axes, tau, r_trunk, trunk_top, dirs, open_px, n, equisolid, out
):  # pragma: no cover
    """Multiply ``out`` (1 on the open pixels) by τ_i on every pixel whose ray crosses crown i, then
    zero every pixel whose ray hits a trunk (see :func:`splat_fisheye`)."""
    rel, pad = SPHERE_PAD
    for i in range(centre.shape[0]):
        cx, cy, cz = centre[i, 0], centre[i, 1], centre[i, 2]
        ia, ib, ih = 1.0 / axes[i, 0], 1.0 / axes[i, 1], 1.0 / axes[i, 2]
        rho = (1.0 + rel) * max(axes[i, 0], axes[i, 1], axes[i, 2]) + pad
        r0, r1, c0, c1 = _pixel_box(cx - ox, cy - oy, cz - oz, rho, n, equisolid)
        for row in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                p = row * n + col
                if not open_px[p]:
                    continue
                ray = (ox, oy, oz, dirs[p, 0], dirs[p, 1], dirs[p, 2])
                if crown_entry(ray, cx, cy, cz, ia, ib, ih) < np.inf:
                    out[p] *= tau[i]
    for i in range(centre.shape[0]):
        top, r = trunk_top[i], r_trunk[i]
        if r <= 0.0 or top < oz:
            continue
        half = 0.5 * (top - oz)
        rho = (1.0 + rel) * math.sqrt(r * r + half * half) + pad
        r0, r1, c0, c1 = _pixel_box(centre[i, 0] - ox, centre[i, 1] - oy, half, rho, n, equisolid)
        for row in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                p = row * n + col
                if open_px[p] and out[p] != 0.0:
                    ray = (ox, oy, oz, dirs[p, 0], dirs[p, 1], dirs[p, 2])
                    if trunk_entry(ray, centre[i, 0], centre[i, 1], r, top) < np.inf:
                        out[p] = 0.0


def splat_eye_classes(
    geom: RayGeometry,
    origin_m: np.ndarray,
    directions: np.ndarray,
    slopes: np.ndarray,
    static_cls: np.ndarray,
    static_dist_m: np.ndarray,
) -> np.ndarray:
    """(h, w) uint8 first-hit classes of a level pinhole camera at ``origin_m`` (3,) [m]: the static
    classes with VEGETATION where a crown or trunk of ``geom`` comes first (module docstring).

    Parameters
    ----------
    geom
        The scene's ray geometry; only its crowns and trunks are read.
    origin_m
        (3,) eye position [m].
    directions, slopes
        (h, w, 3) unit ray directions of the camera and their (w, h)
        :func:`~greenscapes.sim.column_cast.column_slopes`.
    static_cls, static_dist_m
        (h, w) class and distance [m] (∞: sky) of the first hit of the site alone, buildings and
        ground (:func:`~greenscapes.sim.column_cast.cast_columns` of a geometry without plants).
    """
    d = np.ascontiguousarray(directions, dtype=np.float64)
    rows, cols = d.shape[:2]
    shapes = (d.shape[2:], np.shape(slopes), np.shape(static_cls), np.shape(static_dist_m))
    if shapes != ((3,), (cols, rows), (rows, cols), (rows, cols)):
        raise ValueError(
            f"a ({rows}, {cols}) camera needs ({cols}, {rows}) slopes and ({rows}, {cols}) static buffers, "
            f"got {shapes[1]}, {shapes[2]} and {shapes[3]}"
        )
    heading = np.column_stack([d[0, :, 0], d[0, :, 1]])
    heading = np.ascontiguousarray(heading / np.hypot(heading[:, 0], heading[:, 1])[:, None])
    fx, fy = heading[cols // 2]
    ratio = (heading[:, 0] * fy - heading[:, 1] * fx) / (heading[:, 0] * fx + heading[:, 1] * fy)
    if not (np.diff(ratio) > 0).all():
        raise ValueError("the columns' headings must turn right from the first column to the last")
    o = np.asarray(origin_m, dtype=np.float64).reshape(3)
    out = np.array(static_cls, dtype=np.uint8, copy=True)
    g = geom
    plants = (g.crown_centre_m, g.crown_axes_m, g.trunk_radius_m, g.trunk_top_m)
    m = np.ascontiguousarray(slopes, dtype=np.float64)
    static_t = np.ascontiguousarray(static_dist_m, dtype=np.float64)
    camera = (d, m, heading, float(fx), float(fy), np.ascontiguousarray(ratio))
    _eye_kernel(float(o[0]), float(o[1]), float(o[2]), *plants, *camera, static_t, out)
    return out


@njit(cache=True, fastmath=False)
def _column_span(
    ex: float, ey: float, rho: float, fx: float, fy: float, ratio: np.ndarray
) -> tuple[int, int]:  # pragma: no cover
    """Columns c0..c1 whose headings can cut the horizontal circle of radius ρ at offset (ex, ey) from
    the eye, for headings of (increasing) x/z ``ratio`` in the frame of forward (fx, fy) (module
    docstring), widened by one column each way; c0 > c1 when none can."""
    cols = ratio.shape[0]
    x, z = ex * fy - ey * fx, ex * fx + ey * fy  # right, forward
    dist = math.sqrt(x * x + z * z)
    if dist <= rho:
        return 0, cols - 1
    centre, alpha = math.atan2(x, z), math.asin(rho / dist)
    lo, hi = max(centre - alpha, -0.5 * math.pi), min(centre + alpha, 0.5 * math.pi)
    if lo >= hi:
        return 0, -1
    c0 = int(np.searchsorted(ratio, math.tan(lo))) - 1
    c1 = int(np.searchsorted(ratio, math.tan(hi))) + 1
    return max(c0, 0), min(c1, cols - 1)


@njit(cache=True, fastmath=False)
def _eye_kernel(
    ox, oy, oz, centre, axes, r_trunk, trunk_top, dirs, slopes, heading, fx, fy, ratio, static_t, out
):  # pragma: no cover
    """Set ``out`` to VEGETATION on every pixel whose ray enters a crown before its static hit or hits
    a trunk no later than it (see :func:`splat_eye_classes`)."""
    for kind in range(2):  # crowns, then trunks
        for i in range(centre.shape[0]):
            ex, ey = centre[i, 0] - ox, centre[i, 1] - oy
            top, ia, ib, ih = 0.0, 1.0, 1.0, 1.0
            if kind == 0:
                rho = max(axes[i, 0], axes[i, 1])
                k0, k1 = centre[i, 2] - axes[i, 2] - oz, centre[i, 2] + axes[i, 2] - oz
                ia, ib, ih = 1.0 / axes[i, 0], 1.0 / axes[i, 1], 1.0 / axes[i, 2]
            else:
                rho, top = r_trunk[i], trunk_top[i]
                if rho <= 0.0 or top <= 0.0:
                    continue
                k0, k1 = -oz, top - oz
            c0, c1 = _column_span(ex, ey, rho, fx, fy, ratio)
            for col in range(c0, c1 + 1):
                hx, hy = heading[col, 0], heading[col, 1]
                side = ex * hy - ey * hx
                if abs(side) > rho:
                    continue
                half = math.sqrt(rho * rho - side * side)
                s_mid = ex * hx + ey * hy
                if s_mid + half < 0.0:
                    continue
                m_lo, m_hi = slope_range(max(s_mid - half, 0.0), s_mid + half, k0, k1)
                ra, rb = row_range(slopes[col], m_lo, m_hi)
                for r in range(ra, rb + 1):
                    if out[r, col] == VEGETATION:
                        continue
                    ray = (ox, oy, oz, dirs[r, col, 0], dirs[r, col, 1], dirs[r, col, 2])
                    if kind == 0:
                        te = crown_entry(ray, centre[i, 0], centre[i, 1], centre[i, 2], ia, ib, ih)
                        if te < static_t[r, col]:
                            out[r, col] = VEGETATION
                    else:
                        te = trunk_entry(ray, centre[i, 0], centre[i, 1], rho, top)
                        if te < np.inf and te <= static_t[r, col]:
                            out[r, col] = VEGETATION
