"""Acoustic attenuation by vegetation: a 3-D diffusion model with decay (METHODS "Acoustic exposure").

The time-integrated energy Ē = ∫E dt of an impulsive point source of energy Q solves

    −∇·(D∇Ē) + λ·Ē = Q·δ(x − x_s),

on the voxel grid of :mod:`greenscapes.sim.acoustic_grid` (coefficients, boundaries and every constant
there and in :class:`~greenscapes.sim.acoustic_grid.AcousticConfig`). The discrete source puts
q = Q/h³ [J/m³] in the voxel containing x_s, so Σ_voxels h³·λ·Ē + (boundary outflow) = Q.

Excess attenuation at receiver r: ΔL_r = −10·log10(Ē_with(r)/Ē_free(r)) [dB], Ē at the receiver by
trilinear interpolation of the voxel-centred field, "free" the same grid, source, buildings and
boundaries without vegetation. ``acoustic_db`` = −10·log10(Σ_r Ē_with(r) / Σ_r Ē_free(r)), the
attenuation of the energy mean over the receivers.

Site set-up (:class:`AcousticModel`, once per site):

- source: a point at ``source_height_m`` on the roads of the highest-ranked class present in the
  site (:data:`ROAD_RANK`; ``_link`` roads rank as their road), the point of those centrelines
  nearest to the lot (a point source standing for the nearest stretch of the main road); or a
  point (x_m, y_m) given by the user;
- domain: the bounding box of the lot and the source, grown by ``margin_m``, clipped to the site
  bounds; ``height_m`` high;
- buildings: voxels whose column centre lies inside a footprint and whose centre is below its height;
- receivers: ``n_receivers`` points at ``receiver_height_m`` by farthest-point sampling over the
  centres of the path pixels inside the lot (outside buildings; all lot pixels if fewer path pixels
  than receivers): the first is the pixel nearest the source, each next one the pixel farthest from
  those chosen (ties: the first in raster order) — deterministic and evenly spread over the network;
- the free-field operator, its smoothed-aggregation AMG hierarchy (pyamg) and the free field Ē_free
  (solved to ``rtol``·10⁻³).

Per scene (:meth:`AcousticModel.evaluate`): voxelise the crowns, overwrite only the rows of A that
touch vegetation (the CSR pattern is fixed; the rows of the previous scene are restored first), and
solve with preconditioned conjugate gradients for the correction δ = Ē_with − Ē_free,
A·δ = q − A·Ē_free (a warm start from the free field, stopped at ``rtol`` times that initial
residual); the preconditioner is one V-cycle of
the free-field hierarchy whose finest level is the vegetated matrix itself (its smoother sees the
new rows, the coarse levels are those of the free field). An :class:`AcousticModel` keeps this
working state: do not share one between threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyamg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import shapely

from greenscapes.errors import InputError
from greenscapes.sim.acoustic_grid import (
    DB_PER_NEPER,
    AcousticConfig,
    Crowns,
    VoxelGrid,
    fill_rows,
    stencil_matrix,
    touched_rows,
    vegetation_fields,
)

if TYPE_CHECKING:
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


@dataclass(frozen=True)
class AcousticResult:
    """The acoustic metrics of one scene.

    Attributes
    ----------
    attenuation_db
        (R,) excess attenuation ΔL_r = −10·log10(Ē_with/Ē_free) per receiver [dB].
    acoustic_db
        −10·log10(Σ Ē_with / Σ Ē_free) over the receivers [dB].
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


