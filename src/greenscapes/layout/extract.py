"""Vegetation instances from a top-down proposal image, or from a VLM's JSON boxes.

A proposal paints crowns as filled discs in the canopy colours of
:data:`~greenscapes.site.raster.PALETTE_RGB`. Extraction (:func:`extract_instances`):

1. **Classify** every pixel by its nearest palette colour in CIELAB (CIE76 ΔE*ab, over all palette
   colours); canopy if that colour is a canopy class and ΔE ≤ ``max_delta_e``. Holes of at most
   ``hole_px`` pixels in a class (colour noise, JPEG speckle) are filled.
2. **Distance**: d(p) = Euclidean distance from pixel centre p to the nearest pixel centre outside
   p's crown class; a pixel touching another canopy class is a boundary too (d = 0), so one
   transform serves all classes. Pixels given as ``unknown`` (off the editable grass: nothing can
   be painted there) are not outside: a crown clipped by a path keeps its true centre as peak.
3. **Split touching crowns**: the regional maxima of d (3×3 plateaus) seed a watershed of −d
   restricted to the canopy mask (pixels flooded across a class boundary are dropped). Basins A, B
   of one class are merged, in order of decreasing saddle s = max over adjacent pixel pairs of
   min(d_p, d_q), when s ≥ ``saddle_ratio``·min(peak_A, peak_B) and their peaks lie closer than
   ``merge_span``·(r̂_A + r̂_B)/2 (r̂ = peak − ½), or closer than ``peak_min_distance_px``.
4. **Crowns meeting in a triangle** have their EDT maximum between them. A region covered less
   than ``min_coverage`` by its marker's disc (radius = peak) is re-read by ray votes: each
   boundary pixel casts a ray from the crown edge along its inward normal (gradient of the mask
   smoothed with σ = 1 px) and votes where the ray stops being an inscribed radius (d − ½ < ρ − 1),
   i.e. at the centre of the largest inscribed disc touching the edge there. A candidate (3×3
   vote maximum) needs votes ≥ ``vote_support``·0.85·2πr (a full circle's boundary pixels) from
   ≥ ``vote_sectors`` of 8 directions (a neck is voted from two sides only); candidates are taken
   by decreasing votes, ≥ max(``peak_min_distance_px``, (r_i + r_j)/2) apart; ≥ 2 replace the region.
5. **Instances**: a crown alone in its connected component gets its region's bounding-box centre
   and radius ¼(width + height) (METHODS.md). For a crown split from its neighbours the box is
   cut short (centre bias ≈ r/8 per neighbour), so centre = the marker (centroid of the EDT
   plateau, or of the votes) and radius = the marker's d (nearest pixel outside ≈ r for a disc
   painted as pixel centres within r) or the mean ray length. Radii < ``min_radius_px`` are dropped.

Limits: crowns under ≈ 2.5 px radius in overlapping rows or clumps are under-split (the neck is
under a pixel deep); JPEG with 4:2:0 chroma subsampling smears crowns under ≈ 4 px (send PNG);
crowns with an axis ratio below ≈ 0.75 may be read as two.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy import ndimage as ndi
from skimage.color import rgb2lab
from skimage.segmentation import watershed

from greenscapes.errors import InputError
from greenscapes.layout.instances import Instances
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.raster import palette_array

_BITS = 6  # LUT over 64³ sRGB cells: ΔE error of a cell centre ≤ 2.9, ≪ the 30 between palette colours
_SECTORS = 8
_LABELS = {**{c: c for c in PLANT_CLASSES}, "tree": "large_tree", "bush": "shrub", "hedge": "shrub"}


@dataclass(frozen=True, slots=True)
class ExtractionConfig:
    """Parameters of :func:`extract_instances` (the steps are in the module docstring).

    Attributes
    ----------
    min_radius_px
        Instances with a smaller radius are noise and dropped.
    max_delta_e
        A pixel farther than this (CIE76) from its nearest palette colour is unclassified.
    peak_min_distance_px
        Markers closer than this are one crown whatever the saddle (below the 3.2 px spacing of
        2 px shrubs in a row; the radius-scaled rule is ``merge_span``).
    saddle_ratio, merge_span
        Basins are one crown if saddle ≥ ``saddle_ratio``·lower peak and their peaks are closer
        than ``merge_span``·mean radius. Equal discs at centre distance D have saddle/peak ≈
        √(1 − D²/4r²) (0.66 at D = 1.5r); a hedge's ridge is nearly flat, but its crowns ≥ 1.5r apart.
    hole_px
        Holes of at most this many pixels in a class are filled.
    min_coverage
        Regions covered less than this by their marker's disc are re-read by ray votes.
    vote_support, vote_sectors
        A ray-vote centre needs this fraction of a full circle's votes, from this many of 8 sectors.
    """

    min_radius_px: float = 1.5
    max_delta_e: float = 20.0
    peak_min_distance_px: int = 2
    saddle_ratio: float = 0.8
    merge_span: float = 1.5
    hole_px: int = 4
    min_coverage: float = 0.75
    vote_support: float = 0.3
    vote_sectors: int = 3


@cache
def _palette_lut(max_delta_e: float) -> np.ndarray:
    """(64³,) int8: the nearest palette colour of each quantised sRGB cell (at its centre), −1 if
    farther than ``max_delta_e`` from every palette colour.

    Kept in the on-disk cache of :mod:`greenscapes.cache` (kind ``palette_lut``; 0.3 s to compute,
    1 ms to read), keyed by the palette, ``max_delta_e``, this module's code and the numerical
    environment."""
    from greenscapes.cache import Key, entry_path, load_arrays, numeric_environment, save_arrays

    names, colours = palette_array()
    entry = entry_path(
        Key("palette_lut")
        .sources(__file__)
        .value("environment", numeric_environment(("numpy", "scikit-image")))
        .value("palette", [list(names), np.asarray(colours).tolist(), float(max_delta_e), _BITS])
    )
    stored = (load_arrays(entry) or {}).get("lut")
    if stored is not None and stored.shape == (1 << 3 * _BITS,) and stored.dtype == np.int8:
        return stored
    lut = _compute_palette_lut(np.asarray(colours), max_delta_e)
    save_arrays(entry, {"lut": lut})
    return lut


def _compute_palette_lut(colours: np.ndarray, max_delta_e: float) -> np.ndarray:
    """:func:`_palette_lut` computed."""
    step = 256 >> _BITS
    levels = np.arange(1 << _BITS) * step + (step - 1) / 2
    cube = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(1, -1, 3)
    lab, pal = rgb2lab(cube / 255.0)[0], rgb2lab(colours[None] / 255.0)[0]
    de2 = (lab**2).sum(axis=1)[:, None] - 2 * lab @ pal.T + (pal**2).sum(axis=1)  # ‖lab − pal‖²
    return np.where(de2.min(axis=1) <= max_delta_e**2, de2.argmin(axis=1), -1).astype(np.int8)


def palette_index(image: np.ndarray, max_delta_e: float) -> np.ndarray:
    """(rows, cols) int8 index into :func:`~greenscapes.site.raster.palette_array` of each pixel's
    nearest palette colour (CIE76 ΔE*ab, exact to within 3), −1 where it is farther than
    ``max_delta_e`` (``inf``: always the nearest)."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise InputError(f"a proposal image must be (rows, cols, 3) uint8 RGB, got {img.shape} {img.dtype}")
    q = (img >> (8 - _BITS)).astype(np.int32)
    return _palette_lut(float(max_delta_e))[(q[..., 0] << 2 * _BITS) | (q[..., 1] << _BITS) | q[..., 2]]


