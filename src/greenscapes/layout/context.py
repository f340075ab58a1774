"""What the style engine needs to know about a site, computed once per site.

Everything is in local metres except the masks. The lot's main axis follows the site's own geometry:
the length-weighted dominant direction (modulo 90°) of the paths inside the lot, taking of its two
perpendicular directions the one closer to the long side of the lot's minimum rotated rectangle
(that long side itself when the lot has no paths). When the lot has a straight main path — a
straight run of a path centreline inside the lot (:func:`straight_runs`) at least
:data:`MAIN_PATH_MIN_M` long, within :data:`MAIN_PATH_TOLERANCE_DEG` of that direction and passing
within :data:`MAIN_PATH_OFFSET_SHARE` of the lot's width of its centroid — the axis runs along the
longest such run, through the foot of the centroid on it: the axis a formal plan is mirrored about.
The building orientation is the dominant direction of building edges modulo 90° (the grid a
modernist layout aligns to).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.geo import Grid
from greenscapes.site.distance import distance_px, mask_window
from greenscapes.site.raster import Masks
from greenscapes.site.site import Site

#: A straight main path is at least this long [m] ...
MAIN_PATH_MIN_M = 40.0
#: ... within this angle [°] of the lot's axis direction ...
MAIN_PATH_TOLERANCE_DEG = 12.0
#: ... and its line passes this share of the lot's width (the short side of its minimum rotated
#: rectangle) or less from the lot's centroid: a path along one side would mirror the plan off the lot.
MAIN_PATH_OFFSET_SHARE = 0.15


@dataclass(frozen=True)
class SiteContext:
    """Site facts for placement.

    Attributes
    ----------
    grid, planting, editable
        The site grid and its planting / editable masks.
    lot
        Lot polygon [m].
    centre_m
        A point of the main axis [m], the origin of the layout frames: the lot centroid, or its foot
        on the straight main path (module docstring).
    axis_rad
        Main-axis direction, radians counter-clockwise from +x (east), in [0, π).
    main_path
        Whether the axis runs along a straight main path.
    building_rad
        Dominant building-edge direction modulo π/2, radians; the main axis when there are none.
    paths
        Path centrelines [m] with their widths [m].
    roads
        Road centrelines [m] with their widths [m] (noise sources).
    planting_rc
        (N, 2) (row, col) of the planting pixels, for uniform sampling.
    depth_m
        Distance [m] from each pixel to the nearest non-planting pixel (0 outside).
    clear_m
        Distance [m] from each pixel centre to the nearest obstacle of the repair's footprint rule
        (exclusion, paths, outside the lot, beyond the raster;
        :class:`~greenscapes.layout.repair.RepairField`): the centre distance to the nearest
        obstacle pixel centre less half a pixel
        (:meth:`~greenscapes.site.raster.Masks.obstacle_clearance_px`).
    planting_area_ha
        Area of the planting mask [ha].
    standing_xy_m, standing_radius_m
        (m, 2) centres [m] and (m,) crown radii [m] of the mapped trees kept standing: new crowns
        keep clear of them.
    """

    grid: Grid
    planting: np.ndarray
    editable: np.ndarray
    lot: BaseGeometry
    centre_m: tuple[float, float]
    axis_rad: float
    main_path: bool
    building_rad: float
    paths: tuple[tuple[BaseGeometry, float], ...]
    roads: tuple[tuple[BaseGeometry, float], ...]
    planting_rc: np.ndarray
    depth_m: np.ndarray
    clear_m: np.ndarray
    planting_area_ha: float
    standing_xy_m: np.ndarray
    standing_radius_m: np.ndarray

    def plantable(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) True where the point's pixel is in the planting mask."""
        return self.grid.lookup(self.planting, xy_m, False)

    def _editable_at(self, pts: np.ndarray) -> np.ndarray:
        return self.grid.lookup(self.editable, pts.reshape(-1, 2), False).reshape(pts.shape[:-1])

    def crown_on_grass(
        self, xy_m: np.ndarray, radius_m: np.ndarray, steps: int = 4, per_ring: int = 16
    ) -> tuple[np.ndarray, np.ndarray]:
        """(n,) fractions of each crown disc (on editable grass reachable from the centre, on
        editable grass beyond a non-editable strip), from ``per_ring`` rays of ``steps`` samples.

        A sample is *reachable* when every sample between it and the centre is editable too; grass
        seen across a path is *beyond*: in plan the crown cannot be drawn there as one piece.
        Samples at radius f·r weigh f (the area of their annulus).
        """
        angles = np.linspace(0.0, 2 * np.pi, per_ring, endpoint=False)
        frac = (np.arange(steps) + 1) / steps
        offs = frac[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], -1)[:, None, :]
        pts = xy_m[:, None, None, :] + offs[None] * radius_m[:, None, None, None]
        on = self._editable_at(pts)
        reach = np.logical_and.accumulate(on, axis=2)
        total = frac.sum() * per_ring
        return (reach * frac).sum(axis=(1, 2)) / total, ((on & ~reach) * frac).sum(axis=(1, 2)) / total

    def sample_planting(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 2) points uniform over the planting mask [m]."""
        idx = rng.integers(0, len(self.planting_rc), n)
        rc = self.planting_rc[idx] + rng.random((n, 2))
        return self.grid.pixel_to_world_xy(rc[:, ::-1])

    def clear_at(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) :attr:`clear_m` at the points' pixels [m] (0 outside the raster)."""
        return self.grid.lookup(self.clear_m, xy_m, 0.0)

    def depth_at(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) distance [m] to the nearest non-planting pixel at each point (0 outside the raster)."""
        return self.grid.lookup(self.depth_m, xy_m, 0.0)


def _dominant_direction(lines: list[BaseGeometry], period: float) -> float | None:
    """Length-weighted circular mean of segment directions modulo ``period`` [rad]."""
    coords = [shapely.get_coordinates(g) for g in lines]
    segs = [np.diff(c, axis=0) for c in coords if len(c) >= 2]
    if not segs:
        return None
    d = np.vstack(segs)
    length = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0]) * (2 * np.pi / period)
    c, s = np.sum(length * np.cos(ang)), np.sum(length * np.sin(ang))
    if math.hypot(c, s) < 1e-9:
        return None
    return (math.atan2(s, c) * period / (2 * np.pi)) % period


def straight_runs(lines: list[BaseGeometry], min_length_m: float) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Straight runs of at least ``min_length_m`` [m] of the given lines (simplified to 1 m), longest
    first: (start (2,), end (2,), index of the line)."""
    out: list[tuple[np.ndarray, np.ndarray, int]] = []
    for k, geom in enumerate(lines):
        for line in shapely.get_parts(geom):
            c = shapely.get_coordinates(shapely.simplify(line, 1.0))
            out.extend((a, b, k) for a, b in itertools.pairwise(c) if np.hypot(*(b - a)) >= min_length_m)
    return sorted(out, key=lambda run: -float(np.hypot(*(run[1] - run[0]))))


