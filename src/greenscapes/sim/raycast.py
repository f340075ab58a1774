"""Exact ray casting of a scene: transmitting crowns, opaque trunks, buildings and ground.

Primitives (local metres, z up, ground at z = 0):

- crown i: solid ellipsoid (x−cx)²/a² + (y−cy)²/b² + (z−cz)²/h² ≤ 1 with h = c·(1−ρ)/2 the crown
  half-height and cz = c·ρ + h (ρ the species' crown base ratio). A crown *transmits*: a ray that
  crosses it (positive chord ahead of the origin) has its transmittance multiplied by the crown's
  leaf-on transmissivity τ_i, once per crown crossed. τ_i is the transmissivity of one full crossing
  and does not depend on the chord length (a grazing ray is attenuated as much as a central one).
  τ_i follows the instance's own foliage density, k_shade = z[3], the attribute the shade model
  reads (:func:`crown_transmissivity`), so that one per-instance number sets both;
- trunk i: opaque solid vertical cylinder of radius (trunk diameter / 2)·s_xy from z = 0 to the
  crown base c·ρ;
- building: opaque surfaces, vertical walls (the footprint's ring segments, z ∈ [0, H]) and a flat
  roof (the footprint at z = H, even–odd point-in-polygon);
- ground: the opaque plane z = 0 (unbounded).

For a ray o + t·d (t ≥ 0) let t* be the smallest hit distance of an opaque surface (∞ if none) and
t_i = max(t_i⁰, 0) the entry distance of crown i. The first hit is the crown with the smallest
t_i < t* if any (class VEGETATION, instance i), otherwise the opaque hit at t* (trunk: VEGETATION,
instance i; building: BUILDING, building index; ground: GROUND, −1) or SKY (−1). Ties are broken by
the smaller (t, class, instance). The transmittance is T = 0 if t* < ∞, else T = ∏ τ_i over the
crowns crossed (it is the fraction of light arriving along the ray from the sky).

The fast kernel (:func:`cast_rays`, numba, one core) clips the ray to the box of the objects
(xy bounds × [0, z_top]) and traverses a uniform 2-D grid over it with a DDA (Amanatides–Woo; a
vertical ray stays in one cell). In each visited cell it tests the objects listed there once per ray
(mailboxes), skips the cell when the ray passes above its highest object, and rejects crowns by
their bounding sphere before the exact test; it stops as soon as the best opaque hit (in first-hit
mode, the best hit of any kind) lies within the cells visited (T = 0 is then final). For rays from
one origin a per-viewpoint reach table (:func:`reach_table`) ends each up-going ray at the farthest
cell it could still hit. :func:`cast_rays_reference` tests every object for every ray with the same
primitive tests and must agree exactly.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely
from numba import njit

from greenscapes.sim.ray_primitives import (
    BUILDING,
    CROWNS,
    GROUND,
    ROOFS,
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
from greenscapes.sim.shadow_propagation import MAX_K_SHADE

if TYPE_CHECKING:
    from greenscapes.plants.species import SpeciesLibrary
    from greenscapes.scene import Scene
    from greenscapes.site.site import Site

#: Grid cell size over the mean crown diameter: of 1, 1.5 and 2, 1.5 rendered the views of both
#: benchmark scenes fastest (benchmarks/bench_views.py; 4–7 % faster than 1).
CELL_PER_CROWN_DIAMETER = 1.5
#: Cell size of the grid when the scene has no crowns [m].
DEFAULT_CELL_M = 8.0
#: Smallest grid cell [m] (bounds the grid size for tiny crowns).
MIN_CELL_M = 0.5
#: Largest number of cells along one grid axis.
MAX_CELLS_PER_AXIS = 512
#: Padding of object bounding boxes when listed in grid cells, and of the grid box [m]; it absorbs
#: rounding so that a hit point is never outside the cells visited.
PAD_M = 1e-3


#: Buildings for the ray caster: per building its closed (p, 2) rings [m], and the heights [m].
Buildings = tuple[list[list[np.ndarray]], list[float]]


def crown_transmissivity(library: SpeciesLibrary, species: np.ndarray, k_shade: np.ndarray) -> np.ndarray:
    """(n,) leaf-on transmissivity τ_i of crowns of the given species with per-instance k_shade.

    The species table (``scripts/build_species_table.py``) derives both numbers from the species'
    leaf area density: k_j = 1 − exp(−G·LAD_j·1 m) (G = 0.5) and τ_j = mean over the crown
    footprint of exp(−G·LAD_j·ℓ), ℓ the vertical chord of the crown shape. An instance whose k_i
    differs from its species' k_j (a projected z′) is read as the same crown shape with another
    LAD: LAD_i/LAD_j = ln(1 − k_i)/ln(1 − k_j). For a crown of uniform chord (a slab) the optical
    depth scales with LAD, exp(−G·LAD_i·ℓ) = exp(−G·LAD_j·ℓ)^(LAD_i/LAD_j), which gives

        τ_i = τ_j ^ (ln(1 − k_i) / ln(1 − k_j)),

    applied to the footprint mean τ_j (exact for a slab; for a curved crown's distribution of chords
    a close approximation). Then k_i = k_j gives back exactly the table's τ_j (bit for bit: the
    table value is used as is), τ_i decreases monotonically in k_i, k_i → 0 gives τ_i → 1 (a
    crown without leaves transmits everything) and k_i → 1 gives τ_i → 0. k is clipped to
    [0, :data:`~greenscapes.sim.shadow_propagation.MAX_K_SHADE`], as in the shade model; a species
    with k_j = 0 (none in the table) keeps τ_j.
    """
    species = np.asarray(species, dtype=np.int64)
    tau_j = np.array([s.transmissivity for s in library.species], dtype=np.float64)[species]
    k_j = library.mu[species, 3]
    k_i = np.asarray(k_shade, dtype=np.float64).reshape(len(species))
    depth_j = -np.log1p(-np.clip(k_j, 0.0, MAX_K_SHADE))
    depth_i = -np.log1p(-np.clip(k_i, 0.0, MAX_K_SHADE))
    keep = (k_i == k_j) | (depth_j <= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = tau_j ** (depth_i / np.where(keep, 1.0, depth_j))
    return np.where(keep, tau_j, scaled)


def site_buildings(site: Site) -> Buildings:
    """The site's ``building`` regions with a positive height, clipped to the site bounds, as rings
    (exteriors and holes) and heights; it depends on the site only."""
    box = shapely.box(*site.bounds_m)
    rings, heights = [], []
    for region in site.regions_of("building"):
        clipped = shapely.intersection(region.footprint, box)
        if region.height_m and region.height_m > 0 and clipped.area > 0:
            polys = shapely.get_parts(clipped)
            rings.append(
                [np.asarray(r.coords)[:, :2] for p in polys if p.geom_type == "Polygon"
                 for r in (p.exterior, *p.interiors)]
            )  # fmt: skip
            heights.append(float(region.height_m))
    return rings, heights


@dataclass(frozen=True)
class RayGeometry:
    """Flat arrays of a scene for the ray kernels (n instances, m wall segments, q buildings).

    Attributes
    ----------
    crown_centre_m, crown_axes_m, crown_tau
        (n, 3) ellipsoid centres, (n, 3) semi-axes [a, b, h] [m], (n,) transmissivity τ [-].
    trunk_radius_m, trunk_top_m
        (n,) trunk cylinder radius (0: no trunk) and top height (the crown base) [m].
    wall_xy_m, wall_height_m, wall_building
        (m, 4) wall segments x0, y0, x1, y1 [m], (m,) heights [m], (m,) building index; the walls of
        building k are rows ``building_wall_start[k]:building_wall_start[k + 1]``.
    building_height_m, building_bbox_m, building_wall_start
        (q,) roof heights [m], (q, 4) xy bounds xmin, ymin, xmax, ymax [m], (q + 1,) wall offsets.
    grid_origin_m, cell_m, grid_shape
        Lower-left grid corner (x, y) [m], cell size (:data:`CELL_PER_CROWN_DIAMETER` × the mean crown
        diameter 2·mean((a + b)/2),
        within [:data:`MIN_CELL_M`, …] and at most :data:`MAX_CELLS_PER_AXIS` cells along an axis)
        and (nx, ny). Cell (ix, iy) has the flat index iy·nx + ix.
    z_top_m
        Height above which nothing is hit [m].
    cell_top_m
        (nx·ny,) height of the highest object listed in each cell [m] (−∞: empty): a ray whose height
        over its span in a cell exceeds it hits nothing there, and the cell's lists are skipped.
    cell_start, cell_items
        CSR lists of the objects whose padded bounding box overlaps each cell, by kind
        (:data:`CROWNS`, :data:`TRUNKS`, :data:`WALLS`, :data:`ROOFS`): the kind-k objects of cell c are
        ``cell_items[cell_start[k, c]:cell_start[k, c + 1]]`` (offsets (4, nx·ny + 1), one items array).
    """

    crown_centre_m: np.ndarray
    crown_axes_m: np.ndarray
    crown_tau: np.ndarray
    trunk_radius_m: np.ndarray
    trunk_top_m: np.ndarray
    wall_xy_m: np.ndarray
    wall_height_m: np.ndarray
    wall_building: np.ndarray
    building_height_m: np.ndarray
    building_bbox_m: np.ndarray
    building_wall_start: np.ndarray
    grid_origin_m: tuple[float, float]
    cell_m: float
    grid_shape: tuple[int, int]
    z_top_m: float
    cell_top_m: np.ndarray
    cell_start: np.ndarray
    cell_items: np.ndarray

    @classmethod
    def from_scene(
        cls,
        scene: Scene,
        cell_m: float | None = None,
        buildings: Buildings | None = None,
    ) -> RayGeometry:
        """Crowns and trunks of the scene's instances and the site's buildings (``buildings``: the
        :func:`site_buildings` of the scene's site, computed when not given; ``cell_m``: see
        :meth:`from_arrays`)."""
        lib = scene.static.library
        tau = crown_transmissivity(lib, scene.species, scene.z[:, 3])
        trunk_d = np.array([s.trunk_diameter_m for s in lib.species])[scene.species]
        centre, axes = scene.crowns()
        trunk_top = scene.z[:, 2] * lib.crown_base_ratio[scene.species]
        rings, heights = site_buildings(scene.static.site) if buildings is None else buildings
        return cls.from_arrays(centre, axes, tau, 0.5 * trunk_d * scene.scale[:, 0], trunk_top, rings,
                               heights, cell_m)  # fmt: skip

    @classmethod
    def from_arrays(
        cls,
        crown_centre_m: np.ndarray,
        crown_axes_m: np.ndarray,
        crown_tau: np.ndarray,
        trunk_radius_m: np.ndarray,
        trunk_top_m: np.ndarray,
        building_rings_m: list[list[np.ndarray]],
        building_height_m: list[float],
        cell_m: float | None = None,
    ) -> RayGeometry:
        """From raw arrays (see the attributes); ``building_rings_m[k]`` lists closed (p, 2) rings.

        ``cell_m`` overrides the grid cell size [m] (default: the mean crown diameter).
        """
        centre = np.ascontiguousarray(crown_centre_m, dtype=np.float64).reshape(-1, 3)
        axes = np.ascontiguousarray(crown_axes_m, dtype=np.float64).reshape(-1, 3)
        r_trunk = np.ascontiguousarray(trunk_radius_m, dtype=np.float64)
        walls = [np.column_stack([r[:-1], r[1:]]) for rings in building_rings_m for r in rings]
        counts = [sum(len(r) - 1 for r in rings) for rings in building_rings_m]
        wall_xy = np.ascontiguousarray(np.concatenate(walls) if walls else np.zeros((0, 4)), dtype=np.float64)
        wall_b = np.repeat(np.arange(len(counts)), counts).astype(np.int64)
        b_height = np.asarray(building_height_m, dtype=np.float64).reshape(-1)
        wall_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        xs, ys = np.minimum(wall_xy[:, 0], wall_xy[:, 2]), np.minimum(wall_xy[:, 1], wall_xy[:, 3])
        xe, ye = np.maximum(wall_xy[:, 0], wall_xy[:, 2]), np.maximum(wall_xy[:, 1], wall_xy[:, 3])
        b_bbox = np.array(
            [
                [xs[a:e].min(), ys[a:e].min(), xe[a:e].max(), ye[a:e].max()]
                for a, e in itertools.pairwise(wall_start)
            ]
        ).reshape(-1, 4)
        crown_bbox = np.column_stack([centre[:, :2] - axes[:, :2], centre[:, :2] + axes[:, :2]])
        trunk_top = np.ascontiguousarray(trunk_top_m, dtype=np.float64)
        has_trunk = (r_trunk > 0) & (trunk_top > 0)
        trunk_bbox = np.column_stack([centre[:, :2] - r_trunk[:, None], centre[:, :2] + r_trunk[:, None]])
        trunk_bbox[~has_trunk] = np.nan
        wall_bbox = np.column_stack([xs, ys, xe, ye])
        every = np.concatenate([crown_bbox, trunk_bbox[has_trunk], wall_bbox])
        if len(every):
            lo, hi = every[:, :2].min(axis=0) - PAD_M, every[:, 2:].max(axis=0) + PAD_M
        else:
            lo, hi = np.zeros(2), np.ones(2)
        if cell_m is None and len(axes):
            cell_m = CELL_PER_CROWN_DIAMETER * 2.0 * float(np.mean(axes[:, :2]))
        cell_m = DEFAULT_CELL_M if cell_m is None else cell_m
        cell = max(float(cell_m), MIN_CELL_M, float((hi - lo).max()) / MAX_CELLS_PER_AXIS)
        nx, ny = (int(v) for v in np.maximum(np.ceil((hi - lo) / cell), 1))
        z_top = max([0.0, *(centre[:, 2] + axes[:, 2]), *trunk_top, *b_height]) + PAD_M
        pad = PAD_M * np.array([-1.0, -1.0, 1.0, 1.0])
        grid = (lo, cell, nx, ny)
        lists = [
            _csr(crown_bbox + pad, grid),
            _csr(trunk_bbox + pad, grid),
            _csr(wall_bbox + pad, grid),
            _csr(b_bbox + pad, grid),
        ]
        cell_top = np.full(nx * ny, -np.inf)
        for (start, items), top in zip(
            lists, (centre[:, 2] + axes[:, 2], trunk_top, b_height[wall_b], b_height), strict=True
        ):
            cell_of = np.repeat(np.arange(nx * ny), np.diff(start))
            np.maximum.at(cell_top, cell_of, top[items] + PAD_M)
        shifts = np.cumsum([0] + [len(items) for _, items in lists[:-1]])
        return cls(
            centre,
            axes,
            np.ascontiguousarray(crown_tau, dtype=np.float64),
            r_trunk,
            trunk_top,
            wall_xy,
            np.ascontiguousarray(b_height[wall_b]),
            wall_b,
            b_height,
            np.ascontiguousarray(b_bbox, dtype=np.float64),
            wall_start,
            (float(lo[0]), float(lo[1])),
            cell,
            (nx, ny),
            float(z_top),
            cell_top,
            np.stack([start + shift for (start, _), shift in zip(lists, shifts, strict=True)]),
            np.ascontiguousarray(np.concatenate([items for _, items in lists]), dtype=np.int64),
        )


def _csr(bbox: np.ndarray, grid: tuple[np.ndarray, float, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """CSR (offsets, items) of the objects whose (k, 4) bounding boxes overlap each grid cell
    (rows of NaN: no object); within a cell the objects are in increasing order."""
    lo, cell, nx, ny = grid
    b = np.ascontiguousarray(bbox, dtype=np.float64).reshape(-1, 4)
    return _csr_kernel(b, float(lo[0]), float(lo[1]), float(cell), int(nx), int(ny))


@njit(cache=True)
def _csr_kernel(bbox, x0, y0, cell, nx, ny):  # pragma: no cover
    """:func:`_csr` in two passes: count the objects per cell, then fill the cells in object order."""
    n = bbox.shape[0]
    span = np.zeros((n, 4), dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for k in range(n):
        if np.isnan(bbox[k, 0]):
            span[k, 0], span[k, 2] = 0, -1
            continue
        span[k, 0] = min(max(int(np.floor((bbox[k, 0] - x0) / cell)), 0), nx - 1)
        span[k, 1] = min(max(int(np.floor((bbox[k, 1] - y0) / cell)), 0), ny - 1)
        span[k, 2] = min(max(int(np.floor((bbox[k, 2] - x0) / cell)), 0), nx - 1)
        span[k, 3] = min(max(int(np.floor((bbox[k, 3] - y0) / cell)), 0), ny - 1)
        for iy in range(span[k, 1], span[k, 3] + 1):
            for ix in range(span[k, 0], span[k, 2] + 1):
                counts[iy * nx + ix + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    items = np.empty(start[-1], dtype=np.int64)
    for k in range(n):
        for iy in range(span[k, 1], span[k, 3] + 1):
            for ix in range(span[k, 0], span[k, 2] + 1):
                c = iy * nx + ix
                items[fill[c]] = k
                fill[c] += 1
    return start, items


@njit(cache=True, fastmath=False)
def _cast_kernel(
    origins, dirs, crowns, trunks, walls, roofs, grid, lists, reach, first_hit, out
):  # pragma: no cover
    """The grid kernel (see the module docstring); argument tuples as packed by :func:`cast_rays`.

    ``origins`` is (r, 3) or (1, 3) (one origin for every ray). With ``first_hit`` the traversal stops
    at the first crown too (the transmittance is then not accumulated and is NaN). ``reach`` is empty
    or, for one origin, each ray's sector and the table of :func:`reach_table`, which caps the length of
    up-going rays.
    """
    centre, axes, tau = crowns
    r_trunk, trunk_top = trunks
    wall_xy, wall_h, wall_b = walls
    b_height, b_bbox, b_wall_start = roofs
    gx0, gy0, cell, nx, ny, z_top, cell_top = grid
    start, items = lists
    ray_sector, sector_start, reach_neg_slope, reach_m = reach
    out_cls, out_inst, out_trans, out_dist = out
    n, m, q = centre.shape[0], wall_xy.shape[0], b_height.shape[0]
    inv = 1.0 / axes
    # squared bounding-sphere radii, inflated so that the sphere test only rejects certain misses
    r2 = np.empty(n)
    for i in range(n):
        r2[i] = (1.0 + 1e-9) * max(axes[i, 0], axes[i, 1], axes[i, 2]) ** 2 + 1e-6
    marks = np.full((4, max(n, m, q)), -1, dtype=np.int64)
    gx1, gy1 = gx0 + nx * cell, gy0 + ny * cell
    shared = origins.shape[0] == 1
    for r in range(dirs.shape[0]):
        o = 0 if shared else r
        ray = (origins[o, 0], origins[o, 1], origins[o, 2], dirs[r, 0], dirs[r, 1], dirs[r, 2])
        ox, oy, oz, dx, dy, dz = ray
        bt, bc, bi = np.inf, SKY, -1
        if dz < 0.0:
            bt, bc = -oz / dz, GROUND
        # clip the ray to the box [gx0, gx1] × [gy0, gy1] × [0, z_top]
        t_in, t_out = slab(ox, dx, gx0, gx1, 0.0, bt)
        t_in, t_out = slab(oy, dy, gy0, gy1, t_in, t_out)
        t_in, t_out = slab(oz, dz, 0.0, z_top, t_in, t_out)
        h = np.sqrt(dx * dx + dy * dy) if ray_sector.shape[0] > 0 and dz > 0.0 else 0.0
        if h > 0.0:
            # the cells an up-going ray of slope dz/h can still hit lie within reach_m[k − 1]
            # k = first index in the sector with −need > −slope (binary search)
            a, k = sector_start[ray_sector[r]], sector_start[ray_sector[r] + 1]
            lo, neg_slope = a, -dz / h
            while lo < k:
                mid = (lo + k) // 2
                if reach_neg_slope[mid] <= neg_slope:
                    lo = mid + 1
                else:
                    k = mid
            t_out = min(t_out, reach_m[k - 1] / h) if k > a else -1.0
        prod, ct, ci = 1.0, np.inf, -1
        if t_in <= t_out:
            # 2-D DDA: cell (ix, iy), distances tx, ty of the next x / y boundaries, dtx, dty between them
            ix, iy, sx, sy, tx, ty, dtx, dty = dda_start(ox, oy, dx, dy, t_in, gx0, gy0, cell, nx, ny)
            t_enter = t_in
            while True:
                c = iy * nx + ix
                t_exit = min(tx, ty, t_out)
                # the cell's lists are skipped when the ray passes above everything in it
                if min(oz + t_enter * dz, oz + t_exit * dz) <= cell_top[c]:
                    for j in range(start[CROWNS, c], start[CROWNS, c + 1]):
                        i = items[j]
                        if marks[CROWNS, i] == r:
                            continue
                        marks[CROWNS, i] = r
                        ex, ey, ez = centre[i, 0] - ox, centre[i, 1] - oy, centre[i, 2] - oz
                        tc = ex * dx + ey * dy + ez * dz
                        if ex * ex + ey * ey + ez * ez - tc * tc > r2[i]:
                            continue
                        te = crown_entry(
                            ray, centre[i, 0], centre[i, 1], centre[i, 2], inv[i, 0], inv[i, 1], inv[i, 2]
                        )
                        if te < np.inf:
                            prod *= tau[i]
                            if te < ct or (te == ct and i < ci):
                                ct, ci = te, i
                    for j in range(start[TRUNKS, c], start[TRUNKS, c + 1]):
                        i = items[j]
                        if marks[TRUNKS, i] != r:
                            marks[TRUNKS, i] = r
                            te = trunk_entry(ray, centre[i, 0], centre[i, 1], r_trunk[i], trunk_top[i])
                            if better(te, VEGETATION, i, bt, bc, bi):
                                bt, bc, bi = te, VEGETATION, i
                    for j in range(start[WALLS, c], start[WALLS, c + 1]):
                        i = items[j]
                        if marks[WALLS, i] != r:
                            marks[WALLS, i] = r
                            te = wall_hit(
                                ray, wall_xy[i, 0], wall_xy[i, 1], wall_xy[i, 2], wall_xy[i, 3], wall_h[i]
                            )
                            if better(te, BUILDING, wall_b[i], bt, bc, bi):
                                bt, bc, bi = te, BUILDING, wall_b[i]
                    for j in range(start[ROOFS, c], start[ROOFS, c + 1]):
                        i = items[j]
                        if marks[ROOFS, i] != r:
                            marks[ROOFS, i] = r
                            te = roof_hit(
                                ray, b_height[i], b_bbox, i, wall_xy, b_wall_start[i], b_wall_start[i + 1]
                            )
                            if better(te, BUILDING, i, bt, bc, bi):
                                bt, bc, bi = te, BUILDING, i
                if (min(bt, ct) if first_hit else bt) <= t_exit or t_exit >= t_out:
                    break
                t_enter = t_exit
                if tx < ty:
                    ix, tx = ix + sx, tx + dtx
                else:
                    iy, ty = iy + sy, ty + dty
                if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                    break
        if ct < bt:
            bc, bi = VEGETATION, ci
        out_cls[r], out_inst[r] = bc, bi
        out_trans[r] = np.nan if first_hit else (prod if bt == np.inf else 0.0)
        out_dist[r] = min(bt, ct)


def _checked(origins_m: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C-contiguous float64 origins, (r, 3) or (1, 3) (one origin for every ray), and (r, 3) directions."""
    o = np.ascontiguousarray(origins_m, dtype=np.float64).reshape(-1, 3)
    d = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    if len(o) not in (1, len(d)):
        raise ValueError(f"origins {o.shape} and directions {d.shape} differ")
    return o, d


def cast_rays(
    geom: RayGeometry,
    origins_m: np.ndarray,
    directions: np.ndarray,
    first_hit: bool = False,
    reach: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    sectors: np.ndarray | None = None,
    distance_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First hit class (r,) uint8, instance (r,) int32 and transmittance (r,) float32 of r rays
    (origins [m], (r, 3) or one (3,) for all; unit directions), by the grid kernel (see the module
    docstring).

    ``first_hit=True`` stops each ray at its first hit, crowns included: class and instance are the
    same, and the transmittance, which needs every crown along the ray, is NaN (for segmentation-only
    views of any camera; the level eye-level camera is cast faster, with the same result, by
    :func:`~greenscapes.sim.column_cast.cast_columns`).

    For rays from one origin, ``reach`` (:func:`reach_table` of that origin) and ``sectors``
    (:func:`ray_sectors` of the directions) cut each up-going ray where nothing more can be hit;
    the result is the same, found sooner. ``distance_m``, an (r,) float64 array, receives the
    distance of each ray's first hit [m] (∞: sky).
    """
    o, d = _checked(origins_m, directions)
    if reach is None:
        sectors, reach = np.zeros(0, dtype=np.int64), (np.zeros(1, dtype=np.int64), np.zeros(0), np.zeros(0))
    else:
        if len(o) != 1 or sectors is None or len(sectors) != len(d):
            raise ValueError("a reach table needs one origin and the sector of every ray")
        sectors = np.ascontiguousarray(sectors, dtype=np.int64)
    return _run(geom, o, d, (sectors, *reach), first_hit, distance_m)


#: Azimuth sectors of the reach table of :func:`reach_table`: 64 and 256 cut the rays alike on the
#: benchmark scene (fisheyes 25.8 vs 25.6 ms); 64 builds the table faster (about 3 vs 5 ms for 8 views).
REACH_SECTORS = 64


@njit(cache=True, fastmath=False)
def _reach_kernel(ox, oy, oz, gx0, gy0, cell, nx, ny, cell_top, n_sec):  # pragma: no cover
    """Per azimuth sector, the non-empty cells that reach into it, sorted by the slope ``need`` that
    clears them (decreasing), with the running maximum of their far distances (see
    :func:`reach_table`). Returns CSR offsets (n_sec + 1,), −need and the running maxima."""
    width = 2.0 * np.pi / n_sec
    counts = np.zeros(n_sec + 1, dtype=np.int64)
    lo_sec = np.empty(nx * ny, dtype=np.int64)
    n_of = np.zeros(nx * ny, dtype=np.int64)
    need = np.empty(nx * ny)
    far = np.empty(nx * ny)
    for c in range(nx * ny):
        if cell_top[c] == -np.inf:
            continue
        x0, y0 = gx0 + (c % nx) * cell - ox, gy0 + (c // nx) * cell - oy
        x1, y1 = x0 + cell, y0 + cell
        s_min = np.hypot(max(x0, -x1, 0.0), max(y0, -y1, 0.0))
        far[c] = np.hypot(max(abs(x0), abs(x1)), max(abs(y0), abs(y1)))
        if s_min <= 0.0:
            need[c], lo_sec[c], n_of[c] = np.inf, 0, n_sec
        else:
            need[c] = (cell_top[c] - oz) / s_min
            # azimuths (clockwise from +y) of the corners, relative to the centre's, span < π
            mid = np.arctan2(0.5 * (x0 + x1), 0.5 * (y0 + y1))
            a0, a1 = np.inf, -np.inf
            for x, y in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
                da = (np.arctan2(x, y) - mid + np.pi) % (2.0 * np.pi) - np.pi
                a0, a1 = min(a0, da), max(a1, da)
            first = int(np.floor((mid + a0) / width))
            lo_sec[c], n_of[c] = first % n_sec, min(int(np.floor((mid + a1) / width)) - first + 1, n_sec)
        for k in range(n_of[c]):
            counts[(lo_sec[c] + k) % n_sec + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    neg = np.empty(start[-1])
    reach = np.empty(start[-1])
    for c in range(nx * ny):
        for k in range(n_of[c]):
            sec = (lo_sec[c] + k) % n_sec
            neg[fill[sec]], reach[fill[sec]] = -need[c], far[c]
            fill[sec] += 1
    for sec in range(n_sec):
        a, b = start[sec], start[sec + 1]
        order = np.argsort(neg[a:b], kind="mergesort")
        neg[a:b], reach[a:b] = neg[a:b][order], reach[a:b][order]
        for j in range(a + 1, b):
            reach[j] = max(reach[j], reach[j - 1])
    return start, neg, reach


def reach_table(geom: RayGeometry, origin_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How far an up-going ray from one origin can still hit something, by its azimuth and slope.

    Over cell c a ray of slope m = d_z/|d_xy| is at least at height z_o + m·s_min(c), s_min the
    horizontal distance from the origin to the cell, so it can only hit in the cells that satisfy
    m ≤ need(c) = (top(c) − z_o)/s_min(c) (∞ for the cell under the origin), and among those only in
    the cells whose azimuth interval, seen from the origin, overlaps the ray's azimuth sector (of
    :data:`REACH_SECTORS`). Per sector the cells are sorted by need, decreasing, with R_k the running
    maximum of their far distances s_max: a ray of slope m stops at the horizontal distance
    R_{k−1}, k = #{c in the sector : need(c) ≥ m} (it hits nothing if k = 0). Returns the sector
    offsets, −need (increasing within a sector) and R + :data:`PAD_M` [m].
    """
    g = geom
    ox, oy, oz = (float(v) for v in origin_m)
    (gx0, gy0), (nx, ny) = g.grid_origin_m, g.grid_shape
    start, neg, reach = _reach_kernel(ox, oy, oz, gx0, gy0, g.cell_m, nx, ny, g.cell_top_m, REACH_SECTORS)
    return start, neg, reach + PAD_M


def ray_sectors(directions: np.ndarray) -> np.ndarray:
    """(r,) azimuth sector (of :data:`REACH_SECTORS`) of each direction, azimuth clockwise from +y."""
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    az = np.mod(np.arctan2(d[:, 0], d[:, 1]), 2.0 * np.pi)
    return np.minimum((az / (2.0 * np.pi) * REACH_SECTORS).astype(np.int64), REACH_SECTORS - 1)


def _run(
    geom: RayGeometry,
    o: np.ndarray,
    d: np.ndarray,
    reach: tuple[np.ndarray, ...],
    first_hit: bool,
    distance_m: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Allocate the buffers and call the kernel with the geometry's arrays."""
    if distance_m is None:
        distance_m = np.empty(len(d))
    elif distance_m.shape != (len(d),) or distance_m.dtype != np.float64:
        raise ValueError(f"distance_m must be a float64 array of shape ({len(d)},)")
    out = (
        np.empty(len(d), dtype=np.uint8),
        np.empty(len(d), dtype=np.int32),
        np.empty(len(d), dtype=np.float32),
        distance_m,
    )
    g = geom
    _cast_kernel(
        o,
        d,
        (g.crown_centre_m, g.crown_axes_m, g.crown_tau),
        (g.trunk_radius_m, g.trunk_top_m),
        (g.wall_xy_m, g.wall_height_m, g.wall_building),
        (g.building_height_m, g.building_bbox_m, g.building_wall_start),
        (*g.grid_origin_m, g.cell_m, *g.grid_shape, g.z_top_m, g.cell_top_m),
        (g.cell_start, g.cell_items),
        reach,
        first_hit,
        out,
    )
    return out[:3]


def cast_rays_reference(
    geom: RayGeometry, origins_m: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """As :func:`cast_rays`, by a plain loop over every ray and every object (no grid); slow."""
    o, d = _checked(origins_m, directions)
    o = np.broadcast_to(o, d.shape)
    g = geom
    cls = np.empty(len(o), dtype=np.uint8)
    inst = np.empty(len(o), dtype=np.int32)
    trans = np.empty(len(o), dtype=np.float32)
    inv_axes = 1.0 / g.crown_axes_m
    for r in range(len(o)):
        ray = (*o[r].tolist(), *d[r].tolist())
        hits = [(-o[r, 2] / d[r, 2], GROUND, -1)] if d[r, 2] < 0.0 else []
        crowns = []
        for i in range(len(g.crown_tau)):
            c = g.crown_centre_m[i]
            te = crown_entry(ray, c[0], c[1], c[2], *inv_axes[i])
            if te < np.inf:
                crowns.append((te, VEGETATION, i))
            hits.append((trunk_entry(ray, c[0], c[1], g.trunk_radius_m[i], g.trunk_top_m[i]), VEGETATION, i))
        for j in range(len(g.wall_xy_m)):
            w = g.wall_xy_m[j]
            hits.append(
                (
                    wall_hit(ray, w[0], w[1], w[2], w[3], g.wall_height_m[j]),
                    BUILDING,
                    int(g.wall_building[j]),
                )
            )
        for j in range(len(g.building_height_m)):
            k0, k1 = g.building_wall_start[j], g.building_wall_start[j + 1]
            hits.append(
                (
                    roof_hit(ray, g.building_height_m[j], g.building_bbox_m, j, g.wall_xy_m, k0, k1),
                    BUILDING,
                    j,
                )
            )
        opaque = min(hits, default=(np.inf, SKY, -1))
        if opaque[0] == np.inf:
            opaque = (np.inf, SKY, -1)
        first = min(crowns, default=opaque)
        best = first if first[0] < opaque[0] else opaque
        cls[r], inst[r] = best[1], best[2]
        trans[r] = 0.0 if opaque[0] < np.inf else np.prod([g.crown_tau[h[2]] for h in crowns])
    return cls, inst, trans
