"""Pedestrian viewpoints from the path network: where a visitor stands and which way they look.

1. Candidates: points every ≤ ``spacing_m`` along each path centreline (both ends included)
   inside the lot; when fewer than k lie inside, those within one path width of the lot join them
   (the sidewalk along a small park's edge is where visitors see it from). A lot without such a path
   falls back to its boundary inset by :data:`FALLBACK_INSET_M` (or the boundary itself when the
   lot is too narrow for the inset).
2. Wall clearance: a candidate nearer than :data:`WALL_CLEARANCE_M` to a building footprint is
   drawn (rule 5) only once no candidate clear of the walls is left to draw, i.e. when fewer than k
   distinct candidates are clear.
3. Views of a candidate p for the ``n_azimuths`` equally spaced azimuths φ (0° = north, clockwise):

   - planting P(φ): the planting-mask pixel centres in the cone
     {|wrap(β − φ)| ≤ cone_deg/2, 0 < r ≤ view_radius_m}, β and r the bearing and distance of a
     pixel centre from p (area = count × resolution²);
   - building B(φ): the fraction of the eye-level image (:mod:`greenscapes.sim.views`: w × h px,
     horizontal field of view hfov, eye at z_e) that shows a building, with the buildings alone in
     the scene (:func:`~greenscapes.sim.raycast.site_buildings`, walls of height H_j). Column c looks
     along the bearing θ_c = φ + atan(x_c/f), x_c = c + ½ − w/2, f = (w/2)/tan(hfov/2), and its row r
     has the slope m_rc = y_r/√(f² + x_c²), y_r = h/2 − r − ½. With d_j the horizontal distances at
     which the column's half-line from p crosses walls, the row shows a building iff

         −z_e / min_j d_j ≤ m_rc ≤ max_j (H_j − z_e) / d_j

     (a falling ray meets the nearest wall before the ground, a rising one meets a wall whose top it
     does not clear). This is the ray caster's first-hit class wherever H_j ≥ z_e; the roof of a
     building lower than the eye is not counted.
4. View direction: the azimuths with B(φ) < :data:`MAX_BUILDING_FRACTION` pass. If a passing azimuth
   has planting in its cone, the candidate *passes* and faces the passing azimuth with the most
   planting (ties → the smallest azimuth). Otherwise it fails and faces the least building, the
   smallest B(φ) (ties → the azimuth nearest the bearing of the planting centroid, then the smallest
   azimuth): with the planting hidden behind a wall, or no planting within the radius, it turns to
   the open side.
5. Spread: deterministic farthest-point sampling that prefers passing candidates, weighted by
   w(p) = 1 for a passing candidate and w(p) = :data:`FAILING_WEIGHT` for a failing one. The first
   point minimises ‖p − c‖ / w(p), c the centroid of the planting mask; each next one maximises
   w(p)·d(p), d(p) = min_j ‖p − q_j‖ the distance to the chosen set (ties → lowest candidate index).
   Each step draws from the clear candidates that do not coincide with a chosen one, or, when there
   are none, from all such candidates; sampling stops early once every candidate coincides with a
   chosen one. The views of a candidate are computed only when its weight can change the choice:
   candidates are weighed in order of their unweighted distance until that distance cannot beat the
   best weighted one.
6. Representative points: farthest-point sampling reaches for the extremes of the network (on the
   demo, four of its eight points stood at the lot's corners, on the street crossings, where the
   park fills a quarter of the sky at most), so the sample is then moved to the medoids of its
   Voronoi cells (alternating k-medoids, at most :data:`MEDOID_ROUNDS` rounds). Every candidate
   joins the cell of its nearest chosen point (ties → the earlier one); each chosen point moves to
   the member q of its cell that minimises Σ_p ‖p − q‖ over the cell, drawn from the cell's clear
   members when it has some (rule 2), the passing one of least sum first (rule 4; ties → lowest
   index), and the least sum when none passes. It stops when no point moves. The medoids stand
   where the cell's paths are, on average, and keep the spread: the cells partition the network.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import shapely
from numba import njit
from shapely.geometry.base import BaseGeometry

from greenscapes.errors import ConfigError, InputError
from greenscapes.geo import LocalFrame
from greenscapes.sim.raycast import site_buildings
from greenscapes.site.raster import Masks
from greenscapes.site.site import Site
from greenscapes.viewpoint import EYE_HEIGHT_M, Viewpoints

#: Inset [m] of the fallback candidates from the lot boundary when no path reaches the lot.
FALLBACK_INSET_M = 2.0
#: Least distance [m] of a standing point from a building footprint. A footway along a façade runs
#: 1–3 m from the wall; standing there, the wall hides nearly half the sky (the demo's viewpoint 1.1 m
#: from the church had a sky view factor of 0.62, one 4.6 m from a wall has 0.85) and fills the whole
#: height of every eye-level column that points at it. 4 m is beyond such a sidewalk and a façade's
#: plinth and eaves, while the paths that merely pass a building stay candidates: it takes 1.5–13 %
#: of the path candidates of the five shared lots out of the first draw.
WALL_CLEARANCE_M = 4.0
#: Largest building fraction of the eye-level image of a passing view direction. A quarter is a wall
#: from the horizon to the top of the image over half its width; on the demo the two views that faced
#: the church had 0.49 and 0.77, the open ones 0.07–0.18.
MAX_BUILDING_FRACTION = 0.25
#: Weight of a failing candidate in the spread (rule 5): one is chosen only when it lies more than
#: twice as far from the chosen points as every passing candidate (the first point: less than half as
#: far from the planting centroid), so the preference costs the spread at most a factor of two.
FAILING_WEIGHT = 0.5
#: Most rounds of the k-medoids step (rule 6); on the five shared lots it stops after 3–7 (the last
#: moves no point).
MEDOID_ROUNDS = 20
_DECIMALS = 7  # GeoJSON coordinates, ≈ 1 cm


@dataclass(frozen=True, slots=True)
class _ViewSettings:
    """The view cone (reach [m], opening [°], candidate azimuths [°]) and the eye-level camera
    ((width, height) [px], horizontal field of view [°], eye height [m]) of rule 3."""

    view_radius_m: float
    cone_deg: float
    azimuths_deg: tuple[float, ...]
    eye_px: tuple[int, int]
    hfov_deg: float
    eye_height_m: float


def choose_viewpoints(
    site: Site,
    masks: Masks,
    k: int = 8,
    spacing_m: float = 5.0,
    view_radius_m: float = 40.0,
    cone_deg: float = 60.0,
    n_azimuths: int = 72,
    eye_px: tuple[int, int] = (512, 128),
    hfov_deg: float = 90.0,
) -> Viewpoints:
    """Up to ``k`` spread-out standing points on the paths, clear of the walls, each facing open planting.

    See the module docstring for the rules.

    Parameters
    ----------
    site, masks
        The site and its rasters.
    k
        Number of viewpoints; fewer come back when there are fewer distinct candidates.
    spacing_m
        Largest spacing [m] of the candidates along a path centreline.
    view_radius_m, cone_deg
        Reach [m] and full opening angle [°] of the view cone.
    n_azimuths
        Number of candidate view directions, 360°/n apart starting at north.
    eye_px, hfov_deg
        (width, height) [px] and horizontal field of view [°] of the eye-level camera whose building
        fraction is checked; the defaults are those of :class:`~greenscapes.evaluate.ViewConfig`.

    Raises
    ------
    InputError
        The lot has no planting pixel to look at.
    ConfigError
        A non-positive ``k``, spacing, radius, azimuth count or image size, a cone outside
        (0°, 360°) or a field of view outside (0°, 180°).
    """
    if (
        k < 1 or spacing_m <= 0 or view_radius_m <= 0 or n_azimuths < 1 or not 0 < cone_deg < 360
        or min(eye_px) < 1 or not 0 < hfov_deg < 180
    ):  # fmt: skip
        raise ConfigError(
            f"viewpoints: invalid k={k}, spacing_m={spacing_m}, view_radius_m={view_radius_m}, "
            f"cone_deg={cone_deg}, n_azimuths={n_azimuths}, eye_px={eye_px} or hfov_deg={hfov_deg}"
        )
    if not masks.planting.any():
        raise InputError(f"lot {site.lot_id}: no planting area to choose viewpoints for")
    candidates = _path_candidates(site, spacing_m, k)
    if len(candidates) == 0:
        candidates = _fallback_candidates(site.lot, spacing_m)
    clear = _wall_distance_m(site, candidates) >= WALL_CLEARANCE_M
    centroid_m = _planting_centroid_m(masks)
    azimuths = tuple(float(a) for a in np.arange(n_azimuths) * (360.0 / n_azimuths))
    settings = _ViewSettings(view_radius_m, cone_deg, azimuths, eye_px, hfov_deg, EYE_HEIGHT_M)
    views = _CandidateViews(candidates, masks, _wall_segments_m(site), centroid_m, settings)
    chosen = _spread(candidates, clear, centroid_m, k, views.passes)
    return Viewpoints(
        xy_m=candidates[chosen], azimuth_deg=np.array([views.azimuth_deg(i) for i in chosen], dtype=float)
    )


def view_building_fractions(
    site: Site,
    xy_m: np.ndarray,
    azimuths_deg: np.ndarray,
    eye_height_m: float = EYE_HEIGHT_M,
    eye_px: tuple[int, int] = (512, 128),
    hfov_deg: float = 90.0,
) -> np.ndarray:
    """(n,) building fraction B(φ) of the eye-level view from ``xy_m`` (2,) [m] at each azimuth [°]
    (module docstring, rule 3), with the site's buildings alone in the scene."""
    columns = _eye_columns(tuple(float(a) for a in np.ravel(azimuths_deg)), *eye_px, float(hfov_deg))
    pixels = _building_pixels(_wall_segments_m(site), np.asarray(xy_m, dtype=float), eye_height_m, columns)
    return pixels / columns.pixels_per_view


