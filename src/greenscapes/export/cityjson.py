"""CityJSON 2.0 of a scene (its plants, its lot and the site's buildings, in the lot's UTM CRS) or
of a district (its plants and lots, in the district frame's UTM CRS: ``greenscapes batch``).

- one ``SolitaryVegetationObject`` per plant (``plant-<tree_id>``, the inventory's id: 1 … N
  through a district) with the attributes ``species`` (scientific name), ``height`` c [m],
  ``crownDiameter`` a + b [m] (the mean crown diameter), ``trunkDiameter`` d_j·s_xy [m] (the
  species' trunk diameter times the plant's horizontal scale; absent for shrubs, which have no
  trunk), ``class`` and ``source``; its geometry is a ``GeometryInstance`` of its species'
  template, anchored at the plant's foot (x, y, 0) with the transformation matrix
  diag(s_xy, s_xy, s_z, 1) (row-major 4×4);
- one template per species used (``geometry-templates``, in library order), a ``MultiSurface`` of
  LoD 2 at the species' mean size (a_j, b_j, c_j) (every plant's z₀ is its species' mean vector
  μ_j, so its size is the template scaled by (s_xy, s_xy, s_z)): the crown ellipsoid of
  :func:`~greenscapes.plants.species.crown_ellipsoid` as an icosphere of
  :data:`CROWN_SUBDIVISIONS` subdivisions (80 triangles) scaled to its semi-axes (a_j, b_j, h_j)
  around (0, 0, cz_j), on a hexagonal trunk prism of diameter d_j from 0 to the crown base c_j·ρ_j;
- a scene's lot, or each designed lot of a district (``lot-<way-ID>``), as a ``LandUse`` with a
  LoD 1 ``MultiSurface`` at z = 0 (attributes ``name``, ``osm_id``);
- a scene's every ``building`` region with a height H (:func:`~greenscapes.sim.raycast.
  site_buildings`' rule: clipped to the site bounds, H > 0) as a ``Building`` with a LoD 1
  ``Solid`` (a ``MultiSolid`` when the clipped footprint has several parts): the footprint
  extruded from 0 to H (floor, roof and one wall per ring edge, faces oriented outwards),
  attribute ``measuredHeight`` = H. A district's document has no buildings.

A scene's plants take their sizes from the scene: c = z_c, a + b = z_a + z_b, (s_xy, s_z) its scale
multipliers. A district's take them from its inventory (:func:`~greenscapes.export.inventory.
inventory_table`'s columns): c = ``total_height_m``, a + b = (``crown_width_ew_m`` +
``crown_width_ns_m``)/2, and since a plant's (a, b, c) = (s_xy·a_j, s_xy·b_j, s_z·c_j),
s_xy = (a + b)/(a_j + b_j) and s_z = c/c_j (exact but for the inventory's 1 mm rounding).

Vertices are integers with ``transform``: coordinate = vertex × :data:`SCALE_M` + translate,
translate the frame's UTM origin rounded to metres; identical vertices are stored once. The
``referenceSystem`` is the OGC URL of the UTM EPSG code.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import shapely
import trimesh
from shapely.geometry.base import BaseGeometry

from greenscapes.export.inventory import inventory_table
from greenscapes.export.outdir import write_json
from greenscapes.geo import LocalFrame
from greenscapes.plants.species import Species, SpeciesLibrary, crown_ellipsoid
from greenscapes.scene import Scene
from greenscapes.site.site import Site

#: File name of the CityJSON in an export folder.
CITYJSON_FILE = "scene.city.json"
#: Vertex quantum [m] (``transform.scale``).
SCALE_M = 0.001
#: Icosphere subdivisions of a template crown (1: 42 vertices, 80 triangles).
CROWN_SUBDIVISIONS = 1
#: Sides of a template trunk prism.
TRUNK_SECTIONS = 6


def species_template(species: Species) -> trimesh.Trimesh:
    """The low-poly crown + trunk mesh of a species at its mean size (module docstring), local
    metres with the plant's foot at the origin, z up: the unit icosphere scaled by (a_j, b_j, h_j)
    and raised to cz_j, then the unit trunk prism scaled by (d_j/2, d_j/2, c_j·ρ_j) on the ground."""
    a, b, c = species.z_mean[:3]
    cz, half = crown_ellipsoid(c, species.crown_base_ratio)
    sphere, prism = _unit_parts()
    crown = sphere.vertices * (a, b, float(half)) + (0.0, 0.0, float(cz))
    base = float(cz - half)
    if species.trunk_diameter_m <= 0 or base <= 0:
        return trimesh.Trimesh(crown, sphere.faces, process=False)
    radius = species.trunk_diameter_m / 2.0
    trunk = prism.vertices * (radius, radius, base) + (0.0, 0.0, base / 2.0)
    faces = np.concatenate([sphere.faces, prism.faces + len(crown)])  # one mesh of both
    return trimesh.Trimesh(np.concatenate([crown, trunk]), faces, process=False)


@cache
def _unit_parts() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """The unit icosphere of :data:`CROWN_SUBDIVISIONS` and the prism of :data:`TRUNK_SECTIONS`
    sides, radius 1 and height 1 centred on the origin (built once: trimesh's subdivision took
    0.1 s for a district's 38 species)."""
    sphere = trimesh.creation.icosphere(subdivisions=CROWN_SUBDIVISIONS)
    prism = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=TRUNK_SECTIONS)
    return sphere, prism


class _Vertices:
    """The shared integer vertex list: each distinct quantised point once."""

    def __init__(self, translate: tuple[float, float, float]) -> None:
        self.translate = np.asarray(translate, dtype=float)
        self.rows: list[tuple[int, int, int]] = []
        self._index: dict[tuple[int, int, int], int] = {}

    def add(self, xyz: np.ndarray) -> list[int]:
        """Indices of the (k, 3) real coordinates [m], quantised to :data:`SCALE_M`."""
        quantised = np.rint((np.asarray(xyz, dtype=float).reshape(-1, 3) - self.translate) / SCALE_M)
        out = []
        for row in quantised.astype(np.int64).tolist():
            key = (row[0], row[1], row[2])
            if key not in self._index:
                self._index[key] = len(self.rows)
                self.rows.append(key)
            out.append(self._index[key])
        return out


def _rings(polygon: shapely.Polygon, z_m: float, offset_m: np.ndarray) -> list[np.ndarray]:
    """Exterior then interior rings of a local-frame polygon at height z, shifted by the (3,) offset
    (local → UTM), without the closing vertex, each (k, 3)."""
    rings = [polygon.exterior, *polygon.interiors]
    return [
        np.column_stack([np.asarray(r.coords)[:-1, :2], np.full(len(r.coords) - 1, z_m)]) + offset_m
        for r in rings
    ]


def _polygons(geom: Any) -> list[shapely.Polygon]:
    """The polygons of a geometry, exteriors counter-clockwise and holes clockwise."""
    parts = shapely.get_parts(shapely.orient_polygons(geom))
    return [p for p in parts if p.geom_type == "Polygon" and p.area > 0]


def _extrusion(
    polygon: shapely.Polygon, height_m: float, offset_m: np.ndarray, vertices: _Vertices
) -> list[Any]:
    """Solid boundaries (one shell) of a footprint polygon extruded from 0 to ``height_m``: roof
    (rings as given, normal up), floor (rings reversed, normal down), one wall quad per ring edge."""
    roof = _rings(polygon, height_m, offset_m)
    floor = [r * (1.0, 1.0, 0.0) for r in roof]
    shell: list[Any] = [[vertices.add(r) for r in roof], [vertices.add(r[::-1]) for r in floor]]
    for bottom, top in zip(floor, roof, strict=True):
        for i in range(len(top)):
            j = (i + 1) % len(top)
            shell.append([vertices.add(np.stack([bottom[i], bottom[j], top[j], top[i]]))])
    return [shell]


@dataclass(frozen=True)
class _PlantRecords:
    """What the document says of n plants (module docstring).

    Attributes
    ----------
    table
        The inventory's rows (``tree_id``, ``species``, ``class``, ``source``, ``x_m``, ``y_m`` in
        the UTM CRS of the document).
    species
        (n,) species indices into the library.
    height_m, crown_diameter_m
        (n,) total height c and mean crown diameter a + b [m].
    scale
        (n, 2) (s_xy, s_z): the size over the species' mean size.
    """

    table: pd.DataFrame
    species: np.ndarray
    height_m: np.ndarray
    crown_diameter_m: np.ndarray
    scale: np.ndarray


def _scene_plants(scene: Scene) -> _PlantRecords:
    """A scene's plants: their inventory rows and current sizes (module docstring)."""
    z = scene.z
    return _PlantRecords(inventory_table(scene), scene.species, z[:, 2], z[:, 0] + z[:, 1], scene.scale)


def _inventory_plants(table: pd.DataFrame, library: SpeciesLibrary) -> _PlantRecords:
    """An inventory's plants, species by scientific name, with c, a + b and (s_xy, s_z) of the
    module docstring.

    Raises
    ------
    InputError
        A species not in ``library``.
    """
    names = table["species"].tolist()
    index_of = {name: library.index(name) for name in set(names)}
    species = np.array([index_of[name] for name in names], dtype=np.int64)
    height = table["total_height_m"].to_numpy(float)
    diameter = 0.5 * (table["crown_width_ew_m"].to_numpy(float) + table["crown_width_ns_m"].to_numpy(float))
    mu = library.mu[species]
    scale = np.column_stack([diameter / (mu[:, 0] + mu[:, 1]), height / mu[:, 2]])
    return _PlantRecords(table, species, height, diameter, scale)


def _templates(library: SpeciesLibrary, species: np.ndarray) -> tuple[dict[int, int], dict[str, Any]]:
    """Species index → template index, and the ``geometry-templates`` of the species used."""
    used = sorted({int(j) for j in species})
    template_vertices: list[list[float]] = []
    templates = []
    for j in used:
        mesh = species_template(library.species[j])
        # plain arrays: tolist on trimesh's TrackedArray builds an array per element (0.15 s)
        faces = (np.asarray(mesh.faces) + len(template_vertices)).tolist()
        template_vertices.extend(np.round(np.asarray(mesh.vertices), 4).tolist())
        templates.append({"type": "MultiSurface", "lod": "2", "boundaries": [[f] for f in faces]})
    geometry_templates = {"templates": templates, "vertices-templates": template_vertices}
    return {j: t for t, j in enumerate(used)}, geometry_templates


def _plant_objects(
    plants: _PlantRecords, library: SpeciesLibrary, vertices: _Vertices
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One ``SolitaryVegetationObject`` per plant, and the ``geometry-templates`` they instance
    (module docstring)."""
    template_of, templates = _templates(library, plants.species)
    objects: dict[str, Any] = {}
    table = plants.table
    feet = vertices.add(np.column_stack([table["x_m"], table["y_m"], np.zeros(len(table))]))
    trunk_m = np.array([s.trunk_diameter_m for s in library.species])[plants.species]
    columns = zip(table["tree_id"].tolist(), table["species"].tolist(), table["class"].tolist(),
                  table["source"].tolist(), plants.species.tolist(), plants.scale.tolist(),
                  plants.height_m.tolist(), plants.crown_diameter_m.tolist(), trunk_m.tolist(), feet,
                  strict=True)  # fmt: skip
    for tree_id, name, cls, source, species, (s_xy, s_z), height, crown, trunk, foot in columns:
        attributes: dict[str, Any] = {"species": name, "height": round(height, 3), "crownDiameter":
                                      round(crown, 3), "class": cls, "source": source}  # fmt: skip
        if trunk > 0:
            attributes["trunkDiameter"] = round(trunk * s_xy, 3)
        objects[f"plant-{tree_id}"] = {
            "type": "SolitaryVegetationObject",
            "attributes": attributes,
            "geometry": [
                {
                    "type": "GeometryInstance",
                    "template": template_of[species],
                    "boundaries": [foot],
                    "transformationMatrix": [s_xy, 0.0, 0.0, 0.0, 0.0, s_xy, 0.0, 0.0, 0.0, 0.0, s_z, 0.0,
                                             0.0, 0.0, 0.0, 1.0],
                }
            ],
        }  # fmt: skip
    return objects, templates


def _land_use(
    lot: BaseGeometry, name: str | None, osm_id: str, offset_m: np.ndarray, vertices: _Vertices
) -> dict[str, Any]:
    """A lot (local-frame polygon(s), shifted by the (3,) ``offset_m`` to UTM) as a ``LandUse``."""
    surfaces = [[vertices.add(r) for r in _rings(p, 0.0, offset_m)] for p in _polygons(lot)]
    named = {"name": name} if name else {}
    return {
        "type": "LandUse",
        "attributes": {**named, "osm_id": osm_id},
        "geometry": [{"type": "MultiSurface", "lod": "1", "boundaries": surfaces}],
    }


def _site_objects(site: Site, offset_m: np.ndarray, vertices: _Vertices) -> dict[str, Any]:
    """The lot (``LandUse``) and the buildings with a height (``Building``) (module docstring)."""
    objects: dict[str, Any] = {"lot": _land_use(site.lot, site.lot_name, site.lot_id, offset_m, vertices)}
    box = shapely.box(*site.bounds_m)
    for k, region in enumerate(site.regions_of("building")):
        polygons = _polygons(shapely.intersection(region.footprint, box))
        if not region.height_m or region.height_m <= 0 or not polygons:
            continue
        solids = [_extrusion(p, region.height_m, offset_m, vertices) for p in polygons]
        geometry = ({"type": "Solid", "lod": "1", "boundaries": solids[0]} if len(solids) == 1
                    else {"type": "MultiSolid", "lod": "1", "boundaries": solids})  # fmt: skip
        objects[f"building-{k}"] = {
            "type": "Building",
            "attributes": {"measuredHeight": float(region.height_m), "osm_id": region.ref},
            "geometry": [geometry],
        }
    return objects


def _translate(frame: LocalFrame) -> tuple[float, float, float]:
    """``transform.translate``: the frame's UTM origin rounded to metres, z 0."""
    return (float(round(frame.origin_xy_m[0])), float(round(frame.origin_xy_m[1])), 0.0)


def _document(
    objects: dict[str, Any],
    templates: dict[str, Any],
    vertices: _Vertices,
    epsg: int,
    top_m: float,
    title: str,
) -> dict[str, Any]:
    """The CityJSON 2.0 document of ``objects`` on ``vertices``; its extent reaches up to the
    highest vertex or ``top_m`` (the tallest plant: templates are not in the vertices)."""
    coords = np.array(vertices.rows, dtype=float).reshape(-1, 3) * SCALE_M + vertices.translate
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    top = max(float(hi[2]), top_m)
    return {
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [SCALE_M] * 3, "translate": vertices.translate.tolist()},
        "metadata": {
            "referenceSystem": f"https://www.opengis.net/def/crs/EPSG/0/{epsg}",
            "geographicalExtent": [*lo[:2].tolist(), 0.0, *hi[:2].tolist(), round(top, 3)],
            "title": title,
        },
        "CityObjects": objects,
        "vertices": [list(v) for v in vertices.rows],
        "geometry-templates": templates,
    }


def cityjson_document(scene: Scene) -> dict[str, Any]:
    """The CityJSON 2.0 document of the scene (module docstring)."""
    site = scene.static.site
    frame = site.frame
    vertices = _Vertices(_translate(frame))
    objects, templates = _plant_objects(_scene_plants(scene), scene.static.library, vertices)
    objects.update(_site_objects(site, np.array((*frame.origin_xy_m, 0.0)), vertices))
    top = float(scene.z[:, 2].max(initial=0.0))
    return _document(
        objects, templates, vertices, frame.epsg, top, f"greenscapes layout on {site.lot_name or site.lot_id}"
    )


def district_cityjson_document(
    table: pd.DataFrame,
    lots: Sequence[tuple[str, str | None, BaseGeometry]],
    frame: LocalFrame,
    library: SpeciesLibrary,
) -> dict[str, Any]:
    """The CityJSON 2.0 document of a district (module docstring).

    Parameters
    ----------
    table
        The district's inventory (:func:`~greenscapes.batch.merge.district_inventory`: ``tree_id``
        unique through the district, ``x_m``, ``y_m`` in ``frame``'s UTM CRS).
    lots
        (OSM id, name, polygon in EPSG:4326) of each designed lot.
    frame
        The district's frame.
    library
        The species library the inventory's species names are looked up in.
    """
    vertices = _Vertices(_translate(frame))
    objects, templates = _plant_objects(_inventory_plants(table, library), library, vertices)
    offset = np.array((*frame.origin_xy_m, 0.0))
    for lot_id, name, geometry in lots:
        objects[f"lot-{lot_id.replace('/', '-')}"] = _land_use(
            frame.to_local(geometry), name, lot_id, offset, vertices
        )
    top = float(table["total_height_m"].max()) if len(table) else 0.0
    return _document(
        objects, templates, vertices, frame.epsg, top, f"greenscapes district of {len(lots)} lots"
    )


def write_cityjson(scene: Scene, path: Path) -> None:
    """Write :func:`cityjson_document` as UTF-8 JSON."""
    write_json(path, cityjson_document(scene))


def write_district_cityjson(
    table: pd.DataFrame,
    lots: Sequence[tuple[str, str | None, BaseGeometry]],
    frame: LocalFrame,
    library: SpeciesLibrary,
    path: Path,
) -> None:
    """Write :func:`district_cityjson_document` as UTF-8 JSON on one line (for central Helsinki's
    4,416 plants 1.8 MB written in 0.1 s by json's C encoder; indented, as a lot's, 4.2 MB in 0.4 s)."""
    text = json.dumps(district_cityjson_document(table, lots, frame, library), separators=(",", ":"),
                      ensure_ascii=False, allow_nan=False)  # fmt: skip
    path.write_text(text + "\n", encoding="utf-8")
