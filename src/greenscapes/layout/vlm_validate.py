"""Validation of VLM replies: edited images, JSON boxes, dots and viewpoints.

Edited image (:func:`check_edit`): decoded (PNG, JPEG, WebP …) and converted to RGB (alpha
dropped); its size must equal the conditioning image's (a wrong size is rejected, never resized:
resampling would move crowns and blur the palette). Every pixel is snapped to its nearest palette
colour in CIELAB (CIE76 ΔE*ab, by extraction's table: :func:`~greenscapes.layout.extract.palette_index`,
exact to within 3); the reply is rejected when more than ``max_off_palette_fraction``
of the pixels lie farther than ``palette_delta_e`` from every palette colour (a photo-like
render, shading, texture). Non-editable pixels (everything but the lot's grass) whose snapped
colour differs from the conditioning image are counted (``changed_fraction`` = their share of
the non-editable pixels) and restored; above ``max_changed_fraction`` the reply is rejected (the
model redrew the site). An edit that paints no canopy on the grass is rejected too.

JSON (:func:`parse_json`): the text, without Markdown code fences, must parse. A list of items
may come bare or as the only list in an object (``{"boxes": [...]}``: OpenAI JSON mode returns
objects). Invalid items are dropped and counted; the reply is rejected when none is valid or more
than ``MAX_DROPPED_FRACTION`` of them are invalid. Coordinates are Gemini's 0–1000 of the image
sent, origin top-left: pixel = value·size/1000.

- Boxes ``{"box_2d": [ymin, xmin, ymax, xmax], "label"}``: as
  :func:`~greenscapes.layout.extract.instances_from_boxes` (values outside 0–1000, i.e. outside
  the image, make an item invalid).
- Dots ``{"point": [y, x], "label", "size"}``: ``size`` is the crown diameter in the 0–1000 units
  of the image width; centre = the point, radius = size·cols/2000 px.
- Viewpoints ``{"point": [y, x], "azimuth_deg"}``: the azimuth clockwise from image up (north:
  the raster is north-up), taken modulo 360°. A point off the path network is snapped to the
  nearest path pixel centre within ``snap_m``, else dropped; fewer than ``min_viewpoints`` left
  means the reply is not used (the path-network viewpoints take over).
"""

from __future__ import annotations

import io
import json
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image, UnidentifiedImageError
from scipy.ndimage import distance_transform_edt

from greenscapes.errors import InputError
from greenscapes.layout.extract import box_label, instances_from_boxes, palette_index
from greenscapes.layout.instances import Instances
from greenscapes.layout.vlm_retry import ReplyError
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.raster import Masks, palette_array
from greenscapes.viewpoint import Viewpoints

#: A list reply is rejected when more than this fraction of its items is invalid.
MAX_DROPPED_FRACTION = 0.2
_FENCE = re.compile(r"^\s*```[a-zA-Z]*\s*\n?(.*?)\n?\s*```\s*$", re.DOTALL)


@dataclass(frozen=True, slots=True)
class EditLimits:
    """Tolerances of :func:`check_edit` (see the module docstring).

    Attributes
    ----------
    max_changed_fraction
        Largest share of non-editable pixels the edit may change (they are restored).
    max_off_palette_fraction
        Largest share of pixels farther than ``palette_delta_e`` from every palette colour.
    palette_delta_e
        CIE76 ΔE*ab radius of a palette colour (extraction's own ``max_delta_e``).
    """

    max_changed_fraction: float = 0.02
    max_off_palette_fraction: float = 0.05
    palette_delta_e: float = 20.0


@dataclass(frozen=True)
class EditCheck:
    """An accepted edit: the snapped, restored image and the figures that accepted it."""

    image: np.ndarray
    mode: str
    changed_fraction: float
    off_palette_fraction: float
    canopy_fraction: float

    def to_json(self) -> dict[str, Any]:
        """The validation figures for the manifest."""
        return {
            "mode": self.mode,
            "changed_fraction": round(self.changed_fraction, 6),
            "off_palette_fraction": round(self.off_palette_fraction, 6),
            "canopy_fraction": round(self.canopy_fraction, 6),
        }


