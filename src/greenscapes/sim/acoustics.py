"""Acoustic attenuation by vegetation: a 3-D diffusion model with decay (METHODS "Acoustic exposure").

The time-integrated energy Ē = ∫E dt of an impulsive point source of energy Q solves

    −∇·(D∇Ē) + λ·Ē = Q·δ(x − x_s),

on the voxel grid of :mod:`greenscapes.sim.acoustic_grid` (coefficients, boundaries and every constant
there and in :class:`~greenscapes.sim.acoustic_grid.AcousticConfig`). The discrete source puts
q = Q/h³ [J/m³] in the voxel containing x_s, so Σ_voxels h³·λ·Ē + (boundary outflow) = Q.

Excess attenuation at receiver r: ΔL_r = −10·log10(Ē_with(r)/Ē_free(r)) [dB], Ē at the receiver by
trilinear interpolation of the voxel-centred field, "free" the same grid, source, buildings and
boundaries without vegetation. Two means over the R receivers:

- ``attenuation_db_mean`` = (1/R)·Σ_r ΔL_r, the arithmetic mean of the receivers' ΔL (the objective's
  term, METHODS "Acoustic exposure": every receiver counts alike);
- ``acoustic_db`` = −10·log10(Σ_r Ē_with(r) / Σ_r Ē_free(r)), the attenuation of the energy mean,
  i.e. of the summed exposure; it is dominated by the loudest receivers (those nearest the source)
  and says little about what the planting does for the others.

Both are NaN when there are no receivers (the :class:`~greenscapes.evaluate.Evaluator` reports them
as absent).

Site set-up (:class:`AcousticModel`, once per site):

- source: a point at ``source_height_m`` on the roads of the highest-ranked class present in the
  site (:data:`ROAD_RANK`; ``_link`` roads rank as their road), the point of those centrelines
  nearest to the lot (a point source standing for the nearest stretch of the main road); or a
  point (x_m, y_m) given by the user;
- domain: the bounding box of the lot and the source, grown by ``margin_m``, clipped to the site
  bounds; ``height_m`` high;
- buildings: voxels whose column centre lies inside a footprint and whose centre is below its height;
- receivers: ``n_receivers`` points at ``receiver_height_m`` where people listen, by farthest-point
  sampling over candidate pixel centres (:func:`_receivers_xy`). The candidates are the path pixels
  inside the lot, outside buildings and at least ``min_source_distance_m`` (15 m) horizontally from
  the source point and, for the default source, from the centrelines of the roads it stands for
  (:func:`source_roads`; METHODS: a receiver at the kerb measures the road, not the planting — a
  path along the kerb 15 m down the road from the source point is still at the kerb). The first
  receiver is the candidate nearest the source, each next one the candidate farthest from those
  chosen (ties: the first in raster order) — deterministic and evenly spread over the network.
  Fall-back when fewer than ``n_receivers`` path pixels qualify: the grass pixels of the lot
  (``masks.editable``) under the same rules; when fewer than ``n_receivers`` of those qualify too,
  the larger of the two candidate sets (paths on a tie) gives as many receivers as it has pixels —
  fewer receivers, none for a lot that lies wholly within 15 m of the source (the acoustic metrics
  are then absent). :attr:`AcousticModel.receiver_surface` says which: ``"paths"``, ``"grass"`` or
  ``"none"`` (``"given"`` for :meth:`AcousticModel.from_grid`);
- the free-field operator A_free and Ē_free in two stages: (1) PCG preconditioned by a smoothed-
  aggregation hierarchy (pyamg) with the constants as near-null space, stopped at the relative
  residual :data:`FREE_FIELD_RTOL`; (2) a second hierarchy with Ē_free itself as near-null space
  (A_free·Ē_free = 0 away from the source voxel, so its coarse spaces hold fields Ē_free·(smooth
  factor): the relative correction the vegetation causes, to the same relative accuracy at receivers
  where Ē is 10⁻¹⁵ of its peak as near the source), then PCG from the stage-1 field until the stop
  below with τ = :data:`FREE_FIELD_TOL_DB`. Only the stage-2 hierarchy is kept. Ē_free and that
  hierarchy (float32 levels, the coarsest Cholesky factor) go to the on-disk cache of
  :mod:`greenscapes.cache`, keyed by the grid, buildings, source, receivers, constants, this code
  and the numerical environment: a later set-up of the same site reads them (tens of milliseconds
  instead of seconds) and gives bit-identical metrics.

Per scene (:meth:`AcousticModel.evaluate`): voxelise the crowns, overwrite only the rows of A that
touch vegetation (the CSR pattern is fixed; the rows of the previous scene are restored first), and
solve with preconditioned conjugate gradients for the correction δ = Ē_with − Ē_free,
A·δ = q − A·Ē_free, from δ = 0 (the free field as initial guess), or from the correction δ_a of a
fixed reference planting set once by :meth:`AcousticModel.anchor` (a refinement anchors on its
prior: its candidates then converge in about 3 iterations instead of 4). Never from the previous
scene's solution, so the metrics do not depend on the order of evaluation. The preconditioner is one
float32 V-cycle of the stage-2 hierarchy whose finest level is the vegetated matrix itself (its
smoother sees the new rows, the coarse levels are those of the free field).

Stop after iteration k when both

    ‖r_k‖₂ ≤ ``rtol``·‖r_0‖₂   and   max_r 10·|log10(E_r^(k) / E_r^(k−1))| ≤ τ = ``receiver_tol_db``,

r_k = q − A·Ē_free − A·δ_k the residual [J/m³], E_r^(k) = Ē_free(r) + δ_k(r) [J·s/m³] the level at
receiver r, E_r^(0) = Ē_free(r) (a receiver with E_r ≤ 0 has not converged). The residual norm is
dominated by the voxels near the source, where Ē is largest; the second test controls what the
metric uses, ΔL at every receiver, wherever its Ē lies. With τ = 0.05 dB the receiver values were
within 0.03 dB of a 10⁻¹⁰ solve on 15 layout styles on both benchmark sites when the stop was chosen
(a one-off check; ``benchmarks/bench_acoustics.py`` reports the error of its two scenes: 0.0007 and
0.012 dB). It is an observed margin, not a bound. An :class:`AcousticModel` keeps working state: do not share
one between threads.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyamg
import scipy.linalg as sla
import scipy.sparse as sp
import shapely
from shapely.ops import nearest_points

from greenscapes.cache import Key, entry_path, load_arrays, numeric_environment, save_arrays
from greenscapes.errors import InputError
from greenscapes.sim.acoustic_grid import (
    DB_PER_NEPER,
    AcousticConfig,
    Crowns,
    VoxelGrid,
    fill_rows,
    stencil_form,
    stencil_gauss_seidel,
    stencil_matrix,
    touched_rows,
    update_stencil_form,
    vegetation_fields,
)

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from greenscapes.scene import Scene
    from greenscapes.site.raster import Masks
    from greenscapes.site.site import Site

#: Road classes by noise rank (0 = loudest). Heavy rail ranks with primary roads; trams and light
#: rail with tertiary roads; classes not listed rank last.
ROAD_RANK: dict[str, int] = {
    "motorway": 0, "trunk": 1, "primary": 2, "rail": 2, "secondary": 3, "tertiary": 4, "tram": 4,
    "light_rail": 4, "narrow_gauge": 4, "unclassified": 5, "residential": 5, "service": 6,
}  # fmt: skip
#: Rank of road classes not in :data:`ROAD_RANK`.
OTHER_RANK = 7
DEFAULT_CONFIG = AcousticConfig()
#: Relative residual ‖q − A·Ē_free‖/‖q‖ of the free-field solve.
FREE_FIELD_RTOL = 1e-10
#: Receiver tolerance τ [dB] of the free-field solve (both stages; module docstring): 10⁻⁴ dB, so the
#: reference Ē_free(r) of ΔL is exact to far below the per-scene tolerance.
FREE_FIELD_TOL_DB = 1e-4
#: Coarsest size of the smoothed-aggregation hierarchy (solved by a dense Cholesky factor).
MAX_COARSE = 500
#: Seed of numpy's global RNG during the pyamg set-up (its spectral-radius estimates draw from it).
AMG_SEED = 0
#: Layout of the cached site set-up (:class:`AcousticModel`); bump it when the stored arrays change.
SETUP_CACHE_VERSION = 1


@dataclass(frozen=True)
class AcousticResult:
    """The acoustic metrics of one scene.

    Attributes
    ----------
    attenuation_db
        (R,) excess attenuation ΔL_r = −10·log10(Ē_with/Ē_free) per receiver [dB].
    acoustic_db
        −10·log10(Σ Ē_with / Σ Ē_free) over the receivers [dB], the attenuation of the energy mean
        (NaN without receivers); :attr:`attenuation_db_mean` is the arithmetic mean of ΔL_r.
    receivers_m, source_m
        (R, 3) and (3,) positions, local metres.
    iterations
        Conjugate-gradient iterations (0: no vegetation, Ē_with = Ē_free).
    unknowns
        Voxels of the grid.
    ear_with, ear_free
        (ny, nx) Ē at the receiver height (linear between the two layers) with and without
        vegetation [J·s/m³].
    vegetation_cover
        (ny, nx) largest foliage collision density n over each column [1/m] (0: no foliage).
    building_cover
        (ny, nx) bool, a building voxel in the column.
    extent_m
        (xmin, xmax, ymin, ymax) of the slices [m].
    """

    attenuation_db: np.ndarray
    acoustic_db: float
    receivers_m: np.ndarray
    source_m: np.ndarray
    iterations: int
    unknowns: int
    ear_with: np.ndarray
    ear_free: np.ndarray
    vegetation_cover: np.ndarray
    building_cover: np.ndarray
    extent_m: tuple[float, float, float, float]

    @property
    def attenuation_db_mean(self) -> float:
        """(1/R)·Σ_r ΔL_r, the arithmetic mean of the receivers' excess attenuation [dB] (NaN without
        receivers)."""
        return mean_attenuation_db(self.attenuation_db)


def mean_attenuation_db(attenuation_db: np.ndarray) -> float:
    """The arithmetic mean of the receivers' ΔL [dB]; NaN for no receivers."""
    a = np.asarray(attenuation_db, dtype=float)
    return float(np.mean(a)) if a.size else math.nan


