"""The species library: table invariants, reproducibility from the USDA data, meshes, commands."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from greenscapes.cli import main
from greenscapes.errors import InputError
from greenscapes.plants.acoustic_descriptors import cached_descriptors
from greenscapes.plants.meshes import crown_volume_m3, tree_mesh
from greenscapes.plants.species import (
    ACOUSTIC_FIELDS,
    DEFAULT_TABLE,
    PLANT_CLASSES,
    Z_FIELDS,
    load_library,
)
from tests.paths import REPO, SHARED_DATA

USDA = SHARED_DATA / "allometry" / "usda-urban-tree-database"


def test_library_size_and_classes() -> None:
    lib = load_library()
    counts = {c: len(lib.of_class(c)) for c in PLANT_CLASSES}
    assert counts["large_tree"] >= 12 and counts["small_tree"] >= 8 and counts["shrub"] >= 6
    for name in ("Acer platanoides", "Tilia cordata", "Platanus × acerifolia", "Gleditsia triacanthos",
                 "Malus", "Crataegus × lavallei", "Cornus florida", "Buxus sempervirens"):  # fmt: skip
        lib.index(name)


def test_table_values_are_physical() -> None:
    lib = load_library()
    assert np.all(lib.mu > 0) and np.all(lib.sigma > 0)
    assert np.all(lib.mu[:, 3] < 1) and np.all(lib.mu[:, 5] <= 1)  # k_shade, k_ac are fractions
    for cls in PLANT_CLASSES:
        assert lib.weight[lib.of_class(cls)].sum() == pytest.approx(1.0, abs=1e-3)
    heights = {c: lib.mu[lib.of_class(c), 2] for c in PLANT_CLASSES}
    assert heights["large_tree"].min() >= 14 > heights["small_tree"].max() > heights["shrub"].max()
    for s in lib.species:
        assert s.source and 0 < s.transmissivity < 1 and 0 <= s.crown_base_ratio < 0.9


def test_lookup_by_common_name_and_helpful_error() -> None:
    lib = load_library()
    assert lib.species[lib.index("london plane")].name == "Platanus × acerifolia"
    assert lib.index("Platanus x acerifolia") == lib.index("Platanus_x_acerifolia")
    with pytest.raises(InputError, match="did you mean Tilia cordata"):
        lib.index("Tilia cordat")


def test_table_regenerates_from_the_usda_data() -> None:
    """Every column but k_ac (which needs the ray tracer) comes back from the script's code."""
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        import build_species_table as build
    finally:
        sys.path.pop(0)
    rows = build.read_ts3(USDA)
    fresh = {r["name"]: r for r in build.tree_rows(rows) + build.shrub_rows(rows)}
    with DEFAULT_TABLE.open(encoding="utf-8") as fh:
        packaged = list(csv.DictReader(fh))
    assert set(fresh) == {r["name"] for r in packaged}
    for row in packaged:
        new = fresh[row["name"]]
        for key in ("a_m", "b_m", "c_m", "k_shade", "k_bio_kg_m3", "lad_m2_m3", "transmissivity", "c_std_m"):
            assert float(row[key]) == pytest.approx(float(new[key]), rel=1e-3), (row["name"], key)
        assert row["crown_shape"] == new["crown_shape"] and row["cls"] == new["cls"]


def test_k_bio_reproduces_jenkins_biomass_for_a_measured_tree() -> None:
    """Hand check for one species: Jenkins biomass of the median mature DBH over its canopy volume."""
    lib = load_library()
    sp = lib.species[lib.index("Acer platanoides")]
    dbh_cm = sp.trunk_diameter_m * 100.0
    biomass = np.exp(-2.0127 + 2.4342 * np.log(dbh_cm))  # hard maple/oak/hickory/beech
    a, b, c = sp.z_mean[:3]
    volume = 4.0 / 3.0 * np.pi * a * b * c * (1 - sp.crown_base_ratio) / 2.0
    assert biomass / volume == pytest.approx(sp.z_mean[4], rel=0.35)  # medians of ratios vs ratio of medians


@pytest.mark.parametrize("name", [s.name for s in load_library().species])
def test_every_species_mesh_matches_its_z(name: str) -> None:
    lib = load_library()
    sp = lib.species[lib.index(name)]
    mesh = tree_mesh(sp.form(), seed=0)
    a, b, c = sp.z_mean[:3]
    lo, hi = mesh.bounds
    assert (hi[0] - lo[0]) / 2 == pytest.approx(a, rel=0.05)
    assert (hi[1] - lo[1]) / 2 == pytest.approx(b, rel=0.05)
    assert hi[2] == pytest.approx(c, rel=0.05)
    assert 1000 <= len(mesh.faces) <= 4000
    assert crown_volume_m3(sp.form()) > 0


def test_k_ac_is_the_mesh_interaction_fraction(tmp_path: Path) -> None:
    """k_ac, s_rand, d_n and μ of one species are the seed means of its mesh descriptors."""
    lib = load_library()
    j = lib.index("Tilia cordata")
    sp = lib.species[j]
    desc = [cached_descriptors(tree_mesh(sp.form(), seed), cache_dir=tmp_path) for seed in (0, 1, 2)]
    assert np.mean([d.hit_fraction for d in desc]) == pytest.approx(sp.z_mean[5], rel=1e-3)
    assert np.mean([d.s_rand for d in desc]) == pytest.approx(sp.s_rand, rel=1e-3)
    assert np.mean([d.d_n for d in desc]) == pytest.approx(sp.d_n, rel=1e-3)
    mu = np.mean([d.mu for d in desc], axis=0)
    np.testing.assert_allclose(sp.mu, mu / np.linalg.norm(mu), atol=1e-3)
    np.testing.assert_array_equal(lib.acoustic[j], [sp.s_rand, sp.d_n, *sp.mu])


def test_acoustic_descriptor_columns_are_physical() -> None:
    lib = load_library()
    assert lib.acoustic.shape == (len(lib), len(ACOUSTIC_FIELDS))
    assert np.all((lib.acoustic[:, :2] >= 0) & (lib.acoustic[:, :2] <= 1))  # s_rand, d_n
    np.testing.assert_allclose(np.linalg.norm(lib.acoustic[:, 2:], axis=1), 1.0, atol=2e-3)
    assert not lib.acoustic.flags.writeable


def test_species_command_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["species", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data) == len(load_library())
    for item in data:
        assert {"name", "class", "z_mean", "z_std", "crown_shape", "source"} <= set(item)
        assert item["class"] in PLANT_CLASSES and len(item["z_mean"]) == len(Z_FIELDS)
    assert main(["species"]) == 0
    assert "Tilia cordata" in capsys.readouterr().out


def test_species_show_writes_everything(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GREENSCAPES_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "show"
    assert main(["species", "show", "Tilia cordata", "--out", str(out), "-q"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {
        "Tilia_cordata.glb",
        "Tilia_cordata.png",
        "kernels_pca.png",
        "descriptors.json",
        "manifest.json",
    } <= names
    desc = json.loads((out / "descriptors.json").read_text())
    assert {"s_rand", "d_n", "mu", "rays", "directions"} <= set(desc)
    assert desc["rays"] == 20_000 and desc["directions"] == 16
    loaded = trimesh.load(out / "Tilia_cordata.glb", force="mesh")
    assert len(loaded.faces) == desc["triangles"]


def test_species_show_unknown_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["species", "show", "Quercus imaginaria", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Quercus imaginaria" in err and not (tmp_path / "x").exists()
