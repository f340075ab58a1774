"""A scene as a CMA-ES search vector θ, and back.

Number, class and position of the plants stay fixed (METHODS.md, "Refinement"); the standing
trees are not refined. Each refined instance i has eight coordinates, encoded so that one unit is a
comparable step in every coordinate, and each plant class c present among them eight shared ones
g_c that add to every instance of the class:

    e_i = θ_i + g_c(i),   e_i = (ρ_i, η_i, u_i1 … u_i6),
    ln(r_i / r⁰_i) = λ·B_i(ρ_i),   ln(h_i / h⁰_i) = λ·B_i(η_i),   z′_i = μ_c + σ_c ⊙ u_i,

with r the mean crown radius (a + b)/2 [m], h the height c [m], r⁰, h⁰ the prior's, λ =
:data:`LOG_UNIT` (one unit ≈ a size ×1.28), z′ the attribute proposal in units of its class's
spread (μ_c, σ_c the mean and standard deviation of the class's species means: one unit moves z′
by one species-to-species spread), and B_i the clamp onto the instance's size box [ℓ_i, υ_i]. The
shared g_c are the common mode: a refinement on hundreds of plants that must make every crown of a
class smaller (a site already over its acoustic or biomass target) moves one coordinate per class,
where a per-instance encoding must walk √m times as far in θ (measured on Kaisaniemen puisto, 364
refined plants, seed 4, 100 generations of the targets preset, with ``benchmarks/bench_refine.py``:
cost 62.6 → 11.0 with the shared blocks, → 18.2 without). A shared step pushes the instances
already at a bound onto a plateau of their own size, not back (a reflecting transformation would
undo the common mode there); the refiner's regulariser is taken on the unclamped (ρ_i, η_i), so the
search distribution is drawn back towards the box instead of drifting on the plateau. Decoding: the
species j* = :func:`~greenscapes.plants.prior.assign` (z′, class) among the species of the class
that carry the candidate's sizes, z⁰ = μ_j*, and the scale multipliers
s_xy = r / ((a_j* + b_j*)/2), s_z = h / c_j*, so that the sizes do not jump when the species changes.

Bounds (the encoding's box, known to the search through B_i and the regulariser; the scene never
clips a size the search did not choose): per instance the radius lies
in [max(:data:`MIN_SIZE_FACTOR`·r⁰, MIN_SCALE·r̄_0), min(r_max, MAX_SCALE·r̄_0)], with r̄_0 the
prior species' mean radius and r_max the largest radius that keeps the repair's rules
(:mod:`greenscapes.layout.repair`) for every radius in the box: the footprint φ·r clear of
obstacles (found by bisection on the exact footprint test), and for every pair d_ij ≥
s_ij·(r_i + r_j), the pair's allowance d_ij/s_ij − r⁰_i − r⁰_j shared in proportion to r⁰ (a
standing tree j keeps its radius: r_i ≤ d_ij/s_ij − r_j); the height in [max(MIN_SIZE_FACTOR·h⁰,
MIN_SCALE·c_0), min(:data:`MAX_SIZE_FACTOR`·h⁰, MAX_SCALE·c_0)]. The prior species carries every
size of its box (its scales stay in [MIN_SCALE, MAX_SCALE]), so every candidate is feasible: the
repair's rules hold and some species of the class can take the sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from greenscapes.layout.repair import RepairConfig, RepairField, Standing
from greenscapes.plants.prior import assign
from greenscapes.scene import MAX_SCALE, MIN_SCALE, Scene

#: Log-size of one θ unit: ln 1.28 ≈ 0.25.
LOG_UNIT = 0.25
#: Coordinates per refined instance (and per shared class block): radius, height, z′ (6).
DIMS_PER_INSTANCE = 8
#: Size factors relative to the prior: a crown may shrink to half; grow at most ×1.6 (the scene's
#: MAX_SCALE over a mature median), within the spacing allowance.
MIN_SIZE_FACTOR, MAX_SIZE_FACTOR = 0.5, 1.6
#: Relative margin kept inside each pair's spacing allowance.
_ROUNDING = 1e-9
#: Bisection steps for the largest clear footprint (the bracket shrinks 2^-12).
_BISECTION_STEPS = 12


@dataclass(frozen=True)
class Decoded:
    """A candidate's refined instances: species, scale multipliers (m, 2) and z′ (m, 6)."""

    species: np.ndarray
    scale: np.ndarray
    z_prime: np.ndarray


