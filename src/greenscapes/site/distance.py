"""Exact Euclidean distance transforms of the site rasters, each on the window that decides it.

:func:`distance_px` is Meijster, Roerdink and Hesselink's linear-time exact algorithm (2000) in
integer arithmetic: the squared distance k from a pixel centre to the nearest target pixel centre
is an exact integer, and the distance is √k, so it equals scipy's ``distance_transform_edt`` of
the complement bit for bit, whichever of several equidistant targets either finds. A distance in
metres is √k·r (r the pixel size), the same bits as scipy's with ``sampling=r`` when r is a power
of two (the batch's 0.5 m) and within an ulp of them otherwise.

A raster's distances are needed near its lot only, so each is computed on a window
(:func:`mask_window`) that provably gives the whole raster's values where they are used:

- the distance to the nearest target, for the pixels of a box whose one-pixel ring is all target
  (the box around the lot's free pixels, with the obstacles around them): a target outside the box
  is never nearer than the ring pixel it projects to, so the window's distances are exact in it;
- whether a pixel lies within a distance d of a target (a setback), for the pixels of a box: the
  box grown by ⌈d/r⌉ + 1 pixels holds every target within d of it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: A window of a raster: (rows, cols) slices.
Window = tuple[slice, slice]


@njit(cache=True)
def _squared_distance(target: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """(rows, cols) int64 squared distance [px²] to the nearest True pixel of ``target``
    (Meijster et al. 2000: column scans, then the lower envelope of each row's parabolas)."""
    h, w = target.shape
    far = h + w  # farther than any pixel: its square exceeds every true squared distance
    g = np.empty((h, w), np.int64)
    for c in range(w):
        g[0, c] = 0 if target[0, c] else far
    for r in range(1, h):
        for c in range(w):
            g[r, c] = 0 if target[r, c] else g[r - 1, c] + 1
    for r in range(h - 2, -1, -1):
        for c in range(w):
            if g[r + 1, c] + 1 < g[r, c]:
                g[r, c] = g[r + 1, c] + 1
    out = np.empty((h, w), np.int64)
    s = np.empty(w, np.int64)
    t = np.empty(w, np.int64)
    for r in range(h):
        row = g[r]
        q = 0
        s[0] = 0
        t[0] = 0
        for u in range(1, w):
            while q >= 0 and (t[q] - s[q]) ** 2 + row[s[q]] ** 2 > (t[q] - u) ** 2 + row[u] ** 2:
                q -= 1
            if q < 0:
                q = 0
                s[0] = u
            else:
                first = 1 + (u * u - s[q] * s[q] + row[u] ** 2 - row[s[q]] ** 2) // (2 * (u - s[q]))
                if first < w:
                    q += 1
                    s[q] = u
                    t[q] = first
        for u in range(w - 1, -1, -1):
            out[r, u] = (u - s[q]) ** 2 + row[s[q]] ** 2
            if u == t[q]:
                q -= 1
    return out


def distance_px(target: np.ndarray) -> np.ndarray:
    """(rows, cols) float64 distance [px] from each pixel centre to the nearest pixel centre of
    ``target`` (0 on it; ∞ everywhere when ``target`` has no pixel): scipy's
    ``distance_transform_edt(~target)``, exactly (module docstring)."""
    target = np.ascontiguousarray(target, dtype=np.bool_)
    if not target.any():
        return np.full(target.shape, np.inf)
    return np.sqrt(_squared_distance(target).astype(np.float64))


def mask_window(mask: np.ndarray, grow_px: int) -> Window | None:
    """The bounding box of ``mask``'s pixels grown by ``grow_px`` on every side and clipped to
    the raster; None when ``mask`` has no pixel."""
    rows = np.flatnonzero(mask.any(axis=1))
    if not len(rows):
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (slice(max(int(rows[0]) - grow_px, 0), min(int(rows[-1]) + 1 + grow_px, h)),
            slice(max(int(cols[0]) - grow_px, 0), min(int(cols[-1]) + 1 + grow_px, w)))  # fmt: skip


def reach_px(distance_m: float, resolution_m: float) -> int:
    """Pixels a window grows by to hold every pixel centre within ``distance_m`` of it."""
    return math.ceil(distance_m / resolution_m) + 1


def distance_to_obstacles_px(obstacle: np.ndarray) -> np.ndarray:
    """(rows, cols) float64 distance [px] from each pixel centre off ``obstacle`` to the nearest
    obstacle pixel centre, the pixels around the raster counting as obstacles; 0 on obstacles.

    Computed on the free pixels' box with its one-pixel ring (module docstring): the ring is
    obstacle, inside the raster or beyond its edge.
    """
    h, w = obstacle.shape
    out = np.zeros((h, w))
    padded = np.pad(obstacle, 1, constant_values=True)
    window = mask_window(~padded, 1)
    if window is None:
        return out
    d = distance_px(padded[window])
    r0, c0 = window[0].start - 1, window[1].start - 1  # the window's corner on the raster
    a, b = max(r0, 0), min(window[0].stop - 1, h)
    e, f = max(c0, 0), min(window[1].stop - 1, w)
    out[a:b, e:f] = d[a - r0 : b - r0, e - c0 : f - c0]
    return out
