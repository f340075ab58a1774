"""The independent reference of the shade and sky-view surrogates: rays cast through the species'
leaf-card meshes (:func:`greenscapes.plants.meshes.tree_mesh`) with embree.

Every plant of a scene becomes its species' mesh at the plant's current size (a, b, c from
:attr:`Scene.z <greenscapes.scene.Scene.z>`, the species' crown shape, crown base, LAD and trunk),
seeded by its index, at its position; a ray is blocked when it meets any leaf card or trunk. Where
the surrogates model a crown as an ellipsoid of transmissivity τ, the meshes let light through the
gaps between cards, so the gap fraction of many rays is the reference's transmittance.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from greenscapes.plants.meshes import tree_mesh
from greenscapes.scene import Scene

if TYPE_CHECKING:
    import trimesh

#: Triangles per plant mesh (the species meshes' default budget).
TRIANGLES = 4000


def vegetation_mesh(scene: Scene) -> trimesh.Trimesh:
    """All plants of ``scene`` as one mesh in the local frame (metres, z up)."""
    import trimesh

    lib = scene.static.library
    z = scene.z
    parts = []
    for i in range(len(scene)):
        form = lib.species[int(scene.species[i])].form(float(z[i, 0]), float(z[i, 1]), float(z[i, 2]))
        mesh = tree_mesh(form, seed=i, max_triangles=TRIANGLES)
        mesh.apply_translation([float(scene.xy_m[i, 0]), float(scene.xy_m[i, 1]), 0.0])
        parts.append(mesh)
    return cast("trimesh.Trimesh", trimesh.util.concatenate(parts))


def blocked(mesh: trimesh.Trimesh, origins_m: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(n,) bool: the ray from each origin along its direction meets the mesh (embree)."""
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    hit = RayMeshIntersector(mesh).intersects_any(np.asarray(origins_m, float), np.asarray(directions, float))
    return np.asarray(hit, dtype=bool)
