"""The district's ``scene.glb``: thousands of plants that stay light, by GPU instancing.

glTF 2.0 binary with ``EXT_mesh_gpu_instancing`` (listed as used and required): one mesh per
species in use, drawn once per plant by one node whose extension holds the plants' per-instance
``TRANSLATION`` and ``SCALE`` accessors. The species meshes are the lot scenes' generator
(:func:`~greenscapes.plants.meshes.tree_mesh` of the species' mean form, same seed) at a city
level of detail, :data:`CITY_TRIANGLES` triangles instead of 4,000, so the file grows by 24 bytes a
plant and by the species, never by a mesh per plant. The lots lie under them as one flat grass
mesh. Nothing else of the context is drawn (each lot's own ``scene.glb`` of a design run has it).

Frame and axes are those of the lot scenes (:mod:`greenscapes.export.gltf`): glTF (x, z, −y) of
local (x east, y north, z up) [m] in the district's frame (the UTM zone of its centre, origin at
the centre of the lots' bounds); ``scenes[0].extras`` hold the CRS and the origin. A plant of
species j with crown semi-axes (a, b) and height c is scaled by (a/a_j, c/c_j, a/a_j), (a_j, c_j)
the species' mean (b/a = b_j/a_j in every scene: the scales act on both semi-axes alike).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.export.gltf import (
    LOCAL_TO_GLTF,
    MATERIAL,
    class_rgba,
    face_to_vertex_rgba,
    flat_mesh,
)
from greenscapes.geo import LocalFrame
from greenscapes.plants.meshes import tree_mesh
from greenscapes.plants.species import SpeciesLibrary

#: Triangle budget of a species mesh in the district file (48 of them the trunk).
CITY_TRIANGLES = 256
#: The instancing extension.
INSTANCING = "EXT_mesh_gpu_instancing"
_FLOAT, _UNSIGNED_BYTE, _UNSIGNED_INT = 5126, 5121, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


class _Buffer:
    """The binary chunk and the bufferViews and accessors pointing into it."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def add(self, array: np.ndarray, kind: str, target: int | None = None, normalized: bool = False) -> int:
        """Append ``array`` (float32, uint8 or uint32) as one accessor of ``kind`` (``"VEC3"``…);
        returns its index. POSITION-like float accessors get their min and max."""
        component = {np.dtype(np.float32): _FLOAT, np.dtype(np.uint8): _UNSIGNED_BYTE,
                     np.dtype(np.uint32): _UNSIGNED_INT}[array.dtype]  # fmt: skip
        self.data += b"\0" * (-len(self.data) % 4)
        view: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.data), "byteLength": array.nbytes}
        if target is not None:
            view["target"] = target
        self.data += np.ascontiguousarray(array).tobytes()
        self.views.append(view)
        count = len(array) if kind != "SCALAR" else array.size
        accessor: dict[str, Any] = {"bufferView": len(self.views) - 1, "componentType": component,
                                    "count": count, "type": kind}  # fmt: skip
        if normalized:
            accessor["normalized"] = True
        if component == _FLOAT:
            accessor["min"] = [float(v) for v in array.min(axis=0)]
            accessor["max"] = [float(v) for v in array.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def _mesh(
    buffer: _Buffer, vertices_local: np.ndarray, faces: np.ndarray, rgba: np.ndarray, name: str
) -> dict:
    """A glTF mesh of one primitive from a local z-up triangle mesh with vertex colours."""
    attributes = {
        "POSITION": buffer.add((vertices_local @ LOCAL_TO_GLTF.T).astype(np.float32), "VEC3", _ARRAY_BUFFER),
        "COLOR_0": buffer.add(np.ascontiguousarray(rgba, np.uint8), "VEC4", _ARRAY_BUFFER, normalized=True),
    }
    indices = buffer.add(faces.astype(np.uint32).ravel(), "SCALAR", _ELEMENT_ARRAY_BUFFER)
    return {"name": name, "primitives": [{"attributes": attributes, "indices": indices, "material": 0}]}


def city_scene_glb(
    plants: list[dict[str, Any]],
    lots_lonlat: list[BaseGeometry],
    frame: LocalFrame,
    library: SpeciesLibrary,
    mesh_seed: int = 0,
) -> bytes:
    """The GLB bytes of the district (module docstring).

    Parameters
    ----------
    plants
        GeoJSON point features of ``layout.geojson`` (``species``, ``crown_radius_a_m``,
        ``height_m`` properties), in the order they are drawn.
    lots_lonlat
        The designed lots (EPSG:4326), drawn as grass.
    frame
        The district's frame.
    library
        The species library the plants' names come from.
    mesh_seed
        Seed of every species mesh.
    """
    buffer = _Buffer()
    meshes: list[dict[str, Any]] = []
    nodes: list[dict[str, Any]] = []
    index = {s.name: j for j, s in enumerate(library.species)}
    if plants:
        lonlat = np.array([f["geometry"]["coordinates"][:2] for f in plants], dtype=float)
        xy = frame.lonlat_to_local(lonlat[:, 0], lonlat[:, 1])
        species = np.array([index[f["properties"]["species"]] for f in plants])
        a_m = np.array([f["properties"]["crown_radius_a_m"] for f in plants], dtype=float)
        c_m = np.array([f["properties"]["height_m"] for f in plants], dtype=float)
        for j in np.unique(species):
            sp = library.species[int(j)]
            mesh = tree_mesh(sp.form(), mesh_seed, max_triangles=CITY_TRIANGLES)
            meshes.append(_mesh(buffer, mesh.vertices, mesh.faces, face_to_vertex_rgba(mesh), sp.slug))
            mine = species == j
            s_xy, s_z = a_m[mine] / library.mu[j, 0], c_m[mine] / library.mu[j, 2]
            translation = np.column_stack([xy[mine, 0], np.zeros(len(s_xy)), -xy[mine, 1]])
            attributes = {
                "TRANSLATION": buffer.add(translation.astype(np.float32), "VEC3"),
                "SCALE": buffer.add(np.column_stack([s_xy, s_z, s_xy]).astype(np.float32), "VEC3"),
            }
            nodes.append({"name": f"plants_{sp.slug}", "mesh": len(meshes) - 1,
                          "extensions": {INSTANCING: {"attributes": attributes}}})  # fmt: skip
    lots = shapely.union_all([frame.to_local(g) for g in lots_lonlat]) if lots_lonlat else None
    if lots is not None and lots.area > 0:
        ground = flat_mesh(lots, 0.0)
        meshes.append(_mesh(buffer, ground.vertices, ground.faces,
                            np.tile(class_rgba("grass"), (len(ground.vertices), 1)), "lots"))  # fmt: skip
        nodes.append({"name": "lots", "mesh": len(meshes) - 1})
    extras = {"generator": "greenscapes batch", "crs": frame.crs, "up_axis": "Y", "units": "m",
              "origin_utm_m": [float(v) for v in frame.origin_xy_m], "plants": len(plants),
              "axes": {"x": "east", "y": "up", "z": "south",
                       "from_local": "(x, y, z) -> (x, z, -y)"}}  # fmt: skip
    buffer.data += b"\0" * (-len(buffer.data) % 4)
    document: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "greenscapes"},
        "extensionsUsed": [INSTANCING],
        "extensionsRequired": [INSTANCING],
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes))), "extras": extras}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [MATERIAL],
        "accessors": buffer.accessors,
        "bufferViews": buffer.views,
        "buffers": [{"byteLength": len(buffer.data)}],
    }
    if not nodes:  # a scene without nodes is valid, an empty mesh list is not
        del document["meshes"], document["accessors"], document["bufferViews"], document["buffers"]
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if nodes:
        chunks += struct.pack("<II", len(buffer.data), 0x004E4942) + bytes(buffer.data)
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


def write_city_scene(plants: list[dict[str, Any]], lots_lonlat: list[BaseGeometry], frame: LocalFrame,
                     path: Path) -> None:  # fmt: skip
    """Write :func:`city_scene_glb` of the plants and lots, with the species library, to ``path``."""
    from greenscapes.plants.species import load_library

    path.write_bytes(city_scene_glb(plants, lots_lonlat, frame, load_library()))
