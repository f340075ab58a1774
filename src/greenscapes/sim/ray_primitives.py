"""Ray–primitive tests of the ray caster (numba, one ray at a time).

The primitives and the hit order are defined in :mod:`greenscapes.sim.raycast`; its kernel and its
plain-Python reference use these functions, so that they agree exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

SKY, VEGETATION, BUILDING, GROUND = 0, 1, 2, 3
#: Object kinds of the grid cell lists.
CROWNS, TRUNKS, WALLS, ROOFS = 0, 1, 2, 3

#: A ray (ox, oy, oz, dx, dy, dz): origin [m] and unit direction, passed by value to the primitives.
Ray = tuple[float, float, float, float, float, float]


@njit(cache=True, fastmath=False)
def crown_entry(ray: Ray, cx: float, cy: float, cz: float, ia: float, ib: float, ih: float) -> float:
    """Entry distance max(t⁰, 0) of a ray (ox, oy, oz, dx, dy, dz) into the ellipsoid of centre c and
    inverse semi-axes (ia, ib, ih), ∞ if its chord ahead is empty.

    With p = (o − c)·inv, q = d·inv: |p + t·q|² = 1 ⇔ A t² + 2B t + C = 0, A = q·q, B = p·q,
    C = p·p − 1; the chord is t ∈ [(−B − √Δ)/A, (−B + √Δ)/A], Δ = B² − A·C > 0, kept if t¹ > 0.
    """
    ox, oy, oz, dx, dy, dz = ray
    px, py, pz = (ox - cx) * ia, (oy - cy) * ib, (oz - cz) * ih
    qx, qy, qz = dx * ia, dy * ib, dz * ih
    a = qx * qx + qy * qy + qz * qz
    b = px * qx + py * qy + pz * qz
    disc = b * b - a * (px * px + py * py + pz * pz - 1.0)
    if disc <= 0.0:
        return np.inf
    s = np.sqrt(disc)
    if (s - b) / a <= 0.0:
        return np.inf
    return max((-b - s) / a, 0.0)


@njit(cache=True, fastmath=False)
def trunk_entry(ray: Ray, cx: float, cy: float, r: float, top: float) -> float:
    """Entry distance of a ray into the solid cylinder (x−cx)² + (y−cy)² ≤ r², 0 ≤ z ≤ top (∞: miss).

    The ray's interval in the disc (a quadratic in t, or all t for a vertical ray inside it) is
    intersected with its interval in the slab 0 ≤ z ≤ top.
    """
    ox, oy, oz, dx, dy, dz = ray
    if r <= 0.0 or top <= 0.0:
        return np.inf
    px, py = ox - cx, oy - cy
    a = dx * dx + dy * dy
    cc = px * px + py * py - r * r
    t0, t1 = -np.inf, np.inf
    if a == 0.0:
        if cc > 0.0:
            return np.inf
    else:
        b = px * dx + py * dy
        disc = b * b - a * cc
        if disc <= 0.0:
            return np.inf
        s = np.sqrt(disc)
        t0, t1 = (-b - s) / a, (-b + s) / a
    if dz == 0.0:
        if oz < 0.0 or oz > top:
            return np.inf
    else:
        za, zb = -oz / dz, (top - oz) / dz
        t0, t1 = max(t0, min(za, zb)), min(t1, max(za, zb))
    if t0 > t1 or t1 < 0.0:
        return np.inf
    return max(t0, 0.0)


@njit(cache=True, fastmath=False)
def wall_hit(ray: Ray, x0: float, y0: float, x1: float, y1: float, height: float) -> float:
    """Hit distance of a ray on the vertical quad over segment (x0, y0)–(x1, y1), 0 ≤ z ≤ height.

    o + t·d = P₀ + s·e (in xy, e = P₁ − P₀) gives t = (w×e)/(d×e), s = (w×d)/(d×e) with w = P₀ − o;
    a hit needs t ≥ 0, 0 ≤ s ≤ 1 and 0 ≤ z(t) ≤ height (rays parallel to the wall miss it).
    """
    ox, oy, oz, dx, dy, dz = ray
    ex, ey = x1 - x0, y1 - y0
    den = dx * ey - dy * ex
    if den == 0.0:
        return np.inf
    wx, wy = x0 - ox, y0 - oy
    t = (wx * ey - wy * ex) / den
    s = (wx * dy - wy * dx) / den
    if t < 0.0 or s < 0.0 or s > 1.0:
        return np.inf
    zt = oz + t * dz
    if zt < 0.0 or zt > height:
        return np.inf
    return t


@njit(cache=True, fastmath=False)
def roof_hit(ray: Ray, height: float, bbox: np.ndarray, j: int, walls: np.ndarray, k0: int, k1: int) -> float:
    """Hit distance of a ray on the roof plane z = height of building j (xy bounds ``bbox[j]``)
    inside the polygon of ring segments ``walls[k0:k1]`` (even–odd rule: a horizontal ray from the
    point crosses an odd number of edges)."""
    ox, oy, oz, dx, dy, dz = ray
    if dz == 0.0:
        return np.inf
    t = (height - oz) / dz
    if t < 0.0:
        return np.inf
    x, y = ox + t * dx, oy + t * dy
    if x < bbox[j, 0] or x > bbox[j, 2] or y < bbox[j, 1] or y > bbox[j, 3]:
        return np.inf
    inside = False
    for k in range(k0, k1):
        x0, y0, x1, y1 = walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return t if inside else np.inf


@njit(cache=True, fastmath=False)
def slab(ok: float, dk: float, lo: float, hi: float, t_in: float, t_out: float) -> tuple[float, float]:
    """The part of the ray interval [t_in, t_out] in which o_k + t·d_k lies in [lo, hi] (empty:
    t_in > t_out; a ray parallel to the slab keeps or loses all of it)."""
    if dk == 0.0:
        return (t_in, t_out) if lo <= ok <= hi else (t_in, -1.0)
    ta, tb = (lo - ok) / dk, (hi - ok) / dk
    return max(t_in, min(ta, tb)), min(t_out, max(ta, tb))


@njit(cache=True, fastmath=False)
def dda_start(
    ox: float, oy: float, dx: float, dy: float, t_in: float, gx0: float, gy0: float, cell: float, nx: int,
    ny: int,
) -> tuple[int, int, int, int, float, float, float, float]:  # fmt: skip
    """The first cell (ix, iy) of a 2-D grid traversal (Amanatides–Woo) entered at distance t_in, the
    steps (sx, sy) = ±1, the distances (tx, ty) of the next x and y cell boundaries and (dtx, dty)
    between boundaries (∞ along an axis the ray does not move on)."""
    ix = min(max(int(np.floor((ox + t_in * dx - gx0) / cell)), 0), nx - 1)
    iy = min(max(int(np.floor((oy + t_in * dy - gy0) / cell)), 0), ny - 1)
    sx, sy = (1 if dx > 0.0 else -1), (1 if dy > 0.0 else -1)
    tx = ty = dtx = dty = np.inf
    if dx != 0.0:
        tx, dtx = (gx0 + (ix + (sx > 0)) * cell - ox) / dx, cell / abs(dx)
    if dy != 0.0:
        ty, dty = (gy0 + (iy + (sy > 0)) * cell - oy) / dy, cell / abs(dy)
    return ix, iy, sx, sy, tx, ty, dtx, dty


@njit(cache=True, fastmath=False)
def better(t: float, c: int, i: int, bt: float, bc: int, bi: int) -> bool:
    """Whether hit (t, class, instance) precedes (bt, bc, bi) in the lexicographic order."""
    return t < bt or (t == bt and (c < bc or (c == bc and i < bi)))
