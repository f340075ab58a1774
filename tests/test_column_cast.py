"""The per-column kernel of the level camera against the plain reference and the per-ray kernel."""

from __future__ import annotations

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.pipeline import load_site, style_scene
from greenscapes.sim.column_cast import cast_columns, column_slopes
from greenscapes.sim.raycast import (
    BUILDING,
    GROUND,
    SKY,
    VEGETATION,
    RayGeometry,
    cast_rays,
    cast_rays_reference,
)
from greenscapes.sim.splat import splat_eye_classes
from greenscapes.sim.views import eye_level_rays
from tests.test_raycast import EMPTY, _random_geometry, _random_parts, _unit


def _column_of_slopes(hx: float, hy: float, slopes: np.ndarray) -> np.ndarray:
    """(rows, 1, 3) unit directions of one column along the horizontal (hx, hy) with these slopes."""
    d = np.column_stack([np.full(len(slopes), hx), np.full(len(slopes), hy), slopes])
    return _unit(d).reshape(-1, 1, 3)


def _assert_equals_reference(geom: RayGeometry, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    cls, inst, dist = cast_columns(geom, origin, dirs)
    flat = dirs.reshape(-1, 3)
    ref = cast_rays_reference(geom, origin, flat)
    np.testing.assert_array_equal(cls.ravel(), ref[0])
    np.testing.assert_array_equal(inst.ravel(), ref[1])
    per_ray = np.empty(len(flat))
    cast_rays(geom, origin, flat, first_hit=True, distance_m=per_ray)
    np.testing.assert_array_equal(dist.ravel(), per_ray)
    return cls


@pytest.mark.parametrize("seed", range(6))
def test_columns_equal_reference(seed: int) -> None:
    """Random crowns, trunks and buildings (with courtyards); eyes low, at eye height, high, inside
    a crown and outside the grid; level cameras at random azimuths."""
    rng = np.random.default_rng(300 + seed)
    geom = _random_geometry(rng, 25)
    origins = [np.array([*rng.uniform(-15, 15, 2), height]) for height in (0.3, 1.6, 6.0)] + [
        geom.crown_centre_m[rng.integers(0, 25)] + rng.uniform(-0.3, 0.3, 3),
        np.array([-70.0, 3.0, 2.0]),
    ]
    seen: set[int] = set()
    for origin in origins:
        azimuth = 90.0 if origin[0] < -60 else float(rng.uniform(0, 360))
        dirs = eye_level_rays(48, 20, float(rng.choice([60.0, 90.0, 120.0])), azimuth).reshape(20, 48, 3)
        seen |= set(_assert_equals_reference(geom, origin, dirs).ravel().tolist())
    assert {SKY, VEGETATION, BUILDING, GROUND} <= seen


@pytest.mark.parametrize("seed", range(6))
def test_splatted_eye_classes_equal_the_column_cast(seed: int) -> None:
    """The plants splatted over the site's own first hits (buildings and ground, cast once without
    plants) give the classes of the column cast of the whole scene, pixel for pixel: eyes low, at eye
    height, high, inside a crown and outside the grid; fields of view 60–120°."""
    rng = np.random.default_rng(400 + seed)
    parts = _random_parts(rng, 25)
    geom = RayGeometry.from_arrays(*parts)
    empty = np.zeros((0, 3))
    site = RayGeometry.from_arrays(empty, empty, np.zeros(0), np.zeros(0), np.zeros(0), *parts[5:])
    origins = [np.array([*rng.uniform(-15, 15, 2), height]) for height in (0.3, 1.6, 6.0)] + [
        geom.crown_centre_m[rng.integers(0, 25)] + rng.uniform(-0.3, 0.3, 3),
        np.array([-70.0, 3.0, 2.0]),
    ]
    changed = 0
    for origin in origins:
        azimuth = 90.0 if origin[0] < -60 else float(rng.uniform(0, 360))
        dirs = eye_level_rays(64, 24, float(rng.choice([60.0, 90.0, 120.0])), azimuth).reshape(24, 64, 3)
        slopes = column_slopes(dirs)
        static_cls, _, static_dist = cast_columns(site, origin, dirs, slopes)
        got = splat_eye_classes(geom, origin, dirs, slopes, static_cls, static_dist)
        np.testing.assert_array_equal(got, cast_columns(geom, origin, dirs, slopes)[0])
        changed += int((got != static_cls).sum())
    assert changed > 100
    with pytest.raises(ValueError, match="static buffers"):
        splat_eye_classes(geom, origins[0], dirs, slopes, static_cls[:-1], static_dist)


@pytest.mark.parametrize(("hx", "hy"), [(1.0, 0.0), (0.0, -1.0), (0.6, 0.8)])
def test_axis_aligned_and_grazing_columns(hx: float, hy: float) -> None:
    """Columns along the grid axes and rows grazing a crown's top and bottom and a building's roof."""
    rng = np.random.default_rng(5)
    geom = _random_geometry(rng, 25)
    origin = np.array([-30.0 * hx, -30.0 * hy, 1.6])
    slopes = np.linspace(0.6, -0.6, 121)
    _assert_equals_reference(geom, origin, _column_of_slopes(hx, hy, slopes))
    # one crown straight ahead, a circle of radius 2 about (10, 5) in the column's plane: rows along
    # its upper and lower tangents from the eye, nudged by ±1e-12
    centre, axes = np.array([[10.0, 0.0, 5.0]]), np.array([[2.0, 3.0, 2.0]])
    one = RayGeometry.from_arrays(centre, axes, np.array([0.3]), np.array([0.2]), np.array([3.0]), *EMPTY)
    towards, half = np.arctan2(5.0 - 1.6, 10.0), np.arcsin(2.0 / np.hypot(10.0, 5.0 - 1.6))
    top, bottom = np.tan(towards + half), np.tan(towards - half)
    eps = 1e-12
    slopes = np.array([top + eps, top, top - eps, 0.3, bottom + eps, bottom, bottom - eps])
    cls = _assert_equals_reference(one, np.array([0.0, 0.0, 1.6]), _column_of_slopes(1.0, 0.0, slopes))
    assert cls[:, 0].tolist() == [SKY, VEGETATION, VEGETATION, VEGETATION, VEGETATION, VEGETATION, VEGETATION]
    # (the lowest row passes under the crown into the trunk, 0.2 m wide and 3 m tall, at z ≈ 2.98 m)


def test_demo_scene_columns_equal_per_ray_kernel() -> None:
    scene = style_scene(load_site(None, None, SiteConfig()), "agroecological")
    geom = RayGeometry.from_scene(scene)
    vp = scene.static.viewpoints
    for xy, az in zip(vp.xy_m[:3], vp.azimuth_deg[:3], strict=True):
        origin = np.array([xy[0], xy[1], vp.eye_height_m])
        dirs = eye_level_rays(256, 64, 90.0, float(az))
        cls, inst, dist = cast_columns(geom, origin, dirs.reshape(64, 256, 3))
        per_ray = np.empty(len(dirs))
        fast = cast_rays(geom, origin, dirs, first_hit=True, distance_m=per_ray)
        np.testing.assert_array_equal(cls.ravel(), fast[0])
        np.testing.assert_array_equal(inst.ravel(), fast[1])
        np.testing.assert_array_equal(dist.ravel(), per_ray)


def test_empty_scene_columns() -> None:
    geom = RayGeometry.from_arrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0),
                                   *EMPTY)  # fmt: skip
    dirs = _column_of_slopes(1.0, 0.0, np.array([0.5, 0.0, -0.5]))
    cls, inst, dist = cast_columns(geom, np.array([0.0, 0.0, 1.6]), dirs)
    assert cls.ravel().tolist() == [SKY, SKY, GROUND] and inst.ravel().tolist() == [-1, -1, -1]
    np.testing.assert_allclose(dist.ravel(), [np.inf, np.inf, np.hypot(3.2, 1.6)])


def test_column_slopes_reject_other_cameras() -> None:
    level = eye_level_rays(16, 8, 90.0, 30.0).reshape(8, 16, 3)
    slopes = column_slopes(level)
    assert slopes.shape == (16, 8) and (np.diff(slopes, axis=1) < 0).all()
    np.testing.assert_allclose(slopes.T, level[..., 2] / np.hypot(level[..., 0], level[..., 1]))
    pitch = np.radians(10.0)
    rot = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    pitched = eye_level_rays(16, 8, 90.0, 0.0).reshape(8, 16, 3) @ rot.T
    with pytest.raises(ValueError, match="horizontal direction"):
        column_slopes(pitched)
    with pytest.raises(ValueError, match="fall"):
        column_slopes(_column_of_slopes(1.0, 0.0, np.array([-0.5, 0.5])))
    with pytest.raises(ValueError, match="horizontal component"):
        column_slopes(np.array([[[0.0, 0.0, 1.0]]]))
    with pytest.raises(ValueError, match="do not fit"):
        cast_columns(_random_geometry(np.random.default_rng(0), 3), np.zeros(3), level, slopes[:4])
