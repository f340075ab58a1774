"""Instances from what already grows: a site's mapped trees or a tree inventory file.

Inventory files: GeoJSON points (EPSG:4326) or CSV with ``lon`` / ``lat`` columns (also
``longitude`` / ``latitude``); optional columns or properties ``species`` (scientific or common
name), ``genus``, ``height`` / ``height_m`` [m] and ``crown_diameter`` / ``crown_diameter_m`` /
``diameter_crown`` [m]. OSM ``natural=tree`` nodes carry the same tags.

Species: the library species of that name, else the most frequent (largest π) species of that
genus, else none (drawn later from the class prior). Class: the species' class; without one, by
height (≥ 14 m large tree, ≥ 4 m small tree, else shrub — the library's class boundaries) and
large tree when nothing is known. Crown radius: half the crown diameter, else the species' (or
class's) mean radius scaled by height / mean height when the height is known.

The trees standing on a lot (:func:`standing_trees`): its ``natural=tree`` nodes, and along each
``natural=tree_row`` way inside the lot one tree every :data:`TREE_ROW_SPACING_M` where no mapped
node stands within :data:`ROW_NODE_TOLERANCE_M` (rows are often mapped as a line only).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from greenscapes.errors import InputError
from greenscapes.plants.species import PLANT_CLASSES, SpeciesLibrary
from greenscapes.site.classes import TREE_ROW, parse_length_m
from greenscapes.site.geojson import read_geojson
from greenscapes.site.site import ExistingTree, Site

LARGE_TREE_MIN_HEIGHT_M = 14.0
SMALL_TREE_MIN_HEIGHT_M = 4.0
#: Spacing [m] of the trees of a tree row mapped as a line: 8 m, the middle of the 6–10 m in-row
#: spacing of avenue plantings (FLL street-tree guidance), about one mature crown diameter.
TREE_ROW_SPACING_M = 8.0
#: A row tree is taken as already mapped when a ``natural=tree`` node stands this close [m].
ROW_NODE_TOLERANCE_M = 3.0


@dataclass(frozen=True)
class ExistingInstances:
    """Trees as arrays: positions [m], crown radii [m], classes, species (−1: unknown)."""

    xy_m: np.ndarray
    radius_m: np.ndarray
    cls: np.ndarray
    species: np.ndarray
    source: str

    def __len__(self) -> int:
        return len(self.cls)

    def subset(self, index: np.ndarray | list[int]) -> ExistingInstances:
        """The trees selected by an index or boolean array."""
        i = np.asarray(index, dtype=np.int64) if not isinstance(index, np.ndarray) else index
        return ExistingInstances(self.xy_m[i], self.radius_m[i], self.cls[i], self.species[i], self.source)


def _species_index(lib: SpeciesLibrary, species: str | None, genus: str | None) -> int:
    if species:
        try:
            return lib.index(species)
        except InputError:
            genus = genus or species.split()[0]
    if genus:
        members = [j for j, s in enumerate(lib.species) if s.name.split()[0].casefold() == genus.casefold()]
        if members:
            return max(members, key=lambda j: lib.weight[j])
    return -1


def _class_of(lib: SpeciesLibrary, j: int, height_m: float | None) -> int:
    if j >= 0:
        return int(lib.class_index[j])
    if height_m is None or height_m >= LARGE_TREE_MIN_HEIGHT_M:
        return PLANT_CLASSES.index("large_tree")
    return PLANT_CLASSES.index("small_tree" if height_m >= SMALL_TREE_MIN_HEIGHT_M else "shrub")


def _radius_m(lib: SpeciesLibrary, j: int, cls: int, height_m: float | None, crown_m: float | None) -> float:
    if crown_m is not None:
        return crown_m / 2.0
    members = [j] if j >= 0 else list(lib.of_class(PLANT_CLASSES[cls]))
    a, b, c = lib.mu[members, :3].mean(axis=0)
    return 0.5 * (a + b) * (height_m / c if height_m else 1.0)


def instances_from_trees(trees: list[ExistingTree], lib: SpeciesLibrary, source: str) -> ExistingInstances:
    """Arrays from tree records (see the module docstring for the rules)."""
    sp = np.array([_species_index(lib, t.species, t.genus) for t in trees], dtype=np.int64)
    cls = np.array([_class_of(lib, j, t.height_m) for j, t in zip(sp, trees, strict=True)], dtype=np.int64)
    radius = np.array([_radius_m(lib, int(j), int(c), t.height_m, t.crown_diameter_m)
                       for j, c, t in zip(sp, cls, trees, strict=True)])  # fmt: skip
    xy = np.array([[t.x_m, t.y_m] for t in trees], dtype=float).reshape(-1, 2)
    return ExistingInstances(xy, radius.reshape(-1), cls, sp, source)


def _record(ref: str, x: float, y: float, row: dict[str, str]) -> ExistingTree:
    def first(*keys: str) -> str | None:
        return next((row[k] for k in keys if row.get(k)), None)

    return ExistingTree(
        ref=ref, x_m=x, y_m=y, species=first("species", "species:en"), genus=first("genus"),
        height_m=parse_length_m(first("height_m", "height")),
        crown_diameter_m=parse_length_m(first("crown_diameter_m", "crown_diameter", "diameter_crown")),
    )  # fmt: skip


def read_inventory(path: Path, site: Site) -> list[ExistingTree]:
    """Tree records of an inventory file (GeoJSON points or CSV with lon / lat), in the site frame.

    Raises
    ------
    InputError
        Unreadable file, no lon / lat columns, non-numeric coordinates, or no trees.
    """
    if not path.exists():
        raise InputError(f"{path}: no such file (given as --prior)")
    rows: list[tuple[str, float, float, dict[str, str]]] = []
    if path.suffix.lower() == ".csv":
        try:
            with path.open(encoding="utf-8-sig", newline="") as fh:
                table = list(csv.DictReader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise InputError(f"{path}: cannot read the CSV ({exc})") from None
        for i, row in enumerate(table):
            lon, lat = row.get("lon") or row.get("longitude"), row.get("lat") or row.get("latitude")
            try:
                rows.append((f"row/{i + 2}", float(lon), float(lat), row))  # type: ignore[arg-type]
            except (TypeError, ValueError):
                raise InputError(f"{path}: row {i + 2}: expected numeric lon and lat columns") from None
    else:
        for f in read_geojson(path).features:
            if f.kind == "point":
                rows.append((f.ref, float(f.geometry.x), float(f.geometry.y), dict(f.tags)))
    if not rows:
        raise InputError(f"{path}: no trees (GeoJSON points, or CSV rows with lon and lat)")
    xy = site.frame.lonlat_to_local(np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))
    return [_record(ref, float(x), float(y), row) for (ref, _, _, row), (x, y) in zip(rows, xy, strict=True)]


def _row_trees(site: Site, mapped: list[ExistingTree]) -> list[ExistingTree]:
    """Trees every :data:`TREE_ROW_SPACING_M` along the lot's tree rows, where none is mapped."""
    nodes = shapely.points(np.array([[t.x_m, t.y_m] for t in mapped], dtype=float).reshape(-1, 2))
    out: list[ExistingTree] = []
    for row in site.regions_of(TREE_ROW):
        line = shapely.intersection(row.geometry, site.lot)
        for k, part in enumerate(getattr(line, "geoms", [line])):
            if part.geom_type != "LineString" or part.length <= 0:
                continue
            n = max(1, round(part.length / TREE_ROW_SPACING_M))
            at = shapely.line_interpolate_point(part, (np.arange(n) + 0.5) * part.length / n)
            for i, p in enumerate(at):
                if len(nodes) and float(shapely.distance(p, nodes).min()) <= ROW_NODE_TOLERANCE_M:
                    continue
                out.append(ExistingTree(f"{row.ref}#{k}.{i}", p.x, p.y, None, None, None, None))
    return out


def standing_trees(site: Site, lib: SpeciesLibrary) -> ExistingInstances:
    """The trees standing on the lot: its mapped tree nodes and the trees of its tree rows
    (module docstring), in the site frame, ``source`` ``"existing:osm"``."""
    mapped = [t for t in site.trees if site.lot.covers(shapely.Point(t.x_m, t.y_m))]
    return instances_from_trees(mapped + _row_trees(site, mapped), lib, "existing:osm")


def inventory_trees(path: Path, site: Site, lib: SpeciesLibrary) -> ExistingInstances:
    """The trees of an inventory file that stand on the lot, ``source`` ``"inventory:NAME"``."""
    inside = [t for t in read_inventory(path, site) if site.lot.covers(shapely.Point(t.x_m, t.y_m))]
    return instances_from_trees(inside, lib, f"inventory:{path.name}")
