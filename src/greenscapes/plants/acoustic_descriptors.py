"""Monte-Carlo acoustic scattering descriptors of a 3D asset (pre-computed once per mesh, cached).

For each of K incident directions d_k over the upper hemisphere (:func:`incident_directions`),
N parallel rays travelling along −d_k start on a disc perpendicular to d_k (radius R, the mesh's
minimum bounding-sphere radius, centred on the sphere's axis, 2R from its centre) and interact once
with the mesh (embree first hit). At a hit the face normal n is flipped to face the ray; with
probability ``specular_fraction`` the ray leaves along the mirror direction v − 2(v·n)n, otherwise
cosine-weighted about n; it keeps the energy 1 − ``absorption``. Incidence k represents the solid
angle w_k of a diffuse incident field, so each of its outgoing rays i carries w_i = (1 − α)·w_k.

From the outgoing directions ω_i:

- s_k = E(outside the cone of half-angle γ about r_k) / E(reflected), r_k = (−d_x, −d_y, d_z) the
  mirror of the incidence about the horizontal reference plane (ISO 17497-1: the sample lies on a
  reference plane); s_rand = Σ s_k·cosθ_k·w_k / Σ cosθ_k·w_k (Paris weighting, cosθ_k = d_k,z).
- d_k (ISO 17497-2 directional diffusion) on P equal-area receiver patches over the full sphere:
  d = [(Σ E_i)² − Σ E_i²] / [(P − 1)·Σ E_i²] with the unbiased Σ E_i² = e²·Σ(n_i² − n_i) from the
  ray counts n_i (energy e per ray); d_n,k = (d_k − d_ref,k)/(1 − d_ref,k), d_ref,k the same measure
  for a horizontal square plate (side = the larger horizontal extent of the mesh, centred on the
  bounding sphere) hit by the same rays and reflecting purely specularly, so all its N_ref rays land
  in one patch and d_ref = 1/((P − 1)(N_ref − 1)); d_n = Paris-weighted mean of d_n,k.
- μ = Σ w_i·ω_i / ‖Σ w_i·ω_i‖ over the outgoing rays of all incidences.

Degenerate cases: an incidence with no hit has s_k = 0 and d_n,k = 0 (nothing is scattered);
d_k = 0 with fewer than two hits, 1 when no patch holds two rays, and d_k is clipped to [0, 1]
(the estimate may exceed 1 for a nearly uniform spread); μ = (0, 0, 0) when nothing is reflected
or the resultant vanishes.

Constants (defaults of :class:`AcousticParams` and this module):

- ``absorption`` α = 0.05: Watanabe & Yamada (1996, J. Acoust. Soc. Jpn (E) 17(4):175–182) measured
  tree absorption in a reverberation chamber as α = G·√f with G = 0.001–0.002, mostly by the
  leaves; at 1 kHz, the A-weighted peak of road-traffic noise, α ≈ 0.03–0.06. Martens & Michelsen
  (1981, JASA 69(1):303–306) also find that one leaf absorbs very little by vibrating.
- ``specular_fraction`` = 0.5: a broadleaf of radius a ≈ 3–5 cm has ka ≈ 0.5–1 at 1 kHz, the
  transition between Rayleigh-like scattering (diffuse, ka ≪ 1) and geometric reflection off a
  flat plate (specular, ka ≫ 1); an even split is the neutral mid-band choice.
- ``specular_cone_deg`` γ = 5°: the receiver spacing of ISO 17497-2 arcs; a Lambertian surface
  leaks only cosθ_k·sin²γ ≈ 0.8 % of its energy into the cone.
- :data:`RECEIVER_PATCHES` P = 400: cells of ≈ 10° × 10° (0.031 sr), twice the 5° spacing, so
  that a patch still holds ≈ 15 rays on average for 6000 hits (a hit fraction of 0.3).

Patches and incident directions share one zonal equal-area partition (after Leopardi 2006, "A
partition of the unit sphere into regions of equal area and small diameter"): a polar cap of
area A = 2π/n, then rings equally spaced in polar angle (ring width ≈ √A), each ring holding a whole
number of cells of area exactly A (cumulative rounding, band edges z = 1 − (cells so far)/n),
equal azimuth sectors in a ring. The full sphere mirrors the hemisphere through z = 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from greenscapes.cache import cache_root
from greenscapes.errors import ConfigError, InputError

#: Equal-area receiver patches over the full sphere for d (half of them per hemisphere).
RECEIVER_PATCHES = 400
#: Bump when the method changes, so that stale cache files are not read.
CACHE_VERSION = 1


@dataclass(frozen=True, slots=True)
class AcousticParams:
    """Ray-tracing parameters (defaults and their rationale in the module docstring)."""

    n_directions: int = 16
    rays_per_direction: int = 20_000
    specular_fraction: float = 0.5
    absorption: float = 0.05
    specular_cone_deg: float = 5.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n_directions < 1 or self.rays_per_direction < 1:
            raise ConfigError("n_directions and rays_per_direction must be >= 1")
        if not (0.0 <= self.specular_fraction <= 1.0 and 0.0 <= self.absorption <= 1.0):
            raise ConfigError("specular_fraction and absorption must lie in [0, 1]")
        if not 0.0 < self.specular_cone_deg < 90.0:
            raise ConfigError("specular_cone_deg must lie in (0, 90)")


@dataclass(frozen=True, slots=True)
class AcousticDescriptors:
    """Scattering descriptors of one asset (definitions in the module docstring)."""

    s_rand: float
    d_n: float
    mu: tuple[float, float, float]
    hit_fraction: float
    reflected_energy: float
    rays: int
    directions: int

    def to_json(self) -> dict[str, object]:
        """The descriptors as a JSON-ready dict (μ as a list)."""
        record = dataclasses.asdict(self)
        record["mu"] = list(self.mu)
        return record


def _zones(n: int) -> np.ndarray:
    """Cells per band of the zonal equal-area partition of the upper hemisphere into n cells.

    Band 0 is the polar cap (one cell); the edges of band j are z = 1 − Σ_{i<j} c_i / n.
    """
    if n == 1:
        return np.ones(1, dtype=np.int64)
    area = 2.0 * np.pi / n
    cap = np.arccos(1.0 - 1.0 / n)
    rings = max(1, round((np.pi / 2 - cap) / np.sqrt(area)))
    theta = np.linspace(cap, np.pi / 2, rings + 1)
    ideal = 2.0 * np.pi * (np.cos(theta[:-1]) - np.cos(theta[1:])) / area
    counts = np.diff(np.concatenate([[0], np.rint(np.cumsum(ideal)).astype(np.int64)]))
    return np.concatenate([[1], counts[counts > 0]])


def incident_directions(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Incident directions over the upper hemisphere and their solid-angle weights.

    Zonal equal-area partition (module docstring) into n cells: the cap's direction is the zenith,
    a ring cell's direction sits at the band's mid-z, z = 1 − (C_j + c_j/2)/n with C_j the cells
    of the bands above, and azimuth φ = 2π(m + ½)/c_j, m = 0..c_j − 1. Every cell has the area
    w_k = 2π/n, so Σ w_k = 2π; rings of ≥ 2 cells are azimuthally balanced.

    Parameters
    ----------
    n
        Number of directions (≥ 1).

    Returns
    -------
    directions, weights
        (n, 3) unit vectors with z > 0, pointing from the asset towards the source; (n,) weights.
    """
    counts = _zones(n)
    top = 1.0 - np.concatenate([[0], np.cumsum(counts)[:-1]]) / n
    z_band = np.where(np.arange(len(counts)) == 0, 1.0, top - counts / (2.0 * n))
    band = np.repeat(np.arange(len(counts)), counts)
    within = np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)
    phi = 2.0 * np.pi * (within + 0.5) / counts[band]
    z = z_band[band]
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    directions = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    return directions, np.full(n, 2.0 * np.pi / n)


