"""Layout-only style descriptors of plant positions (METHODS.md, "Style descriptors").

Both descriptors work on point coordinates in EPSG:3857 (Web Mercator metres), as the method
asks. Bearings are measured clockwise from north (+y), in degrees. Points are assumed distinct
(a coincident pair has no bearing).

- Orientation entropy: H = −Σ_i p_i·ln p_i over a histogram of nearest-neighbour bearings
  modulo 180°. Low for axis-aligned grids (a square grid gives ln 2), high for irregular layouts
  (the maximum is ln(bins), ln 36 ≈ 3.58).
- Linearity: the percentage of points whose two nearest neighbours are collinear with the point.

Rotation-stable and density descriptors of a planting layout, used to check that generated parks
look like real parks, work in local metric coordinates (metres, x east, y north):

- :func:`soft_orientation_entropy`: the orientation entropy with each bearing spread over the bins
  by a circular kernel, so that rotating a layout by a fraction of a bin barely changes it.
- :func:`row_fraction`: the fraction of points in straight runs (rows, allées) found by line fitting.
- :func:`clark_evans_r`: the Clark–Evans aggregation index (1 random, < 1 clumped, > 1 regular).
- :func:`canopy_cover`: the area fraction of a region under the union of the crown discs.
- :func:`mirror_symmetry` and :func:`best_mirror_axis`: the fraction of points mirrored about an axis.
- :func:`open_lawn_fraction`: the open (crown-free) area fraction and the largest open disc.
- :func:`layout_descriptors`: all of them in one JSON-ready dict.
"""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
import pyproj
import shapely
from scipy.spatial import cKDTree

pyproj.network.set_network_enabled(False)

#: Neighbours within this relative distance of the nearest one count as tied nearest neighbours.
TIE_RTOL = 1e-6
#: Most tied nearest neighbours considered per point (4 on a square lattice, 6 on a hexagonal one).
MAX_TIED = 8


@cache
def _to_3857() -> pyproj.Transformer:
    return pyproj.Transformer.from_crs(4326, 3857, always_xy=True)


def to_epsg3857(lonlat_deg: np.ndarray) -> np.ndarray:
    """(n, 2) lon/lat [°] (EPSG:4326) → (n, 2) Web Mercator x/y [m] (EPSG:3857).

    x = R·λ, y = R·ln tan(π/4 + φ/2) with R = 6378137 m.
    """
    ll = np.asarray(lonlat_deg, dtype=float).reshape(-1, 2)
    x, y = _to_3857().transform(ll[:, 0], ll[:, 1])
    return np.column_stack([x, y])


def _bearing_deg(d: np.ndarray) -> np.ndarray:
    """Bearing [°] clockwise from north of displacement vectors d[..., (dx, dy)], in [0, 360)."""
    return np.degrees(np.arctan2(d[..., 0], d[..., 1])) % 360.0


