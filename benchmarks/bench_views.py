"""Time the views of all viewpoints of a scene (one core) and compare with embree; prints JSON.

    python benchmarks/bench_views.py [--style agroecological] [--repeat 5]

The scene: the embedded demo site (Vanha kirkkopuisto), the ``--style`` layout (agroecological:
~300 instances) with seed 0, its 8 viewpoints, each rendered as a 256 × 256 orthographic fisheye
(valid pixels only) and a 512 × 128 eye-level view. :func:`render_all` is timed after a warm-up call
that loads the numba cache (target ≤ :data:`TARGET_S`); the median over ``--repeat`` runs is given.

Embree: the same scene tessellated (crowns as icospheres scaled to the ellipsoids, trunks as
cylinders, buildings extruded, a ground quad) and the same rays cast with trimesh's
``RayMeshIntersector.intersects_first`` (first hit only: embree treats crowns as opaque; the eye-level
views are also first-hit, cast one image column at a time by :mod:`greenscapes.sim.column_cast`, while
the fisheyes accumulate the transmittance through every crown, which the sky view factor needs).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import shapely
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from greenscapes.config import SiteConfig
from greenscapes.export.gltf import _extrude
from greenscapes.pipeline import load_site, style_scene
from greenscapes.scene import Scene
from greenscapes.sim.raycast import RayGeometry
from greenscapes.sim.views import eye_level_rays, fisheye_rays, render_all

TARGET_S = 0.060
#: Icosphere subdivisions (2: 320 triangles) and cylinder sections of the embree tessellation.
ICO_SUBDIVISIONS, CYLINDER_SECTIONS = 2, 8
#: Half side of the ground quad [m].
GROUND_HALF_M = 1e4


def _mesh(scene: Scene, geom: RayGeometry) -> trimesh.Trimesh:
    parts = []
    sphere = trimesh.creation.icosphere(subdivisions=ICO_SUBDIVISIONS)
    for c, ax in zip(geom.crown_centre_m, geom.crown_axes_m, strict=True):
        parts.append(trimesh.Trimesh(sphere.vertices * ax + c, sphere.faces, process=False))
    for c, r, top in zip(geom.crown_centre_m, geom.trunk_radius_m, geom.trunk_top_m, strict=True):
        if r > 0 and top > 0:
            cyl = trimesh.creation.cylinder(radius=r, height=top, sections=CYLINDER_SECTIONS)
            parts.append(
                trimesh.Trimesh(cyl.vertices + np.array([c[0], c[1], top / 2]), cyl.faces, process=False)
            )
    box = shapely.box(*scene.static.site.bounds_m)
    for region in scene.static.site.regions_of("building"):
        if region.height_m:
            for poly in shapely.get_parts(shapely.intersection(region.footprint, box)):
                if poly.geom_type == "Polygon" and poly.area > 0:
                    parts.append(_extrude(poly, region.height_m))
    g = GROUND_HALF_M
    parts.append(trimesh.Trimesh([[-g, -g, 0], [g, -g, 0], [g, g, 0], [-g, g, 0]], [[0, 1, 2], [0, 2, 3]]))
    return trimesh.util.concatenate(parts)


def _rays(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    vp = scene.static.viewpoints
    fish, valid, _ = fisheye_rays(256)
    origins, dirs = [], []
    for xy, az in zip(vp.xy_m, vp.azimuth_deg, strict=True):
        for d in (fish[valid], eye_level_rays(512, 128, 90.0, float(az))):
            origins.append(np.tile([xy[0], xy[1], vp.eye_height_m], (len(d), 1)))
            dirs.append(d)
    return np.concatenate(origins), np.concatenate(dirs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--style", default="agroecological")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    scene = style_scene(load_site(None, None, SiteConfig()), args.style)
    t0 = time.perf_counter()
    geom = RayGeometry.from_scene(scene)
    geom_s = time.perf_counter() - t0
    vp = scene.static.viewpoints
    render_all(geom, vp)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        render_all(geom, vp)
        times.append(time.perf_counter() - t0)
    origins, dirs = _rays(scene)
    mesh = _mesh(scene, geom)
    intersector = RayMeshIntersector(mesh)
    intersector.intersects_first(origins[:1000], dirs[:1000])
    embree = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        intersector.intersects_first(origins, dirs)
        embree.append(time.perf_counter() - t0)
    ours, theirs = statistics.median(times), statistics.median(embree)
    print(
        json.dumps(
            {
                "style": args.style,
                "instances": len(scene),
                "viewpoints": len(vp),
                "rays": len(dirs),
                "grid_shape": list(geom.grid_shape),
                "cell_m": round(geom.cell_m, 3),
                "walls": len(geom.wall_xy_m),
                "geometry_s": round(geom_s, 4),
                "render_all_s": round(ours, 4),
                "target_s": TARGET_S,
                "within_target": ours <= TARGET_S,
                "rays_per_s": round(len(dirs) / ours),
                "embree_triangles": len(mesh.faces),
                "embree_s": round(theirs, 4),
                "embree_rays_per_s": round(len(dirs) / theirs),
                "throughput_ratio_vs_embree": round(theirs / ours, 3),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
