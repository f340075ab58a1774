"""Rasterise a Site: the class raster, aligned masks and the conditioning image, all on one grid T.

Painting order is :data:`~greenscapes.site.classes.REGION_CLASSES` (buildings last, on top).
Inside the lot, unmapped ground counts as grass; outside it, grass is shown as context (the
proposer paints inside the lot only).

The lot's mapped trees, when kept standing, are passed in as crown discs: their crowns are taken
out of the editable and planting masks (a designer never plants on a standing tree) and drawn in
their own palette colour on the conditioning image, so a proposer sees them as fixed.

Setbacks are measured with the Euclidean distance transform from pixel centre to the nearest
pixel centre of each excluded class, so they hold to within half a pixel. Each transform is exact
and computed on the lot's box grown by the setback's reach (:mod:`~greenscapes.site.distance`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from rasterio.features import rasterize
from shapely.geometry.base import BaseGeometry

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError
from greenscapes.geo import Grid, default_resolution_m
from greenscapes.site.classes import CLASS_ID, EXCLUDED_CLASSES, REGION_CLASSES
from greenscapes.site.distance import distance_px, distance_to_obstacles_px, mask_window, reach_px
from greenscapes.site.site import Site

#: Conditioning-image colours (sRGB). Every pair is at least ΔE*ab = 30 apart in CIELAB (CIE76),
#: so that extraction can classify pixels by the nearest palette colour. ``existing_tree`` is the
#: crown of a mapped tree kept standing (a dark bark brown, ΔE ≥ 38 from every other colour); the
#: last three are the canopy classes that a proposer paints.
PALETTE_RGB: Mapping[str, tuple[int, int, int]] = {
    "context": (235, 235, 235),
    "grass": (160, 215, 125),
    "wood_scrub": (120, 130, 60),
    "pitch": (235, 150, 70),
    "parking": (140, 140, 155),
    "plaza": (215, 190, 140),
    "water": (60, 130, 230),
    "road": (70, 70, 70),
    "path": (250, 240, 110),
    "building": (190, 50, 50),
    "existing_tree": (90, 50, 0),
    "large_tree": (0, 90, 40),
    "small_tree": (0, 180, 170),
    "shrub": (170, 60, 190),
}

_EXCLUDED_IDS = np.array([CLASS_ID[c] for c in EXCLUDED_CLASSES], dtype=np.uint8)
_POLYGONAL = (shapely.GeometryType.POLYGON, shapely.GeometryType.MULTIPOLYGON)


@dataclass(frozen=True, slots=True)
class Masks:
    """Aligned rasters of a site on ``grid``; boolean masks have shape ``grid.shape``.

    Attributes
    ----------
    classes
        uint8 class id per pixel (:data:`~greenscapes.site.classes.CLASS_ID`).
    lot
        Pixel centre inside the lot.
    editable
        Grass inside the lot: what a proposer may paint.
    planting
        Editable minus the setbacks: where a plant centre may stand.
    exclusion
        Where vegetation may not be placed: excluded classes and everything outside the lot.
    paths
        Walkable paths.
    standing
        Crowns of the mapped trees kept standing (none unless given to :func:`rasterize_site`).
    """

    grid: Grid
    classes: np.ndarray
    lot: np.ndarray
    editable: np.ndarray
    planting: np.ndarray
    exclusion: np.ndarray
    paths: np.ndarray
    standing: np.ndarray
    _clearance: list[np.ndarray] = field(default_factory=list, repr=False, compare=False)

    @property
    def obstacle(self) -> np.ndarray:
        """Where no footprint may reach: ``exclusion | paths | ~lot``."""
        return self.exclusion | self.paths | ~self.lot

    def obstacle_clearance_px(self) -> np.ndarray:
        """(rows, cols) float64 distance [px] from each pixel centre off :attr:`obstacle` to the
        nearest obstacle pixel centre, the pixels around the raster counting as obstacles; 0 on
        obstacles (:func:`~greenscapes.site.distance.distance_to_obstacles_px`). Computed once:
        the style engine's clearance and the repair's signed distance share it. Read-only."""
        if not self._clearance:
            clearance = distance_to_obstacles_px(self.obstacle)
            clearance.setflags(write=False)
            self._clearance.append(clearance)
        return self._clearance[0]

    def area_m2(self, mask: np.ndarray) -> float:
        """Area [m²] of a mask: pixel count × r²."""
        return float(np.count_nonzero(mask)) * self.grid.resolution_m**2

    def class_area_m2(self, within: np.ndarray | None = None) -> dict[str, float]:
        """Area [m²] of each class, optionally within a mask."""
        ids = self.classes if within is None else self.classes[within]
        counts = np.bincount(ids.ravel(), minlength=len(REGION_CLASSES))
        r2 = self.grid.resolution_m**2
        return {name: float(counts[i]) * r2 for i, name in enumerate(REGION_CLASSES)}


#: Largest raster side [px] accepted (a 16384² raster of masks needs about 2 GB).
MAX_SIDE_PX = 16384


def site_grid(site: Site, config: SiteConfig) -> Grid:
    """The grid over lot + margin at the configured (or default) resolution.

    Raises
    ------
    ConfigError
        The resolution makes a side longer than :data:`MAX_SIDE_PX`.
    """
    res = config.resolution_m or default_resolution_m(site.bounds_m, config.max_size_px)
    grid = Grid.covering(site.bounds_m, res)
    if max(grid.shape) > MAX_SIDE_PX:
        raise ConfigError(
            f"--resolution {res} m gives a {grid.width_px}×{grid.height_px} px raster; "
            f"the limit is {MAX_SIDE_PX} px a side, choose a coarser resolution"
        )
    return grid


def burn(geoms: Sequence[BaseGeometry], values: Sequence[int] | int, grid: Grid, fill: int = 0) -> np.ndarray:
    """(rows, cols) uint8 raster of ``geoms`` on ``grid``: a pixel whose centre lies in geometry i
    takes ``values[i]`` (one value for all when an int; a later geometry wins), else ``fill``
    (rasterio's rasterize, fed :func:`_polygon_mappings`)."""
    values = [values] * len(geoms) if isinstance(values, int) else list(values)
    shapes = zip(_polygon_mappings(geoms), values, strict=True)
    return rasterize(shapes, out_shape=grid.shape, transform=grid.pixel_to_world, fill=fill, dtype="uint8")


def _polygon_mappings(geoms: Sequence[BaseGeometry]) -> list[Any]:
    """The geometries as rasterio takes them: each non-empty (multi)polygon as a GeoJSON-like
    ``MultiPolygon`` mapping built from its coordinate arrays in bulk, any other geometry as it is.

    The same coordinates as ``__geo_interface__`` gives, without walking every ring in Python
    (shapely's mapping took 0.3 s of the 0.5 s rasterio spent on the 34 lots of central Helsinki).
    """
    array = np.empty(len(geoms), dtype=object)
    array[:] = list(geoms)
    out: list[Any] = list(geoms)
    polygonal = np.isin(shapely.get_type_id(array), _POLYGONAL) & ~shapely.is_empty(array)
    index = np.flatnonzero(polygonal)
    parts, owner = shapely.get_parts(array[index], return_index=True)
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    xy, ring_of = shapely.get_coordinates(rings, return_index=True)
    ends = np.cumsum(np.bincount(ring_of, minlength=len(rings)))[:-1]
    polygons: list[list[list[list[float]]]] = [[] for _ in parts]
    for ring, p in zip(np.split(xy, ends), ring_part.tolist(), strict=True):
        polygons[p].append(ring.tolist())
    multi: list[list[Any]] = [[] for _ in index]
    for polygon, o in zip(polygons, owner.tolist(), strict=True):
        multi[o].append(polygon)
    for k, i in enumerate(index.tolist()):
        out[i] = {"type": "MultiPolygon", "coordinates": multi[k]}
    return out


def rasterize_site(
    site: Site, config: SiteConfig, standing: tuple[np.ndarray, np.ndarray] | None = None
) -> Masks:
    """Class raster and masks of ``site`` (see the module docstring for the rules).

    Parameters
    ----------
    site, config
        The site and how to rasterise it.
    standing
        ((n, 2) centres [m], (n,) crown radii [m]) of the trees kept standing: pixels whose centre
        lies within a crown are neither editable nor plantable.
    """
    grid = site_grid(site, config)
    lot = burn([site.lot], 1, grid) > 0
    classes = np.where(lot, CLASS_ID["grass"], CLASS_ID["context"]).astype(np.uint8)
    shapes = sorted(
        ((r.footprint, CLASS_ID[r.cls]) for r in site.regions if r.cls in CLASS_ID),
        key=lambda s: s[1],
    )
    if shapes:
        burnt = burn([g for g, _ in shapes], [v for _, v in shapes], grid, fill=255)
        classes = np.where(burnt != 255, burnt, classes)
    classes[~lot & (classes == CLASS_ID["grass"])] = CLASS_ID["context"]
    crowns = _crown_discs(grid, standing)
    editable = lot & (classes == CLASS_ID["grass"]) & ~crowns
    exclusion = ~lot | np.isin(classes, _EXCLUDED_IDS)
    planting = editable & _clear_of_setbacks(classes, lot, grid.resolution_m, config)
    return Masks(
        grid=grid,
        classes=classes,
        lot=lot,
        editable=editable,
        planting=planting,
        exclusion=exclusion,
        paths=classes == CLASS_ID["path"],
        standing=crowns,
    )


def _crown_discs(grid: Grid, standing: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """(rows, cols) bool: pixel centres within a standing crown, ‖p − x_i‖ ≤ r_i."""
    crowns = np.zeros(grid.shape, dtype=bool)
    if standing is None or not len(standing[0]):
        return crowns
    discs = shapely.buffer(shapely.points(np.asarray(standing[0], dtype=float)), np.asarray(standing[1]))
    return burn(list(discs), 1, grid) > 0


def _clear_of_setbacks(classes: np.ndarray, lot: np.ndarray, res_m: float, config: SiteConfig) -> np.ndarray:
    """Pixels of the lot's box farther than each class's setback from it, and from the lot edge
    (outside the box: True; nothing is editable there).

    One distance transform per distinct setback value: d(p) = min over pixels q of the classes
    with that setback of ‖p − q‖·r; clear where d > setback. Each is computed on the lot's box
    grown by the setback's reach, which holds every q within the setback of the box, so that
    ``d > setback`` is decided exactly as on the whole raster.
    """
    clear = np.ones(classes.shape, dtype=bool)
    by_value: dict[float, list[int]] = {}
    for cls, setback in config.setbacks_m.items():
        by_value.setdefault(float(setback), []).append(CLASS_ID[cls])
    by_value.setdefault(config.lot_edge_setback_m, [])
    for setback_m, ids in by_value.items():
        window = mask_window(lot, reach_px(setback_m, res_m)) if setback_m > 0 else None
        if window is None:
            continue
        obstacle = np.isin(classes[window], ids)
        if setback_m == config.lot_edge_setback_m:
            obstacle |= ~lot[window]
        clear[window] &= distance_px(obstacle) * res_m > setback_m
    return clear


def palette_array() -> tuple[tuple[str, ...], np.ndarray]:
    """(names, (k, 3) uint8 sRGB colours) of the palette, in a fixed order."""
    names = tuple(PALETTE_RGB)
    return names, np.array([PALETTE_RGB[n] for n in names], dtype=np.uint8)


def conditioning_image(masks: Masks) -> np.ndarray:
    """(rows, cols, 3) uint8 sRGB picture of the class raster in :data:`PALETTE_RGB`, the standing
    crowns drawn over every class but buildings (a crown seen from above covers a path)."""
    lut = np.array([PALETTE_RGB[name] for name in REGION_CLASSES], dtype=np.uint8)
    image = lut[masks.classes]
    image[masks.standing & (masks.classes != CLASS_ID["building"])] = PALETTE_RGB["existing_tree"]
    return image