@dataclass(frozen=True)
class Transient:
    """An explicit forward-Euler run from the impulse E(0) = q (see :meth:`AcousticModel.transient`).

    Attributes
    ----------
    time_s
        (T,) sample times [s].
    receivers
        (T, R) E at the receivers [J/m³].
    integral
        (size,) Δt·Σ_n Eⁿ, the time integral of E over the run [J·s/m³].
    dt_s
        Time step [s].
    steps
        Steps taken.
    """

    time_s: np.ndarray
    receivers: np.ndarray
    integral: np.ndarray
    dt_s: float
    steps: int


def has_noise_source(site: Site, source: tuple[float, float] | None) -> bool:
    """Whether the model has a source: ``source`` given, or a road on the site to place it on
    (:func:`source_roads`); without one the acoustic terms are absent."""
    return source is not None or bool(site.regions_of("road"))


def source_roads(site: Site) -> shapely.Geometry:
    """The centrelines of the site's highest-ranked roads (:data:`ROAD_RANK`), which the default
    source stands for.

    Raises
    ------
    InputError
        The site has no road.
    """
    roads = site.regions_of("road")
    if not roads:
        raise InputError(
            "acoustics: the site has no road to place the noise source on; "
            "give a source point (x_m, y_m) in local metres"
        )

    def rank(cls: str | None) -> int:
        return ROAD_RANK.get((cls or "").removesuffix("_link"), OTHER_RANK)

    top = min(rank(r.road_class) for r in roads)
    return shapely.union_all([r.geometry for r in roads if rank(r.road_class) == top])


