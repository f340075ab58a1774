import ast
import dataclasses
import inspect
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError, InputError
from greenscapes.evaluate import ViewConfig
from greenscapes.layout.viewpoints import (
    FALLBACK_INSET_M,
    MAX_BUILDING_FRACTION,
    WALL_CLEARANCE_M,
    choose_viewpoints,
    view_building_fractions,
    viewpoints_geojson_features,
)
from greenscapes.pipeline import LoadedSite, load_site
from greenscapes.sim.raycast import BUILDING, SKY, RayGeometry, site_buildings
from greenscapes.sim.sky import sky_view_factor
from greenscapes.sim.views import render_all
from greenscapes.site.geojson import read_geojson
from greenscapes.site.lot import LotSpec
from greenscapes.site.raster import Masks, rasterize_site
from greenscapes.site.site import Site, build_site
from greenscapes.viewpoint import Viewpoints
from tests.paths import HELSINKI, OSM_DIR, REPO


@pytest.fixture(scope="module")
def demo() -> LoadedSite:
    return load_site(None, None, SiteConfig())


@pytest.fixture(scope="module")
def kaisaniemi_loaded() -> LoadedSite:
    return load_site(HELSINKI, "relation/6627217", SiteConfig())


@pytest.fixture(params=["demo", "kaisaniemi_loaded"])
def loaded(request: pytest.FixtureRequest) -> LoadedSite:
    return request.getfixturevalue(request.param)


def _cone_planting_m2(
    masks: Masks, xy_m: np.ndarray, azimuths_deg: np.ndarray, radius_m: float = 40.0
) -> np.ndarray:
    """Brute force over every planting pixel centre: area within radius and ±30° of each azimuth."""
    rows, cols = np.nonzero(masks.planting)
    d = masks.grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5])) - xy_m
    d = d[np.hypot(d[:, 0], d[:, 1]) <= radius_m]
    bearing = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    off = (bearing[None, :] - np.asarray(azimuths_deg)[:, None] + 180.0) % 360.0 - 180.0
    return np.count_nonzero(np.abs(off) <= 30.0, axis=1) * masks.grid.resolution_m**2


