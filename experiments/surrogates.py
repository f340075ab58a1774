"""Experiment 5a/b: the shade and sky-view surrogates against rays through the leaf-card meshes.

Scenes: the demo site's proposals of a few styles (seed 0), standing on the site without buildings
in either model, so that what is compared is the vegetation alone.

- Path shade: per path cell (1 m voxel column of the shade model) and sun hour, the propagated
  vegetation shadow min(s_veg, C)/C (:meth:`ShadeModel.vegetation_shadow`) against the share of
  sun rays blocked by the meshes from a 3 × 3 lattice of points on the cell's ground (z = 2 cm);
  cells in a building's shadow at that hour are left out (both models treat buildings alike). Also
  the hourly path shade, area-weighted over the cells.
- SVF: per viewpoint, the planar SVF of the ellipsoid crowns with transmissivity
  (:func:`~greenscapes.sim.views.render_viewpoint` on the plants alone,
  :func:`~greenscapes.sim.sky.sky_view_factor`) against the same fisheye's rays cast on the meshes,
  ψ = Σ_p w_p·V_p with V_p = 0 for a blocked ray (the same pixel weights).

Reported: R², bias (surrogate − reference), RMSE; scatter plots.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from common import Units, r2_bias
from context import Context
from greenscapes.config import SiteConfig
from greenscapes.evaluate import Evaluator
from greenscapes.pipeline import load_site, style_scene
from greenscapes.scene import Scene
from greenscapes.sim.raycast import RayGeometry
from greenscapes.sim.sky import fisheye_weights, sky_view_factor
from greenscapes.sim.views import fisheye_rays, render_viewpoint
from mesh_rays import blocked, vegetation_mesh

NAME = "surrogates"
#: Sample points per axis of a path cell.
LATTICE = 3
#: Height of the ground sample points [m].
GROUND_Z_M = 0.02


def settings(ctx: Context) -> dict[str, Any]:
    """The demo styles compared (seed 0)."""
    return {"styles": ctx.pick(["picturesque"], ["picturesque", "formal", "modernist", "woodland"])}


def shade_pairs(evaluator: Evaluator, scene: Scene, mesh: Any) -> dict[str, list[float]]:
    """Per (path cell, hour) outside building shadow: the surrogate's and the meshes' shade; and the
    hourly area-weighted path shade of both over those cells."""
    model = evaluator.shade_model
    a, bbox = model.voxel_weights(scene)
    s = np.minimum(model.vegetation_shadow(a, bbox), model.config.capacity) / model.config.capacity
    v = model.config.voxel_m
    x0, y0 = model.grid.pixel_to_world.c, model.grid.pixel_to_world.f
    offs = (np.arange(LATTICE) + 0.5) / LATTICE * v
    du, dv = (g.ravel() for g in np.meshgrid(offs, offs))
    cx = x0 + model.path_cols[:, None] * v + du[None, :]
    cy = y0 - model.path_rows[:, None] * v - dv[None, :]
    points = np.column_stack([cx.ravel(), cy.ravel(), np.full(cx.size, GROUND_Z_M)])
    out: dict[str, list[float]] = {
        "surrogate": [],
        "reference": [],
        "hour_surrogate": [],
        "hour_reference": [],
    }
    area = model.path_area_m2
    for k, sun in enumerate(model.sun.vectors):
        free = model.building_path[k] == 0.0
        hit = blocked(mesh, points, np.tile(sun, (len(points), 1))).reshape(-1, LATTICE * LATTICE)
        ref = hit.mean(axis=1)
        out["surrogate"] += s[k, free].tolist()
        out["reference"] += ref[free].tolist()
        w = area[free] / area[free].sum()
        out["hour_surrogate"].append(float(s[k, free] @ w))
        out["hour_reference"].append(float(ref[free] @ w))
    return out


def svf_pairs(evaluator: Evaluator, scene: Scene, mesh: Any) -> dict[str, list[float]]:
    """Per viewpoint: the surrogate's vegetation-only SVF and the meshes'."""
    views, vp = evaluator.config.views, evaluator.static.viewpoints
    geom = RayGeometry.from_scene(scene, buildings=([], []))
    dirs, valid, _ = fisheye_rays(views.fisheye_px, views.projection)
    weights = fisheye_weights(views.fisheye_px, views.projection).ravel()
    out: dict[str, list[float]] = {"surrogate": [], "reference": []}
    for xy, az in zip(vp.xy_m, vp.azimuth_deg, strict=True):
        b = render_viewpoint(
            geom,
            xy,
            vp.eye_height_m,
            float(az),
            views.fisheye_px,
            views.eye_px,
            views.projection,
            views.hfov_deg,
        )
        out["surrogate"].append(sky_view_factor(b["fisheye_transmittance"], views.projection))
        origin = np.array([xy[0], xy[1], vp.eye_height_m])
        hit = blocked(mesh, np.tile(origin, (int(valid.sum()), 1)), dirs[valid])
        visible = np.zeros(len(valid))
        visible[np.flatnonzero(valid)] = ~hit
        out["reference"].append(float(weights @ visible))
    return out


def one_scene(style: str) -> dict[str, Any]:
    """Both comparisons on the demo's proposal of ``style`` (seed 0)."""
    loaded = load_site(None, None, SiteConfig())
    scene = style_scene(loaded, style, 0, repaired=True)
    evaluator = Evaluator(scene.static)
    mesh = vegetation_mesh(scene)
    return {
        "style": style,
        "plants": len(scene),
        "triangles": len(mesh.faces),
        "shade": shade_pairs(evaluator, scene, mesh),
        "svf": svf_pairs(evaluator, scene, mesh),
    }


