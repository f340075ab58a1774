"""Candidate generators of the style engine: one function per layer ``kind`` of a template.

Each generator turns a layer's parameters (numbers from the template file) into an ordered list of
candidate crowns; :class:`~greenscapes.layout.placement.Placer` then accepts those that fit. All
geometry is in local metres; the *axis frame* has s along an axis direction θ (the lot's main axis,
the building grid, or its cross direction) and t across it, origin at the lot centroid:
s = (x − x₀)·cosθ + (y − y₀)·sinθ, t = −(x − x₀)·sinθ + (y − y₀)·cosθ.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from scipy.ndimage import binary_opening, label

from greenscapes.layout.context import SiteContext, straight_runs
from greenscapes.layout.instances import PLAN_SYMBOL_SCALE
from greenscapes.layout.placement import pair_factor
from greenscapes.plants.species import PLANT_CLASSES

Params = Mapping[str, Any]


@dataclass
class Candidates:
    """Ordered candidate crowns of one layer (arrays of equal length) and open areas it reserves."""

    xy: np.ndarray
    radius: np.ndarray
    cls: np.ndarray
    group: np.ndarray
    touch: float
    reserve: tuple[tuple[float, float, float], ...] = ()
    limit: int | None = None  # accept at most this many (e.g. n solitaires from many darts)


@dataclass
class Env:
    """What a generator may use: the site, the style's sizes, a random stream, fresh group ids."""

    ctx: SiteContext
    sizes_m: Mapping[str, tuple[float, float]]
    rng: np.random.Generator
    next_group: int = 0
    open_areas: tuple[tuple[float, float, float], ...] = ()  # lawns reserved by earlier layers

    def groups(self, n: int) -> np.ndarray:
        """n fresh group ids."""
        out = np.arange(self.next_group, self.next_group + n)
        self.next_group += n
        return out

    def radii(self, cls: np.ndarray) -> np.ndarray:
        """Crown radius per candidate, uniform in its class's range."""
        lo = np.array([self.sizes_m[PLANT_CLASSES[c]][0] for c in cls])
        hi = np.array([self.sizes_m[PLANT_CLASSES[c]][1] for c in cls])
        return lo + (hi - lo) * self.rng.random(len(cls))

    def classes(self, p: Params, n: int) -> np.ndarray:
        """n classes from the layer's ``class`` or its ``mix`` of class fractions."""
        if "class" in p:
            return np.full(n, PLANT_CLASSES.index(p["class"]), dtype=np.int64)
        mix = p["mix"]
        prob = np.array([float(mix.get(c, 0.0)) for c in PLANT_CLASSES])
        return self.rng.choice(len(PLANT_CLASSES), size=n, p=prob / prob.sum())

    def angle(self, p: Params) -> float:
        """The layer's frame direction θ: ``align`` main (default) / cross / buildings."""
        align = p.get("align", "main")
        base = self.ctx.building_rad if align == "buildings" else self.ctx.axis_rad
        return base + (math.pi / 2 if align == "cross" else 0.0)

    def to_frame(self, xy: np.ndarray, theta: float) -> np.ndarray:
        """(n, 2) world → (s, t) in the frame of direction θ."""
        c, s = math.cos(theta), math.sin(theta)
        d = xy - np.array(self.ctx.centre_m)
        return np.column_stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c])

    def from_frame(self, st: np.ndarray, theta: float) -> np.ndarray:
        """(n, 2) (s, t) in the frame of direction θ → world."""
        c, s = math.cos(theta), math.sin(theta)
        x0, y0 = self.ctx.centre_m
        return np.column_stack([x0 + st[:, 0] * c - st[:, 1] * s, y0 + st[:, 0] * s + st[:, 1] * c])

    def lot_extent(self, theta: float) -> tuple[float, float, float, float]:
        """(s_min, s_max, t_min, t_max) of the lot in the frame of direction θ."""
        st = self.to_frame(shapely.get_coordinates(self.ctx.lot), theta)
        return float(st[:, 0].min()), float(st[:, 0].max()), float(st[:, 1].min()), float(st[:, 1].max())


def _build(
    env: Env,
    xy: np.ndarray,
    cls: np.ndarray,
    group: np.ndarray,
    touch: float,
    radius: np.ndarray | None = None,
) -> Candidates:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return Candidates(xy, env.radii(cls) if radius is None else radius, cls, group, touch)


