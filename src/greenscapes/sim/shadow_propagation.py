"""Shadow propagation in a voxel grid (Palubicki et al. 2009): crowns to voxel weights, and the
pyramid convolution that spreads their shadow downward, with its plain per-voxel reference.

Voxel weights
    A crown is the solid ellipsoid of semi-axes a, b, h = c·(1 − ρ)/2 centred at height
    cz = c·ρ + h (as in :mod:`greenscapes.sim.raycast`). k_shade is the shadow strength of one
    fully occupied 1 m voxel, 1 − exp(−G·LAD·1 m), so the crown's optical depth per metre of vertical
    path is μ = −ln(1 − k_shade). Each voxel column is sampled at n × n points (n = ``subsamples``);
    at each point the vertical chord of the ellipsoid, [cz − h√(1 − r²), cz + h√(1 − r²)] with
    r² = ((x − cx)/a)² + ((y − cy)/b)², is intersected with every layer exactly. The voxel's optical
    depth is D = Σ_crowns μ·ℓ̄, ℓ̄ the chord length inside the voxel averaged over the n² points
    (fractional occupancy, continuous in the crown sizes), and its weight is

        a_v = 1 − exp(−D),

    which is k_shade for a voxel filled by one crown (v = 1 m) and 1 − ∏(1 − k_i) where crowns overlap.

Propagation
    Each voxel (r, c, k) adds a_v·w_q to the voxels (r + Δr_q + p, c + Δc_q + p′, k − q), |p|, |p′| ≤ q,
    for q = 0 … q_max: a pyramid widening by one voxel per layer, sheared toward the anti-solar
    direction. For the unit vector ŝ toward the sun (s_z > 0):

        w_q = κ·b^(−q·v/s_z) / (2q + 1)²,
        Δc_q = rint(−(q + ½)·s_x/s_z),   Δr_q = rint(+(q + ½)·s_y/s_z)

    with the gain κ > 0 [-] and the attenuation base b ≥ 1 [per metre of path] (defaults κ = 1.32,
    b = 1, calibrated in :mod:`greenscapes.sim.shade`). s[j] is the shadow on the floor
    z = j·v of layer j, so the ground layer holds the shadow on the ground plane z = 0: the drop from
    the centre of the source voxel, z = (k + ½)·v, to the floor of layer k − q is (q + ½)·v, which
    the ray toward the anti-solar direction crosses with the horizontal offset (q + ½)·v·(−s_x, −s_y)/s_z
    (rows grow southward). Offsets are rounded to the nearest voxel (``numpy.rint``, ties to even;
    the position error is ≤ v/2 per layer and does not depend on the scene, so the metric stays
    continuous in the crown sizes).

    Departure from METHODS ("Path shade — shadow propagation": Δs = a·b^(−q) with b > 1, no
    normalisation). There a voxel's total shadow on the layer q below is (2q + 1)²·b^(−q/s_z), which
    depends strongly on q, so the voxels nearest the ground dominate and the shadow of a deep crown
    is centred well short of its projection (at b = 1.98 and sun elevations 30–70°, by 4–7 m for
    crowns centred at 8 m with semi-axes 4 m and at 12 m with semi-height 5 m, the deep crowns of
    ``tests/test_shade.py``). Dividing by the pyramid area makes every voxel cast the same total shadow
    κ·a_v·b^(−q·v/s_z), and with b = 1 the propagation conserves mass like the direct beam: the
    shadow of a centrally symmetric crown is centred at the ground projection of its centre,
    h·cot(elevation) along the anti-solar azimuth (to within the rounding; ``tests/test_shade.py``
    checks one voxel). The ground shadow at a point is then κ times the sum over the layers above it
    of the mean voxel weight in the 45° inverted pyramid (sheared toward the sun) with its apex at the
    point, a cone-averaged optical sum. b > 1 is still accepted; it weakens the shadow of the higher
    voxels, the more so the lower the sun, and moves the centroid back toward the crown base.

    q_max spans the whole grid (q_max + 1 = ``max_height_m``/v layers): a 20 m crown shades the
    ground. It is a linear convolution: per source layer k a box sum of side 2q + 1 over a
    summed-area table, shifted by (Δr_q, Δc_q) — :func:`propagate` (numba);
    :func:`propagate_reference` is the per-voxel loop.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from greenscapes.errors import ConfigError
from greenscapes.geo import Grid

if TYPE_CHECKING:
    from greenscapes.scene import Scene

#: Largest k_shade used in μ = −ln(1 − k_shade), so that a fully opaque voxel stays finite.
MAX_K_SHADE = 1.0 - 1e-6


def crown_arrays(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 3) crown centres [m], (n, 3) semi-axes (a, b, h) [m], (n,) optical depth μ [1/m].

    h = c·(1 − ρ)/2, cz = c·ρ + h, μ = −ln(1 − k_shade) (k_shade clipped to [0, :data:`MAX_K_SHADE`]).
    """
    centre, axes = scene.crowns()
    return centre, axes, -np.log1p(-np.clip(scene.z[:, 3], 0.0, MAX_K_SHADE))


