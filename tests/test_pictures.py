"""The pictures a person reads: site map, proposal overlay, view pictures, acoustic words."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image

from greenscapes.config import SiteConfig
from greenscapes.export.pictures import overlay_picture, site_map_picture
from greenscapes.geo import LocalFrame
from greenscapes.layout.instances import Instances
from greenscapes.layout.viewpoints import Viewpoints
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.report.acoustic_plots import acoustic_labels, energy_mean_db
from greenscapes.report.legend import EXISTING_TRUNK, VIEWPOINT, nice_length_m
from greenscapes.report.plots import (
    NEUTRAL_RGB,
    VIEW_COLOURS,
    eye_level_picture,
    fisheye_pair_picture,
    segmentation_picture,
)
from greenscapes.sim.views import fisheye_rays
from greenscapes.site.raster import PALETTE_RGB, Masks, conditioning_image, rasterize_site
from greenscapes.site.site import Region, Site


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


def _has_colour(image: np.ndarray, rgb: tuple[int, int, int]) -> bool:
    return bool((image == np.array(rgb, dtype=np.uint8)).all(axis=-1).any())


@pytest.fixture(scope="module")
def small_site() -> tuple[Site, Masks]:
    """A 40 m × 30 m lawn with a path across it, a building beside it and roads around."""
    lot = shapely.box(-20.0, -15.0, 20.0, 15.0)
    path = shapely.LineString([(-20.0, 0.0), (20.0, 0.0)])
    building = shapely.box(22.0, -6.0, 28.0, 6.0)
    road = shapely.LineString([(-30.0, -20.0), (30.0, -20.0)])
    regions = (
        Region("way/2", "path", None, path, path.buffer(1.0), width_m=2.0),
        Region("way/3", "building", None, building, building, height_m=9.0),
        Region("way/4", "road", None, road, road.buffer(3.0), width_m=6.0, road_class="residential"),
    )
    site = Site(
        source=Path("test.osm"),
        lot_id="way/1",
        lot_name="Test lawn",
        lot_tags={"leisure": "park"},
        frame=LocalFrame(epsg=32635, origin_xy_m=(0.0, 0.0)),
        lot=lot,
        bounds_m=(-30.0, -25.0, 30.0, 25.0),
        regions=regions,
        trees=(),
        warnings={},
    )
    return site, rasterize_site(site, SiteConfig(resolution_m=0.25))


def test_fisheye_outside_is_neutral_and_the_disc_keeps_the_segmentation(tmp_path: Path) -> None:
    n = 64
    _, valid, _ = fisheye_rays(n)
    inside = valid.reshape(n, n)
    cls = np.zeros((n, n), dtype=np.int64)  # sky everywhere, also outside the circle
    instance = np.full((n, n), -1, dtype=np.int64)
    cls[20:30, 20:40], instance[20:30, 20:40] = 1, 0  # a crown
    cls[40:50, 10:30], instance[40:50, 10:30] = 2, 0  # a building
    plain = segmentation_picture(cls, instance)
    seg = segmentation_picture(cls, instance, inside)
    sky = tuple(int(v) for v in VIEW_COLOURS[0])
    for r, c in [(0, 0), (0, n - 1), (n - 1, 0), (n - 1, n - 1)]:
        assert tuple(seg[r, c]) == NEUTRAL_RGB != sky
    assert (seg[inside] == plain[inside]).all()
    assert tuple(seg[n // 2, n // 2]) == sky
    # the written picture holds the same pair (segmentation | shaded), under a caption
    shaded = np.full((n, n, 3), 128, dtype=np.uint8)
    shaded[~inside] = 255
    out = tmp_path / "fisheye.png"
    fisheye_pair_picture(cls, instance, shaded, inside, out, title="viewpoint 0")
    png = _pixels(out)
    pair = np.concatenate([seg, shaded], axis=1)
    rows = [y for y in range(png.shape[0] - n + 1) if (png[y : y + n, : 2 * n] == pair).all()]
    assert len(rows) == 1
    y = rows[0]
    assert tuple(png[y, 0]) == NEUTRAL_RGB and tuple(png[y + n - 1, n - 1]) == NEUTRAL_RGB
    # and its legend shows the sky colour below the pair
    assert _has_colour(png[y + n :], sky)
    fisheye_pair_picture(cls, instance, shaded, inside, tmp_path / "again.png", title="viewpoint 0")
    assert (tmp_path / "again.png").read_bytes() == out.read_bytes()


def test_vegetation_by_plant_class() -> None:
    cls = np.array([[1, 1, 0]])
    instance = np.array([[0, 1, -1]])
    seg = segmentation_picture(cls, instance, plant_class=np.array([PLANT_CLASSES.index("shrub"), 0]))
    shrub = np.array(PALETTE_RGB["shrub"], dtype=float)
    assert np.allclose(seg[0, 0], shrub * 0.8, atol=1)  # instance 0: shade 0.8
    assert tuple(seg[0, 2]) == tuple(VIEW_COLOURS[0])


def test_site_map_legend_and_existing_trees(tmp_path: Path, small_site: tuple[Site, Masks]) -> None:
    site, masks = small_site
    trees_xy, trees_r = np.array([[-10.0, 8.0], [10.0, -8.0]]), np.array([4.0, 2.5])
    out = tmp_path / "site_map.png"
    frame = site_map_picture(site, masks, out, existing_xy_m=trees_xy, existing_radius_m=trees_r)
    png = _pixels(out)
    w, h = frame.size_px
    x0, y0 = frame.origin_px
    assert max(w, h) >= 800  # enlarged to a readable size
    legend = png[y0:, x0 + w :]
    image = conditioning_image(masks)
    present = [
        n for n in ("context", "grass", "road", "path", "building") if _has_colour(image, PALETTE_RGB[n])
    ]
    assert set(present) == {"context", "grass", "road", "path", "building"}
    for name in present:
        assert _has_colour(legend, PALETTE_RGB[name]), name
    assert not _has_colour(legend, PALETTE_RGB["water"])  # only the classes present
    # the trunk dot at each tree's position, and the same mark in the legend
    for u, v in frame.to_picture(masks.grid, trees_xy):
        assert tuple(png[round(v), round(u)]) == EXISTING_TRUNK
    assert _has_colour(legend, EXISTING_TRUNK)
    # without trees: no tree marks
    frame2 = site_map_picture(site, masks, tmp_path / "bare.png")
    bare = _pixels(tmp_path / "bare.png")
    assert not _has_colour(bare, EXISTING_TRUNK) and frame2.size_px == frame.size_px
    # deterministic
    site_map_picture(site, masks, tmp_path / "again.png", existing_xy_m=trees_xy, existing_radius_m=trees_r)
    assert (tmp_path / "again.png").read_bytes() == out.read_bytes()


def test_overlay_legend(tmp_path: Path, small_site: tuple[Site, Masks]) -> None:
    masks = small_site[1]
    grid = masks.grid
    uv = grid.world_to_pixel(np.array([[-12.0, 6.0], [0.0, 8.0], [12.0, -6.0]]))
    instances = Instances(np.array([0, 1, 2]), uv, np.array([16.0, 10.0, 6.0]))
    viewpoints = Viewpoints(np.array([[-15.0, 0.0]]), np.array([90.0]))
    out = tmp_path / "overlay.png"
    base = conditioning_image(masks)
    frame = overlay_picture(base, instances, viewpoints, grid, out)  # the positional call still works
    png = _pixels(out)
    legend = png[frame.origin_px[1] :, frame.origin_px[0] + frame.size_px[0] :]
    for name in PLANT_CLASSES:
        assert _has_colour(legend, PALETTE_RGB[name]), name
    assert _has_colour(legend, VIEWPOINT) and _has_colour(legend, PALETTE_RGB["grass"])
    assert not _has_colour(png, EXISTING_TRUNK)
    trees = np.array([[12.0, 8.0]])
    frame = overlay_picture(
        base, instances, viewpoints, grid, out, existing_xy_m=trees, existing_radius_m=np.array([3.0])
    )
    png = _pixels(out)
    ((u, v),) = frame.to_picture(grid, trees)
    assert tuple(png[round(v), round(u)]) == EXISTING_TRUNK
    assert _has_colour(png[:, frame.size_px[0] :], EXISTING_TRUNK)


def test_acoustic_words_name_both_means() -> None:
    words = acoustic_labels(np.array([0.0, 10.0]))
    assert words.receivers == ("R0 ΔL +0.0 dB", "R1 ΔL +10.0 dB")
    assert words.arithmetic_mean_db == pytest.approx(5.0)
    assert words.energy_mean_db == pytest.approx(-10 * np.log10((1 + 0.1) / 2))
    assert "arithmetic mean" in words.means and "+5.00 dB" in words.means
    assert "energy mean" in words.means and "+2.60 dB" in words.means
    assert (
        words.means.index("arithmetic mean") < words.means.index("+5.00") < words.means.index("energy mean")
    )
    assert words.means.index("energy mean") < words.means.index("+2.60")
    # the metrics' own numbers win when given
    given = acoustic_labels(np.array([0.0, 10.0]), energy_mean=1.25, arithmetic_mean=4.0)
    assert "+1.25 dB" in given.means and "+4.00 dB" in given.means and "ΣĒ_with" in given.means
    assert energy_mean_db(np.array([3.0, 3.0])) == pytest.approx(3.0)


def test_eye_picture_is_deterministic(tmp_path: Path) -> None:
    h, w = 32, 128
    cls = np.zeros((h, w), dtype=np.int64)
    cls[h // 2 :] = 3
    cls[8 : h // 2, 40:60] = 1
    instance = np.where(cls == 1, 0, -1)
    skyline = np.where((np.arange(w) >= 40) & (np.arange(w) < 60), 7.0, h / 2 - 1)
    target = skyline + np.sin(np.arange(w) / 10)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    for out in (a, b):
        eye_level_picture(cls, instance, skyline, target, out, title="viewpoint 0", plant_class=np.array([0]))
    assert a.read_bytes() == b.read_bytes()
    png = _pixels(a)
    assert png.shape[1] >= 800 and _has_colour(png, PALETTE_RGB["large_tree"])
    assert Image.open(a).info == {}  # no metadata


@pytest.mark.parametrize(("target", "expected"), [(43.0, 50.0), (21.6, 20.0), (0.7, 0.5), (130.0, 100.0)])
def test_scale_bar_lengths_are_round(target: float, expected: float) -> None:
    assert nice_length_m(target) == pytest.approx(expected)


def test_acoustic_picture_is_deterministic_and_marks_the_source(tmp_path: Path) -> None:
    from greenscapes.report.acoustic_plots import SOURCE_RGB, acoustic_slice_picture
    from greenscapes.sim.acoustics import AcousticResult

    ny, nx = 40, 50
    y, x = np.mgrid[0:ny, 0:nx]
    free = 1.0 / (1.0 + np.hypot(x - 10, y - 20))
    cover = np.where(np.hypot(x - 30, y - 20) < 6, 0.5, 0.0)
    buildings = np.zeros((ny, nx), dtype=bool)
    buildings[5:12, 35:45] = True
    result = AcousticResult(
        attenuation_db=np.array([0.0, 10.0]),
        acoustic_db=2.6,
        receivers_m=np.array([[20.0, 5.0, 2.0], [22.0, 15.0, 2.0]]),
        source_m=np.array([5.0, 10.0, 0.5]),
        iterations=3,
        unknowns=ny * nx,
        ear_with=free * np.where(cover > 0, 0.5, 1.0),
        ear_free=free,
        vegetation_cover=cover,
        building_cover=buildings,
        extent_m=(0.0, 25.0, 0.0, 20.0),
    )
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    acoustic_slice_picture(result, a)
    acoustic_slice_picture(result, b)
    assert a.read_bytes() == b.read_bytes() and Image.open(a).info == {}
    assert _has_colour(_pixels(a), SOURCE_RGB)
