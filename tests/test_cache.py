"""The on-disk cache of site set-ups: keys, entries, and the cached results equal to computed ones."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from greenscapes import cache
from greenscapes.layout import extract
from greenscapes.sim import acoustics, sun
from greenscapes.sim.acoustic_grid import AcousticConfig, Crowns, VoxelGrid, free_path_m, mean_chord_m
from greenscapes.sim.acoustics import AcousticModel


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("GREENSCAPES_CACHE_DIR", str(root))
    return root


def _entries(root: Path, kind: str) -> list[Path]:
    return sorted((root / kind).glob("*.npz"))


def test_key_depends_on_every_part_and_only_on_them(tmp_path: Path) -> None:
    source = tmp_path / "code.py"
    source.write_text("x = 1\n")

    def key(value: object = 1, array: np.ndarray | None = None) -> str:
        a = np.arange(4.0) if array is None else array
        return cache.Key("kind").value("v", value).array("a", a).sources(source).hexdigest()

    first = key()
    assert key() == first
    assert key(value=2) != first
    assert key(array=np.array([0.0, 1.0, 2.0, np.nextafter(3.0, 4.0)])) != first  # one ulp
    assert key(array=np.arange(4, dtype=np.float32)) != first  # dtype counts
    assert key(array=np.arange(4.0).reshape(2, 2)) != first  # shape counts
    source.write_text("x = 2\n")
    assert key() != first  # the code counts
    assert cache.Key("other").hexdigest() != cache.Key("kind").hexdigest()


def test_numeric_environment_follows_the_blas_thread_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    default = cache.numeric_environment()
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    assert cache.numeric_environment() != default
    assert set(default["versions"]) == {"numpy", "scipy"}


def test_entries_round_trip_and_unreadable_ones_read_as_missing(cache_dir: Path) -> None:
    path = cache.entry_path(cache.Key("kind").value("v", 1))
    assert path.parent == cache_dir / "kind"
    assert cache.load_arrays(path) is None
    arrays = {"a": np.arange(5.0), "b": np.array(True), "c": np.zeros((2, 0), np.int8)}
    cache.save_arrays(path, arrays)
    back = cache.load_arrays(path)
    assert back is not None and set(back) == set(arrays)
    for name, a in arrays.items():
        assert back[name].dtype == a.dtype and np.array_equal(back[name], a)
    assert not list(path.parent.glob("*.tmp"))
    path.write_bytes(path.read_bytes()[:50])  # truncated
    assert cache.load_arrays(path) is None


def test_a_kind_keeps_its_most_recently_used_entries(
    cache_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cache, "MAX_ENTRIES", 3)
    paths = [cache.entry_path(cache.Key("kind").value("v", i)) for i in range(5)]
    for i, path in enumerate(paths[:3]):
        cache.save_arrays(path, {"a": np.array(i)})
        os.utime(path, (1000.0 + i, 1000.0 + i))
    assert cache.load_arrays(paths[0]) is not None  # used now: the newest
    cache.save_arrays(paths[3], {"a": np.array(3)})
    assert [p.exists() for p in paths[:4]] == [True, False, True, True]
    cache.save_arrays(cache.entry_path(cache.Key("other").value("v", 0)), {"a": np.array(0)})
    assert len(_entries(cache_dir, "kind")) == 3  # kinds are pruned apart


def test_an_unwritable_cache_leaves_the_result_alone(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    cache.save_arrays(blocker / "kind" / "x.npz", {"a": np.zeros(1)})  # no exception
    assert blocker.read_text() == "not a folder"


def _strip(cached: bool, config: AcousticConfig | None = None) -> AcousticModel:
    grid = VoxelGrid((0.0, 0.0), (8, 40, 60), 2.0)  # 19 200 voxels: a two-level hierarchy
    building = np.zeros(grid.shape, bool)
    building[:3, 5:9, 20:24] = True
    receivers = np.array([[80.0, y, 2.0] for y in (30.0, 40.0)] + [[30.0, 30.0, 2.0]])
    return AcousticModel.from_grid(
        grid, building, np.array([10.0, 40.0, 0.5]), receivers, config or AcousticConfig(), cache=cached
    )


def _belt() -> Crowns:
    chord = mean_chord_m(np.array([6.0]), np.array([6.0]), np.array([7.0]))
    return Crowns(np.array([[60.0, 40.0, 6.0]]), np.array([[5.0, 30.0, 5.0]]),
                  free_path_m(np.array([0.5]), chord), np.array([0.997]), np.array([0.78]),
                  np.array([[0.0, 0.04, 0.999]]))  # fmt: skip


def _same_model(a: AcousticModel, b: AcousticModel) -> None:
    np.testing.assert_array_equal(a.free, b.free)
    ra, rb = a.evaluate_crowns(_belt()), b.evaluate_crowns(_belt())
    np.testing.assert_array_equal(ra.attenuation_db, rb.attenuation_db)
    assert ra.iterations == rb.iterations and ra.acoustic_db == rb.acoustic_db
    np.testing.assert_array_equal(ra.ear_with, rb.ear_with)


def test_a_cached_acoustic_set_up_is_bit_identical(cache_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    computed = _strip(cached=False)
    assert not (cache_dir / "acoustic_setup").exists()
    stored = _strip(cached=True)
    assert len(_entries(cache_dir, "acoustic_setup")) == 1
    _same_model(computed, stored)

    def no_amg(*args: object) -> None:
        raise AssertionError("the hierarchy was built although it was cached")

    monkeypatch.setattr(acoustics, "_smoothed_aggregation", no_amg)
    read = _strip(cached=True)
    _same_model(computed, read)
    assert read._vcycle is not None and computed._vcycle is not None
    assert len(read._vcycle._levels) == len(computed._vcycle._levels) >= 1


def test_the_acoustic_key_follows_the_inputs(cache_dir: Path) -> None:
    _strip(cached=True)
    _strip(cached=True, config=dataclasses.replace(AcousticConfig(), air_free_path_m=20.0))
    assert len(_entries(cache_dir, "acoustic_setup")) == 2
    _strip(cached=True)
    assert len(_entries(cache_dir, "acoustic_setup")) == 2


def test_a_broken_acoustic_entry_is_computed_again(cache_dir: Path) -> None:
    computed = _strip(cached=False)
    _strip(cached=True)
    (entry,) = _entries(cache_dir, "acoustic_setup")
    arrays = cache.load_arrays(entry)
    assert arrays is not None
    cache.save_arrays(entry, {k: v for k, v in arrays.items() if k != "P0_data"})  # incomplete
    _same_model(computed, _strip(cached=True))
    repaired = cache.load_arrays(entry)
    assert repaired is not None and "P0_data" in repaired
    entry.write_bytes(b"garbage")
    _same_model(computed, _strip(cached=True))


def test_a_cached_sun_path_equals_the_computed_one(cache_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    config = sun.SunConfig(hours_solar=(1.0, 9.0, 12.5, 23.0))  # 1 h and 23 h are dropped in Helsinki
    computed = sun.sun_path(24.94, 60.17, config, cache=False)
    first = sun.sun_path(24.94, 60.17, config)
    monkeypatch.setattr(sun, "_compute", lambda *a: pytest.fail("computed although cached"))
    second = sun.sun_path(24.94, 60.17, config)
    for path in (first, second):
        assert path.date == computed.date and path.dropped_hours == computed.dropped_hours == (1.0, 23.0)
        assert path.convergence_deg == computed.convergence_deg
        for name in ("hours", "elevation_deg", "azimuth_deg", "vectors"):
            a, b = getattr(path, name), getattr(computed, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert len(_entries(cache_dir, "sun_path")) == 1
    monkeypatch.undo()
    monkeypatch.setenv("GREENSCAPES_CACHE_DIR", str(cache_dir))
    sun.sun_path(24.94, 60.18, config)  # another position, another entry
    assert len(_entries(cache_dir, "sun_path")) == 2


def test_a_cached_palette_lut_equals_the_computed_one(cache_dir: Path) -> None:
    _, colours = extract.palette_array()
    computed = extract._compute_palette_lut(colours, 20.0)
    extract._palette_lut.cache_clear()
    try:
        first = extract._palette_lut(20.0)
        extract._palette_lut.cache_clear()
        (entry,) = _entries(cache_dir, "palette_lut")
        second = extract._palette_lut(20.0)
        entry.write_bytes(b"garbage")
        extract._palette_lut.cache_clear()
        third = extract._palette_lut(20.0)
    finally:
        extract._palette_lut.cache_clear()
    for lut in (first, second, third):
        assert lut.dtype == np.int8 and np.array_equal(lut, computed)