def road_source_xy(site: Site) -> tuple[float, float]:
    """The default source (x, y) [m]: nearest point to the lot on the highest-ranked roads.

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
    lines = shapely.union_all([r.geometry for r in roads if rank(r.road_class) == top])
    point = shapely.ops.nearest_points(lines, site.lot)[0]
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


def _receivers_xy(
    masks: Masks, source_xy: np.ndarray, n: int, blocked: np.ndarray, grid: VoxelGrid
) -> np.ndarray:
    """Farthest-point sampling over the path pixels in the lot (module docstring)."""
    for candidates in (masks.paths & masks.lot, masks.lot):
        rows, cols = np.nonzero(candidates)
        xy = masks.grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5]))
        keep = ~blocked[grid.flat_index(np.column_stack([xy, np.zeros(len(xy))]))]
        xy = xy[keep]
        if len(xy) >= n:
            break
    if len(xy) < n:
        raise InputError(f"acoustics: the lot has fewer than {n} free pixels to place the receivers on")
    chosen = [int(np.argmin(np.sum((xy - source_xy) ** 2, axis=1)))]
    dist = np.sum((xy - xy[chosen[0]]) ** 2, axis=1)
    for _ in range(n - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.sum((xy - xy[chosen[-1]]) ** 2, axis=1))
    return xy[chosen]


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

    Raises
    ------
    InputError
        No road and no source given, a source outside the site, or no room for the receivers.
    """

    def __init__(
        self,
        site: Site,
        masks: Masks,
        config: AcousticConfig = DEFAULT_CONFIG,
        source: tuple[float, float] | None = None,
    ) -> None:
        sx, sy = road_source_xy(site) if source is None else (float(source[0]), float(source[1]))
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
        receivers_xy = _receivers_xy(masks, np.array([sx, sy]), config.n_receivers, building, grid)
        receivers = np.column_stack([receivers_xy, np.full(len(receivers_xy), config.receiver_height_m)])
        self._setup(grid, building, np.array([sx, sy, config.source_height_m]), receivers, config)

    @classmethod
    def from_grid(
        cls,
        grid: VoxelGrid,
        building: np.ndarray,
        source_m: np.ndarray,
        receivers_m: np.ndarray,
        config: AcousticConfig = DEFAULT_CONFIG,
    ) -> AcousticModel:
        """A model on a given grid (synthetic sites, tests).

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
        model._setup(grid, np.asarray(building, dtype=bool).ravel(), np.asarray(source_m, dtype=float),
                     np.asarray(receivers_m, dtype=float).reshape(-1, 3), config)  # fmt: skip
        return model

    def _setup(
        self,
        grid: VoxelGrid,
        building: np.ndarray,
        source_m: np.ndarray,
        receivers_m: np.ndarray,
        config: AcousticConfig,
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
        if config.preconditioner == "amg":
            # pyamg starts its spectral-radius estimates from np.random.rand: seed the global state for
            # the set-up only (and restore it), so that the same site gives the same hierarchy
            state = np.random.get_state()  # noqa: NPY002
            np.random.seed(0)  # noqa: NPY002 - the state pyamg draws from
            try:
                self._amg = pyamg.smoothed_aggregation_solver(
                    self.matrix_free, symmetry="symmetric", max_coarse=500
                )
            finally:
                np.random.set_state(state)  # noqa: NPY002
            for level in self._amg.levels[1:]:
                level.A = level.A.tocsr()  # pyamg's BSR with 1×1 blocks relaxes ~3× slower than CSR
            for level in self._amg.levels[:-1]:
                level.P, level.R = level.P.tocsr(), level.R.tocsr()
            self._amg.levels[0].A = self._matrix  # the finest level follows the in-place updates
            self._precond = self._amg.aspreconditioner(cycle="V")
        else:
            inv_diag = 1.0 / self.matrix_free.diagonal()
            self._precond = spla.LinearOperator((size, size), matvec=lambda r: r * inv_diag, dtype=float)
        self.free, _ = self._cg(self.matrix_free, self.rhs, self._precond, FREE_FIELD_RTOL)
        self._free_recv = self.at_receivers(self.free)
        self._last_cells = np.zeros(0, dtype=np.int64)
        self._density = np.zeros(0)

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

    def _cg(
        self, matrix: sp.csr_matrix, rhs: np.ndarray, precond: spla.LinearOperator, rtol: float
    ) -> tuple[np.ndarray, int]:
        count = [0]

        def tick(_: np.ndarray) -> None:
            count[0] += 1

        x, info = spla.cg(matrix, rhs, rtol=rtol, atol=0.0, maxiter=self.config.max_iterations,
                          M=precond, callback=tick)  # fmt: skip
        if info != 0:
            raise RuntimeError(f"acoustics: conjugate gradients did not converge in {info} iterations")
        return x, count[0]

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
        fill_rows(self._matrix, touched_rows(prev, self.grid), self._diff, self._decay, self.grid)
        self._diff[cells], self._decay[cells] = diff, decay
        fill_rows(self._matrix, touched_rows(cells, self.grid), self._diff, self._decay, self.grid)
        self._last_cells, self._density = cells, density

    def solve_loaded(self) -> tuple[np.ndarray, int]:
        """Ē of the loaded vegetation: (size,) field and CG iterations (0 and Ē_free without any)."""
        if len(self._last_cells) == 0:
            return self.free, 0
        correction, iterations = self._cg(
            self._matrix, self.rhs - self._matrix @ self.free, self._precond, self.config.rtol
        )
        return self.free + correction, iterations

    def result(self, field: np.ndarray, iterations: int) -> AcousticResult:
        """The metrics of a solved field of the loaded vegetation (module docstring)."""
        with_recv = self.at_receivers(field)
        density = np.zeros(self.grid.size)
        density[self._last_cells] = self._density
        return AcousticResult(
            attenuation_db=-DB_PER_NEPER * np.log(with_recv / self._free_recv),
            acoustic_db=float(-10.0 * np.log10(with_recv.sum() / self._free_recv.sum())),
            receivers_m=self.receivers_m.copy(),
            source_m=self.source_m.copy(),
            iterations=iterations,
            unknowns=self.unknowns,
            ear_with=self.ear_slice(field).copy(),
            ear_free=self.ear_slice(self.free).copy(),
            vegetation_cover=density.reshape(self.grid.shape).max(axis=0),
            building_cover=np.any(self.building.reshape(self.grid.shape), axis=0),
            extent_m=self.grid.extent_m,
        )

    def evaluate_crowns(self, crowns: Crowns) -> AcousticResult:
        """The metrics for given crowns: voxelise, assemble, solve, receivers."""
        self.set_vegetation(crowns)
        return self.result(*self.solve_loaded())

    def evaluate(self, scene: Scene) -> AcousticResult:
        """The acoustic metrics of a scene (its crowns: :meth:`Crowns.from_scene`)."""
        return self.evaluate_crowns(Crowns.from_scene(scene))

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
