"""Ray casting of scenes (grid kernel against the brute-force reference) and the view cameras."""

from __future__ import annotations

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.pipeline import load_site, style_scene
from greenscapes.sim.raycast import (
    BUILDING,
    GROUND,
    SKY,
    VEGETATION,
    RayGeometry,
    cast_rays,
    cast_rays_reference,
    ray_sectors,
    reach_table,
)
from greenscapes.sim.splat import splat_fisheye
from greenscapes.sim.views import eye_level_rays, fisheye_rays, fisheye_theta, render_all, render_viewpoint
from greenscapes.viewpoint import Viewpoints

EMPTY: tuple[list[list[np.ndarray]], list[float]] = ([], [])


def _square(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])


def _random_parts(rng: np.random.Generator, n: int) -> tuple:
    """The arguments of RayGeometry.from_arrays for n random crowns and trunks and three buildings."""
    centre_xy = rng.uniform(-20, 20, (n, 2))
    axes = np.column_stack([rng.uniform(1, 5, n), rng.uniform(1, 5, n), rng.uniform(1, 4, n)])
    base = rng.uniform(0, 4, n)
    centre = np.column_stack([centre_xy, base + axes[:, 2]])
    trunk_r = np.where(rng.random(n) < 0.8, rng.uniform(0.1, 0.5, n), 0.0)
    rings, heights = [], []
    for _ in range(3):
        x, y = rng.uniform(-25, 20, 2)
        w, h = rng.uniform(2, 8, 2)
        outer = _square(x, y, x + w, y + h)
        inner = _square(x + w / 3, y + h / 3, x + w / 2, y + h / 2)[::-1]
        rings.append([outer, inner] if rng.random() < 0.5 else [outer])
        heights.append(float(rng.uniform(3, 15)))
    return centre, axes, rng.uniform(0.05, 0.6, n), trunk_r, base, rings, heights


def _random_geometry(rng: np.random.Generator, n: int) -> RayGeometry:
    return RayGeometry.from_arrays(*_random_parts(rng, n))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _assert_same(geom: RayGeometry, origins: np.ndarray, dirs: np.ndarray) -> None:
    fast, ref = cast_rays(geom, origins, dirs), cast_rays_reference(geom, origins, dirs)
    np.testing.assert_array_equal(fast[0], ref[0])
    np.testing.assert_array_equal(fast[1], ref[1])
    np.testing.assert_allclose(fast[2], ref[2], atol=1e-6, rtol=0)


@pytest.mark.parametrize("seed", range(4))
def test_kernel_equals_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geom = _random_geometry(rng, 25)
    k = 600
    origins = np.column_stack([rng.uniform(-30, 30, (k, 2)), rng.uniform(0.1, 12, k)])
    dirs = _unit(rng.normal(size=(k, 3)))
    dirs[:40] = [0.0, 0.0, 1.0]  # vertical up
    dirs[40:80] = [0.0, 0.0, -1.0]  # vertical down
    dirs[80:120, 2] = 0.0  # horizontal
    dirs[80:120] = _unit(dirs[80:120])
    dirs[120:140] = [1.0, 0.0, 0.0]  # along a grid axis
    # rays from inside crowns (centre and a point within)
    origins[140:200] = geom.crown_centre_m[rng.integers(0, 25, 60)] + rng.uniform(-0.3, 0.3, (60, 3))
    # grazing rays: tangent to a crown's horizontal equator, nudged by ±1e-9 m
    i = rng.integers(0, 25, 60)
    c, a = geom.crown_centre_m[i], geom.crown_axes_m[i]
    origins[200:260] = c + np.column_stack(
        [-30 * np.ones(60), a[:, 1] * (1 + rng.choice([-1e-9, 0, 1e-9], 60)), np.zeros(60)]
    )
    dirs[200:260] = [1.0, 0.0, 0.0]
    # rays from outside the grid, looking in
    origins[260:300] = np.column_stack(
        [rng.uniform(-80, -60, 40), rng.uniform(-5, 5, 40), rng.uniform(1, 30, 40)]
    )
    dirs[260:300] = _unit(np.column_stack([np.ones(40), rng.normal(0, 0.2, (40, 2))]))
    _assert_same(geom, origins, dirs)
    cls = cast_rays(geom, origins, dirs)[0]
    assert {SKY, VEGETATION, BUILDING, GROUND} <= set(cls.tolist())