@dataclass(frozen=True)
class MainAxis:
    """A lot's main axis (module docstring): a point of it [m], its direction [rad counter-clockwise
    from +x, in [0, π)] and whether it runs along a straight main path."""

    point_m: tuple[float, float]
    rad: float
    main_path: bool

    @property
    def bearing_deg(self) -> float:
        """The direction as a bearing [°] clockwise from north, in [0, 180)."""
        return (90.0 - math.degrees(self.rad)) % 180.0


def main_axis(site: Site) -> MainAxis:
    """The lot's main axis (module docstring)."""
    rect = shapely.minimum_rotated_rectangle(site.lot)
    ring = shapely.get_coordinates(rect)[:4]
    edges = np.diff(np.vstack([ring, ring[:1]]), axis=0)
    sides = np.hypot(edges[:, 0], edges[:, 1])
    longest = edges[np.argmax(sides)]
    axis = math.atan2(longest[1], longest[0]) % math.pi
    inner = [
        g
        for g in (shapely.intersection(r.geometry, site.lot) for r in site.regions_of("path"))
        if not g.is_empty
    ]
    grid_dir = _dominant_direction(inner, math.pi / 2)
    if grid_dir is not None:
        options = (grid_dir, grid_dir + math.pi / 2)
        axis = min(options, key=lambda a: abs(((a - axis + math.pi / 2) % math.pi) - math.pi / 2)) % math.pi
    centre = np.asarray(site.lot.centroid.coords[0])
    tol = math.radians(MAIN_PATH_TOLERANCE_DEG)
    for a, b, _ in straight_runs(inner, MAIN_PATH_MIN_M):
        d = b - a
        ang = math.atan2(d[1], d[0]) % math.pi
        u = d / np.hypot(*d)
        foot = a + float((centre - a) @ u) * u
        central = float(np.hypot(*(foot - centre))) <= MAIN_PATH_OFFSET_SHARE * float(sides.min())
        if central and abs(((ang - axis + math.pi / 2) % math.pi) - math.pi / 2) <= tol:
            return MainAxis((float(foot[0]), float(foot[1])), ang, True)
    return MainAxis((float(centre[0]), float(centre[1])), axis, False)


def _depth_px(planting: np.ndarray) -> np.ndarray:
    """(rows, cols) distance [px] from each planting pixel centre to the nearest other pixel
    centre, 0 off the planting mask; exact on the planting pixels' box with its one-pixel ring
    (:mod:`~greenscapes.site.distance`), which is off the mask."""
    depth = np.zeros(planting.shape)
    window = mask_window(planting, 1)
    if window is not None:
        depth[window] = distance_px(~planting[window])
    return depth


def build_context(
    site: Site, masks: Masks, standing: tuple[np.ndarray, np.ndarray] | None = None
) -> SiteContext:
    """Pre-compute the site facts for the style engine; ``standing`` = ((m, 2) centres [m], (m,)
    crown radii [m]) of the trees kept standing."""
    axis = main_axis(site)
    buildings = [r.geometry.boundary for r in site.regions_of("building")]
    building = _dominant_direction(buildings, math.pi / 2)
    res = masks.grid.resolution_m
    return SiteContext(
        grid=masks.grid,
        planting=masks.planting,
        editable=masks.editable,
        lot=site.lot,
        centre_m=axis.point_m,
        axis_rad=axis.rad,
        main_path=axis.main_path,
        building_rad=axis.rad if building is None else building,
        paths=tuple((r.geometry, r.width_m or 2.0) for r in site.regions_of("path")),
        roads=tuple((r.geometry, r.width_m or 6.0) for r in site.regions_of("road")),
        planting_rc=np.argwhere(masks.planting),
        depth_m=_depth_px(masks.planting) * res,
        clear_m=masks.obstacle_clearance_px() * res - 0.5 * res,
        planting_area_ha=masks.area_m2(masks.planting) / 1e4,
        standing_xy_m=np.zeros((0, 2)) if standing is None else np.asarray(standing[0], float).reshape(-1, 2),
        standing_radius_m=np.zeros(0) if standing is None else np.asarray(standing[1], float).reshape(-1),
    )
