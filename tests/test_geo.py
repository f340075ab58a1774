import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from greenscapes.geo import Grid, LocalFrame, default_resolution_m, utm_epsg


@pytest.mark.parametrize(
    ("lon", "lat", "epsg"),
    [
        (24.94, 60.17, 32635),
        (7.42, 43.73, 32632),
        (-0.09, 51.52, 32630),
        (-122.29, 37.81, 32610),
        (151.2, -33.87, 32756),
        (-58.4, -34.6, 32721),
    ],
)
def test_utm_zone_of_known_places(lon: float, lat: float, epsg: int) -> None:
    assert utm_epsg(lon, lat) == epsg


def test_utm_zone_is_the_one_proj_lists_for_the_point() -> None:
    """The computed zone is among the UTM CRSs whose area of use holds the point (PROJ's database),
    on zone edges and the equator too."""
    from pyproj.aoi import AreaOfInterest
    from pyproj.database import query_utm_crs_info

    for lon in (-180.0, -179.9, -6.0, -0.01, 0.0, 2.99, 3.0, 24.94, 179.99, 180.0):
        for lat in (-79.9, -33.87, -0.01, 0.0, 43.73, 60.17, 83.9):
            infos = query_utm_crs_info(
                datum_name="WGS 84", area_of_interest=AreaOfInterest(lon, lat, lon, lat)
            )
            assert utm_epsg(lon, lat) in {int(i.code) for i in infos}, (lon, lat)


def test_local_frame_origin_and_round_trip() -> None:
    frame = LocalFrame.for_lonlat(24.94, 60.17)
    lon, lat = np.array([24.94, 24.95, 24.94]), np.array([60.17, 60.17, 60.171])
    xy = frame.lonlat_to_local(lon, lat)
    assert np.allclose(xy[0], 0.0, atol=1e-6)
    # 0.01° of longitude at 60.17° N is 111.41 km·cos(60.17°)/100 ≈ 554.5 m, 0.001° of latitude
    # ≈ 111.6 m; UTM's scale factor near the zone's edge stays within 0.1 %
    assert np.linalg.norm(xy[1]) == pytest.approx(554.5, rel=0.003)
    assert np.linalg.norm(xy[2]) == pytest.approx(111.6, rel=0.003)
    assert np.allclose(frame.local_to_lonlat(xy), np.column_stack([lon, lat]), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    minx=st.floats(-2000, 2000),
    miny=st.floats(-2000, 2000),
    w=st.floats(1, 3000),
    h=st.floats(1, 3000),
    res=st.floats(0.05, 5.0),
    fx=st.floats(0, 1),
    fy=st.floats(0, 1),
)
def test_world_pixel_world_within_half_a_pixel(minx, miny, w, h, res, fx, fy) -> None:
    grid = Grid.covering((minx, miny, minx + w, miny + h), res)
    xy = np.array([[minx + fx * w, miny + fy * h]])
    rows, cols = grid.pixel_index(xy)
    assert 0 <= rows[0] <= grid.height_px and 0 <= cols[0] <= grid.width_px
    centre = grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5]))
    assert np.all(np.abs(centre - xy) <= 0.5 * res * (1 + 1e-6))
    assert np.allclose(grid.pixel_to_world_xy(grid.world_to_pixel(xy)), xy, atol=1e-6)


def test_grid_is_north_up_and_covers_bounds() -> None:
    grid = Grid.covering((10.0, 20.0, 110.0, 70.0), 0.5)
    assert (grid.width_px, grid.height_px) == (200, 100)
    uv = grid.world_to_pixel(np.array([[10.0, 70.0], [110.0, 20.0]]))
    assert np.allclose(uv, [[0, 0], [200, 100]])


def test_default_resolution_fits_longer_side() -> None:
    bounds = (0.0, 0.0, 612.3, 401.0)
    res = default_resolution_m(bounds, 1024)
    grid = Grid.covering(bounds, res)
    assert max(grid.shape) <= 1024 and max(grid.shape) >= 1020


def test_grid_lookup_at_pixel_edges_and_outside() -> None:
    """A point on a pixel edge belongs to the pixel after the edge (as pixel_index says), in world
    and pixel coordinates alike; points off the raster or not finite give ``outside``."""
    grid = Grid.covering((0.0, 0.0, 4.0, 3.0), 1.0)  # 4 × 3 px, top-left corner (0, 3)
    raster = np.arange(12).reshape(3, 4)
    # x = 1 is the edge between columns 0 and 1; y = 2 the edge between rows 0 and 1
    xy = np.array([[1.0, 2.5], [0.5, 2.0], [0.999, 2.5], [3.999, 0.001], [4.0, 1.5], [-0.1, 1.0],
                   [np.nan, 1.0], [np.inf, 0.0]])  # fmt: skip
    got = grid.lookup(raster, xy, outside=-1)
    assert got.tolist() == [1, 4, 0, 11, -1, -1, -1, -1]
    assert np.array_equal(grid.lookup_px(raster, grid.world_to_pixel(xy), outside=-1), got)
    rows, cols = grid.pixel_index(xy[:4])
    assert np.array_equal(raster[rows, cols], got[:4])
    assert grid.lookup(raster.astype(bool), np.zeros((0, 2))).shape == (0,)