def _sample_lines(lines: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ≤ ``spacing_m`` along each line, ends included: (m, 2) xy and (m,) line index.

    A line of length L gets n = max(1, ⌈L/s⌉) equal steps, points at i·L/n for i = 0..n.
    """
    lengths = shapely.length(lines)
    steps = np.maximum(1, np.ceil(lengths / spacing_m - 1e-9)).astype(np.int64)
    line_index = np.repeat(np.arange(len(lines)), steps + 1)
    first = np.cumsum(steps + 1) - (steps + 1)
    i = np.arange(len(line_index)) - first[line_index]
    at_m = i * (lengths / steps)[line_index]
    points = shapely.line_interpolate_point(lines[line_index], at_m)
    return shapely.get_coordinates(points), line_index


def _path_candidates(site: Site, spacing_m: float, k: int) -> np.ndarray:
    """(m, 2) candidate points on the path centrelines inside the lot, or, when fewer than k,
    within one path width of it."""
    paths = site.regions_of("path")
    if not paths:
        return np.zeros((0, 2))
    geoms = np.array([r.geometry for r in paths], dtype=object)
    parts, owner = shapely.get_parts(geoms, return_index=True)
    is_line = shapely.get_type_id(parts) == shapely.GeometryType.LINESTRING
    parts, owner = parts[is_line], owner[is_line]
    if len(parts) == 0:
        return np.zeros((0, 2))
    xy, line_index = _sample_lines(parts, spacing_m)
    width_m = np.array([r.width_m or 0.0 for r in paths])[owner[line_index]]
    distance_m = shapely.distance(site.lot, shapely.points(xy))
    inside = distance_m <= 0.0
    return xy[inside] if np.count_nonzero(inside) >= k else xy[distance_m <= width_m]


def _fallback_candidates(lot: BaseGeometry, spacing_m: float) -> np.ndarray:
    """(m, 2) points along the lot boundary inset by :data:`FALLBACK_INSET_M` (or the boundary)."""
    inset = shapely.buffer(lot, -FALLBACK_INSET_M)
    xy, _ = _sample_lines(shapely.get_parts(shapely.boundary(lot if inset.is_empty else inset)), spacing_m)
    return xy


def _wall_distance_m(site: Site, xy_m: np.ndarray) -> np.ndarray:
    """(m,) distance [m] of each point from the nearest building footprint (0 inside, ∞ without any)."""
    distance_m = np.full(len(xy_m), np.inf)
    footprints = [r.footprint for r in site.regions_of("building")]
    if footprints and len(xy_m):
        (point, _), nearest_m = shapely.STRtree(footprints).query_nearest(
            shapely.points(xy_m), return_distance=True, all_matches=False
        )
        distance_m[point] = nearest_m
    return distance_m


def _planting_centroid_m(masks: Masks) -> np.ndarray:
    """(2,) mean of the planting pixel centres [m], from the row and column counts."""
    rows, cols = masks.planting.sum(axis=1), masks.planting.sum(axis=0)
    total = rows.sum()
    uv = np.array([(cols @ np.arange(len(cols))) / total + 0.5, (rows @ np.arange(len(rows))) / total + 0.5])
    return masks.grid.pixel_to_world_xy(uv)[0]


def _spread(
    candidates: np.ndarray, clear: np.ndarray, centroid_m: np.ndarray, k: int, passes: Callable[[int], bool]
) -> list[int]:
    """Indices of up to k candidates by the weighted farthest-point sampling of rule 5, drawing from
    the ``clear`` candidates first (rule 2)."""

    def weight(i: int) -> float:
        return 1.0 if passes(i) else FAILING_WEIGHT

    def drawn(value: np.ndarray, open_: np.ndarray) -> int:
        pool = clear & open_ if (clear & open_).any() else open_
        return _weighted_argmax(np.where(pool, value, -np.inf), weight)

    everywhere = np.ones(len(candidates), dtype=bool)
    chosen = [drawn(-np.hypot(*(candidates - centroid_m).T), everywhere)]
    nearest_m = np.hypot(*(candidates - candidates[chosen[0]]).T)
    while len(chosen) < k and nearest_m.max() > 0.0:
        chosen.append(drawn(nearest_m, nearest_m > 0.0))
        nearest_m = np.minimum(nearest_m, np.hypot(*(candidates - candidates[chosen[-1]]).T))
    return _medoids(candidates, clear, chosen, passes)


def _medoids(
    candidates: np.ndarray, clear: np.ndarray, chosen: list[int], passes: Callable[[int], bool]
) -> list[int]:
    """The chosen indices moved to the medoids of their Voronoi cells over the candidates (rule 6)."""
    for _ in range(MEDOID_ROUNDS):
        cell = np.argmin(_distances_m(candidates, candidates[chosen]), axis=1)
        moved = [
            _cell_medoid(candidates, clear, np.flatnonzero(cell == j), passes) for j in range(len(chosen))
        ]
        if moved == chosen:
            break
        chosen = moved
    return chosen


def _cell_medoid(
    candidates: np.ndarray, clear: np.ndarray, members: np.ndarray, passes: Callable[[int], bool]
) -> int:
    """The member of a cell (its candidate indices, ascending) of least summed distance to the cell,
    from its clear members when it has some, passing ones first (rule 6)."""
    pool = members[clear[members]] if clear[members].any() else members
    sums = _distances_m(candidates[pool], candidates[members]).sum(axis=1)
    order = pool[np.lexsort((pool, sums))]
    return next((int(i) for i in order if passes(int(i))), int(order[0]))


def _distances_m(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) distances [m] between the points of a (n, 2) and b (m, 2)."""
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])


