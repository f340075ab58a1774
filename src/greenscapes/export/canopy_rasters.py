"""Canopy (CDSM) and trunk-zone (TDSM) height rasters, as UMEP/SOLWEIG reads them.

Both are single-band float32 GeoTIFFs of height above ground [m], deflate compressed, 0 where there
is no vegetation and no nodata value: a lot's on the site's raster grid, in the lot's UTM CRS (the
grid and transform of ``masks.tif``, :func:`~greenscapes.export.rasters.utm_geotransform`); a
district's (``greenscapes batch``, :func:`write_district_rasters`) on a grid of
:data:`DISTRICT_RESOLUTION_M` on the UTM metre lattice covering its lots and crowns, in the
district frame's UTM CRS.

Crown i is an ellipsoid with centre (x_i, y_i, cz_i) and semi-axes (a_i, b_i, h_i): for a scene
those of :meth:`~greenscapes.scene.Scene.crowns`, spanning z ∈ [c_i·ρ_i, c_i] with
cz_i = c_i·ρ_i + h_i (ρ_i the species' crown base ratio); for an inventory the same ellipsoid from
its columns (:func:`inventory_crowns`). At the centre (x, y) of a pixel, with
q_i = 1 − ((x − x_i)/a_i)² − ((y − y_i)/b_i)²,

- CDSM(x, y) = max over the crowns with q_i > 0 of the crown top surface cz_i + h_i·√q_i, else 0;
- TDSM(x, y) = the crown base cz_i − h_i = c_i·ρ_i of the crown that gives that maximum, else 0
  (UMEP's trunk zone: the height under the crown through which radiation passes beneath it).

A crown narrower than a pixel may cover no pixel centre and then does not appear.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rasterio
from affine import Affine
from numba import njit

from greenscapes.export.rasters import utm_geotransform
from greenscapes.geo import Grid
from greenscapes.scene import Scene

if TYPE_CHECKING:
    import pandas as pd

#: File names of the two rasters in an export folder.
CDSM_FILE, TDSM_FILE = "cdsm.tif", "tdsm.tif"
#: Band descriptions of the two rasters.
CDSM_DESCRIPTION = "canopy height above ground (CDSM) [m]"
TDSM_DESCRIPTION = "trunk zone height above ground (TDSM) [m]"
#: Pixel size of a district's rasters [m]: UMEP/SOLWEIG city-scale runs use 1–2 m.
DISTRICT_RESOLUTION_M = 1.0


def crown_height_rasters(
    centres_m: np.ndarray, axes_m: np.ndarray, grid: Grid
) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) float32 CDSM and TDSM [m] of ellipsoidal crowns on the north-up ``grid``
    (module docstring).

    Parameters
    ----------
    centres_m
        (n, 3) crown centres (x_i, y_i, cz_i) [m], x and y in the grid's world frame.
    axes_m
        (n, 3) semi-axes (a_i, b_i, h_i) [m]: east–west, north–south, vertical.
    grid
        The raster; pixel (col, row) is sampled at its centre ``grid.pixel_to_world`` · (col + ½,
        row + ½). Each crown touches only the pixels of its bounding box.
    """
    cdsm = np.zeros(grid.shape, dtype=np.float64)
    tdsm = np.zeros(grid.shape, dtype=np.float64)
    to_world = grid.pixel_to_world  # x = c + a·u, y = f + e·v (no rotation)
    rows, cols = grid.shape
    corners = grid.world_to_pixel(
        np.concatenate([centres_m[:, :2] - axes_m[:, :2], centres_m[:, :2] + axes_m[:, :2]])
    ).reshape(2, -1, 2)
    lo_uv, hi_uv = np.minimum(corners[0], corners[1]), np.maximum(corners[0], corners[1])
    lo_px = np.maximum(np.floor(lo_uv), 0).astype(np.int64)  # (n, 2) first col, row
    hi_px = np.minimum(np.ceil(hi_uv), [cols, rows]).astype(np.int64)  # (n, 2) past-the-end col, row
    pixel = np.array([to_world.c, to_world.a, to_world.f, to_world.e], dtype=np.float64)
    _splat_crowns(cdsm, tdsm, np.asarray(centres_m, np.float64), np.asarray(axes_m, np.float64),
                  lo_px, hi_px, pixel)  # fmt: skip
    return cdsm.astype(np.float32), tdsm.astype(np.float32)