def _patch_index(omega: np.ndarray, n_patches: int) -> np.ndarray:
    """Equal-area sphere patch of each ω: the hemisphere partition into n_patches/2, mirrored."""
    half = _zones(n_patches // 2)
    counts = np.concatenate([half, half[::-1]])
    upper = 1.0 - np.concatenate([[0], np.cumsum(half)]) / (n_patches // 2)
    edges = np.concatenate([upper, -upper[-2::-1]])
    band = np.clip(np.searchsorted(-edges, -omega[:, 2], side="right") - 1, 0, len(counts) - 1)
    phi = np.mod(np.arctan2(omega[:, 1], omega[:, 0]), 2.0 * np.pi)
    sector = np.minimum((phi / (2.0 * np.pi) * counts[band]).astype(np.int64), counts[band] - 1)
    return (np.cumsum(counts) - counts)[band] + sector


def _diffusion(total: np.ndarray, sum_sq: np.ndarray, n_patches: int) -> np.ndarray:
    """d = (N² − S)/((P − 1)·S) with S = Σ(n_i² − n_i); 0 for N < 2, clipped to [0, 1]."""
    num = total.astype(np.float64) ** 2 - sum_sq
    den = (n_patches - 1) * sum_sq.astype(np.float64)
    d = np.divide(num, den, out=np.ones_like(num), where=den > 0)
    return np.where(total >= 2, np.clip(d, 0.0, 1.0), 0.0)


def _onb(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to each row of d (Duff et al. 2017, branchless)."""
    x, y, z = d.T
    sign = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    return (
        np.column_stack([1.0 + sign * x * x * a, sign * b, -sign * x]),
        np.column_stack([b, sign + y * y * a, -y]),
    )


def _outgoing(normal: np.ndarray, v: np.ndarray, u: np.ndarray, specular_fraction: float) -> np.ndarray:
    """Outgoing unit directions for travel directions v hitting faces of normal n.

    n is flipped to face the ray; specular (v − 2(v·n)n) where u[:, 0] < specular_fraction, else
    normalise(n + s) with s uniform on the unit sphere from u[:, 1:3], which is exactly
    cosine-distributed about n.
    """
    normal = normal * np.where(np.einsum("ij,ij->i", normal, v) > 0.0, -1.0, 1.0)[:, None]
    specular = v - 2.0 * np.einsum("ij,ij->i", v, normal)[:, None] * normal
    cz, phi = 2.0 * u[:, 1] - 1.0, 2.0 * np.pi * u[:, 2]
    cr = np.sqrt(1.0 - cz * cz)
    diffuse = normal + np.column_stack([cr * np.cos(phi), cr * np.sin(phi), cz])
    diffuse /= np.maximum(np.linalg.norm(diffuse, axis=1), 1e-12)[:, None]
    return np.where((u[:, 0] < specular_fraction)[:, None], specular, diffuse)


def compute_descriptors(
    mesh: trimesh.Trimesh, params: AcousticParams = AcousticParams()
) -> AcousticDescriptors:
    """Trace the asset and return its scattering descriptors (equations in the module docstring).

    Parameters
    ----------
    mesh
        The asset, z up; both sides of each face reflect.
    params
        Ray counts, reflection model and seed; incidence k draws its uniforms from the k-th child
        of ``np.random.default_rng(seed)``, so the result is deterministic.

    Returns
    -------
    AcousticDescriptors
        s_rand, d_n, μ, and the mean over incidences of hits/N and (1 − α)·hits/N.
    """
    if len(mesh.faces) == 0:
        raise InputError("the mesh has no faces")
    k_n, n, p = params.n_directions, params.rays_per_direction, RECEIVER_PATCHES
    d, w = incident_directions(k_n)
    centre, radius = trimesh.nsphere.minimum_nsphere(mesh.vertices)
    u = np.stack([rng.random((n, 5)) for rng in np.random.default_rng(params.seed).spawn(k_n)])
    e1, e2 = _onb(d)
    r, phi = radius * np.sqrt(u[..., 0:1]), 2.0 * np.pi * u[..., 1:2]
    disc = r * (np.cos(phi) * e1[:, None] + np.sin(phi) * e2[:, None])
    origins = (centre + 2.0 * radius * d)[:, None] + disc
    travel = np.broadcast_to(-d[:, None], origins.shape)
    tri = RayMeshIntersector(mesh).intersects_first(origins.reshape(-1, 3), travel.reshape(-1, 3))
    hit = np.flatnonzero(tri >= 0)
    k = hit // n
    omega = _outgoing(mesh.face_normals[tri[hit]], -d[k], u.reshape(-1, 5)[hit, 2:], params.specular_fraction)

    hits = np.bincount(k, minlength=k_n)
    mirror = d * np.array([-1.0, -1.0, 1.0])
    outside = np.einsum("ij,ij->i", omega, mirror[k]) < np.cos(np.radians(params.specular_cone_deg))
    s_k = np.divide(np.bincount(k, weights=outside, minlength=k_n), hits, out=np.zeros(k_n), where=hits > 0)
    counts = np.bincount(k * p + _patch_index(omega, p), minlength=k_n * p).reshape(k_n, p).astype(np.float64)
    d_k = _diffusion(hits, (counts * (counts - 1.0)).sum(axis=1), p)
    # the reference plate z = centre_z, side L, met by the same rays (ray-plane intersection)
    side = float(np.max(mesh.extents[:2]))
    at_plate = origins + ((origins[..., 2] - centre[2]) / d[:, 2:3])[..., None] * travel
    on_plate = np.all(np.abs(at_plate[..., :2] - centre[:2]) <= side / 2.0, axis=-1).sum(axis=1)
    d_ref = _diffusion(on_plate, on_plate * (on_plate - 1.0), p)
    dn_k = np.where(hits > 0, (d_k - d_ref) / (1.0 - d_ref), 0.0)

    paris = d[:, 2] * w
    total = (((1.0 - params.absorption) * w[k])[:, None] * omega).sum(axis=0)
    norm = float(np.linalg.norm(total))
    mu = total / norm if norm > 0.0 else np.zeros(3)
    return AcousticDescriptors(
        s_rand=float(np.sum(s_k * paris) / np.sum(paris)),
        d_n=float(np.sum(dn_k * paris) / np.sum(paris)),
        mu=(float(mu[0]), float(mu[1]), float(mu[2])),
        hit_fraction=float(np.mean(hits / n)),
        reflected_energy=float(np.mean(hits / n) * (1.0 - params.absorption)),
        rays=n,
        directions=k_n,
    )


def default_cache_dir() -> Path:
    """$GREENSCAPES_CACHE_DIR, else $XDG_CACHE_HOME/greenscapes, else ~/.cache/greenscapes
    (:func:`greenscapes.cache.cache_root`)."""
    return cache_root()


def cache_key(mesh: trimesh.Trimesh, params: AcousticParams) -> str:
    """SHA-256 of the vertex (float64) and face (int64) bytes, the params, P and the cache version."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    extra = {"params": dataclasses.asdict(params), "patches": RECEIVER_PATCHES, "version": CACHE_VERSION}
    digest.update(json.dumps(extra, sort_keys=True).encode())
    return digest.hexdigest()


def cached_descriptors(
    mesh: trimesh.Trimesh, params: AcousticParams = AcousticParams(), cache_dir: Path | None = None
) -> AcousticDescriptors:
    """:func:`compute_descriptors`, cached as ``<cache_dir>/acoustic/<key>.json``.

    ``cache_dir`` defaults to :func:`default_cache_dir`; the key is :func:`cache_key`. A file that
    cannot be parsed is recomputed and replaced. Writes are atomic: a temporary file in the same
    folder, then ``os.replace``.
    """
    folder = (default_cache_dir() if cache_dir is None else Path(cache_dir)) / "acoustic"
    path = folder / f"{cache_key(mesh, params)}.json"
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        return AcousticDescriptors(**{**record, "mu": tuple(record["mu"])})
    except (OSError, ValueError, KeyError, TypeError):
        pass
    result = compute_descriptors(mesh, params)
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=path.stem, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(result.to_json(), handle, indent=1)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return result
