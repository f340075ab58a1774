"""Frozen per-stage configurations with every default in one place.

Units are in the field names. The tag → class table (with default building heights and path and
road widths) lives in :mod:`greenscapes.site.classes`; this module holds the choices of a run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

#: What a design does with the lot's mapped trees (``natural=tree`` nodes and ``tree_row`` ways):
#: ``keep`` them standing (drawn, scored, never planted over), ``remove`` them (drawn on the site
#: pictures as mapped, left out of the scene, their ground plantable), or ``ignore`` the mapping.
ExistingTrees = Literal["keep", "remove", "ignore"]
EXISTING_TREE_MODES: tuple[str, ...] = ("keep", "remove", "ignore")

#: Setback [m] of a tree centre from each region class (distance from the pixel centre to the
#: nearest pixel of that class). Trunks stay >= 1 m from path edges; crowns need clearance from
#: building walls (2 m keeps a young crown off the facade); roads, kerbs and parking need room for
#: root barriers; water edges and pitch lines keep a mowing strip.
DEFAULT_SETBACKS_M: Mapping[str, float] = MappingProxyType(
    {
        "building": 2.0,
        "road": 1.5,
        "path": 1.0,
        "water": 1.0,
        "plaza": 0.5,
        "pitch": 1.0,
        "parking": 1.0,
    }
)


@dataclass(frozen=True, slots=True)
class SiteConfig:
    """How a site is cut out of a file and rasterised.

    Attributes
    ----------
    margin_m
        Context kept around the lot's bounding box [m]: buildings and roads out to this distance
        matter for shade, views and noise.
    max_size_px
        With ``resolution_m`` unset, the resolution is chosen so that the longer side of
        lot + margin fits in this many pixels: ``r = ceil_mm(L / max_size_px)``.
    resolution_m
        Pixel size [m/px]; overrides ``max_size_px`` when set.
    setbacks_m
        Distance [m] a planting centre keeps from each excluded class (see ``DEFAULT_SETBACKS_M``).
    lot_edge_setback_m
        Distance [m] a planting centre keeps from the lot boundary.
    existing_trees
        The lot's mapped trees: ``keep`` (default; a designer never plants on a standing tree),
        ``remove`` or ``ignore`` (see :data:`ExistingTrees`).
    """

    margin_m: float = 50.0
    max_size_px: int = 1024
    resolution_m: float | None = None
    setbacks_m: Mapping[str, float] = field(default_factory=lambda: DEFAULT_SETBACKS_M)
    lot_edge_setback_m: float = 1.0
    existing_trees: ExistingTrees = "keep"
