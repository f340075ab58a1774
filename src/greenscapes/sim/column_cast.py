"""First-hit ray casting of a level pinhole camera, one grid traversal per image column.

In a camera whose axis is horizontal (pitch 0, no roll) every pixel of an image column looks along
the same horizontal direction ĥ: the ray of row r is o + t·d_r with d_r ∝ (ĥ, m_r), its slope
m_r = d_z/|d_xy| falling from the top row down. At horizontal distance
s ≥ 0 along the column's half-line o_xy + s·ĥ it is at height z_r(s) = o_z + m_r·s.

The kernel walks the grid of :class:`~greenscapes.sim.raycast.RayGeometry` once per column (a 2-D
DDA along ĥ, Amanatides–Woo). Each object listed in a visited cell is taken once per column
(mailboxes) and bounded in the column's vertical plane by s ∈ [s0, s1], z ∈ [z0, z1]:

- crown: its horizontal bounding circle, radius max(a, b), cut by the half-line; z ∈ cz ± h;
- trunk: its circle cut by the half-line; z ∈ [0, top];
- wall: the projections of its end points on the line, when they lie on both sides of it (or within
  :data:`SIDE_TOLERANCE_M` of it); z ∈ [0, H];
- roof: the building's bounding box cut by the half-line; z = H.

A ray meets the box only if its slope lies in [min(k0/s0, k0/s1), max(k1/s0, k1/s1)] with
k = z − o_z (k/s is monotone in s; k/0 = ±∞ by the sign of k). The rows of that slope range
(found by bisection, widened by one row each way) that are still open get the exact primitive test of
:mod:`greenscapes.sim.ray_primitives` with their own unit direction, so the class, instance and
distance of every pixel are those of :func:`~greenscapes.sim.raycast.cast_rays` with
``first_hit=True`` and of :func:`~greenscapes.sim.raycast.cast_rays_reference`.

Row r closes when the horizontal distance of its best hit (ground for down-going rows), or where
it rises above the scene's top z_top (up-going rows), lies within the cells visited; the walk ends
when every row is closed or the half-line leaves the grid. The traversal, the cell lists and the
per-object bounds are shared by the column's rows instead of being repeated per ray.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from greenscapes.sim.ray_primitives import (
    BUILDING,
    CROWNS,
    GROUND,
    SKY,
    TRUNKS,
    VEGETATION,
    WALLS,
    better,
    crown_entry,
    dda_start,
    roof_hit,
    slab,
    trunk_entry,
    wall_hit,
)
from greenscapes.sim.raycast import RayGeometry

#: A wall end point this close to a column's line [m] counts as on it (the exact test decides).
SIDE_TOLERANCE_M = 1e-7
#: Largest sine of the angle between the horizontal directions of a column's rows.
PLANE_TOLERANCE = 1e-9


def column_slopes(directions: np.ndarray) -> np.ndarray:
    """(w, h) slopes m = d_z/|d_xy| of the (h, w, 3) unit directions, per column from the top row down.

    Raises ValueError unless the rows of each column share a horizontal direction (within
    :data:`PLANE_TOLERANCE`) and their slopes fall strictly from the top row down, as in a level
    pinhole camera.
    """
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim != 3 or d.shape[2] != 3 or d.shape[0] < 1:
        raise ValueError(f"directions must be (h, w, 3), not {d.shape}")
    h_len = np.hypot(d[..., 0], d[..., 1])
    if not (h_len > 0).all():
        raise ValueError("a column camera needs rays with a horizontal component")
    hx, hy = d[..., 0] / h_len, d[..., 1] / h_len
    if np.abs(hx * hy[:1] - hy * hx[:1]).max() > PLANE_TOLERANCE:
        raise ValueError("the rows of a column do not share a horizontal direction")
    slopes = d[..., 2] / h_len
    if not (np.diff(slopes, axis=0) < 0).all():
        raise ValueError("the rows' slopes must fall from the top row down")
    return np.ascontiguousarray(slopes.T)


@njit(cache=True, fastmath=False)
def slope_range(s0: float, s1: float, k0: float, k1: float) -> tuple[float, float]:
    """Slopes m of the rays from the eye that can meet the box s ∈ [s0, s1], z − o_z ∈ [k0, k1]
    (0 ≤ s0 ≤ s1): [min(k0/s0, k0/s1), max(k1/s0, k1/s1)]. When the box reaches the eye's vertical
    (s0 = 0), k0 ≤ 0 leaves the range open below (−∞) and k1 ≥ 0 open above (+∞)."""
    lo = k0 / s1 if s1 > 0.0 else -np.inf
    hi = k1 / s1 if s1 > 0.0 else np.inf
    if s0 > 0.0:
        lo, hi = min(lo, k0 / s0), max(hi, k1 / s0)
    else:
        lo = -np.inf if k0 <= 0.0 else lo
        hi = np.inf if k1 >= 0.0 else hi
    return lo, hi


@njit(cache=True, fastmath=False)
def row_range(slopes: np.ndarray, lo: float, hi: float) -> tuple[int, int]:
    """Rows r whose slope m_r (falling with r) lies in [lo, hi], widened by one row each way (by
    bisection; empty when first > last)."""
    rows = slopes.shape[0]
    a, b = 0, rows
    while a < b:  # first row with m_r ≤ hi
        mid = (a + b) // 2
        if slopes[mid] > hi:
            a = mid + 1
        else:
            b = mid
    first = a
    a, b = first, rows
    while a < b:  # first row with m_r < lo
        mid = (a + b) // 2
        if slopes[mid] >= lo:
            a = mid + 1
        else:
            b = mid
    return max(first - 1, 0), min(a, rows - 1)


@njit(cache=True, fastmath=False)
def _column_kernel(
    origin, dirs, slopes, crowns, trunks, walls, roofs, grid, lists, out
):  # pragma: no cover - numba
    """The column kernel (see the module docstring); argument tuples as packed by :func:`cast_columns`."""
    centre, axes = crowns
    r_trunk, trunk_top = trunks
    wall_xy, wall_h, wall_b = walls
    b_height, b_bbox, b_wall_start = roofs
    gx0, gy0, cell, nx, ny, z_top = grid
    start, items = lists
    out_cls, out_inst, out_dist = out
    rows, cols = dirs.shape[0], dirs.shape[1]
    ox, oy, oz = origin[0], origin[1], origin[2]
    n, m, q = centre.shape[0], wall_xy.shape[0], b_height.shape[0]
    inv = 1.0 / axes
    r_xy = np.empty(n)
    for i in range(n):
        r_xy[i] = max(axes[i, 0], axes[i, 1])
    marks = np.full((4, max(n, m, q, 1)), -1, dtype=np.int64)
    bt, bc, bi = np.empty(rows), np.empty(rows, dtype=np.int64), np.empty(rows, dtype=np.int64)
    ct, ci = np.empty(rows), np.empty(rows, dtype=np.int64)
    h_len, lim = np.empty(rows), np.empty(rows)
    gx1, gy1 = gx0 + nx * cell, gy0 + ny * cell
    for col in range(cols):
        for r in range(rows):
            dx, dy, dz = dirs[r, col, 0], dirs[r, col, 1], dirs[r, col, 2]
            h_len[r] = math.sqrt(dx * dx + dy * dy)
            bt[r], bc[r], bi[r], ct[r], ci[r] = np.inf, SKY, -1, np.inf, -1
            if dz < 0.0:
                bt[r], bc[r] = -oz / dz, GROUND
            # lim: the horizontal distance beyond which the row's result cannot change
            lim[r] = bt[r] * h_len[r]
            if dz > 0.0:
                lim[r] = (z_top - oz) / dz * h_len[r]
        hx, hy = dirs[0, col, 0] / h_len[0], dirs[0, col, 1] / h_len[0]
        open_lo, open_hi = 0, rows - 1
        # clip the half-line to the grid's xy box
        s_in, s_out = slab(ox, hx, gx0, gx1, 0.0, np.inf)
        s_in, s_out = slab(oy, hy, gy0, gy1, s_in, s_out)
        if s_in <= s_out:
            ix, iy, sx, sy, tx, ty, dtx, dty = dda_start(ox, oy, hx, hy, s_in, gx0, gy0, cell, nx, ny)
            s_enter = s_in
            while True:
                c = iy * nx + ix
                s_exit = min(tx, ty, s_out)
                for kind in range(4):
                    for j in range(start[kind, c], start[kind, c + 1]):
                        i = items[j]
                        if marks[kind, i] == col:
                            continue
                        marks[kind, i] = col
                        # the object's box in the column plane: s ∈ [s0, s1], z − o_z ∈ [k0, k1]
                        if kind <= TRUNKS:  # CROWNS or TRUNKS
                            ex, ey = centre[i, 0] - ox, centre[i, 1] - oy
                            rad = r_xy[i] if kind == CROWNS else r_trunk[i]
                            side = ex * hy - ey * hx
                            if abs(side) > rad:
                                continue
                            half = math.sqrt(rad * rad - side * side)
                            s_mid = ex * hx + ey * hy
                            s0, s1 = s_mid - half, s_mid + half
                            if kind == CROWNS:
                                k0, k1 = centre[i, 2] - axes[i, 2] - oz, centre[i, 2] + axes[i, 2] - oz
                            else:
                                k0, k1 = -oz, trunk_top[i] - oz
                        elif kind == WALLS:
                            ax_, ay_ = wall_xy[i, 0] - ox, wall_xy[i, 1] - oy
                            bx_, by_ = wall_xy[i, 2] - ox, wall_xy[i, 3] - oy
                            ea, eb = ax_ * hy - ay_ * hx, bx_ * hy - by_ * hx
                            if min(ea, eb) > SIDE_TOLERANCE_M or max(ea, eb) < -SIDE_TOLERANCE_M:
                                continue
                            sa, sb = ax_ * hx + ay_ * hy, bx_ * hx + by_ * hy
                            s0, s1 = min(sa, sb), max(sa, sb)
                            k0, k1 = -oz, wall_h[i] - oz
                        else:  # ROOFS
                            s0, s1 = slab(ox, hx, b_bbox[i, 0], b_bbox[i, 2], 0.0, np.inf)
                            s0, s1 = slab(oy, hy, b_bbox[i, 1], b_bbox[i, 3], s0, s1)
                            if s0 > s1:
                                continue
                            k0 = k1 = b_height[i] - oz
                        if s1 < 0.0:
                            continue
                        m_lo, m_hi = slope_range(max(s0, 0.0), s1, k0, k1)
                        ra, rb = row_range(slopes[col], m_lo, m_hi)
                        for r in range(max(ra, open_lo), min(rb, open_hi) + 1):
                            if lim[r] <= s_enter:
                                continue
                            ray = (ox, oy, oz, dirs[r, col, 0], dirs[r, col, 1], dirs[r, col, 2])
                            if kind == CROWNS:
                                te = crown_entry(
                                    ray, centre[i, 0], centre[i, 1], centre[i, 2], inv[i, 0], inv[i, 1],
                                    inv[i, 2],
                                )  # fmt: skip
                                if te < ct[r] or (te == ct[r] and i < ci[r]):
                                    ct[r], ci[r] = te, i
                                    lim[r] = min(lim[r], te * h_len[r])
                                continue
                            if kind == TRUNKS:
                                te = trunk_entry(ray, centre[i, 0], centre[i, 1], r_trunk[i], trunk_top[i])
                                hc, hi_ = VEGETATION, i
                            elif kind == WALLS:
                                te = wall_hit(
                                    ray, wall_xy[i, 0], wall_xy[i, 1], wall_xy[i, 2], wall_xy[i, 3], wall_h[i]
                                )
                                hc, hi_ = BUILDING, wall_b[i]
                            else:
                                te = roof_hit(
                                    ray, b_height[i], b_bbox, i, wall_xy, b_wall_start[i], b_wall_start[i + 1]
                                )
                                hc, hi_ = BUILDING, i
                            if better(te, hc, hi_, bt[r], bc[r], bi[r]):
                                bt[r], bc[r], bi[r] = te, hc, hi_
                                lim[r] = min(lim[r], te * h_len[r])
                while open_lo <= open_hi and lim[open_lo] <= s_exit:
                    open_lo += 1
                while open_hi >= open_lo and lim[open_hi] <= s_exit:
                    open_hi -= 1
                if open_lo > open_hi or s_exit >= s_out:
                    break
                s_enter = s_exit
                if tx < ty:
                    ix, tx = ix + sx, tx + dtx
                else:
                    iy, ty = iy + sy, ty + dty
                if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                    break
        for r in range(rows):
            if ct[r] < bt[r]:
                out_cls[r, col], out_inst[r, col] = VEGETATION, ci[r]
            else:
                out_cls[r, col], out_inst[r, col] = bc[r], bi[r]
            out_dist[r, col] = min(bt[r], ct[r])


def cast_columns(
    geom: RayGeometry,
    origin_m: np.ndarray,
    directions: np.ndarray,
    slopes: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-hit class (h, w) uint8, instance (h, w) int32 and distance (h, w) [m] (∞: sky) of the
    (h, w, 3) unit ``directions`` of a level pinhole camera at ``origin_m`` (3,) (module docstring).

    ``slopes`` is :func:`column_slopes` of the directions (computed, and checked, when not given).
    The result equals :func:`~greenscapes.sim.raycast.cast_rays` with ``first_hit=True``.
    """
    d = np.ascontiguousarray(directions, dtype=np.float64)
    m = column_slopes(d) if slopes is None else np.ascontiguousarray(slopes, dtype=np.float64)
    if m.shape != (d.shape[1], d.shape[0]):
        raise ValueError(f"slopes {m.shape} do not fit directions {d.shape}")
    o = np.ascontiguousarray(origin_m, dtype=np.float64).reshape(3)
    rows, cols = d.shape[:2]
    out = (
        np.empty((rows, cols), dtype=np.uint8),
        np.empty((rows, cols), dtype=np.int32),
        np.empty((rows, cols), dtype=np.float64),
    )
    g = geom
    _column_kernel(
        o,
        d,
        m,
        (g.crown_centre_m, g.crown_axes_m),
        (g.trunk_radius_m, g.trunk_top_m),
        (g.wall_xy_m, g.wall_height_m, g.wall_building),
        (g.building_height_m, g.building_bbox_m, g.building_wall_start),
        (*g.grid_origin_m, g.cell_m, *g.grid_shape, g.z_top_m),
        (g.cell_start, g.cell_items),
        out,
    )
    return out
