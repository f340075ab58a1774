"""The Scene, biomass and instances from existing trees / inventories."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.errors import InputError
from greenscapes.layout.existing import instances_from_trees, read_inventory
from greenscapes.layout.viewpoints import choose_viewpoints
from greenscapes.pipeline import LoadedSite, load_site
from greenscapes.plants.species import PLANT_CLASSES, load_library
from greenscapes.scene import HEIGHT_EXPONENT, MAX_SCALE, MIN_SCALE, StaticScene, build_scene, height_scale
from greenscapes.sim.biomass import biomass_kg
from tests.paths import HELSINKI, SHARED_DATA


@pytest.fixture(scope="module")
def demo() -> LoadedSite:
    return load_site(None, None, SiteConfig())


@pytest.fixture(scope="module")
def static(demo: LoadedSite) -> StaticScene:
    return StaticScene(demo.site, demo.masks, choose_viewpoints(demo.site, demo.masks), load_library())


def _instances(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    cls = rng.integers(0, 3, n)
    radius = np.array([6.0, 4.0, 1.5])[cls] * rng.uniform(0.5, 1.5, n)
    return rng.uniform(-50, 50, (n, 2)), radius, cls


def test_build_scene_draws_species_within_class_and_scales_to_the_detected_size(static: StaticScene) -> None:
    xy, radius, cls = _instances(300)
    scene = build_scene(xy, radius, cls, static, seed=1)
    lib = static.library
    assert np.array_equal(lib.class_index[scene.species], cls)
    mean_r = 0.5 * (lib.mu[scene.species, 0] + lib.mu[scene.species, 1])
    expected = np.clip(radius / mean_r, MIN_SCALE, MAX_SCALE)
    assert np.allclose(scene.scale[:, 0], expected)
    assert np.allclose(scene.scale[:, 1], np.clip(expected**HEIGHT_EXPONENT, MIN_SCALE, MAX_SCALE))
    narrow = expected < 0.9  # a crown drawn narrower than its species' keeps more of its height
    assert narrow.any() and np.all(scene.scale[narrow, 1] > scene.scale[narrow, 0])
    z = scene.z
    assert np.allclose(z[:, 0], lib.mu[scene.species, 0] * expected)
    assert np.allclose(z[:, 2], lib.mu[scene.species, 2] * scene.scale[:, 1])
    assert np.allclose(z[:, 3:], lib.mu[scene.species, 3:])
    again = build_scene(xy, radius, cls, static, seed=1)
    assert np.array_equal(again.species, scene.species)
    assert not np.array_equal(build_scene(xy, radius, cls, static, seed=2).species, scene.species)


def test_the_height_exponent_is_the_within_species_fit_of_the_measured_trees() -> None:
    """β of height ∝ crown diameter^β within a species, refitted from the USDA Urban Tree Database:
    the slope of ln(height) on ln(mean crown diameter) after removing each species' means (species
    with ≥ 30 trees measured)."""
    import pandas as pd

    table = SHARED_DATA / "allometry" / "usda-urban-tree-database" / "TS3_Raw_tree_data.csv.gz"
    trees = pd.read_csv(table, encoding="latin-1", usecols=["ScientificName", "TreeHt (m)", "AvgCdia (m)"])
    trees = trees[(trees["TreeHt (m)"] > 0) & (trees["AvgCdia (m)"] > 0)]
    trees = trees.groupby("ScientificName").filter(lambda g: len(g) >= 30)
    by = trees.groupby("ScientificName")
    lh, lw = np.log(trees["TreeHt (m)"]), np.log(trees["AvgCdia (m)"])
    dh, dw = (
        lh - lh.groupby(trees["ScientificName"]).transform("mean"),
        lw - lw.groupby(trees["ScientificName"]).transform("mean"),
    )
    assert len(trees) > 14_000 and by.ngroups > 150
    assert float((dh * dw).sum() / (dw * dw).sum()) == pytest.approx(HEIGHT_EXPONENT, abs=0.005)
    assert np.array_equal(height_scale(np.array([1.0, 0.0, 9.0])), [1.0, MIN_SCALE, MAX_SCALE])


def test_species_frequencies_follow_the_prior(static: StaticScene) -> None:
    n = 20_000
    scene = build_scene(np.zeros((n, 2)), np.full(n, 6.0), np.zeros(n, dtype=int), static, seed=0)
    large = static.library.of_class("large_tree")
    freq = np.bincount(scene.species, minlength=len(static.library))[large] / n
    assert np.allclose(freq, static.library.weight[large], atol=0.01)


def test_derived_scenes_share_the_static_part(static: StaticScene) -> None:
    scene = build_scene(*_instances(20), static, seed=0)
    scaled = scene.with_scales(np.full((20, 2), 1.2))
    assert scaled.static is scene.static and scaled.xy_m is scene.xy_m
    assert np.all(scaled.scale == 1.2) and not np.all(scene.scale == 1.2)
    assert np.all(scene.with_scales(np.full((20, 2), 9.0)).scale == MAX_SCALE)


def test_substitution_takes_the_new_species_mean_and_keeps_the_given_scales(static: StaticScene) -> None:
    """z₀ becomes μ_j of the new species (scales applied once), scales are kept as given, and a
    species of another class is refused."""
    lib = static.library
    scene = build_scene(*_instances(30, seed=5), static, seed=0)
    other = np.array([next(j for j in lib.of_class(PLANT_CLASSES[c]) if j != s)
                      for c, s in zip(scene.cls, scene.species, strict=True)])  # fmt: skip
    scale = np.full((30, 2), 1.7)  # beyond MAX_SCALE: the caller's bound, not clipped here
    swapped = scene.substituted(other, scale)
    assert swapped.static is scene.static and np.array_equal(swapped.species, other)
    assert np.array_equal(swapped.z0, lib.mu[other]) and np.array_equal(swapped.scale, scale)
    assert np.allclose(swapped.z[:, 0], lib.mu[other, 0] * 1.7)
    assert np.array_equal(swapped.existing, scene.existing)
    wrong = scene.species.copy()
    wrong[0] = lib.of_class(PLANT_CLASSES[(scene.cls[0] + 1) % 3])[0]
    with pytest.raises(ValueError, match="class"):
        scene.substituted(wrong, scene.scale)
    with pytest.raises(ValueError, match="finite"):
        scene.substituted(scene.species, np.zeros((30, 2)))


def test_biomass_by_hand(static: StaticScene) -> None:
    lib = static.library
    j = lib.index("Tilia cordata")
    sp = lib.species[j]
    scene = build_scene(np.zeros((1, 2)), np.array([0.5 * (sp.z_mean[0] + sp.z_mean[1])]),
                        np.array([lib.class_index[j]]), static, seed=0, species=np.array([j]))  # fmt: skip
    a, b, c, _, k_bio, _ = sp.z_mean
    expected = k_bio * 4 / 3 * np.pi * a * b * c * (1 - sp.crown_base_ratio) / 2
    assert biomass_kg(scene)[0] == pytest.approx(expected)
    # B ∝ a·b·c: horizontal scale 1.5 with vertical 1.2 multiplies it by 1.5²·1.2
    assert biomass_kg(scene.with_scales(np.array([[1.5, 1.2]])))[0] == pytest.approx(2.7 * expected)


def test_existing_osm_trees_become_instances() -> None:
    loaded = load_site(HELSINKI, "relation/6627217", SiteConfig())
    trees = list(loaded.site.trees)
    inst = instances_from_trees(trees, load_library(), "osm")
    assert len(inst.xy_m) == len(trees) > 20
    tagged = [i for i, t in enumerate(trees) if t.species or t.genus]
    assert tagged and np.mean(inst.species[tagged] >= 0) > 0.5
    assert np.all(inst.radius_m > 0) and set(inst.cls) <= {0, 1, 2}


def test_inventory_csv_and_geojson(demo: LoadedSite, tmp_path: Path) -> None:
    csv_path = tmp_path / "trees.csv"
    csv_path.write_text("lon,lat,species,height,crown_diameter\n24.9395,60.1655,Tilia cordata,15,9\n"
                        "24.9400,60.1657,Quercus fantastica,5,\n")  # fmt: skip
    trees = read_inventory(csv_path, demo.site)
    inst = instances_from_trees(trees, load_library(), "csv")
    lib = load_library()
    assert lib.species[inst.species[0]].name == "Tilia cordata" and inst.radius_m[0] == pytest.approx(4.5)
    assert inst.species[1] >= 0 and lib.species[inst.species[1]].name.startswith("Quercus")  # genus fallback
    gj = tmp_path / "trees.geojson"
    gj.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"genus": "Acer", "height_m": 3},
         "geometry": {"type": "Point", "coordinates": [24.9395, 60.1655]}}]}))  # fmt: skip
    inst = instances_from_trees(read_inventory(gj, demo.site), lib, "geojson")
    assert PLANT_CLASSES[int(inst.cls[0])] in ("large_tree", "small_tree")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n1,2\n")
    with pytest.raises(InputError, match="lon and lat"):
        read_inventory(bad, demo.site)
    with pytest.raises(InputError, match="no such file"):
        read_inventory(tmp_path / "nope.csv", demo.site)


def test_layout_geojson_round_trip(static: StaticScene, tmp_path: Path) -> None:
    """A scene written as layout.geojson reads back with the same species, positions, sizes and
    standing-tree flags."""
    from greenscapes.export.geojson import layout_features, write_feature_collection
    from greenscapes.layout.from_layout import layout_scene, read_layout_file

    xy, radius, cls = _instances(40, seed=3)
    scene = build_scene(xy, radius, cls, static, seed=4, existing=np.arange(40) % 7 == 0)
    path = tmp_path / "layout.geojson"
    write_feature_collection(path, layout_features(scene))
    back = layout_scene(read_layout_file(path), static)
    assert np.array_equal(back.existing, scene.existing) and back.existing.sum() == 6
    assert np.array_equal(back.species, scene.species)
    assert np.allclose(back.xy_m, scene.xy_m, atol=0.02)
    assert np.allclose(back.z[:, :3], scene.z[:, :3], atol=2e-3)