def _line(p0: np.ndarray, p1: np.ndarray, spacing: float, margin: float = 0.0) -> np.ndarray:
    """Points at ``spacing`` along a segment, centred, ``margin`` kept free at both ends."""
    length = float(np.hypot(*(p1 - p0)))
    usable = length - 2 * margin
    if usable < 0:
        return np.zeros((0, 2))
    n = int(usable // spacing) + 1
    start = margin + 0.5 * (usable - (n - 1) * spacing)
    f = (start + spacing * np.arange(n)) / max(length, 1e-9)
    return p0 + f[:, None] * (p1 - p0)


def _lattice_row(env: Env, theta: float, t: float, s_from: float, s_to: float, spacing: float) -> np.ndarray:
    """Points of a row at lateral offset t, at the multiples of ``spacing`` along the axis frame
    between s_from and s_to: rows laid out this way share one rhythm (trees line up across rows)."""
    k = np.arange(math.ceil(s_from / spacing), math.floor(s_to / spacing) + 1)
    return env.from_frame(np.column_stack([k * spacing, np.full(len(k), t)]), theta)


def _rows_in_frame(
    env: Env, theta: float, offsets_t: list[float], spacing: float, lattice: bool
) -> list[np.ndarray]:
    s0, s1, _, _ = env.lot_extent(theta)
    if lattice:
        return [_lattice_row(env, theta, t, s0, s1, spacing) for t in offsets_t]
    return [env.from_frame(_line(np.array([s0, t]), np.array([s1, t]), spacing), theta) for t in offsets_t]


def axis_rows(env: Env, p: Params) -> Candidates:
    """Rows parallel to a frame axis at the given offsets (allées on the axis, orchard rows); with
    ``lattice = true`` the trees stand at multiples of the spacing along the axis."""
    theta = env.angle(p)
    if "row_gap_m" in p:
        _, _, t0, t1 = env.lot_extent(theta)
        gap = float(p["row_gap_m"])
        offsets = list(np.arange(math.ceil(t0 / gap), math.floor(t1 / gap) + 1) * gap)
    else:
        offsets = [float(t) for t in p["offsets_m"]]
    rows = _rows_in_frame(env, theta, offsets, float(p["spacing_m"]), bool(p.get("lattice")))
    parts = [
        (r, env.classes(p, len(r)), np.full(len(r), g))
        for r, g in zip(rows, env.groups(len(rows)), strict=True)
    ]
    if p.get("alternate_mix"):  # every other row from the alternate mix (e.g. understory rows)
        alt = {**p, "mix": p["alternate_mix"]}
        alt.pop("class", None)
        parts = [(r, env.classes(alt, len(r)) if i % 2 else c, g) for i, (r, c, g) in enumerate(parts)]
    return _concat(env, parts, float(p.get("touch", 1.0)))


def _concat(env: Env, parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], touch: float) -> Candidates:
    if not parts:
        return _build(env, np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), touch)
    xy = np.vstack([x for x, _, _ in parts])
    cls = np.concatenate([c for _, c, _ in parts]).astype(np.int64)
    group = np.concatenate([g for _, _, g in parts]).astype(np.int64)
    return _build(env, xy, cls, group, touch)


def _straight_segments(env: Env, min_length: float) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Straight runs (≥ min_length) of the path centrelines, longest first: (p0, p1, width)."""
    runs = straight_runs([g for g, _ in env.ctx.paths], min_length)
    return [(a, b, env.ctx.paths[k][1]) for a, b, k in runs]


def path_allee(env: Env, p: Params) -> Candidates:
    """Rows on both sides of straight path runs, at ``offset_m`` beyond the path edge.

    With ``lattice = true`` (formal layouts) each row is straightened onto the axis direction,
    its lateral offset rounded to a multiple of ``module_m`` and its trees put on the axis
    frame's lattice of the spacing, so that allées along different paths line up.
    """
    theta = env.angle(p)
    tol = math.radians(float(p.get("align_tolerance_deg", 180.0)))
    parts = []
    for a, b, width in _straight_segments(env, float(p.get("min_length_m", 30.0)))[
        : int(p.get("max_paths", 50))
    ]:
        d = b - a
        if _deviation_rad(d, theta, bool(p.get("cross"))) > tol:
            continue
        n = np.array([-d[1], d[0]]) / np.hypot(*d)
        off = width / 2 + float(p["offset_m"])
        spacing, margin = float(p["spacing_m"]), float(p.get("end_margin_m", 2.0))
        for side in (1.0, -1.0):
            a_side, b_side = a + side * off * n, b + side * off * n
            if p.get("lattice"):
                ends = env.to_frame(np.vstack([a_side, b_side]), theta)
                module = float(p.get("module_m", spacing))
                t = round(float(ends[:, 1].mean()) / module) * module
                lo, hi = sorted(ends[:, 0])
                pts = _lattice_row(env, theta, t, lo + margin, hi - margin, spacing)
            else:
                pts = _line(a_side, b_side, spacing, margin)
            parts.append((pts, env.classes(p, len(pts)), np.full(len(pts), env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 1.0)))


def _deviation_rad(d: np.ndarray, theta: float, cross: bool) -> float:
    """Angle [rad] between the direction d (2,) and the frame axis θ (modulo π), or the smaller of
    that and its angle to the cross axis when ``cross``."""
    ang = math.atan2(d[1], d[0])
    along = abs(((ang - theta + math.pi / 2) % math.pi) - math.pi / 2)
    return min(along, abs(((ang - theta) % math.pi) - math.pi / 2)) if cross else along


def edge_allee(env: Env, p: Params) -> Candidates:
    """Allées along the lot's straight edges (the mall or boundary allée of a formal square).

    Every straight run of the lot boundary (simplified to 1 m) at least ``min_length_m`` long and
    within ``align_tolerance_deg`` of the frame axis (or, with ``cross``, of either axis) gets one
    row at each inset of ``insets_m`` inside the lot (shifted to the lawn with ``inset_range_m``,
    :func:`_edge_insets`): trees ``spacing_m`` apart, centred on the run
    (so that opposite edges of a symmetric lot mirror each other), ``end_margin_m`` free at its ends.
    """
    theta = env.angle(p)
    tol = math.radians(float(p.get("align_tolerance_deg", 10.0)))
    spacing, margin = float(p["spacing_m"]), float(p.get("end_margin_m", 4.0))
    parts = []
    for a, b, _ in straight_runs([shapely.boundary(env.ctx.lot)], float(p.get("min_length_m", 40.0))):
        d = b - a
        if _deviation_rad(d, theta, bool(p.get("cross"))) > tol:
            continue
        n = np.array([-d[1], d[0]]) / np.hypot(*d)
        if not shapely.contains_xy(env.ctx.lot, *(0.5 * (a + b) + 2.0 * n)):
            n = -n
        for inset in _edge_insets(env, a, b, n, spacing, margin, p):
            pts = _line(a + inset * n, b + inset * n, spacing, margin)
            parts.append((pts, env.classes(p, len(pts)), np.full(len(pts), env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 1.0)))


def _edge_insets(
    env: Env, a: np.ndarray, b: np.ndarray, n: np.ndarray, spacing: float, margin: float, p: Params
) -> list[float]:
    """The insets [m] of an edge allée's rows along the run a→b (inward normal n): ``insets_m`` as
    given, or with ``inset_range_m`` = [lo, hi] the whole pattern shifted inwards by the Δ ∈ [0, hi − lo]
    (1 m steps) that puts the most of its trees on plantable ground, the smallest on ties: the mall
    goes where the lawn is, not onto a path that runs beside the edge."""
    insets = np.array([float(v) for v in p["insets_m"]])
    if "inset_range_m" not in p:
        return list(insets)
    lo, hi = (float(v) for v in p["inset_range_m"])
    shifts = np.arange(0.0, max(hi - lo, 0.0) + 1e-9, 1.0)
    score = [
        sum(env.ctx.plantable(_line(a + (lo + d + t - insets[0]) * n, b + (lo + d + t - insets[0]) * n,
                                    spacing, margin)).sum() for t in insets)
        for d in shifts
    ]  # fmt: skip
    best = float(shifts[int(np.argmax(score))])
    return list(lo + best + insets - insets[0])


def parterres(env: Env, p: Params) -> Candidates:
    """Rectangular beds in the axis frame framed by clipped hedges (on all four sides, or on the
    two long sides only with ``sides = "long"``: a tapis vert between hedges)."""
    theta = env.angle(p)
    s0, s1, t0, t1 = env.lot_extent(theta)
    w, h = (float(v) for v in p["size_m"])
    gap = float(p.get("gap_m", 4.0))
    spacing = float(p["spacing_m"])
    parts = []
    for sc in np.arange(s0 + w / 2, s1, w + gap):
        for tc in np.arange(t0 + h / 2, t1, h + gap):
            corners = env.from_frame(
                np.array(
                    [
                        [sc - w / 2, tc - h / 2],
                        [sc + w / 2, tc - h / 2],
                        [sc + w / 2, tc + h / 2],
                        [sc - w / 2, tc + h / 2],
                    ]
                ),
                theta,
            )
            inside = env.ctx.plantable(
                env.from_frame(
                    np.array([[sc + fs * w / 2, tc + ft * h / 2] for fs in (-1, 0, 1) for ft in (-1, 0, 1)]),
                    theta,
                )
            )
            if inside.mean() < float(p.get("min_inside", 0.85)):
                continue
            sides = (0, 2) if p.get("sides") == "long" else (0, 1, 2, 3)  # 0, 2 run along the axis
            ring = np.vstack([_line(corners[i], corners[(i + 1) % 4], spacing)[:-1] for i in sides])
            parts.append((ring, env.classes(p, len(ring)), np.full(len(ring), env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 0.8)))


def axis_ends(env: Env, p: Params) -> Candidates:
    """Specimen trees closing the axes: the farthest plantable points along each axis line."""
    pts = []
    for theta in [env.angle(p)] + ([env.angle(p) + math.pi / 2] if p.get("cross", True) else []):
        s0, s1, _, _ = env.lot_extent(theta)
        for end, step in ((s1, -1.0), (s0, 1.0)):
            s = np.arange(end, 0.0, step)
            xy = env.from_frame(np.column_stack([s, np.zeros_like(s)]), theta)
            ok = np.flatnonzero(
                env.ctx.plantable(xy) & (env.ctx.depth_at(xy) >= float(p.get("min_depth_m", 3.0)))
            )
            if len(ok):
                pts.append(xy[ok[0]])
    cls = env.classes(p, len(pts))
    return _build(env, np.array(pts), cls, env.groups(len(pts)), 1.0)


def open_lawn(env: Env, p: Params) -> Candidates:
    """Reserve open lawns (no crowns): see :func:`open_lawn_discs`."""
    empty = _concat(env, [], 1.0)
    empty.reserve = tuple(open_lawn_discs(env, p))
    return empty


def open_lawn_discs(env: Env, p: Params) -> list[tuple[float, float, float]]:
    """(x, y, radius) of ``count`` open lawns: radius = ``fraction`` × local depth, spread apart."""
    depth = env.ctx.depth_m.copy()
    out = []
    grid = env.ctx.grid
    for _ in range(int(p.get("count", 1))):
        r, c = np.unravel_index(int(np.argmax(depth)), depth.shape)
        d = float(depth[r, c])
        if d <= 0:
            break
        x, y = grid.pixel_to_world_xy(np.array([[c + 0.5, r + 0.5]]))[0]
        rad = float(p.get("fraction", 0.6)) * d
        out.append((float(x), float(y), rad))
        rr, cc = np.ogrid[: depth.shape[0], : depth.shape[1]]
        depth[(rr - r) ** 2 + (cc - c) ** 2 <= (2.5 * d / grid.resolution_m) ** 2] = 0.0
    return out


def _count(env: Env, p: Params) -> int:
    if "count" in p:
        return int(p["count"])
    return max(1, round(float(p["density_per_ha"]) * env.ctx.planting_area_ha))


def _by_lawn_edge(env: Env, pts: np.ndarray, spread_m: float) -> np.ndarray:
    """``pts`` ordered by their distance to the nearest edge of an open lawn reserved by an earlier
    layer, e = min_o |‖x − x_o‖ − R_o|, plus a uniform U(0, ``spread_m``) so that the order is loose:
    clumps that frame the lawns are tried first. Unchanged without lawns."""
    if not env.open_areas or len(pts) == 0:
        return pts
    lawns = np.array(env.open_areas)
    gap = np.abs(np.hypot(pts[:, None, 0] - lawns[:, 0], pts[:, None, 1] - lawns[:, 1]) - lawns[:, 2])
    score = gap.min(axis=1) + spread_m * env.rng.random(len(pts))
    return pts[np.argsort(score, kind="stable")]


def _grown_clump(
    env: Env,
    centre: np.ndarray,
    radius: np.ndarray,
    cls: np.ndarray,
    touch: float,
    on_grass: float,
    tries: int = 48,
) -> np.ndarray:
    """(k, 2) centres of a compact clump of crowns of the given radii and classes grown from
    ``centre``: each next crown touches a random earlier one (of its own class when there is one),
    at a centre distance of f·(1 … 1.05)·(r_i + r_j) in a random direction, f the placer's factor
    for the pair (:func:`~greenscapes.layout.placement.pair_factor`, ``touch`` within a class). Of
    ``tries`` such spots the first that is plantable, has at least ``on_grass`` of its plan symbol
    (q·r, :data:`~greenscapes.layout.instances.PLAN_SYMBOL_SCALE`) on grass reachable from its
    trunk and keeps f·(r_i + r_j) from every other member is taken, so that a clump grows along the
    lawn it stands on. A crown that finds none is left out (NaN), as is the whole clump when its
    centre is not such a spot."""
    pts = np.full((len(radius), 2), np.nan)
    first = centre[None]
    symbol = PLAN_SYMBOL_SCALE[cls] * radius
    if not (env.ctx.plantable(first)[0] and env.ctx.crown_on_grass(first, symbol[:1])[0][0] >= on_grass):
        return pts
    pts[0] = centre
    f = np.array([[pair_factor(int(a), int(b), True, touch) for b in cls] for a in cls])
    for i in range(1, len(radius)):
        placed = np.flatnonzero(~np.isnan(pts[:i, 0]))
        kin = placed[cls[placed] == cls[i]]
        near = kin if len(kin) else placed  # a crown grows beside one of its own class if it can
        j = near[env.rng.integers(len(near), size=tries)]
        ang = env.rng.random(tries) * 2.0 * np.pi
        d = f[i, j] * (1.0 + 0.05 * env.rng.random(tries)) * (radius[i] + radius[j])
        spots = pts[j] + d[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
        gap = np.hypot(spots[:, None, 0] - pts[placed, 0], spots[:, None, 1] - pts[placed, 1])
        need = f[i, placed] * (radius[placed] + radius[i]) - 1e-9
        ok = np.all(gap >= need, axis=1) & env.ctx.plantable(spots)
        if ok.any():
            ok[ok] = env.ctx.crown_on_grass(spots[ok], np.full(ok.sum(), symbol[i]))[0] >= on_grass
        if ok.any():
            pts[i] = spots[int(np.argmax(ok))]
    return pts


def clumps(env: Env, p: Params) -> Candidates:
    """Compact clumps of ``sizes`` trees with touching crowns (:func:`_grown_clump`), shrubs on their
    edges; with ``lawn_edge_m``, the clumps at the edges of the open lawns are tried first
    (:func:`_by_lawn_edge`); with ``band_m`` = [inner, outer], only centres that far inside the lot
    boundary [m] are tried (a boundary belt made of clumps)."""
    n = _count(env, p)
    touch = float(p.get("touch", 0.8))
    centres = env.ctx.sample_planting(env.rng, n * 3)
    if "band_m" in p:
        inner, outer = (float(v) for v in p["band_m"])
        depth = shapely.distance(shapely.boundary(env.ctx.lot), shapely.points(centres))
        centres = centres[(depth >= inner) & (depth <= outer)]
    if "lawn_edge_m" in p:
        centres = _by_lawn_edge(env, centres, float(p["lawn_edge_m"]))
    sizes = env.rng.choice(
        np.array(p.get("sizes", [3, 5, 7])), size=len(centres), p=p.get("size_probabilities")
    )
    xy, radius, cls, group = [], [], [], []
    shrub = PLANT_CLASSES.index("shrub")
    for centre, k in zip(centres, sizes, strict=True):
        g = env.groups(1)[0]
        members = env.classes(p, int(k))
        members = members[np.argsort(-members, kind="stable")[::-1]]  # large trees first, at the heart
        r = env.radii(members)
        pts = _grown_clump(env, centre, r, members, touch, float(p.get("on_grass", 0.8)))
        ok = ~np.isnan(pts[:, 0])
        if not ok.any():
            continue
        parts = [(pts[ok], r[ok], members[ok])]
        edge = int(p.get("edge_shrubs", 0))
        if edge:
            reach = float(np.max(np.hypot(*(pts[ok] - centre).T) + r[ok]))
            reach += float(p.get("edge_offset_m", 2.0))
            a = env.rng.random(edge) * 2 * np.pi
            shrubs = np.full(edge, shrub)
            ring = centre + reach * np.column_stack([np.cos(a), np.sin(a)])
            parts.append((ring, env.radii(shrubs), shrubs))
        for part_xy, part_r, part_cls in parts:
            xy.append(part_xy)
            radius.append(part_r)
            cls.append(part_cls)
            group.append(np.full(len(part_cls), g))
    if not xy:
        return _concat(env, [], touch)
    cls_all = np.concatenate(cls).astype(np.int64)
    order = np.argsort(cls_all == shrub, kind="stable")  # every clump's trees before the edge shrubs
    return Candidates(np.vstack(xy)[order], np.concatenate(radius)[order], cls_all[order],
                      np.concatenate(group).astype(np.int64)[order], touch)  # fmt: skip


def _along_boundary(env: Env, spacing_m: float, jitter_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing_m`` (plus a uniform jitter up to ``jitter_m``) along each ring of
    the lot boundary, and the unit normals pointing into the lot there: (n, 2), (n, 2)."""
    bases, normals = [], []
    for ring in shapely.get_parts(shapely.boundary(env.ctx.lot)):
        dist = np.arange(0.0, ring.length, spacing_m)
        dist = (dist + env.rng.random(len(dist)) * jitter_m) % ring.length if jitter_m > 0 else dist
        base = shapely.get_coordinates(shapely.line_interpolate_point(ring, dist))
        tangent = (
            shapely.get_coordinates(shapely.line_interpolate_point(ring, (dist + 1.0) % ring.length)) - base
        )
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        normal /= np.maximum(np.hypot(normal[:, 0], normal[:, 1]), 1e-9)[:, None]
        probe = base + 2.0 * normal
        normal *= np.where(shapely.contains_xy(env.ctx.lot, probe[:, 0], probe[:, 1]), 1.0, -1.0)[:, None]
        bases.append(base)
        normals.append(normal)
    return np.vstack(bases), np.vstack(normals)