def figure(ctx: Context, scenes: list[dict[str, Any]]) -> str:
    """``surrogates_scatter.png``: shade per cell and hour | hourly path shade | SVF per viewpoint."""
    from greenscapes.report.legend import save_figure
    from greenscapes.report.plots import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.2), layout="constrained")
    panels = (
        ("shade", "surrogate", "reference", "path cell × hour: shade [-]", 4),
        ("shade", "hour_surrogate", "hour_reference", "hourly path shade [-]", 22),
        ("svf", "surrogate", "reference", "viewpoint: SVF, plants only [-]", 22),
    )
    for ax, (kind, sk, rk, title, size) in zip(axes, panels, strict=True):
        for sc in scenes:
            ax.scatter(
                sc[kind][rk], sc[kind][sk], s=size, alpha=0.35 if size < 10 else 0.8, label=sc["style"]
            )
        lo = min(min(sc[kind][rk] + sc[kind][sk]) for sc in scenes)
        ax.plot([lo, 1], [lo, 1], color="black", lw=0.8)
        ax.set_xlabel("reference: rays through the leaf-card meshes")
        ax.set_ylabel("surrogate")
        ax.set_title(title, fontsize=10)
    axes[0].legend(fontsize=8, markerscale=2)
    save_figure(fig, ctx.figure("surrogates_scatter.png"))
    return "surrogates_scatter.png"


def _slim(scene: dict[str, Any]) -> dict[str, Any]:
    """A scene's record without its per cell × hour shade pairs (tens of thousands: the statistics
    and the figure keep what they say); the hourly and per-viewpoint pairs stay."""
    shade = {k: v for k, v in scene["shade"].items() if k not in ("surrogate", "reference")}
    return scene | {"shade": shade}


def run(ctx: Context) -> dict[str, Any]:
    """Every scene, the agreement statistics and the figure."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    scenes = [units.get(style, one_scene, style) for style in conf["styles"]]

    def pooled(kind: str, s: str, r: str) -> dict[str, Any]:
        return r2_bias(
            np.concatenate([sc[kind][s] for sc in scenes]), np.concatenate([sc[kind][r] for sc in scenes])
        )

    out = {
        "settings": conf,
        "scenes": [_slim(sc) for sc in scenes],
        "shade_cells": pooled("shade", "surrogate", "reference"),
        "shade_hourly": pooled("shade", "hour_surrogate", "hour_reference"),
        "svf": pooled("svf", "surrogate", "reference"),
        "per_scene": {
            sc["style"]: {
                "plants": sc["plants"],
                "shade_cells": r2_bias(
                    np.array(sc["shade"]["surrogate"]), np.array(sc["shade"]["reference"])
                ),
                "svf": r2_bias(np.array(sc["svf"]["surrogate"]), np.array(sc["svf"]["reference"])),
            }
            for sc in scenes
        },
        "figure": figure(ctx, scenes),
    }
    units.clear()
    return out
