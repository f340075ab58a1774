"""Legends, scale bars, north arrows and captions drawn with PIL, for the pictures a person reads.

The pure palette rasters (``site.png``, ``proposal.png``) never get any of this: they are read by
machines. Everything here draws onto an RGB :class:`PIL.Image.Image` in pixel units; nothing is
anti-aliased except the text, and the same inputs give the same pixels (PNG written without
metadata by :func:`save_png`).

Fonts: DejaVu Sans from matplotlib's data folder (found without importing matplotlib; it has Δ, ²,
− and ·), else Pillow's built-in font.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
from PIL import Image, ImageDraw, ImageFont

RGB = tuple[int, int, int]
Font = ImageFont.FreeTypeFont | ImageFont.ImageFont

WHITE: RGB = (255, 255, 255)
BLACK: RGB = (0, 0, 0)
TEXT: RGB = (25, 25, 25)
#: Outline of the proposed crowns.
OUTLINE: RGB = (20, 20, 20)
#: Viewpoint wedges.
VIEWPOINT: RGB = (230, 30, 30)
#: Existing (mapped) trees: crown ring and trunk dot (with a dark edge); in no palette, and apart
#: from the palette's ``existing_tree`` crown brown that the conditioning image may paint under them.
EXISTING_RING: RGB = (35, 20, 5)
EXISTING_TRUNK: RGB = (255, 236, 200)
#: Lot outline.
LOT_OUTLINE: RGB = (0, 0, 0)
#: Legend and caption background.
PANEL: RGB = (255, 255, 255)

#: Words for the region and plant classes (keys: the class names of
#: :data:`~greenscapes.site.classes.REGION_CLASSES` and
#: :data:`~greenscapes.plants.species.PLANT_CLASSES`).
CLASS_LABELS: dict[str, str] = {
    "context": "context (outside the lot)",
    "grass": "grass: lawn inside the lot",
    "wood_scrub": "wood, scrub, hedge (kept)",
    "pitch": "pitch, playground, track",
    "parking": "parking",
    "plaza": "plaza, square",
    "water": "water",
    "road": "road, rail",
    "path": "path, footway, cycleway",
    "building": "building",
    "existing_tree": "crown of a tree kept standing",
    "large_tree": "large tree",
    "small_tree": "small tree",
    "shrub": "shrub",
}
EXISTING_TREE_LABEL = "existing tree (mapped)"


def rgb(colour: Sequence[float] | np.ndarray) -> RGB:
    """An (r, g, b) tuple of ints from any three numbers."""
    return (round(float(colour[0])), round(float(colour[1])), round(float(colour[2])))


def class_label(name: str) -> str:
    """The words for a class name (its name with blanks when it has no entry)."""
    return CLASS_LABELS.get(name, name.replace("_", " "))


def _mpl_font_dir() -> Path | None:
    spec = importlib.util.find_spec("matplotlib")
    if spec is None or not spec.submodule_search_locations:
        return None
    folder = Path(next(iter(spec.submodule_search_locations))) / "mpl-data" / "fonts" / "ttf"
    return folder if folder.is_dir() else None


@lru_cache(maxsize=16)
def font(size: int, bold: bool = False) -> Font:
    """DejaVu Sans (bold) of ``size`` px, else Pillow's default font of that size."""
    folder = _mpl_font_dir()
    if folder is not None:
        path = folder / ("DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf")
        if path.is_file():
            return ImageFont.truetype(str(path), size)
    return ImageFont.load_default(size)


def text_width(text: str, f: Font) -> int:
    """Advance width [px] of one line of text."""
    return math.ceil(f.getlength(text))


Symbol = Literal["patch", "hatched", "crown", "existing_tree", "wedge", "line", "dashed", "star", "receiver"]


@dataclass(frozen=True, slots=True)
class Entry:
    """One legend row: a symbol in ``colour`` (with ``outline``) and its words."""

    label: str
    colour: RGB
    symbol: Symbol = "patch"
    outline: RGB = OUTLINE


