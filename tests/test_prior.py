"""The GMM species prior against a plain reference and on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from greenscapes.plants.prior import TAU_DEFAULT, assign
from greenscapes.plants.species import PLANT_CLASSES, Species, SpeciesLibrary


def _sp(name: str, cls: str, mu: list[float], sd: list[float], w: float) -> Species:
    return Species(name, name, cls, "ellipsoid", tuple(mu), tuple(sd), 0.2, 0.3, 1.0, 0.1, "mixed hardwood",
                   False, (0, 100, 0), w, 10, "test", 0.997, 0.8, (0.0, 0.0, 1.0))  # fmt: skip


@pytest.fixture(scope="module")
def lib() -> SpeciesLibrary:
    return SpeciesLibrary((
        _sp("big", "large_tree", [6, 6, 20, 0.3, 20, 0.5], [1, 1, 3, 0.05, 4, 0.05], 0.7),
        _sp("bigger", "large_tree", [8, 8, 24, 0.25, 18, 0.45], [1, 1, 3, 0.05, 4, 0.05], 0.3),
        _sp("small", "small_tree", [4, 4, 9, 0.3, 25, 0.5], [0.7, 0.7, 1.5, 0.05, 5, 0.05], 1.0),
        _sp("bush", "shrub", [1, 1, 2, 0.35, 30, 0.6], [0.2, 0.2, 0.4, 0.05, 5, 0.05], 1.0),
    ))  # fmt: skip


def _reference(lib: SpeciesLibrary, z: np.ndarray, cls: np.ndarray, tau: float) -> tuple[int, np.ndarray]:
    """One proposal, plain loops and scipy densities."""
    best, best_score = -1, -math.inf
    nearest, nearest_d = -1, math.inf
    for j, sp in enumerate(lib.species):
        if PLANT_CLASSES.index(sp.cls) != cls:
            continue
        d = math.sqrt(sum(((z[k] - sp.z_mean[k]) / sp.z_std[k]) ** 2 for k in range(6)))
        if d < nearest_d:
            nearest, nearest_d = j, d
        if d <= tau:
            score = sp.prior_weight * multivariate_normal(sp.z_mean, np.diag(np.square(sp.z_std))).pdf(z)
            if score > best_score:
                best, best_score = j, score
    if best >= 0:
        return best, z.copy()
    mu = np.array(lib.species[nearest].z_mean)
    proj = mu + (z - mu) * tau / nearest_d
    out = z.copy()
    out[[0, 1, 3, 4, 5]] = proj[[0, 1, 3, 4, 5]]
    return nearest, out


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=6, max_size=6), st.integers(0, 3), st.integers(0, 2))
def test_assign_matches_reference(lib: SpeciesLibrary, offsets: list[float], base: int, cls: int) -> None:
    z = np.array(lib.species[base].z_mean) + np.array(offsets) * np.array(lib.species[base].z_std)
    got = assign(lib, z[None], np.array([cls]))
    j, zz = _reference(lib, z, cls, TAU_DEFAULT)
    assert got.species[0] == j
    assert np.allclose(got.z[0], zz)


def mahalanobis_sq(lib: SpeciesLibrary, z: np.ndarray) -> np.ndarray:
    return (((z[:, None, :] - lib.mu[None]) / lib.sigma[None]) ** 2).sum(-1)


def test_distance_is_reported(lib: SpeciesLibrary) -> None:
    z = np.random.default_rng(0).normal(size=(50, 6)) * 3 + lib.mu[0]
    got = assign(lib, z, np.zeros(50, dtype=int))
    assert np.allclose(got.distance, np.sqrt(mahalanobis_sq(lib, z)[np.arange(50), got.species]))


def test_exact_mean_gets_its_species_and_weights_break_ties(lib: SpeciesLibrary) -> None:
    got = assign(lib, lib.mu, lib.class_index)
    assert list(got.species) == [0, 1, 2, 3] and not got.projected.any()
    # halfway between 'big' and 'bigger' (equal σ): the larger weight wins
    mid = 0.5 * (lib.mu[0] + lib.mu[1])
    assert assign(lib, mid[None], np.array([0])).species[0] == 0


def test_class_is_respected_and_projection_lands_on_the_ellipsoid(lib: SpeciesLibrary) -> None:
    # a shrub-sized proposal for a large tree: no large tree is within τ → projected
    z = lib.mu[3][None].copy()
    got = assign(lib, z, np.array([0]))
    assert got.projected[0] and lib.species[got.species[0]].cls == "large_tree"
    j = got.species[0]
    d = np.sqrt(mahalanobis_sq(lib, z)[0, j])
    full = lib.mu[j] + (z[0] - lib.mu[j]) * TAU_DEFAULT / d  # the radial projection, all components
    assert np.sqrt(mahalanobis_sq(lib, full[None])[0, j]) == pytest.approx(TAU_DEFAULT)
    keep = np.array([0, 1, 3, 4, 5])
    assert np.allclose(got.z[0, keep], full[keep])
    assert got.z[0, 2] == z[0, 2]  # c is kept
    # without the class restriction the shrub wins
    assert assign(lib, z).species[0] == 3