def _weighted_argmax(value: np.ndarray, weight: Callable[[int], float]) -> int:
    """argmax over i of v_i·w_i (v_i ≥ 0) or v_i/w_i (v_i < 0), with 0 < w_i ≤ 1; ties → lowest i
    (v_i = −∞: never drawn; some v_i must be finite).

    Every weighted value is at most v_i, so the candidates are weighed in order of decreasing v_i
    (ties: increasing i) until v_i falls below the best weighted value: ``weight`` is only called
    where it can change the result.
    """
    best, best_key = -1, -math.inf
    for i in np.lexsort((np.arange(len(value)), -value)):
        v = float(value[i])
        if v < best_key:
            break
        key = v * weight(int(i)) if v >= 0.0 else v / weight(int(i))
        if key > best_key or (key == best_key and i < best):
            best, best_key = int(i), key
    return best


class _CandidateViews:
    """Per candidate, on demand and kept: its view direction and whether it passes (rules 3–4)."""

    def __init__(
        self,
        candidates: np.ndarray,
        masks: Masks,
        walls_m: np.ndarray,
        centroid_m: np.ndarray,
        settings: _ViewSettings,
    ) -> None:
        self.candidates, self.masks, self.walls_m = candidates, masks, walls_m
        self.centroid_m, self.settings = centroid_m, settings
        self.columns = _eye_columns(settings.azimuths_deg, *settings.eye_px, settings.hfov_deg)
        self.max_building_px = MAX_BUILDING_FRACTION * self.columns.pixels_per_view
        self._views: dict[int, tuple[float, bool]] = {}

    def passes(self, i: int) -> bool:
        """Does candidate i face planting with a passing view (rule 4)?"""
        return self._view(i)[1]

    def azimuth_deg(self, i: int) -> float:
        """The view direction [°] of candidate i (rule 4)."""
        return self._view(i)[0]

    def _view(self, i: int) -> tuple[float, bool]:
        """(azimuth [°], passes) of candidate i, computed on the first call (planting only when some
        azimuth passes)."""
        if i not in self._views:
            s, xy = self.settings, self.candidates[i]
            building = _building_pixels(self.walls_m, xy, s.eye_height_m, self.columns)
            passing = building < self.max_building_px
            planting = (
                _planting_pixels(self.masks, xy, s.view_radius_m, s.cone_deg, s.azimuths_deg)
                if passing.any()
                else np.zeros(len(s.azimuths_deg), dtype=np.int64)
            )
            to_centroid_deg = math.degrees(math.atan2(*(self.centroid_m - xy)))
            j, ok = _face(planting, building, passing, np.array(s.azimuths_deg), to_centroid_deg)
            self._views[i] = (s.azimuths_deg[j], ok)
        return self._views[i]


