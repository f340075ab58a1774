"""The district's merged outputs, rebuilt from the lot folders in lot order.

Every merged file is a function of the lot folders and the lots' rows only, taken in
:func:`~greenscapes.batch.lots.lot_sort_key` order, so a batch gives the same bytes whatever the
workers, their number or the order in which lots finished, and a resumed batch the same bytes as
an uninterrupted one. The one exception is the ``wall_s`` column of ``summary.csv``, a
measurement (a resumed lot keeps the time of the run that designed it).

- ``summary.csv``: one row per lot (:func:`summary_columns`);
- ``layout.geojson``: every lot's plants (its ``layout.geojson`` features, each with a ``lot_id``
  property), and the foreign member ``greenscapes_batch`` (the input file, its SHA-256, the lots),
  one feature a line (:func:`~greenscapes.export.geojson.feature_collection_text`);
- ``exports/inventory.csv`` and ``exports/plants.gpkg``: the tree inventory of the district
  (:func:`~greenscapes.export.inventory.inventory_table`'s columns after ``lot_id``; ``tree_id``
  numbered through the district; ``x_m``, ``y_m`` in the district's UTM CRS);
- ``exports/cdsm.tif``, ``exports/tdsm.tif`` and ``exports/scene.city.json``: the district's
  canopy and trunk-zone heights on 1 m pixels over its designed lots and crowns and its CityJSON
  (plants and designed lots), in the district's UTM CRS, from that inventory
  (:func:`write_district_exports`).

A lot placed in this run hands its features and its inventory table to the merge in memory
(:data:`~greenscapes.batch.task.OUTPUTS`); a lot finished before is read from its folder
(:func:`lot_outputs`), into the same values: JSON and the inventory's CSV (pandas reads
floats back exactly) give back the floats they were written from, so both give the same bytes.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

from greenscapes.geo import LocalFrame
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.geojson import load_json

if TYPE_CHECKING:
    import pandas as pd
    from shapely.geometry.base import BaseGeometry

#: Columns of summary.csv before the metrics.
_LEAD = ("lot_id", "name", "area_m2", "status", "reason", "seed", "style", *PLANT_CLASSES, "plants",
         "standing_trees", "infeasible")  # fmt: skip


def summary_columns(refine: bool) -> list[str]:
    """summary.csv's columns: the lot, its status and one-line reason, its seed and style, the plants
    per class, the standing trees, the plants the repair's validator rejects (0 by construction),
    then with ``refine`` every metric of :data:`~greenscapes.evaluate.METRIC_KEYS` prior and
    refined, both costs and their ratio (refined / prior), the raster resolution; without it the
    biomass of the placement; last the lot's wall time ``wall_s`` [s]."""
    if refine:
        from greenscapes.evaluate import METRIC_KEYS

        metrics = [f"{stage}_{key}" for stage in ("prior", "refined") for key in METRIC_KEYS]
        metrics += ["prior_cost", "refined_cost", "cost_ratio", "resolution_m"]
    else:
        metrics = ["prior_biomass_kg", "prior_biomass_t_per_ha"]
    return [*_LEAD, *metrics, "wall_s"]


def rows_csv(rows: list[dict[str, Any]], columns: list[str]) -> str:
    """``rows`` as CSV text with ``columns`` (None or a missing field: empty; floats to 6
    significant digits)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k)) for k in columns})
    return buffer.getvalue()


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    return f"{value:.6g}" if isinstance(value, float) else value


def lot_outputs(folder: Path) -> dict[str, Any]:
    """A finished placement lot's :data:`~greenscapes.batch.task.OUTPUTS` read from its folder:
    its ``layout.geojson`` features and its ``exports/inventory.csv`` table."""
    import pandas as pd

    from greenscapes.export.inventory import INVENTORY_FILE

    table = pd.read_csv(folder / "exports" / INVENTORY_FILE, keep_default_na=False, na_values=[""])
    return {"layout": load_json(folder / "layout.geojson")["features"], "inventory": table}


def merged_features(lots: list[tuple[str, list[dict[str, Any]]]]) -> list[dict[str, Any]]:
    """The lots' ``layout.geojson`` features, in the given order, each with its ``lot_id`` first."""
    return [f | {"properties": {"lot_id": lot_id, **f["properties"]}} for lot_id, features in lots
            for f in features]  # fmt: skip


def district_inventory(lots: list[tuple[str, pd.DataFrame]], frame: LocalFrame) -> pd.DataFrame:
    """The lots' inventory tables, in the given order, with ``lot_id`` first, ``tree_id`` numbered
    1 … N through the district and ``x_m``, ``y_m`` [m] in ``frame``'s UTM CRS (from each plant's
    lon/lat: lots of one district may lie in other zones than its centre)."""
    import pandas as pd

    tables = [table.assign(lot_id=lot_id) for lot_id, table in lots]
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=["lot_id"])
    table = table[["lot_id", *(c for c in table.columns if c != "lot_id")]]
    if len(table):
        xy = frame.lonlat_to_local(table["lon_deg"].to_numpy(float), table["lat_deg"].to_numpy(float))
        table["x_m"] = np.round(xy[:, 0] + frame.origin_xy_m[0], 3)
        table["y_m"] = np.round(xy[:, 1] + frame.origin_xy_m[1], 3)
        table["tree_id"] = np.arange(1, len(table) + 1)
    return table


def write_district_exports(
    inventory: pd.DataFrame,
    lots: list[tuple[str, str | None, BaseGeometry]],
    frame: LocalFrame,
    paths: tuple[Path, Path, Path],
) -> None:
    """Write the district's CDSM, TDSM (:func:`~greenscapes.export.canopy_rasters.
    write_district_rasters`, over the lots' UTM bounds) and CityJSON (:func:`~greenscapes.export.
    cityjson.district_cityjson_document`) of its inventory to ``paths``; the batch runs it on a
    worker, into staging paths.

    Parameters
    ----------
    inventory
        :func:`district_inventory`'s table (not empty).
    lots
        (OSM id, name, polygon in EPSG:4326) of each designed lot, in lot order.
    frame
        The district's frame: the files' CRS is its UTM zone.
    paths
        Where the CDSM, the TDSM and the CityJSON go.
    """
    from greenscapes.export.canopy_rasters import write_district_rasters
    from greenscapes.export.cityjson import write_district_cityjson
    from greenscapes.gc_pause import paused_gc
    from greenscapes.plants.species import load_library

    x0, y0, x1, y1 = shapely.total_bounds(frame.to_local(np.array([g for _, _, g in lots], dtype=object)))
    ox, oy = frame.origin_xy_m
    write_district_rasters(inventory, (x0 + ox, y0 + oy, x1 + ox, y1 + oy), frame.crs, (paths[0], paths[1]))
    with paused_gc():
        write_district_cityjson(inventory, lots, frame, load_library(), paths[2])
