"""Path shade under the sun path: shadow propagation in a voxel grid (Palubicki et al. 2009).

Voxel grid
    Cubic voxels of side v = ``voxel_m`` (default 1 m). Horizontally a north-up
    :class:`~greenscapes.geo.Grid` over the lot's bounding box grown by ``pad_m`` (crowns may
    overhang the lot edge) and snapped to multiples of v; row r grows southward, column c eastward.
    Vertically layers k = 0, 1, … with layer k spanning z ∈ [k·v, (k + 1)·v); layer 0 is the ground
    layer. The grid is as tall as the highest crown top of the scene, at most ``max_height_m``
    (crown parts above it, or beyond the pad, are dropped). Trunks are ignored (they are thin).

Voxel weights and propagation
    See :mod:`greenscapes.sim.shadow_propagation`.

Shade
    C = ``capacity`` = 1; the light exposure is Q = max(C − s, 0) with s = s_veg + C·β, β = 1 where
    the ground is in a building's shadow. Buildings cast full, sharp shadows: a ground point is
    shadowed when the ray toward the sun meets a building prism (footprint × [0, H]), i.e. it lies
    in the footprint swept by the vector −H·(s_x, s_y)/s_z (footprint, its translate and every edge's
    parallelogram; rasterised at the masks' resolution). Only buildings within the site extent count.
    The shade value of a ground sample is min(s, C)/C ∈ [0, 1].

Scoring
    Path samples are the path pixels inside the lot of the masks raster; each voxel column holding
    some is a path cell, weighted by its path area A_n. β_n is the fraction of the cell's path
    pixels in building shadow, so the cell's value is v_n = β_n + (1 − β_n)·min(s_veg,n, C)/C.
    Per hour: path shade = Σ A_n·v_n / Σ A_n; shaded fraction = Σ A_n·(β_n + (1 − β_n)·[min(s_veg,n,
    C)/C ≥ θ]) / Σ A_n with θ = ``shaded_threshold`` = 0.5. The aggregates are the means over the
    hours; a lot without paths gives NaN.

Calibration of the gain
    The propagation weights are w_q = κ·b^(−q·v/s_z)/(2q + 1)² (a mass-conserving pyramid, a
    documented departure from METHODS; see :mod:`greenscapes.sim.shadow_propagation`). With
    b = :data:`ATTENUATION_B` = 1 (no attenuation: every voxel casts the same total shadow κ·a_v, which
    centres the shadow of a crown at the ground projection of its centre) the shade under a crown
    with a vertical sun is

        s(r, c) = κ·Σ_q ā_q(r, c),   ā_q(r, c) = Σ_{|p|, |p′| ≤ q} a(r + p, c + p′, q) / (2q + 1)²

    (ā_q the mean voxel weight of layer q over the (2q + 1)² columns centred on the cell),

    and κ = :data:`GAIN` = 1.32 minimises (grid search, step 0.01, v = 1 m, n = 2, vertical sun) the
    RMS difference between the mean shade value over the ground cells under each tree species' mean
    crown (cell centres inside the footprint ellipse; :func:`shade_under_crown`) and 1 − τ, τ the
    species' leaf-on transmissivity. Over the 32 tree species: RMS 0.097, mean +0.017, max 0.19
    (Betula pendula, −0.19); κ ± 10 % gives RMS 0.109 / 0.106 (``tests/test_shade.py``). Shrubs
    (sub-voxel crowns) are not part of the fit (their RMS is 0.094). A joint fit of b with κ is
    hardly better — b = 1.02, κ = 1.52: RMS 0.095 — and b ≥ 1.2 is much worse (RMS ≥ 0.30), so b
    stays 1. The METHODS weights b^(−q·v/s_z) without the normalisation fit at best with b = 1.98:
    RMS 0.24, mean +0.12, max 0.54.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely

from greenscapes.errors import ConfigError
from greenscapes.geo import Grid
from greenscapes.plants.species import crown_ellipsoid
from greenscapes.sim.shadow_propagation import (
    MAX_K_SHADE,
    crown_arrays,
    layer_kernels,
    propagate,
    voxelize_crowns,
)
from greenscapes.site.raster import Masks, burn
from greenscapes.site.site import Site

if TYPE_CHECKING:
    from greenscapes.scene import Scene
    from greenscapes.sim.sun import SunPath

#: Attenuation base b [per metre of path]: 1, no attenuation (see the module docstring).
ATTENUATION_B = 1.0
#: Calibrated gain κ [-]: the total ground shadow of a voxel of weight a_v (module docstring).
GAIN = 1.32


@dataclass(frozen=True, slots=True)
class ShadeConfig:
    """Constants of the shade model (see the module docstring).

    Attributes
    ----------
    voxel_m
        Voxel side v [m].
    attenuation_b
        b ≥ 1 [per metre of path]: a voxel's shadow q layers down is weighted b^(−q·v/s_z).
    gain
        κ > 0: the shadow a voxel of weight a_v spreads over a layer q layers down totals
        κ·a_v·b^(−q·v/s_z).
    capacity
        C > 0: the shadow that means full shade.
    shaded_threshold
        θ ∈ (0, 1]: a path sample counts as shaded when its value min(s, C)/C ≥ θ.
    pad_m
        Margin around the lot's bounding box in which crowns are kept [m].
    max_height_m
        Height of the tallest possible grid [m]; the layers q_max + 1 = ⌈max_height_m / v⌉.
    subsamples
        n: the vertical chords of the crowns are sampled at n × n points per voxel column.
    """

    voxel_m: float = 1.0
    attenuation_b: float = ATTENUATION_B
    gain: float = GAIN
    capacity: float = 1.0
    shaded_threshold: float = 0.5
    pad_m: float = 12.0
    max_height_m: float = 40.0
    subsamples: int = 2

    def __post_init__(self) -> None:
        checks = [
            (self.voxel_m > 0 and math.isfinite(self.voxel_m), "voxel_m must be a positive length"),
            (self.attenuation_b >= 1 and math.isfinite(self.attenuation_b), "attenuation_b must be ≥ 1"),
            (self.gain > 0 and math.isfinite(self.gain), "gain must be positive"),
            (self.capacity > 0 and math.isfinite(self.capacity), "capacity must be positive"),
            (0 < self.shaded_threshold <= 1, "shaded_threshold must lie in (0, 1]"),
            (self.pad_m >= 0 and math.isfinite(self.pad_m), "pad_m must be ≥ 0"),
            (
                self.max_height_m >= self.voxel_m and math.isfinite(self.max_height_m),
                "max_height_m must be at least one voxel",
            ),
            (isinstance(self.subsamples, int) and 1 <= self.subsamples <= 8, "subsamples must be 1 … 8"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(f"shade config: {message}")

    @property
    def n_layers(self) -> int:
        """q_max + 1: the number of layers of the tallest grid."""
        return max(1, math.ceil(self.max_height_m / self.voxel_m - 1e-9))


@dataclass(frozen=True)
class ShadeResult:
    """Path shade of one scene (k sun hours).

    Attributes
    ----------
    path_shade, shaded_fraction
        Means over the hours of the per-hour values [-] (NaN without path cells).
    hours
        (k,) hours [h, apparent solar time].
    path_shade_by_hour, shaded_fraction_by_hour
        (k,) area-weighted mean shade value and shaded share of the path cells [-].
    field
        (ny, nx) float32 mean shade value over the hours per ground cell of ``grid`` (NaN off the
        path cells unless the full field was asked for).
    grid
        North-up grid of ``field`` in local metres.
    path_mask
        (ny, nx) bool: the scored path cells.
    path_area_m2
        Path area inside the lot that was scored [m²].
    """

    path_shade: float
    shaded_fraction: float
    hours: np.ndarray
    path_shade_by_hour: np.ndarray
    shaded_fraction_by_hour: np.ndarray
    field: np.ndarray
    grid: Grid
    path_mask: np.ndarray
    path_area_m2: float

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) [m] of ``field`` for ``imshow(..., origin="upper")``."""
        t = self.grid.pixel_to_world
        left, top = t.c, t.f
        return (left, left + self.grid.width_px * t.a, top + self.grid.height_px * t.e, top)


