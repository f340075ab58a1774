"""Views of analytic scenes through the ray caster: canyon SVF, a single crown against an
independent numerical integral, and skylines of a flat wall and of a row of equal crowns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from greenscapes.sim.raycast import BUILDING, RayGeometry, cast_rays
from greenscapes.sim.sky import canyon_svf, disc_sky_view_factor, sky_view_factor
from greenscapes.sim.skyline import flatness, periodicity, skyline_profile
from greenscapes.sim.views import fisheye_rays, render_viewpoint, site_view, view_terms


def _box(x0: float, y0: float, x1: float, y1: float) -> list[np.ndarray]:
    return [np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], dtype=float)]


def _geometry(crowns: list[tuple[float, float, float, float, float, float, float]] = (),
              buildings: list[tuple[list[np.ndarray], float]] = ()) -> RayGeometry:  # fmt: skip
    c = np.array([k[:3] for k in crowns], dtype=float).reshape(-1, 3)
    axes = np.array([k[3:6] for k in crowns], dtype=float).reshape(-1, 3)
    tau = np.array([k[6] for k in crowns], dtype=float)
    n = len(crowns)
    return RayGeometry.from_arrays(c, axes, tau, np.zeros(n), np.zeros(n), [b[0] for b in buildings],
                                   [b[1] for b in buildings], cell_m=5.0)  # fmt: skip


@pytest.mark.parametrize(("height_m", "width_m"), [(10.0, 20.0), (20.0, 10.0), (6.0, 24.0)])
@pytest.mark.parametrize("projection", ["orthographic", "equisolid"])
def test_infinite_canyon(height_m: float, width_m: float, projection: str) -> None:
    """Two 4 km long blocks of height H either side of a street of width W; viewer at ground level
    in the middle: ψ = cos(atan(2H/W))."""
    half, length = width_m / 2, 2000.0
    geom = _geometry(buildings=[(_box(-length, half, length, half + 30), height_m),
                                (_box(-length, -half - 30, length, -half), height_m)])  # fmt: skip
    b = render_viewpoint(geom, np.zeros(2), 1e-6, 0.0, fisheye_px=256, projection=projection)
    assert sky_view_factor(b["fisheye_transmittance"], projection) == pytest.approx(
        canyon_svf(height_m, width_m), abs=0.01
    )


def _ellipsoid_svf_numerical(centre: np.ndarray, axes: np.ndarray, n: int = 1200) -> float:
    """ψ = (1/π)∬ V cosθ sinθ dθ dφ on an n × 2n midpoint grid, V = 0 where the ray meets the
    ellipsoid (solved analytically per direction), 1 elsewhere."""
    theta = (np.arange(n) + 0.5) * (math.pi / 2) / n
    phi = (np.arange(2 * n) + 0.5) * (2 * math.pi) / (2 * n)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(t) * np.sin(p), np.sin(t) * np.cos(p), np.cos(t)], axis=-1) / axes
    o = -centre / axes
    a = np.sum(d * d, axis=-1)
    b = 2 * np.sum(d * o, axis=-1)
    c = np.sum(o * o) - 1.0
    disc = b * b - 4 * a * c
    root = (-b + np.sqrt(np.maximum(disc, 0))) / (2 * a)
    blocked = (disc > 0) & (root > 0)
    dtheta, dphi = (math.pi / 2) / n, (2 * math.pi) / (2 * n)
    return float(np.sum((~blocked) * np.cos(t) * np.sin(t)) * dtheta * dphi / math.pi)


CROWNS = [
    ((6.0, 3.0, 10.0), (5.0, 4.0, 3.0)),
    ((0.0, 0.0, 9.0), (3.0, 3.0, 2.0)),
    ((-8.0, -2.0, 7.0), (6.0, 2.0, 4.0)),
]


@pytest.mark.parametrize(("centre", "axes"), CROWNS)
def test_single_opaque_crown_against_numerical_integration(centre: tuple, axes: tuple) -> None:
    geom = _geometry(crowns=[(*centre, *axes, 0.0)])
    b = render_viewpoint(geom, np.zeros(2), 1e-6, 0.0, fisheye_px=512)
    expected = _ellipsoid_svf_numerical(np.array(centre), np.array(axes))
    assert sky_view_factor(b["fisheye_transmittance"]) == pytest.approx(expected, abs=0.005)
    # a transmitting crown lets τ of its part of the sky through
    tau = 0.3
    b = render_viewpoint(_geometry(crowns=[(*centre, *axes, tau)]), np.zeros(2), 1e-6, 0.0, fisheye_px=512)
    assert sky_view_factor(b["fisheye_transmittance"]) == pytest.approx(
        expected + tau * (1 - expected), abs=0.005
    )


def test_skyline_of_a_flat_wall_is_flat() -> None:
    geom = _geometry(buildings=[(_box(-500, 30, 500, 40), 12.0)])
    b = render_viewpoint(geom, np.zeros(2), 1.6, 0.0)
    y = skyline_profile(b["eye_cls"])
    assert np.ptp(y) == 0 and flatness(y) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("spacing_m", [6.0, 9.0, 12.0])
def test_skyline_of_equal_crowns_at_equal_spacing_is_periodic(spacing_m: float) -> None:
    """A row of equal crowns across the view at distance D: the pinhole maps spacing S to
    f·S/D pixels, f = (w/2)/tan(hfov/2)."""
    distance, radius = 40.0, 0.5 * spacing_m  # touching crowns: a scalloped skyline
    xs = np.arange(-60, 61) * spacing_m
    crowns = [(x, distance, 5.0, radius, radius, 2.5, 0.0) for x in xs]  # tops at 7.5 m: inside the view
    b = render_viewpoint(_geometry(crowns=crowns), np.zeros(2), 1.6, 0.0, eye_px=(512, 128), hfov_deg=90.0)
    score, wavelength_px = periodicity(skyline_profile(b["eye_cls"]))
    f = 256 / math.tan(math.radians(45.0))
    assert score > 0.8
    assert wavelength_px == pytest.approx(f * spacing_m / distance, rel=0.05)


def test_splatting_on_the_site_view_gives_the_full_casts_views() -> None:
    """A building across part of the sky, crowns in front of it and in the open: splatting the crowns
    on what the building alone does to the views gives the transmittance of the full ray cast (to
    float32 rounding: the products run in another order) and, bit for bit, that of render_viewpoint
    and its eye-level classes; the blocked pixels read 0."""
    crowns = [(8.0, 0.0, 6.0, 3.0, 3.0, 3.0, 0.3), (-6.0, 5.0, 7.0, 4.0, 3.0, 4.0, 0.5),
              (20.0, 2.0, 5.0, 2.0, 2.0, 3.0, 0.2)]  # fmt: skip
    building = [(_box(15.0, -20.0, 30.0, 20.0), 18.0)]
    full = _geometry(crowns, building)
    alone = _geometry([], building)
    xy = np.array([0.0, 0.0])
    site = site_view(alone, xy, 1.6, 90.0, 64, (64, 16))
    dirs, valid = fisheye_rays(64)[:2]
    assert 0 < (valid & ~site.open_px).sum() < valid.sum() and not site.open_px[~valid].any()
    disc, eye = view_terms(_geometry(crowns), site, xy, 1.6, 90.0, 64, (64, 16))
    image = render_viewpoint(full, xy, 1.6, 90.0, 64, (64, 16))
    assert np.array_equal(disc, image["fisheye_transmittance"][valid.reshape(64, 64)])
    assert np.all(disc[~site.open_px[valid]] == 0.0) and np.array_equal(eye, image["eye_cls"])
    assert (eye != site.eye_cls).any() and (site.eye_cls == BUILDING).any()
    cast = cast_rays(full, np.array([0.0, 0.0, 1.6]), dirs[valid])[2]
    np.testing.assert_allclose(disc, cast, rtol=1e-6, atol=0)
    assert ((disc < 1.0) & (disc > 0.0)).sum() > 100
    assert disc_sky_view_factor(disc, 64) == sky_view_factor(image["fisheye_transmittance"])
    with pytest.raises(ValueError, match="pixels in its disc"):
        disc_sky_view_factor(disc[:-1], 64)