def test_viewpoints_stand_on_paths_in_the_lot(loaded: LoadedSite) -> None:
    site, masks = loaded.site, loaded.masks
    vp = choose_viewpoints(site, masks)
    assert isinstance(vp, Viewpoints) and len(vp) == 8 and vp.eye_height_m == 1.6
    assert vp.xy_m.shape == (8, 2) and vp.azimuth_deg.shape == (8,)
    points = shapely.points(vp.xy_m)
    paths = site.regions_of("path")
    assert shapely.distance(shapely.union_all([r.geometry for r in paths]), points).max() <= 0.5
    # both sites have more than k path points inside the lot: all viewpoints stand inside it
    assert shapely.distance(site.lot, points).max() == 0.0
    pair_m = np.hypot(*(vp.xy_m[:, None, :] - vp.xy_m[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(pair_m, np.inf)
    assert pair_m.min() >= 0.1 * math.sqrt(site.lot_area_m2)  # ≥ 13 m on the demo, ≥ 37 m on Kaisaniemi
    assert np.all(np.isin(vp.azimuth_deg, np.arange(72) * 5.0))


def test_each_viewpoint_faces_the_most_planting_among_the_open_directions(loaded: LoadedSite) -> None:
    vp = choose_viewpoints(loaded.site, loaded.masks)
    every_deg = np.arange(72) * 5.0
    slack_m2 = 2 * loaded.masks.grid.resolution_m**2  # a pixel on a cone's edge
    for xy, az in zip(vp.xy_m, vp.azimuth_deg, strict=True):
        building = view_building_fractions(loaded.site, xy, every_deg)
        planting = _cone_planting_m2(loaded.masks, xy, every_deg)
        ahead = _cone_planting_m2(loaded.masks, xy, np.array([az]))[0]
        open_ = building < MAX_BUILDING_FRACTION
        # every default viewpoint of both sites has an open direction with planting in view ...
        assert building[every_deg == az][0] < MAX_BUILDING_FRACTION and ahead > 0.0
        # ... and faces at least as much planting as any other open direction
        assert ahead >= planting[open_].max() - slack_m2


def test_building_fraction_is_that_of_the_rendered_eye_view(demo: LoadedSite) -> None:
    """Rule 3 counts exactly the building pixels that the ray caster renders with the buildings alone."""
    vp = choose_viewpoints(demo.site, demo.masks)
    every_deg = np.arange(0.0, 360.0, 15.0)
    geom = _bare_geometry(demo.site)
    for xy in vp.xy_m[:3]:
        bare = Viewpoints(np.repeat(xy[None, :], len(every_deg), axis=0), every_deg)
        rendered = [np.count_nonzero(b["eye_cls"] == BUILDING) for b in render_all(geom, bare, fisheye_px=8)]
        predicted = view_building_fractions(demo.site, xy, every_deg) * 512 * 128
        assert np.array_equal(np.round(predicted), rendered)


def test_default_camera_is_the_evaluators() -> None:
    params = inspect.signature(choose_viewpoints).parameters
    assert (
        params["eye_px"].default == ViewConfig().eye_px
        and params["hfov_deg"].default == ViewConfig().hfov_deg
    )


def test_sim_and_scene_do_not_import_layout() -> None:
    """The viewpoints live below layout/: nothing under sim/, nor scene.py or viewpoint.py, imports it."""
    src = REPO / "src" / "greenscapes"
    for path in [*sorted((src / "sim").glob("*.py")), src / "scene.py", src / "viewpoint.py"]:
        tree = ast.parse(path.read_text())
        modules = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        modules += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not [m for m in modules if m.startswith("greenscapes.layout")], path


def test_deterministic(demo: LoadedSite) -> None:
    a, b = choose_viewpoints(demo.site, demo.masks), choose_viewpoints(demo.site, demo.masks)
    assert np.array_equal(a.xy_m, b.xy_m) and np.array_equal(a.azimuth_deg, b.azimuth_deg)


def test_geojson_features(demo: LoadedSite) -> None:
    vp = choose_viewpoints(demo.site, demo.masks, k=3)
    features = viewpoints_geojson_features(vp, demo.site.frame)
    json.dumps(features)
    assert [f["properties"]["index"] for f in features] == [0, 1, 2]
    lonlat = demo.site.frame.local_to_lonlat(vp.xy_m)
    for f, ll, az in zip(features, lonlat, vp.azimuth_deg, strict=True):
        assert f["type"] == "Feature" and f["geometry"]["type"] == "Point"
        lon, lat = f["geometry"]["coordinates"]
        assert (lon, lat) == (round(lon, 7), round(lat, 7))
        assert np.allclose([lon, lat], ll, atol=5e-8)
        assert f["properties"]["azimuth_deg"] == az and f["properties"]["eye_height_m"] == 1.6


def test_without_paths_falls_back_to_the_inset_boundary(demo: LoadedSite) -> None:
    site = dataclasses.replace(demo.site, regions=tuple(r for r in demo.site.regions if r.cls != "path"))
    vp = choose_viewpoints(site, demo.masks)
    assert len(vp) == 8
    points = shapely.points(vp.xy_m)
    assert shapely.contains(site.lot, points).all()
    assert np.allclose(shapely.distance(site.lot.boundary, points), FALLBACK_INSET_M, atol=0.05)


def test_no_planting_is_an_input_error(demo: LoadedSite) -> None:
    masks = dataclasses.replace(demo.masks, planting=np.zeros_like(demo.masks.planting))
    with pytest.raises(InputError, match="no planting"):
        choose_viewpoints(demo.site, masks)


@pytest.mark.parametrize(
    "kwargs", [{"k": 0}, {"spacing_m": 0.0}, {"view_radius_m": -1.0}, {"cone_deg": 360.0}]
)
def test_invalid_settings(demo: LoadedSite, kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        choose_viewpoints(demo.site, demo.masks, **kwargs)


# A 0.002° × 0.001° park (≈ 111 m × 111 m at 60° N) with a north–south footway through its middle.
# Water covers all of it but a disc of radius 12 m centred 20 m east of the footway: the only
# planting lies east of the path.
_LON0, _LAT0, _LON_PATH, _LAT_MID = 25.0, 60.0, 25.001, 60.0005
_M_PER_DEG_LON, _M_PER_DEG_LAT = 111_320.0 * math.cos(math.radians(60.0)), 111_400.0


def _disc_ring(east_m: float, radius_m: float, n: int = 32) -> list[list[float]]:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    lon = _LON_PATH + (east_m + radius_m * np.cos(t)) / _M_PER_DEG_LON
    lat = _LAT_MID + radius_m * np.sin(t) / _M_PER_DEG_LAT
    ring = np.column_stack([lon, lat]).tolist()
    return [*ring, ring[0]]


@pytest.fixture(scope="module")
def east_disc(tmp_path_factory: pytest.TempPathFactory) -> tuple[Site, Masks]:
    footway = [[_LON_PATH, _LAT0], [_LON_PATH, _LAT0 + 0.001]]
    square = [[_LON0, _LAT0], [_LON0 + 0.002, _LAT0], [_LON0 + 0.002, _LAT0 + 0.001], [_LON0, _LAT0 + 0.001]]
    square.append(square[0])
    doc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"leisure": "park", "name": "East disc"},
             "geometry": {"type": "Polygon", "coordinates": [square]}},
            {"type": "Feature", "properties": {"natural": "water"},
             "geometry": {"type": "Polygon", "coordinates": [square, _disc_ring(20.0, 12.0)]}},
            {"type": "Feature", "properties": {"highway": "footway"},
             "geometry": {"type": "LineString", "coordinates": footway}},
        ],
    }  # fmt: skip
    path = Path(tmp_path_factory.mktemp("east")) / "east.geojson"
    path.write_text(json.dumps(doc))
    site = build_site(read_geojson(path), LotSpec(), SiteConfig())
    return site, rasterize_site(site, SiteConfig())


