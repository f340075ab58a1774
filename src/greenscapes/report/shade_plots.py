"""Path-shade picture (after Fig. 5 of the Greenscapes paper): the shade field over the site, the
paths highlighted, the instances as crown circles coloured by biomass, a legend, two named colour
bars, a scale bar and a north arrow.

Drawn with PIL on a :class:`~greenscapes.report.canvas.MetreMap` (colour maps looked up in
matplotlib's registry, no figure) and written without metadata: the same result gives the same
bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from PIL import Image, ImageDraw

from greenscapes.report.canvas import MetreMap, colorize, colormap_lut, colour_bar, with_axes
from greenscapes.report.legend import (
    BLACK,
    Entry,
    caption,
    dashed_polyline,
    legend_panel,
    pad,
    rgb,
    save_png,
    scale_and_north,
    side_by_side,
    stack,
)
from greenscapes.scene import Scene
from greenscapes.sim.biomass import biomass_kg
from greenscapes.sim.shade import ShadeResult

#: Opacity of the shade field off the paths (the paths are drawn opaque).
OFF_PATH_ALPHA = 0.35
#: Opacity of the crowns.
CROWN_ALPHA = 0.75
BUILDING_RGB = (158, 158, 158)
BUILDING_EDGE_RGB = (97, 97, 97)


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
        B = k_bio·(4/3)π·a·b·c(1 − ρ)/2 [kg] (viridis, from the least to the most).
    path
        Output PNG.
    title
        Figure title; the path shade and shaded fraction are appended.
    dpi
        Size: the map is 6.2 in wide at this many pixels per inch.
    paths_only
        Draw only the path cells even when the full field is known.
    """
    field, on_path = result.field, result.path_mask
    extent = tuple(float(v) for v in result.extent_m)
    plasma = colormap_lut("plasma")
    mm = MetreMap.fit(extent, round(6.2 * dpi), max_height_px=round(7.0 * dpi))
    values = mm.sample(field, extent, "upper")
    paths = mm.sample(on_path.astype(float), extent, "upper") > 0.5
    shade_rgb = colorize(values, plasma, 0.0, 1.0).astype(float)
    image = np.full((*values.shape, 3), 255.0)
    finite = np.isfinite(values)
    faint = not paths_only and np.isfinite(field).sum() > on_path.sum()
    if faint:
        off = finite & ~paths
        image[off] = OFF_PATH_ALPHA * shade_rgb[off] + (1.0 - OFF_PATH_ALPHA) * 255.0
    image[finite & paths] = shade_rgb[finite & paths]
    picture = Image.fromarray(np.round(image).astype(np.uint8))
    draw = ImageDraw.Draw(picture)
    site = scene.static.site
    for region in site.regions_of("building"):
        for poly in shapely.get_parts(region.footprint):
            if poly.geom_type == "Polygon":
                ring = mm.to_px(np.asarray(poly.exterior.coords)[:, :2])
                draw.polygon([tuple(p) for p in ring.tolist()], fill=BUILDING_RGB, outline=BUILDING_EDGE_RGB)
    for poly in shapely.get_parts(site.lot):
        if poly.geom_type == "Polygon":
            dashed_polyline(draw, mm.to_px(np.asarray(poly.exterior.coords)[:, :2]), BLACK, 1, dash=5, gap=4)
    entries = [
        Entry("building", BUILDING_RGB, outline=BUILDING_EDGE_RGB),
        Entry("lot outline", BLACK, "dashed"),
        Entry("path cell, coloured by its shade", rgb(plasma[128])),
    ]
    if faint:
        pale = OFF_PATH_ALPHA * plasma[128].astype(float) + (1 - OFF_PATH_ALPHA) * 255.0
        entries.append(Entry("off the paths (faint)", rgb(pale)))
    bars = []
    if len(scene):
        viridis = colormap_lut("viridis")
        biomass = biomass_kg(scene)
        lo, hi = float(biomass.min()), float(biomass.max())
        picture = _crowns(picture, mm, scene, colorize(biomass, viridis, lo, hi))
        entries.append(Entry("plant crown, radius (a + b)/2", rgb(viridis[128]), "crown"))
        words = "plants coloured by their biomass [kg]"
        bars.append(colour_bar(viridis, lo, hi, round(0.8 * mm.size[0]), words, vertical=False))
    framed, (left, top) = with_axes(picture, mm, xlabel="x (east) [m]", ylabel="y (north) [m]")
    label = "shade on the paths, mean over the sun hours (0 sun – 1 full shade)"
    bar, start = colour_bar(plasma, 0.0, 1.0, mm.size[1], label)
    bar = pad(bar, left=12, top=max(0, top - start), right=12)
    legend = legend_panel([(None, entries)], size=12)
    side = stack([legend, scale_and_north(mm.px_per_m, mm.size[0], min_width=legend.width)])
    row = side_by_side(side_by_side(framed, bar), pad(side, top=top))
    parts = [row, *(pad(b, left=max(0, left + round(0.1 * mm.size[0]) - x), bottom=6) for b, x in bars)]
    hours = f"{result.hours[0]:g}–{result.hours[-1]:g} h solar time" if len(result.hours) else ""
    summary = f"path shade {result.path_shade:.2f}, shaded fraction {result.shaded_fraction:.2f} ({hours})"
    body = stack(parts)
    head = caption([title, summary] if title else [summary], body.width, size=14)
    save_png(stack([head, body]), Path(path))


def _crowns(picture: Image.Image, mm: MetreMap, scene: Scene, colours: np.ndarray) -> Image.Image:
    """The crowns as circles of radius (a + b)/2 in ``colours`` at :data:`CROWN_ALPHA`, outlined."""
    overlay = Image.new("RGBA", picture.size, (0, 0, 0, 0))
    layer = ImageDraw.Draw(overlay)
    alpha = round(255 * CROWN_ALPHA)
    z = scene.z
    radius = 0.5 * (z[:, 0] + z[:, 1]) * mm.px_per_m
    for (u, v), r, c in zip(mm.to_px(scene.xy_m), radius, colours, strict=True):
        layer.ellipse((u - r, v - r, u + r, v + r), fill=(*rgb(c), alpha), outline=(0, 0, 0, 255))
    return Image.alpha_composite(picture.convert("RGBA"), overlay).convert("RGB")
