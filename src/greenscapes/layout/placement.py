"""Greedy placement with spacing rules: candidates are accepted in order when they fit.

A candidate i (class, centre, crown radius r_i) is accepted when

- its centre is on the planting mask, its footprint (the repair's φ·r, :data:`FOOTPRINT_FACTOR`)
  clear of obstacles (:attr:`~greenscapes.layout.context.SiteContext.clear_m`), at least
  ``min_editable`` of its plan symbol (the disc painted for it, q·r:
  :data:`~greenscapes.layout.instances.PLAN_SYMBOL_SCALE`) lies on editable grass reachable from
  the trunk, and at most ``max_beyond`` on grass beyond a path or another non-editable strip (the
  proposer paints grass only, and a symbol in plan is one piece; the crown may overhang a path);
- it keeps clear of every accepted instance j: ‖x_i − x_j‖ ≥ f·(r_i + r_j) + c, where f
  (:func:`pair_factor`) is the candidate's ``touch`` factor for an instance of its own group
  (clumps, rows and hedges whose crowns touch: :data:`MIN_TOUCH` ≤ f < 1) and the layer's
  ``between`` factor otherwise (default 1: crowns of different groups do not overlap; below 1 for a
  closed canopy, as in a woodland), never so low that the two plan symbols could not be told apart
  (:data:`MIN_SYMBOL_TOUCH`, :data:`MIN_CROSS_SYMBOL_TOUCH`); c is the layer's extra
  ``clearance_m`` (default 0), not kept between two of one group and class;
- a clump member (layers with ``min_trees``) that the planting tolerance pushed too close to one of
  its own clump is moved out to the spacing (:meth:`Placer.settled`), and must still touch the
  clump (:meth:`Placer._joins`);
- and, for layers with ``min_run``, its group (a row) keeps at least that many members.
- it lies outside every reserved open area (lawns kept free by a style);
- and it keeps clear of the crowns of the trees kept standing (``ctx.standing_*``), which enter as
  accepted instances of their own group: ‖x_i − x_j‖ ≥ r_i + r_j + c.

Neighbour look-ups use a uniform hash grid with cells of twice the largest radius.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from greenscapes.layout.context import SiteContext
from greenscapes.layout.instances import PLAN_SYMBOL_SCALE, Instances
from greenscapes.layout.repair import RepairConfig
from greenscapes.plants.species import PLANT_CLASSES

#: Smallest fraction of a crown disc that must lie on editable grass reachable from its centre.
MIN_EDITABLE_FRACTION = 0.8
#: Largest fraction of a crown disc that may lie on grass beyond a non-editable strip.
MAX_BEYOND_FRACTION = 0.05
#: Smallest centre distance of two painted symbols over their radii sum: symbols overlap by at
#: most a quarter of it, so that the plan still shows each one and extraction can split them
#: (centre distance ≥ 1.5 ρ for equal symbols; at 0.6, extraction found 37 of 51 large trees of a
#: woodland).
MIN_SYMBOL_TOUCH = 0.75
#: Smallest ``touch`` factor of the crowns: the symbols' limit on crowns drawn at q of their radius
#: (:data:`~greenscapes.layout.instances.PLAN_SYMBOL_SCALE`), 0.75·0.8 = 0.6, the repair's
#: tree-tree spacing (:data:`~greenscapes.layout.repair.DEFAULT_SPACING_FACTOR`).
MIN_TOUCH = MIN_SYMBOL_TOUCH * float(PLAN_SYMBOL_SCALE.min())
#: Smallest centre distance of two painted symbols of different classes over their radii sum: the
#: one painted later cuts the other's outline, which extraction then splits unless the cut is shallow
#: (at 0.75, it found 142 large trees of 120 on Kaisaniemen puisto; 57 of 48 in a woodland at 0.81).
MIN_CROSS_SYMBOL_TOUCH = 0.9
SHRUB = PLANT_CLASSES.index("shrub")
#: :data:`~greenscapes.layout.instances.PLAN_SYMBOL_SCALE` as Python floats (the spacing rule is
#: checked pair by pair, where numpy's scalars cost more than the arithmetic).
_SYMBOL_SCALE = tuple(float(q) for q in PLAN_SYMBOL_SCALE)
#: How many times :meth:`Placer.settled` moves a clump member away from one of its own clump.
SETTLE_MOVES = 3
#: A clump member joins its clump when it stands within this many times the pair's spacing of a
#: member already in (members are grown at 1-1.05 times it, then moved by the planting tolerance).
JOIN_SLACK = 1.35
#: φ of the repair's footprint rule: the placer keeps the footprint φ·r clear of obstacles too.
FOOTPRINT_FACTOR = RepairConfig().footprint_factor


def pair_factor(cls_i: int, cls_j: int, same_group: bool, touch: float, between: float = 1.0) -> float:
    """Smallest centre distance of two new crowns over their radii sum (module docstring).

    f = max(``touch`` if they are of one group else ``between``, s·max(q_i, q_j)), s the symbols'
    floor: :data:`MIN_SYMBOL_TOUCH` for two of one class, :data:`MIN_CROSS_SYMBOL_TOUCH` for two
    classes, so that the painted symbols (q·r) can still be split.
    """
    floor = MIN_SYMBOL_TOUCH if cls_i == cls_j else MIN_CROSS_SYMBOL_TOUCH
    f = touch if same_group else between
    return max(f, floor * max(_SYMBOL_SCALE[cls_i], _SYMBOL_SCALE[cls_j]))


@dataclass
class Placer:
    """Accepted instances and the rules that admit new ones."""

    ctx: SiteContext
    max_radius_m: float = 10.0
    min_editable: float = MIN_EDITABLE_FRACTION
    max_beyond: float = MAX_BEYOND_FRACTION
    cls: list[int] = field(default_factory=list)
    xy: list[tuple[float, float]] = field(default_factory=list)
    radius: list[float] = field(default_factory=list)
    group: list[int] = field(default_factory=list)
    open_areas: list[tuple[float, float, float]] = field(default_factory=list)
    _cells: dict[tuple[int, int], list[int]] = field(default_factory=lambda: defaultdict(list))
    n_standing: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        standing = self.ctx.standing_radius_m
        self.max_radius_m = max(self.max_radius_m, float(standing.max(initial=0.0)))
        for (x, y), r in zip(self.ctx.standing_xy_m, standing, strict=True):
            self.add(float(x), float(y), float(r), cls=-1, group=-1)
        self.n_standing = len(standing)

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        size = 2.0 * self.max_radius_m
        return (int(np.floor(x / size)), int(np.floor(y / size)))

    def reserve_open(self, x: float, y: float, radius_m: float) -> None:
        """Keep a disc free of instances (an open lawn or plaza)."""
        self.open_areas.append((x, y, radius_m))

    def site_ok(self, xy_m: np.ndarray, radius_m: np.ndarray, cls: np.ndarray) -> np.ndarray:
        """(n,) the site rules for candidates (planting centre, crown on grass, open areas)."""
        ok = self.ctx.plantable(xy_m) & (self.ctx.clear_at(xy_m) >= FOOTPRINT_FACTOR * radius_m)
        if ok.any():
            symbol = PLAN_SYMBOL_SCALE[np.asarray(cls)[ok]] * radius_m[ok]
            reach, beyond = self.ctx.crown_on_grass(xy_m[ok], symbol)
            ok[ok] = (reach >= self.min_editable) & (beyond <= self.max_beyond)
        for ox, oy, orad in self.open_areas:
            ok &= np.hypot(xy_m[:, 0] - ox, xy_m[:, 1] - oy) >= orad + radius_m
        return ok

    def clear(
        self, x: float, y: float, r: float, cls: int, group: int, touch: float, clearance_m: float = 0.0,
        between: float = 1.0,
    ) -> bool:  # fmt: skip
        """Whether a crown at (x, y) keeps the spacing rule against every accepted instance
        (``between``: the factor f_b of the crowns of other groups, module docstring)."""
        return self.conflict(x, y, r, cls, group, touch, clearance_m, between, first=True) is None

    def conflict(
        self, x: float, y: float, r: float, cls: int, group: int, touch: float, clearance_m: float = 0.0,
        between: float = 1.0, first: bool = False,
    ) -> tuple[int, float] | None:  # fmt: skip
        """The accepted instance j a crown at (x, y) is nearest to breaking the spacing rule with
        (the largest shortfall need − ‖x − x_j‖), and the distance ``need`` it asks; None when the
        rule holds against all. With ``first``, the first instance found that it breaks the rule
        with (enough to tell whether it fits)."""
        cx, cy = self._cell(x, y)
        # f against each class, in the candidate's group and out of it
        own = [pair_factor(cls, c, True, touch, between) for c in range(len(PLANT_CLASSES))]
        other = [pair_factor(cls, c, False, touch, between) for c in range(len(PLANT_CLASSES))]
        # every need is at most f_max·(r + r_max) + clearance; a crown nearer than that stands at
        # most ⌈need / cell⌉ cells away
        f_max = max(1.0, *own, *other)
        reach = math.ceil((f_max * (r + self.max_radius_m) + clearance_m) / (2.0 * self.max_radius_m))
        groups, classes, radii, xy, cells = self.group, self.cls, self.radius, self.xy, self._cells
        worst: tuple[int, float] | None = None
        short_m = 0.0
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                for j in cells.get((cx + dx, cy + dy), ()):
                    if groups[j] == -1:  # a standing tree: crowns apart
                        f, extra = 1.0, clearance_m
                    elif groups[j] == group:
                        f = own[classes[j]]
                        extra = 0.0 if classes[j] == cls else clearance_m
                    else:
                        f, extra = other[classes[j]], clearance_m
                    need = f * (r + radii[j]) + extra
                    jx, jy = xy[j]
                    gap = need - math.hypot(x - jx, y - jy)
                    if gap > short_m:
                        worst, short_m = (j, need), gap
                        if first:
                            return worst
        return worst

    def settled(
        self, x: float, y: float, r: float, cls: int, group: int, touch: float, clearance_m: float,
        between: float, moves: int = SETTLE_MOVES,
    ) -> tuple[float, float] | None:  # fmt: skip
        """Where a clump member planted at (x, y) ends up: moved straight away from the member of
        its own group it is too close to, to the spacing distance, at most ``moves`` times (a
        planter keeps the spacing from the trees already in; the planting tolerance had pushed it
        in), then, if it moved, checked against the site rules. None when it still breaks a rule, or
        is too close to a crown of another group (that is not moved for)."""
        for move in range(moves + 1):
            hit = self.conflict(x, y, r, cls, group, touch, clearance_m, between)
            if hit is None:  # the caller checked the site at the spot as planted
                moved_ok = move == 0 or self.site_ok(np.array([[x, y]]), np.array([r]), np.array([cls]))[0]
                return (x, y) if moved_ok else None
            j, need = hit
            if self.group[j] != group:
                return None
            jx, jy = self.xy[j]
            d = math.hypot(x - jx, y - jy)
            ux, uy = ((x - jx) / d, (y - jy) / d) if d > 1e-9 else (1.0, 0.0)
            x, y = jx + ux * (need + 1e-6), jy + uy * (need + 1e-6)
        return None

    def add(self, x: float, y: float, r: float, cls: int, group: int) -> None:
        """Accept an instance (callers check :meth:`clear` and :meth:`site_ok` first)."""
        self._cells[self._cell(x, y)].append(len(self.cls))
        self.cls.append(cls)
        self.xy.append((x, y))
        self.radius.append(r)
        self.group.append(group)

    def place(
        self,
        xy_m: np.ndarray,
        radius_m: np.ndarray,
        cls: np.ndarray,
        group: np.ndarray,
        touch: float,
        mirror: np.ndarray | None = None,
        limit: int | None = None,
        clearance_m: float = 0.0,
        between: float = 1.0,
        min_trees: int = 0,
    ) -> int:
        """Try candidates in order; with ``mirror`` (n, 2), each candidate and its mirror image are
        accepted together or not at all; stop after ``limit`` instances. With ``min_trees``, each
        run of consecutive candidates of one group (a clump) that gets fewer trees than that is
        taken back whole, and the group's later candidates (its edge shrubs) are skipped. Returns the
        number added."""
        if len(xy_m) == 0:
            return 0
        if min_trees:
            return self._place_groups(xy_m, radius_m, cls, group, touch, clearance_m, between, min_trees)
        touch, between = max(touch, MIN_TOUCH), max(between, MIN_TOUCH)
        ok = self.site_ok(xy_m, radius_m, cls)
        if mirror is not None:
            ok &= self.site_ok(mirror, radius_m, cls)
        added = 0
        for i in np.flatnonzero(ok):
            if limit is not None and added >= limit:
                break
            x, y, r, c, g = (
                float(xy_m[i, 0]),
                float(xy_m[i, 1]),
                float(radius_m[i]),
                int(cls[i]),
                int(group[i]),
            )
            if not self.clear(x, y, r, c, g, touch, clearance_m, between):
                continue
            if mirror is not None:
                mx, my = float(mirror[i, 0]), float(mirror[i, 1])
                on_axis = (mx - x) ** 2 + (my - y) ** 2 < (0.5 * r) ** 2
                if not on_axis and (
                    not self.clear(mx, my, r, c, g, touch, clearance_m, between)
                    or (mx - x) ** 2 + (my - y) ** 2 < (touch * 2 * r) ** 2
                ):
                    continue
                self.add(x, y, r, c, g)
                added += 1
                if not on_axis:
                    self.add(mx, my, r, c, g)
                    added += 1
                continue
            self.add(x, y, r, c, g)
            added += 1
        return added

    def _place_groups(
        self, xy_m: np.ndarray, radius_m: np.ndarray, cls: np.ndarray, group: np.ndarray, touch: float,
        clearance_m: float, between: float, min_trees: int,
    ) -> int:  # fmt: skip
        """:meth:`place` with ``min_trees`` (no mirror, no limit)."""
        touch, between = max(touch, MIN_TOUCH), max(between, MIN_TOUCH)
        ok = self.site_ok(xy_m, radius_m, cls)
        dropped: set[int] = set()
        added, i, n = 0, 0, len(xy_m)
        while i < n:
            g = int(group[i])
            end = i
            while end < n and int(group[end]) == g:
                end += 1
            if g in dropped:
                i = end
                continue
            first, trees = len(self.cls), 0
            for k in range(i, end):
                x, y, r, c = float(xy_m[k, 0]), float(xy_m[k, 1]), float(radius_m[k]), int(cls[k])
                spot = self.settled(x, y, r, c, g, touch, clearance_m, between) if ok[k] else None
                if spot is not None and (c == SHRUB or trees == 0 or self._joins(*spot, r, c, first, touch)):
                    self.add(*spot, r, c, g)
                    trees += c != SHRUB
            has_trees = bool(np.any(cls[i:end] != SHRUB))
            if has_trees and trees < min_trees:
                self._truncate(first)
                dropped.add(g)
            else:
                added += len(self.cls) - first
            i = end
        return added

    def _joins(self, x: float, y: float, r: float, cls: int, first: int, touch: float) -> bool:
        """Whether a crown touches a tree accepted since index ``first`` (its clump so far): a centre
        distance within :data:`JOIN_SLACK` times the pair's spacing (:func:`pair_factor`). A clump is
        grown with each member touching an earlier one; a member whose neighbour was refused would
        otherwise stand alone."""
        for j in range(first, len(self.cls)):
            if self.cls[j] == SHRUB:
                continue
            need = pair_factor(cls, self.cls[j], True, touch) * (r + self.radius[j])
            jx, jy = self.xy[j]
            if math.hypot(x - jx, y - jy) <= JOIN_SLACK * need:
                return True
        return False

    def _truncate(self, count: int) -> None:
        """Take back the instances added after the first ``count``."""
        for j in range(count, len(self.cls)):
            self._cells[self._cell(*self.xy[j])].remove(j)
        del self.cls[count:], self.xy[count:], self.radius[count:], self.group[count:]

    def prune_groups(self, first_index: int, min_count: int) -> int:
        """Remove the groups added since ``first_index`` that kept fewer than ``min_count``
        members (a lone tree left of an allée reads as an accident, not a row). Returns the
        number removed."""
        recent = self.group[first_index:]
        counts: dict[int, int] = {}
        for g in recent:
            counts[g] = counts.get(g, 0) + 1
        drop = {g for g, n in counts.items() if n < min_count}
        if not drop:
            return 0
        keep = [i for i in range(len(self.cls)) if i < first_index or self.group[i] not in drop]
        removed = len(self.cls) - len(keep)
        self.cls, self.xy = [self.cls[i] for i in keep], [self.xy[i] for i in keep]
        self.radius, self.group = [self.radius[i] for i in keep], [self.group[i] for i in keep]
        self._cells = defaultdict(list)
        for i, (x, y) in enumerate(self.xy):
            self._cells[self._cell(x, y)].append(i)
        return removed

    def instances(self) -> Instances:
        """The accepted instances in pixel space (the standing trees left out)."""
        k = self.n_standing
        if len(self.cls) == k:
            return Instances.empty()
        xy = np.array(self.xy[k:])
        return Instances(
            cls=np.array(self.cls[k:], dtype=np.int64),
            uv_px=self.ctx.grid.world_to_pixel(xy),
            radius_px=PLAN_SYMBOL_SCALE[np.array(self.cls[k:], dtype=np.int64)]
            * np.array(self.radius[k:])
            / self.ctx.grid.resolution_m,
        )