def building_shadow_raster(site: Site, grid: Grid, sun_vector: np.ndarray) -> np.ndarray:
    """(rows, cols) bool: the ground at the pixel centre is in the shadow of a building.

    The shadow of a prism of footprint P and height H is P swept along d = −H·(s_x, s_y)/s_z: the
    union of P, P + d and the parallelogram of every ring edge (module docstring).
    """
    sx, sy, sz = (float(x) for x in sun_vector)
    shapes: list[shapely.Geometry] = []
    for region in site.regions_of("building"):
        if not (region.height_m and region.height_m > 0):
            continue
        d = -region.height_m * np.array([sx, sy]) / sz
        for poly in shapely.get_parts(region.footprint):
            if poly.geom_type != "Polygon" or poly.area <= 0:
                continue
            shapes += [poly, shapely.transform(poly, lambda xy, d=d: xy + d)]
            for ring in (poly.exterior, *poly.interiors):
                xy = np.asarray(ring.coords)[:, :2]
                quads = shapely.polygons(
                    np.stack([xy[:-1], xy[1:], xy[1:] + d, xy[:-1] + d, xy[:-1]], axis=1)
                )
                shapes += list(quads[shapely.area(quads) > 1e-9])
    if not shapes:
        return np.zeros(grid.shape, dtype=bool)
    return burn(shapes, 1, grid) > 0