@dataclass(frozen=True, eq=False)
class Encoding:
    """θ ↔ scene for the refined (not standing) instances of a prior scene (module docstring).

    Attributes
    ----------
    prior
        The prior scene.
    index
        (m,) indices of the refined instances in the scene.
    group
        (m,) the shared block of each refined instance (its class's rank among the refined classes).
    radius0_m, height0_m
        (m,) prior mean crown radius and height [m].
    class_mu, class_sigma
        (m, 6) the class spread of z′ per refined instance.
    size_lower, size_upper
        (m, 2) bounds of ln(r/r⁰)/λ and ln(h/h⁰)/λ.
    """

    prior: Scene
    index: np.ndarray
    group: np.ndarray
    radius0_m: np.ndarray
    height0_m: np.ndarray
    class_mu: np.ndarray
    class_sigma: np.ndarray
    size_lower: np.ndarray
    size_upper: np.ndarray

    @classmethod
    def of(cls, prior: Scene, field: RepairField, config: RepairConfig | None = None) -> Encoding:
        """The encoding of ``prior`` with the feasibility bounds of its site's repair ``field`` and
        rules (``config``; the repair's defaults when None)."""
        lib = prior.static.library
        index = np.flatnonzero(~prior.existing)
        z = prior.z
        r0 = 0.5 * (z[index, 0] + z[index, 1])
        h0 = z[index, 2].copy()
        mu = np.zeros((len(index), 6))
        sigma = np.ones((len(index), 6))
        for c in np.unique(prior.cls[index]):
            members = lib.class_index == c
            at = prior.cls[index] == c
            mu[at] = lib.mu[members].mean(axis=0)
            sigma[at] = np.maximum(
                lib.mu[members].std(axis=0), 1e-3 * np.abs(lib.mu[members]).mean(axis=0) + 1e-9
            )
        stand = prior.existing
        standing = Standing(prior.xy_m[stand], 0.5 * (z[stand, 0] + z[stand, 1]), prior.cls[stand])
        r_max = max_radius_m(prior.xy_m[index], r0, prior.cls[index], standing, field, config)
        own = lib.mu[prior.species[index]]
        own_r = 0.5 * (own[:, 0] + own[:, 1])
        radius_lo = np.minimum(np.maximum(MIN_SIZE_FACTOR * r0, MIN_SCALE * own_r), r0)
        radius_hi = np.maximum(np.minimum(r_max, MAX_SCALE * own_r), r0)
        height_lo = np.minimum(np.maximum(MIN_SIZE_FACTOR * h0, MIN_SCALE * own[:, 2]), h0)
        height_hi = np.maximum(np.minimum(MAX_SIZE_FACTOR * h0, MAX_SCALE * own[:, 2]), h0)
        lower = np.log(np.column_stack([radius_lo / r0, height_lo / h0])) / LOG_UNIT
        upper = np.log(np.column_stack([radius_hi / r0, height_hi / h0])) / LOG_UNIT
        group = np.unique(prior.cls[index], return_inverse=True)[1].astype(np.intp)
        return cls(prior, index, group, r0, h0, mu, sigma, lower, upper)

    @property
    def groups(self) -> int:
        """C, the number of shared blocks (plant classes among the refined instances)."""
        return int(self.group.max()) + 1 if len(self.group) else 0

    @property
    def dimension(self) -> int:
        """n = 8(C + m), the search dimension."""
        return DIMS_PER_INSTANCE * (self.groups + len(self.index))

    def effective(self, theta: np.ndarray) -> np.ndarray:
        """(m, 8) e_i = θ_i + g_c(i), the sizes before their bounds."""
        t = np.asarray(theta, dtype=float).reshape(self.groups + len(self.index), DIMS_PER_INSTANCE)
        return t[self.groups :] + t[: self.groups][self.group]

    def log_size_units(self, theta: np.ndarray) -> np.ndarray:
        """(m, 2) ln(r/r⁰)/λ and ln(h/h⁰)/λ of a candidate: (ρ_i, η_i) clamped to the box."""
        return np.clip(self.effective(theta)[:, :2], self.size_lower, self.size_upper)

    def theta0(self) -> np.ndarray:
        """θ of the prior: shared blocks and sizes 0, z′ at the instance's species mean."""
        u = (self.prior.static.library.mu[self.prior.species[self.index]] - self.class_mu) / self.class_sigma
        own = np.column_stack([np.zeros((len(self.index), 2)), u])
        return np.vstack([np.zeros((self.groups, DIMS_PER_INSTANCE)), own]).ravel()

    def prior_decoded(self) -> Decoded:
        """The prior's own species, scales and z′ (its species means): the search's first best."""
        index = self.index
        z_prime = self.prior.static.library.mu[self.prior.species[index]]
        return Decoded(self.prior.species[index].copy(), self.prior.scale[index].copy(), z_prime.copy())

    def z_prime(self, theta: np.ndarray) -> np.ndarray:
        """(m, 6) the attribute proposals z′_i = μ_c + σ_c ⊙ u_i of a candidate θ."""
        return self.class_mu + self.class_sigma * self.effective(theta)[:, 2:]

    def decode(self, theta: np.ndarray) -> Decoded:
        """The species, scales and z′ of a candidate θ (module docstring)."""
        lib = self.prior.static.library
        z_prime = self.z_prime(theta)
        size = np.exp(LOG_UNIT * self.log_size_units(theta))
        radius = self.radius0_m * size[:, 0]
        height = self.height0_m * size[:, 1]
        species = assign(
            lib, z_prime, self.prior.cls[self.index], allowed=self.carriers(radius, height)
        ).species
        mu = lib.mu[species]
        scale = np.column_stack([radius / (0.5 * (mu[:, 0] + mu[:, 1])), height / mu[:, 2]])
        return Decoded(species, scale, z_prime)

    def carriers(self, radius_m: np.ndarray, height_m: np.ndarray) -> np.ndarray:
        """(m, J) bool: the species of the instance's class whose scales r/r̄_j and h/c_j for these
        sizes lie in [MIN_SCALE, MAX_SCALE], and always the prior's species (its box is inside its
        range: it carries every size of the box, up to rounding)."""
        lib = self.prior.static.library
        mean_r = 0.5 * (lib.mu[:, 0] + lib.mu[:, 1])
        s_xy = radius_m[:, None] / mean_r[None]
        s_z = height_m[:, None] / lib.mu[None, :, 2]
        ok = (s_xy >= MIN_SCALE) & (s_xy <= MAX_SCALE) & (s_z >= MIN_SCALE) & (s_z <= MAX_SCALE)
        ok &= lib.class_index[None, :] == self.prior.cls[self.index][:, None]
        ok[np.arange(len(self.index)), self.prior.species[self.index]] = True
        return ok

    def scene(self, decoded: Decoded) -> Scene:
        """The prior scene with the refined instances' species and scales substituted."""
        species = self.prior.species.copy()
        scale = self.prior.scale.copy()
        species[self.index] = decoded.species
        scale[self.index] = decoded.scale
        return self.prior.substituted(species, scale)