def perimeter_belt(env: Env, p: Params) -> Candidates:
    """Irregular planting in a band along the inside of the lot boundary."""
    inner, outer = (float(v) for v in p["band_m"])
    parts = []
    for _ in range(int(p.get("rows", 2))):
        base, inward = _along_boundary(env, float(p["spacing_m"]), float(p.get("jitter_m", 3.0)))
        depth = inner + (outer - inner) * env.rng.random(len(base))
        pts = base + inward * depth[:, None]
        parts.append((pts, env.classes(p, len(pts)), np.full(len(pts), env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 0.85)))


def solitaires(env: Env, p: Params) -> Candidates:
    """Specimen trees in the open: the deepest of many random lawn points, spread apart."""
    n = _count(env, p)
    pts = env.ctx.sample_planting(env.rng, max(200, 40 * n))
    order = np.argsort(-env.ctx.depth_at(pts), kind="stable")
    cls = env.classes(p, len(pts))
    out = _build(env, pts[order], cls, env.groups(len(pts)), 1.0)
    out.limit = n
    return out


def grid_groves(env: Env, p: Params) -> Candidates:
    """Grid groves in rectangular blocks aligned to the buildings (or an axis): trees ``spacing_m``
    apart along the frame axis and ``row_spacing_m`` (default: the same, a square grid) across it;
    with ``lattice = true`` at the multiples of ``spacing_m`` along the axis, in step with the
    allées of :func:`axis_rows`. A block is planted only where at least ``min_inside`` (default 0)
    of its trees stand on plantable ground: a grove is whole or absent."""
    theta = env.angle(p)
    s0, s1, t0, t1 = env.lot_extent(theta)
    bw, bh = (float(v) for v in p["block_m"])
    spacing = float(p["spacing_m"])
    across = float(p.get("row_spacing_m", spacing))
    gap = float(p.get("gap_m", spacing))
    blocks = [(s, t) for s in np.arange(s0, s1, bw + gap) for t in np.arange(t0, t1, bh + gap)]
    keep = env.rng.random(len(blocks)) < float(p.get("coverage", 0.5))
    parts = []
    for (s, t), k in zip(blocks, keep, strict=True):
        if not k:
            continue
        first = math.ceil(s / spacing) * spacing if p.get("lattice") else s + spacing / 2
        ss, tt = np.meshgrid(np.arange(first, s + bw, spacing), np.arange(t + across / 2, t + bh, across))
        pts = env.from_frame(np.column_stack([ss.ravel(), tt.ravel()]), theta)
        if len(pts) == 0 or env.ctx.plantable(pts).mean() < float(p.get("min_inside", 0.0)):
            continue
        g = env.groups(1)[0]
        cls = env.classes(p, 1)
        parts.append((pts, np.full(len(pts), cls[0]), np.full(len(pts), g)))
    return _concat(env, parts, float(p.get("touch", 1.0)))


