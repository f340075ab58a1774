"""Canopy (CDSM) and trunk-zone (TDSM) height rasters, as UMEP/SOLWEIG reads them.

Both are single-band float32 GeoTIFFs of height above ground [m] on the site's raster grid, in the
lot's UTM CRS (the grid and transform of ``masks.tif``, :func:`~greenscapes.export.rasters.
utm_geotransform`), 0 where there is no vegetation and no nodata value.

Crown i is the ellipsoid of :meth:`~greenscapes.scene.Scene.crowns`: centre (x_i, y_i, cz_i),
semi-axes (a_i, b_i, h_i), spanning z ∈ [c_i·ρ_i, c_i] with cz_i = c_i·ρ_i + h_i (ρ_i the species'
crown base ratio). At the centre (x, y) of a pixel, with q_i = 1 − ((x − x_i)/a_i)² − ((y − y_i)/b_i)²,

- CDSM(x, y) = max over the crowns with q_i > 0 of the crown top surface cz_i + h_i·√q_i, else 0;
- TDSM(x, y) = the crown base cz_i − h_i = c_i·ρ_i of the crown that gives that maximum, else 0
  (UMEP's trunk zone: the height under the crown through which radiation passes beneath it).

A crown narrower than a pixel may cover no pixel centre and then does not appear.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio

from greenscapes.export.rasters import utm_geotransform
from greenscapes.geo import Grid
from greenscapes.scene import Scene

#: File names of the two rasters in an export folder.
CDSM_FILE, TDSM_FILE = "cdsm.tif", "tdsm.tif"


def canopy_heights(scene: Scene, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) float32 CDSM and TDSM [m] of ``scene`` on the north-up ``grid`` (module docstring).

    Each crown touches only the pixels of its bounding box.
    """
    cdsm = np.zeros(grid.shape, dtype=np.float64)
    tdsm = np.zeros(grid.shape, dtype=np.float64)
    to_world = grid.pixel_to_world  # x = c + a·u, y = f + e·v (no rotation)
    rows, cols = grid.shape
    centres, axes = scene.crowns()
    corners = grid.world_to_pixel(
        np.concatenate([centres[:, :2] - axes[:, :2], centres[:, :2] + axes[:, :2]])
    ).reshape(2, -1, 2)
    lo_uv, hi_uv = np.minimum(corners[0], corners[1]), np.maximum(corners[0], corners[1])
    for (x0, y0, cz), (a, b, h), lo, hi in zip(centres, axes, lo_uv, hi_uv, strict=True):
        c0, r0 = max(int(np.floor(lo[0])), 0), max(int(np.floor(lo[1])), 0)
        c1, r1 = min(int(np.ceil(hi[0])), cols), min(int(np.ceil(hi[1])), rows)
        if c0 >= c1 or r0 >= r1:
            continue
        x = to_world.c + to_world.a * (np.arange(c0, c1) + 0.5)
        y = to_world.f + to_world.e * (np.arange(r0, r1) + 0.5)
        q = 1.0 - ((x[None, :] - x0) / a) ** 2 - ((y[:, None] - y0) / b) ** 2
        top = np.where(q > 0.0, cz + h * np.sqrt(np.maximum(q, 0.0)), 0.0)
        window = (slice(r0, r1), slice(c0, c1))
        higher = top > cdsm[window]
        cdsm[window] = np.where(higher, top, cdsm[window])
        tdsm[window] = np.where(higher, cz - h, tdsm[window])
    return cdsm.astype(np.float32), tdsm.astype(np.float32)


def write_height_geotiff(path: Path, heights_m: np.ndarray, scene: Scene, description: str) -> None:
    """One float32 band of heights [m] on the scene's masks grid, in the lot's UTM CRS, no nodata."""
    masks, frame = scene.static.masks, scene.static.site.frame
    rows, cols = heights_m.shape
    with rasterio.open(
        path, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="float32",
        crs=frame.crs, transform=utm_geotransform(masks, frame), compress="deflate",
    ) as dst:  # fmt: skip
        dst.write(heights_m.astype(np.float32), 1)
        dst.set_band_description(1, description)
        dst.update_tags(1, units="m")


def write_canopy_rasters(scene: Scene, out_dir: Path) -> tuple[Path, Path]:
    """Write :data:`CDSM_FILE` and :data:`TDSM_FILE` into ``out_dir``; returns their paths."""
    cdsm, tdsm = canopy_heights(scene, scene.static.masks.grid)
    paths = out_dir / CDSM_FILE, out_dir / TDSM_FILE
    write_height_geotiff(paths[0], cdsm, scene, "canopy height above ground (CDSM) [m]")
    write_height_geotiff(paths[1], tdsm, scene, "trunk zone height above ground (TDSM) [m]")
    return paths