#: Trunk-dot radius [px] of an existing tree.
TRUNK_PX = 3.5


def draw_existing_tree(draw: ImageDraw.ImageDraw, u: float, v: float, r: float) -> None:
    """A mapped tree: its crown as a dark ring (white halo outside) and its trunk as a light dot
    with a dark edge."""
    r = max(float(r), TRUNK_PX + 2.0)
    draw.ellipse((u - r - 1, v - r - 1, u + r + 1, v + r + 1), outline=WHITE, width=1)
    draw.ellipse((u - r, v - r, u + r, v + r), outline=EXISTING_RING, width=2)
    t = TRUNK_PX
    draw.ellipse((u - t, v - t, u + t, v + t), fill=EXISTING_TRUNK, outline=EXISTING_RING, width=1)


def draw_crown(draw: ImageDraw.ImageDraw, u: float, v: float, r: float, colour: RGB) -> None:
    """A proposed crown: a filled circle in its class colour, outlined, with a centre dot."""
    draw.ellipse((u - r, v - r, u + r, v + r), fill=colour, outline=OUTLINE, width=1)
    draw.point((u, v), fill=OUTLINE)


def draw_wedge(draw: ImageDraw.ImageDraw, u: float, v: float, azimuth_deg: float, size: float = 12.0) -> None:
    """A viewpoint: a red wedge from (u, v) along the azimuth (clockwise from north, image up)."""
    a = math.radians(float(azimuth_deg))
    tip = (u + 2 * size * math.sin(a), v - 2 * size * math.cos(a))
    left = (u + size * math.sin(a - 2.6), v - size * math.cos(a - 2.6))
    right = (u + size * math.sin(a + 2.6), v - size * math.cos(a + 2.6))
    draw.polygon([tip, left, right], fill=VIEWPOINT, outline=OUTLINE)