def test_planting_east_of_a_north_south_path_is_seen_looking_east(east_disc: tuple[Site, Masks]) -> None:
    site, masks = east_disc
    assert masks.planting.any()
    vp = choose_viewpoints(site, masks, k=1)
    # one point is the medoid of the path's 24 points, within half a 4.8 m step of its middle, which
    # is due west of the disc's centre ...
    assert (
        abs(vp.xy_m[0, 1] - site.frame.lonlat_to_local(np.array([_LON_PATH]), np.array([_LAT_MID]))[0, 1])
        < 2.5
    )
    # ... and it faces the azimuth with the most planting in its cone, which is east
    every_deg = np.arange(72) * 5.0
    planting = _cone_planting_m2(masks, vp.xy_m[0], every_deg)
    assert vp.azimuth_deg[0] == every_deg[np.argmax(planting)] and 80.0 <= vp.azimuth_deg[0] <= 100.0
    # farther along the path (≤ 56 m from the disc, view radius 80 m) every view still turns east
    far = choose_viewpoints(site, masks, k=5, view_radius_m=80.0)
    assert len(far) == 5 and np.all((far.azimuth_deg > 0.0) & (far.azimuth_deg < 180.0))


def test_fewer_candidates_than_k(east_disc: tuple[Site, Masks]) -> None:
    site, masks = east_disc
    path_m = site.regions_of("path")[0].geometry.length  # ≈ 111 m: ⌈L/5⌉ + 1 = 24 points
    vp = choose_viewpoints(site, masks, k=100)
    assert len(vp) == math.ceil(path_m / 5.0) + 1
    assert len(np.unique(vp.xy_m, axis=0)) == len(vp)


def test_without_planting_in_reach_a_viewpoint_faces_the_planting_centroid(
    east_disc: tuple[Site, Masks],
) -> None:
    site, masks = east_disc
    vp = choose_viewpoints(site, masks, k=1, view_radius_m=5.0)  # the disc's planting starts ≈ 9 m east
    rows, cols = np.nonzero(masks.planting)
    centroid = masks.grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5])).mean(axis=0)
    east, north = centroid - vp.xy_m[0]
    bearing_deg = math.degrees(math.atan2(east, north))  # 98.6°: the point stands 2.4 m north of due west
    assert 80.0 < bearing_deg < 100.0 and vp.azimuth_deg[0] == 5.0 * round(bearing_deg / 5.0)


def _bare_geometry(site: Site) -> RayGeometry:
    """The site's buildings alone, for the ray caster (the bare site: no vegetation)."""
    rings, heights = site_buildings(site)
    none = np.zeros((0, 3))
    return RayGeometry.from_arrays(none, none, np.zeros(0), np.zeros(0), np.zeros(0), rings, heights)


def _wall_distance_m(site: Site, xy_m: np.ndarray) -> np.ndarray:
    footprints = shapely.union_all([r.footprint for r in site.regions_of("building")])
    return shapely.distance(footprints, shapely.points(xy_m))


