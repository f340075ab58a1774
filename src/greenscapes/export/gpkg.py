"""GeoPackage of the plants, in the lot's UTM CRS, written with GDAL through pyogrio.

Layers:

- ``plants``: one point per plant at (``x_m``, ``y_m``) with every column of the inventory
  (:func:`~greenscapes.export.inventory.inventory_table`);
- ``crowns``: the plan outline of each crown, the ellipse ((x − x_i)/a_i)² + ((y − y_i)/b_i)² = 1
  (a_i east–west, b_i north–south semi-axis) as a polygon of :data:`ELLIPSE_VERTICES` vertices,
  with ``tree_id``, ``species``, ``crown_width_ns_m`` and ``crown_width_ew_m``.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import pyogrio
import shapely
from pyogrio.raw import write

from greenscapes.export.inventory import inventory_table
from greenscapes.scene import Scene

#: File name of the GeoPackage in an export folder.
GPKG_FILE = "plants.gpkg"
#: Vertices of a crown ellipse polygon.
ELLIPSE_VERTICES = 32
_CROWN_COLUMNS = ("tree_id", "species", "crown_width_ns_m", "crown_width_ew_m")
#: The change date GDAL records in ``gpkg_contents`` (fixed, so equal scenes give equal files, as
#: every output of a run is deterministic).
CHANGE_DATE = "2000-01-01T00:00:00.000Z"
#: GDAL's options while a GeoPackage is written: the fixed change date, and SQLite not waiting for
#: the disk after each statement (the same bytes, three times faster; like every output, the file
#: is written into a staging place and renamed, so a crash leaves no half-written file in place).
_GDAL_OPTIONS = {"OGR_CURRENT_DATE": CHANGE_DATE, "OGR_SQLITE_SYNCHRONOUS": "OFF"}


@contextmanager
def _gdal_options() -> Iterator[None]:
    """:data:`_GDAL_OPTIONS` set within the block, the previous values restored after."""
    before = {name: pyogrio.get_gdal_config_option(name) for name in _GDAL_OPTIONS}
    pyogrio.set_gdal_config_options(_GDAL_OPTIONS)
    try:
        yield
    finally:
        pyogrio.set_gdal_config_options(before)


def crown_ellipses(xy_m: np.ndarray, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
    """(n,) shapely polygons: (x_i + a_i·cos θ_k, y_i + b_i·sin θ_k), θ_k = 2πk/:data:`ELLIPSE_VERTICES`
    (counter-clockwise), for (n, 2) centres and (n,) semi-axes in any one metric frame."""
    theta = np.linspace(0.0, 2.0 * np.pi, ELLIPSE_VERTICES + 1)
    theta[-1] = 0.0  # the ring closes exactly
    ring = np.stack(
        [xy_m[:, :1] + a_m[:, None] * np.cos(theta), xy_m[:, 1:2] + b_m[:, None] * np.sin(theta)], axis=-1
    )
    return shapely.polygons(ring)


def _write_layer(
    path: Path, layer: str, geometry_type: str, geometry: np.ndarray, table: pd.DataFrame, crs: str
) -> None:
    """One layer of ``table``'s columns and the shapely ``geometry`` (of ``geometry_type``)."""
    write(
        path, shapely.to_wkb(geometry), [table[c].to_numpy() for c in table.columns], list(table.columns),
        layer=layer, driver="GPKG", geometry_type=geometry_type, crs=crs, append=path.exists(),
    )  # fmt: skip


def write_gpkg(scene: Scene, path: Path) -> None:
    """Write the ``plants`` and ``crowns`` layers (module docstring) into the GeoPackage ``path``."""
    write_inventory_gpkg(inventory_table(scene), scene.static.site.frame.crs, path)


def write_inventory_gpkg(table: pd.DataFrame, crs: str, path: Path) -> None:
    """The layers of an inventory ``table`` (:func:`~greenscapes.export.inventory.inventory_table`'s
    columns, and any others, e.g. a district's ``lot_id``) whose ``x_m``, ``y_m`` are in ``crs``."""
    xy = table[["x_m", "y_m"]].to_numpy(dtype=float)
    ellipses = crown_ellipses(xy, 0.5 * table["crown_width_ew_m"].to_numpy(),
                              0.5 * table["crown_width_ns_m"].to_numpy())  # fmt: skip
    with _gdal_options():
        _write_layer(path, "plants", "Point", shapely.points(xy), table, crs)
        _write_layer(path, "crowns", "Polygon", ellipses, table[list(_CROWN_COLUMNS)], crs)
