"""A scene as a CMA-ES search vector θ, and back.

Number, class and position of the plants stay fixed (METHODS.md, "Refinement"); the standing
trees are not refined. Each refined instance i contributes eight coordinates, encoded so that one
unit is a comparable step in every coordinate:

    θ_i = (ln(r_i / r⁰_i) / λ, ln(h_i / h⁰_i) / λ, u_i1 … u_i6),   z′_i = μ_c + σ_c ⊙ u_i,

with r the mean crown radius (a + b)/2 [m], h the height c [m], r⁰, h⁰ the prior's, λ =
:data:`LOG_UNIT` (one unit ≈ a size ×1.28), and z′ the attribute proposal in units of its class's
spread: μ_c, σ_c the mean and standard deviation of the class's species means (one unit moves z′
by one species-to-species spread). Decoding: the species j* = :func:`~greenscapes.plants.prior.assign`
(z′, class) (substitution within the class), z⁰ = μ_j*, and the scale multipliers
s_xy = r / ((a_j* + b_j*)/2), s_z = h / c_j*, so that the sizes do not jump when the species
changes.

Bounds (given to the optimiser, never clipped afterwards): per instance the radius lies in
[:data:`MIN_SIZE_FACTOR`·r⁰, r_max] with r_max the largest radius that keeps the repair's rules
(:mod:`greenscapes.layout.repair`) for every radius in the box: the footprint φ·r clear of
obstacles (found by bisection on the exact footprint test), and for every pair d_ij ≥
s_ij·(r_i + r_j), the pair's allowance d_ij/s_ij − r⁰_i − r⁰_j shared in proportion to r⁰ (a
standing tree j keeps its radius: r_i ≤ d_ij/s_ij − r_j); the height factor lies in
[:data:`MIN_SIZE_FACTOR`, :data:`MAX_SIZE_FACTOR`]. A decoded scale outside the species' range
[MIN_SCALE, MAX_SCALE] is avoided by offering the species prior only the species that can carry
the candidate's sizes (:meth:`Encoding.carriers`); where none of the class can, the prior's
species stays and :meth:`Encoding.scale_violation` measures the miss for the penalty.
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
#: Coordinates per refined instance: radius, height, z′ (6).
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
    radius0_m, height0_m
        (m,) prior mean crown radius and height [m].
    class_mu, class_sigma
        (m, 6) the class spread of z′ per refined instance.
    lower, upper
        (8m,) bounds of θ.
    """

    prior: Scene
    index: np.ndarray
    radius0_m: np.ndarray
    height0_m: np.ndarray
    class_mu: np.ndarray
    class_sigma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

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
        lo = np.tile([np.log(MIN_SIZE_FACTOR) / LOG_UNIT, np.log(MIN_SIZE_FACTOR) / LOG_UNIT, *[-np.inf] * 6],
                     (len(index), 1))  # fmt: skip
        hi = np.tile([0.0, np.log(MAX_SIZE_FACTOR) / LOG_UNIT, *[np.inf] * 6], (len(index), 1))
        hi[:, 0] = np.log(np.maximum(r_max / r0, 1.0)) / LOG_UNIT
        return cls(prior, index, r0, h0, mu, sigma, lo.ravel(), hi.ravel())

    @property
    def dimension(self) -> int:
        """n = 8m, the search dimension."""
        return DIMS_PER_INSTANCE * len(self.index)

    def theta0(self) -> np.ndarray:
        """θ of the prior: sizes at their prior values, z′ at the instance's species mean."""
        u = (self.prior.static.library.mu[self.prior.species[self.index]] - self.class_mu) / self.class_sigma
        return np.column_stack([np.zeros(len(self.index)), np.zeros(len(self.index)), u]).ravel()

    def decode(self, theta: np.ndarray) -> Decoded:
        """The species, scales and z′ of a candidate θ (module docstring)."""
        t = np.asarray(theta, dtype=float).reshape(len(self.index), DIMS_PER_INSTANCE)
        lib = self.prior.static.library
        z_prime = self.class_mu + self.class_sigma * t[:, 2:]
        radius = self.radius0_m * np.exp(LOG_UNIT * t[:, 0])
        height = self.height0_m * np.exp(LOG_UNIT * t[:, 1])
        species = assign(
            lib, z_prime, self.prior.cls[self.index], allowed=self.carriers(radius, height)
        ).species
        mu = lib.mu[species]
        scale = np.column_stack([radius / (0.5 * (mu[:, 0] + mu[:, 1])), height / mu[:, 2]])
        return Decoded(species, scale, z_prime)

    def carriers(self, radius_m: np.ndarray, height_m: np.ndarray) -> np.ndarray:
        """(m, J) bool: the species whose scales r/r̄_j and h/c_j for these sizes lie in
        [MIN_SCALE, MAX_SCALE]; an instance whose size no species of its class carries may take
        its prior species (the scale violation then measures the miss)."""
        lib = self.prior.static.library
        mean_r = 0.5 * (lib.mu[:, 0] + lib.mu[:, 1])
        s_xy = radius_m[:, None] / mean_r[None]
        s_z = height_m[:, None] / lib.mu[None, :, 2]
        ok = (s_xy >= MIN_SCALE) & (s_xy <= MAX_SCALE) & (s_z >= MIN_SCALE) & (s_z <= MAX_SCALE)
        ok &= lib.class_index[None, :] == self.prior.cls[self.index][:, None]
        none = ~ok.any(axis=1)
        ok[none, self.prior.species[self.index][none]] = True
        return ok

    def scene(self, decoded: Decoded) -> Scene:
        """The prior scene with the refined instances' species and scales substituted."""
        species = self.prior.species.copy()
        scale = self.prior.scale.copy()
        species[self.index] = decoded.species
        scale[self.index] = decoded.scale
        return self.prior.substituted(species, scale)

    @staticmethod
    def scale_violation(decoded: Decoded) -> float:
        """Σ of the squared log-excess of the scales beyond [MIN_SCALE, MAX_SCALE] (0: feasible)."""
        s = np.log(decoded.scale)
        over = np.maximum(s - np.log(MAX_SCALE), 0.0) + np.maximum(np.log(MIN_SCALE) - s, 0.0)
        return float(np.sum(over * over))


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