# Every shared site lot (the demo is Vanha kirkkopuisto; Monaco's lot is its largest park) and, per
# default viewpoint, what was measured on the bare site before the wall clearance and the building
# check (building fraction of the eye image / sky view factor) and after:
# - demo: before 0.07 0.10 0.49 0.11 0.13 0.77 0.13 0.18 / SVF 0.62–0.99 (viewpoints 2 and 5 faced the
#   church, 6.5 m and 1.1 m from it); after 0.07 0.10 0.24 0.11 0.13 0.13 0.18 0.21 / SVF 0.85–0.99;
# - Kaisaniemi: before 0.03–0.32, after 0.03–0.24;
# - Esplanadi: before 0.24–0.63 (two views ≥ 0.5), after 0.19–0.25;
# - Finsbury Circus: before 0.07–0.48, after 0.08–0.25;
# - Monaco: before 0.27–0.48, after 0.23–0.48 (a dense lot: three of its eight viewpoints have no
#   open direction with planting and face the least building, 0.33, 0.37 and 0.48).
SHARED_LOTS = {
    "demo": (None, None),
    "kaisaniemi": (HELSINKI, "relation/6627217"),
    "esplanadi": (HELSINKI, "way/28328802"),
    "finsbury": (OSM_DIR / "london_moorgate.osm.pbf", "way/23105395"),
    "monaco": (OSM_DIR / "monaco.osm.pbf", None),
}


@pytest.fixture(scope="module", params=sorted(SHARED_LOTS))
def shared_views(
    request: pytest.FixtureRequest,
) -> tuple[LoadedSite, Viewpoints, list[dict[str, np.ndarray]]]:
    path, lot = SHARED_LOTS[request.param]
    loaded = load_site(path, lot, SiteConfig())
    vp = choose_viewpoints(loaded.site, loaded.masks)
    return loaded, vp, render_all(_bare_geometry(loaded.site), vp)


def test_no_default_view_is_mostly_building(
    shared_views: tuple[LoadedSite, Viewpoints, list[dict[str, np.ndarray]]],
) -> None:
    _, vp, buffers = shared_views
    assert len(vp) == 8
    fractions = np.array([np.mean(b["eye_cls"] == BUILDING) for b in buffers])
    assert fractions.max() < 0.5  # 0.48 at most (Monaco), see the figures above


def test_default_viewpoints_keep_clear_of_the_walls(
    shared_views: tuple[LoadedSite, Viewpoints, list[dict[str, np.ndarray]]],
) -> None:
    loaded, vp, _ = shared_views
    assert _wall_distance_m(loaded.site, vp.xy_m).min() >= WALL_CLEARANCE_M


def test_the_demo_views_see_the_sky_above_their_skyline(demo: LoadedSite) -> None:
    """The old failing case: viewpoints 2 and 5 stood at the church and looked at its wall."""
    vp = choose_viewpoints(demo.site, demo.masks)
    buffers = render_all(_bare_geometry(demo.site), vp)
    sky_top_row = np.array([np.mean(b["eye_cls"][0] == SKY) for b in buffers])
    svf = np.array([sky_view_factor(b["fisheye_transmittance"]) for b in buffers])
    # before: the top row was 57 % and 28 % sky at viewpoints 2 and 5, SVF 0.91 and 0.62;
    # after: 84 % or more in every view, SVF 0.85–0.99
    assert sky_top_row.min() >= 0.8 and svf.min() >= 0.8


# A 20 m tall building 8 m thick, its east wall 6 m west of the north–south footway (beyond the
# clearance), in the same 111 m × 111 m park; water covers everything but the planting discs.
_WALL_EAST_M, _WALL_HEIGHT_M = -6.0, 20.0


def _local_ring(coords_m: list[tuple[float, float]]) -> list[list[float]]:
    ring = [[_LON_PATH + e / _M_PER_DEG_LON, _LAT_MID + n / _M_PER_DEG_LAT] for e, n in coords_m]
    return [*ring, ring[0]]