@njit(cache=True, fastmath=False)
def _splat_crowns(
    cdsm: np.ndarray,
    tdsm: np.ndarray,
    centres: np.ndarray,
    axes: np.ndarray,
    lo_px: np.ndarray,
    hi_px: np.ndarray,
    pixel: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Crown by crown, in order, over the pixels of its box [lo_px, hi_px): where
    q = 1 − ((x − x_i)/a_i)² − ((y − y_i)/b_i)² > 0 at the pixel centre (x, y) = (p₀ + p₁·(col + ½),
    p₂ + p₃·(row + ½)) and cz_i + h_i·√q exceeds the CDSM, the CDSM takes it and the TDSM
    cz_i − h_i (a later crown replaces an earlier one only where it is strictly higher)."""
    for i in range(centres.shape[0]):
        x0, y0, cz = centres[i, 0], centres[i, 1], centres[i, 2]
        a, b, h = axes[i, 0], axes[i, 1], axes[i, 2]
        for r in range(lo_px[i, 1], hi_px[i, 1]):
            dy = ((pixel[2] + pixel[3] * (r + 0.5)) - y0) / b
            for c in range(lo_px[i, 0], hi_px[i, 0]):
                dx = ((pixel[0] + pixel[1] * (c + 0.5)) - x0) / a
                q = 1.0 - dx * dx - dy * dy
                if q > 0.0:
                    top = cz + h * np.sqrt(q)
                    if top > cdsm[r, c]:
                        cdsm[r, c] = top
                        tdsm[r, c] = cz - h


def canopy_heights(scene: Scene, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) float32 CDSM and TDSM [m] of ``scene``'s crowns (:meth:`~greenscapes.scene.
    Scene.crowns`, local metres) on the north-up ``grid`` (:func:`crown_height_rasters`)."""
    return crown_height_rasters(*scene.crowns(), grid)


def inventory_crowns(table: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) crown centres and (n, 3) semi-axes [m] of an inventory's plants
    (:func:`~greenscapes.export.inventory.inventory_table`'s columns), x and y in its UTM CRS.

    With t = ``total_height_m`` and β = ``crown_base_height_m`` (the crown spans z ∈ [β, t]),
    centre (``x_m``, ``y_m``, (t + β)/2) and semi-axes (a, b, h) = (``crown_width_ew_m``/2,
    ``crown_width_ns_m``/2, (t − β)/2). For a scene's inventory, t = c and β = c·ρ, so this is
    :func:`~greenscapes.plants.species.crown_ellipsoid`'s cz = c·ρ + h, h = c·(1 − ρ)/2 (to the
    inventory's rounding, 1 mm).
    """
    top = table["total_height_m"].to_numpy(float)
    base = table["crown_base_height_m"].to_numpy(float)
    centres = np.column_stack(
        [table["x_m"].to_numpy(float), table["y_m"].to_numpy(float), 0.5 * (top + base)]
    )
    axes = np.column_stack([0.5 * table["crown_width_ew_m"].to_numpy(float),
                            0.5 * table["crown_width_ns_m"].to_numpy(float), 0.5 * (top - base)])  # fmt: skip
    return centres, axes


def district_grid(bounds_m: tuple[float, float, float, float], resolution_m: float) -> Grid:
    """The north-up grid of pixel size r covering ``bounds_m`` (UTM metres), its edges on the
    multiples of r: (⌊x₀/r⌋·r, ⌊y₀/r⌋·r, ⌈x₁/r⌉·r, ⌈y₁/r⌉·r), so that it lies on the pixel lattice
    of other UTM rasters of that resolution (a city's DSM and DEM, which SOLWEIG reads with it)."""
    x0, y0, x1, y1 = bounds_m
    r = resolution_m
    snapped = (math.floor(x0 / r) * r, math.floor(y0 / r) * r, math.ceil(x1 / r) * r, math.ceil(y1 / r) * r)
    return Grid.covering(snapped, r)


def write_height_geotiff(
    path: Path, heights_m: np.ndarray, crs: str, transform: Affine, description: str
) -> None:
    """One float32 band of heights [m] in ``crs``, pixel → CRS ``transform``, deflate, no nodata."""
    rows, cols = heights_m.shape
    with rasterio.open(
        path, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="float32",
        crs=crs, transform=transform, compress="deflate",
    ) as dst:  # fmt: skip
        dst.write(heights_m.astype(np.float32), 1)
        dst.set_band_description(1, description)
        dst.update_tags(1, units="m")


def write_height_rasters(
    cdsm_m: np.ndarray, tdsm_m: np.ndarray, crs: str, transform: Affine, paths: tuple[Path, Path]
) -> None:
    """Write the CDSM and the TDSM to ``paths`` (:func:`write_height_geotiff`)."""
    write_height_geotiff(paths[0], cdsm_m, crs, transform, CDSM_DESCRIPTION)
    write_height_geotiff(paths[1], tdsm_m, crs, transform, TDSM_DESCRIPTION)


def write_canopy_rasters(scene: Scene, out_dir: Path) -> tuple[Path, Path]:
    """Write :data:`CDSM_FILE` and :data:`TDSM_FILE` of ``scene`` into ``out_dir`` on its masks grid,
    in the lot's UTM CRS; returns their paths."""
    masks, frame = scene.static.masks, scene.static.site.frame
    cdsm, tdsm = canopy_heights(scene, masks.grid)
    paths = out_dir / CDSM_FILE, out_dir / TDSM_FILE
    write_height_rasters(cdsm, tdsm, frame.crs, utm_geotransform(masks, frame), paths)
    return paths


def write_district_rasters(
    table: pd.DataFrame, lots_bounds_m: tuple[float, float, float, float], crs: str, paths: tuple[Path, Path]
) -> Grid:
    """Write the CDSM and the TDSM of an inventory's crowns (:func:`inventory_crowns`) to
    ``paths``, in ``crs`` (the inventory's UTM CRS), on the :func:`district_grid` of
    :data:`DISTRICT_RESOLUTION_M` over the lots' bounds ``lots_bounds_m`` (UTM metres) and every
    crown's (x_i ± a_i, y_i ± b_i): a crown over a lot's edge is not cut. Returns the grid
    (pixel → UTM: ``grid.pixel_to_world``)."""
    centres, axes = inventory_crowns(table)
    x0, y0, x1, y1 = lots_bounds_m
    lo = np.min(centres[:, :2] - axes[:, :2], axis=0, initial=np.inf)
    hi = np.max(centres[:, :2] + axes[:, :2], axis=0, initial=-np.inf)
    bounds = (min(x0, float(lo[0])), min(y0, float(lo[1])), max(x1, float(hi[0])), max(y1, float(hi[1])))
    grid = district_grid(bounds, DISTRICT_RESOLUTION_M)
    cdsm, tdsm = crown_height_rasters(centres, axes, grid)
    write_height_rasters(cdsm, tdsm, crs, grid.pixel_to_world, paths)
    return grid