def shade_under_crown(
    a_m: float, b_m: float, c_m: float, k_shade: float, crown_base_ratio: float, config: ShadeConfig
) -> float:
    """Mean shade value min(s, C)/C over the ground cells under one crown (vertical sun, no buildings).

    The crown stands at the centre of a cell; the cells whose centres lie inside its footprint
    ellipse are averaged. Used to calibrate the gain κ (module docstring).
    """
    v = config.voxel_m
    half = math.ceil(max(a_m, b_m) / v) + 1
    side = (2 * half + 1) * v
    grid = Grid.covering((-side / 2, -side / 2, side / 2, side / 2), v)
    cz, h = crown_ellipsoid(c_m, crown_base_ratio)
    n_layers = max(1, math.ceil((c_m - 1e-9) / v))
    a, bbox = voxelize_crowns(
        np.array([[0.0, 0.0, cz]]),
        np.array([[a_m, b_m, h]]),
        np.array([-math.log1p(-min(k_shade, MAX_K_SHADE))]),
        grid,
        n_layers,
        config.subsamples,
    )
    weights, offsets = layer_kernels(
        np.array([[0.0, 0.0, 1.0]]), n_layers, v, config.attenuation_b, config.gain
    )
    s = propagate(a, weights, offsets, bbox=bbox)[0]
    xy = grid.pixel_to_world_xy(
        np.stack(np.meshgrid(np.arange(grid.width_px) + 0.5, np.arange(grid.height_px) + 0.5), -1).reshape(
            -1, 2
        )
    )
    under = ((xy[:, 0] / a_m) ** 2 + (xy[:, 1] / b_m) ** 2 < 1.0).reshape(grid.shape)
    return float(np.mean(np.minimum(s[under], config.capacity)) / config.capacity)


