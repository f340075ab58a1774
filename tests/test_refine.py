"""The encoding of a scene as θ and the CMA-ES loop: feasibility bounds, substitution, NaN
handling, determinism, no files of pycma's."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.layout.repair import RepairField, Standing, violations
from greenscapes.optimize.encoding import LOG_UNIT, Encoding
from greenscapes.optimize.objective import parse_objective
from greenscapes.optimize.refine import RefineConfig, regularizer, start, step
from greenscapes.pipeline import LoadedSite, load_site, style_scene
from greenscapes.scene import MAX_SCALE, MIN_SCALE, Scene
from tests.paths import OSM_DIR


@pytest.fixture(scope="module")
def demo() -> tuple[LoadedSite, Scene, Encoding]:
    loaded = load_site(None, None, SiteConfig())
    prior = style_scene(loaded, "picturesque", 0, repaired=True)
    return loaded, prior, Encoding.of(prior, RepairField.from_masks(loaded.masks))


def _feasible(scene: Scene, field: RepairField) -> bool:
    r = 0.5 * (scene.z[:, 0] + scene.z[:, 1])
    new, old = ~scene.existing, scene.existing
    bad = violations(scene.xy_m[new], r[new], scene.cls[new], field,
                     standing=Standing(scene.xy_m[old], r[old], scene.cls[old]))  # fmt: skip
    return bool((bad == "").all())


def test_theta0_is_the_prior_and_every_candidate_is_feasible(demo) -> None:
    loaded, prior, enc = demo
    field = RepairField.from_masks(loaded.masks)
    assert enc.groups == len(np.unique(prior.cls))
    assert enc.dimension == 8 * (enc.groups + len(prior))
    t0 = enc.theta0()
    assert np.allclose(enc.log_size_units(t0), 0.0, atol=1e-12)
    d = enc.decode(t0)
    same = d.species == prior.species
    # the prior's own species wins at its own mean for most (35 of 40 measured): the prior π_j·N
    # of a broad, frequent species of the class can beat a rare one's at its own mean
    assert same.mean() >= 0.8
    assert np.allclose(d.scale[same], prior.scale[same])
    assert regularizer(enc, t0) == 0.0
    # candidates far outside the box, on every size coordinate and the shared blocks: the sizes
    # stay in the box, so the repair's rules hold and the chosen species carries them
    rng = np.random.default_rng(0)
    lib = prior.static.library
    for spread in (0.5, 3.0, 10.0):
        theta = t0 + rng.normal(0, spread, t0.shape)
        units = enc.log_size_units(theta)
        assert ((units >= enc.size_lower - 1e-12) & (units <= enc.size_upper + 1e-12)).all()
        decoded = enc.decode(theta)
        scene = enc.scene(decoded)
        assert _feasible(scene, field)
        assert ((decoded.scale >= MIN_SCALE - 1e-9) & (decoded.scale <= MAX_SCALE + 1e-9)).all()
        assert (lib.class_index[decoded.species] == prior.cls).all()
        # the radius follows θ whatever the species
        radius = 0.5 * (scene.z[:, 0] + scene.z[:, 1])
        assert np.allclose(radius, enc.radius0_m * np.exp(LOG_UNIT * units[:, 0]))


def test_a_shared_block_moves_every_instance_of_its_class(demo) -> None:
    enc = demo[2]
    t0 = enc.theta0().reshape(-1, 8)
    c = int(np.argmax(np.bincount(enc.group)))  # the most frequent class
    t = t0.copy()
    t[c, 0] -= 0.5  # every crown of the class 0.5 units (×0.88) smaller, where its box allows
    units = enc.log_size_units(t.ravel())[:, 0]
    member = enc.group == c
    assert np.all(units[~member] == 0.0)
    assert np.all(units[member & (enc.size_lower[:, 0] < 0.0)] < 0.0)
    assert np.all(units[member] >= enc.size_lower[member, 0])
    inside = member & (enc.size_lower[:, 0] < -1.0)  # far from the bound: the identity
    assert inside.any() and np.allclose(units[inside], -0.5)
    # far beyond the box every instance rests at its bound, and the regulariser keeps growing
    near = regularizer(enc, t.ravel())
    t[c, 0] -= 20.0
    units = enc.log_size_units(t.ravel())[:, 0]
    assert np.array_equal(units[member], enc.size_lower[member, 0])
    assert regularizer(enc, t.ravel()) > near


def test_standing_trees_are_not_refined_and_bound_the_new_ones() -> None:
    loaded = load_site(OSM_DIR / "london_moorgate.osm.pbf", "way/23105395", SiteConfig())
    prior = style_scene(loaded, "woodland", 0, repaired=True)
    assert prior.existing.sum() == len(loaded.kept) > 0
    field = RepairField.from_masks(loaded.masks)
    enc = Encoding.of(prior, field)
    assert len(enc.index) == int((~prior.existing).sum())
    t = enc.theta0().reshape(-1, 8)
    t[enc.groups :, 0] = enc.size_upper[:, 0]  # every new crown at its largest
    scene = enc.scene(enc.decode(t.ravel()))
    assert np.array_equal(scene.species[prior.existing], prior.species[prior.existing])
    assert np.array_equal(scene.scale[prior.existing], prior.scale[prior.existing])
    assert _feasible(scene, field)


_OBJECTIVE = {
    "name": "toy",
    "summary": "s",
    "terms": {
        "svf": {"mode": "target", "target": 0.0, "scale": 1.0, "weight": 0.0, "rationale": "r"},
        "skyline": {
            "metric": "fit",
            "mode": "target",
            "target": 0.0,
            "scale": 1.0,
            "weight": 0.0,
            "rationale": "r",
        },
        "path_shade": {"mode": "target", "target": 0.0, "scale": 1.0, "weight": 0.0, "rationale": "r"},
        "acoustic": {"mode": "target", "target": 0.0, "scale": 1.0, "weight": 0.0, "rationale": "r"},
        "biomass": {"mode": "target", "target": 1.3, "scale": 0.1, "weight": 1.0, "rationale": "r"},
    },
    "regularizer": {"weight": 0.0, "rationale": "r"},
}


def _toy_evaluate(enc: Encoding, nan_every: int = 0):
    """'biomass' = the mean radius factor over the prior: a metric with a known optimum."""
    calls = {"n": 0}

    def evaluate(decoded):
        out = []
        for d in decoded:
            calls["n"] += 1
            lib = enc.prior.static.library
            r = d.scale[:, 0] * 0.5 * (lib.mu[d.species, 0] + lib.mu[d.species, 1])
            value = float(np.mean(r / enc.radius0_m))
            out.append({"biomass_t_per_ha": np.nan if nan_every and calls["n"] % nan_every == 0 else value})
        return out

    return evaluate


def test_cmaes_moves_toward_the_target_deterministically_and_never_sees_nan(demo, tmp_path: Path) -> None:
    enc = demo[2]
    objective = parse_objective(_OBJECTIVE, "toy")
    config = RefineConfig(generations=12, seed=3)
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        runs = []
        for _ in range(2):
            search = start(enc, objective, {"biomass_t_per_ha": 1.0}, config)
            assert search.es.popsize == max(4, int(4 + 3 * np.log(enc.dimension)))
            rows = [step(search, enc, objective, _toy_evaluate(enc, nan_every=7), config) for _ in range(12)]
            runs.append((search, rows))
    finally:
        os.chdir(cwd)
    assert list(tmp_path.iterdir()) == []  # no outcmaes/ or other pycma files
    (a, rows_a), (b, rows_b) = runs
    assert np.array_equal(a.best.theta, b.best.theta) and [r["best_cost"] for r in rows_a] == [
        r["best_cost"] for r in rows_b
    ]
    prior_cost = objective.cost({"biomass_t_per_ha": 1.0})
    assert rows_a[-1]["best_cost"] < 0.5 * prior_cost  # (1.0 − 1.3)²/0.01 = 9 at the prior
    costs = [r["best_cost"] for r in rows_a]
    assert all(x >= y for x, y in itertools.pairwise(costs))  # best so far never worsens
    assert np.isfinite(a.es.fit.fit).all()  # NaN candidates were told a finite cost


def test_refine_config_is_checked() -> None:
    with pytest.raises(ValueError, match="generations"):
        RefineConfig(generations=0)
    with pytest.raises(ValueError, match="sigma0"):
        RefineConfig(sigma0=0.0)