@pytest.mark.parametrize("seed", range(4))
def test_reach_table_and_first_hit_keep_the_reference_result(seed: int) -> None:
    """Rays from one origin (as the cameras cast them), cut by the reach table, and first-hit rays
    give the reference's classes and instances (and, without first-hit, its transmittance)."""
    rng = np.random.default_rng(100 + seed)
    geom = _random_geometry(rng, 25)
    k = 1500
    origin = np.array([*rng.uniform(-15, 15, 2), rng.choice([0.3, 1.6, 6.0])])
    dirs = _unit(rng.normal(size=(k, 3)))
    dirs[:200, 2] = np.abs(dirs[:200, 2]) * 0.05  # low up-going rays: the reach cut matters most
    dirs[:200] = _unit(dirs[:200])
    dirs[200:220] = [0.0, 0.0, 1.0]
    reach, sectors = reach_table(geom, origin), ray_sectors(dirs)
    ref = cast_rays_reference(geom, origin, dirs)
    for first_hit in (False, True):
        fast = cast_rays(geom, origin, dirs, first_hit=first_hit, reach=reach, sectors=sectors)
        np.testing.assert_array_equal(fast[0], ref[0])
        np.testing.assert_array_equal(fast[1], ref[1])
        if first_hit:
            assert np.isnan(fast[2]).all()
        else:
            np.testing.assert_allclose(fast[2], ref[2], atol=1e-6, rtol=0)
    assert (ref[0] == VEGETATION).any() and (ref[0] == SKY).any()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("projection", ["orthographic", "equisolid"])
def test_splatted_fisheye_transmittance_equals_the_reference(seed: int, projection: str) -> None:
    """Splatting crowns and trunks on a fisheye gives the reference cast's transmittance on every
    pixel the buildings leave open, 0 on the closed ones, from eyes in the open, under crowns, inside
    a crown and beside trunks, for both lens projections."""
    rng = np.random.default_rng(200 + seed)
    parts = _random_parts(rng, 25)
    geom = RayGeometry.from_arrays(*parts)
    empty = np.zeros((0, 3))
    alone = RayGeometry.from_arrays(empty, empty, np.zeros(0), np.zeros(0), np.zeros(0), *parts[5:])
    n = 48
    dirs, valid, _ = fisheye_rays(n, projection)
    eyes = [np.array([*rng.uniform(-15, 15, 2), rng.choice([0.3, 1.6, 6.0])]),
            geom.crown_centre_m[rng.integers(25)] + rng.uniform(-0.2, 0.2, 3),
            np.array([*(geom.crown_centre_m[0, :2] + 2.0 * geom.trunk_radius_m[0] + 0.05), 0.5])]  # fmt: skip
    for eye in eyes:
        ref = cast_rays_reference(geom, eye, dirs[valid])[2]
        open_px = np.zeros(n * n, dtype=bool)
        open_px[valid] = cast_rays(alone, eye, dirs[valid])[0] != BUILDING
        got = splat_fisheye(geom, eye, dirs, open_px, n, projection == "equisolid")
        np.testing.assert_allclose(got[valid], ref, rtol=1e-6, atol=0)
        assert not got[~valid].any()
        assert ((ref > 0.0) & (ref < 1.0)).any()
    if geom.trunk_radius_m[0] > 0.0:  # the last eye stands beside trunk 0: open pixels it blocks
        assert (open_px[valid] & (ref == 0.0)).any()
    with pytest.raises(ValueError, match="48 px fisheye"):
        splat_fisheye(geom, eyes[0], dirs[:-1], open_px, n)


def test_reach_table_needs_sectors() -> None:
    geom = _random_geometry(np.random.default_rng(0), 5)
    origin = np.array([0.0, 0.0, 1.6])
    with pytest.raises(ValueError, match="sector"):
        cast_rays(geom, origin, np.array([[0.0, 0.0, 1.0]]), reach=reach_table(geom, origin))