@njit(cache=True)
def _voxelize_kernel(centre, axes, mu, x0, y0, v, sub, a, bbox):  # pragma: no cover - numba
    nz, ny, nx = a.shape
    inv_area = 1.0 / (sub * sub)
    for i in range(centre.shape[0]):
        cx, cy, cz = centre[i, 0], centre[i, 1], centre[i, 2]
        ax, by, hz = axes[i, 0], axes[i, 1], axes[i, 2]
        if ax <= 0.0 or by <= 0.0 or hz <= 0.0 or mu[i] <= 0.0:
            continue
        c0 = max(math.floor((cx - ax - x0) / v), 0)
        c1 = min(math.floor((cx + ax - x0) / v) + 1, nx)
        r0 = max(math.floor((y0 - cy - by) / v), 0)
        r1 = min(math.floor((y0 - cy + by) / v) + 1, ny)
        k0 = max(math.floor((cz - hz) / v), 0)
        k1 = min(math.floor((cz + hz) / v) + 1, nz)
        if c0 >= c1 or r0 >= r1 or k0 >= k1:
            continue
        for k in range(k0, k1):
            bbox[k, 0] = min(bbox[k, 0], r0)
            bbox[k, 1] = max(bbox[k, 1], r1)
            bbox[k, 2] = min(bbox[k, 2], c0)
            bbox[k, 3] = max(bbox[k, 3], c1)
        for r in range(r0, r1):
            for c in range(c0, c1):
                for su in range(sub):
                    dx = (x0 + (c + (su + 0.5) / sub) * v - cx) / ax
                    for sv in range(sub):
                        dy = (y0 - (r + (sv + 0.5) / sub) * v - cy) / by
                        rr = dx * dx + dy * dy
                        if rr >= 1.0:
                            continue
                        half = hz * math.sqrt(1.0 - rr)
                        lo, hi = cz - half, cz + half
                        for k in range(max(math.floor(lo / v), 0), min(math.floor(hi / v) + 1, nz)):
                            overlap = min(hi, (k + 1) * v) - max(lo, k * v)
                            if overlap > 0.0:
                                a[k, r, c] += mu[i] * overlap * inv_area
    for k in range(nz):
        for r in range(bbox[k, 0], bbox[k, 1]):
            for c in range(bbox[k, 2], bbox[k, 3]):
                a[k, r, c] = 1.0 - math.exp(-a[k, r, c])