def _face(
    planting: np.ndarray,
    building: np.ndarray,
    passing: np.ndarray,
    azimuths_deg: np.ndarray,
    to_centroid_deg: float,
) -> tuple[int, bool]:
    """Index of the view direction and whether it passes (rule 4), from the per-azimuth planting and
    building pixel counts and the passing flags."""
    if (passing & (planting > 0)).any():
        return int(np.argmax(np.where(passing, planting, -1))), True
    off_deg = np.abs((azimuths_deg - to_centroid_deg + 180.0) % 360.0 - 180.0)
    return int(np.lexsort((off_deg, building))[0]), False


def _planting_pixels(
    masks: Masks, xy_m: np.ndarray, radius_m: float, cone_deg: float, azimuths_deg: tuple[float, ...]
) -> np.ndarray:
    """(n,) planting pixel centres in the view cone from ``xy_m`` at each azimuth (rule 3).

    Counts come from the sorted bearings of the planting pixel centres within the radius
    (a window of the mask around the point), tiled over [−360°, 720°) so that a cone
    [φ − h, φ + h] is one ``searchsorted`` interval for every φ ∈ [0°, 360°) and h < 180°.
    """
    grid = masks.grid
    reach_px = math.ceil(radius_m / grid.resolution_m) + 1
    row, col = (int(v[0]) for v in grid.pixel_index(xy_m))
    r0, c0 = max(row - reach_px, 0), max(col - reach_px, 0)
    rows, cols = np.nonzero(masks.planting[r0 : row + reach_px + 1, c0 : col + reach_px + 1])
    d = grid.pixel_to_world_xy(np.column_stack([cols + c0 + 0.5, rows + r0 + 0.5])) - xy_m
    r2 = np.einsum("ij,ij->i", d, d)
    d = d[(r2 > 0.0) & (r2 <= radius_m**2)]
    bearing = np.sort(np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360.0)
    tiled = np.concatenate([bearing - 360.0, bearing, bearing + 360.0])
    azimuths, half = np.asarray(azimuths_deg), cone_deg / 2.0
    return np.searchsorted(tiled, azimuths + half, side="right") - np.searchsorted(
        tiled, azimuths - half, side="left"
    )