def decode_image(data: bytes) -> tuple[np.ndarray, str]:
    """(rows, cols, 3) uint8 RGB of an encoded image and its original mode."""
    try:
        with Image.open(io.BytesIO(data)) as img:
            return np.asarray(img.convert("RGB")), img.mode
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise ReplyError(f"the image does not decode ({type(exc).__name__})") from None


def check_edit(data: bytes, base: np.ndarray, editable: np.ndarray, limits: EditLimits) -> EditCheck:
    """Validate an edited conditioning image (see the module docstring).

    Parameters
    ----------
    data
        The encoded image of the reply.
    base
        (rows, cols, 3) uint8 conditioning image that was sent.
    editable
        (rows, cols) bool: the pixels the edit may change.
    limits
        The tolerances.

    Raises
    ------
    ReplyError
        Undecodable, of the wrong size, off the palette, changed outside the grass, or without
        any canopy; the message holds the figure and its limit.
    """
    rgb, mode = decode_image(data)
    if rgb.shape != base.shape:
        raise ReplyError(
            f"the edited image is {rgb.shape[1]}×{rgb.shape[0]} px, the site raster {base.shape[1]}×"
            f"{base.shape[0]} px"
        )
    names, colours = palette_array()
    index = palette_index(rgb, math.inf)  # the nearest colour, to snap to
    off = float(np.mean(palette_index(rgb, limits.palette_delta_e) < 0))
    if off > limits.max_off_palette_fraction:
        raise ReplyError(
            f"{off:.1%} of the pixels are off the palette (limit {limits.max_off_palette_fraction:.1%})"
        )
    snapped = colours[index].astype(np.uint8)
    fixed = ~editable
    changed = float(np.mean(np.any(snapped[fixed] != base[fixed], axis=1))) if fixed.any() else 0.0
    if changed > limits.max_changed_fraction:
        raise ReplyError(
            f"the edit changed {changed:.1%} of the pixels outside the grass "
            f"(limit {limits.max_changed_fraction:.1%})"
        )
    snapped[fixed] = base[fixed]
    canopy = np.isin(index, [names.index(c) for c in PLANT_CLASSES]) & editable
    canopy_fraction = float(canopy.sum() / max(int(editable.sum()), 1))
    if canopy_fraction == 0.0:
        raise ReplyError("the edit painted no vegetation on the grass")
    return EditCheck(snapped, mode, changed, off, canopy_fraction)


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a (rows, cols, 3) uint8 image (lossless: the palette survives)."""
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    return buffer.getvalue()


def parse_json(text: str | None) -> Any:
    """The JSON value of a reply text, without Markdown code fences.

    Raises
    ------
    ReplyError
        No text, or text that is not (complete) JSON.
    """
    if not text or not text.strip():
        raise ReplyError("the reply holds no text")
    fenced = _FENCE.match(text)
    try:
        return json.loads(fenced.group(1) if fenced else text)
    except json.JSONDecodeError as exc:
        raise ReplyError(f"the reply is not valid JSON ({exc.msg} at character {exc.pos})") from None


def _items(value: Any, what: str) -> list[Any]:
    """The list of a reply: the value itself or the only list-valued field of an object."""
    if isinstance(value, dict):
        lists = [v for v in value.values() if isinstance(v, list)]
        if len(lists) == 1:
            return lists[0]
    if not isinstance(value, list):
        raise ReplyError(f"expected a JSON list of {what}, got {type(value).__name__}")
    return value


def _number(x: object) -> float | None:
    """A finite JSON number as float, else None."""
    if isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x):
        return float(x)
    return None


def _point(item: Any) -> tuple[float, float] | None:
    """(y, x) of an item's ``point`` in 0–1000, or None."""
    point = item.get("point") if isinstance(item, dict) else None
    if not (isinstance(point, list) and len(point) == 2):
        return None
    y, x = _number(point[0]), _number(point[1])
    if y is None or x is None or not (0 <= y <= 1000 and 0 <= x <= 1000):
        return None
    return y, x