def voxelize_crowns(
    centre_m: np.ndarray, axes_m: np.ndarray, mu_per_m: np.ndarray, grid: Grid, n_layers: int, subsamples: int
) -> tuple[np.ndarray, np.ndarray]:
    """Voxel weights a_v = 1 − exp(−Σ μ·ℓ̄) of crowns on ``grid`` × ``n_layers`` (module docstring).

    Parameters
    ----------
    centre_m, axes_m, mu_per_m
        (n, 3) ellipsoid centres, (n, 3) semi-axes (a, b, h) [m], (n,) optical depth per metre [1/m].
    grid
        North-up horizontal grid; its resolution is the voxel side v [m].
    n_layers
        Number of layers nz (layer k spans [k·v, (k + 1)·v)).
    subsamples
        n: chords sampled at n × n points per column.

    Returns
    -------
    a : (nz, ny, nx) float32 voxel weights in [0, 1).
    bbox : (nz, 4) int64 half-open row and column ranges (r0, r1, c0, c1) holding every nonzero
        weight of each layer (r0 ≥ r1 when the layer is empty).
    """
    ny, nx = grid.shape
    a = np.zeros((n_layers, ny, nx), dtype=np.float32)
    bbox = np.tile(np.array([ny, 0, nx, 0], dtype=np.int64), (n_layers, 1))
    t = grid.pixel_to_world
    _voxelize_kernel(
        np.ascontiguousarray(centre_m, dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(axes_m, dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(mu_per_m, dtype=np.float64).reshape(-1),
        float(t.c),
        float(t.f),
        float(grid.resolution_m),
        int(subsamples),
        a,
        bbox,
    )
    return a, bbox


def layer_kernels(
    sun_vectors: np.ndarray, n_layers: int, voxel_m: float, b: float, gain: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-sun layer weights and offsets of the sheared pyramid (module docstring).

    w_q = κ·b^(−q·v/s_z)/(2q + 1)² and (Δr_q, Δc_q) = rint((q + ½)·s_y/s_z, −(q + ½)·s_x/s_z).

    Parameters
    ----------
    sun_vectors
        (k, 3) unit vectors ŝ toward the sun (east, north, up), s_z > 0.
    n_layers
        Number of layers q = 0 … n_layers − 1.
    voxel_m
        Voxel side v [m].
    b
        Attenuation base b ≥ 1 [per metre of path].
    gain
        κ > 0: the total ground shadow of one voxel of weight a_v is κ·a_v·b^(−q·v/s_z).

    Returns
    -------
    weights : (k, n_layers) float64.
    offsets : (k, n_layers, 2) int64 (row, column) shifts [voxels].
    """
    s = np.asarray(sun_vectors, dtype=np.float64).reshape(-1, 3)
    if np.any(s[:, 2] <= 0):
        raise ConfigError("shade: every sun vector must point above the horizon (s_z > 0)")
    q = np.arange(n_layers, dtype=np.float64)
    tan_y, tan_x = s[:, 1:2] / s[:, 2:3], s[:, 0:1] / s[:, 2:3]
    weights = gain * np.power(b, -q * voxel_m / s[:, 2:3]) / (2.0 * q + 1.0) ** 2
    drop = q + 0.5
    offsets = np.stack([np.rint(drop * tan_y), np.rint(-drop * tan_x)], axis=-1).astype(np.int64)
    return weights, offsets


@njit(cache=True)
def _propagate_kernel(a, bbox, weights, offsets, layers, rows, cols, out):  # pragma: no cover - numba
    nz, ny, nx = a.shape
    n_sun, n_q = weights.shape
    sat = np.zeros((ny + 1, nx + 1))
    for k in range(nz):
        r0, r1, c0, c1 = bbox[k, 0], bbox[k, 1], bbox[k, 2], bbox[k, 3]
        if r0 >= r1 or c0 >= c1:
            continue
        for r in range(r1 - r0):
            acc = 0.0
            for c in range(c1 - c0):
                acc += a[k, r0 + r, c0 + c]
                sat[r + 1, c + 1] = sat[r, c + 1] + acc
        for li in range(layers.shape[0]):
            q = k - layers[li]
            if q < 0 or q >= n_q:
                continue
            for s in range(n_sun):
                w = weights[s, q]
                dr, dc = offsets[s, q, 0], offsets[s, q, 1]
                for n in range(rows.shape[0]):
                    rr, cc = rows[n] - dr, cols[n] - dc
                    lo_r, hi_r = max(rr - q, r0), min(rr + q + 1, r1)
                    if lo_r >= hi_r:
                        continue
                    lo_c, hi_c = max(cc - q, c0), min(cc + q + 1, c1)
                    if lo_c >= hi_c:
                        continue
                    lo_r -= r0
                    hi_r -= r0
                    lo_c -= c0
                    hi_c -= c0
                    box = sat[hi_r, hi_c] - sat[lo_r, hi_c] - sat[hi_r, lo_c] + sat[lo_r, lo_c]
                    out[s, li, n] += w * box


def layer_bbox(a: np.ndarray) -> np.ndarray:
    """(nz, 4) half-open (r0, r1, c0, c1) of the nonzero weights of each layer (r0 ≥ r1: empty)."""
    nz, ny, nx = a.shape
    bbox = np.tile(np.array([ny, 0, nx, 0], dtype=np.int64), (nz, 1))
    for k in range(nz):
        r, c = np.nonzero(a[k])
        if len(r):
            bbox[k] = (r.min(), r.max() + 1, c.min(), c.max() + 1)
    return bbox


def propagate(
    a: np.ndarray,
    weights: np.ndarray,
    offsets: np.ndarray,
    *,
    ground_only: bool = True,
    cells: tuple[np.ndarray, np.ndarray] | None = None,
    bbox: np.ndarray | None = None,
) -> np.ndarray:
    """Shadow s of the voxel weights ``a`` for k suns (fast: summed-area tables, numba, one core).

    s[k − q](r, c) = Σ_q w_q · Σ_{|p|, |p′| ≤ q} a[k](r − Δr_q − p, c − Δc_q − p′) (module docstring).

    Parameters
    ----------
    a
        (nz, ny, nx) voxel weights.
    weights, offsets
        (k, n_q) and (k, n_q, 2) from :func:`layer_kernels`; layers q ≥ n_q add nothing.
    ground_only
        Only the ground layer (k = 0) instead of every layer.
    cells
        (rows, cols) of the cells to compute; default all cells.
    bbox
        :func:`layer_bbox` of ``a`` when already known.

    Returns
    -------
    (k, ny, nx), or (k, m) at m ``cells``, when ``ground_only``; else (k, nz, ny, nx) or (k, nz, m).
    """
    nz, ny, nx = a.shape
    if cells is None:
        rr, cc = np.divmod(np.arange(ny * nx, dtype=np.int64), nx)
    else:
        rr, cc = (np.ascontiguousarray(x, dtype=np.int64) for x in cells)
    layers = np.zeros(1, dtype=np.int64) if ground_only else np.arange(nz, dtype=np.int64)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    out = np.zeros((w.shape[0], len(layers), len(rr)))
    _propagate_kernel(
        np.ascontiguousarray(a, dtype=np.float32),
        layer_bbox(a) if bbox is None else bbox,
        w,
        np.ascontiguousarray(offsets, dtype=np.int64),
        layers,
        rr,
        cc,
        out,
    )
    shape = (ny, nx) if cells is None else (len(rr),)
    return out.reshape(w.shape[0], *shape) if ground_only else out.reshape(w.shape[0], nz, *shape)


def propagate_reference(a: np.ndarray, weights: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(nz, ny, nx) shadow of one sun by the literal per-voxel pyramid loop (slow; small grids).

    Every voxel (r, c, k) with a > 0 adds a·w_q to (r + Δr_q + p, c + Δc_q + p′, k − q) for
    q = 0 … min(k, n_q − 1), |p|, |p′| ≤ q, inside the grid; ``weights`` (n_q,), ``offsets`` (n_q, 2).
    """
    ny, nx = a.shape[1:]
    s = np.zeros(a.shape)
    for k, r, c in zip(*np.nonzero(a), strict=True):
        for q in range(min(k, len(weights) - 1) + 1):
            for p in range(-q, q + 1):
                for p2 in range(-q, q + 1):
                    rr, cc = r + offsets[q][0] + p, c + offsets[q][1] + p2
                    if 0 <= rr < ny and 0 <= cc < nx:
                        s[k - q, rr, cc] += float(a[k, r, c]) * weights[q]
    return s