def _wall_site(
    tmp_path: Path, wall_north_m: tuple[float, float], discs_m: list[tuple[float, float]], wall_east_m: float
) -> tuple[Site, Masks]:
    """The park with a building from ``wall_east_m`` − 8 m to ``wall_east_m`` east of the footway over
    ``wall_north_m`` and planting discs (east offset, radius) centred level with the park's middle."""
    square = [[_LON0, _LAT0], [_LON0 + 0.002, _LAT0], [_LON0 + 0.002, _LAT0 + 0.001], [_LON0, _LAT0 + 0.001]]
    square.append(square[0])
    s, n = wall_north_m
    building = _local_ring(
        [(wall_east_m - 8.0, s), (wall_east_m, s), (wall_east_m, n), (wall_east_m - 8.0, n)]
    )
    footway = [[_LON_PATH, _LAT0], [_LON_PATH, _LAT0 + 0.001]]
    doc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"leisure": "park", "name": "Wall"},
             "geometry": {"type": "Polygon", "coordinates": [square]}},
            {"type": "Feature", "properties": {"natural": "water"},
             "geometry": {"type": "Polygon",
                          "coordinates": [square, *(_disc_ring(e, r) for e, r in discs_m)]}},
            {"type": "Feature", "properties": {"building": "yes", "height": str(_WALL_HEIGHT_M)},
             "geometry": {"type": "Polygon", "coordinates": [building]}},
            {"type": "Feature", "properties": {"highway": "footway"},
             "geometry": {"type": "LineString", "coordinates": footway}},
        ],
    }  # fmt: skip
    path = tmp_path / "wall.geojson"
    path.write_text(json.dumps(doc))
    site = build_site(read_geojson(path), LotSpec(), SiteConfig())
    return site, rasterize_site(site, SiteConfig())


def _rendered_building_fractions(site: Site, xy_m: np.ndarray, azimuths_deg: np.ndarray) -> np.ndarray:
    vp = Viewpoints(np.repeat(xy_m[None, :], len(azimuths_deg), axis=0), azimuths_deg)
    return np.array(
        [np.mean(b["eye_cls"] == BUILDING) for b in render_all(_bare_geometry(site), vp, fisheye_px=8)]
    )


def test_beside_a_tall_wall_the_view_faces_the_open_planting(tmp_path: Path) -> None:
    # a large disc behind the building (12 m radius, 32 m west), a small one east of the path (6 m, 18 m)
    site, masks = _wall_site(tmp_path, (-30.0, 30.0), [(-32.0, 12.0), (18.0, 6.0)], _WALL_EAST_M)
    vp = choose_viewpoints(site, masks, k=1)
    xy, az = vp.xy_m[0], vp.azimuth_deg[0]
    every_deg = np.arange(72) * 5.0
    planting = _cone_planting_m2(masks, xy, every_deg)
    rendered = _rendered_building_fractions(site, xy, np.array([az, every_deg[np.argmax(planting)]]))
    # by planting alone the view would face the wall (west), all but a strip of its image building ...
    assert 225.0 <= every_deg[np.argmax(planting)] <= 315.0 and rendered[1] > 0.8
    # ... it faces the small disc east of the path instead, over open ground
    assert 60.0 <= az <= 120.0 and rendered[0] == 0.0 and planting[every_deg == az][0] > 0.0


def test_with_the_planting_hidden_behind_a_wall_the_view_faces_the_least_building(tmp_path: Path) -> None:
    # the only planting is a disc (8 m radius, 30 m west) behind a building along the whole path
    site, masks = _wall_site(tmp_path, (-80.0, 80.0), [(-30.0, 8.0)], _WALL_EAST_M)
    vp = choose_viewpoints(site, masks, k=1)
    every_deg = np.arange(72) * 5.0
    rendered = _rendered_building_fractions(site, vp.xy_m[0], every_deg)
    sees_planting = _cone_planting_m2(masks, vp.xy_m[0], every_deg) > 0.0
    assert sees_planting.any() and rendered[sees_planting].min() >= MAX_BUILDING_FRACTION
    assert rendered[every_deg == vp.azimuth_deg[0]][0] == rendered.min() == 0.0


def test_with_too_few_candidates_clear_of_the_walls_the_others_are_drawn(tmp_path: Path) -> None:
    # the building's east wall 2 m from the footway over its whole length: no candidate is 4 m clear
    site, masks = _wall_site(tmp_path, (-80.0, 80.0), [(20.0, 12.0)], -2.0)
    vp = choose_viewpoints(site, masks)
    assert len(vp) == 8
    assert np.allclose(_wall_distance_m(site, vp.xy_m), 2.0, atol=0.05)
    pair_m = np.hypot(*(vp.xy_m[:, None, :] - vp.xy_m[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(pair_m, np.inf)
    assert pair_m.min() >= 9.0  # still spread along the 111 m path (9.7 m measured)
