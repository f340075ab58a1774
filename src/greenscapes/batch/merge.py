"""The district's merged outputs, rebuilt from the lot folders in lot order.

Every merged file is a function of the lot folders and the lots' rows only, taken in
:func:`~greenscapes.batch.lots.lot_sort_key` order, so a batch gives the same bytes whatever the
workers, their number or the order in which lots finished, and a resumed batch the same bytes as
an uninterrupted one. The one exception is the ``wall_s`` column of ``summary.csv``, a
measurement (a resumed lot keeps the time of the run that designed it).

- ``summary.csv``: one row per lot (:func:`summary_columns`);
- ``layout.geojson``: every lot's plants (its ``layout.geojson`` features, each with a ``lot_id``
  property), and the foreign member ``greenscapes_batch`` (the input file, its SHA-256, the lots);
- ``exports/inventory.csv`` and ``exports/plants.gpkg``: the tree inventory of the district
  (:func:`~greenscapes.export.inventory.inventory_table`'s columns after ``lot_id``; ``tree_id``
  numbered through the district; ``x_m``, ``y_m`` in the district's UTM CRS).
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from greenscapes.evaluate import METRIC_KEYS
from greenscapes.export.inventory import INVENTORY_FILE
from greenscapes.geo import LocalFrame
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.geojson import load_json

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


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder and one rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else data)
    os.replace(tmp, path)


def merged_layout(lot_dirs: list[tuple[str, Path]], members: dict[str, Any]) -> dict[str, Any]:
    """The district's FeatureCollection of the lots' ``layout.geojson`` files, in the given order,
    each feature with its ``lot_id`` first; ``members`` as the ``greenscapes_batch`` member."""
    features = []
    for lot_id, folder in lot_dirs:
        for f in load_json(folder / "layout.geojson")["features"]:
            features.append(f | {"properties": {"lot_id": lot_id, **f["properties"]}})
    return {"type": "FeatureCollection", "greenscapes_batch": members, "features": features}


def district_inventory(lot_dirs: list[tuple[str, Path]], frame: LocalFrame) -> pd.DataFrame:
    """The lots' ``exports/inventory.csv`` tables, in the given order, with ``lot_id`` first,
    ``tree_id`` numbered 1 … N through the district and ``x_m``, ``y_m`` [m] in ``frame``'s UTM CRS
    (from each plant's lon/lat: lots of one district may lie in other zones than its centre)."""
    tables = []
    for lot_id, folder in lot_dirs:
        table = pd.read_csv(folder / "exports" / INVENTORY_FILE, keep_default_na=False, na_values=[""])
        table.insert(0, "lot_id", lot_id)
        tables.append(table)
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=["lot_id"])
    if len(table):
        xy = frame.lonlat_to_local(table["lon_deg"].to_numpy(float), table["lat_deg"].to_numpy(float))
        table["x_m"] = np.round(xy[:, 0] + frame.origin_xy_m[0], 3)
        table["y_m"] = np.round(xy[:, 1] + frame.origin_xy_m[1], 3)
        table["tree_id"] = np.arange(1, len(table) + 1)
    return table
