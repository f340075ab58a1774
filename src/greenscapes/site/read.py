"""One entry point for every input format: all of a file, or what one site of it needs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.site.features import ReadResult
from greenscapes.site.geojson import read_geojson
from greenscapes.site.lot import LotSpec
from greenscapes.site.osm import read_osm
from greenscapes.site.sniff import Format, sniff_format
from greenscapes.site.window import KEEP_PAD_M, read_window, site_box_deg


def read_features(path: Path) -> ReadResult:
    """Read an OSM XML / PBF or GeoJSON file, whichever its content is (see :mod:`.sniff`)."""
    return _read_whole(path, sniff_format(path))


def read_site_features(path: Path, spec: LotSpec, margin_m: float) -> ReadResult:
    """The features the site of lot ``spec`` with ``margin_m`` needs, for :func:`~.site.build_site`.

    An OSM PBF file (a downloaded city) is read lot-aware (:func:`~.window.read_window`): Python
    sees what the lot needs, the rest is skipped in C++ and numpy, which still scan the file once
    (about 40 ms per MB). GeoJSON and OSM XML are read whole.

    Raises
    ------
    InputError
        The file cannot be read, or (PBF) no lot matches ``spec``.
    """
    fmt = sniff_format(path)
    if fmt == "pbf":
        return read_window(path, spec, margin_m)
    return _read_whole(path, fmt)


def _read_whole(path: Path, fmt: Format) -> ReadResult:
    if fmt == "geojson":
        return read_geojson(path)
    return read_osm(path, fmt)


class FeatureIndex:
    """The features of a file read once, and the window of each site cut from them.

    A district's lots share one read (``greenscapes batch``): the window of a lot is the features
    whose lon/lat bounds meet the lot's site box widened by :data:`~.window.KEEP_PAD_M` (as
    :func:`~.window.read_window` keeps them), in file order, so that
    :func:`~.site.build_site` sees what it sees after a read of its own.
    """

    def __init__(self, read: ReadResult) -> None:
        self.read = read
        self._tree = shapely.STRtree([f.geometry for f in read.features])

    def window(self, lot_lonlat: BaseGeometry, margin_m: float) -> ReadResult:
        """The features the site of the lot ``lot_lonlat`` (EPSG:4326) with ``margin_m`` needs."""
        box = shapely.box(*site_box_deg(lot_lonlat, margin_m, KEEP_PAD_M))
        hits = np.sort(self._tree.query(box))
        features = tuple(self.read.features[i] for i in hits.tolist())
        return ReadResult(path=self.read.path, features=features, warnings=self.read.warnings)
