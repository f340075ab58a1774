"""Voxel grid, coefficients and operator of the acoustic diffusion model (solved in ``acoustics``).

The model (METHODS "Acoustic exposure"): ∂E/∂t = ∇·(D(x)∇E) − λ(x)·E + S, E the sound energy
density [J/m³], D a diagonal diffusion tensor [m²/s], λ a decay rate [1/s]. The time integral Ē
of an impulsive source Q·δ(t)·δ(x − x_s) solves −∇·(D∇Ē) + λĒ = Q·δ(x − x_s).

Grid: cubic voxels of side h = ``voxel_m`` (C order (nz, ny, nx), flat index (k·ny + j)·nx + i),
layer k spanning z ∈ [k·h, (k + 1)·h]. There are no ground voxels: the ground is the bottom face
z = 0 (reflecting, zero flux); the top and the four sides have E = 0 in the ghost cells just outside
(the open boundary lies one voxel beyond the last centre).

Coefficient mapping — the diffusion model of fitted spaces (Valeau, Picaut & Hodgson 2006, JASA
119(3):1504–1513; Valeau et al. 2007, Acta Acust. united Ac. 93:611–620 for urban areas): D = c·ℓ/3
with ℓ a mean free path; fittings of surface S_f in a volume V add a collision density 1/ℓ_f,
ℓ_f = 4V/S_f, combined as 1/ℓ = 1/ℓ_air + 1/ℓ_f, and lose a fraction of energy at each collision,
a decay c·α_f/ℓ_f. Here, per voxel:

- air: D = c·ℓ_air/3, λ_air = c·m, m = the ISO 9613-1 energy attenuation [1/m] at 1 kHz;
- building: D = D_air, λ = ``building_decay_per_s`` (a strong sink);
- vegetation: for a crown of instance i, the foliage free path ℓ_f,i follows from k_ac read as the
  probability that a ray crossing the crown along its mean chord L̄ = 4V/S (Cauchy; V, S of the
  species' mean crown ellipsoid, S by Knud Thomsen's formula) meets foliage (Beer–Lambert):
  k_ac = 1 − exp(−L̄/ℓ_f) ⇒ ℓ_f = −L̄ / ln(1 − k_ac). A voxel filled to the volume fraction φ
  (sub-sampled) has the collision density n = φ/ℓ_f [1/m]; overlapping crowns: the largest n wins
  (the denser). With w = n/(1/ℓ_air + n) the share of collisions on foliage,

  ℓ = 1/(1/ℓ_air + n),
  D_ii = (c·ℓ/3) · (1 − w·γ_d·(1 − d_n)) · (1 + w·β·μ_i²)/(1 + w·β/3),
  λ = λ_air + c·n·(α_leaf + η·s_rand·(1 − α_leaf)).

  Higher k_ac → shorter ℓ → smaller D; higher d_n → larger D (d_n = 1, fully diffusing, gives the
  Valeau D; the diffusion model assumes diffuse scattering); μ tilts D towards its axis (trace
  kept: Σμ_i² = 1); higher s_rand → a larger share η of the scattered energy lost from the
  propagating field → larger λ.

Constants are in :class:`AcousticConfig`. Operator: finite volumes, 7-point stencil, face
coefficient the harmonic mean of the two cells' D along the face normal; row i of A:
A_ii = Σ_faces D_f/h² + λ_i, A_ij = −D_f/h², so A·Ē = q with q = Q/h³ in the source voxel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numba import njit

from greenscapes.errors import ConfigError
from greenscapes.plants.species import crown_ellipsoid

if TYPE_CHECKING:
    from greenscapes.plants.species import SpeciesLibrary
    from greenscapes.scene import Scene

#: log10(e)·10: energy attenuation [dB] per neper of energy.
DB_PER_NEPER = 10.0 / math.log(10.0)
#: Sub-samples per axis of a voxel for the crown volume fraction φ.
SUBSAMPLES = 4
#: Largest k_ac accepted (k_ac → 1 would make ℓ_f → 0).
MAX_K_AC = 0.99


@dataclass(frozen=True, slots=True)
class AcousticConfig:
    """Every constant of the acoustic model (defaults and sources below).

    Attributes
    ----------
    voxel_m
        Voxel side h [m].
    height_m
        Domain height [m] (E = 0 above; crowns are clipped to it). 24 m holds the crowns of the
        table's large trees at their median height (≤ 23.3 m, Ulmus americana).
    margin_m
        Margin around the bounding box of the lot and the source [m].
    speed_of_sound_m_s
        c [m/s] (dry air at 20 °C).
    air_free_path_m
        ℓ_air [m]: the 4V/S mean free path of a street canyon 20 m wide and 15 m high (ground and
        two façades: 4·20·15/(20 + 2·15) = 24 m), the urban surroundings of a lot (Valeau et al.
        2007 model streets by their 4V/S).
    air_absorption_db_per_km
        Atmospheric absorption at 1 kHz, 10 °C, 70 % RH: 3.7 dB/km (ISO 9613-1; ISO 9613-2 Table 2),
        the A-weighted peak band of road traffic noise.
    leaf_absorption
        α_leaf, energy absorbed per foliage collision: 0.05, as the ray tracer of the descriptors
        (Watanabe & Yamada 1996: α = G·√f, G = 0.001–0.002, at 1 kHz).
    scatter_loss
        η: share of the diffusely scattered energy (s_rand) lost from the ear-level field per
        collision (the scattered energy goes mostly upwards: μ_z ≈ 1 for every species). 0.05, an
        uncalibrated choice that makes the scattering loss about equal to the absorption.
    diffusion_weight
        γ_d: D is scaled by 1 − w·γ_d·(1 − d_n); 0.5.
    anisotropy
        β: D_ii is scaled by (1 + w·β·μ_i²)/(1 + w·β/3); 0.5.
    building_decay_per_s
        λ in building voxels [1/s]: c/h for h = 2 m, the energy entering a wall voxel is lost
        within one voxel transit time.
    source_energy_j
        Q, the energy of the impulsive source [J] (ΔL does not depend on it).
    source_height_m, receiver_height_m
        Height of the source (a tyre/road contact, 0.5 m) and of the receivers (ears, 2 m) [m].
    n_receivers
        Receivers along the paths in the lot (fewer when the lot has too little room; ``acoustics``
        module docstring).
    min_source_distance_m
        Least horizontal distance of a receiver from the source [m]: 15 m (METHODS, "Acoustic
        exposure": a receiver at the kerb measures the road, not the planting).
    rtol
        First stop test of conjugate gradients (``acoustics`` module docstring): the residual at
        most ``rtol`` times the initial residual ‖q − A·Ē_free‖: 10⁻³ (acoustic_db exact to 10⁻⁴ dB
        on Kaisaniemi; it does not control the far receivers, where Ē is 10⁻¹⁵ of its peak).
    receiver_tol_db
        Second stop test, τ [dB]: every receiver's level changed by at most τ over the last
        iteration. 0.05 dB: per-receiver ΔL within 0.03 dB of a 10⁻¹⁰ solve on the benchmark sites.
    max_iterations
        Iteration limit of conjugate gradients.
    preconditioner
        ``"amg"`` (pyamg smoothed aggregation of the free-field operator) or ``"jacobi"``.
    stability_safety
        Δt = safety·2/(12·D_max/h² + λ_max) for the explicit transient.
    """

    voxel_m: float = 2.0
    height_m: float = 24.0
    margin_m: float = 10.0
    speed_of_sound_m_s: float = 343.0
    air_free_path_m: float = 24.0
    air_absorption_db_per_km: float = 3.7
    leaf_absorption: float = 0.05
    scatter_loss: float = 0.05
    diffusion_weight: float = 0.5
    anisotropy: float = 0.5
    building_decay_per_s: float = 171.5
    source_energy_j: float = 1.0
    source_height_m: float = 0.5
    receiver_height_m: float = 2.0
    n_receivers: int = 8
    min_source_distance_m: float = 15.0
    rtol: float = 1e-3
    receiver_tol_db: float = 0.05
    max_iterations: int = 500
    preconditioner: str = "amg"
    stability_safety: float = 0.9

    def __post_init__(self) -> None:
        positive = ("voxel_m", "height_m", "speed_of_sound_m_s", "air_free_path_m", "source_energy_j",
                    "building_decay_per_s", "rtol", "receiver_tol_db", "max_iterations",
                    "n_receivers")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"acoustics: {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("margin_m", "air_absorption_db_per_km", "anisotropy", "min_source_distance_m"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"acoustics: {name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("leaf_absorption", "diffusion_weight", "scatter_loss"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"acoustics: {name} must lie in [0, 1], got {getattr(self, name)!r}")
        if not 0 < self.stability_safety < 1:
            raise ConfigError(
                f"acoustics: stability_safety must lie in (0, 1), got {self.stability_safety!r}"
            )
        if not 0 <= self.source_height_m < self.height_m or not 0 <= self.receiver_height_m < self.height_m:
            raise ConfigError("acoustics: source and receiver heights must lie within [0, height_m)")
        if self.preconditioner not in ("amg", "jacobi"):
            raise ConfigError(
                f"acoustics: preconditioner must be 'amg' or 'jacobi', got {self.preconditioner!r}"
            )

    @property
    def air_diffusion_m2_s(self) -> float:
        """D_air = c·ℓ_air/3 [m²/s]."""
        return self.speed_of_sound_m_s * self.air_free_path_m / 3.0

    @property
    def air_decay_per_s(self) -> float:
        """λ_air = c·m, m = (dB/km)/1000/(10·log10 e) [1/s]."""
        return self.speed_of_sound_m_s * self.air_absorption_db_per_km / 1000.0 / DB_PER_NEPER


@dataclass(frozen=True)
class VoxelGrid:
    """An axis-aligned voxel grid in local metres.

    Attributes
    ----------
    origin_m
        (x, y) of the lower-left corner [m]; z starts at the ground, 0.
    shape
        (nz, ny, nx).
    voxel_m
        Voxel side h [m].
    """

    origin_m: tuple[float, float]
    shape: tuple[int, int, int]
    voxel_m: float

    @property
    def size(self) -> int:
        """Number of voxels (unknowns)."""
        nz, ny, nx = self.shape
        return nz * ny * nx

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) [m], for ``imshow``."""
        _, ny, nx = self.shape
        x0, y0 = self.origin_m
        return (x0, x0 + nx * self.voxel_m, y0, y0 + ny * self.voxel_m)

    def centres_xy_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(ny, nx) x and y of the voxel column centres [m]."""
        _, ny, nx = self.shape
        h = self.voxel_m
        x = self.origin_m[0] + (np.arange(nx) + 0.5) * h
        y = self.origin_m[1] + (np.arange(ny) + 0.5) * h
        return np.meshgrid(x, y)

    def flat_index(self, xyz_m: np.ndarray) -> np.ndarray:
        """Flat index of the voxel containing each point (n, 3) [m], clipped to the grid."""
        p = np.asarray(xyz_m, dtype=float).reshape(-1, 3)
        nz, ny, nx = self.shape
        h = self.voxel_m
        i = np.clip(np.floor((p[:, 0] - self.origin_m[0]) / h), 0, nx - 1).astype(np.int64)
        j = np.clip(np.floor((p[:, 1] - self.origin_m[1]) / h), 0, ny - 1).astype(np.int64)
        k = np.clip(np.floor(p[:, 2] / h), 0, nz - 1).astype(np.int64)
        return (k * ny + j) * nx + i

    def trilinear(self, xyz_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear interpolation of a cell-centred field at points (n, 3) [m].

        Returns (n, 8) flat voxel indices and (n, 8) weights (Σ = 1); coordinates outside the
        centres are clamped to the outermost centres (the field is used inside the grid only).
        """
        p = np.asarray(xyz_m, dtype=float).reshape(-1, 3)
        nz, ny, nx = self.shape
        h = self.voxel_m
        u = np.column_stack([(p[:, 0] - self.origin_m[0]) / h - 0.5, (p[:, 1] - self.origin_m[1]) / h - 0.5,
                             p[:, 2] / h - 0.5])  # fmt: skip
        hi = np.array([nx - 1, ny - 1, nz - 1], dtype=float)
        u = np.clip(u, 0.0, hi)
        lo = np.minimum(np.floor(u), np.maximum(hi - 1, 0)).astype(np.int64)
        t = u - lo
        idx, wts = [], []
        for dz in (0, 1):
            for dy in (0, 1):
                for dx in (0, 1):
                    i = np.minimum(lo[:, 0] + dx, nx - 1)
                    j = np.minimum(lo[:, 1] + dy, ny - 1)
                    k = np.minimum(lo[:, 2] + dz, nz - 1)
                    idx.append((k * ny + j) * nx + i)
                    wts.append(
                        np.where(dx, t[:, 0], 1 - t[:, 0])
                        * np.where(dy, t[:, 1], 1 - t[:, 1])
                        * np.where(dz, t[:, 2], 1 - t[:, 2])
                    )
        return np.column_stack(idx), np.column_stack(wts)


@dataclass(frozen=True)
class Crowns:
    """Crown ellipsoids with the acoustic parameters of their foliage (n instances).

    Attributes
    ----------
    centre_m, axes_m
        (n, 3) centres and semi-axes [a, b, h] [m] (solid ellipsoids, the raycast geometry).
    free_path_m
        (n,) foliage free path ℓ_f [m] (module docstring).
    s_rand, d_n
        (n,) scattering descriptors [-].
    mu
        (n, 3) unit resultant directions (zero vector: isotropic).
    """

    centre_m: np.ndarray
    axes_m: np.ndarray
    free_path_m: np.ndarray
    s_rand: np.ndarray
    d_n: np.ndarray
    mu: np.ndarray

    def __len__(self) -> int:
        return len(self.free_path_m)

    @classmethod
    def empty(cls) -> Crowns:
        """No crowns."""
        z = np.zeros((0, 3))
        return cls(z, z, np.zeros(0), np.zeros(0), np.zeros(0), z)

    @classmethod
    def from_scene(cls, scene: Scene) -> Crowns:
        """The crowns of a scene: h = c·(1 − ρ)/2, cz = c·ρ + h; ℓ_f from k_ac and the species' mean
        crown (module docstring)."""
        centre, axes = scene.crowns()
        return cls.of_species(scene.static.library, scene.species, centre, axes, scene.z[:, 5])

    @classmethod
    def of_species(
        cls,
        library: SpeciesLibrary,
        species: np.ndarray,
        centre_m: np.ndarray,
        axes_m: np.ndarray,
        k_ac: np.ndarray,
    ) -> Crowns:
        """Crowns of given (n, 3) centres and semi-axes [m] of library species with foliage
        densities k_ac: ℓ_f from k_ac and the species' mean crown, the species' descriptors
        (module docstring)."""
        species = np.asarray(species, dtype=np.int64)
        mean = library.mu[species]
        _, mean_half = crown_ellipsoid(mean[:, 2], library.crown_base_ratio[species])
        chord = mean_chord_m(mean[:, 0], mean[:, 1], mean_half)
        desc = library.acoustic[species]
        return cls(
            centre_m=np.asarray(centre_m, dtype=float),
            axes_m=np.asarray(axes_m, dtype=float),
            free_path_m=free_path_m(np.asarray(k_ac, dtype=float), chord),
            s_rand=desc[:, 0].copy(),
            d_n=desc[:, 1].copy(),
            mu=desc[:, 2:5].copy(),
        )


def mean_chord_m(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Mean chord 4V/S of ellipsoids with semi-axes a, b, c [m] (Cauchy's formula).

    V = (4/3)·π·a·b·c; S ≈ 4π·((aᵖbᵖ + aᵖcᵖ + bᵖcᵖ)/3)^(1/p), p = 1.6075 (Knud Thomsen, ≤ 1.06 %
    error); a sphere of radius r gives 4r/3.
    """
    p = 1.6075
    a, b, c = (np.asarray(v, dtype=float) for v in (a, b, c))
    surface = 4.0 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3.0) ** (1.0 / p)
    return 4.0 * (4.0 / 3.0) * np.pi * a * b * c / surface


def free_path_m(k_ac: np.ndarray, chord_m: np.ndarray) -> np.ndarray:
    """ℓ_f = −L̄ / ln(1 − k_ac) [m], k_ac clipped to [0, :data:`MAX_K_AC`] (∞ for k_ac = 0)."""
    k = np.clip(np.asarray(k_ac, dtype=float), 0.0, MAX_K_AC)
    with np.errstate(divide="ignore"):
        return np.asarray(chord_m, dtype=float) / -np.log1p(-k)


@njit(cache=True)
def _voxelise(centre, axes, density, shape, origin_x, origin_y, h, sub):  # pragma: no cover - numba
    """Per voxel the largest n = φ/ℓ_f over the crowns and the winning crown (−1: none)."""
    nz, ny, nx = shape
    best = np.zeros(nz * ny * nx)
    owner = np.full(nz * ny * nx, -1, dtype=np.int64)
    inv = 1.0 / (sub * sub * sub)
    for c in range(centre.shape[0]):
        a, b, hz = axes[c, 0], axes[c, 1], axes[c, 2]
        if a <= 0.0 or b <= 0.0 or hz <= 0.0 or density[c] <= 0.0:
            continue
        cx, cy, cz = centre[c, 0], centre[c, 1], centre[c, 2]
        i0 = max(math.floor((cx - a - origin_x) / h), 0)
        i1 = min(math.floor((cx + a - origin_x) / h), nx - 1)
        j0 = max(math.floor((cy - b - origin_y) / h), 0)
        j1 = min(math.floor((cy + b - origin_y) / h), ny - 1)
        k0 = max(math.floor((cz - hz) / h), 0)
        k1 = min(math.floor((cz + hz) / h), nz - 1)
        for k in range(k0, k1 + 1):
            for j in range(j0, j1 + 1):
                for i in range(i0, i1 + 1):
                    inside = 0
                    for sk in range(sub):
                        dz = (((k + (sk + 0.5) / sub) * h) - cz) / hz
                        for sj in range(sub):
                            dy = ((origin_y + (j + (sj + 0.5) / sub) * h) - cy) / b
                            for si in range(sub):
                                dx = ((origin_x + (i + (si + 0.5) / sub) * h) - cx) / a
                                if dx * dx + dy * dy + dz * dz <= 1.0:
                                    inside += 1
                    n = inside * inv * density[c]
                    f = (k * ny + j) * nx + i
                    if n > best[f]:
                        best[f] = n
                        owner[f] = c
    return best, owner


def vegetation_fields(
    crowns: Crowns, grid: VoxelGrid, building: np.ndarray, config: AcousticConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vegetation voxels and their coefficients (the mapping of the module docstring).

    Parameters
    ----------
    crowns
        The crowns.
    grid
        The grid.
    building
        (size,) bool, building voxels (they stay buildings).
    config
        The constants.

    Returns
    -------
    cells
        (m,) flat indices of the vegetation voxels, ascending.
    diffusion_m2_s
        (m, 3) diagonal tensor D_xx, D_yy, D_zz [m²/s].
    decay_per_s
        (m,) λ [1/s].
    density_per_m
        (m,) foliage collision density n = φ/ℓ_f [1/m].
    """
    density = np.where(np.isfinite(crowns.free_path_m), 1.0 / crowns.free_path_m, 0.0)
    best, owner = _voxelise(
        np.ascontiguousarray(crowns.centre_m, dtype=np.float64),
        np.ascontiguousarray(crowns.axes_m, dtype=np.float64),
        np.ascontiguousarray(density, dtype=np.float64),
        grid.shape,
        float(grid.origin_m[0]),
        float(grid.origin_m[1]),
        float(grid.voxel_m),
        SUBSAMPLES,
    )
    cells = np.flatnonzero((owner >= 0) & ~building)
    n, own = best[cells], owner[cells]
    c = config.speed_of_sound_m_s
    inv_air = 1.0 / config.air_free_path_m
    share = n / (inv_air + n)
    path = 1.0 / (inv_air + n)
    beta = config.anisotropy * share
    scale = (c * path / 3.0) * (1.0 - share * config.diffusion_weight * (1.0 - crowns.d_n[own]))
    diffusion = scale[:, None] * (1.0 + beta[:, None] * crowns.mu[own] ** 2) / (1.0 + beta[:, None] / 3.0)
    loss = config.leaf_absorption + config.scatter_loss * crowns.s_rand[own] * (1.0 - config.leaf_absorption)
    decay = config.air_decay_per_s + c * n * loss
    return cells, diffusion, decay, n


def stencil_matrix(shape: tuple[int, int, int]) -> sp.csr_matrix:
    """The 7-point CSR pattern on a (nz, ny, nx) grid, sorted indices, zero values."""
    nz, ny, nx = shape
    size = nz * ny * nx
    idx = np.arange(size).reshape(shape)
    rows, cols = [idx.ravel()], [idx.ravel()]
    for axis in range(3):
        lo = np.take(idx, np.arange(shape[axis] - 1), axis=axis).ravel()
        hi = np.take(idx, np.arange(1, shape[axis]), axis=axis).ravel()
        rows += [lo, hi]
        cols += [hi, lo]
    r, col = np.concatenate(rows), np.concatenate(cols)
    m = sp.csr_matrix((np.zeros(len(r)), (r, col)), shape=(size, size))
    m.sort_indices()
    m.data[:] = 0.0
    return m


@njit(cache=True)
def _fill_rows(rows, indptr, indices, data, diff, decay, shape, h):  # pragma: no cover - numba
    """Recompute the CSR rows ``rows`` of A from the cell fields (module docstring)."""
    nz, ny, nx = shape
    sy, sz = nx, nx * ny
    inv_h2 = 1.0 / (h * h)
    for r in rows:
        i = r % nx
        j = (r // nx) % ny
        k = r // sz
        diag = decay[r]
        # open (E = 0) boundaries: sides and top, distance h to the ghost centre
        if i == 0:
            diag += diff[r, 0] * inv_h2
        if i == nx - 1:
            diag += diff[r, 0] * inv_h2
        if j == 0:
            diag += diff[r, 1] * inv_h2
        if j == ny - 1:
            diag += diff[r, 1] * inv_h2
        if k == nz - 1:
            diag += diff[r, 2] * inv_h2
        dpos = -1
        for p in range(indptr[r], indptr[r + 1]):
            q = indices[p]
            if q == r:
                dpos = p
                continue
            off = q - r
            axis = 0 if (off == 1 or off == -1) else (1 if (off == sy or off == -sy) else 2)
            d1, d2 = diff[r, axis], diff[q, axis]
            coeff = 2.0 * d1 * d2 / (d1 + d2) * inv_h2 if d1 + d2 > 0.0 else 0.0
            data[p] = -coeff
            diag += coeff
        data[dpos] = diag


def fill_rows(
    matrix: sp.csr_matrix,
    rows: np.ndarray,
    diffusion_m2_s: np.ndarray,
    decay_per_s: np.ndarray,
    grid: VoxelGrid,
) -> None:
    """Overwrite rows of A in place (fixed pattern of :func:`stencil_matrix`) from (size, 3) D and
    (size,) λ."""
    _fill_rows(
        np.ascontiguousarray(rows, dtype=np.int64),
        matrix.indptr,
        matrix.indices,
        matrix.data,
        diffusion_m2_s,
        decay_per_s,
        grid.shape,
        float(grid.voxel_m),
    )


def touched_rows(cells: np.ndarray, grid: VoxelGrid) -> np.ndarray:
    """The voxels ``cells`` and their 6 neighbours (rows of A that depend on their fields), sorted."""
    nz, ny, nx = grid.shape
    mark = np.zeros(grid.size, dtype=bool)
    mark[cells] = True
    i, j, k = cells % nx, (cells // nx) % ny, cells // (nx * ny)
    for ok, off in ((i > 0, -1), (i < nx - 1, 1), (j > 0, -nx), (j < ny - 1, nx),
                    (k > 0, -nx * ny), (k < nz - 1, nx * ny)):  # fmt: skip
        mark[cells[ok] + off] = True
    return np.flatnonzero(mark)


@njit(cache=True)
def _stencil_rows(rows, indptr, indices, data, shape, inv_diag, face):  # pragma: no cover - numba
    """Copy CSR rows of A into the stencil form of :func:`stencil_gauss_seidel` (float32)."""
    _, ny, nx = shape
    sy, sz = nx, nx * ny
    for r in rows:
        face[0, r] = 0.0
        face[1, r] = 0.0
        face[2, r] = 0.0
        for p in range(indptr[r], indptr[r + 1]):
            off = indices[p] - r
            if off == 0:
                inv_diag[r] = 1.0 / data[p]
            elif off == 1:
                face[0, r] = data[p]
            elif off == sy:
                face[1, r] = data[p]
            elif off == sz:
                face[2, r] = data[p]


def stencil_form(matrix: sp.csr_matrix, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A 7-point matrix of :func:`stencil_matrix`'s pattern as float32 (size,) 1/A_ii and (3, size)
    A_{i,i+1}, A_{i,i+nx}, A_{i,i+nx·ny} (0 past the last layer); :func:`update_stencil_form` after
    changes of its rows."""
    size = matrix.shape[0]
    inv_diag, face = np.zeros(size, dtype=np.float32), np.zeros((3, size), dtype=np.float32)
    update_stencil_form(matrix, shape, np.arange(size), inv_diag, face)
    return inv_diag, face


def update_stencil_form(
    matrix: sp.csr_matrix, shape: tuple[int, int, int], rows: np.ndarray, inv_diag: np.ndarray,
    face: np.ndarray,
) -> None:  # fmt: skip
    """Rewrite the rows ``rows`` of a :func:`stencil_form` from the CSR matrix."""
    _stencil_rows(np.ascontiguousarray(rows, dtype=np.int64), matrix.indptr, matrix.indices, matrix.data,
                  shape, inv_diag, face)  # fmt: skip


@njit(cache=True)
def _stencil_sweep(x, b, inv_diag, face, shape, forward):  # pragma: no cover - numba
    """One Gauss–Seidel sweep, lexicographic order (``forward``) or its reverse."""
    nz, ny, nx = shape
    sy, sz = nx, nx * ny
    fx, fy, fz = face[0], face[1], face[2]
    for kk in range(nz):
        k = kk if forward else nz - 1 - kk
        for jj in range(ny):
            j = jj if forward else ny - 1 - jj
            base = k * sz + j * sy
            for ii in range(nx):
                i = ii if forward else nx - 1 - ii
                r = base + i
                s = b[r]
                if i > 0:
                    s -= fx[r - 1] * x[r - 1]
                if i < nx - 1:
                    s -= fx[r] * x[r + 1]
                if j > 0:
                    s -= fy[r - sy] * x[r - sy]
                if j < ny - 1:
                    s -= fy[r] * x[r + sy]
                if k > 0:
                    s -= fz[r - sz] * x[r - sz]
                if k < nz - 1:
                    s -= fz[r] * x[r + sz]
                x[r] = s * inv_diag[r]


def stencil_gauss_seidel(
    x: np.ndarray, b: np.ndarray, inv_diag: np.ndarray, face: np.ndarray, shape: tuple[int, int, int]
) -> None:
    """One symmetric Gauss–Seidel sweep (forward, then backward, lexicographic order) in place on
    float32 ``x`` for A·x = b, A in :func:`stencil_form` — the CSR sweep without index look-ups."""
    _stencil_sweep(x, b, inv_diag, face, shape, True)
    _stencil_sweep(x, b, inv_diag, face, shape, False)
