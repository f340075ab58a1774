"""The record every reader returns: a tagged geometry in EPSG:4326, and the skip counts."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.site.classes import Kind


@dataclass(frozen=True, slots=True)
class Feature:
    """One tagged feature of an input file.

    Attributes
    ----------
    ref
        ``"node/1"``, ``"way/2"``, ``"relation/3"`` (OSM) or the GeoJSON feature id.
    kind
        ``"area"``, ``"line"`` or ``"point"``.
    tags
        OSM tags (GeoJSON: the string-valued properties).
    geometry
        Shapely geometry in EPSG:4326 (lon, lat): (Multi)Polygon, (Multi)LineString or Point.
    """

    ref: str
    kind: Kind
    tags: Mapping[str, str]
    geometry: BaseGeometry


@dataclass(frozen=True, slots=True)
class ReadResult:
    """What a reader found: the features and, per reason, how many it skipped or repaired."""

    path: Path
    features: tuple[Feature, ...]
    warnings: Counter[str] = field(default_factory=Counter)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle the geometries as one WKB array (one call to :func:`shapely.to_wkb`, exact: WKB
        holds the doubles), not one ``__reduce__`` per geometry: a batch sends every lot's window
        of features to a worker, and per-geometry pickling was 0.4 s of central Helsinki's 34."""
        geometries = np.array([f.geometry for f in self.features], dtype=object)
        columns = ([f.ref for f in self.features], [f.kind for f in self.features],
                   [f.tags for f in self.features], shapely.to_wkb(geometries))  # fmt: skip
        return _unpickle_read_result, (self.path, columns, self.warnings)


def _unpickle_read_result(path: Path, columns: tuple[Any, ...], warnings: Counter[str]) -> ReadResult:
    """The inverse of :meth:`ReadResult.__reduce__`."""
    refs, kinds, tags, wkb = columns
    geometries = shapely.from_wkb(wkb).tolist()
    features = tuple(map(Feature, refs, kinds, tags, geometries))
    return ReadResult(path, features, warnings)