@cache
def _canopy_of_palette() -> np.ndarray:
    """Per palette colour, plus a last entry for −1 (no colour): its canopy class or −1."""
    names, _ = palette_array()
    return np.array([PLANT_CLASSES.index(n) if n in PLANT_CLASSES else -1 for n in names] + [-1], np.int8)


def classify_pixels(image: np.ndarray, max_delta_e: float = 20.0) -> np.ndarray:
    """(rows, cols) int8 class of each pixel of a (rows, cols, 3) uint8 sRGB image.

    The index into :data:`~greenscapes.plants.species.PLANT_CLASSES` where the nearest of *all*
    palette colours (CIE76 ΔE*ab in CIELAB) is a canopy colour at most ``max_delta_e`` away, −1
    elsewhere: a pixel nearest to grass is not canopy. Looked up in a table over 64³ RGB cells
    (built once), so ΔE is exact to within 3 (palette colours are ≥ 30 apart).
    """
    return _canopy_of_palette()[palette_index(image, max_delta_e)]


def _adjacent(a: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Views of all horizontally and vertically adjacent pixel pairs of ``a``: [(left, right), (up, down)]."""
    return [(a[:, :-1], a[:, 1:]), (a[:-1], a[1:])]


def _vote_centres(
    d: np.ndarray, inside: np.ndarray, region: np.ndarray, bad: np.ndarray, cfg: ExtractionConfig
) -> list[tuple[int, float, float, float]]:
    """Step 4: ray-vote crown centres [(region, u, v, r)] in the regions flagged by ``bad``."""
    rows, cols = d.shape
    smooth = ndi.gaussian_filter(inside.astype(np.float32), 1.0, truncate=3.0)
    rr, cc = np.nonzero((d == 1) & bad[region])
    ny = smooth[np.minimum(rr + 1, rows - 1), cc] - smooth[np.maximum(rr - 1, 0), cc]
    nx = smooth[rr, np.minimum(cc + 1, cols - 1)] - smooth[rr, np.maximum(cc - 1, 0)]
    norm = np.hypot(nx, ny)
    ok = norm > 1e-6
    rr, cc, ny, nx = rr[ok], cc[ok], ny[ok] / norm[ok], nx[ok] / norm[ok]
    y0, x0 = rr - 0.5 * ny, cc - 0.5 * nx  # the crown edge, half a pixel outward
    rho = np.full(len(rr), 0.5)
    live, step = np.arange(len(rr)), 0.5
    while len(live):
        step += 0.5
        dv = ndi.map_coordinates(d, [y0[live] + step * ny[live], x0[live] + step * nx[live]], order=1)
        live = live[dv - 0.5 >= step - 1.0]
        rho[live] = step
    vy, vx = y0 + rho * ny, x0 + rho * nx
    iy = np.clip(np.rint(vy), 0, rows - 1).astype(np.intp)
    ix = np.clip(np.rint(vx), 0, cols - 1).astype(np.intp)
    votes = np.bincount(iy * cols + ix, minlength=rows * cols).reshape(rows, cols).astype(np.float32)
    votes = ndi.uniform_filter(votes, 3, mode="constant") * 9
    support = votes / (0.85 * 2 * np.pi * np.maximum(d - 0.5, 1.0))
    pr, pc = np.nonzero(bad[region] & (support >= cfg.vote_support) & (votes == ndi.maximum_filter(votes, 3)))
    cand = np.zeros((rows, cols), np.int32)
    cand[pr, pc] = np.arange(1, len(pr) + 1)
    own = ndi.maximum_filter(cand, 3)[iy, ix]  # the candidate whose 3×3 window holds each vote
    n = len(pr) + 1
    sectors = np.zeros(n, np.int64)
    sector = np.floor((np.arctan2(ny, nx) / np.pi + 1) * _SECTORS / 2).astype(np.int64) % _SECTORS
    np.bitwise_or.at(sectors, own, 1 << sector)
    count = np.maximum(np.bincount(own, minlength=n), 1)
    mu, mv, mr = (np.bincount(own, w, n) / count for w in (vx + 0.5, vy + 0.5, rho))
    found: list[tuple[int, float, float, float]] = []
    for i in np.argsort(-votes[pr, pc], kind="stable"):
        k, reg = i + 1, int(region[pr[i], pc[i]])
        if int(sectors[k]).bit_count() >= cfg.vote_sectors and all(
            g != reg or np.hypot(u - mu[k], v - mv[k]) >= max(cfg.peak_min_distance_px, (r + mr[k]) / 2)
            for g, u, v, r in found
        ):
            found.append((reg, float(mu[k]), float(mv[k]), float(mr[k])))
    return found


def _class_distance(labels: np.ndarray, unknown: np.ndarray, hole_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Fill small holes of each class in place (step 1); return d and the crown-interior mask (step 2).

    ``unknown`` pixels (off the editable grass, where nothing can be painted) that are not canopy
    count as unknown, not as background: d is the distance to the nearest pixel known to be
    free, so a crown clipped by a path keeps its distance peak, equal to its radius, at its true
    centre.
    """
    for c in range(len(PLANT_CLASSES)):
        holes, n = ndi.label(labels != c)
        small = np.bincount(holes.ravel(), minlength=n + 1) <= hole_px
        small[0] = False
        labels[small[holes]] = c
    canopy = labels >= 0
    inside = canopy.copy()
    for (a, b), (ia, ib) in zip(_adjacent(labels), _adjacent(inside), strict=True):
        contact = (a != b) & (a >= 0) & (b >= 0)
        ia &= ~contact
        ib &= ~contact
    d = ndi.distance_transform_edt(inside | (unknown & ~canopy))
    return np.where(canopy, d, 0.0).astype(np.float32), inside


def _basins(d: np.ndarray, labels: np.ndarray, cfg: ExtractionConfig) -> tuple[np.ndarray, ...]:
    """Step 3: (region image, per region: class, marker (u, v), peak d, split from a neighbour)."""
    marks, m = ndi.label((d > 0) & (d == ndi.maximum_filter(d, size=3)), structure=np.ones((3, 3)))
    ws = watershed(-d, marks, mask=labels >= 0)
    rr, cc = np.nonzero(marks)
    ids = marks[rr, cc]
    count = np.maximum(np.bincount(ids, minlength=m + 1), 1)[:, None]
    pos = np.stack([np.bincount(ids, cc + 0.5, m + 1), np.bincount(ids, rr + 0.5, m + 1)], axis=1) / count
    peak = np.zeros(m + 1, np.float32)
    np.maximum.at(peak, ids, d[rr, cc])
    cls = np.full(m + 1, -1, np.int8)
    cls[ids] = labels[rr, cc]
    ws[labels != cls[ws]] = 0  # flooded across a class boundary
    keys, sads = [], []
    for (a, b), (da, db) in zip(_adjacent(ws), _adjacent(d), strict=True):
        s = (a != b) & (a > 0) & (cls[a] == cls[b])
        keys.append(np.minimum(a[s], b[s]).astype(np.int64) * (m + 1) + np.maximum(a[s], b[s]))
        sads.append(np.minimum(da[s], db[s]))
    key, sad = np.concatenate(keys), np.concatenate(sads)
    order = np.lexsort((-sad, key))  # per basin pair, the highest saddle first
    first = np.diff(key[order], prepend=-1) != 0
    key, sad = key[order][first], sad[order][first]
    lo, hi = key // (m + 1), key % (m + 1)
    parent = np.arange(m + 1)

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = x = parent[parent[x]]
        return x

    for i in np.argsort(-sad, kind="stable"):
        ra, rb = find(lo[i]), find(hi[i])
        if ra == rb:
            continue
        ra, rb = (ra, rb) if peak[ra] >= peak[rb] else (rb, ra)
        gap = float(np.hypot(*(pos[ra] - pos[rb])))
        flat = sad[i] >= cfg.saddle_ratio * peak[rb] and gap < cfg.merge_span * (peak[ra] + peak[rb] - 1) / 2
        if flat or gap < cfg.peak_min_distance_px:
            parent[rb] = ra
    root = np.array([find(x) for x in range(m + 1)])
    split = np.zeros(m + 1, bool)
    apart = root[lo] != root[hi]
    split[root[lo][apart]] = split[root[hi][apart]] = True
    return root[ws], cls, pos, peak, split


def extract_instances(
    image: np.ndarray, config: ExtractionConfig = ExtractionConfig(), unknown: np.ndarray | None = None
) -> Instances:
    """Crown instances painted on a proposal image (the steps are in the module docstring).

    Parameters
    ----------
    image
        (rows, cols, 3) uint8 sRGB proposal.
    config
        Extraction parameters.
    unknown
        (rows, cols) bool, optional: pixels on which nothing can have been painted (the site's
        non-editable pixels). A crown that borders them is taken as clipped there: its distance
        transform ignores that border and its centre and radius come from its distance peak.

    Returns
    -------
    Instances with class, centre (u, v) [px] (pixel (col, row) has centre (col + ½, row + ½)) and
    radius [px], ordered by region label. Deterministic.
    """
    labels = classify_pixels(image, config.max_delta_e)
    if not (labels >= 0).any():
        return Instances.empty()
    occluder = np.zeros(labels.shape, bool) if unknown is None else np.asarray(unknown, bool)
    d, inside = _class_distance(labels, occluder, config.hole_px)
    region, cls, pos, peak, split = _basins(d, labels, config)
    clipped = np.zeros(len(cls), bool)  # crowns cut by unknown pixels: their box is cut short
    if unknown is not None:
        clipped[np.unique(region[ndi.binary_dilation(occluder & (labels < 0)) & (region > 0)])] = True
    k = region[region > 0]
    rr, cc = np.nonzero(region)
    covered = (cc + 0.5 - pos[k, 0]) ** 2 + (rr + 0.5 - pos[k, 1]) ** 2 <= peak[k] ** 2
    area = np.bincount(k, minlength=len(cls))
    bad = (area > 0) & (np.bincount(k, covered, len(cls)) < config.min_coverage * area)
    voted: dict[int, list[tuple[float, float, float]]] = {}
    if bad.any():
        for g, u, v, r in _vote_centres(d, inside, region, bad, config):
            voted.setdefault(g, []).append((u, v, r))
    out: list[tuple[int, float, float, float]] = []
    for g, box in enumerate(ndi.find_objects(region), start=1):
        if box is None:
            continue
        rows, cols = box
        if len(voted.get(g, ())) >= 2:
            out += [(int(cls[g]), u, v, r) for u, v, r in voted[g]]
        elif split[g] or clipped[g]:
            out.append((int(cls[g]), float(pos[g, 0]), float(pos[g, 1]), float(peak[g])))
        else:
            size = rows.stop - rows.start + cols.stop - cols.start
            out.append((int(cls[g]), (cols.start + cols.stop) / 2, (rows.start + rows.stop) / 2, size / 4))
    arr = np.array([o for o in out if o[3] >= config.min_radius_px], dtype=float).reshape(-1, 4)
    return Instances(arr[:, 0].astype(np.int64), arr[:, 1:3].copy(), arr[:, 3].copy())


def box_label(label: object) -> int | None:
    """Class index of a VLM label: a class name in any case, with spaces or hyphens for '_',
    or an alias ('tree' → large_tree, 'bush' / 'hedge' → shrub); None if unknown."""
    key = re.sub(r"[\s\-]+", "_", label.strip().lower()) if isinstance(label, str) else ""
    return PLANT_CLASSES.index(_LABELS[key]) if key in _LABELS else None


def _box_problem(item: object) -> str | None:
    """What is wrong with one VLM box item, or None."""
    if not isinstance(item, dict):
        return f"expected an object with box_2d and label, got {type(item).__name__}"
    if missing := [k for k in ("box_2d", "label") if k not in item]:
        return f"missing {missing[0]!r}"
    box = item["box_2d"]
    if not (isinstance(box, list) and len(box) == 4 and all(_finite(x) for x in box)):
        return f"box_2d must be four numbers [ymin, xmin, ymax, xmax], got {box!r}"
    if min(box) < 0 or max(box) > 1000:
        return f"box_2d values must lie in 0–1000, got {box!r}"
    if box[0] > box[2] or box[1] > box[3]:
        return f"box_2d needs ymin ≤ ymax and xmin ≤ xmax, got {box!r}"
    if box[0] == box[2] and box[1] == box[3]:
        return f"box_2d is empty, got {box!r}"
    if box_label(item["label"]) is None:
        return f"unknown label {item['label']!r}; use one of {', '.join(sorted(_LABELS))}"
    return None


def _finite(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and bool(np.isfinite(x))


def instances_from_boxes(boxes: object, image_shape: tuple[int, int], source: str = "boxes") -> Instances:
    """Instances from a VLM's boxes ``[{"box_2d": [ymin, xmin, ymax, xmax], "label": ...}, ...]``.

    Box values are 0–1000 relative to the image (origin top-left): pixel = value·size/1000, with
    size = rows for y and cols for x. Centre (u, v) = the box centre; radius = ¼(width + height).
    Labels: see :func:`box_label`.

    Parameters
    ----------
    boxes
        The parsed JSON.
    image_shape
        (rows, cols) of the image the boxes refer to.
    source
        Named in error messages (e.g. the file).

    Raises
    ------
    InputError
        Not a list; an item that is not an object, lacks ``box_2d`` or ``label``, has no four
        finite numbers, a value outside 0–1000, ymin > ymax or xmin > xmax, an empty box, or an
        unknown label (the message names the item).
    """
    if not isinstance(boxes, list):
        raise InputError(
            f"{source}: expected a JSON list of {{box_2d, label}} items, got {type(boxes).__name__}"
        )
    rows, cols = image_shape
    out = np.zeros((len(boxes), 4))
    for i, item in enumerate(boxes):
        if problem := _box_problem(item):
            raise InputError(f"{source}: item {i}: {problem}")
        y0, x0, y1, x1 = (
            float(x) * n / 1000 for x, n in zip(item["box_2d"], (rows, cols, rows, cols), strict=True)
        )
        out[i] = (box_label(item["label"]), (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0 + y1 - y0) / 4)
    return Instances(out[:, 0].astype(np.int64), out[:, 1:3].copy(), out[:, 3].copy())
