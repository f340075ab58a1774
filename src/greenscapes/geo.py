"""Coordinate frames: the lot's UTM zone, the local metric frame and the raster transform T.

World frame: metres, x east, y north, in the UTM zone of the lot centroid, shifted so that the
lot centroid is the origin (float32 geometry stays exact). EPSG:4326 is the exchange frame.
T is one north-up affine map world → pixel; every pixel ↔ metre conversion goes through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import pyproj
import shapely
from affine import Affine
from shapely.geometry.base import BaseGeometry

pyproj.network.set_network_enabled(False)

G = TypeVar("G", bound=BaseGeometry)


def utm_epsg(lon_deg: float, lat_deg: float) -> int:
    """EPSG code of the WGS 84 UTM zone that contains (lon, lat): 326zz north of the equator
    (φ ≥ 0), 327zz south of it, zone zz = ⌊(λ + 180°)/6°⌋ + 1 (60 at λ = 180°), the regular zones
    (EPSG's areas of use for these CRSs; computed, as a query of PROJ's database takes 60 ms)."""
    zone = min(int((lon_deg + 180.0) // 6.0) + 1, 60)
    return (32600 if lat_deg >= 0 else 32700) + zone


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """The lot's metric frame: UTM zone ``epsg`` shifted by ``origin_xy_m``.

    local = utm − origin. ``to_local`` / ``to_lonlat`` convert shapely geometries or arrays.
    """

    epsg: int
    origin_xy_m: tuple[float, float]

    @classmethod
    def for_lonlat(cls, lon_deg: float, lat_deg: float) -> LocalFrame:
        """Frame in the UTM zone of (lon, lat) with its origin at that point."""
        epsg = utm_epsg(lon_deg, lat_deg)
        x, y = _transformer(4326, epsg).transform(lon_deg, lat_deg)
        return cls(epsg=epsg, origin_xy_m=(float(x), float(y)))

    @property
    def crs(self) -> str:
        """The CRS as an authority string, e.g. ``"EPSG:32635"``."""
        return f"EPSG:{self.epsg}"

    def lonlat_to_local(self, lon_deg: np.ndarray, lat_deg: np.ndarray) -> np.ndarray:
        """(n,) lon/lat arrays → (n, 2) local metres."""
        x, y = _transformer(4326, self.epsg).transform(lon_deg, lat_deg)
        return np.column_stack([np.asarray(x) - self.origin_xy_m[0], np.asarray(y) - self.origin_xy_m[1]])

    def local_to_lonlat(self, xy_m: np.ndarray) -> np.ndarray:
        """(n, 2) local metres → (n, 2) lon/lat degrees."""
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        lon, lat = _transformer(self.epsg, 4326).transform(
            xy[:, 0] + self.origin_xy_m[0], xy[:, 1] + self.origin_xy_m[1]
        )
        return np.column_stack([lon, lat])

    def to_local(self, geom: G) -> G:
        """Shapely geometry in EPSG:4326 → local metres."""
        return shapely.transform(geom, lambda c: self.lonlat_to_local(c[:, 0], c[:, 1]))

    def to_lonlat(self, geom: G) -> G:
        """Shapely geometry in local metres → EPSG:4326."""
        return shapely.transform(geom, self.local_to_lonlat)


def _transformer(src_epsg: int, dst_epsg: int) -> pyproj.Transformer:
    """The transformer between two EPSG codes, built once per process (building one costs more
    than transforming a lot's coordinates)."""
    key = (src_epsg, dst_epsg)
    if key not in _TRANSFORMERS:
        _TRANSFORMERS[key] = pyproj.Transformer.from_crs(src_epsg, dst_epsg, always_xy=True)
    return _TRANSFORMERS[key]


_TRANSFORMERS: dict[tuple[int, int], pyproj.Transformer] = {}


_EDGE_TOLERANCE_PX = 1e-9


@dataclass(frozen=True, slots=True)
class Grid:
    """A north-up raster over the local frame.

    Attributes
    ----------
    transform
        T, world (local metres) → pixel: ``u = (x − x0)/r``, ``v = (y0 − y)/r`` with (x0, y0) the
        top-left corner and r the resolution. Pixel (col, row) covers u ∈ [col, col+1).
    width_px, height_px
        Raster size.
    """

    transform: Affine
    width_px: int
    height_px: int

    @classmethod
    def covering(cls, bounds_m: tuple[float, float, float, float], resolution_m: float) -> Grid:
        """Smallest grid with pixel size ``resolution_m`` whose extent covers ``bounds_m``."""
        minx, miny, maxx, maxy = bounds_m
        width = max(1, math.ceil((maxx - minx) / resolution_m - 1e-9))
        height = max(1, math.ceil((maxy - miny) / resolution_m - 1e-9))
        t = Affine(
            1.0 / resolution_m, 0.0, -minx / resolution_m, 0.0, -1.0 / resolution_m, maxy / resolution_m
        )
        return cls(transform=t, width_px=width, height_px=height)

    @property
    def resolution_m(self) -> float:
        """Pixel size [m]."""
        return 1.0 / self.transform.a

    @property
    def pixel_to_world(self) -> Affine:
        """T⁻¹, pixel (u, v) → local metres; what rasterio calls the transform of a raster."""
        return ~self.transform

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (self.height_px, self.width_px)

    def world_to_pixel(self, xy_m: np.ndarray) -> np.ndarray:
        """(n, 2) local metres → (n, 2) continuous pixel coordinates (u, v)."""
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        t = self.transform
        return np.column_stack([t.a * xy[:, 0] + t.b * xy[:, 1] + t.c, t.d * xy[:, 0] + t.e * xy[:, 1] + t.f])

    def pixel_to_world_xy(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) continuous pixel coordinates → (n, 2) local metres (T⁻¹)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        t = self.pixel_to_world
        return np.column_stack([t.a * uv[:, 0] + t.b * uv[:, 1] + t.c, t.d * uv[:, 0] + t.e * uv[:, 1] + t.f])

    def pixel_index(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) integer indices of the pixels containing the points (may be out of range).

        A point within 1e-9 px of a pixel edge goes to the pixel after the edge; this absorbs
        the rounding of ``a·x + c`` for points exactly on an edge.
        """
        return self.pixel_index_px(self.world_to_pixel(xy_m))

    def pixel_index_px(self, uv_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the pixels containing continuous pixel coordinates (u, v), with the edge
        rule of :meth:`pixel_index`."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2) + _EDGE_TOLERANCE_PX
        return np.floor(uv[:, 1]).astype(np.int64), np.floor(uv[:, 0]).astype(np.int64)

    def mask_polygon(self, mask: np.ndarray) -> shapely.Geometry:
        """The true pixels of a (h, w) mask as one (multi)polygon in local metres, the pixel squares
        merged (rasterio's ``features.shapes`` with T⁻¹)."""
        from rasterio.features import shapes

        found = shapes(mask.astype(np.uint8), mask=mask, transform=self.pixel_to_world)
        polys = [shapely.geometry.shape(g) for g, v in found if v]
        return shapely.union_all(polys) if polys else shapely.Polygon()

    def lookup(self, raster: np.ndarray, xy_m: np.ndarray, outside: Any = 0) -> np.ndarray:
        """(n,) the values of ``raster`` (shape :attr:`shape`) at the pixels containing the points
        (:meth:`pixel_index`), ``outside`` for points off the raster or not finite."""
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        finite = np.isfinite(xy).all(axis=1)
        uv = self.world_to_pixel(np.where(finite[:, None], np.clip(xy, -1e12, 1e12), 0.0))
        uv[~finite] = np.nan
        return self.lookup_px(raster, uv, outside)

    def lookup_px(self, raster: np.ndarray, uv_px: np.ndarray, outside: Any = 0) -> np.ndarray:
        """:meth:`lookup` at continuous pixel coordinates (u, v)."""
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        finite = np.isfinite(uv).all(axis=1)
        rows, cols = self.pixel_index_px(np.where(finite[:, None], np.clip(uv, -1e12, 1e12), -1.0))
        inside = finite & (rows >= 0) & (rows < self.height_px) & (cols >= 0) & (cols < self.width_px)
        out = np.full(len(uv), outside, dtype=raster.dtype)
        out[inside] = raster[rows[inside], cols[inside]]
        return out


def default_resolution_m(bounds_m: tuple[float, float, float, float], max_size_px: int) -> float:
    """Resolution [m/px] so that the longer side of ``bounds_m`` fits in ``max_size_px``.

    r = ⌈1000·L/N⌉/1000 (rounded up to the millimetre), L the longer side, N = ``max_size_px``.
    """
    minx, miny, maxx, maxy = bounds_m
    longer = max(maxx - minx, maxy - miny)
    return math.ceil(1000.0 * longer / max_size_px) / 1000.0
