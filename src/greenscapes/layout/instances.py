"""Instances as structure-of-arrays: what a proposal holds and extraction returns.

Pixel coordinates are continuous (u, v) = (column, row) on the site grid: pixel (col, row) covers
u ∈ [col, col + 1), v ∈ [row, row + 1), so its centre is (col + 0.5, row + 0.5). World positions
come from T⁻¹ (:meth:`greenscapes.geo.Grid.pixel_to_world_xy`).

A proposal is a plan, and a plan draws each crown as a symbol smaller than the crown:
ρ = q·r with q = :data:`PLAN_SYMBOL_SCALE` (planting plans draw crowns at their spread some ten to
fifteen years after planting, about 0.7–0.8 of the mature spread, so that a clump or a pleached
row stays legible). ``radius_px`` is the symbol's radius ρ; :meth:`Instances.radius_m` is the
crown's, ρ/q. With q = 0.8 the symbols of crowns that overlap at the repair's tree-tree limit
(centres 0.6 of their radii sum apart, :data:`~greenscapes.layout.repair.DEFAULT_SPACING_FACTOR`)
stand 0.75 of the symbols' radii sum apart, which extraction still splits
(:data:`~greenscapes.layout.placement.MIN_SYMBOL_TOUCH`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from greenscapes.geo import Grid
from greenscapes.plants.species import PLANT_CLASSES

#: q per plant class (index of :data:`PLANT_CLASSES`), a plan symbol's radius over its crown's
#: (module docstring): 0.8 for trees; 1 for shrubs, drawn at their spread as massed shrubs are
#: (their symbols at 0.8 would fall under the extractor's size limit on a coarse grid).
PLAN_SYMBOL_SCALE = np.array([0.8 if name != "shrub" else 1.0 for name in PLANT_CLASSES])


@dataclass(frozen=True)
class Instances:
    """n vegetation instances in pixel space.

    Attributes
    ----------
    cls
        (n,) int index into :data:`~greenscapes.plants.species.PLANT_CLASSES`.
    uv_px
        (n, 2) crown centres (u, v) [px].
    radius_px
        (n,) the plan symbol's radius ρ = q·r [px], the size proxy.
    """

    cls: np.ndarray
    uv_px: np.ndarray
    radius_px: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.cls)
        if self.uv_px.shape != (n, 2) or self.radius_px.shape != (n,):
            raise ValueError(
                f"inconsistent instance arrays: {self.cls.shape}, {self.uv_px.shape}, {self.radius_px.shape}"
            )

    @classmethod
    def empty(cls) -> Instances:
        """No instances."""
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0))

    @classmethod
    def concat(cls, parts: list[Instances]) -> Instances:
        """All instances of ``parts``, in order."""
        if not parts:
            return cls.empty()
        return cls(
            np.concatenate([p.cls for p in parts]).astype(np.int64),
            np.concatenate([p.uv_px for p in parts]).reshape(-1, 2),
            np.concatenate([p.radius_px for p in parts]),
        )

    def __len__(self) -> int:
        return len(self.cls)

    def subset(self, keep: np.ndarray) -> Instances:
        """The instances selected by a boolean mask or index array."""
        return Instances(self.cls[keep], self.uv_px[keep], self.radius_px[keep])

    def counts(self) -> dict[str, int]:
        """Number of instances per class name."""
        return {name: int(np.count_nonzero(self.cls == i)) for i, name in enumerate(PLANT_CLASSES)}

    def xy_m(self, grid: Grid) -> np.ndarray:
        """(n, 2) centres in local metres (T⁻¹)."""
        return grid.pixel_to_world_xy(self.uv_px)

    def radius_m(self, grid: Grid) -> np.ndarray:
        """(n,) crown radii r = ρ/q [m]."""
        return self.radius_px * grid.resolution_m / PLAN_SYMBOL_SCALE[self.cls]
