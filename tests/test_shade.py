"""Path shade: shadow geometry of one crown, monotonicity, the fast propagation against the per-voxel
reference, building shadow lengths, the gain calibration, empty scenes and determinism."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError
from greenscapes.geo import Grid, LocalFrame
from greenscapes.plants.species import load_library
from greenscapes.scene import Scene, StaticScene
from greenscapes.sim.shade import ShadeConfig, ShadeModel, building_shadow_raster, shade_under_crown
from greenscapes.sim.shadow_propagation import layer_kernels, propagate, propagate_reference, voxelize_crowns
from greenscapes.sim.sun import SunPath, sun_vectors
from greenscapes.site.raster import rasterize_site
from greenscapes.site.site import Region, Site

LIB = load_library()
#: A library species used for synthetic crowns (its crown-base ratio ρ sets the crown base).
SPECIES = LIB.index("Tilia cordata")
RHO = LIB.species[SPECIES].crown_base_ratio


def _sun(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    return sun_vectors(np.array([elevation_deg]), np.array([azimuth_deg]), 0.0)


def _sun_path(*suns: tuple[float, float]) -> SunPath:
    e, a = (np.array(x, dtype=float) for x in zip(*suns, strict=True))
    return SunPath(
        date=__import__("datetime").date(2025, 6, 21),
        hours=np.arange(len(e)) + 9.0,
        elevation_deg=e,
        azimuth_deg=a,
        vectors=sun_vectors(e, a, 0.0),
        convergence_deg=0.0,
    )


def _site(
    buildings: tuple[tuple[shapely.Geometry, float], ...] = (),
    paths: tuple[shapely.Geometry, ...] = (shapely.box(-30, -1, 30, 1),),
) -> Site:
    lot = shapely.box(-30, -30, 30, 30)
    regions = tuple(
        Region(f"way/{i}", "building", None, fp, fp, height_m=h) for i, (fp, h) in enumerate(buildings)
    )
    regions += tuple(Region(f"way/{100 + i}", "path", None, fp, fp) for i, fp in enumerate(paths))
    return Site(
        source=Path("synthetic"),
        lot_id="way/1",
        lot_name=None,
        lot_tags={},
        frame=LocalFrame.for_lonlat(24.94, 60.17),
        lot=lot,
        bounds_m=(-60.0, -60.0, 60.0, 60.0),
        regions=regions,
        trees=(),
        warnings={},
    )


def _scene(site: Site, xy: list[tuple[float, float]], z: list[tuple[float, ...]]) -> Scene:
    masks = rasterize_site(site, SiteConfig(resolution_m=0.5))
    n = len(xy)
    return Scene(
        xy_m=np.array(xy, dtype=float).reshape(-1, 2),
        cls=np.zeros(n, dtype=np.int64),
        species=np.full(n, SPECIES, dtype=np.int64),
        z0=np.array(z, dtype=float).reshape(-1, 6),
        scale=np.ones((n, 2)),
        static=StaticScene(site, masks, None, LIB),  # type: ignore[arg-type]  # viewpoints unused
    )


def _ground_shadow(
    centre: tuple[float, float, float],
    axes: tuple[float, float, float],
    k: float,
    sun: np.ndarray,
    grid: Grid,
) -> tuple[np.ndarray, float]:
    """(ny, nx) ground shadow s of one crown and the total κ·Σ a_v·b^(−q·v/s_z) it must hold."""
    n_layers = math.ceil(centre[2] + axes[2])
    a, bbox = voxelize_crowns(
        np.array([centre]), np.array([axes]), np.array([-math.log1p(-k)]), grid, n_layers, 2
    )
    config = ShadeConfig()
    weights, offsets = layer_kernels(sun, n_layers, grid.resolution_m, config.attenuation_b, config.gain)
    q = np.arange(n_layers)
    total = float(np.sum(a.sum(axis=(1, 2), dtype=np.float64) * (2 * q + 1) ** 2 * weights[0]))
    return propagate(a, weights, offsets, bbox=bbox)[0], total


@pytest.mark.parametrize("elevation_deg", [30.0, 45.0, 60.0, 70.0])
@pytest.mark.parametrize(
    ("centre", "axes"),
    [
        ((0.3, 0.2, 4.5), (2.0, 2.0, 1.5)),
        ((-1.0, 2.0, 8.0), (4.0, 3.0, 0.5)),
        ((0.3, 0.2, 8.0), (4.0, 4.0, 4.0)),
        ((-1.0, 2.0, 12.0), (3.0, 5.0, 5.0)),
    ],
)
def test_single_crown_shadow_centroid(elevation_deg: float, centre: tuple, axes: tuple) -> None:
    """The mass centroid of s at ground level lies h·cot(e) from the crown along the anti-solar
    azimuth, within one voxel, h the crown centre height, for shallow and deep crowns and suns from
    every quarter; the whole shadow lies on the grid (its total is κ·Σ a_v·b^(−q·v/s_z))."""
    grid = Grid.covering((-70, -70, 70, 70), 1.0)
    rows, cols = np.indices(grid.shape)
    xy = grid.pixel_to_world_xy(np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5]))
    for azimuth_deg in (0.0, 45.0, 100.0, 135.0, 180.0, 225.0, 250.0, 315.0):
        s, total = _ground_shadow(centre, axes, 0.2, _sun(elevation_deg, azimuth_deg), grid)
        assert s.sum() == pytest.approx(total, rel=1e-9)
        centroid = (s.ravel()[:, None] * xy).sum(axis=0) / s.sum()
        az = math.radians(azimuth_deg)
        expected = np.array(centre[:2]) - centre[2] / math.tan(math.radians(elevation_deg)) * np.array(
            [math.sin(az), math.cos(az)]
        )
        assert np.linalg.norm(centroid - expected) < 1.0, azimuth_deg


def test_single_voxel_pyramid_is_exact() -> None:
    """One voxel at layer 6, sun from the south-west: the ground shadow is a 13 × 13 square of value
    a·κ·b^(−6/s_z)/13², shifted to the north-east (rows shrink northward) by rint(6.5·(s_y, −s_x)/s_z)."""
    a = np.zeros((7, 40, 40), dtype=np.float32)
    a[6, 20, 20] = 0.25
    sun = _sun(50.0, 225.0)
    weights, offsets = layer_kernels(sun, 7, 1.0, 2.0, 1.5)
    s = propagate(a, weights, offsets)[0]
    dr, dc = offsets[0, 6]
    assert dr == round(-6.5 * math.cos(math.radians(45)) / math.tan(math.radians(50))) < 0 and dc == -dr
    expected = np.zeros((40, 40))
    expected[20 + dr - 6 : 20 + dr + 7, 20 + dc - 6 : 20 + dc + 7] = (
        0.25 * 1.5 * 2.0 ** (-6 / sun[0, 2]) / 169
    )
    np.testing.assert_allclose(s, expected, rtol=1e-6, atol=1e-12)


def test_fast_propagation_equals_reference() -> None:
    rng = np.random.default_rng(7)
    suns = [(90.0, 0.0), (60.0, 10.0), (35.0, 135.0), (12.0, 290.0), (7.0, 180.0)]
    for trial in range(4):
        nz, ny, nx = 6 + trial, 11 + trial, 9 + 2 * trial
        a = np.where(rng.random((nz, ny, nx)) < 0.08, rng.uniform(0.05, 0.6, (nz, ny, nx)), 0.0).astype(
            np.float32
        )
        for e, az in suns:
            weights, offsets = layer_kernels(_sun(e, az), nz, 1.0, 1.6, 1.3)
            ref = propagate_reference(a, weights[0], offsets[0])
            fast = propagate(a, weights, offsets, ground_only=False)[0]
            np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)
            ground = propagate(a, weights, offsets)[0]
            np.testing.assert_allclose(ground, ref[0], rtol=1e-9, atol=1e-12)
            cells = (rng.integers(0, ny, 15), rng.integers(0, nx, 15))
            at = propagate(a, weights, offsets, cells=cells)[0]
            np.testing.assert_allclose(at, ref[0][cells], rtol=1e-9, atol=1e-12)
            assert ref[0].max() > 0


@pytest.mark.parametrize(("elevation_deg", "azimuth_deg"), [(30.0, 180.0), (40.0, 225.0), (20.0, 100.0)])
def test_building_shadow_length(elevation_deg: float, azimuth_deg: float) -> None:
    """A 10 m × 10 m box of height H casts a shadow reaching H·cot(e) beyond its far corner."""
    height = 12.0
    site = _site(buildings=((shapely.box(-5, -5, 5, 5), height),))
    grid = Grid.covering(site.bounds_m, 0.25)
    shadow = building_shadow_raster(site, grid, _sun(elevation_deg, azimuth_deg)[0])
    rows, cols = np.nonzero(shadow)
    xy = grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5]))
    az = math.radians(azimuth_deg)
    away = -np.array([math.sin(az), math.cos(az)])
    corners = np.array([[-5, -5], [5, -5], [5, 5], [-5, 5]], dtype=float)
    reach = (xy @ away).max() - (corners @ away).max()
    assert reach == pytest.approx(height / math.tan(math.radians(elevation_deg)), abs=0.5)
    # nothing on the sunny side
    assert (xy @ away).min() >= (corners @ away).min() - 0.25


def test_building_shadow_on_path_cells() -> None:
    """Low sun from the south: a building south of the path shades it fully; from the north it does not."""
    site = _site(buildings=((shapely.box(-10, -12, 10, -4), 15.0),))
    scene = _scene(site, [], [])
    masks = scene.static.masks
    result = ShadeModel(site, masks, _sun_path((40.0, 180.0), (40.0, 0.0))).evaluate(scene)
    # shadow reaches y = −4 + 15·cot 40° ≈ 13.9 m: the whole path (|y| ≤ 1) within |x| ≤ 10 is shaded
    assert result.path_shade_by_hour[0] == pytest.approx(20 / 60, abs=0.03)
    assert result.path_shade_by_hour[1] == 0.0


def test_calibration_of_gain() -> None:
    """Mean shade under each tree species' mean crown (vertical sun) against 1 − τ: the fitted gain κ
    (b = 1) gives residual RMS ≤ 0.10, |mean| ≤ 0.03 and max ≤ 0.20 over the 32 tree species
    (measured 0.097, +0.017, 0.19), and κ ± 10 % is no better."""
    trees = [s for s in LIB.species if s.cls != "shrub"]
    assert len(trees) == 32

    def residuals(gain: float) -> np.ndarray:
        config = ShadeConfig(gain=gain)
        shade = []
        for s in trees:
            a_m, b_m, c_m, k_shade = s.z_mean[:4]
            shade.append(shade_under_crown(a_m, b_m, c_m, k_shade, s.crown_base_ratio, config))
        return np.array(shade) - np.array([1 - s.transmissivity for s in trees])

    config = ShadeConfig()
    assert config.attenuation_b == 1.0
    fitted = residuals(config.gain)
    rms = float(np.sqrt(np.mean(fitted**2)))
    assert rms <= 0.10
    assert abs(float(np.mean(fitted))) <= 0.03 and float(np.abs(fitted).max()) <= 0.20
    for other in (0.9 * config.gain, 1.1 * config.gain):
        assert np.sqrt(np.mean(residuals(other) ** 2)) >= rms


def test_shade_grows_with_k_shade_and_size() -> None:
    site = _site()
    sun = _sun_path((55.0, 160.0), (45.0, 220.0))
    model = ShadeModel(site, rasterize_site(site, SiteConfig(resolution_m=0.5)), sun)
    values, totals = [], []
    for k in (0.02, 0.05, 0.1, 0.2, 0.4):
        scene = _scene(site, [(0.0, -6.0)], [(3.0, 3.0, 7.0, k, 2.0, 0.5)])
        a, bbox = model.voxel_weights(scene)
        totals.append(model.vegetation_shadow(a, bbox).sum())
        values.append(model.evaluate(scene).path_shade)
    assert np.all(np.diff(totals) > 0) and np.all(np.diff(values) >= 0) and values[-1] > values[0]
    values, totals = [], []
    for scale in (0.5, 0.8, 1.0, 1.3):
        base = _scene(site, [(0.0, -6.0)], [(3.0, 3.0, 7.0, 0.1, 2.0, 0.5)])
        scene = base.with_scales(np.array([[scale, scale]]))
        a, bbox = model.voxel_weights(scene)
        totals.append(model.vegetation_shadow(a, bbox).sum())
        values.append(model.evaluate(scene).path_shade)
    assert np.all(np.diff(totals) > 0) and np.all(np.diff(values) >= 0) and values[-1] > values[0]


def test_empty_site_has_no_shade_and_evaluation_is_deterministic() -> None:
    site = _site()
    masks = rasterize_site(site, SiteConfig(resolution_m=0.5))
    sun = _sun_path((55.0, 160.0), (30.0, 100.0), (8.0, 280.0))
    model = ShadeModel(site, masks, sun)
    empty = model.evaluate(_scene(site, [], []), full_field=True)
    assert empty.path_shade == 0.0 and empty.shaded_fraction == 0.0
    assert np.all(empty.field == 0.0) and empty.path_area_m2 == pytest.approx(120.0, rel=0.02)
    rng = np.random.default_rng(3)
    xy = [tuple(p) for p in rng.uniform(-25, 25, (12, 2))]
    z: list[tuple[float, ...]] = [(r, r, 3 * r, 0.2, 2.0, 0.5) for r in rng.uniform(1, 4, 12)]
    scene = _scene(site, xy, z)
    first, second = model.evaluate(scene), ShadeModel(site, masks, sun).evaluate(scene)
    assert 0 < first.path_shade < 1 and first.path_shade == second.path_shade
    np.testing.assert_array_equal(first.path_shade_by_hour, second.path_shade_by_hour)
    np.testing.assert_array_equal(first.field, second.field)
    full = model.evaluate(scene, full_field=True)
    on_path = ~np.isnan(first.field)
    np.testing.assert_allclose(full.field[on_path], first.field[on_path], rtol=1e-6)
    assert full.path_shade == pytest.approx(first.path_shade, rel=1e-12)


def test_no_paths_gives_nan() -> None:
    site = _site(paths=())
    result = ShadeModel(
        site, rasterize_site(site, SiteConfig(resolution_m=0.5)), _sun_path((50.0, 180.0))
    ).evaluate(_scene(site, [], []))
    assert math.isnan(result.path_shade) and result.path_area_m2 == 0.0


def test_bad_config_and_sunless_path() -> None:
    for kwargs in (
        {"voxel_m": 0.0},
        {"attenuation_b": 0.99},
        {"attenuation_b": math.inf},
        {"gain": 0.0},
        {"gain": math.nan},
        {"capacity": -1.0},
        {"shaded_threshold": 0.0},
        {"pad_m": -1.0},
        {"max_height_m": 0.5},
        {"subsamples": 0},
    ):
        with pytest.raises(ConfigError):
            ShadeConfig(**kwargs)
    site = _site()
    empty = SunPath(
        date=__import__("datetime").date(2025, 12, 21),
        hours=np.zeros(0),
        elevation_deg=np.zeros(0),
        azimuth_deg=np.zeros(0),
        vectors=np.zeros((0, 3)),
        convergence_deg=0.0,
    )
    with pytest.raises(ConfigError, match="below the minimum elevation"):
        ShadeModel(site, rasterize_site(site, SiteConfig(resolution_m=0.5)), empty)


def test_path_shade_picture(tmp_path: Path) -> None:
    from greenscapes.report.shade_plots import path_shade_picture

    site = _site(buildings=((shapely.box(-10, -20, 10, -12), 12.0),))
    scene = _scene(
        site, [(0.0, -5.0), (12.0, 4.0)], [(3.0, 3.0, 9.0, 0.2, 2.0, 0.5), (2.0, 2.0, 5.0, 0.3, 2.0, 0.5)]
    )
    model = ShadeModel(site, scene.static.masks, _sun_path((50.0, 160.0), (40.0, 220.0)))
    for full in (True, False):
        out = tmp_path / f"shade_{full}.png"
        path_shade_picture(model.evaluate(scene, full_field=full), scene, out, title="synthetic")
        assert out.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shade_False.png", "shade_True.png"]