def road_source_xy(site: Site) -> tuple[float, float]:
    """The default source (x, y) [m]: nearest point to the lot on the highest-ranked roads
    (:func:`source_roads`).

    Raises
    ------
    InputError
        The site has no road.
    """
    point = nearest_points(source_roads(site), site.lot)[0]
    return (float(point.x), float(point.y))


def _building_voxels(site: Site, grid: VoxelGrid) -> np.ndarray:
    """(size,) bool: column centre inside a footprint and voxel centre below its height."""
    nz, ny, nx = grid.shape
    x, y = grid.centres_xy_m()
    height = np.zeros((ny, nx))
    for region in site.regions_of("building"):
        if region.height_m:
            inside = shapely.contains_xy(region.footprint, x, y)
            height = np.where(inside, np.maximum(height, region.height_m), height)
    z = (np.arange(nz) + 0.5) * grid.voxel_m
    return (z[:, None, None] < height[None]).ravel()


#: Where the receivers stand, in order of preference (``acoustics`` module docstring).
RECEIVER_SURFACES: tuple[str, ...] = ("paths", "grass")


def _receivers_xy(
    masks: Masks,
    source_xy: np.ndarray,
    roads: shapely.Geometry | None,
    config: AcousticConfig,
    blocked: np.ndarray,
    grid: VoxelGrid,
) -> tuple[np.ndarray, str]:
    """(R, 2) receiver points and the surface they stand on (module docstring): farthest-point
    sampling over the free candidate pixels at least ``min_source_distance_m`` from the source
    point and from the ``roads`` it stands for (None: the point only)."""
    n, far = config.n_receivers, config.min_source_distance_m
    if roads is not None:
        shapely.prepare(roads)
    pools: list[tuple[str, np.ndarray]] = []
    for surface, mask in zip(RECEIVER_SURFACES, (masks.paths & masks.lot, masks.editable), strict=True):
        rows, cols = np.nonzero(mask)
        xy = masks.grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5]))
        keep = ~blocked[grid.flat_index(np.column_stack([xy, np.zeros(len(xy))]))]
        keep &= np.sum((xy - source_xy) ** 2, axis=1) >= far * far
        if roads is not None and far > 0:
            keep[keep] = ~shapely.dwithin(roads, shapely.points(xy[keep]), far)
        pools.append((surface, xy[keep]))
        if np.count_nonzero(keep) >= n:
            break
    surface, xy = max(pools, key=lambda pool: len(pool[1]))  # the first with the most on a tie
    if len(xy) == 0:
        return np.zeros((0, 2)), "none"
    chosen = [int(np.argmin(np.sum((xy - source_xy) ** 2, axis=1)))]
    dist = np.sum((xy - xy[chosen[0]]) ** 2, axis=1)
    for _ in range(min(n, len(xy)) - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.sum((xy - xy[chosen[-1]]) ** 2, axis=1))
    return xy[chosen], surface


@dataclass(frozen=True)
class SiteSetUp:
    """Where the acoustic model of a site stands (module docstring): the grid, its building voxels,
    the source and the receivers, before any solve.

    Attributes
    ----------
    grid
        The voxel grid.
    building
        (size,) bool building voxels.
    source_m, receivers_m
        (3,) source and (R, 3) receiver positions [m].
    receiver_surface
        ``"paths"``, ``"grass"`` or ``"none"`` (:func:`_receivers_xy`).
    """

    grid: VoxelGrid
    building: np.ndarray
    source_m: np.ndarray
    receivers_m: np.ndarray
    receiver_surface: str