def bosquets(env: Env, p: Params) -> Candidates:
    """Bosquets filling the compartments the path net leaves, the main vista kept open.

    Trees stand on a rectangular lattice of the axis frame: at the multiples of ``spacing_m`` along
    the axis (in step with the allées of :func:`axis_rows`) and on rows at t = ±(``axis_clear_m`` +
    j·``row_spacing_m``), j = 0, 1, …, so that a band of 2·``axis_clear_m`` along the main axis stays
    open and the rows mirror each other about it. A lattice point is kept when it lies at least
    ``min_depth_m`` inside the planting mask and in a run of at least ``min_row`` such points along
    its row (a grove is rows of trees, not single trees in the corners of a lawn). The points are
    grouped by compartment (a 4-connected component of the planting mask): one grove, of one class
    from the layer's ``mix``, per compartment; the placer then keeps the trees whose crowns fit (a
    grove takes the shape of its compartment), and ``min_run`` drops the groves left too small.
    """
    theta = env.angle(p)
    s0, s1, t0, t1 = env.lot_extent(theta)
    spacing, across = float(p["spacing_m"]), float(p["row_spacing_m"])
    clear = float(p.get("axis_clear_m", 0.0))
    t = clear + across * np.arange(max(math.floor((max(-t0, t1) - clear) / across) + 1, 0))
    t = np.concatenate([t, -t[t > 0]])  # the rows on both sides of the axis
    ss, tt = np.meshgrid(spacing * np.arange(math.ceil(s0 / spacing), math.floor(s1 / spacing) + 1), t)
    xy = env.from_frame(np.column_stack([ss.ravel(), tt.ravel()]), theta)
    deep = env.ctx.plantable(xy) & (env.ctx.depth_at(xy) >= float(p.get("min_depth_m", 0.0)))
    row = np.ones((1, int(p.get("min_row", 1))), dtype=bool)
    xy = xy[binary_opening(deep.reshape(ss.shape), structure=row).ravel()]  # runs of ≥ min_row
    compartments, n = label(env.ctx.planting)
    compartment = env.ctx.grid.lookup(compartments, xy, 0)
    groups, cls = env.groups(n + 1), env.classes(p, n + 1)
    return _build(env, xy, cls[compartment], groups[compartment], float(p.get("touch", 1.0)))


