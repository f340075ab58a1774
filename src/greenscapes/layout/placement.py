"""Greedy placement with spacing rules: candidates are accepted in order when they fit.

A candidate i (class, centre, crown radius r_i) is accepted when

- its centre is on the planting mask, its footprint (the repair's φ·r, :data:`FOOTPRINT_FACTOR`)
  clear of obstacles (:attr:`~greenscapes.layout.context.SiteContext.clear_m`), at least
  ``min_editable`` of its plan symbol (the disc painted for it, q·r:
  :data:`~greenscapes.layout.instances.PLAN_SYMBOL_SCALE`) lies on editable grass reachable from
  the trunk, and at most ``max_beyond`` on grass beyond a path or another non-editable strip (the
  proposer paints grass only, and a symbol in plan is one piece; the crown may overhang a path);
- it keeps clear of every accepted instance j: ‖x_i − x_j‖ ≥ f·(r_i + r_j), where f is the
  candidate's ``touch`` factor for instances of the same group and class, large and small trees
  counting as one (clumps of mixed trees, rows and hedges whose crowns touch: :data:`MIN_TOUCH`
  ≤ f < 1), and ‖x_i − x_j‖ ≥ f_b·(r_i + r_j) + c
  otherwise, f_b the layer's ``between`` factor (default 1: crowns of different groups do not
  overlap; below 1 for a closed canopy, as in a woodland, down to :data:`MIN_TOUCH`) and c its extra
  ``clearance_m`` (default 0);
- and, for layers with ``min_run``, its group (a row) keeps at least that many members.
- it lies outside every reserved open area (lawns kept free by a style);
- and it keeps clear of the crowns of the trees kept standing (``ctx.standing_*``), which enter as
  accepted instances of their own group: ‖x_i − x_j‖ ≥ r_i + r_j + c.

Neighbour look-ups use a uniform hash grid with cells of twice the largest radius.
"""

from __future__ import annotations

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
#: Smallest ``touch`` of a large and a small tree of one group: their symbols at most 0.9 of their
#: radii sum apart (a symbol painted over one of another class cuts its outline, which extraction
#: then splits; at 0.75 it found 142 large trees of 120 on Kaisaniemen puisto).
KIN_TOUCH = 0.9 * float(PLAN_SYMBOL_SCALE.min())
SHRUB = PLANT_CLASSES.index("shrub")
#: φ of the repair's footprint rule: the placer keeps the footprint φ·r clear of obstacles too.
FOOTPRINT_FACTOR = RepairConfig().footprint_factor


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
        cx, cy = self._cell(x, y)
        reach = 1 + int(clearance_m // (2.0 * self.max_radius_m)) + 1
        for dx in range(-reach, reach + 1):
            for dy in range(-reach, reach + 1):
                for j in self._cells.get((cx + dx, cy + dy), ()):
                    in_group = self.group[j] == group
                    same = in_group and self.cls[j] == cls
                    kin = in_group and not same and self.cls[j] != SHRUB and cls != SHRUB
                    standing = self.group[j] == -1
                    f = touch if same else max(touch, KIN_TOUCH) if kin else (1.0 if standing else between)
                    if not standing:  # the symbols must stay apart enough to be split
                        f = max(f, MIN_SYMBOL_TOUCH * max(PLAN_SYMBOL_SCALE[cls], PLAN_SYMBOL_SCALE[self.cls[j]]))
                    need = f * (r + self.radius[j]) + (0.0 if same else clearance_m)
                    jx, jy = self.xy[j]
                    if (x - jx) ** 2 + (y - jy) ** 2 < need * need:
                        return False
        return True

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
                if ok[k] and self.clear(x, y, r, c, g, touch, clearance_m, between):
                    self.add(x, y, r, c, g)
                    trees += c != SHRUB
            has_trees = bool(np.any(cls[i:end] != SHRUB))
            if has_trees and trees < min_trees:
                self._truncate(first)
                dropped.add(g)
            else:
                added += len(self.cls) - first
            i = end
        return added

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
