"""Pictures of a site and a proposal for a person to read: the class raster in the palette with a
legend in words, a scale bar, a north arrow and the existing trees.

These are not the conditioning images: ``site.png`` and ``proposal.png`` stay pure palette rasters
of the site's size (machines read them); the pictures here add a caption, a legend panel and marks,
and are drawn at a readable size (the raster scaled by a factor s so that its longer side lies in
[:data:`MIN_SIDE_PX`, :data:`MAX_SIDE_PX`]; nearest-neighbour, so class colours stay exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from PIL import Image, ImageDraw

from greenscapes.geo import Grid
from greenscapes.layout.instances import Instances
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.report.legend import (
    EXISTING_TREE_LABEL,
    LOT_OUTLINE,
    VIEWPOINT,
    Entry,
    Section,
    caption,
    class_label,
    draw_crown,
    draw_existing_tree,
    draw_wedge,
    legend_panel,
    save_png,
    scale_and_north,
    side_by_side,
    stack,
)
from greenscapes.site.raster import PALETTE_RGB, Masks, conditioning_image
from greenscapes.site.site import Site
from greenscapes.viewpoint import Viewpoints

#: Shortest longer side [px] of a map picture (smaller rasters are enlarged by a whole factor).
MIN_SIDE_PX = 800
#: Longest longer side [px] of a map picture (larger rasters are reduced).
MAX_SIDE_PX = 1400


@dataclass(frozen=True, slots=True)
class MapFrame:
    """Where the map lies in a written picture: raster pixel (u, v) is drawn at
    ``origin_px + scale·(u, v)``; the map is ``size_px`` (width, height) and the legend panel starts at
    ``origin_px[0] + size_px[0]``."""

    origin_px: tuple[int, int]
    scale: float
    size_px: tuple[int, int]

    def to_picture(self, grid: Grid, xy_m: np.ndarray) -> np.ndarray:
        """(n, 2) local metres → (n, 2) picture pixel coordinates."""
        return np.asarray(self.origin_px, dtype=float) + grid.world_to_pixel(xy_m) * self.scale


def map_scale(shape: tuple[int, int]) -> float:
    """The factor s from raster pixels to picture pixels for a raster of (rows, cols)."""
    side = max(shape)
    if side < MIN_SIDE_PX:
        return float(math.ceil(MIN_SIDE_PX / side))
    if side > MAX_SIDE_PX:
        return MAX_SIDE_PX / side
    return 1.0


def _scaled(image: np.ndarray, s: float) -> Image.Image:
    picture = Image.fromarray(np.ascontiguousarray(image[..., :3])).convert("RGB")
    if s == 1.0:
        return picture
    size = (max(1, round(picture.width * s)), max(1, round(picture.height * s)))
    return picture.resize(size, Image.Resampling.NEAREST)


def _existing_trees(
    draw: ImageDraw.ImageDraw, grid: Grid, s: float, xy_m: np.ndarray | None, radius_m: np.ndarray | None
) -> int:
    """Draw the mapped trees (crown ring + trunk dot); return how many."""
    if xy_m is None:
        return 0
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    if radius_m is None:
        radius = np.full(len(xy), 3.0)
    else:
        radius = np.broadcast_to(np.asarray(radius_m, dtype=float), (len(xy),))
    uv = grid.world_to_pixel(xy) * s
    r_px = radius / grid.resolution_m * s
    for (u, v), r in zip(uv, r_px, strict=True):
        draw_existing_tree(draw, float(u), float(v), float(r))
    return len(xy)


def _class_entries(names: list[str]) -> list[Entry]:
    return [Entry(class_label(n), PALETTE_RGB[n]) for n in names]


def _compose(
    title: list[str],
    picture: Image.Image,
    sections: list[Section],
    grid: Grid,
    s: float,
    path: Path,
    footer: str = "",
) -> MapFrame:
    """Caption above; the map, and beside it the legend, the scale bar and the north arrow (kept off
    the map so that they hide nothing); write the PNG and say where the map lies."""
    legend = legend_panel(sections, min_width=250)
    marks = scale_and_north(s / grid.resolution_m, picture.width, min_width=legend.width)
    parts = [legend, marks]
    if footer:
        parts.append(caption([footer], marks.width, size=11, bold_first=False))
    body = side_by_side(picture, stack(parts))
    top = caption(title, body.width, size=16)
    save_png(stack([top, body]), path)
    return MapFrame((0, top.height), s, picture.size)


def site_map_picture(
    site: Site,
    masks: Masks,
    path: Path,
    existing_xy_m: np.ndarray | None = None,
    existing_radius_m: np.ndarray | None = None,
) -> MapFrame:
    """Write a readable site map: the class raster in the palette, a legend in words of the classes
    present, a scale bar of a round length (≈ 1/5 of the width), a north arrow, the lot outline and
    the existing trees.

    Parameters
    ----------
    site, masks
        The site and its rasters (``masks.grid`` places everything).
    path
        PNG to write (``site_map.png``).
    existing_xy_m, existing_radius_m
        (n, 2) positions [m, local frame] and (n,) crown radii [m] of the mapped trees, drawn as
        crown rings with trunk dots and listed as "existing tree (mapped)"; none when ``None``.

    Returns
    -------
    Where the map lies in the picture.
    """
    grid = masks.grid
    s = map_scale(grid.shape)
    picture = _scaled(conditioning_image(masks), s)
    present = _present_palette_classes(np.asarray(picture))  # what the map shows
    draw = ImageDraw.Draw(picture)
    for poly in shapely.get_parts(site.lot):
        if poly.geom_type != "Polygon":
            continue
        for ring in (poly.exterior, *poly.interiors):
            uv = grid.world_to_pixel(np.asarray(ring.coords)[:, :2]) * s
            draw.line([tuple(p) for p in uv], fill=LOT_OUTLINE, width=3, joint="curve")
    n_trees = _existing_trees(draw, grid, s, existing_xy_m, existing_radius_m)
    sections: list[Section] = [("site classes", _class_entries(present))]
    marks = [Entry("lot outline", LOT_OUTLINE, "line", outline=LOT_OUTLINE)]
    if n_trees:
        marks.append(Entry(EXISTING_TREE_LABEL, PALETTE_RGB["large_tree"], "existing_tree"))
    sections.append(("marks", marks))
    name = site.lot_name or "unnamed lot"
    title = [
        f"{name} ({site.lot_id}): site map",
        f"lot {site.lot_area_m2:,.0f} m², {grid.resolution_m:g} m per raster pixel"
        + (f", {n_trees} mapped tree{'s' if n_trees > 1 else ''}" if n_trees else ""),
    ]
    footer = "data © OpenStreetMap contributors" if ".osm" in site.source.name.lower() else ""
    return _compose(title, picture, sections, grid, s, path, footer)


def _present_palette_classes(image: np.ndarray) -> list[str]:
    """The site classes of the palette (all but the plant classes) whose colour occurs exactly in
    an RGB image, in palette order."""
    rgb = np.asarray(image)[..., :3].astype(np.uint32)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    return [
        name
        for name, (r, g, b) in PALETTE_RGB.items()
        if name not in PLANT_CLASSES and bool((packed == (r << 16 | g << 8 | b)).any())
    ]


def overlay_picture(
    site_image: np.ndarray,
    instances: Instances,
    viewpoints: Viewpoints,
    grid: Grid,
    path: Path,
    *,
    existing_xy_m: np.ndarray | None = None,
    existing_radius_m: np.ndarray | None = None,
) -> MapFrame:
    """Crowns as outlined circles in their class colour with a centre dot, viewpoints as red
    wedges pointing along their view direction, over the site's conditioning image; existing
    (mapped, kept) trees as crown rings with trunk dots; a legend of the plant classes, the marks
    and the site classes present, a scale bar and a north arrow.

    ``existing_xy_m`` (n, 2) [m] and ``existing_radius_m`` (n,) [m]: the kept trees, drawn apart from
    the proposal (they are not proposed). Returns where the map lies in the picture."""
    s = map_scale(site_image.shape[:2])
    picture = _scaled(site_image, s)
    present = _present_palette_classes(np.asarray(picture))  # what the map shows
    draw = ImageDraw.Draw(picture)
    for c, (u, v), r in zip(instances.cls, instances.uv_px, instances.radius_px, strict=True):
        draw_crown(draw, float(u) * s, float(v) * s, float(r) * s, PALETTE_RGB[PLANT_CLASSES[int(c)]])
    n_trees = _existing_trees(draw, grid, s, existing_xy_m, existing_radius_m)
    for (u, v), az in zip(grid.world_to_pixel(viewpoints.xy_m) * s, viewpoints.azimuth_deg, strict=True):
        draw_wedge(draw, float(u), float(v), float(az))
    counts = instances.counts()
    plants = [Entry(f"{class_label(n)} ({counts[n]})", PALETTE_RGB[n], "crown") for n in PLANT_CLASSES]
    marks = [Entry(f"viewpoint, looking along the wedge ({len(viewpoints)})", VIEWPOINT, "wedge")]
    if n_trees:
        marks.append(
            Entry(f"{EXISTING_TREE_LABEL}, kept ({n_trees})", PALETTE_RGB["large_tree"], "existing_tree")
        )
    sections: list[Section] = [
        ("proposal", plants),
        ("marks", marks),
        ("site classes", _class_entries(present)),
    ]
    title = [
        "proposal over the site",
        f"{len(instances)} proposed plants, {len(viewpoints)} viewpoints"
        + (f", {n_trees} existing tree{'s' if n_trees > 1 else ''} kept" if n_trees else ""),
    ]
    return _compose(title, picture, sections, grid, s, path)