def _tied_nn_bearings(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bearings [°] in [0, 360) from each of n ≥ 2 points to its k = min(n − 1, MAX_TIED) nearest
    neighbours, (n, k), and their weights, (n, k): 1/m on the m tied nearest neighbours, 0 elsewhere."""
    k = min(len(xy) - 1, MAX_TIED)
    dist, idx = cKDTree(xy).query(xy, k=k + 1)
    dist, idx = dist[:, 1:], idx[:, 1:]  # column 0 is the point itself
    tied = dist <= dist[:, :1] * (1.0 + TIE_RTOL)
    return _bearing_deg(xy[idx] - xy[:, None, :]), tied / tied.sum(axis=1, keepdims=True)


def orientation_entropy(xy_3857_m: np.ndarray, bins: int = 36) -> float:
    """Shannon entropy [nats] of nearest-neighbour bearings modulo 180°.

    For each point the bearing θ to its nearest neighbour is taken modulo 180°; a histogram with
    ``bins`` bins of width w = 180°/bins gives p_i, and H = −Σ_i p_i·ln p_i (0 ≤ H ≤ ln bins).

    Bins are centred on multiples of w (the first spans [−w/2, w/2) modulo 180°), so that
    bearings just either side of north–south share a bin. Tied nearest neighbours (distance within
    a relative :data:`TIE_RTOL` of the nearest, at most :data:`MAX_TIED`) share the point's unit
    weight equally: this makes the result independent of the order of the points, and a perfect
    square grid gives exactly ln 2 (bearings 0° and 90° equally often), a rectangular grid of
    unequal spacings 0.

    Parameters
    ----------
    xy_3857_m
        (n, 2) point coordinates [m].
    bins
        Number of histogram bins over [0°, 180°).

    Returns
    -------
    float
        H [nats]; 0.0 for fewer than 2 points.
    """
    xy = np.asarray(xy_3857_m, dtype=float).reshape(-1, 2)
    n = len(xy)
    if n < 2:
        return 0.0
    bearing_deg, weight = _tied_nn_bearings(xy)
    width_deg = 180.0 / bins
    theta = (bearing_deg + width_deg / 2.0) % 180.0
    b = np.minimum((theta / width_deg).astype(np.int64), bins - 1)
    p = np.bincount(b.ravel(), weights=weight.ravel(), minlength=bins) / n
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def linearity_pct(xy_3857_m: np.ndarray, tolerance_deg: float = 5.0) -> float:
    """Percentage [%] of points whose two nearest neighbours are collinear with the point.

    With v1, v2 the vectors from a point to its first and second nearest neighbours, the angle
    at the point is α = arccos(v1·v2 / (|v1|·|v2|)) ∈ [0°, 180°]. The point counts as linear if
    |α − 180°| ≤ tol (it lies between its neighbours on a line) or α ≤ tol (both neighbours lie
    on one side, on a line through the point: the ends of a row). Counting both makes a single
    straight row 100 % linear, ends included. For uniform random (Poisson) points the two
    neighbour directions are independent and uniform, so the expectation is 2·tol/180°
    (5.6 % for tol = 5°). Ties between equidistant neighbours are broken by the k-d tree's order.

    Parameters
    ----------
    xy_3857_m
        (n, 2) point coordinates [m].
    tolerance_deg
        Angular tolerance tol [°].

    Returns
    -------
    float
        Percentage in [0, 100]; 0.0 for fewer than 3 points.
    """
    xy = np.asarray(xy_3857_m, dtype=float).reshape(-1, 2)
    if len(xy) < 3:
        return 0.0
    _, idx = cKDTree(xy).query(xy, k=3)
    v1, v2 = xy[idx[:, 1]] - xy, xy[idx[:, 2]] - xy
    cos = np.einsum("ij,ij->i", v1, v2) / (np.linalg.norm(v1, axis=1) * np.linalg.norm(v2, axis=1))
    alpha_deg = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    linear = (alpha_deg <= tolerance_deg) | (alpha_deg >= 180.0 - tolerance_deg)
    return float(100.0 * np.count_nonzero(linear) / len(xy))


def style_descriptors(lonlat_deg: np.ndarray) -> dict[str, float]:
    """Both descriptors of (n, 2) lon/lat [°] plant positions, computed in EPSG:3857.

    Returns
    -------
    dict
        ``orientation_entropy`` [nats] and ``linearity_pct`` [%].
    """
    xy = to_epsg3857(lonlat_deg)
    return {"orientation_entropy": orientation_entropy(xy), "linearity_pct": linearity_pct(xy)}


# --- Rotation-stable and density descriptors (local metric coordinates: x east, y north [m]) ---

#: Plant classes that are trees (large_tree = 0, small_tree = 1; shrub = 2 is not).
TREE_CLASSES = (0, 1)
#: Segments per quarter circle of a crown disc: the 64-gon's area is π·r²·(1 − 1.6e-3).
QUAD_SEGS = 16
#: Nearest neighbours whose directions seed a point's candidate rows (ties with the last included).
ROW_SEED_NEIGHBOURS = 8
#: Nearest neighbours of a row's current end among which the walk along the row looks for the next point.
ROW_WALK_NEIGHBOURS = 16
#: Consecutive members of a row lie within this factor of each other's second-nearest-neighbour distance.
ROW_NEIGHBOUR_SLACK = 1.1
#: Most points a row walk adds each way from its start (a longer row is covered by overlapping runs).
ROW_WALK_STEPS = 12


def _points(xy_m: np.ndarray) -> np.ndarray:
    return np.asarray(xy_m, dtype=float).reshape(-1, 2)


def _radii(radius_m: float | np.ndarray, n: int) -> np.ndarray:
    """Crown radii [m] as an (n,) array from a scalar or an (n,) array; negative radii are refused."""
    r = np.broadcast_to(np.asarray(radius_m, dtype=float), (n,))
    if np.any(r < 0.0):
        raise ValueError("crown radii must be ≥ 0")
    return r


def _quadratic_bspline(u: np.ndarray) -> np.ndarray:
    """Quadratic cardinal B-spline B₂(u) = 3/4 − u² for |u| ≤ 1/2, (3/2 − |u|)²/2 for 1/2 < |u| < 3/2,
    0 beyond: a box of width 1 convolved with a triangle of half-width 1 (integral 1)."""
    a = np.abs(u)
    return np.where(a <= 0.5, 0.75 - a * a, np.where(a < 1.5, 0.5 * (1.5 - a) ** 2, 0.0))


def soft_orientation_entropy(xy_m: np.ndarray, bins: int = 36, bandwidth_deg: float | None = None) -> float:
    """Shannon entropy [nats] of nearest-neighbour bearings modulo 180°, kernel-smoothed over the bins.

    As :func:`orientation_entropy` (bins of width w = 180°/bins centred on c_j = j·w, tied nearest
    neighbours sharing the point's unit weight), but a bearing θ adds to every bin j the weight

        K_j(θ) = B₂(δ_j/h) / Σ_l B₂(δ_l/h),   δ_j = ((θ − c_j + 90°) mod 180°) − 90°,

    with δ_j the circular (mod 180°) offset of θ from the bin centre, h the bandwidth and B₂ the
    quadratic B-spline (:func:`_quadratic_bspline`, support |δ| < 1.5·h). With the default h = w the
    denominator is exactly 1 (the B-spline's partition of unity): the bearing is spread uniformly
    over one bin width and the result interpolated linearly between the two nearest bin centres, so
    it touches two or three bins. Then p_j = (1/n)·Σ_points Σ_neighbours weight·K_j(θ) and
    H = −Σ_j p_j·ln p_j (0 < H ≤ ln bins).

    Unlike the hard histogram, whose value jumps when bearings cross a bin edge, this one barely
    depends on where the bearings fall relative to the bins: one bearing's kernel has entropy
    between ln 2 (halfway between two centres) and 0.7356 (on a centre), so a perfect square grid
    gives H ∈ [ln 4, ln 2 + 0.7356] = [1.386, 1.429] and a rectangular grid H ∈ [ln 2, 0.7356]
    at every rotation, whereas the hard entropy of a square grid swings between ln 2 and about
    1.3 as its bearings cross bin edges. Uniform random points give nearly ln bins.

    Parameters
    ----------
    xy_m
        (n, 2) point coordinates [m].
    bins
        Number of bins over [0°, 180°).
    bandwidth_deg
        Kernel bandwidth h [°], w/3 < h ≤ 60°; None for one bin width.

    Returns
    -------
    float
        H [nats]; 0.0 for fewer than 2 points.
    """
    xy = _points(xy_m)
    n = len(xy)
    width_deg = 180.0 / bins
    h_deg = width_deg if bandwidth_deg is None else float(bandwidth_deg)
    if not width_deg / 3.0 < h_deg <= 60.0:
        raise ValueError(f"bandwidth must be in ({width_deg / 3.0:g}°, 60°], not {h_deg:g}°")
    if n < 2:
        return 0.0
    bearing_deg, weight = _tied_nn_bearings(xy)
    used = weight > 0.0
    offset_deg = (bearing_deg[used][:, None] - width_deg * np.arange(bins) + 90.0) % 180.0 - 90.0
    kernel = _quadratic_bspline(offset_deg / h_deg)
    p = weight[used] @ (kernel / kernel.sum(axis=1, keepdims=True)) / n
    p = p[p > 0.0]
    return float(-(p * np.log(p)).sum())


def _tls_lines(xy: np.ndarray, group: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line of each group of points: centroid (g, 2) [m] and unit direction (g, 2).

    The direction is the principal axis of the group's scatter matrix S, at the angle
    φ = ½·atan2(2·S_xy, S_xx − S_yy) from +x: it minimises the sum of squared orthogonal distances.
    """
    count = np.bincount(group, minlength=n_groups)
    centre = np.column_stack([np.bincount(group, xy[:, i], n_groups) for i in (0, 1)]) / count[:, None]
    d = xy - centre[group]
    s_xx, s_xy, s_yy = (np.bincount(group, a * b, n_groups) for a, b in ((d[:, 0], d[:, 0]),
                                                                        (d[:, 0], d[:, 1]),
                                                                        (d[:, 1], d[:, 1])))  # fmt: skip
    phi = 0.5 * np.arctan2(2.0 * s_xy, s_xx - s_yy)
    return centre, np.column_stack([np.cos(phi), np.sin(phi)])


def _group_median(values: np.ndarray, group: np.ndarray, n_groups: int) -> np.ndarray:
    """Median of ``values`` within each group (n_groups,); NaN for an empty group."""
    order = np.lexsort((values, group))
    v = values[order]
    count = np.bincount(group, minlength=n_groups)
    start = np.cumsum(count) - count
    lo, hi = start + (count - 1) // 2, start + count // 2
    ok = count > 0
    med = np.full(n_groups, np.nan)
    med[ok] = 0.5 * (v[lo[ok]] + v[hi[ok]])
    return med


def _walk_rows(
    xy: np.ndarray,
    neighbours: np.ndarray,
    start: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    tolerance_m: float,
    max_gap_m: np.ndarray,
    max_steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Collect one run per line by walking from its start point both ways along it.

    Line r passes through origin[r] with unit direction[r]. From the run's current end, the next
    point is the neighbour of the end (``neighbours[end]``) that lies ahead along the line
    (t > t_end), within ``tolerance_m`` of the line and at most ``max_gap_m[r]`` ahead, the nearest
    ahead first; the walk stops when there is none. All runs advance together, one point a step.

    Returns
    -------
    run, point
        Memberships: run index and point index of every collected point, the start included.
    """
    normal = np.column_stack([-direction[:, 1], direction[:, 0]])
    runs, points = [np.arange(len(start))], [start]
    for sign in (1.0, -1.0):
        ahead = sign * direction
        active = np.arange(len(start))
        end = start.copy()
        t_end = np.einsum("ij,ij->i", xy[start] - origin, ahead)
        for _ in range(max_steps):
            if not active.size:
                break
            cand = neighbours[end[active]]  # (a, k)
            rel = xy[cand] - origin[active, None, :]
            step = np.einsum("ikj,ij->ik", rel, ahead[active]) - t_end[active, None]
            off = np.abs(np.einsum("ikj,ij->ik", rel, normal[active]))
            ok = (step > 0.0) & (off <= tolerance_m) & (step <= max_gap_m[active, None])
            best = np.argmin(np.where(ok, step, np.inf), axis=1)
            found = ok[np.arange(len(active)), best]
            active, nxt = active[found], cand[found, best[found]]
            end[active] = nxt
            t_end[active] += step[found, best[found]]
            runs.append(active)
            points.append(nxt)
    return np.concatenate(runs), np.concatenate(points)


def _settle_runs(
    xy: np.ndarray,
    near_m: np.ndarray,
    run: np.ndarray,
    point: np.ndarray,
    min_run: int,
    tolerance_m: float,
    max_gap_factor: float,
) -> np.ndarray:
    """Boolean (n,) mask of the points in runs that pass the row test after pruning.

    Each round, for every run: fit its total-least-squares line; if a member lies farther than
    ``tolerance_m`` from it, drop the farthest; otherwise sort the members along the line and split
    the run between consecutive members more than ``max_gap_factor`` × the run's median gap apart
    along the line, or more than :data:`ROW_NEIGHBOUR_SLACK` × the smaller of their
    second-nearest-neighbour distances ``near_m`` apart. A run that needs neither is accepted;
    runs shorter than ``min_run`` are discarded. Each round removes a member or splits a run, so
    this ends.
    """
    member = np.zeros(len(xy), dtype=bool)
    while run.size:
        size = np.bincount(run)
        keep = size[run] >= min_run
        _, run = np.unique(run[keep], return_inverse=True)
        point = point[keep]
        if not run.size:
            break
        n_runs = int(run.max()) + 1
        centre, u = _tls_lines(xy[point], run, n_runs)
        rel = xy[point] - centre[run]
        t = np.einsum("ij,ij->i", rel, u[run])
        off = np.abs(rel[:, 0] * u[run, 1] - rel[:, 1] * u[run, 0])
        by_off = np.lexsort((off, run))
        worst = by_off[np.cumsum(np.bincount(run, minlength=n_runs)) - 1]  # farthest member of each run
        bad = off[worst] > tolerance_m
        drop = np.zeros(len(run), dtype=bool)
        drop[worst[bad]] = True
        order = np.lexsort((t, run))  # members along their lines
        r_s, t_s, p_s = run[order], t[order], point[order]
        same = r_s[1:] == r_s[:-1]
        gap = np.diff(t_s)
        median = _group_median(gap[same], r_s[1:][same], n_runs)
        step_m = np.linalg.norm(np.diff(xy[p_s], axis=0), axis=1)
        strangers = step_m > ROW_NEIGHBOUR_SLACK * np.minimum(near_m[p_s[1:]], near_m[p_s[:-1]])
        cut = np.zeros(len(order), dtype=bool)
        cut[1:] = same & ((gap > max_gap_factor * median[r_s[1:]]) | strangers) & ~bad[r_s[1:]]
        settled = ~bad & (np.bincount(r_s, cut, n_runs) == 0)
        member[point[settled[run]]] = True
        new_run = np.cumsum(np.concatenate([[True], ~same]) | cut)
        left = ~settled[r_s] & ~drop[order]
        run, point = new_run[left], p_s[left]
    return member


def row_fraction(
    xy_m: np.ndarray, min_run: int = 4, tolerance_m: float = 1.0, max_gap_factor: float = 2.5
) -> float:
    """Fraction of points that belong to a straight row (a run) of at least ``min_run`` points.

    A run is a set of m ≥ min_run points, ordered along their total-least-squares line, such that

    1. every member's orthogonal distance to the line is ≤ tolerance_m;
    2. every spacing g_i along the line between consecutive members is ≤ max_gap_factor · median(g):
       two trees far apart on a line with nothing between them are not a row, and a row with a
       long hole in it is two rows (if both are long enough);
    3. consecutive members are near neighbours: their distance is ≤ :data:`ROW_NEIGHBOUR_SLACK`
       (1.1) × the smaller of their distances to their own second-nearest neighbours, i.e. each
       is (about) one of the other's two nearest neighbours.

        F = |{points in some run}| / n ∈ [0, 1].

    Rule 3 is what keeps random points out: a ±1 m strip admits ±10° of wobble at 6 m spacing,
    and a search over all pairs up to 60 m apart puts over 95 % of 300 uniform random points in
    200 m × 200 m on some line of ≥ 4 points meeting rules 1 and 2 alone; with rule 3 a few per
    cent remain. It keeps rows whose in-row spacing is the smallest or second smallest one around
    (single rows, allées of two rows at any distance, grids, lattices), but not the middle one of
    three rows closer to each other than half their in-row spacing.

    Runs are searched for, not enumerated: every pair of a point and one of its
    :data:`ROW_SEED_NEIGHBOURS` nearest neighbours (all tied with the last one included) seeds the
    line through both. A walk from the point collects the points within tolerance of the line both
    ways, one at a time (the next is the nearest ahead among the :data:`ROW_WALK_NEIGHBOURS`
    nearest neighbours of the current end, within max_gap_factor × the seed pair's distance, at
    most :data:`ROW_WALK_STEPS` each way: a longer row is covered by overlapping runs); the
    collection is refitted by total least squares and collected again along the fitted line,
    which follows rows with jitter; then members are pruned (the farthest beyond tolerance, splits
    where rules 2 or 3 fail, refits) until each run passes. The cost is O(n·k·(L + log n)) for
    k seed directions per point and runs of L ≤ 2·ROW_WALK_STEPS + 1 points.

    The points are put in lexicographic (x, y) order first, so the result does not depend on the
    order they come in, ties included. Rows here are straight: an arc of radius R counts only
    where its sagitta over a run, L²/(8R), stays within the tolerance.

    Parameters
    ----------
    xy_m
        (n, 2) point coordinates [m].
    min_run
        Fewest points in a run (≥ 2).
    tolerance_m
        Largest orthogonal distance [m] of a member to the run's line.
    max_gap_factor
        Largest spacing along a run, relative to the run's median spacing.

    Returns
    -------
    float
        F; 0.0 for fewer than ``min_run`` points.
    """
    if min_run < 2:
        raise ValueError("a run has at least 2 points")
    xy = _points(xy_m)
    xy = xy[np.lexsort((xy[:, 1], xy[:, 0]))]
    n = len(xy)
    if n < min_run:
        return 0.0
    k_seed = min(n - 1, ROW_SEED_NEIGHBOURS)
    k_query = min(n - 1, max(ROW_SEED_NEIGHBOURS + MAX_TIED, ROW_WALK_NEIGHBOURS))
    dist, idx = cKDTree(xy).query(xy, k=k_query + 1)
    dist, idx = dist[:, 1:], idx[:, 1:]
    seeded = (dist <= dist[:, k_seed - 1 : k_seed] * (1.0 + TIE_RTOL)) & (dist > 0.0)
    pairs = np.unique(np.sort(np.column_stack([np.nonzero(seeded)[0], idx[seeded]]), axis=1), axis=0)
    start, other = pairs[:, 0], pairs[:, 1]
    walk_neighbours = idx[:, : min(n - 1, ROW_WALK_NEIGHBOURS)]
    spacing_m = np.linalg.norm(xy[other] - xy[start], axis=1)
    max_gap_m = max_gap_factor * spacing_m
    steps = max(ROW_WALK_STEPS, min_run)
    run, point = _walk_rows(
        xy, walk_neighbours, start, xy[start], (xy[other] - xy[start]) / spacing_m[:, None], tolerance_m,
        max_gap_m, steps,
    )  # fmt: skip
    # Refit each long enough collection and collect again along the fitted line, from the same start
    long_enough = np.bincount(run, minlength=len(start)) >= min_run
    keep = long_enough[run]
    ids, run = np.unique(run[keep], return_inverse=True)
    centre, u = _tls_lines(xy[point[keep]], run, len(ids))
    rel = xy[start[ids]] - centre
    on_line = np.abs(rel[:, 0] * u[:, 1] - rel[:, 1] * u[:, 0]) <= tolerance_m
    ids, centre, u = ids[on_line], centre[on_line], u[on_line]
    run, point = _walk_rows(xy, walk_neighbours, start[ids], centre, u, tolerance_m, max_gap_m[ids], steps)
    member = _settle_runs(xy, dist[:, min(1, n - 2)], run, point, min_run, tolerance_m, max_gap_factor)
    return float(np.count_nonzero(member) / n)


def clark_evans_r(xy_m: np.ndarray, area_m2: float, perimeter_m: float | None = None) -> float:
    """Clark–Evans aggregation index R = r̄_obs / r̄_exp of n points in a region of area A.

    r̄_obs is the mean nearest-neighbour distance [m]; r̄_exp the expected one for a homogeneous
    Poisson process of the same density λ = n/A:

        r̄_exp = 0.5 / √(n/A)                                     (Clark & Evans 1954), or
        r̄_exp = 0.5·√(A/n) + (0.0514 + 0.041/√n)·P/n             (Donnelly 1978),

    the second when the region's perimeter P is given. Without it there is no edge correction:
    points near the boundary miss the neighbours beyond it, so r̄_obs and R come out too high by
    roughly the Donnelly term's share (about 4 % for 2,000 points in a square). R ≈ 1 for
    complete spatial randomness, R < 1 for clumped layouts (0 when all points coincide in pairs),
    R > 1 for regular ones, at most 2·√2 / 3^¼ ≈ 2.149 (a hexagonal lattice).

    Parameters
    ----------
    xy_m
        (n, 2) point coordinates [m].
    area_m2
        Area A of the region [m²].
    perimeter_m
        Perimeter P of the region [m] for the Donnelly edge correction; None for none.

    Returns
    -------
    float
        R; NaN for fewer than 2 points.
    """
    xy = _points(xy_m)
    n = len(xy)
    if n < 2:
        return math.nan
    dist, _ = cKDTree(xy).query(xy, k=2)
    expected_m = 0.5 * math.sqrt(area_m2 / n)
    if perimeter_m is not None:
        expected_m += (0.0514 + 0.041 / math.sqrt(n)) * perimeter_m / n
    return float(dist[:, 1].mean() / expected_m)


def _crowns(xy_m: np.ndarray, radius_m: float | np.ndarray) -> shapely.Geometry:
    """Union of the crown discs (QUAD_SEGS segments a quarter circle); empty without points."""
    xy = _points(xy_m)
    discs = shapely.buffer(shapely.points(xy), _radii(radius_m, len(xy)), quad_segs=QUAD_SEGS)
    return shapely.union_all(discs)


def _cover(crowns: shapely.Geometry, region: shapely.Geometry) -> float:
    area = region.area
    return float(shapely.intersection(crowns, region).area / area) if area > 0.0 else math.nan


def canopy_cover(xy_m: np.ndarray, radius_m: float | np.ndarray, region: shapely.Geometry) -> float:
    """Fraction of a region under the crowns: C = |(∪_i D(x_i, r_i)) ∩ G| / |G| ∈ [0, 1].

    D(x, r) is the disc of radius r [m] about x, G the region, |·| area [m²]; overlapping crowns
    count once. Discs are polygons of 4·:data:`QUAD_SEGS` sides, whose area is π·r² less 0.16 %.

    Parameters
    ----------
    xy_m
        (n, 2) crown centres [m].
    radius_m
        Crown radius [m]: one for all, or (n,).
    region
        The region G (a shapely polygon in the same coordinates).

    Returns
    -------
    float
        C; 0.0 without points, NaN for a region without area.
    """
    return _cover(_crowns(xy_m, radius_m), region)


def _axis_unit(bearing_deg: float) -> np.ndarray:
    b = math.radians(bearing_deg)
    return np.array([math.sin(b), math.cos(b)])


def mirror_symmetry(
    xy_m: np.ndarray,
    axis_point_m: np.ndarray,
    axis_bearing_deg: float,
    tolerance_m: float = 2.0,
    cls: np.ndarray | None = None,
) -> float:
    """Fraction of points whose mirror image about an axis has a point (of the same class) near it.

    The axis passes through a with unit direction u = (sin β, cos β) (bearing β clockwise from
    north) and unit normal ν = (cos β, −sin β). A point x, at signed distance s = (x − a)·ν from
    the axis, has the mirror image x' = x − 2·s·ν; it is matched if some point y (with
    cls(y) = cls(x) when classes are given) has |y − x'| ≤ tolerance, or if |s| ≤ tolerance (a
    point on the axis is its own mirror image). S = |{matched}| / n ∈ [0, 1]: 1 for a layout
    mirrored exactly, about n·π·tol²/A + 2·tol·ℓ/A for n random points in a region of area A
    crossed by a length ℓ of axis.

    Parameters
    ----------
    xy_m
        (n, 2) point coordinates [m].
    axis_point_m
        A point a of the axis [m].
    axis_bearing_deg
        Bearing β of the axis [°] clockwise from north.
    tolerance_m
        Matching distance [m].
    cls
        (n,) class labels; None to match any point.

    Returns
    -------
    float
        S; NaN without points.
    """
    xy = _points(xy_m)
    n = len(xy)
    if n == 0:
        return math.nan
    u = _axis_unit(axis_bearing_deg)
    normal = np.array([u[1], -u[0]])
    s = (xy - np.asarray(axis_point_m, dtype=float).reshape(2)) @ normal
    image = xy - 2.0 * s[:, None] * normal
    matched = np.abs(s) <= tolerance_m
    labels = np.zeros(n, dtype=np.int64) if cls is None else np.asarray(cls).reshape(n)
    for label in np.unique(labels):
        sel = labels == label
        dist, _ = cKDTree(xy[sel]).query(image[sel], distance_upper_bound=np.nextafter(tolerance_m, np.inf))
        matched[sel] |= dist <= tolerance_m
    return float(np.count_nonzero(matched) / n)


def best_mirror_axis(
    xy_m: np.ndarray,
    region: shapely.Geometry,
    tolerance_m: float = 2.0,
    cls: np.ndarray | None = None,
    candidates_deg: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """The axis through a region's centroid about which a layout is most mirror-symmetric.

    Candidate bearings [°, modulo 180°] are the two side directions of the region's minimum
    rotated rectangle (the longer side first), then ``candidates_deg`` in their order; the winner
    maximises :func:`mirror_symmetry` (``tolerance_m``, ``cls``), the first candidate on a tie.

    Parameters
    ----------
    xy_m
        (n, 2) point coordinates [m].
    region
        The region (a shapely polygon with area) whose centroid the axis passes through.
    tolerance_m, cls
        As for :func:`mirror_symmetry`.
    candidates_deg
        Further candidate bearings [°] clockwise from north.

    Returns
    -------
    point, bearing
        The region's centroid (2,) [m] and the best bearing [°] in [0, 180).
    """
    if region.area <= 0.0:
        raise ValueError("the region has no area")
    corner = np.asarray(shapely.minimum_rotated_rectangle(region).exterior.coords)[:3]
    sides = np.diff(corner, axis=0)
    sides = sides[np.argsort(-np.linalg.norm(sides, axis=1), kind="stable")]
    extra = np.zeros(0) if candidates_deg is None else np.asarray(candidates_deg, dtype=float).reshape(-1)
    bearings = np.concatenate([_bearing_deg(sides), extra]) % 180.0
    centre = np.asarray(region.centroid.coords[0], dtype=float)
    score = [mirror_symmetry(xy_m, centre, b, tolerance_m, cls) for b in bearings]
    best = int(np.argmax(np.nan_to_num(score, nan=-1.0)))
    return centre, float(bearings[best])


def _edge_distance_m(xy: np.ndarray, radius_m: np.ndarray, query_m: np.ndarray) -> np.ndarray:
    """Distance [m] from each query point to the nearest disc edge, e(q) = min_i (|q − x_i| − r_i)
    (negative inside a disc); +inf without discs.

    Exact for any radii: the k nearest centres are searched, k doubling where a farther centre
    could still be nearer in edge distance (min over the k > d_k − max r).
    """
    out = np.full(len(query_m), np.inf)
    n = len(xy)
    if n == 0:
        return out
    tree = cKDTree(xy)
    r_max = float(radius_m.max())
    todo = np.arange(len(query_m))
    k = 1 if float(radius_m.min()) == r_max else min(n, 8)
    while todo.size:
        dist, idx = tree.query(query_m[todo], k=k)
        dist, idx = dist.reshape(len(todo), k), idx.reshape(len(todo), k)
        edge = (dist - radius_m[idx]).min(axis=1)
        done = (edge <= dist[:, -1] - r_max) | (k == n)
        out[todo[done]] = edge[done]
        todo, k = todo[~done], min(n, 2 * k)
    return out


def _cell_centres(region: shapely.Geometry, resolution_m: float) -> np.ndarray:
    """(m, 2) centres [m] of the square cells of side ``resolution_m``, laid from the region's lower
    left bounding corner, whose centres lie inside the region."""
    x0, y0, x1, y1 = region.bounds
    x = x0 + (np.arange(max(1, math.ceil((x1 - x0) / resolution_m))) + 0.5) * resolution_m
    y = y0 + (np.arange(max(1, math.ceil((y1 - y0) / resolution_m))) + 0.5) * resolution_m
    gx, gy = (a.ravel() for a in np.meshgrid(x, y))
    inside = shapely.contains_xy(region, gx, gy)
    return np.column_stack([gx[inside], gy[inside]])


def open_lawn_fraction(
    xy_m: np.ndarray,
    radius_m: float | np.ndarray,
    region: shapely.Geometry,
    reach_factor: float = 1.0,
    resolution_m: float = 1.0,
) -> dict[str, float]:
    """Open (crown-free) share of a region and the largest open disc, on a raster of it.

    With cell centres c inside the region G (square cells of side h = ``resolution_m``), crown
    centres x_i, radii r_i and reach factor f:

        open_fraction       = |{c : min_i (|c − x_i| − f·r_i) > 0}| / |{c}|,
        largest_open_disc_m = max(0, max_c min(min_i (|c − x_i| − r_i), dist(c, ∂G))).

    The first is 1 − canopy cover of the crowns inflated f times (f = 1: the crowns themselves),
    estimated by counting cells; the second the radius [m] of the largest disc inside G that
    overlaps no crown (its centre confined to cell centres: the estimate is at most h/√2 short,
    both distances being 1-Lipschitz in c). Distances to crowns are exact (k-d tree), distances
    to the boundary ∂G too (shapely).

    Parameters
    ----------
    xy_m
        (n, 2) crown centres [m].
    radius_m
        Crown radius [m]: one for all, or (n,).
    region
        The region G (a shapely polygon in the same coordinates).
    reach_factor
        Factor f on the crown radii for ``open_fraction``.
    resolution_m
        Cell side h [m].

    Returns
    -------
    dict
        ``open_fraction`` (0–1) and ``largest_open_disc_m`` [m]; both NaN when no cell centre
        falls inside the region.
    """
    xy = _points(xy_m)
    r = _radii(radius_m, len(xy))
    cells = _cell_centres(region, resolution_m)
    if not len(cells):
        return {"open_fraction": math.nan, "largest_open_disc_m": math.nan}
    crown_edge = _edge_distance_m(xy, r, cells)
    reach_edge = crown_edge if reach_factor == 1.0 else _edge_distance_m(xy, reach_factor * r, cells)
    return {
        "open_fraction": float(np.count_nonzero(reach_edge > 0.0) / len(cells)),
        "largest_open_disc_m": _largest_open_disc_m(cells, crown_edge, region.boundary),
    }


def _largest_open_disc_m(cells: np.ndarray, crown_edge: np.ndarray, boundary: shapely.Geometry) -> float:
    """max(0, max_c min(e(c), dist(c, ∂G))), the boundary distances taken only where they can still
    matter: by decreasing crown-edge distance e, in chunks, until e falls to the best value found
    (min(e, ·) ≤ e, so the rest cannot beat it); the same value as computing them all."""
    order = np.argsort(-crown_edge, kind="stable")
    best, chunk = 0.0, 1024
    for start in range(0, len(order), chunk):
        part = order[start : start + chunk]
        if crown_edge[part[0]] <= best:
            break
        to_boundary = shapely.distance(boundary, shapely.points(cells[part]))
        best = max(best, float(np.minimum(crown_edge[part], to_boundary).max()))
    return best


def _json_float(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def layout_descriptors(
    xy_m: np.ndarray,
    radius_m: float | np.ndarray,
    cls: np.ndarray,
    lot: shapely.Geometry,
    planting: shapely.Geometry | None = None,
    lonlat_deg: np.ndarray | None = None,
    axis: tuple[np.ndarray, float] | None = None,
) -> dict[str, float | None]:
    """All layout descriptors of a planting as a JSON-ready dict (floats, None where undefined).

    Trees are the plants of :data:`TREE_CLASSES` (large and small trees; shrubs are left out), and
    every descriptor but the lon/lat ones is of the trees:

    - ``trees_per_ha``: n_trees / (|lot| / 10⁴ m²).
    - ``canopy_cover_lot``, ``canopy_cover_planting``: :func:`canopy_cover` of the crowns over the
      lot and over ``planting`` (None without it).
    - ``clark_evans_r``: :func:`clark_evans_r` over the lot's area, Donnelly-corrected with its
      perimeter.
    - ``mirror_symmetry``, ``mirror_axis_bearing_deg``: :func:`mirror_symmetry` (classes matched)
      about ``axis`` (the site's main axis, :func:`~greenscapes.layout.context.main_axis`), or
      without it about :func:`best_mirror_axis` of the lot, and that axis' bearing [°].
    - ``open_lawn_fraction``, ``largest_open_disc_m``: :func:`open_lawn_fraction` over the lot.
    - ``row_fraction``, ``soft_orientation_entropy``: :func:`row_fraction`,
      :func:`soft_orientation_entropy`.
    - With ``lonlat_deg``, the paper's ``orientation_entropy`` and ``linearity_pct`` of the trees'
      lon/lat, in EPSG:3857 as :func:`style_descriptors` computes them.

    Density, canopy cover and open lawn are defined for any number of trees; ``clark_evans_r``,
    ``mirror_symmetry``, ``mirror_axis_bearing_deg``, ``row_fraction``,
    ``soft_orientation_entropy``, ``orientation_entropy`` and ``linearity_pct`` are None for fewer
    than 2 trees.

    Parameters
    ----------
    xy_m
        (n, 2) plant positions [m], local metric (x east, y north).
    radius_m
        Crown radius [m]: one for all, or (n,).
    cls
        (n,) plant classes (large_tree = 0, small_tree = 1, shrub = 2).
    lot
        The lot (a shapely polygon with area, same coordinates).
    planting
        The planting area, or None.
    lonlat_deg
        (n, 2) lon/lat [°] of the same plants, or None.
    axis
        A point (2,) [m] of the axis to measure the mirror symmetry about and its bearing [°]
        clockwise from north, or None.

    Returns
    -------
    dict
        The descriptors above, in that order.
    """
    xy = _points(xy_m)
    n = len(xy)
    if lot.area <= 0.0:
        raise ValueError("the lot has no area")
    labels = np.asarray(cls).reshape(n)
    trees = np.isin(labels, TREE_CLASSES)
    t_xy, t_r, t_cls = xy[trees], _radii(radius_m, n)[trees], labels[trees]
    n_trees = len(t_xy)
    crowns = _crowns(t_xy, t_r)
    lawn = open_lawn_fraction(t_xy, t_r, lot)
    out: dict[str, Any] = {
        "trees_per_ha": n_trees / (lot.area / 1e4),
        "canopy_cover_lot": _cover(crowns, lot),
        "canopy_cover_planting": None if planting is None else _cover(crowns, planting),
    }
    spatial = n_trees >= 2
    if spatial:
        axis_point, bearing = best_mirror_axis(t_xy, lot, cls=t_cls) if axis is None else axis
        out |= {
            "clark_evans_r": clark_evans_r(t_xy, lot.area, lot.length),
            "mirror_symmetry": mirror_symmetry(t_xy, axis_point, bearing, cls=t_cls),
            "mirror_axis_bearing_deg": bearing,
        }
    else:
        out |= dict.fromkeys(("clark_evans_r", "mirror_symmetry", "mirror_axis_bearing_deg"))
    out |= {"open_lawn_fraction": lawn["open_fraction"], "largest_open_disc_m": lawn["largest_open_disc_m"]}
    out |= {
        "row_fraction": row_fraction(t_xy) if spatial else None,
        "soft_orientation_entropy": soft_orientation_entropy(t_xy) if spatial else None,
    }
    if lonlat_deg is not None:
        ll = np.asarray(lonlat_deg, dtype=float).reshape(n, 2)[trees]
        paper = style_descriptors(ll) if spatial else dict.fromkeys(("orientation_entropy", "linearity_pct"))
        out |= paper
    return {k: v if v is None else _json_float(v) for k, v in out.items()}
