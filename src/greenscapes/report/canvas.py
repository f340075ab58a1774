"""North-up maps in metres drawn with PIL: a map of an extent at one scale, fields sampled onto it,
axes with ticks in metres, colour bars with their words, and matplotlib's colour maps (looked up in
its registry: no figure is made, so only the ``matplotlib`` package itself is imported).

Map pixel (u, v) covers x ∈ [x0 + u/s, x0 + (u+1)/s), y ∈ (y1 − (v+1)/s, y1 − v/s] for s pixels
per metre; a field is sampled at the map pixel centres (nearest cell), so it keeps its own cells'
values exactly and NaN where it has none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw

from greenscapes.report.legend import PANEL, RGB, TEXT, font, nice_length_m, text_width

#: Frame and tick colour.
AXIS_RGB: RGB = (40, 40, 40)


@lru_cache(maxsize=8)
def colormap_lut(name: str) -> np.ndarray:
    """(256, 3) uint8 sRGB table of a matplotlib colour map (``"viridis"``, ``"plasma"``, …)."""
    from matplotlib import colormaps

    rgba = colormaps[name](np.linspace(0.0, 1.0, 256))
    lut = np.round(np.asarray(rgba)[:, :3] * 255.0).astype(np.uint8)
    lut.flags.writeable = False
    return lut


def colorize(values: np.ndarray, lut: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    """(…, 3) uint8 colours of ``values`` on [vmin, vmax] (clipped; NaN → the lowest colour)."""
    span = vmax - vmin if vmax > vmin else 1.0
    t = np.nan_to_num((np.asarray(values, dtype=float) - vmin) / span, nan=0.0)
    return lut[np.clip((t * 255.0 + 0.5).astype(np.int64), 0, 255)]


@dataclass(frozen=True, slots=True)
class MetreMap:
    """A north-up map of ``extent`` (x0, x1, y0, y1) [m] at ``px_per_m``, ``size`` (w, h) pixels."""

    extent: tuple[float, float, float, float]
    px_per_m: float
    size: tuple[int, int]

    @classmethod
    def fit(cls, extent: Sequence[float], width_px: int, max_height_px: int | None = None) -> MetreMap:
        """The map of ``extent`` ``width_px`` wide (narrower when it would be taller than
        ``max_height_px``)."""
        x0, x1, y0, y1 = (float(v) for v in extent)
        s = width_px / (x1 - x0)
        if max_height_px is not None and (y1 - y0) * s > max_height_px:
            s = max_height_px / (y1 - y0)
        return cls((x0, x1, y0, y1), s, (max(1, round((x1 - x0) * s)), max(1, round((y1 - y0) * s))))

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """(n, 2) metres → (n, 2) continuous map pixel coordinates (u right, v down)."""
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        x0, _, _, y1 = self.extent
        return np.column_stack([(xy[:, 0] - x0) * self.px_per_m, (y1 - xy[:, 1]) * self.px_per_m])

    def sample(self, field: np.ndarray, extent: Sequence[float], origin: str = "upper") -> np.ndarray:
        """(h, w) float: ``field`` (ny, nx) covering ``extent`` (x0, x1, y0, y1), row 0 at the top
        (``origin="upper"``) or at the bottom (``"lower"``), at the map pixel centres; NaN outside."""
        f = np.asarray(field, dtype=float)
        ny, nx = f.shape
        fx0, fx1, fy0, fy1 = (float(v) for v in extent)
        w, h = self.size
        x0, _, _, y1 = self.extent
        x = x0 + (np.arange(w) + 0.5) / self.px_per_m
        y = y1 - (np.arange(h) + 0.5) / self.px_per_m
        col = np.floor((x - fx0) / (fx1 - fx0) * nx).astype(np.int64)
        row_from_bottom = np.floor((y - fy0) / (fy1 - fy0) * ny).astype(np.int64)
        row = ny - 1 - row_from_bottom if origin == "upper" else row_from_bottom
        ok_c, ok_r = (col >= 0) & (col < nx), (row >= 0) & (row < ny)
        out = f[np.clip(row, 0, ny - 1)[:, None], np.clip(col, 0, nx - 1)[None, :]]
        out[~(ok_r[:, None] & ok_c[None, :])] = np.nan
        return out


def _minus(text: str) -> str:
    return text.replace("-", "−")


def tick_values(lo: float, hi: float, target: int = 5) -> np.ndarray:
    """Round tick values (multiples of a 1-2-5 step, about ``target`` of them) within [lo, hi]."""
    if not hi > lo:
        return np.array([lo])
    step = nice_length_m((hi - lo) / target)
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return np.arange(first, last + 1) * step


def tick_label(value: float, step: float | None = None) -> str:
    """A tick value in words, with as many decimals as the tick ``step`` needs (none given: no
    trailing zeros), a true minus sign and thousands separated by a comma."""
    if step is not None and step > 0:
        decimals = max(0, -math.floor(math.log10(step) + 1e-9))
        if abs(value) < 0.5 * 10.0**-decimals:
            value = 0.0
        return _minus(f"{value:,.{decimals}f}")
    if abs(value) < 1e-12:
        return "0"
    if abs(value) >= 1000 and float(value).is_integer():
        return _minus(f"{value:,.0f}")
    return _minus(f"{value:.6g}")


def _labels(ticks: np.ndarray) -> list[str]:
    step = float(np.min(np.diff(ticks))) if len(ticks) > 1 else None
    return [tick_label(float(v), step) for v in ticks]


def with_axes(
    picture: Image.Image,
    mm: MetreMap,
    xlabel: str = "x east [m]",
    ylabel: str = "y north [m]",
    size: int = 12,
) -> tuple[Image.Image, tuple[int, int]]:
    """The map framed, with ticks and labels in metres below and to the left; returns the picture
    and the offset of the map inside it."""
    f = font(size)
    x0, x1, y0, y1 = mm.extent
    xt, yt = tick_values(x0, x1), tick_values(y0, y1)
    xl, yl = _labels(xt), _labels(yt)
    left = max(text_width(t, f) for t in yl) + 2 * size + 12
    bottom = 2 * size + 18
    top, right = size // 2 + 2, size
    w, h = mm.size
    out = Image.new("RGB", (left + w + right, top + h + bottom), PANEL)
    out.paste(picture, (left, top))
    draw = ImageDraw.Draw(out)
    draw.rectangle((left - 1, top - 1, left + w, top + h), outline=AXIS_RGB)
    for v, text in zip(xt, xl, strict=True):
        u = left + (v - x0) * mm.px_per_m
        draw.line([(u, top + h), (u, top + h + 5)], fill=AXIS_RGB)
        draw.text((u, top + h + 7), text, font=f, fill=TEXT, anchor="mt")
    for v, text in zip(yt, yl, strict=True):
        y = top + (y1 - v) * mm.px_per_m
        draw.line([(left - 6, y), (left - 1, y)], fill=AXIS_RGB)
        draw.text((left - 8, y), text, font=f, fill=TEXT, anchor="rm")
    draw.text((left + w / 2, top + h + bottom - 2), xlabel, font=f, fill=TEXT, anchor="md")
    label = _text_image(ylabel, size).rotate(90, expand=True)
    out.paste(label, (2, top + (h - label.height) // 2))
    return out, (left, top)


def _text_image(text: str, size: int, bold: bool = False) -> Image.Image:
    """Lines of text (separated by newlines) on :data:`PANEL`, left-aligned."""
    f = font(size, bold)
    lines = text.split("\n")
    row = round(1.3 * size)
    image = Image.new("RGB", (max(text_width(t, f) for t in lines) + 4, row * len(lines)), PANEL)
    draw = ImageDraw.Draw(image)
    for i, line in enumerate(lines):
        draw.text((2, i * row + row // 2), line, font=f, fill=TEXT, anchor="lm")
    return image


def _wrapped(text: str, size: int, length_px: int) -> Image.Image:
    """The words of a vertical colour bar, turned, broken in two at a comma or a bracket when they
    are longer than the bar."""
    image = _text_image(text, size)
    if image.width > length_px:
        cut = max(text.rfind(", ", 0, len(text) * 2 // 3), text.rfind(" (", 0, len(text) * 2 // 3))
        if cut > 0:
            head, tail = text[:cut].rstrip(","), text[cut:].lstrip(", ")
            image = _text_image(f"{head}\n{tail}", size)
    return image.rotate(90, expand=True)


def colour_bar(
    lut: np.ndarray,
    vmin: float,
    vmax: float,
    length_px: int,
    label: str,
    vertical: bool = True,
    thickness_px: int = 18,
    size: int = 12,
    ticks: np.ndarray | None = None,
) -> tuple[Image.Image, int]:
    """A colour bar of ``lut`` from ``vmin`` to ``vmax`` with round ticks and its words (the unit in
    the words); vertical (low at the bottom, words on the right, turned) or horizontal (words below).

    Returns the picture and the offset [px] of the bar's start inside it (down for a vertical bar,
    right for a horizontal one), to line the bar up with its map.
    """
    f = font(size)
    ticks = tick_values(vmin, vmax) if ticks is None else np.asarray(ticks, dtype=float)
    names = _labels(ticks)
    ramp = lut[np.round(np.linspace(0, 255, length_px)).astype(np.int64)]
    span = vmax - vmin if vmax > vmin else 1.0
    pos = (ticks - vmin) / span * (length_px - 1)
    m = size // 2 + 2  # room for the end ticks' words
    if vertical:
        bar = np.repeat(ramp[::-1, None, :], thickness_px, axis=1)
        words = _wrapped(label, size, length_px)
        tick_w = max(text_width(t, f) for t in names)
        height = max(length_px + 2 * m, words.height)
        out = Image.new("RGB", (thickness_px + 8 + tick_w + 6 + words.width, height), PANEL)
        out.paste(Image.fromarray(np.ascontiguousarray(bar)), (0, m))
        draw = ImageDraw.Draw(out)
        draw.rectangle((0, m - 1, thickness_px - 1, m + length_px), outline=AXIS_RGB)
        for p, text in zip(pos, names, strict=True):
            y = m + length_px - 1 - p
            draw.line([(thickness_px - 1, y), (thickness_px + 4, y)], fill=AXIS_RGB)
            draw.text((thickness_px + 7, y), text, font=f, fill=TEXT, anchor="lm")
        out.paste(words, (thickness_px + 8 + tick_w + 6, max(0, m + (length_px - words.height) // 2)))
        return out, m
    bar = np.repeat(ramp[None, :, :], thickness_px, axis=0)
    x = max(m, max(text_width(t, f) for t in names) // 2 + 2)
    out = Image.new("RGB", (length_px + 2 * x, thickness_px + 2 * round(1.4 * size) + 8), PANEL)
    out.paste(Image.fromarray(np.ascontiguousarray(bar)), (x, 0))
    draw = ImageDraw.Draw(out)
    draw.rectangle((x - 1, 0, x + length_px, thickness_px - 1), outline=AXIS_RGB)
    for p, text in zip(pos, names, strict=True):
        draw.line([(x + p, thickness_px - 1), (x + p, thickness_px + 4)], fill=AXIS_RGB)
        draw.text((x + p, thickness_px + 6), text, font=f, fill=TEXT, anchor="mt")
    draw.text((x + length_px / 2, out.height - 2), label, font=f, fill=TEXT, anchor="md")
    return out, x


def boundary(mask: np.ndarray, width: int = 1) -> np.ndarray:
    """Pixels of ``mask`` with a 4-neighbour outside it (grown inwards to ``width`` pixels)."""
    inside = np.asarray(mask, dtype=bool)
    edge = np.zeros_like(inside)
    core = inside.copy()
    for _ in range(max(1, width)):
        shrunk = core.copy()
        shrunk[1:] &= core[:-1]
        shrunk[:-1] &= core[1:]
        shrunk[:, 1:] &= core[:, :-1]
        shrunk[:, :-1] &= core[:, 1:]
        edge |= core & ~shrunk
        core = shrunk
    return edge


def hatch(shape: tuple[int, int], spacing: int = 9, width: float = 1.5) -> np.ndarray:
    """(h, w) bool diagonal "//" lines (rising to the right) ``spacing`` px apart."""
    h, w = shape
    d = (np.arange(w)[None, :] + np.arange(h)[:, None]) % spacing
    return d < width


def smooth_level_mask(field: np.ndarray, level: float, mm: MetreMap, extent: Sequence[float]) -> np.ndarray:
    """(h, w) bool: where the bilinear interpolation of a cell-centred ``field`` (ny, nx), row 0 at
    the bottom, covering ``extent``, is at least ``level`` — its boundary is the contour line."""
    f = np.asarray(field, dtype=float)
    ny, nx = f.shape
    fx0, fx1, fy0, fy1 = (float(v) for v in extent)
    w, h = mm.size
    x0, _, _, y1 = mm.extent
    x = x0 + (np.arange(w) + 0.5) / mm.px_per_m
    y = y1 - (np.arange(h) + 0.5) / mm.px_per_m
    cx = np.clip((x - fx0) / (fx1 - fx0) * nx - 0.5, 0, nx - 1)
    cy = np.clip((y - fy0) / (fy1 - fy0) * ny - 0.5, 0, ny - 1)
    ix, iy = np.minimum(cx.astype(np.int64), max(nx - 2, 0)), np.minimum(cy.astype(np.int64), max(ny - 2, 0))
    tx, ty = (cx - ix)[None, :], (cy - iy)[:, None]
    jx, jy = np.minimum(ix + 1, nx - 1), np.minimum(iy + 1, ny - 1)
    a = f[iy[:, None], ix[None, :]]
    b = f[iy[:, None], jx[None, :]]
    c = f[jy[:, None], ix[None, :]]
    d = f[jy[:, None], jx[None, :]]
    value = (1 - ty) * ((1 - tx) * a + tx * b) + ty * ((1 - tx) * c + tx * d)
    return value >= level
