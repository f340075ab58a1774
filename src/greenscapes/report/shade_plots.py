"""Path-shade picture (after Fig. 5 of the Greenscapes paper): the shade field over the site, the
paths highlighted, the instances as crown circles coloured by biomass.

Uses the non-interactive Agg backend; the figure is closed after saving (the commands write into a
staged folder that is moved into place whole).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import shapely
from matplotlib.collections import PatchCollection
from matplotlib.colors import Normalize
from matplotlib.patches import Circle
from matplotlib.patches import Polygon as PolygonPatch

from greenscapes.scene import Scene
from greenscapes.sim.biomass import biomass_kg
from greenscapes.sim.shade import ShadeResult

#: Opacity of the shade field off the paths (the paths are drawn opaque).
OFF_PATH_ALPHA = 0.35


def path_shade_picture(
    result: ShadeResult, scene: Scene, path: Path, title: str = "", dpi: int = 130, paths_only: bool = False
) -> None:
    """Write a PNG of the path-shade field with the scene's instances.

    Parameters
    ----------
    result
        :meth:`~greenscapes.sim.shade.ShadeModel.evaluate` output; with ``full_field=True`` the field
        covers every ground cell and is drawn faint off the paths, else only the path cells show.
    scene
        The evaluated scene: crowns drawn as circles of radius (a + b)/2 [m], coloured by biomass
        B = k_bio·(4/3)π·a·b·c(1 − ρ)/2 [kg] (viridis).
    path
        Output PNG.
    title
        Figure title; the path shade and shaded fraction are appended.
    paths_only
        Draw only the path cells even when the full field is known.
    """
    field, on_path = result.field, result.path_mask
    extent = result.extent_m
    fig, ax = plt.subplots(figsize=(8.5, 7.0), dpi=dpi)
    norm = Normalize(0.0, 1.0)
    if not paths_only and np.isfinite(field).sum() > on_path.sum():
        ax.imshow(
            field,
            cmap="plasma",
            norm=norm,
            extent=extent,
            origin="upper",
            alpha=OFF_PATH_ALPHA,
            interpolation="nearest",
        )
    image = ax.imshow(
        np.where(on_path, field, np.nan),
        cmap="plasma",
        norm=norm,
        extent=extent,
        origin="upper",
        interpolation="nearest",
    )
    site = scene.static.site
    for region in site.regions_of("building"):
        for poly in shapely.get_parts(region.footprint):
            if poly.geom_type == "Polygon":
                ax.add_patch(
                    PolygonPatch(
                        np.asarray(poly.exterior.coords)[:, :2],
                        closed=True,
                        facecolor="#9e9e9e",
                        edgecolor="#616161",
                        lw=0.4,
                    )
                )
    for poly in shapely.get_parts(site.lot):
        if poly.geom_type == "Polygon":
            xy = np.asarray(poly.exterior.coords)
            ax.plot(xy[:, 0], xy[:, 1], color="black", lw=0.8, ls="--")
    if len(scene):
        z = scene.z
        circles = PatchCollection(
            [Circle(tuple(p), r) for p, r in zip(scene.xy_m, 0.5 * (z[:, 0] + z[:, 1]), strict=True)],
            cmap="viridis",
            edgecolor="black",
            linewidth=0.3,
            alpha=0.75,
        )
        circles.set_array(biomass_kg(scene))
        ax.add_collection(circles)
        fig.colorbar(
            circles, ax=ax, location="bottom", fraction=0.046, pad=0.1, label="biomass per instance [kg]"
        )
    fig.colorbar(
        image,
        ax=ax,
        location="right",
        fraction=0.046,
        pad=0.02,
        label="path shade (mean over the sun hours) [-]",
    )
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    hours = f"{result.hours[0]:g}–{result.hours[-1]:g} h solar time" if len(result.hours) else ""
    summary = f"path shade {result.path_shade:.2f}, shaded fraction {result.shaded_fraction:.2f} ({hours})"
    ax.set_title(f"{title}\n{summary}" if title else summary, fontsize=9)
    fig.tight_layout()
    fig.savefig(Path(path), format="png")
    plt.close(fig)