def poisson(env: Env, p: Params) -> Candidates:
    """Variable-radius Poisson-disk sampling by dart throwing (Niese et al. 2022 semi-random).

    Darts are uniform over the planting mask (or a band ``band_m`` inside the lot boundary); the
    placer accepts a dart when its crown keeps ‖xᵢ − xⱼ‖ ≥ rᵢ + rⱼ (+ ``gap_m``) to all others, so
    the disk radius varies with the drawn crown size.
    """
    n = _count(env, p) * int(p.get("darts_per_instance", 8))
    pts = env.ctx.sample_planting(env.rng, n)
    if "band_m" in p:
        d = shapely.distance(env.ctx.lot.boundary, shapely.points(pts))
        pts = pts[d <= float(p["band_m"])]
    cls = env.classes(p, len(pts))
    radius = env.radii(cls) + float(p.get("gap_m", 0.0)) / 2
    return Candidates(pts, radius, cls, env.groups(len(pts)), 1.0)


def clustered(env: Env, p: Params) -> Candidates:
    """Clusters (Niese et al. 2022): Gaussian scatter of members around Poisson cluster centres."""
    n = _count(env, p)
    centres = env.ctx.sample_planting(env.rng, n * 3)
    lo, hi = (int(v) for v in p["members"])
    parts = []
    for c in centres:
        k = int(env.rng.integers(lo, hi + 1))
        pts = c + env.rng.normal(size=(k, 2)) * float(p["sigma_m"])
        parts.append((pts, env.classes(p, k), np.full(k, env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 0.85)))


