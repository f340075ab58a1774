"""The Gaussian-mixture species prior: substitution of a proposal z′ by the best species.

For a proposal z′ (METHODS.md, "Species substitution"):

    j* = argmax_j π_j·N(z′ | μ_j, Σ_j)   over species with d_j(z′) ≤ τ,

with d_j the Mahalanobis distance, d_j² = Σ_k ((z′_k − μ_jk)/σ_jk)², and, by default, only the
species of the instance's class. τ = 4.1 ≈ √χ²₆(0.99) = √16.81: a species qualifies when z′ lies
within its 99 % ellipsoid. When none qualifies, z′ is projected onto the τ-ellipsoid of the
nearest species (smallest d_j) along the ray from μ_j — the nearest point of the ellipsoid in the
Mahalanobis metric, μ_j + (z′ − μ_j)·τ/d_j — and (a, b) and (k_shade, k_bio, k_ac) are taken from
the projection; c stays as proposed (the height is scaled separately by the optimiser).

The search over species is one numba loop per proposal (no (n, J) temporaries); the projection
is vectorised over the proposals that need it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from greenscapes.plants.species import SpeciesLibrary

#: √χ²₆(0.99): the 99 % radius of a 6-dimensional standard normal.
TAU_DEFAULT = 4.1
#: z components taken from the projection when no species qualifies (all but c).
_PROJECTED = np.array([True, True, False, True, True, True])


@dataclass(frozen=True, slots=True)
class Assignment:
    """Result of :func:`assign` for n proposals.

    Attributes
    ----------
    species
        (n,) species index j*.
    z
        (n, 6) the attribute vectors after projection (equal to the input where a species qualified).
    projected
        (n,) True where no species was within τ and z was projected.
    distance
        (n,) Mahalanobis distance of the input z′ to the chosen species.
    """

    species: np.ndarray
    z: np.ndarray
    projected: np.ndarray
    distance: np.ndarray


@njit(cache=True)
def _best_species(
    z: np.ndarray,
    mu: np.ndarray,
    inv_sigma: np.ndarray,
    log_norm: np.ndarray,
    species_class: np.ndarray,
    proposal_class: np.ndarray,
    allowed: np.ndarray,
    tau_sq: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per proposal: (best qualifying species or −1, nearest allowed species, its d²).

    A class of −1 for a proposal lets every species of ``allowed[i]`` compete. Ties go to the
    lower index.
    """
    n, dims = z.shape
    best = np.full(n, -1, dtype=np.int64)
    nearest = np.full(n, -1, dtype=np.int64)
    nearest_d2 = np.full(n, np.inf)
    for i in range(n):
        best_score = -np.inf
        for j in range(mu.shape[0]):
            if not allowed[i, j] or (proposal_class[i] >= 0 and species_class[j] != proposal_class[i]):
                continue
            d2 = 0.0
            for k in range(dims):
                t = (z[i, k] - mu[j, k]) * inv_sigma[j, k]
                d2 += t * t
            if d2 < nearest_d2[i]:
                nearest_d2[i] = d2
                nearest[i] = j
            if d2 <= tau_sq:
                score = log_norm[j] - 0.5 * d2
                if score > best_score:
                    best_score = score
                    best[i] = j
    return best, nearest, nearest_d2


def assign(
    lib: SpeciesLibrary,
    z: np.ndarray,
    class_index: np.ndarray | None = None,
    tau: float = TAU_DEFAULT,
    allowed: np.ndarray | None = None,
) -> Assignment:
    """Substitute each proposal by a species (see the module docstring).

    Parameters
    ----------
    lib
        The species library.
    z
        (n, 6) proposals z′ in z-space units (:data:`~greenscapes.plants.species.Z_FIELDS`).
    class_index
        (n,) class of each instance (index into ``PLANT_CLASSES``); ``None`` lets every species
        compete for every proposal.
    tau
        Mahalanobis threshold.
    allowed
        (n, J) bool: the species each proposal may take besides the class rule (e.g. those that
        can carry the instance's size); every proposal needs at least one allowed species of its
        class. ``None``: all.
    """
    z = np.ascontiguousarray(z, dtype=float).reshape(-1, 6)
    n = len(z)
    classes = (
        np.full(n, -1, dtype=np.int64) if class_index is None else np.asarray(class_index, dtype=np.int64)
    )
    log_norm = np.log(lib.weight) - np.sum(np.log(lib.sigma), axis=1)
    ok = np.ones((n, len(lib)), dtype=np.bool_) if allowed is None else np.asarray(allowed, dtype=np.bool_)
    best, nearest, nearest_d2 = _best_species(
        z, lib.mu, 1.0 / lib.sigma, log_norm, lib.class_index.astype(np.int64), classes, ok, tau * tau
    )
    if (nearest < 0).any():
        raise ValueError("a proposal has no allowed species of its class")
    projected = best < 0
    species = np.where(projected, nearest, best)
    diff = (z - lib.mu[species]) / lib.sigma[species]
    dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    out = z.copy()
    if projected.any():
        mu = lib.mu[species[projected]]
        scale = (tau / np.sqrt(nearest_d2[projected]))[:, None]
        onto = mu + (z[projected] - mu) * scale
        out[np.ix_(projected, _PROJECTED)] = onto[:, _PROJECTED]
    return Assignment(species=species, z=out, projected=projected, distance=dist)
