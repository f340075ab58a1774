"""CityJSON 2.0 of a scene: its plants, its lot and the site's buildings, in the lot's UTM CRS.

- one ``SolitaryVegetationObject`` per plant (``plant-<tree_id>``, the inventory's id) with the
  attributes ``species`` (scientific name), ``height`` c [m], ``crownDiameter`` a + b [m] (the mean
  crown diameter), ``trunkDiameter`` d_j·s_xy [m] (the species' trunk diameter times the plant's
  horizontal scale; absent for shrubs, which have no trunk), ``class`` and ``source``; its geometry
  is a ``GeometryInstance`` of its species' template, anchored at the plant's foot (x, y, 0) with
  the transformation matrix diag(s_xy, s_xy, s_z, 1) (row-major 4×4);
- one template per species used (``geometry-templates``), a ``MultiSurface`` of LoD 2 at the
  species' mean size (a_j, b_j, c_j) (every plant's z₀ is its species' mean vector μ_j, so its size
  is the template scaled by (s_xy, s_xy, s_z)): the crown ellipsoid of
  :func:`~greenscapes.plants.species.crown_ellipsoid` as an icosphere of
  :data:`CROWN_SUBDIVISIONS` subdivisions (80 triangles) scaled to its semi-axes (a_j, b_j, h_j)
  around (0, 0, cz_j), on a hexagonal trunk prism of diameter d_j from 0 to the crown base c_j·ρ_j;
- the lot as a ``LandUse`` with a LoD 1 ``MultiSurface`` at z = 0 (attributes ``name``, ``osm_id``);
- every ``building`` region with a height H (:func:`~greenscapes.sim.raycast.site_buildings`'
  rule: clipped to the site bounds, H > 0) as a ``Building`` with a LoD 1 ``Solid`` (a
  ``MultiSolid`` when the clipped footprint has several parts): the footprint extruded from 0 to H
  (floor, roof and one wall per ring edge, faces oriented outwards), attribute ``measuredHeight`` = H.

Vertices are integers with ``transform``: coordinate = vertex × :data:`SCALE_M` + translate,
translate the lot's UTM origin rounded to metres; identical vertices are stored once. The
``referenceSystem`` is the OGC URL of the UTM EPSG code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np
import shapely
import trimesh

from greenscapes.export.inventory import inventory_table
from greenscapes.export.outdir import write_json
from greenscapes.plants.species import Species, crown_ellipsoid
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
    metres with the plant's foot at the origin, z up."""
    a, b, c = species.z_mean[:3]
    cz, half = crown_ellipsoid(c, species.crown_base_ratio)
    crown = trimesh.creation.icosphere(subdivisions=CROWN_SUBDIVISIONS)
    crown.apply_scale((a, b, float(half)))
    crown.apply_translation((0.0, 0.0, float(cz)))
    base = float(cz - half)
    if species.trunk_diameter_m <= 0 or base <= 0:
        return crown
    radius = species.trunk_diameter_m / 2.0
    trunk = trimesh.creation.cylinder(radius=radius, height=base, sections=TRUNK_SECTIONS)
    trunk.apply_translation((0.0, 0.0, base / 2.0))
    return cast(trimesh.Trimesh, trimesh.util.concatenate([crown, trunk]))  # one mesh of both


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


def _templates(scene: Scene) -> tuple[dict[int, int], dict[str, Any]]:
    """Species index → template index, and the ``geometry-templates`` of the species used."""
    lib = scene.static.library
    used = sorted({int(j) for j in scene.species})
    template_vertices: list[list[float]] = []
    templates = []
    for j in used:
        mesh = species_template(lib.species[j])
        faces = (mesh.faces + len(template_vertices)).tolist()
        template_vertices.extend(np.round(mesh.vertices, 4).tolist())
        templates.append({"type": "MultiSurface", "lod": "2", "boundaries": [[f] for f in faces]})
    geometry_templates = {"templates": templates, "vertices-templates": template_vertices}
    return {j: t for t, j in enumerate(used)}, geometry_templates


def _plant_objects(scene: Scene, template_of: dict[int, int], vertices: _Vertices) -> dict[str, Any]:
    """One ``SolitaryVegetationObject`` per plant (module docstring)."""
    lib, z = scene.static.library, scene.z
    objects: dict[str, Any] = {}
    for k, row in enumerate(inventory_table(scene).to_dict("records")):
        s_xy, s_z = (float(v) for v in scene.scale[k])
        species = lib.species[int(scene.species[k])]
        attributes: dict[str, Any] = {
            "species": row["species"],
            "height": round(float(z[k, 2]), 3),
            "crownDiameter": round(float(z[k, 0] + z[k, 1]), 3),
            "class": row["class"],
            "source": row["source"],
        }
        if species.trunk_diameter_m > 0:
            attributes["trunkDiameter"] = round(species.trunk_diameter_m * s_xy, 3)
        objects[f"plant-{row['tree_id']}"] = {
            "type": "SolitaryVegetationObject",
            "attributes": attributes,
            "geometry": [
                {
                    "type": "GeometryInstance",
                    "template": template_of[int(scene.species[k])],
                    "boundaries": vertices.add(np.array([[row["x_m"], row["y_m"], 0.0]])),
                    "transformationMatrix": [s_xy, 0.0, 0.0, 0.0, 0.0, s_xy, 0.0, 0.0, 0.0, 0.0, s_z, 0.0,
                                             0.0, 0.0, 0.0, 1.0],
                }
            ],
        }  # fmt: skip
    return objects


def _site_objects(site: Site, offset_m: np.ndarray, vertices: _Vertices) -> dict[str, Any]:
    """The lot (``LandUse``) and the buildings with a height (``Building``) (module docstring)."""
    lot_surfaces = [[vertices.add(r) for r in _rings(p, 0.0, offset_m)] for p in _polygons(site.lot)]
    named = {"name": site.lot_name} if site.lot_name else {}
    objects: dict[str, Any] = {
        "lot": {
            "type": "LandUse",
            "attributes": {**named, "osm_id": site.lot_id},
            "geometry": [{"type": "MultiSurface", "lod": "1", "boundaries": lot_surfaces}],
        }
    }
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


def cityjson_document(scene: Scene) -> dict[str, Any]:
    """The CityJSON 2.0 document of the scene (module docstring)."""
    site = scene.static.site
    frame = site.frame
    origin = (float(round(frame.origin_xy_m[0])), float(round(frame.origin_xy_m[1])), 0.0)
    vertices = _Vertices(origin)
    template_of, templates = _templates(scene)
    objects = _plant_objects(scene, template_of, vertices)
    objects.update(_site_objects(site, np.array((*frame.origin_xy_m, 0.0)), vertices))
    coords = np.array(vertices.rows, dtype=float).reshape(-1, 3) * SCALE_M + vertices.translate
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    top = max(float(hi[2]), float(scene.z[:, 2].max(initial=0.0)))
    return {
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [SCALE_M] * 3, "translate": list(origin)},
        "metadata": {
            "referenceSystem": f"https://www.opengis.net/def/crs/EPSG/0/{frame.epsg}",
            "geographicalExtent": [*lo[:2].tolist(), 0.0, *hi[:2].tolist(), round(top, 3)],
            "title": f"greenscapes layout on {site.lot_name or site.lot_id}",
        },
        "CityObjects": objects,
        "vertices": [list(v) for v in vertices.rows],
        "geometry-templates": templates,
    }


def write_cityjson(scene: Scene, path: Path) -> None:
    """Write :func:`cityjson_document` as UTF-8 JSON."""
    write_json(path, cityjson_document(scene))