#: Step [m] at which :func:`_belt_depths` looks inward for the lawn beyond a path.
BELT_STEP_M = 0.5


def _belt_depths(env: Env, lines: list[np.ndarray], inward: np.ndarray, p: Params) -> np.ndarray:
    """(rows, n) depths [m] inside the lot edge of a belt's rows at n points of the edge, NaN where a
    row is left out there. ``lines[i]`` (n, 2) is row i's line along the edge (its points at depth 0).

    Row i is planned at ``first_row_m`` + i·``row_gap_m``; where that falls off the lawn (on a path
    along the edge, say), the row moves inward to the first depth, in :data:`BELT_STEP_M` steps and at
    most ``skip_m`` further, that lies at least ``min_depth_m`` inside the planting mask, and the rows
    behind it move in with it, keeping their gaps: the belt continues beyond the path instead of
    ending at it. A row that finds no such depth is left out at that point; the next row starts from
    where the row was planned."""
    first, gap = float(p.get("first_row_m", 3.0)), float(p["row_gap_m"])
    skip, min_depth = float(p.get("skip_m", 0.0)), float(p.get("min_depth_m", 0.0))
    rows, n = len(lines), len(inward)
    steps = BELT_STEP_M * np.arange(math.ceil((first + (rows - 1) * gap + rows * skip) / BELT_STEP_M) + 1)
    out = np.full((rows, n), np.nan)
    planned = np.full(n, first)
    for i, line in enumerate(lines):
        pts = line[:, None, :] + inward[:, None, :] * steps[None, :, None]
        flat = pts.reshape(-1, 2)
        ok = (env.ctx.plantable(flat) & (env.ctx.depth_at(flat) >= min_depth)).reshape(n, len(steps))
        ok &= (steps[None, :] >= planned[:, None] - 1e-9) & (steps[None, :] <= planned[:, None] + skip + 1e-9)
        found = ok.any(axis=1)
        depth = steps[np.argmax(ok, axis=1)]
        out[i, found] = depth[found]
        planned = np.where(found, depth, planned) + gap
    return out


def road_belt(env: Env, p: Params) -> Candidates:
    """Dense staggered rows along the parts of the lot edge within ``max_road_distance_m`` of a road
    (noise belts), each row carried past the paths it meets (:func:`_belt_depths`); with ``taper``,
    the deeper rows only where the road is nearer (deepest nearest)."""
    roads = [g for g, _ in env.ctx.roads]
    if not roads:
        return _concat(env, [], 1.0)
    road_union = shapely.union_all(roads)
    spacing = float(p["spacing_m"])
    base, inward = _along_boundary(env, spacing, 0.0)
    road_m = shapely.distance(road_union, shapely.points(base))
    max_m = float(p.get("max_road_distance_m", 30.0))
    tangent = np.column_stack([inward[:, 1], -inward[:, 0]])
    rows = len(p["row_classes"])
    lines = [base + (0.5 * spacing if i % 2 else 0.0) * tangent for i in range(rows)]  # staggered rows
    depths = _belt_depths(env, lines, inward, p)
    parts = []
    for i, row_class in enumerate(p["row_classes"]):
        # tapered: row i only where the road is within max·(rows − i)/rows, so the belt is deepest
        # where the road is nearest
        reach_m = max_m * (rows - i) / rows if p.get("taper", False) else max_m
        sel = (road_m <= reach_m) & ~np.isnan(depths[i])
        pts = lines[i][sel] + inward[sel] * depths[i][sel, None]
        parts.append(
            (pts, np.full(len(pts), PLANT_CLASSES.index(row_class)), np.full(len(pts), env.groups(1)[0]))
        )
    return _concat(env, parts, float(p.get("touch", 0.85)))


def rooms(env: Env, p: Params) -> Candidates:
    """Garden rooms: hedged squares on the axis grid with doorways and a tree in each room."""
    theta = env.angle(p)
    s0, s1, t0, t1 = env.lot_extent(theta)
    size = float(p["room_m"])
    spacing = float(p["hedge_spacing_m"])
    parts = []
    for sc in np.arange(s0 + size / 2, s1, size):
        for tc in np.arange(t0 + size / 2, t1, size):
            centre = env.from_frame(np.array([[sc, tc]]), theta)
            if not env.ctx.plantable(centre)[0]:
                continue
            tree_group, g = env.groups(2)
            parts.append((centre, env.classes({"class": p["centre_class"]}, 1), np.array([tree_group])))
            half = size / 2 - float(p.get("inset_m", 1.0))
            corners = env.from_frame(
                np.array(
                    [
                        [sc - half, tc - half],
                        [sc + half, tc - half],
                        [sc + half, tc + half],
                        [sc - half, tc + half],
                    ]
                ),
                theta,
            )
            for i in range(4):
                edge = _line(corners[i], corners[(i + 1) % 4], spacing)[:-1]
                door = np.abs(np.arange(len(edge)) - len(edge) / 2) < float(p.get("doorway_m", 3.0)) / (
                    2 * spacing
                )
                edge = edge[~door]
                parts.append((edge, env.classes({"class": "shrub"}, len(edge)), np.full(len(edge), g)))
    return _concat(env, parts, float(p.get("touch", 0.8)))