def test_empty_geometry() -> None:
    geom = RayGeometry.from_arrays(
        np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0), *EMPTY
    )
    dirs = _unit(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, -1.0], [1.0, 1.0, 0.0]]))
    cls, inst, trans = cast_rays(geom, np.array([[0.0, 0.0, 1.6]] * 3), dirs)
    assert cls.tolist() == [SKY, GROUND, SKY] and inst.tolist() == [-1, -1, -1]
    assert trans.tolist() == [1.0, 0.0, 1.0]


def test_open_site_fisheye_all_sky() -> None:
    geom = RayGeometry.from_arrays(
        np.array([[50.0, 50.0, 5.0]]),
        np.array([[3.0, 3.0, 2.0]]),
        np.array([0.2]),
        np.array([0.3]),
        np.array([3.0]),
        *EMPTY,
    )
    out = render_viewpoint(geom, np.array([0.0, 0.0]), 1.6, 0.0, fisheye_px=64)
    valid = fisheye_rays(64)[1].reshape(64, 64)
    assert (out["fisheye_cls"] == SKY).all() and (out["fisheye_instance"] == -1).all()
    assert (out["fisheye_transmittance"][valid] == 1.0).all()
    assert np.isnan(out["fisheye_transmittance"][~valid]).all()


def test_under_huge_crown() -> None:
    tau = 0.15
    geom = RayGeometry.from_arrays(
        np.array([[0.0, 0.0, 5.0]]),
        np.array([[1e4, 1e4, 2.0]]),
        np.array([tau]),
        np.array([0.0]),
        np.array([3.0]),
        *EMPTY,
    )
    out = render_viewpoint(geom, np.array([0.0, 0.0]), 1.6, 0.0, fisheye_px=64)
    valid = fisheye_rays(64)[1].reshape(64, 64)
    assert (out["fisheye_cls"][valid] == VEGETATION).all() and (out["fisheye_instance"][valid] == 0).all()
    np.testing.assert_allclose(out["fisheye_transmittance"][valid], tau, rtol=1e-6)


def _one_building(ring: np.ndarray, height_m: float) -> RayGeometry:
    """A scene holding a single building and no vegetation."""
    empty3, empty = np.zeros((0, 3)), np.zeros(0)
    return RayGeometry.from_arrays(empty3, empty3, empty, empty, empty, [[ring]], [height_m])


def test_building_hit_analytic() -> None:
    geom = _one_building(_square(10.0, -5.0, 20.0, 5.0), 8.0)
    # a ray from (0, 0, 1.6) along (cos α, 0, sin α) hits the wall x = 10 at z = 1.6 + 10·tan α
    alpha = np.radians([0.0, 20.0, 30.0, 35.0, 40.0])
    dirs = np.column_stack([np.cos(alpha), np.zeros(5), np.sin(alpha)])
    cls, _, _ = cast_rays(geom, np.tile([0.0, 0.0, 1.6], (5, 1)), dirs)
    z_hit = 1.6 + 10 * np.tan(alpha)
    assert cls.tolist() == [BUILDING if z <= 8.0 else SKY for z in z_hit]
    # from above, straight down onto the roof; and next to the building onto the ground
    cls, inst, _ = cast_rays(
        geom, np.array([[15.0, 0.0, 30.0], [25.0, 0.0, 30.0]]), np.array([[0, 0, -1.0]] * 2)
    )
    assert cls.tolist() == [BUILDING, GROUND] and inst.tolist() == [0, -1]