def dashed_polyline(
    draw: ImageDraw.ImageDraw, xy: np.ndarray, colour: RGB, width: int, dash: float = 8.0, gap: float = 5.0
) -> None:
    """A polyline (m, 2) drawn in dashes of ``dash`` px with ``gap`` px between them, by arc length
    (the line resampled every pixel); non-finite vertices break the line."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    ok = np.isfinite(pts).all(axis=1)
    step = np.where(ok[1:] & ok[:-1], np.hypot(*np.diff(np.where(ok[:, None], pts, 0.0), axis=0).T), np.nan)
    arc = np.concatenate([[0.0], np.cumsum(np.nan_to_num(step))])
    if len(pts) < 2 or arc[-1] <= 0:
        return
    s = np.arange(0.0, arc[-1] + 0.5, 1.0)
    seg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(pts) - 2)
    good = np.isfinite(step[seg])
    frac = np.where(good, (s - arc[seg]) / np.where(step[seg] > 0, step[seg], 1.0), 0.0)
    dense = pts[seg] + np.clip(frac, 0.0, 1.0)[:, None] * (pts[seg + 1] - pts[seg])
    on = good & ((s % (dash + gap)) < dash)
    # runs of consecutive "on" samples
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if b - a >= 2:
            draw.line([tuple(q) for q in dense[a:b].tolist()], fill=colour, width=width)


def polyline(draw: ImageDraw.ImageDraw, xy: np.ndarray, colour: RGB, width: int) -> None:
    """A polyline (m, 2); non-finite vertices break it into runs."""
    pts = np.asarray(xy, dtype=float)
    ok = np.isfinite(pts).all(axis=1)
    run: list[tuple[float, float]] = []
    for good, (x, y) in zip(ok, pts, strict=True):
        if good:
            run.append((float(x), float(y)))
            continue
        if len(run) > 1:
            draw.line(run, fill=colour, width=width, joint="curve")
        run = []
    if len(run) > 1:
        draw.line(run, fill=colour, width=width, joint="curve")


def draw_symbol(draw: ImageDraw.ImageDraw, entry: Entry, box: tuple[int, int, int, int]) -> None:
    """The legend symbol of ``entry`` inside ``box`` (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    r = 0.5 * min(x1 - x0, y1 - y0)
    s = entry.symbol
    if s == "patch":
        draw.rectangle(box, fill=entry.colour, outline=entry.outline)
    elif s == "hatched":
        draw.rectangle(box, fill=entry.colour, outline=entry.outline)
        for c in range(x0 + y0 + 3, x1 + y1, 5):  # "//": the lines x + y = c, clipped to the box
            xa, xb = max(x0, c - y1), min(x1, c - y0)
            if xa <= xb:
                draw.line([(xa, c - xa), (xb, c - xb)], fill=entry.outline, width=1)
    elif s == "crown":
        draw_crown(draw, cx, cy, r, entry.colour)
    elif s == "existing_tree":
        draw_existing_tree(draw, cx, cy, r - 1)
    elif s == "wedge":
        draw_wedge(draw, x0 + 2, cy, 90.0, size=0.45 * (x1 - x0))
    elif s == "line":
        draw.line([(x0, cy), (x1, cy)], fill=entry.outline, width=5)
        draw.line([(x0 + 1, cy), (x1 - 1, cy)], fill=entry.colour, width=3)
    elif s == "dashed":
        dashed_polyline(draw, np.array([[x0, cy], [x1, cy]]), entry.colour, 2, dash=6.0, gap=3.0)
    elif s == "star":
        pts = []
        for k in range(10):
            a = math.pi / 2 + k * math.pi / 5
            rr = r if k % 2 == 0 else 0.45 * r
            pts.append((cx + rr * math.cos(a), cy - rr * math.sin(a)))
        draw.polygon(pts, fill=entry.colour, outline=entry.outline)
    elif s == "receiver":
        q = 0.55 * r
        draw.ellipse((cx - q, cy - q, cx + q, cy + q), fill=entry.colour, outline=entry.outline)
    else:  # pragma: no cover - Symbol is a closed set
        raise ValueError(f"unknown legend symbol {s!r}")


Section = tuple[str | None, Sequence[Entry]]


def legend_panel(
    sections: Sequence[Section], size: int = 14, pad: int = 10, min_width: int = 0
) -> Image.Image:
    """A vertical legend: per section a bold heading (when not ``None``) and its rows."""
    f, fb = font(size), font(size, bold=True)
    row, sym = round(1.6 * size), round(1.3 * size)
    widths = [min_width - 2 * pad]
    height = pad
    for head, entries in sections:
        if head is not None:
            widths.append(text_width(head, fb))
            height += row
        for e in entries:
            widths.append(sym + 8 + text_width(e.label, f))
            height += row
        height += size // 2
    width = max(widths) + 2 * pad
    image = Image.new("RGB", (width, height + pad - size // 2), PANEL)
    draw = ImageDraw.Draw(image)
    y = pad
    for head, entries in sections:
        if head is not None:
            draw.text((pad, y + row // 2), head, font=fb, fill=TEXT, anchor="lm")
            y += row
        for e in entries:
            top = y + (row - sym) // 2
            draw_symbol(draw, e, (pad, top, pad + sym, top + sym))
            draw.text((pad + sym + 8, y + row // 2), e.label, font=f, fill=TEXT, anchor="lm")
            y += row
        y += size // 2
    return image


@lru_cache(maxsize=32)
def legend_strip(entries: tuple[Entry, ...], width: int, size: int = 11, pad: int = 6) -> Image.Image:
    """A horizontal legend ``width`` px wide, its rows wrapped to fit (cached: do not draw on it)."""
    f = font(size)
    row, sym, gap = round(1.5 * size), size, round(1.2 * size)
    lines: list[list[tuple[Entry, int]]] = [[]]
    x = pad
    for e in entries:
        w = sym + 4 + text_width(e.label, f)
        if lines[-1] and x + w > width - pad:
            lines.append([])
            x = pad
        lines[-1].append((e, w))
        x += w + gap
    image = Image.new("RGB", (width, 2 * pad + row * len(lines) - (row - size) // 2), PANEL)
    draw = ImageDraw.Draw(image)
    for k, line in enumerate(lines):
        x, cy = pad, pad + k * row + size // 2
        for e, w in line:
            draw_symbol(draw, e, (x, cy - sym // 2, x + sym, cy - sym // 2 + sym))
            draw.text((x + sym + 4, cy), e.label, font=f, fill=TEXT, anchor="lm")
            x += w + gap
    return image


def caption(
    lines: Sequence[str], width: int, size: int = 14, pad: int = 6, bold_first: bool = True
) -> Image.Image:
    """Lines of text on a white strip ``width`` px wide (the first bold)."""
    fonts = [font(size, bold=bold_first and i == 0) for i in range(len(lines))]
    row = round(1.35 * size)
    image = Image.new("RGB", (width, 2 * pad + row * len(lines)), PANEL)
    draw = ImageDraw.Draw(image)
    for i, (text, f) in enumerate(zip(lines, fonts, strict=True)):
        draw.text((pad, pad + i * row + row // 2), text, font=f, fill=TEXT, anchor="lm")
    return image


def pad(image: Image.Image, left: int = 0, top: int = 0, right: int = 0, bottom: int = 0) -> Image.Image:
    """``image`` with a margin of :data:`PANEL` around it."""
    out = Image.new("RGB", (image.width + left + right, image.height + top + bottom), PANEL)
    out.paste(image, (left, top))
    return out


def stack(parts: Sequence[Image.Image], background: RGB = PANEL) -> Image.Image:
    """Images one above the other, left-aligned, on ``background``."""
    width = max(p.width for p in parts)
    out = Image.new("RGB", (width, sum(p.height for p in parts)), background)
    y = 0
    for p in parts:
        out.paste(p, (0, y))
        y += p.height
    return out


def side_by_side(left: Image.Image, right: Image.Image, background: RGB = PANEL) -> Image.Image:
    """Two images side by side, top-aligned."""
    out = Image.new("RGB", (left.width + right.width, max(left.height, right.height)), background)
    out.paste(left, (0, 0))
    out.paste(right, (left.width, 0))
    return out


def nice_length_m(target_m: float) -> float:
    """The 1, 2 or 5 × 10^k metres nearest to ``target_m`` (> 0) in ratio."""
    if not (target_m > 0 and math.isfinite(target_m)):
        raise ValueError(f"scale-bar length must be positive, not {target_m}")
    k = math.floor(math.log10(target_m))
    candidates = [m * 10.0**e for e in (k, k + 1) for m in (1.0, 2.0, 5.0)]
    return min(candidates, key=lambda c: (abs(math.log(c / target_m)), c))


def _format_m(length_m: float) -> str:
    if length_m >= 1000:
        return f"{length_m / 1000:g} km"
    return f"{length_m:g} m"


def draw_scale_bar(
    draw: ImageDraw.ImageDraw, px_per_m: float, map_width_px: int, anchor: tuple[int, int], size: int = 13
) -> float:
    """A scale bar of a round length (≈ 1/5 of the map width) in two black-and-white halves, with
    its length in words, on a white box whose lower-left corner is ``anchor``; returns the length [m]."""
    length_m = nice_length_m(map_width_px / px_per_m / 5.0)
    bar = length_m * px_per_m
    f = font(size)
    label = _format_m(length_m)
    pad, h = 6, 7
    box_w = round(bar) + 2 * pad
    box_h = size + h + 3 * pad
    x0, y1 = anchor
    y0 = y1 - box_h
    draw.rectangle((x0, y0, x0 + box_w, y1), fill=PANEL, outline=(120, 120, 120))
    bx, by = x0 + pad, y1 - pad - h
    half = bar / 2
    draw.rectangle((bx, by, bx + half, by + h), fill=BLACK, outline=BLACK)
    draw.rectangle((bx + half, by, bx + bar, by + h), fill=WHITE, outline=BLACK)
    draw.text((bx, by - 3), "0", font=f, fill=TEXT, anchor="ld")
    draw.text((bx + bar, by - 3), label, font=f, fill=TEXT, anchor="rd")
    return length_m


def draw_north_arrow(draw: ImageDraw.ImageDraw, centre_top: tuple[int, int], size: int = 34) -> None:
    """An arrow pointing up (grid north of the north-up raster) with an "N" above it."""
    cx, top = centre_top
    f = font(round(0.45 * size), bold=True)
    w = 0.32 * size
    box = (cx - 0.55 * size, top, cx + 0.55 * size, top + 1.55 * size)
    draw.rectangle(box, fill=PANEL, outline=(120, 120, 120))
    ny = top + 0.28 * size
    draw.text((cx, ny), "N", font=f, fill=TEXT, anchor="mm")
    tip, base, notch = top + 0.55 * size, top + 1.45 * size, top + 1.2 * size
    draw.polygon([(cx, tip), (cx - w, base), (cx, notch)], fill=BLACK, outline=BLACK)
    draw.polygon([(cx, tip), (cx + w, base), (cx, notch)], fill=WHITE, outline=BLACK)


#: zlib level of the PNGs: 3 encodes about 1.5× faster than the default 6 for files ~10 % larger.
PNG_COMPRESS_LEVEL = 3


def scale_and_north(px_per_m: float, map_width_px: int, min_width: int = 0, pad: int = 10) -> Image.Image:
    """A strip with the scale bar (:func:`draw_scale_bar`, ≈ 1/5 of the map width) and the north
    arrow beside it, to sit beside or below a map rather than over it."""
    bar_px = nice_length_m(map_width_px / px_per_m / 5.0) * px_per_m
    arrow = 34
    width = max(min_width, round(bar_px) + 2 * 6 + 3 * pad + round(1.1 * arrow))
    height = round(1.55 * arrow) + 2 * pad
    image = Image.new("RGB", (width, height), PANEL)
    draw = ImageDraw.Draw(image)
    draw_scale_bar(draw, px_per_m, map_width_px, (pad, height - pad))
    draw_north_arrow(draw, (width - pad - round(0.55 * arrow), pad), size=arrow)
    return image


def save_png(image: Image.Image, path: Path) -> None:
    """Write a PNG without metadata (no time, no software): same pixels, same bytes."""
    image.save(Path(path), format="PNG", compress_level=PNG_COMPRESS_LEVEL)


@dataclass(frozen=True, slots=True)
class MapLayout:
    """A matplotlib map figure laid out by hand: the figure size [in] and, in figure fractions
    (left, bottom, width, height), the map axes and a colour bar at its right, as tall as the map."""

    size_in: tuple[float, float]
    map_rect: tuple[float, float, float, float]
    bar_rect: tuple[float, float, float, float]


def map_layout(
    extent: Sequence[float],
    map_width_in: float = 6.2,
    margins_in: tuple[float, float, float, float] = (0.8, 1.7, 1.0, 0.8),
    bar_gap_in: float = 0.2,
    bar_width_in: float = 0.22,
) -> MapLayout:
    """The layout of a north-up map of ``extent`` (x0, x1, y0, y1) [m] at equal scale on both axes:
    the map ``map_width_in`` wide and as high as the extent's aspect makes it (at most twice as high);
    ``margins_in`` (left, right, top, bottom) around it, the colour bar in the right margin."""
    x0, x1, y0, y1 = (float(v) for v in extent)
    aspect = (y1 - y0) / (x1 - x0) if x1 > x0 else 1.0
    w = map_width_in
    h = w * min(max(aspect, 0.1), 2.0)
    left, right, top, bottom = margins_in
    fw, fh = left + w + right, bottom + h + top
    return MapLayout(
        size_in=(fw, fh),
        map_rect=(left / fw, bottom / fh, w / fw, h / fh),
        bar_rect=((left + w + bar_gap_in) / fw, bottom / fh, bar_width_in / fw, h / fh),
    )


def save_figure(fig: Any, path: Path) -> None:
    """Render a matplotlib figure with Agg and write it as an RGB PNG without metadata
    (:func:`save_png`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    save_png(Image.fromarray(np.ascontiguousarray(rgba[..., :3])), path)