class ShadeModel:
    """Everything about path shade that depends on the site and the sun only; :meth:`evaluate` a scene.

    Parameters
    ----------
    site, masks
        The site (lot, buildings) and its rasters (``paths``, ``lot`` on ``masks.grid``).
    sun
        The sun hours (at least one).
    config
        Model constants.

    Attributes
    ----------
    grid
        Horizontal voxel grid (north-up, resolution v).
    path_rows, path_cols, path_area_m2
        (m,) path cells (voxel columns with path pixels inside the lot) and their path areas [m²].
    building_path, building_all
        (k, m) share of each path cell's path pixels, and (k, ny·nx) of each cell's pixels, in
        building shadow per sun.
    weights, offsets
        (k, q_max + 1) layer weights and (k, q_max + 1, 2) offsets of the suns.
    """

    def __init__(self, site: Site, masks: Masks, sun: SunPath, config: ShadeConfig | None = None) -> None:
        self.config = config = config or ShadeConfig()
        if len(sun) == 0:
            raise ConfigError(
                f"shade: the sun is below the minimum elevation at every hour on {sun.date}; "
                "choose another date or lower min_elevation_deg"
            )
        self.sun = sun
        v = config.voxel_m
        minx, miny, maxx, maxy = site.lot.bounds
        p = config.pad_m
        bounds = (
            math.floor((minx - p) / v) * v,
            math.floor((miny - p) / v) * v,
            math.ceil((maxx + p) / v) * v,
            math.ceil((maxy + p) / v) * v,
        )
        self.grid = grid = Grid.covering(bounds, v)
        ny, nx = grid.shape
        # every pixel of the masks raster → its voxel column (−1 outside the voxel grid)
        rows_px, cols_px = np.indices(masks.grid.shape)
        centres = masks.grid.pixel_to_world_xy(
            np.column_stack([cols_px.ravel() + 0.5, rows_px.ravel() + 0.5])
        )
        r, c = grid.pixel_index(centres)
        inside = (r >= 0) & (r < ny) & (c >= 0) & (c < nx)
        cell_of_px = np.where(inside, r * nx + c, -1)
        px_area = masks.grid.resolution_m**2
        on_path = (masks.paths & masks.lot).ravel() & inside
        path_cells, path_inverse, path_counts = np.unique(
            cell_of_px[on_path], return_inverse=True, return_counts=True
        )
        self.path_rows, self.path_cols = np.divmod(path_cells.astype(np.int64), nx)
        self.path_mask = np.zeros((ny, nx), dtype=bool)
        self.path_mask[self.path_rows, self.path_cols] = True
        self.path_mask.flags.writeable = False
        self.path_area_m2 = path_counts * px_area
        all_counts = np.bincount(cell_of_px[inside], minlength=ny * nx)
        k = len(sun)
        self.building_path = np.zeros((k, len(path_cells)))
        self.building_all = np.zeros((k, ny * nx), dtype=np.float32)
        for i, vec in enumerate(sun.vectors):
            shadow = building_shadow_raster(site, masks.grid, vec).ravel()
            if len(path_cells):
                self.building_path[i] = (
                    np.bincount(path_inverse, weights=shadow[on_path], minlength=len(path_cells))
                    / path_counts
                )
            shaded_px = np.bincount(cell_of_px[inside], weights=shadow[inside], minlength=ny * nx)
            self.building_all[i] = np.divide(
                shaded_px, all_counts, out=np.zeros(ny * nx), where=all_counts > 0
            )
        self.weights, self.offsets = layer_kernels(
            sun.vectors, config.n_layers, v, config.attenuation_b, config.gain
        )

    def voxel_weights(self, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        """(a, bbox) of :func:`voxelize_crowns` for the scene's crowns, as tall as its highest crown."""
        centre, axes, mu = crown_arrays(scene)
        top_m = float(np.max(centre[:, 2] + axes[:, 2])) if len(centre) else 0.0
        n_layers = min(max(1, math.ceil(top_m / self.config.voxel_m - 1e-9)), self.config.n_layers)
        return voxelize_crowns(centre, axes, mu, self.grid, n_layers, self.config.subsamples)

    def vegetation_shadow(self, a: np.ndarray, bbox: np.ndarray, full_field: bool = False) -> np.ndarray:
        """(k, m) ground shadow s_veg at the path cells, or (k, ny·nx) at every cell if ``full_field``."""
        cells = None if full_field else (self.path_rows, self.path_cols)
        s = propagate(a, self.weights, self.offsets, cells=cells, bbox=bbox)
        return s.reshape(len(self.sun), -1)

    def _by_hour(self, s_path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(k, m) values v_n of the path cells, (k,) path shade and shaded fraction per hour (NaN
        without path cells) and the scored path area [m²] (module docstring)."""
        cap, theta = self.config.capacity, self.config.shaded_threshold
        beta = self.building_path
        veg = np.minimum(s_path, cap) / cap
        value = beta + (1.0 - beta) * veg
        shaded = beta + (1.0 - beta) * (veg >= theta)
        area = self.path_area_m2
        total = float(area.sum())
        if total > 0:
            by_hour, frac_by_hour = value @ area / total, shaded @ area / total
        else:
            by_hour = frac_by_hour = np.full(len(self.sun), np.nan)
        return value, by_hour, frac_by_hour, total

    def score(self, s_path: np.ndarray, s_all: np.ndarray | None = None) -> ShadeResult:
        """:class:`ShadeResult` from the vegetation shadow at the path cells (and at every cell for the
        full field; otherwise the field holds the path cells only)."""
        cap = self.config.capacity
        value, by_hour, frac_by_hour, total = self._by_hour(s_path)
        ny, nx = self.grid.shape
        if s_all is None:
            field = np.full(ny * nx, np.nan, dtype=np.float32)
            field[self.path_rows * nx + self.path_cols] = value.mean(axis=0)
        else:
            veg_all = np.minimum(s_all, cap) / cap
            field = (self.building_all + (1.0 - self.building_all) * veg_all).mean(axis=0).astype(np.float32)
        return ShadeResult(
            path_shade=float(by_hour.mean()),
            shaded_fraction=float(frac_by_hour.mean()),
            hours=self.sun.hours.copy(),
            path_shade_by_hour=by_hour,
            shaded_fraction_by_hour=frac_by_hour,
            field=field.reshape(ny, nx),
            grid=self.grid,
            path_mask=self.path_mask,
            path_area_m2=total,
        )

    def values(self, scene: Scene) -> tuple[float, float]:
        """(path shade, shaded fraction) of ``scene``, the means over the hours, without the field of
        :meth:`evaluate` (the same numbers, bit for bit; NaN without path cells)."""
        a, bbox = self.voxel_weights(scene)
        _, by_hour, frac_by_hour, _ = self._by_hour(self.vegetation_shadow(a, bbox))
        return float(by_hour.mean()), float(frac_by_hour.mean())

    @property
    def has_paths(self) -> bool:
        """Whether the lot has path cells to score (without them the path shade is absent)."""
        return len(self.path_area_m2) > 0 and float(self.path_area_m2.sum()) > 0

    def evaluate(self, scene: Scene, full_field: bool = False) -> ShadeResult:
        """Path shade of ``scene``: voxelise its crowns, propagate for every sun, score the paths.

        ``full_field`` also computes the shade of every ground cell for pictures (slower).
        """
        a, bbox = self.voxel_weights(scene)
        if not full_field:
            return self.score(self.vegetation_shadow(a, bbox))
        s_all = self.vegetation_shadow(a, bbox, full_field=True)
        return self.score(s_all[:, self.path_rows * self.grid.width_px + self.path_cols], s_all)