def site_set_up(
    site: Site,
    masks: Masks,
    config: AcousticConfig = DEFAULT_CONFIG,
    source: tuple[float, float] | None = None,
) -> SiteSetUp:
    """The grid, buildings, source and receivers of :class:`AcousticModel` (cheap: no solve).

    Raises
    ------
    InputError
        No road and no source given, or a source outside the site.
    """
    roads: shapely.Geometry | None = None
    if source is None:
        roads = source_roads(site)
        point = nearest_points(roads, site.lot)[0]  # as road_source_xy
        sx, sy = float(point.x), float(point.y)
    else:
        sx, sy = float(source[0]), float(source[1])
    bx0, by0, bx1, by1 = site.bounds_m
    if not (bx0 <= sx <= bx1 and by0 <= sy <= by1):
        raise InputError(
            f"acoustics: the source ({sx:.1f}, {sy:.1f}) m lies outside the site {site.bounds_m}"
        )
    lx0, ly0, lx1, ly1 = site.lot.bounds
    m = config.margin_m
    x0, y0 = max(min(lx0, sx) - m, bx0), max(min(ly0, sy) - m, by0)
    x1, y1 = min(max(lx1, sx) + m, bx1), min(max(ly1, sy) + m, by1)
    h = config.voxel_m
    shape = (math.ceil(config.height_m / h), math.ceil((y1 - y0) / h), math.ceil((x1 - x0) / h))
    grid = VoxelGrid((x0, y0), shape, h)
    building = _building_voxels(site, grid)
    receivers_xy, surface = _receivers_xy(masks, np.array([sx, sy]), roads, config, building, grid)
    receivers = np.column_stack([receivers_xy, np.full(len(receivers_xy), config.receiver_height_m)])
    return SiteSetUp(grid, building, np.array([sx, sy, config.source_height_m]), receivers, surface)


class _VCycle:
    """One V-cycle of a smoothed-aggregation hierarchy, x₀ = 0, in float32: the preconditioner z = M·r.

    One symmetric Gauss–Seidel sweep (forward then backward) before and after the coarse-grid
    correction on every level, a dense Cholesky solve on the coarsest, R = Pᵀ: M is symmetric
    positive definite. float32 halves the memory traffic of the sweeps (the cost of a cycle);
    conjugate gradients stay in float64, so the precision of M only affects the rate (Ē down to
    10⁻²⁶ of the source voxel's stays far above the float32 underflow, 10⁻³⁸). The finest operator
    is a float32 copy of the working matrix: :meth:`update_rows` after every change of its rows.

    Parameters
    ----------
    coarser
        Per level but the coarsest: the float32 CSR (A, P, R), A None on the finest level (the
        working matrix's copy is used).
    coarse_factor
        :func:`scipy.linalg.cho_factor` of the coarsest level's dense matrix.
    finest
        The float64 CSR working matrix of the finest level (same pattern as the hierarchy's).
    shape
        The grid, (nz, ny, nx).
    """

    def __init__(
        self,
        coarser: list[tuple[sp.csr_matrix | None, sp.csr_matrix, sp.csr_matrix]],
        coarse_factor: tuple[np.ndarray, bool],
        finest: sp.csr_matrix,
        shape: tuple[int, int, int],
    ) -> None:
        self._finest, self._shape = finest, shape
        self._inv_diag, self._face = stencil_form(finest, shape)
        self._fine32 = finest.astype(np.float32)
        self._levels = [(self._fine32 if a is None else a, p, r) for a, p, r in coarser]
        self._coarse = coarse_factor

    @classmethod
    def from_hierarchy(
        cls, hierarchy: pyamg.MultilevelSolver, finest: sp.csr_matrix, shape: tuple[int, int, int]
    ) -> _VCycle:
        """The V-cycle of a pyamg multilevel solver (its levels' A, P, R)."""
        f32 = np.float32
        levels = hierarchy.levels
        coarser = [
            (None if i == 0 else sp.csr_matrix(lv.A, dtype=f32), sp.csr_matrix(lv.P, dtype=f32),
             sp.csr_matrix(lv.R, dtype=f32))
            for i, lv in enumerate(levels[:-1])
        ]  # fmt: skip
        coarse = finest if len(levels) == 1 else levels[-1].A
        return cls(coarser, sla.cho_factor(sp.csr_matrix(coarse).toarray()), finest, shape)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The hierarchy as named arrays (:meth:`from_arrays`): per level i the CSR arrays of A
        (i ≥ 1), P and R (R only where it is not the CSR transpose of P, bit for bit), and the
        coarsest level's Cholesky factor."""
        out: dict[str, np.ndarray] = {"levels": np.array(len(self._levels))}
        for i, (a, p, r) in enumerate(self._levels):
            named = [("A", a)] if i > 0 else []
            named.append(("P", p))
            if not _same_csr(sp.csr_matrix(p.T), r):
                named.append(("R", r))
            for name, m in named:
                out |= {f"{name}{i}_data": m.data, f"{name}{i}_indices": m.indices,
                        f"{name}{i}_indptr": m.indptr, f"{name}{i}_shape": np.array(m.shape)}  # fmt: skip
        out["coarse_factor"], out["coarse_lower"] = self._coarse[0], np.array(self._coarse[1])
        return out

    @classmethod
    def from_arrays(
        cls, arrays: dict[str, np.ndarray], finest: sp.csr_matrix, shape: tuple[int, int, int]
    ) -> _VCycle:
        """The V-cycle of :meth:`to_arrays` on the working matrix ``finest``.

        Raises
        ------
        KeyError, ValueError
            The arrays do not describe a hierarchy of ``finest``.
        """

        def csr(name: str) -> sp.csr_matrix:
            m = sp.csr_matrix(
                (arrays[f"{name}_data"], arrays[f"{name}_indices"], arrays[f"{name}_indptr"]),
                shape=tuple(int(n) for n in arrays[f"{name}_shape"]),
            )
            if m.dtype != np.float32:
                raise ValueError(f"{name}: {m.dtype} is not float32")
            return m

        coarser: list[tuple[sp.csr_matrix | None, sp.csr_matrix, sp.csr_matrix]] = []
        rows = finest.shape[0]
        for i in range(int(arrays["levels"])):
            a = csr(f"A{i}") if i > 0 else None
            p = csr(f"P{i}")
            r = csr(f"R{i}") if f"R{i}_data" in arrays else sp.csr_matrix(p.T)
            if p.shape[0] != rows or r.shape != p.shape[::-1] or (a is not None and a.shape != (rows, rows)):
                raise ValueError(f"level {i}: the shapes do not chain")
            coarser.append((a, p, r))
            rows = p.shape[1]
        factor = arrays["coarse_factor"]
        if factor.shape != (rows, rows) or factor.dtype != np.float64:
            raise ValueError("the coarsest factor does not fit the hierarchy")
        return cls(coarser, (factor, bool(arrays["coarse_lower"])), finest, shape)

    def update_rows(self, rows: np.ndarray) -> None:
        """Copy the rows ``rows`` of the working matrix into the float32 finest level."""
        indptr = self._finest.indptr
        start, count = indptr[rows], np.diff(indptr)[rows]
        pos = np.repeat(start - np.cumsum(count) + count, count) + np.arange(int(count.sum()))
        self._fine32.data[pos] = self._finest.data[pos]
        update_stencil_form(self._finest, self._shape, rows, self._inv_diag, self._face)

    def _smooth(self, level: int, a: sp.csr_matrix, x: np.ndarray, b: np.ndarray) -> None:
        """One symmetric Gauss–Seidel sweep (the finest level in stencil form: no index look-ups)."""
        if level == 0:
            stencil_gauss_seidel(x, b, self._inv_diag, self._face, self._shape)
            return
        n = len(b)
        for start, stop, step in ((0, n, 1), (n - 1, -1, -1)):
            pyamg.amg_core.gauss_seidel(a.indptr, a.indices, a.data, x, b, start, stop, step)

    def _cycle(self, level: int, b: np.ndarray) -> np.ndarray:
        if level == len(self._levels):
            return sla.cho_solve(self._coarse, b.astype(np.float64)).astype(np.float32)
        a, p, r = self._levels[level]
        x = np.zeros_like(b)
        self._smooth(level, a, x, b)
        x += p @ self._cycle(level + 1, r @ (b - a @ x))
        self._smooth(level, a, x, b)
        return x

    def __call__(self, residual: np.ndarray) -> np.ndarray:
        return self._cycle(0, residual.astype(np.float32)).astype(np.float64)