def path_borders(env: Env, p: Params) -> Candidates:
    """Shrub borders along both sides of paths, small trees behind them."""
    parts = []
    for a, b, width in _straight_segments(env, float(p.get("min_length_m", 15.0))):
        d = b - a
        n = np.array([-d[1], d[0]]) / np.hypot(*d)
        for side in (1.0, -1.0):
            for key, cls_name in (("shrub", "shrub"), ("tree", p.get("tree_class", "small_tree"))):
                off = width / 2 + float(p[f"{key}_offset_m"])
                pts = _line(a + side * off * n, b + side * off * n, float(p[f"{key}_spacing_m"]), 1.5)
                parts.append(
                    (pts, env.classes({"class": cls_name}, len(pts)), np.full(len(pts), env.groups(1)[0]))
                )
    return _concat(env, parts, float(p.get("touch", 0.8)))


def triangles(env: Env, p: Params) -> Candidates:
    """Scalene groups (East Asian): three plants at unequal distances (ratios 3 : 5 : 7)."""
    n = _count(env, p)
    centres = env.ctx.sample_planting(env.rng, n * 3)
    unit = float(p["unit_m"])
    ratios = np.array(p.get("ratios", [3.0, 5.0, 7.0])) / 5.0
    classes = [PLANT_CLASSES.index(c) for c in p.get("classes", ["large_tree", "small_tree", "shrub"])]
    parts = []
    for c in centres:
        rot = env.rng.random() * 2 * np.pi
        a, b, cc = ratios * unit  # side lengths |AB| = a, |AC| = b, |BC| = cc; A at the centre
        ang = math.acos(np.clip((a**2 + b**2 - cc**2) / (2 * a * b), -1, 1))
        pts = c + np.array(
            [
                [0, 0],
                [a * math.cos(rot), a * math.sin(rot)],
                [b * math.cos(rot + ang), b * math.sin(rot + ang)],
            ]
        )
        parts.append((pts, np.array(classes), np.full(3, env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 1.0)))


def ring(env: Env, p: Params) -> Candidates:
    """A circle of equal trees around the deepest open lawn, its inside kept open (a memorial ring)."""
    discs = open_lawn_discs(env, {"count": 1, "fraction": p.get("fraction", 0.8)})
    if not discs:
        return _concat(env, [], 1.0)
    x, y, rad = discs[0]
    k = max(6, int(2 * math.pi * rad / float(p["spacing_m"])))
    ang = 2 * np.pi * np.arange(k) / k
    pts = np.column_stack([x + rad * np.cos(ang), y + rad * np.sin(ang)])
    cls = env.classes(p, k)
    crown = float(np.mean(env.sizes_m[PLANT_CLASSES[int(cls[0])]]))
    out = _build(env, pts, cls, np.full(k, env.groups(1)[0]), float(p.get("touch", 1.0)), np.full(k, crown))
    out.reserve = ((x, y, max(rad - 1.5 * crown, 0.0)),)
    return out


def arcs(env: Env, p: Params) -> Candidates:
    """Arcs of trees (post-modern collage): parts of circles through the lawns."""
    parts = []
    for centre in env.ctx.sample_planting(env.rng, int(p.get("count", 3))):
        rad = float(env.rng.uniform(*p["arc_radius_m"]))
        start = env.rng.random() * 2 * np.pi
        span = math.radians(float(p.get("span_deg", 150.0)))
        k = max(3, int(rad * span / float(p["spacing_m"])))
        ang = start + span * np.arange(k) / (k - 1)
        pts = centre + rad * np.column_stack([np.cos(ang), np.sin(ang)])
        parts.append((pts, env.classes(p, k), np.full(k, env.groups(1)[0])))
    return _concat(env, parts, float(p.get("touch", 1.0)))


GENERATORS: Mapping[str, Callable[[Env, Params], Candidates]] = {
    "axis_rows": axis_rows,
    "path_allee": path_allee,
    "edge_allee": edge_allee,
    "parterres": parterres,
    "axis_ends": axis_ends,
    "open_lawn": open_lawn,
    "clumps": clumps,
    "perimeter_belt": perimeter_belt,
    "solitaires": solitaires,
    "grid_groves": grid_groves,
    "bosquets": bosquets,
    "poisson": poisson,
    "clustered": clustered,
    "road_belt": road_belt,
    "rooms": rooms,
    "path_borders": path_borders,
    "triangles": triangles,
    "ring": ring,
    "arcs": arcs,
}
