"""Sun positions: solstice noon elevation, azimuths, the meridian convergence and the config checks."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest

from greenscapes.errors import ConfigError
from greenscapes.geo import utm_epsg
from greenscapes.sim.sun import SunConfig, meridian_convergence_deg, site_sun_path, sun_path
from greenscapes.site.site import Site

HELSINKI = (24.94, 60.17)
MELBOURNE = (144.96, -37.81)


@pytest.mark.parametrize(("lon", "lat"), [HELSINKI, MELBOURNE, (-3.70, 40.42)])
def test_solstice_noon_elevation_and_azimuth(lon: float, lat: float) -> None:
    path = sun_path(lon, lat, SunConfig(hours_solar=(12.0,)))
    assert path.date.month == (6 if lat > 0 else 12) and path.date.day == 21
    # the sun stands over the tropic of the site's hemisphere: e = 90° − |φ ∓ 23.44°|
    expected = 90.0 - abs(lat - np.sign(lat) * 23.44)
    assert path.elevation_deg[0] == pytest.approx(expected, abs=0.3)
    off_meridian = (path.azimuth_deg[0] - (180.0 if lat > 0 else 0.0) + 180.0) % 360.0 - 180.0
    assert abs(off_meridian) < 0.5


def test_noon_is_symmetric_and_morning_is_east() -> None:
    path = sun_path(*HELSINKI, SunConfig())
    assert list(path.hours) == list(range(9, 18)) and path.dropped_hours == ()
    np.testing.assert_allclose(np.linalg.norm(path.vectors, axis=1), 1.0, atol=1e-12)
    morning, afternoon = path.hours < 12, path.hours > 12
    assert np.all(path.vectors[morning, 0] > 0) and np.all(path.vectors[afternoon, 0] < 0)
    assert np.all((path.azimuth_deg[morning] > 0) & (path.azimuth_deg[morning] < 180))
    # 9 h and 15 h mirror each other about the meridian (to the equation-of-time drift within the day)
    e = dict(zip(path.hours, path.elevation_deg, strict=True))
    assert e[9.0] == pytest.approx(e[15.0], abs=0.3) and e[12.0] > max(e[11.0], e[13.0])


def _grid_bearing_of_true_north(lon: float, lat: float, epsg: int) -> float:
    t = pyproj.Transformer.from_crs(4326, epsg, always_xy=True)
    x0, y0 = t.transform(lon, lat)
    x1, y1 = t.transform(lon, lat + 1e-4)
    return float(np.degrees(np.arctan2(x1 - x0, y1 - y0)))


@pytest.mark.parametrize("lon", [24.94, 27.0, 29.5])
def test_meridian_convergence_sign(lon: float) -> None:
    lat = 60.17
    epsg = utm_epsg(lon, lat)  # zone 35, central meridian 27° E
    gamma = meridian_convergence_deg(lon, lat, epsg)
    assert gamma == pytest.approx(-_grid_bearing_of_true_north(lon, lat, epsg), abs=1e-3)
    if lon == 27.0:
        assert gamma == pytest.approx(0.0, abs=1e-9)
    else:
        assert np.sign(gamma) == np.sign(lon - 27.0)  # east of the central meridian: γ > 0
    # the noon sun (true azimuth ≈ 180°) in the grid frame: bearing 180° − γ
    path = sun_path(lon, lat, SunConfig(hours_solar=(12.0,)))
    v = path.vectors[0]
    bearing = np.degrees(np.arctan2(v[0], v[1])) % 360.0
    assert bearing == pytest.approx(path.azimuth_deg[0] - gamma, abs=1e-9)
    assert abs(gamma) > 1.0 or lon == 27.0


def test_low_hours_dropped() -> None:
    path = sun_path(*HELSINKI, SunConfig(date="2025-12-21"))
    assert path.dropped_hours == (9.0, 10.0, 14.0, 15.0, 16.0, 17.0)
    assert list(path.hours) == [11.0, 12.0, 13.0]
    assert np.all(path.elevation_deg >= 5.0) and len(path) == 3
    polar_night = sun_path(25.0, 78.0, SunConfig(date="2025-12-21"))
    assert len(polar_night) == 0 and polar_night.vectors.shape == (0, 3)


def test_site_sun_path_matches_centroid(vanha: Site) -> None:
    lon, lat = vanha.frame.local_to_lonlat(np.zeros((1, 2)))[0]
    a, b = site_sun_path(vanha, SunConfig()), sun_path(float(lon), float(lat), SunConfig())
    np.testing.assert_array_equal(a.vectors, b.vectors)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"date": "2025-13-01"},
        {"date": "June 21"},
        {"hours_solar": ()},
        {"hours_solar": (9.0, 24.0)},
        {"hours_solar": (12.0, 11.0)},
        {"hours_solar": (float("nan"),)},
        {"min_elevation_deg": -1.0},
        {"min_elevation_deg": 90.0},
    ],
)
def test_bad_config(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        SunConfig(**kwargs)


def test_bad_position() -> None:
    with pytest.raises(ConfigError):
        sun_path(200.0, 60.0, SunConfig())