def _smoothed_aggregation(matrix: sp.csr_matrix, candidate: np.ndarray | None) -> pyamg.MultilevelSolver:
    """pyamg's symmetric smoothed aggregation of ``matrix`` with near-null-space ``candidate`` (None:
    constants), numpy's global RNG seeded with :data:`AMG_SEED` for the set-up only (and restored), so
    that the same site gives the same hierarchy."""
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(AMG_SEED)  # noqa: NPY002 - the state pyamg draws from
    try:
        b = None if candidate is None else candidate.reshape(-1, 1)
        return pyamg.smoothed_aggregation_solver(
            matrix, B=b, symmetry="symmetric", max_coarse=MAX_COARSE, coarse_solver="cholesky"
        )
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _same_csr(a: sp.csr_matrix, b: sp.csr_matrix) -> bool:
    """The same CSR arrays (order within the rows included) and values, bit for bit."""
    return (
        a.shape == b.shape
        and a.dtype == b.dtype
        and (a.indptr.dtype, a.indices.dtype) == (b.indptr.dtype, b.indices.dtype)
        and np.array_equal(a.indptr, b.indptr)
        and np.array_equal(a.indices, b.indices)
        and np.array_equal(a.data.view(np.uint8), b.data.view(np.uint8))
    )


def _blas_threads() -> list[list[object]] | None:
    """The loaded BLAS libraries and their thread counts now: the dot products and norms of the
    free-field solve change in their last digits with the thread count, which a caller may limit at
    run time (``threadpoolctl``) without changing the environment variables that
    :func:`~greenscapes.cache.numeric_environment` records; None without ``threadpoolctl``."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - a dependency
        return None
    libs = ThreadpoolController().select(user_api="blas").lib_controllers
    return sorted([str(lib.internal_api), int(lib.get_num_threads())] for lib in libs)


def _setup_key(
    grid: VoxelGrid, building: np.ndarray, source_m: np.ndarray, receivers_m: np.ndarray,
    config: AcousticConfig,
) -> Key:  # fmt: skip
    """The cache key of a site set-up: everything Ē_free and the stage-2 hierarchy depend on (the
    operator is a function of the grid, the buildings and the constants; the code that assembles
    and solves it is in this module and :mod:`~greenscapes.sim.acoustic_grid`), and the BLAS
    threads at the time of the set-up (:func:`_blas_threads`)."""
    from greenscapes.sim import acoustic_grid

    return (
        Key("acoustic_setup")
        .value("format", SETUP_CACHE_VERSION)
        .sources(__file__, acoustic_grid.__file__)
        .value("environment", numeric_environment(("numpy", "scipy", "pyamg", "numba")))
        .value("blas_threads", _blas_threads())
        .value("grid", [list(grid.origin_m), list(grid.shape), grid.voxel_m])
        .value("config", dataclasses.asdict(config))
        .array("building", np.asarray(building, dtype=bool))
        .array("source", np.asarray(source_m, dtype=np.float64))
        .array("receivers", np.asarray(receivers_m, dtype=np.float64))
    )


class AcousticModel:
    """Everything of the acoustic model that depends on the site only; :meth:`evaluate` per scene.

    Parameters
    ----------
    site, masks
        The site and its rasters (paths and lot for the receivers).
    config
        The constants.
    source
        (x_m, y_m) of the source [m]; default :func:`road_source_xy`.
    cache
        Read the free field and the stage-2 hierarchy from the on-disk cache
        (:mod:`greenscapes.cache`, kind ``acoustic_setup``) when an earlier set-up of the same
        inputs in the same numerical environment stored them, else compute and store them: the
        arrays are bit-identical either way, so the metrics are too.

    Attributes
    ----------
    receiver_surface
        Where the receivers stand: ``"paths"``, ``"grass"`` (the fall-back), ``"none"`` (no receiver:
        the lot lies within ``min_source_distance_m`` of the source) or ``"given"``
        (:meth:`from_grid`); see the module docstring.

    Raises
    ------
    InputError
        No road and no source given, or a source outside the site.
    """

    def __init__(
        self,
        site: Site,
        masks: Masks,
        config: AcousticConfig = DEFAULT_CONFIG,
        source: tuple[float, float] | None = None,
        cache: bool = True,
    ) -> None:
        placed = site_set_up(site, masks, config, source)
        self.receiver_surface = placed.receiver_surface
        self._setup(placed.grid, placed.building, placed.source_m, placed.receivers_m, config, cache)

    @classmethod
    def from_grid(
        cls,
        grid: VoxelGrid,
        building: np.ndarray,
        source_m: np.ndarray,
        receivers_m: np.ndarray,
        config: AcousticConfig = DEFAULT_CONFIG,
        cache: bool = False,
    ) -> AcousticModel:
        """A model on a given grid (synthetic sites, tests; ``cache`` as for the constructor).

        Parameters
        ----------
        grid
            The voxel grid.
        building
            (nz, ny, nx) or (size,) bool building voxels.
        source_m, receivers_m
            (3,) source and (R, 3) receiver positions [m] inside the grid.
        config
            The constants (``voxel_m`` must equal ``grid.voxel_m``).
        """
        model = cls.__new__(cls)
        model.receiver_surface = "given"
        model._setup(grid, np.asarray(building, dtype=bool).ravel(), np.asarray(source_m, dtype=float),
                     np.asarray(receivers_m, dtype=float).reshape(-1, 3), config, cache)  # fmt: skip
        return model

    def _setup(
        self,
        grid: VoxelGrid,
        building: np.ndarray,
        source_m: np.ndarray,
        receivers_m: np.ndarray,
        config: AcousticConfig,
        cache: bool,
    ) -> None:
        self.config, self.grid, self.building = config, grid, building
        self.source_m, self.receivers_m = source_m, receivers_m
        size = grid.size
        self._diff_free = np.full((size, 3), config.air_diffusion_m2_s)
        self._decay_free = np.where(building, config.building_decay_per_s, config.air_decay_per_s)
        self._diff, self._decay = self._diff_free.copy(), self._decay_free.copy()
        self.matrix_free = stencil_matrix(grid.shape)
        fill_rows(self.matrix_free, np.arange(size), self._diff_free, self._decay_free, grid)
        self._matrix = self.matrix_free.copy()
        self.rhs = np.zeros(size)
        self.rhs[grid.flat_index(source_m)[0]] = config.source_energy_j / grid.voxel_m**3
        self._recv_idx, self._recv_w = grid.trilinear(receivers_m)
        nz = grid.shape[0]
        kz = float(np.clip(config.receiver_height_m / grid.voxel_m - 0.5, 0.0, nz - 1))
        self._ear_k, self._ear_t = min(int(kz), max(nz - 2, 0)), kz - min(int(kz), max(nz - 2, 0))
        self._vcycle: _VCycle | None = None
        self.free: np.ndarray
        inv_diag = 1.0 / self.matrix_free.diagonal()
        self._precond: Callable[[np.ndarray], np.ndarray] = lambda r: r * inv_diag
        if config.preconditioner == "amg":
            entry = entry_path(_setup_key(grid, building, source_m, receivers_m, config)) if cache else None
            vcycle = None if entry is None else self._load_setup(entry)
            if vcycle is None:
                vcycle = self._free_field_amg()
                if entry is not None:
                    save_arrays(entry, {"free": self.free, **vcycle.to_arrays()})
            self._vcycle = self._precond = vcycle
        else:
            self.free = self._pcg(self.rhs, np.zeros(len(receivers_m)), FREE_FIELD_RTOL, FREE_FIELD_TOL_DB)[0]
        self._free_recv = self.at_receivers(self.free)
        self._ear_free = self.ear_slice(self.free).copy()
        self._building_cover = np.any(self.building.reshape(self.grid.shape), axis=0)
        for fixed in (self._ear_free, self._building_cover):
            fixed.flags.writeable = False
        self._free_residual = self.rhs - self.matrix_free @ self.free
        self._last_cells = np.zeros(0, dtype=np.int64)
        self._touched = np.zeros(0, dtype=np.int64)
        self._density = np.zeros(0)
        self._anchor: np.ndarray | None = None

    def _free_field_amg(self) -> _VCycle:
        """Ē_free in two stages (module docstring); returns the stage-2 V-cycle."""
        shape = self.grid.shape
        # stage 1: constants as near-null space, the residual stop only
        self._precond = _VCycle.from_hierarchy(
            _smoothed_aggregation(self.matrix_free, None), self._matrix, shape
        )
        self.free = self._pcg(self.rhs, np.zeros(len(self.receivers_m)), FREE_FIELD_RTOL, math.inf)[0]
        # stage 2 (kept for the scenes): Ē_free as near-null space, then polish Ē_free with it
        vcycle = _VCycle.from_hierarchy(
            _smoothed_aggregation(self.matrix_free, self.free), self._matrix, shape
        )
        self._precond = vcycle
        polish = self._pcg(self.rhs - self.matrix_free @ self.free, self.at_receivers(self.free),
                           FREE_FIELD_RTOL, FREE_FIELD_TOL_DB)[0]  # fmt: skip
        self.free = self.free + polish
        return vcycle

    def _load_setup(self, entry: Path) -> _VCycle | None:
        """Set Ē_free from a cache entry and return its stage-2 V-cycle; None (nothing set) when the
        entry is missing or does not fit this grid."""
        arrays = load_arrays(entry)
        if arrays is None:
            return None
        try:
            free = arrays["free"]
            if free.shape != (self.grid.size,) or free.dtype != np.float64:
                raise ValueError("the free field does not fit the grid")
            vcycle = _VCycle.from_arrays(arrays, self._matrix, self.grid.shape)
        except (KeyError, ValueError):
            return None
        self.free = free
        return vcycle

    @property
    def unknowns(self) -> int:
        """Voxels of the grid."""
        return self.grid.size

    def at_receivers(self, field: np.ndarray) -> np.ndarray:
        """(R,) trilinear values of a voxel field at the receivers."""
        return np.sum(field[self._recv_idx] * self._recv_w, axis=1)

    def ear_slice(self, field: np.ndarray) -> np.ndarray:
        """(ny, nx) a voxel field at the receiver height, linear between the two nearest layers."""
        f = field.reshape(self.grid.shape)
        k, t = self._ear_k, self._ear_t
        return f[k] if t == 0.0 else (1.0 - t) * f[k] + t * f[min(k + 1, self.grid.shape[0] - 1)]

    def _pcg(
        self, rhs: np.ndarray, base: np.ndarray, rtol: float, tol_db: float, x0: np.ndarray | None = None
    ) -> tuple[np.ndarray, int]:
        """Preconditioned conjugate gradients for A·x = ``rhs`` (A the working matrix) from x = ``x0``
        (None: 0).

        Stops after iteration k ≥ 1 when ‖r_k‖ ≤ ``rtol``·‖rhs‖ and the receiver values E_r =
        ``base``_r + x_k(r) all changed by at most ``tol_db`` [dB] over the iteration (module
        docstring; a receiver with E_r ≤ 0 at k or k − 1 counts as unconverged). Returns x and k.

        Written out (the textbook PCG recurrence) because ``scipy.sparse.linalg.cg`` can only stop on
        the residual, and pyamg's preconditioner wrapper spends two extra matrix products per call.
        """
        stop = rtol * float(np.linalg.norm(rhs))
        if stop == 0.0:
            return np.zeros_like(rhs), 0
        if x0 is None:
            x, r = np.zeros_like(rhs), rhs.copy()
        else:
            x = x0.copy()
            r = rhs - self._matrix @ x
        level = base + self.at_receivers(x)
        p = np.zeros_like(rhs)
        rho_prev = 1.0
        for k in range(1, self.config.max_iterations + 1):
            z = self._precond(r)
            rho = float(r @ z)
            p *= rho / rho_prev
            p += z
            q = self._matrix @ p
            alpha = rho / float(p @ q)
            x += alpha * p
            r -= alpha * q
            rho_prev = rho
            previous, level = level, base + self.at_receivers(x)
            if np.linalg.norm(r) <= stop:
                with np.errstate(divide="ignore", invalid="ignore"):
                    step = DB_PER_NEPER * np.abs(np.log(level / previous))
                if np.all((level > 0) & (previous > 0) & (step <= tol_db)):
                    return x, k
        raise RuntimeError(
            f"acoustics: conjugate gradients did not converge in {self.config.max_iterations} iterations"
        )

    def set_vegetation(self, crowns: Crowns) -> np.ndarray:
        """Voxelise crowns and load them into the working operator; returns their voxels."""
        cells, diff, decay, density = vegetation_fields(crowns, self.grid, self.building, self.config)
        self.load_fields(cells, diff, decay, density)
        return cells

    def load_fields(
        self, cells: np.ndarray, diff: np.ndarray, decay: np.ndarray, density: np.ndarray
    ) -> None:
        """Restore the rows of the previous vegetation, then write those of the voxels ``cells``
        ((m, 3) D [m²/s], (m,) λ [1/s], (m,) collision density [1/m], from :func:`vegetation_fields`)."""
        prev = self._last_cells
        self._diff[prev], self._decay[prev] = self._diff_free[prev], self._decay_free[prev]
        restored = touched_rows(prev, self.grid)
        fill_rows(self._matrix, restored, self._diff, self._decay, self.grid)
        self._diff[cells], self._decay[cells] = diff, decay
        touched = touched_rows(cells, self.grid)
        fill_rows(self._matrix, touched, self._diff, self._decay, self.grid)
        if self._vcycle is not None:
            self._vcycle.update_rows(np.concatenate([restored, touched]))
        self._last_cells, self._density, self._touched = cells, density, touched

    def anchor(self, crowns: Crowns | None) -> None:
        """Start every later solve from the correction δ_a of these crowns (module docstring), solved
        now from δ = 0 (None: from δ = 0 again); a scene near them (a candidate of a refinement of
        them) then converges in fewer iterations, and its metrics still do not depend on what was
        solved before it."""
        self._anchor = None
        if crowns is not None:
            self.set_vegetation(crowns)
            self._anchor = self.solve_loaded()[0] - self.free

    def solve_loaded(self, rtol: float | None = None, tol_db: float | None = None) -> tuple[np.ndarray, int]:
        """Ē of the loaded vegetation: (size,) field and CG iterations (0 and Ē_free without any).

        ``rtol``, ``tol_db``: the stop (module docstring), default ``config.rtol`` and
        ``config.receiver_tol_db`` (smaller values: a reference solve).
        """
        if len(self._last_cells) == 0:
            return self.free, 0
        # q − A·Ē_free differs from the free-field residual only in the rows touched by vegetation
        rhs = self._free_residual.copy()
        rows = self._touched
        rhs[rows] = self.rhs[rows] - self._matrix[rows] @ self.free
        correction, iterations = self._pcg(
            rhs,
            self._free_recv,
            self.config.rtol if rtol is None else rtol,
            self.config.receiver_tol_db if tol_db is None else tol_db,
            self._anchor,
        )
        return self.free + correction, iterations

    def receiver_terms(self, field: np.ndarray) -> tuple[np.ndarray, float]:
        """(R,) ΔL_r [dB] and the energy-mean attenuation ``acoustic_db`` [dB] (NaN without receivers)
        of a solved field (module docstring)."""
        with_recv = self.at_receivers(field)
        attenuation = -DB_PER_NEPER * np.log(with_recv / self._free_recv)
        if len(with_recv) == 0:
            return attenuation, math.nan
        return attenuation, float(-10.0 * np.log10(with_recv.sum() / self._free_recv.sum()))

    def result(self, field: np.ndarray, iterations: int) -> AcousticResult:
        """The metrics of a solved field of the loaded vegetation (module docstring), with the
        ear-height slices and the foliage cover for pictures."""
        attenuation, energy_db = self.receiver_terms(field)
        density = np.zeros(self.grid.size)
        density[self._last_cells] = self._density
        return AcousticResult(
            attenuation_db=attenuation,
            acoustic_db=energy_db,
            receivers_m=self.receivers_m.copy(),
            source_m=self.source_m.copy(),
            iterations=iterations,
            unknowns=self.unknowns,
            ear_with=self.ear_slice(field).copy(),
            ear_free=self._ear_free,
            vegetation_cover=density.reshape(self.grid.shape).max(axis=0),
            building_cover=self._building_cover,
            extent_m=self.grid.extent_m,
        )

    def evaluate_crowns(self, crowns: Crowns) -> AcousticResult:
        """The metrics for given crowns: voxelise, assemble, solve, receivers."""
        self.set_vegetation(crowns)
        return self.result(*self.solve_loaded())

    def evaluate(self, scene: Scene) -> AcousticResult:
        """The acoustic metrics of a scene (its crowns: :meth:`Crowns.from_scene`)."""
        return self.evaluate_crowns(Crowns.from_scene(scene))

    def attenuation(self, scene: Scene) -> tuple[np.ndarray, float]:
        """The receiver terms of :meth:`receiver_terms` for a scene, without the fields of
        :meth:`result` (bit-identical to :meth:`evaluate`'s ``attenuation_db`` and ``acoustic_db``).
        Without receivers nothing is solved."""
        if len(self.receivers_m) == 0:
            return np.zeros(0), math.nan
        self.set_vegetation(Crowns.from_scene(scene))
        return self.receiver_terms(self.solve_loaded()[0])

    def time_step_s(self) -> float:
        """Δt = safety·2/(12·D_max/h² + λ_max) of the working operator [s]."""
        h2 = self.grid.voxel_m**2
        return (
            self.config.stability_safety
            * 2.0
            / (12.0 * float(self._diff.max()) / h2 + float(self._decay.max()))
        )

    def transient(
        self, crowns: Crowns | None = None, until: float = 1e-6, sample_every: int = 1
    ) -> Transient:
        """Forward Euler Eⁿ⁺¹ = Eⁿ − Δt·A·Eⁿ from E⁰ = q (the impulse Q/h³ in the source voxel).

        Runs until Σ Eⁿ < ``until``·Σ E⁰; Δt·Σ Eⁿ is then the time integral, which tends to A⁻¹q (the
        steady Ē) as the run completes. ``crowns`` None: the free field.
        """
        self.set_vegetation(Crowns.empty() if crowns is None else crowns)
        dt = self.time_step_s()
        e = self.rhs.copy()
        total0 = float(e.sum())
        integral = np.zeros_like(e)
        times, series = [], []
        step = 0
        while float(e.sum()) >= until * total0:
            if step % sample_every == 0:
                times.append(step * dt)
                series.append(self.at_receivers(e))
            integral += e
            e -= dt * (self._matrix @ e)
            step += 1
        return Transient(np.array(times), np.array(series), integral * dt, dt, step)