def _accept(kept: int, total: int, what: str) -> None:
    if kept == 0 or total - kept > MAX_DROPPED_FRACTION * total:
        raise ReplyError(f"{total - kept} of {total} {what} are invalid")


def boxes_from_reply(value: Any, shape: tuple[int, int]) -> tuple[Instances, dict[str, int]]:
    """Instances (pixel space) from a box reply, and ``{"returned", "dropped"}``."""
    items = _items(value, "boxes")
    parts = []
    for item in items:
        try:
            parts.append(instances_from_boxes([item], shape, "reply"))
        except InputError:
            continue
    _accept(len(parts), len(items), "boxes")
    return Instances.concat(parts), {"returned": len(items), "dropped": len(items) - len(parts)}


def dots_from_reply(value: Any, shape: tuple[int, int]) -> tuple[Instances, dict[str, int]]:
    """Instances (pixel space) from a dot reply, and ``{"returned", "dropped"}``."""
    rows, cols = shape
    items = _items(value, "dots")
    found = []
    for item in items:
        point = _point(item)
        size = _number(item.get("size")) if isinstance(item, dict) else None
        cls = box_label(item.get("label")) if isinstance(item, dict) else None
        if point is None or cls is None or size is None or not 0 < size <= 1000:
            continue
        y, x = point
        found.append((cls, x * cols / 1000, y * rows / 1000, size * cols / 2000))
    _accept(len(found), len(items), "dots")
    arr = np.array(found, dtype=float)
    instances = Instances(arr[:, 0].astype(np.int64), arr[:, 1:3].copy(), arr[:, 3].copy())
    return instances, {"returned": len(items), "dropped": len(items) - len(found)}


@dataclass(frozen=True, slots=True)
class ViewpointRules:
    """How viewpoint replies are checked: snapping distance [m], fewest and most points kept."""

    snap_m: float = 3.0
    min_viewpoints: int = 4
    max_viewpoints: int = 8


def viewpoints_from_reply(
    value: Any, masks: Masks, rules: ViewpointRules
) -> tuple[Viewpoints, dict[str, int]]:
    """Viewpoints on the path network from a viewpoint reply, and the counts
    ``{"returned", "snapped", "dropped"}`` (see the module docstring).

    Raises
    ------
    ReplyError
        Not a list, or fewer than ``rules.min_viewpoints`` points left.
    """
    rows, cols = masks.grid.shape
    items = _items(value, "viewpoints")
    if not masks.paths.any():
        raise ReplyError("the site has no path pixels to stand on")
    distance_px, (near_r, near_c) = distance_transform_edt(~masks.paths, return_indices=True)
    snap_px = rules.snap_m / masks.grid.resolution_m
    uv, azimuth, snapped = [], [], 0
    for item in items:
        point = _point(item)
        az = _number(item.get("azimuth_deg")) if isinstance(item, dict) else None
        if point is None or az is None:
            continue
        r = min(int(point[0] * rows / 1000), rows - 1)
        c = min(int(point[1] * cols / 1000), cols - 1)
        if distance_px[r, c] > snap_px:
            continue
        snapped += int(distance_px[r, c] > 0)
        uv.append((near_c[r, c] + 0.5, near_r[r, c] + 0.5))
        azimuth.append(az % 360.0)
        if len(uv) == rules.max_viewpoints:
            break
    counts = {"returned": len(items), "snapped": snapped, "dropped": len(items) - len(uv)}
    if len(uv) < rules.min_viewpoints:
        need = rules.min_viewpoints
        raise ReplyError(f"only {len(uv)} of {len(items)} viewpoints lie on a path (need {need})")
    xy_m = masks.grid.pixel_to_world_xy(np.array(uv, dtype=float))
    return Viewpoints(xy_m=xy_m, azimuth_deg=np.array(azimuth)), counts