def _wall_segments_m(site: Site) -> np.ndarray:
    """(m, 5) walls of the ray caster's buildings (:func:`~greenscapes.sim.raycast.site_buildings`):
    x0, y0, x1, y1 [m] and the building height H [m]."""
    rings, heights = site_buildings(site)
    walls = [
        np.column_stack([r[:-1], r[1:], np.full(len(r) - 1, h)])
        for building, h in zip(rings, heights, strict=True)
        for r in building
    ]
    return np.ascontiguousarray(np.concatenate(walls) if walls else np.zeros((0, 5)), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class _EyeColumns:
    """The image columns of the eye-level views at every azimuth, sorted by bearing (rule 3).

    Attributes
    ----------
    bearing_rad, sin, cos
        (N,) bearing θ ∈ [0, 2π) of each column of each view, increasing, and its sine and cosine.
    slope_px
        (N,) √(f² + x_c²) [px]: row r of the column has the slope (h/2 − r − ½)/slope_px.
    view
        (N,) index of the view (azimuth) the column belongs to.
    n_views, height_px, pixels_per_view
        Number of views, image height h and size w·h [px].
    """

    bearing_rad: np.ndarray
    sin: np.ndarray
    cos: np.ndarray
    slope_px: np.ndarray
    view: np.ndarray
    n_views: int
    height_px: int
    pixels_per_view: int


@lru_cache(maxsize=8)
def _eye_columns(
    azimuths_deg: tuple[float, ...], width_px: int, height_px: int, hfov_deg: float
) -> _EyeColumns:
    """The :class:`_EyeColumns` of level pinhole views (:func:`~greenscapes.sim.views.eye_level_rays`)
    at the azimuths, cached."""
    f_px = 0.5 * width_px / math.tan(math.radians(hfov_deg) / 2.0)
    x_px = np.arange(width_px) + 0.5 - 0.5 * width_px
    bearing = (np.radians(azimuths_deg)[:, None] + np.arctan2(x_px, f_px)[None, :]) % (2.0 * np.pi)
    order = np.argsort(bearing.ravel(), kind="stable")
    theta = np.ascontiguousarray(bearing.ravel()[order])
    return _EyeColumns(
        bearing_rad=theta,
        sin=np.sin(theta),
        cos=np.cos(theta),
        slope_px=np.tile(np.hypot(f_px, x_px), len(azimuths_deg))[order],
        view=np.repeat(np.arange(len(azimuths_deg)), width_px)[order],
        n_views=len(azimuths_deg),
        height_px=height_px,
        pixels_per_view=width_px * height_px,
    )


def _building_pixels(
    walls_m: np.ndarray, xy_m: np.ndarray, eye_height_m: float, columns: _EyeColumns
) -> np.ndarray:
    """(n,) building pixels of each eye-level view from ``xy_m`` (rule 3): per column, the rows r with
    −z_e·g/d_min ≤ h/2 − r − ½ ≤ g·max_j (H_j − z_e)/d_j, g = √(f² + x_c²)."""
    near_m, top_slope = _wall_crossings(
        float(xy_m[0]), float(xy_m[1]), float(eye_height_m), walls_m, columns.bearing_rad, columns.sin,
        columns.cos,
    )  # fmt: skip
    g, centre = columns.slope_px, 0.5 * columns.height_px - 0.5
    first = np.clip(np.ceil(centre - top_slope * g), 0, columns.height_px)
    last = np.clip(np.floor(centre + eye_height_m * g / near_m), -1, columns.height_px - 1)
    rows = np.maximum(last - first + 1.0, 0.0)
    return np.bincount(columns.view, weights=rows, minlength=columns.n_views).astype(np.int64)


@njit(cache=True)
def _wall_crossings(px, py, eye_m, walls, theta, sin_t, cos_t):  # pragma: no cover - numba
    """Per bearing θ_i (sorted, in [0, 2π)): the nearest wall distance min_j d_j [m] (∞: none) and
    the largest wall-top slope max_j (H_j − z_e)/d_j (−∞: none) over the walls that the half-line
    (px, py) + s·(sin θ_i, cos θ_i), s > 0, crosses.

    Wall j from A to B (relative to the point) subtends the arc of bearings [θ_s, θ_s + Δ], Δ = the
    angle between A and B (< π), θ_s the bearing of A when B lies clockwise of it (A × B < 0), else of
    B; a wall whose line passes through the point is seen edge-on and skipped. Along bearing θ the
    wall is crossed at d = (A × e)/(ĥ × e), e = B − A, ĥ = (sin θ, cos θ).
    """
    n = theta.shape[0]
    near = np.full(n, np.inf)
    top = np.full(n, -np.inf)
    two_pi = 2.0 * np.pi
    for j in range(walls.shape[0]):
        ax, ay, bx, by = walls[j, 0] - px, walls[j, 1] - py, walls[j, 2] - px, walls[j, 3] - py
        cross = ax * by - ay * bx
        if cross == 0.0:
            continue
        span = np.arctan2(abs(cross), ax * bx + ay * by)
        start = (np.arctan2(ax, ay) if cross < 0.0 else np.arctan2(bx, by)) % two_pi
        ex, ey = bx - ax, by - ay
        num, rise = ax * ey - ay * ex, walls[j, 4] - eye_m
        for shift in (0.0, two_pi):  # the arc, and its part past 2π wrapped to [0, …)
            lo = np.searchsorted(theta, start - shift)
            hi = np.searchsorted(theta, start + span - shift, side="right")
            for i in range(lo, hi):
                den = sin_t[i] * ey - cos_t[i] * ex
                if den == 0.0:
                    continue
                d = num / den
                if d > 0.0:
                    near[i] = min(near[i], d)
                    top[i] = max(top[i], rise / d)
    return near, top


def viewpoints_geojson_features(vp: Viewpoints, frame: LocalFrame) -> list[dict[str, Any]]:
    """GeoJSON Features (EPSG:4326 Points, 7 decimals) with ``index``, ``azimuth_deg``, ``eye_height_m``."""
    lonlat = np.round(frame.local_to_lonlat(vp.xy_m), _DECIMALS)
    return [
        {
            "type": "Feature",
            "properties": {"index": i, "azimuth_deg": float(az), "eye_height_m": vp.eye_height_m},
            "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]},
        }
        for i, ((lon, lat), az) in enumerate(zip(lonlat, vp.azimuth_deg, strict=True))
    ]
