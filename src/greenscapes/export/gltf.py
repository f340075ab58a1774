"""``scene.glb``: the planted scene with its site context as binary glTF 2.0.

Frame
-----
glTF is Y-up and in metres. A local point (x east, y north, z up) [m] is written as glTF
(x, z, −y), i.e. glTF +X = east, +Y = up, +Z = south; this is a rotation (−90° about x), so
triangle windings and outward normals are preserved. The origin is the site's local origin (the
lot centroid); its UTM coordinates and CRS are recorded in ``scenes[0].extras`` (what trimesh
writes from ``trimesh.Scene.metadata``): ``crs``, ``origin_utm_m``, ``up_axis``, ``units``,
``axes`` (local → glTF mapping), ``lot_id``, ``lot_name``, ``generator``.

Contents
--------
- Vegetation: one mesh per species in use, :func:`~greenscapes.plants.meshes.tree_mesh` of the
  species' mean form, shared by one node per instance (glTF instancing). Node ``plant_{i}_{slug}``
  carries instance i's transform: translation (x, 0, −y) and scale (s_xy, s_z, s_xy).
- Ground: one flat mesh per class, the union of the class's footprints within the site bounds —
  ``context`` (the whole bounds), ``grass`` (with the lot), then wood_scrub, pitch, parking, plaza,
  water, road, path — lifted by :data:`GROUND_STEP_M` × the class's painting rank in
  :data:`~greenscapes.site.classes.REGION_CLASSES` (0 to 24 mm) so that a later class covers an
  earlier one without z-fighting, as in the class raster.
- Buildings: one mesh per building with a positive ``height_m`` (``building_{k}``, k its index in
  ``site.regions_of("building")``), its footprint extruded from z = 0 to that height (roof and
  walls, no floor); mesh extras hold ``ref`` and ``height_m``.

Colours are per-vertex (COLOR_0, sRGB RGBA8) — the trees' face colours (a vertex of a tree mesh
belongs to faces of one colour only) and :data:`~greenscapes.site.raster.PALETTE_RGB` for the
context. Every primitive uses one material, non-metallic, rough and double-sided (leaf cards are
single quads), so that colour = COLOR_0. No normals are written: glTF viewers then compute flat
normals, as the spec requires.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely
import trimesh
from shapely.geometry.base import BaseGeometry

from greenscapes.plants.meshes import tree_mesh
from greenscapes.scene import Scene
from greenscapes.site.classes import REGION_CLASSES
from greenscapes.site.raster import PALETTE_RGB
from greenscapes.site.site import Site

#: Local (x east, y north, z up) → glTF (x, z, −y): rows are the glTF axes.
LOCAL_TO_GLTF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
#: Ground classes drawn as flat polygons, bottom to top.
GROUND_CLASSES: tuple[str, ...] = (
    "context", "grass", "wood_scrub", "pitch", "parking", "plaza", "water", "road", "path",
)  # fmt: skip
#: Height step between ground classes [m]: class rank r in REGION_CLASSES lies at r·step.
GROUND_STEP_M = 0.003
#: The one material of every primitive: non-metallic, rough, double-sided, white × COLOR_0.
MATERIAL = {
    "name": "vertex_colour",
    "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
                             "roughnessFactor": 1.0},
    "doubleSided": True,
}  # fmt: skip
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963  # bufferView targets


def scene_to_trimesh(scene: Scene, mesh_seed: int = 0) -> trimesh.Scene:
    """The scene, its ground and buildings as a Y-up trimesh scene (see the module docstring).

    Parameters
    ----------
    scene
        Instances and their site.
    mesh_seed
        Seed of every species mesh.

    Returns
    -------
    trimesh.Scene
        Geometry: one mesh per species in use (named by its slug), ``ground_{class}`` and
        ``building_{k}``; one node per instance and per context mesh. ``metadata`` holds the
        georeference (written as ``scenes[0].extras``).
    """
    site = scene.static.site
    out = trimesh.Scene()
    out.metadata.update(_extras(site))
    library = scene.static.library
    world = out.graph.base_frame
    for j in np.unique(scene.species):
        slug = library.species[j].slug
        mesh = tree_mesh(library.species[j].form(), mesh_seed)
        out.geometry[slug] = gltf_mesh(mesh, face_to_vertex_rgba(mesh))
        for i in np.flatnonzero(scene.species == j):
            (x_m, y_m), (s_xy, s_z) = scene.xy_m[i], scene.scale[i]
            matrix = np.diag([s_xy, s_z, s_xy, 1.0])
            matrix[:3, 3] = (x_m, 0.0, -y_m)
            out.graph.update(frame_to=f"plant_{i}_{slug}", frame_from=world, matrix=matrix, geometry=slug)
    for name, mesh in _context_meshes(site):
        out.add_geometry(mesh, geom_name=name, node_name=name)
    return out


def write_scene_glb(scene: Scene, path: Path, mesh_seed: int = 0) -> None:
    """Write :func:`scene_to_trimesh` of the scene as a GLB file (valid glTF 2.0)."""
    glb = trimesh.exchange.gltf.export_glb(
        scene_to_trimesh(scene, mesh_seed), include_normals=False, tree_postprocessor=_postprocess
    )
    Path(path).write_bytes(glb)


def _extras(site: Site) -> dict[str, Any]:
    """The georeference and provenance written as ``scenes[0].extras``."""
    return {
        "generator": "greenscapes",
        "crs": site.frame.crs,
        "origin_utm_m": [float(v) for v in site.frame.origin_xy_m],
        "up_axis": "Y",
        "units": "m",
        "axes": {"x": "east", "y": "up", "z": "south", "from_local": "(x, y, z) -> (x, z, -y)"},
        "lot_id": site.lot_id,
        "lot_name": site.lot_name,
    }


def _postprocess(tree: dict[str, Any]) -> None:
    """glTF post-processing: one vertex-coloured material for every primitive, and the targets of
    the vertex and index buffer views (the validator hints at their absence)."""
    tree["materials"] = [MATERIAL]
    accessors, views = tree.get("accessors", []), tree.get("bufferViews", [])
    for mesh in tree.get("meshes", []):
        for primitive in mesh["primitives"]:
            primitive["material"] = 0
            for accessor in primitive["attributes"].values():
                views[accessors[accessor]["bufferView"]]["target"] = _ARRAY_BUFFER
            views[accessors[primitive["indices"]]["bufferView"]]["target"] = _ELEMENT_ARRAY_BUFFER


def face_to_vertex_rgba(mesh: trimesh.Trimesh) -> np.ndarray:
    """(v, 4) vertex colours from the face colours; exact as a tree mesh's vertex lies on faces of
    one colour only (a leaf card or the trunk)."""
    visual = mesh.visual
    assert isinstance(visual, trimesh.visual.ColorVisuals)
    rgba = np.zeros((len(mesh.vertices), 4), dtype=np.uint8)
    rgba[mesh.faces.ravel()] = np.repeat(np.asarray(visual.face_colors), 3, axis=0)
    return rgba


def gltf_mesh(
    mesh: trimesh.Trimesh, rgba: np.ndarray, metadata: dict[str, Any] | None = None
) -> trimesh.Trimesh:
    """A local z-up mesh in glTF axes with vertex colours ``rgba``, (v, 4) or one (4,) for all."""
    return trimesh.Trimesh(
        vertices=mesh.vertices @ LOCAL_TO_GLTF.T,
        faces=mesh.faces,
        vertex_colors=np.broadcast_to(rgba, (len(mesh.vertices), 4)),
        metadata=metadata or {},
        process=False,
    )


def class_rgba(cls: str) -> np.ndarray:
    """The RGBA8 colour of a palette class (opaque)."""
    return np.array([*PALETTE_RGB[cls], 255], dtype=np.uint8)


def _context_meshes(site: Site) -> list[tuple[str, trimesh.Trimesh]]:
    """(name, mesh) of every non-empty ground class, then of every building with a height."""
    box = shapely.box(*site.bounds_m)
    out = []
    for cls in GROUND_CLASSES:
        parts = [r.footprint for r in site.regions_of(cls)]
        parts += {"context": [box], "grass": [site.lot]}.get(cls, [])
        area = shapely.intersection(shapely.union_all(parts), box)
        if area.area > 0:
            z_m = GROUND_STEP_M * REGION_CLASSES.index(cls)
            out.append((f"ground_{cls}", gltf_mesh(flat_mesh(area, z_m), class_rgba(cls))))
    for k, r in enumerate(site.regions_of("building")):
        if r.height_m and r.footprint.area > 0:
            mesh = _extrude(r.footprint, r.height_m)
            meta = {"ref": r.ref, "height_m": float(r.height_m)}
            out.append((f"building_{k}", gltf_mesh(mesh, class_rgba("building"), meta)))
    return out


def _triangles_xy(area: BaseGeometry) -> np.ndarray:
    """(t, 3, 2) counter-clockwise triangles [m] of a constrained Delaunay triangulation."""
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(area))
    xy = shapely.get_coordinates(shapely.get_exterior_ring(tris)).reshape(-1, 4, 2)[:, :3]
    d1, d2 = xy[:, 1] - xy[:, 0], xy[:, 2] - xy[:, 0]
    cw = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] < 0
    xy[cw] = xy[cw][:, ::-1]
    return xy


def _at(xy: np.ndarray, z_m: float) -> np.ndarray:
    """(..., 2) points [m] → (..., 3) at height ``z_m``."""
    return np.concatenate([xy, np.full((*xy.shape[:-1], 1), z_m)], axis=-1)


def flat_mesh(area: BaseGeometry, z_m: float) -> trimesh.Trimesh:
    """Upward-facing triangulation of a polygonal area at height ``z_m`` [m], local frame."""
    return trimesh.Trimesh(**trimesh.triangles.to_kwargs(_at(_triangles_xy(area), z_m)))


def _extrude(footprint: BaseGeometry, height_m: float) -> trimesh.Trimesh:
    """Roof at ``height_m`` and outward-facing walls from z = 0 of a footprint [m], local frame."""
    triangles = [_at(_triangles_xy(footprint), height_m)]
    for ring in shapely.get_rings(shapely.get_parts(shapely.orient_polygons(footprint))):
        xy = shapely.get_coordinates(ring)  # exteriors counter-clockwise, holes clockwise
        p0, q0, p1, q1 = _at(xy[:-1], 0.0), _at(xy[1:], 0.0), _at(xy[:-1], height_m), _at(xy[1:], height_m)
        triangles += [np.stack([p0, q0, q1], axis=1), np.stack([p0, q1, p1], axis=1)]
    return trimesh.Trimesh(**trimesh.triangles.to_kwargs(np.concatenate(triangles)))
