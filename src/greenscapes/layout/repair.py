"""Feasibility repair of vegetation instances: runs once, before optimisation.

An instance i (class c_i, centre x_i [m], crown radius r_i [m], footprint radius f_i = φ·r_i)
is *invalid* when, checked in this order (the first failing rule is its reason):

1. ``"outside raster"``: x_i is not finite or lies outside the site raster;
2. ``"centre not plantable"``: the pixel containing x_i is not on the planting mask
   (editable grass minus setbacks);
3. ``"footprint on obstacle"``: the open disc D(x_i, f_i) meets the interior of an obstacle
   pixel square. Obstacles are ``exclusion | paths | ~lot`` (buildings, roads, paths, water,
   pitches, parking, plazas, everything outside the lot) and every pixel outside the raster. The
   test is exact on the raster (every pixel square within f_i is visited), so the tolerance is the
   rasterisation's: a pixel is burnt when its centre is inside a feature, so a footprint may
   overlap a mapped obstacle, or keep clear of it, by up to ~½ px (r/2), and features thinner
   than a pixel may be missing from the raster;
4. ``"spacing"``: ‖x_i − x_j‖ < D_ij = max(s(c_i, c_j)·(r_i + r_j), d_trunk) for some j,
   another instance or a *standing* tree (``standing``: mapped trees kept as they are, which are
   never moved or discarded and never checked against each other).

Repair (deterministic; each update is simultaneous over all instances, Jacobi style):

(1) snap each centre off the planting mask to the nearest planting pixel centre (indices of the
    Euclidean distance transform of ``~planting``, computed once per site in :class:`RepairField`,
    on the planting pixels' box, and on the whole raster only when a centre to snap lies outside it);
(2) up to ``max_iterations`` times, while some instance breaks rule 3 or 4: push each conflicting
    pair apart along x_j − x_i (coincident centres, e.g. snapped to one pixel: along the input
    positions' difference, else along x), each by half of (D_ij − d_ij + slack), summed; then push
    each footprint violator, and each instance that this moved into an obstacle, along
    n = ∇S/‖∇S‖ by max(f_i − S(x_i), 0) + margin, with S the signed distance [m] to the obstacle
    boundary (bilinear at the pushed x_i; ∇S by central differences); re-snap centres that left
    the planting mask. An instance that breaks no rule does not move;
(3) discard whatever still breaks rule 3 (rule 2 cannot fail: centres are re-snapped), then
    resolve the remaining spacing conflicts greedily: the standing trees are kept first, then visit
    conflicting instances by decreasing crown radius (ties: by position x, y, then input index)
    and keep one unless it conflicts with one already kept. The kept set then passes
    :func:`violations` by construction.

Order: pair pushes are summed in the order of their values, so a permuted input gives
exactly the permuted result, except for instances with identical input positions (split along ±x
by input order; with equal radii the greedy tie-break falls back to the input index).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt, map_coordinates
from scipy.spatial import cKDTree

from greenscapes.geo import Grid
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.distance import Window, distance_px, mask_window
from greenscapes.site.raster import Masks

#: The discard reasons, in the order the rules are checked.
REASONS: tuple[str, ...] = ("outside raster", "centre not plantable", "footprint on obstacle", "spacing")
OUTSIDE, NOT_PLANTABLE, FOOTPRINT, SPACING = REASONS

#: Centre-distance factor s per class pair. Tree–tree 0.6: crowns may overlap by 40 % of the summed
#: radii, as in the clumps of a landscape park (trees planted 4–6 m apart that grow into one crown
#: mass) and in pleached rows; shrub–shrub 0.75 (massed shrubs); tree–shrub 0.5: a shrub may stand
#: under the outer half of a crown.
DEFAULT_SPACING_FACTOR: Mapping[tuple[str, str], float] = MappingProxyType(
    {
        ("large_tree", "large_tree"): 0.6,
        ("large_tree", "small_tree"): 0.6,
        ("small_tree", "small_tree"): 0.6,
        ("large_tree", "shrub"): 0.5,
        ("small_tree", "shrub"): 0.5,
        ("shrub", "shrub"): 0.75,
    }
)


@dataclass(frozen=True, slots=True)
class RepairConfig:
    """The feasibility rules and the repair's step sizes.

    Attributes
    ----------
    footprint_factor
        φ, footprint radius / crown radius [-]. 0.5: the root and planting zone; a crown may
        overhang a path or a wall by half its radius, as street trees do. 1.0: strict crown.
    spacing_factor
        s(c_i, c_j) [-] per class pair of :data:`PLANT_CLASSES`, symmetric: either order of a
        pair may be given, every unordered pair must be (see :data:`DEFAULT_SPACING_FACTOR`).
    min_trunk_distance_m
        d_trunk, the smallest centre distance [m] of any two instances: room for two trunks.
    max_iterations
        Push iterations before the remaining violators are discarded.
    push_margin_px
        Extra push [px] beyond the estimated penetration: S is built from pixel-centre distances,
        so it is off by up to ~½ px; the margin also guarantees progress on each push.
    spacing_slack_m
        Extra separation [m] of a pushed pair, so that rounding does not leave it a hair short.
    factor_matrix
        Derived: (k, k) read-only array of s indexed by class, k = len(PLANT_CLASSES).
    """

    footprint_factor: float = 0.5
    spacing_factor: Mapping[tuple[str, str], float] = field(default_factory=lambda: DEFAULT_SPACING_FACTOR)
    min_trunk_distance_m: float = 1.0
    max_iterations: int = 30
    push_margin_px: float = 0.5
    spacing_slack_m: float = 1e-6
    factor_matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        k = len(PLANT_CLASSES)
        m = np.full((k, k), np.nan)
        for (a, b), s in self.spacing_factor.items():
            i, j = PLANT_CLASSES.index(a), PLANT_CLASSES.index(b)
            if not np.isnan(m[i, j]) and m[i, j] != s:
                raise ValueError(f"spacing_factor is not symmetric for ({a}, {b})")
            m[i, j] = m[j, i] = s
        if np.isnan(m).any() or (m < 0).any():
            raise ValueError("spacing_factor needs a factor >= 0 for every pair of plant classes")
        if self.footprint_factor < 0 or self.min_trunk_distance_m < 0 or self.max_iterations < 0:
            raise ValueError("footprint_factor, min_trunk_distance_m and max_iterations must be >= 0")
        m.setflags(write=False)
        object.__setattr__(self, "spacing_factor", MappingProxyType(dict(self.spacing_factor)))
        object.__setattr__(self, "factor_matrix", m)

    def min_distance_m(self, ci: np.ndarray, cj: np.ndarray, ri: np.ndarray, rj: np.ndarray) -> np.ndarray:
        """D_ij = max(s(c_i, c_j)·(r_i + r_j), d_trunk) [m], elementwise."""
        return np.maximum(self.factor_matrix[ci, cj] * (ri + rj), self.min_trunk_distance_m)


@dataclass(frozen=True)
class Standing:
    """Trees that stay where they are (mapped trees kept): neighbours in the spacing rule only.

    Attributes
    ----------
    xy_m, radius_m, cls
        (m, 2) positions [m], (m,) crown radii [m], (m,) class indices.
    """

    xy_m: np.ndarray
    radius_m: np.ndarray
    cls: np.ndarray

    @classmethod
    def none(cls) -> Standing:
        """No standing tree."""
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.cls)


@dataclass(frozen=True)
class RepairResult:
    """Per-instance outcome of :func:`repair` (n = number of input instances).

    Attributes
    ----------
    xy_m
        (n, 2) positions after repair [m]; the input position for discarded instances.
    kept
        (n,) not discarded.
    status
        (n,) ``"kept"`` (unchanged), ``"moved"`` or ``"discarded"``.
    moved_m
        (n,) distance from the input position [m]; 0 for discarded instances.
    reason
        (n,) ``""`` or the discard reason, one of :data:`REASONS`.
    """

    xy_m: np.ndarray
    kept: np.ndarray
    status: np.ndarray
    moved_m: np.ndarray
    reason: np.ndarray

    def summary(self) -> dict:
        """Counts per status (``"kept"`` counts unchanged ones only) and per discard reason."""
        return {
            "kept": int(np.count_nonzero(self.status == "kept")),
            "moved": int(np.count_nonzero(self.status == "moved")),
            "discarded": int(np.count_nonzero(~self.kept)),
            "discarded_by_reason": {r: int(np.count_nonzero(self.reason == r)) for r in REASONS},
            "max_moved_m": float(self.moved_m.max(initial=0.0)),
        }


@dataclass(frozen=True, eq=False)
class RepairField:
    """Per-site rasters of the repair, all on ``grid``.

    Attributes
    ----------
    planting, obstacle
        (rows, cols) bool: the planting mask; ``exclusion | paths | ~lot``.
    sdf_m
        (rows, cols) S at pixel centres [m]: distance to the nearest obstacle pixel centre minus
        half a pixel outside obstacles, minus (distance to the nearest free pixel centre minus
        half a pixel) inside; the raster border counts as obstacle.
    grad
        (2, rows, cols) ∇S in world axes (x east, y north) [m/m], central differences.
    """

    grid: Grid
    planting: np.ndarray
    obstacle: np.ndarray
    sdf_m: np.ndarray
    grad: np.ndarray

    @classmethod
    def from_masks(cls, masks: Masks) -> RepairField:
        """Pre-compute the fields (the masks' obstacle clearance, shared with the style engine's
        context, and one exact distance transform, :mod:`~greenscapes.site.distance`); raises
        ValueError without a planting pixel."""
        if not masks.planting.any():
            raise ValueError("the site has no planting pixel")
        res = masks.grid.resolution_m
        obstacle = masks.obstacle
        outside = masks.obstacle_clearance_px() * res
        inside = distance_px(~obstacle) * res
        sdf = np.where(obstacle, 0.5 * res - inside, outside - 0.5 * res).astype(np.float32)
        d_row, d_col = np.gradient(sdf, res)
        grad = np.stack([d_col, -d_row]).astype(np.float32)
        return cls(masks.grid, masks.planting, obstacle, sdf, grad)

    @cached_property
    def _planting_window(self) -> Window:
        window = mask_window(self.planting, 0)
        assert window is not None  # from_masks checked
        return window

    @cached_property
    def _nearest_in_window(self) -> np.ndarray:
        """Flat raster index of the nearest planting pixel of each pixel of the planting pixels'
        box: the whole raster's transform there, since the rows and columns cut off hold no
        planting pixel and the transform's choices depend on pixel differences only."""
        rows, cols = self._planting_window
        idx = distance_transform_edt(~self.planting[rows, cols], return_distances=False, return_indices=True)
        return ((idx[0] + rows.start) * self.grid.width_px + idx[1] + cols.start).astype(np.int32)

    @cached_property
    def nearest_planting(self) -> np.ndarray:
        """(rows, cols) int32 flat index of the nearest planting pixel (EDT of ``~planting``)."""
        idx = distance_transform_edt(~self.planting, return_distances=False, return_indices=True)
        return (idx[0] * self.grid.width_px + idx[1]).astype(np.int32)

    def sample(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """S [m] and unit ∇S (zero where ∇S vanishes) at points, bilinear between pixel centres."""
        at = (self.grid.world_to_pixel(xy_m)[:, ::-1] - 0.5).T  # (row, col), pixel centres integral
        sdf, gx, gy = (map_coordinates(a, at, order=1, mode="nearest") for a in (self.sdf_m, *self.grad))
        g = np.column_stack([gx, gy]).astype(float)
        norm = np.linalg.norm(g, axis=1, keepdims=True)
        return sdf.astype(float), np.divide(g, norm, out=np.zeros_like(g), where=norm > 1e-9)

    def in_raster(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) finite and inside the raster."""
        return self.grid.lookup(np.ones(self.grid.shape, dtype=bool), xy_m, False)

    def plantable(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) inside the raster, on a planting pixel."""
        return self.grid.lookup(self.planting, xy_m, False)

    def snap(self, xy_m: np.ndarray) -> np.ndarray:
        """(n, 2) centre of the nearest planting pixel to the pixel containing each point [m]."""
        rows, cols = self.grid.pixel_index(xy_m)
        rows, cols = np.clip(rows, 0, self.grid.height_px - 1), np.clip(cols, 0, self.grid.width_px - 1)
        box_rows, box_cols = self._planting_window
        in_box = ((rows >= box_rows.start) & (rows < box_rows.stop) & (cols >= box_cols.start)
                  & (cols < box_cols.stop)).all()  # fmt: skip
        if in_box:
            nearest = self._nearest_in_window[rows - box_rows.start, cols - box_cols.start]
        else:
            nearest = self.nearest_planting[rows, cols]
        r, c = np.divmod(nearest, self.grid.width_px)
        return self.grid.pixel_to_world_xy(np.column_stack([c + 0.5, r + 0.5]))

    def footprint_hits(self, xy_m: np.ndarray, footprint_m: np.ndarray) -> np.ndarray:
        """(n,) the open disc D(x, f) meets an obstacle pixel square (rule 3, exact on the raster)."""
        uv = self.grid.world_to_pixel(xy_m)
        return _disc_hits(uv, np.asarray(footprint_m, dtype=float) / self.grid.resolution_m, self.obstacle)


@njit(cache=True)
def _disc_hits(uv: np.ndarray, radius_px: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """Per disc: does some obstacle (or out-of-raster) pixel square lie at distance < radius?"""
    rows, cols = obstacle.shape
    hit = np.zeros(uv.shape[0], dtype=np.bool_)
    for i in range(uv.shape[0]):
        u, v, f = uv[i, 0], uv[i, 1], radius_px[i]
        for r in range(int(np.floor(v - f)), int(np.floor(v + f)) + 1):
            dy = max(r - v, 0.0, v - r - 1.0)
            for c in range(int(np.floor(u - f)), int(np.floor(u + f)) + 1):
                dx = max(c - u, 0.0, u - c - 1.0)
                if dx * dx + dy * dy < f * f and (r < 0 or r >= rows or c < 0 or c >= cols or obstacle[r, c]):
                    hit[i] = True
                    break
            if hit[i]:
                break
    return hit


def _conflicts(
    xy_m: np.ndarray, radius_m: np.ndarray, cls: np.ndarray, config: RepairConfig, movable: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (k, 2) with d_ij < D_ij, sorted, their distances d_ij and required distances D_ij.

    With ``movable`` set, the entries from that index on are standing trees: pairs of two of them
    are not conflicts.
    """
    if len(xy_m) < 2:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0)
    reach = max(2.0 * float(radius_m.max()) * float(config.factor_matrix.max()), config.min_trunk_distance_m)
    pairs = cKDTree(xy_m).query_pairs(reach, output_type="ndarray").reshape(-1, 2)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    if movable is not None:
        pairs = pairs[pairs[:, 0] < movable]
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(xy_m[j] - xy_m[i], axis=1)
    need = config.min_distance_m(cls[i], cls[j], radius_m[i], radius_m[j])
    bad = d < need
    return pairs[bad], d[bad], need[bad]


def _check(
    xy_m: np.ndarray,
    radius_m: np.ndarray,
    cls: np.ndarray,
    field: RepairField,
    config: RepairConfig,
    standing: Standing,
) -> np.ndarray:
    """(n,) object array of reasons (:func:`violations`)."""
    reason = np.full(len(xy_m), "", dtype=object)
    inside = field.in_raster(xy_m)
    ok = field.plantable(xy_m)
    reason[inside & ~ok] = NOT_PLANTABLE
    reason[~inside] = OUTSIDE
    idx = np.flatnonzero(ok)
    hits = field.footprint_hits(xy_m[idx], config.footprint_factor * radius_m[idx])
    reason[idx[hits]] = FOOTPRINT
    idx = idx[~hits]
    pairs = _conflicts(*_with_standing(xy_m[idx], radius_m[idx], cls[idx], standing), config, len(idx))[0]
    movable = pairs.ravel()
    reason[idx[movable[movable < len(idx)]]] = SPACING
    return reason


def _with_standing(
    xy_m: np.ndarray, radius_m: np.ndarray, cls: np.ndarray, standing: Standing
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The instance arrays followed by the standing trees'."""
    return (
        np.vstack([xy_m, standing.xy_m]),
        np.concatenate([radius_m, standing.radius_m]),
        np.concatenate([cls, standing.cls]),
    )


def violations(
    xy_m: np.ndarray,
    radius_m: np.ndarray,
    cls: np.ndarray,
    field: RepairField,
    config: RepairConfig = RepairConfig(),
    standing: Standing | None = None,
) -> np.ndarray:
    """(n,) the first broken rule of each instance (module docstring), ``""`` if feasible.

    Spacing is checked among the instances that pass rules 1–3 and the ``standing`` trees,
    symmetrically: both instances of a conflicting pair get ``"spacing"``.
    """
    xy, r, c = _inputs(xy_m, radius_m, cls)
    return _check(xy, r, c, field, config, standing or Standing.none()).astype(str)


def repair(
    xy_m: np.ndarray,
    radius_m: np.ndarray,
    cls: np.ndarray,
    field: RepairField,
    config: RepairConfig = RepairConfig(),
    standing: Standing | None = None,
) -> RepairResult:
    """Make a layout feasible around the ``standing`` trees: snap, push, discard (module
    docstring); the output passes :func:`violations` and a feasible input comes back unchanged."""
    standing = standing or Standing.none()
    xy0, r, c = _inputs(xy_m, radius_m, cls)
    alive = field.in_raster(xy0)
    xy = xy0.copy()
    off = alive & ~field.plantable(xy0)
    xy[off] = field.snap(xy0[off])
    f_m = config.footprint_factor * r
    margin_m = config.push_margin_px * field.grid.resolution_m
    idx = np.flatnonzero(alive)
    for _ in range(config.max_iterations):
        p, q = xy[idx], f_m[idx]
        hit = field.footprint_hits(p, q)
        pairs, d, need = _conflicts(*_with_standing(p, r[idx], c[idx], standing), config, len(p))
        if not hit.any() and not len(pairs):
            break
        push = _spacing_push(pairs, d, need, np.vstack([p, standing.xy_m]),
                             np.vstack([xy0[idx], standing.xy_m]), len(p), config)  # fmt: skip
        p = p + push
        act = np.flatnonzero(hit | push.any(axis=1))
        sdf, normal = field.sample(p[act])
        depth = q[act] - sdf
        step = np.where(hit[act] | (depth > 0), np.maximum(depth, 0.0) + margin_m, 0.0)
        p[act] += normal * step[:, None]
        off = ~field.plantable(p)
        p[off] = field.snap(p[off])
        xy[idx] = p
    reason = _check(xy, r, c, field, config, standing)
    reason[reason == SPACING] = ""
    reason[_greedy_discard(xy, r, c, reason == "", config, standing)] = SPACING
    kept = reason == ""
    xy[~kept] = xy0[~kept]
    moved = np.zeros(len(xy))
    moved[kept] = np.linalg.norm(xy[kept] - xy0[kept], axis=1)
    status = np.where(kept, np.where(moved > 0, "moved", "kept"), "discarded")
    return RepairResult(xy, kept, status, moved, reason.astype(str))


def _spacing_push(
    pairs: np.ndarray,
    d: np.ndarray,
    need: np.ndarray,
    xy_m: np.ndarray,
    xy0_m: np.ndarray,
    movable: int,
    config: RepairConfig,
) -> np.ndarray:
    """(movable, 2) pushes that separate the conflicting ``pairs``: half of (D − d + slack) each
    along x_j − x_i (coincident: along the input positions' difference, else +x); the whole of it
    for an instance whose partner is a standing tree (index ≥ ``movable``), which does not move."""
    i, j = pairs[:, 0], pairs[:, 1]
    delta = np.where((d > 0)[:, None], xy_m[j] - xy_m[i], xy0_m[j] - xy0_m[i])
    norm = np.linalg.norm(delta, axis=1, keepdims=True)
    unit = np.divide(delta, norm, out=np.tile([1.0, 0.0], (len(d), 1)), where=norm > 0)
    share = np.where(j < movable, 0.5, 1.0)
    step = (share * (need - d + config.spacing_slack_m))[:, None] * unit
    both = j < movable
    target = np.concatenate([i, j[both]])
    return _sum_by_target(target, np.vstack([-step, step[both]]), movable)


def _sum_by_target(target: np.ndarray, vec: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) sums of the rows of ``vec`` per target, added in the order of their values, so that
    the rounding does not depend on the input order."""
    order = np.lexsort((vec[:, 1], vec[:, 0], target))
    t, v = target[order], vec[order]
    return np.column_stack([np.bincount(t, weights=v[:, k], minlength=n) for k in (0, 1)])


def _greedy_discard(
    xy_m: np.ndarray,
    radius_m: np.ndarray,
    cls: np.ndarray,
    valid: np.ndarray,
    config: RepairConfig,
    standing: Standing,
) -> np.ndarray:
    """Indices to discard so that no spacing conflict remains among ``valid`` instances and the
    standing trees: the standing trees are kept, then the conflicting instances are visited by
    decreasing radius (ties: by x, y, then index), each kept unless it conflicts with one already
    kept."""
    idx = np.flatnonzero(valid)
    n = len(xy_m)
    local = _conflicts(*_with_standing(xy_m[idx], radius_m[idx], cls[idx], standing), config, len(idx))[0]
    ids = np.concatenate([idx, n + np.arange(len(standing))])  # standing trees get ids n, n + 1, …
    pairs = ids[local]
    neighbours: dict[int, list[int]] = {}
    for a, b in pairs.tolist():
        neighbours.setdefault(a, []).append(b)
        neighbours.setdefault(b, []).append(a)
    kept: set[int] = {k for k in neighbours if k >= n}
    dropped = []
    for k in sorted(
        (k for k in neighbours if k < n), key=lambda k: (-radius_m[k], xy_m[k, 0], xy_m[k, 1], k)
    ):
        if kept.isdisjoint(neighbours[k]):
            kept.add(k)
        else:
            dropped.append(k)
    return np.array(dropped, dtype=np.int64)


def _inputs(xy_m: np.ndarray, radius_m: np.ndarray, cls: np.ndarray) -> tuple[np.ndarray, ...]:
    """Validated float (n, 2), float (n,) and int (n,) copies of the instance arrays."""
    xy = np.array(xy_m, dtype=float).reshape(-1, 2)
    r = np.array(radius_m, dtype=float).reshape(-1)
    c = np.array(cls, dtype=np.int64).reshape(-1)
    if not len(xy) == len(r) == len(c):
        raise ValueError(f"inconsistent instance arrays: {len(xy)}, {len(r)}, {len(c)}")
    if not (np.isfinite(r) & (r > 0)).all() or ((c < 0) | (c >= len(PLANT_CLASSES))).any():
        raise ValueError("radii must be finite and > 0, classes indices into PLANT_CLASSES")
    return xy, r, c