def test_eye_level_horizon_hits_wall_at_expected_column() -> None:
    geom = _one_building(_square(2.0, 10.0, 100.0, 12.0), 10.0)
    w, h = 512, 128
    for azimuth, sign in ((0.0, 1.0), (180.0, -1.0)):
        out = render_viewpoint(geom, np.array([0.0, 0.0]), 1.6, azimuth, fisheye_px=16, eye_px=(w, h))
        row = out["eye_cls"][h // 2]
        f = 0.5 * w / np.tan(np.radians(45.0))
        u = np.arange(w) + 0.5 - w / 2
        # looking north x/y = u/f, and the west wall x = 2, y in [10, 12] shows for x/y >= 2/12;
        # looking south the building is behind
        expected = np.flatnonzero(u / f >= 2.0 / 12.0) if sign > 0 else np.zeros(0, dtype=int)
        np.testing.assert_array_equal(np.flatnonzero(row == BUILDING), expected)


def test_eye_level_rays_geometry() -> None:
    d = eye_level_rays(64, 16, 90.0, 90.0).reshape(16, 64, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    centre = 0.5 * (d[7, 31] + d[8, 32])
    np.testing.assert_allclose(_unit(centre), [1.0, 0.0, 0.0], atol=1e-12)  # azimuth 90° = east
    assert (
        d[0, 0, 2] > 0 > d[-1, 0, 2] and d[0, 0, 1] > 0 > d[0, -1, 1]
    )  # top up; left north when facing east
    np.testing.assert_allclose(np.abs(d[:, :, 2][7] + d[:, :, 2][8]), 0.0, atol=1e-12)  # horizon at centre


@pytest.mark.parametrize("projection", ["orthographic", "equisolid"])
def test_fisheye_geometry(projection: str) -> None:
    size = 64
    dirs, valid, theta = fisheye_rays(size, projection)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    np.testing.assert_allclose(np.arccos(np.clip(dirs[:, 2], -1, 1)), theta, atol=1e-7)
    assert fisheye_theta(np.array([0.0]), projection)[0] == 0.0
    np.testing.assert_allclose(fisheye_theta(np.array([1.0]), projection), np.pi / 2)
    c = (2.0 * np.arange(size) + 1.0) / size - 1.0
    u, v = np.meshgrid(c, -c)
    r = np.hypot(u, v).ravel()
    radius = np.sin(theta) if projection == "orthographic" else np.sqrt(2) * np.sin(theta / 2)
    np.testing.assert_allclose(radius[valid], r[valid], atol=1e-12)
    assert valid.tolist() == (r <= 1).tolist()
    centre = np.argmin(r)
    assert theta[centre] < 1.5 / size * np.pi and np.degrees(theta[valid].max()) > 80.0
    edge = np.argmax(np.where(valid, r, 0))
    assert np.degrees(theta[edge]) > 90 - np.degrees(np.arccos(1 - 2 / size)) - 1e-9
    grid = dirs.reshape(size, size, 3)  # north up, east right
    assert grid[0, size // 2, 1] > 0.9 and grid[size // 2, -1, 0] > 0.9


def test_scene_render_all() -> None:
    scene = style_scene(load_site(None, None, SiteConfig()), "semi_random")
    geom = RayGeometry.from_scene(scene)
    assert len(geom.crown_tau) == len(scene) and len(geom.building_height_m) > 0
    vp = Viewpoints(scene.static.viewpoints.xy_m[:2], scene.static.viewpoints.azimuth_deg[:2])
    outs = render_all(geom, vp, fisheye_px=48, eye_px=(96, 24))
    assert (
        len(outs) == 2 and outs[0]["eye_cls"].shape == (24, 96) and outs[0]["fisheye_cls"].shape == (48, 48)
    )
    rng = np.random.default_rng(0)
    k = 300
    origins = np.column_stack([vp.xy_m[rng.integers(0, 2, k)], np.full(k, 1.6)])
    _assert_same(geom, origins, _unit(rng.normal(size=(k, 3))))


def test_first_hit_distance() -> None:
    """Down to the ground 1.6 m; into a sphere of radius 2 centred 10 m east at eye height: 8 m; up: ∞."""
    geom = RayGeometry.from_arrays(np.array([[10.0, 0.0, 1.6]]), np.array([[2.0, 2.0, 2.0]]), np.array([0.3]),
                                   np.zeros(1), np.zeros(1), *EMPTY)  # fmt: skip
    dirs = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for first_hit in (False, True):
        dist = np.empty(3)
        cls, _, _ = cast_rays(geom, np.array([0.0, 0.0, 1.6]), dirs, first_hit=first_hit, distance_m=dist)
        assert cls.tolist() == [GROUND, VEGETATION, SKY]
        np.testing.assert_allclose(dist, [1.6, 8.0, np.inf])
