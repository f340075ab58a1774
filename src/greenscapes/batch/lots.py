"""Which lots of a district a batch designs: ``--lots`` tags, ``--bbox`` and ``--min-area``.

A lot is an area feature carrying one of the ``--lots`` tags (``key=value``) whose representative
point (:func:`shapely.point_on_surface`) lies in ``--bbox`` and whose area is at least
``--min-area``. Areas are measured in one transverse Mercator frame of the whole district (the UTM
zone of its centre, :class:`~greenscapes.geo.LocalFrame`): within a district the scale error is
well under 0.1 %, so the ranking and the cut-off do not depend on a lot's own frame (each lot's
site still has its own, and ``summary.csv`` reports the area measured there).

Lots nested in a larger selected lot (a ``landuse=grass`` inside a park) would be planted twice:
a lot that has more than :data:`NESTED_FRACTION` of its area inside larger selected lots is not
designed, and its row in ``summary.csv`` says ``skipped`` and names the largest of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from greenscapes.errors import ConfigError, InputError
from greenscapes.geo import LocalFrame
from greenscapes.site.features import Feature, ReadResult

#: The default ``--lots``: parks, gardens and grass areas.
DEFAULT_LOT_TAGS = "leisure=park,leisure=garden,landuse=grass"
#: The default ``--min-area`` [m²]: smaller areas are verges and traffic islands.
DEFAULT_MIN_AREA_M2 = 500.0
#: A lot more than this fraction of whose area lies in larger selected lots is skipped.
NESTED_FRACTION = 0.5

Bbox = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class LotQuery:
    """What ``--lots``, ``--bbox`` and ``--min-area`` ask for.

    Attributes
    ----------
    tags
        (key, value) pairs; an area with any of them is a candidate.
    bbox_deg
        (west, south, east, north) [°] or None (the whole file).
    min_area_m2
        Smallest lot area [m²].
    """

    tags: tuple[tuple[str, str], ...]
    bbox_deg: Bbox | None = None
    min_area_m2: float = DEFAULT_MIN_AREA_M2

    @classmethod
    def parse(cls, tags: str, bbox: str | None, min_area_m2: float) -> LotQuery:
        """The query of the option texts.

        Raises
        ------
        ConfigError
            A tag that is not ``key=value``, a bbox that is not four numbers W,S,E,N with W < E,
            S < N within the lon/lat range, or a negative area.
        """
        pairs = []
        for item in tags.split(","):
            key, _, value = (s.strip() for s in item.partition("="))
            if not key or not value:
                raise ConfigError(f"--lots {tags!r}: expected key=value pairs, e.g. {DEFAULT_LOT_TAGS}")
            pairs.append((key, value))
        if not math.isfinite(min_area_m2) or min_area_m2 < 0:
            raise ConfigError(f"--min-area must be >= 0 m², got {min_area_m2}")
        return cls(tuple(pairs), None if bbox is None else parse_bbox(bbox), min_area_m2)

    def describe(self) -> str:
        """One line for messages: the tags, the bbox and the area cut-off."""
        where = "" if self.bbox_deg is None else f" in bbox {','.join(f'{v:g}' for v in self.bbox_deg)}"
        tags = ",".join(f"{k}={v}" for k, v in self.tags)
        return f"{tags}{where} of at least {self.min_area_m2:g} m²"


def parse_bbox(text: str) -> Bbox:
    """``"W,S,E,N"`` [°] → (west, south, east, north).

    Raises
    ------
    ConfigError
        Not four finite numbers, or not W < E, S < N within [−180, 180] × [−90, 90].
    """
    try:
        w, s, e, n = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(
            f"--bbox {text!r}: expected W,S,E,N in degrees, e.g. 24.93,60.16,24.96,60.18"
        ) from None
    finite = all(math.isfinite(v) for v in (w, s, e, n))
    if not (finite and -180 <= w < e <= 180 and -90 <= s < n <= 90):
        raise ConfigError(f"--bbox {text!r}: expected W < E within ±180° and S < N within ±90°")
    return w, s, e, n


@dataclass(frozen=True, slots=True)
class LotChoice:
    """A candidate lot: its feature, its district-frame area and, if skipped, why."""

    feature: Feature
    area_m2: float
    skipped: str | None = None

    @property
    def lot_id(self) -> str:
        """The OSM reference, ``way/ID`` or ``relation/ID``."""
        return self.feature.ref

    @property
    def name(self) -> str | None:
        """The ``name`` tag."""
        return self.feature.tags.get("name")


def district_frame(geometries: list[BaseGeometry]) -> LocalFrame:
    """The local frame of the centre of the lots' common bounds."""
    x0, y0, x1, y1 = shapely.total_bounds(np.array(geometries, dtype=object))
    return LocalFrame.for_lonlat(0.5 * (x0 + x1), 0.5 * (y0 + y1))


def select_lots(read: ReadResult, query: LotQuery) -> list[LotChoice]:
    """The lots of ``read`` that ``query`` selects, by id (``relation/…`` before ``way/…``,
    each by number), nested ones marked ``skipped`` (module docstring).

    Raises
    ------
    InputError
        No area of the file matches the query.
    """
    tags = set(query.tags)
    found = [f for f in read.features if f.kind == "area" and any(t in tags for t in f.tags.items())]
    if query.bbox_deg is not None and found:
        box = shapely.box(*query.bbox_deg)
        inside = shapely.contains(box, shapely.point_on_surface([f.geometry for f in found]))
        found = [f for f, ok in zip(found, inside, strict=True) if ok]
    if not found:
        raise InputError(f"{read.path}: no lot matches --lots {query.describe()}")
    frame = district_frame([f.geometry for f in found])
    local = frame.to_local(np.array([f.geometry for f in found], dtype=object))
    areas = shapely.area(local)
    large = areas >= query.min_area_m2
    if not large.any():
        raise InputError(f"{read.path}: no lot matches --lots {query.describe()} "
                         f"(the largest match has {areas.max():.0f} m²)")  # fmt: skip
    order = sorted(np.flatnonzero(large).tolist(), key=lambda i: (-areas[i], found[i].ref))
    kept: list[int] = []
    choices = []
    for i in order:
        skipped = _nested_in(local, areas, kept, i)
        if skipped is None:
            kept.append(i)
        choices.append(LotChoice(found[i], float(areas[i]), None if skipped is None else
                                 f"within {found[skipped].ref}, a larger lot of this batch"))  # fmt: skip
    return sorted(choices, key=lambda c: lot_sort_key(c.lot_id))


def _nested_in(local: np.ndarray, areas: np.ndarray, kept: list[int], i: int) -> int | None:
    """The largest kept lot that overlaps lot ``i`` when more than :data:`NESTED_FRACTION` of
    ``i`` lies in the kept lots, else None."""
    if not kept:
        return None
    others = local[kept]
    touching = np.flatnonzero(shapely.intersects(others, local[i]))
    if not len(touching):
        return None
    covered = shapely.intersection(local[i], shapely.union_all(others[touching])).area
    return kept[int(touching[0])] if covered > NESTED_FRACTION * areas[i] else None


def lot_sort_key(lot_id: str) -> tuple[str, int]:
    """The order of lots in every merged output: by OSM type, then by id as a number."""
    kind, _, number = lot_id.partition("/")
    return kind, int(number) if number.isdigit() else -1


def lot_folder_name(lot_id: str) -> str:
    """The folder of a lot: ``way/123`` → ``way-123``."""
    return lot_id.replace("/", "-").replace(":", "-")
