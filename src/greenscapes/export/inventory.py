"""Tree inventory: one row per plant, in the fields of i-Tree Eco's inventory import.

Columns (units in the names; the i-Tree Eco v6 field each one fills in brackets):

- ``tree_id`` [Tree ID]: 1 … n in scene order;
- ``species`` [Species], the scientific name; ``common_name``; ``class`` (large_tree, small_tree,
  shrub); ``source`` (``existing``: a mapped tree kept standing, ``design``: a new plant);
- ``x_m``, ``y_m``: position in the lot's UTM CRS (:attr:`~greenscapes.geo.LocalFrame.epsg`);
  ``lon_deg``, ``lat_deg`` [Longitude, Latitude]: WGS 84;
- ``total_height_m`` [Total Height] c; ``crown_base_height_m`` [Height to Crown Base] c·ρ, ρ the
  species' crown base ratio;
- ``crown_width_ns_m`` = 2·b [Crown Width N-S] and ``crown_width_ew_m`` = 2·a [Crown Width E-W]:
  a is the crown's east–west (x) semi-axis, b its north–south (y) one
  (:mod:`greenscapes.sim.raycast`: (x − cx)²/a² + (y − cy)²/b² …);
- ``dbh_cm`` [DBH]: DBH = k_j·D^β_j with D = a + b the mean crown diameter [m] and (k_j, β_j) the
  species' fit of ln DBH on ln D over the measured trees of the USDA Urban Tree Database TS3
  (McPherson, van Doorn & Peper 2016, doi:10.2737/RDS-2016-0005) with Baskerville's log-bias
  correction, ``plants/data/dbh_allometry.csv`` (built by ``scripts/build_dbh_table.py``); empty
  for shrubs (multi-stemmed, not in the database; i-Tree Eco records shrubs without a DBH);
- ``biomass_kg``: above-ground dry biomass (:func:`~greenscapes.sim.biomass.biomass_kg`).
"""

from __future__ import annotations

import csv
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

import numpy as np
import pandas as pd

from greenscapes.export.geojson import DESIGN_SOURCE, EXISTING_SOURCE
from greenscapes.plants.species import PLANT_CLASSES, SpeciesLibrary
from greenscapes.scene import Scene
from greenscapes.sim.biomass import biomass_kg

DBH_TABLE = Path(str(files("greenscapes") / "plants" / "data" / "dbh_allometry.csv"))
#: File name of the inventory in an export folder.
INVENTORY_FILE = "inventory.csv"
#: The inventory's columns, in order (module docstring).
COLUMNS: tuple[str, ...] = (
    "tree_id", "species", "common_name", "class", "source", "x_m", "y_m", "lon_deg", "lat_deg",
    "total_height_m", "crown_base_height_m", "crown_width_ns_m", "crown_width_ew_m", "dbh_cm",
    "biomass_kg",
)  # fmt: skip


@lru_cache(maxsize=2)
def dbh_coefficients(path: Path = DBH_TABLE) -> dict[str, tuple[float, float]]:
    """Species name → (k [cm], β) of DBH = k·D^β from the DBH table (``#`` lines are comments)."""
    with path.open(encoding="utf-8", newline="") as fh:
        rows = csv.DictReader(line for line in fh if not line.startswith("#"))
        return {r["name"]: (float(r["dbh_coef_cm"]), float(r["dbh_exponent"])) for r in rows}


def dbh_cm(library: SpeciesLibrary, species: np.ndarray, crown_diameter_m: np.ndarray) -> np.ndarray:
    """(n,) DBH [cm] = k_j·D^β_j of plants of the given species and mean crown diameters D [m];
    NaN for a species without coefficients (the shrubs)."""
    table = dbh_coefficients()
    coef = np.array([table.get(s.name, (np.nan, np.nan)) for s in library.species]).reshape(-1, 2)
    k, beta = coef[species, 0], coef[species, 1]
    return k * np.asarray(crown_diameter_m, dtype=float) ** beta


def inventory_table(scene: Scene) -> pd.DataFrame:
    """The scene's plants as the inventory's :data:`COLUMNS` (module docstring)."""
    lib, frame = scene.static.library, scene.static.site.frame
    z = scene.z
    centres, axes = scene.crowns()
    lonlat = frame.local_to_lonlat(scene.xy_m) if len(scene) else np.zeros((0, 2))
    species = [lib.species[int(j)] for j in scene.species]
    ox, oy = frame.origin_xy_m
    r = np.round  # the columns' decimals: 1 mm, 1e-8° (about 1 mm), 0.1 cm, 0.1 kg
    return pd.DataFrame(
        {
            "tree_id": np.arange(1, len(scene) + 1),
            "species": [s.name for s in species],
            "common_name": [s.common_name for s in species],
            "class": [PLANT_CLASSES[int(c)] for c in scene.cls],
            "source": np.where(scene.existing, EXISTING_SOURCE, DESIGN_SOURCE),
            "x_m": r(scene.xy_m[:, 0] + ox, 3),
            "y_m": r(scene.xy_m[:, 1] + oy, 3),
            "lon_deg": r(lonlat[:, 0], 8),
            "lat_deg": r(lonlat[:, 1], 8),
            "total_height_m": r(z[:, 2], 3),
            "crown_base_height_m": r(centres[:, 2] - axes[:, 2], 3),
            "crown_width_ns_m": r(2.0 * z[:, 1], 3),
            "crown_width_ew_m": r(2.0 * z[:, 0], 3),
            "dbh_cm": r(dbh_cm(lib, scene.species, z[:, 0] + z[:, 1]), 1),
            "biomass_kg": r(biomass_kg(scene), 1),
        },
        columns=list(COLUMNS),
    )


def inventory_csv(table: pd.DataFrame) -> str:
    """An inventory table as CSV text (a shrub's DBH is an empty field)."""
    return table.to_csv(index=False, lineterminator="\n")


def write_inventory_csv(scene: Scene, path: Path) -> None:
    """Write :func:`inventory_table` as UTF-8 CSV (:func:`inventory_csv`)."""
    path.write_text(inventory_csv(inventory_table(scene)), encoding="utf-8")