def max_radius_m(
    xy_m: np.ndarray,
    radius0_m: np.ndarray,
    cls: np.ndarray,
    standing: Standing,
    field: RepairField,
    config: RepairConfig | None = None,
) -> np.ndarray:
    """(m,) the largest crown radius of each instance such that every radius up to it, together
    with the others' up to theirs, keeps the repair's footprint and spacing rules (module
    docstring); at least the prior radius, at most MAX_SIZE_FACTOR times it."""
    config = config or RepairConfig()
    r0 = np.asarray(radius0_m, dtype=float)
    r_max = MAX_SIZE_FACTOR * r0
    n = len(r0)
    if n == 0:
        return r_max
    everyone = np.vstack([xy_m, standing.xy_m])
    radii = np.concatenate([r0, standing.radius_m])
    classes = np.concatenate([cls, standing.cls])
    reach = 2.0 * MAX_SIZE_FACTOR * float(radii.max()) * float(config.factor_matrix.max())
    pairs = cKDTree(everyone).query_pairs(reach, output_type="ndarray").reshape(-1, 2)
    pairs = pairs[pairs[:, 0] < n]
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(everyone[j] - everyone[i], axis=1)
    factor = config.factor_matrix[classes[i], classes[j]]
    # bound on r_i + r_j, a hair inside so that rounding never leaves a pair exactly at the limit
    allowance = np.where(factor > 0, d / np.where(factor > 0, factor, 1.0), np.inf) * (1.0 - _ROUNDING)
    movable = j < n
    share_i = np.where(movable, allowance * r0[i] / (r0[i] + np.where(movable, r0[np.minimum(j, n - 1)], 0)),
                       allowance - radii[j])  # fmt: skip
    np.minimum.at(r_max, i, share_i)
    share_j = allowance * r0[np.minimum(j, n - 1)] / (r0[i] + r0[np.minimum(j, n - 1)])
    np.minimum.at(r_max, j[movable], share_j[movable])
    r_max = np.maximum(r_max, r0)
    # the footprint φ·r must stay clear of obstacles: bisection on the exact test
    if field.footprint_hits(xy_m, config.footprint_factor * r0).any():
        raise ValueError("the prior is not feasible: a footprint meets an obstacle at the prior's size")
    lo, hi = r0.copy(), r_max.copy()
    clear_hi = ~field.footprint_hits(xy_m, config.footprint_factor * hi)
    lo[clear_hi] = hi[clear_hi]
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        ok = ~field.footprint_hits(xy_m, config.footprint_factor * mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo
