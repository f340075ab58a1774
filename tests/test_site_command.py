"""``greenscapes site`` end to end: outputs, determinism, every shared OSM file, GeoJSON input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely
from PIL import Image
from shapely.geometry import shape

from greenscapes.cli import main
from greenscapes.export.rasters import MASK_BANDS
from tests.paths import HELSINKI, OSM_DIR

SITE_JSON_KEYS = {
    "lot_id",
    "lot_name",
    "crs",
    "lot_area_m2",
    "planting_area_m2",
    "resolution_m",
    "width_px",
    "height_px",
    "transform",
    "counts",
}
OUTPUTS = {
    "site.png",
    "site_map.png",
    "site.json",
    "site.geojson",
    "masks.tif",
    "manifest.json",
    "mask_lot.png",
    "mask_editable.png",
    "mask_planting.png",
    "mask_exclusion.png",
    "mask_paths.png",
}


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "site"
    assert main(["site", "--out", str(out), "-q"]) == 0
    return out


def test_demo_outputs(demo_out: Path) -> None:
    assert {p.name for p in demo_out.iterdir()} == OUTPUTS
    summary = json.loads((demo_out / "site.json").read_text())
    assert set(summary) >= SITE_JSON_KEYS
    assert summary["lot_id"] == "way/28238099" and summary["crs"] == "EPSG:32635"
    assert summary["lot_area_m2"] == pytest.approx(16_870, rel=0.005)
    img = np.asarray(Image.open(demo_out / "site.png"))
    assert img.shape == (summary["height_px"], summary["width_px"], 3)
    planting = np.asarray(Image.open(demo_out / "mask_planting.png")) > 0
    r = summary["resolution_m"]
    assert planting.sum() * r * r == pytest.approx(summary["planting_area_m2"], abs=0.01)


def test_geotiff_is_georeferenced(demo_out: Path) -> None:
    summary = json.loads((demo_out / "site.json").read_text())
    with rasterio.open(demo_out / "masks.tif") as src:
        assert src.crs.to_epsg() == 32635
        assert src.descriptions == MASK_BANDS
        assert list(src.transform)[:6] == pytest.approx(summary["geotransform"])
        planting = src.read(MASK_BANDS.index("planting") + 1)
        # the lot centroid is the local origin: its UTM position maps into the raster
        ox, oy = summary["origin_utm_m"]
        row, col = src.index(ox, oy)
        assert 0 <= row < src.height and 0 <= col < src.width
    png = np.asarray(Image.open(demo_out / "mask_planting.png")) > 0
    assert np.array_equal(planting > 0, png)


def test_site_geojson_is_rfc7946(demo_out: Path) -> None:
    doc = json.loads((demo_out / "site.geojson").read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    classes = set()
    for f in doc["features"]:
        classes.add(f["properties"]["class"])
        geom = shape(f["geometry"])
        assert geom.is_valid and not geom.is_empty
        lon, lat = shapely.get_coordinates(geom).T
        assert (lon > 24.9).all() and (lon < 25.0).all() and (lat > 60.1).all() and (lat < 60.2).all()
        for poly in getattr(geom, "geoms", [geom]):
            if poly.geom_type == "Polygon":
                assert poly.exterior.is_ccw and all(not ring.is_ccw for ring in poly.interiors)
    assert {"lot", "building", "path", "road"} <= classes


def test_same_input_gives_identical_files(demo_out: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert main(["site", "--out", str(again), "-q"]) == 0
    for name in OUTPUTS - {"masks.tif"}:
        assert (again / name).read_bytes() == (demo_out / name).read_bytes(), name
    with rasterio.open(again / "masks.tif") as a, rasterio.open(demo_out / "masks.tif") as b:
        assert np.array_equal(a.read(), b.read())


def test_rerun_into_the_same_folder_replaces_it_whole(tmp_path: Path) -> None:
    """A previous run of the same command is replaced as one folder: nothing of it is merged."""
    out = tmp_path / "o"
    assert main(["site", "--out", str(out), "-q"]) == 0
    (out / "notes.txt").write_text("mine")
    assert main(["site", "--out", str(out), "-q", "--resolution", "1"]) == 0
    assert json.loads((out / "site.json").read_text())["resolution_m"] == 1.0
    assert not (out / "notes.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no staging or old folder left
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("path", sorted(OSM_DIR.iterdir()), ids=lambda p: p.name)
def test_every_shared_osm_file_loads_and_summarises(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["site", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "site.json").read_text())
    assert summary["lot_name"] is None or summary["lot_name"] in printed
    assert summary["planting_area_m2"] > 0 and summary["lot_area_m2"] >= summary["planting_area_m2"]
    assert summary["crs"].startswith("EPSG:326")
    assert "planting_area_m2" in printed


def test_console_script_prints_no_traceback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "greenscapes",
            "site",
            str(tmp_path / "missing.pbf"),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr and "missing.pbf" in proc.stderr


def _write_geojson(path: Path, features: list[dict]) -> None:
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))


def _poly(coords: list[tuple[float, float]], props: dict) -> dict:
    return {
        "type": "Feature",
        "properties": props,
        "geometry": {"type": "Polygon", "coordinates": [[*coords, coords[0]]]},
    }


SQUARE = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]


def test_geojson_input_with_osm_tags(tmp_path: Path) -> None:
    src = tmp_path / "site.geojson"
    _write_geojson(
        src,
        [
            _poly(SQUARE, {"leisure": "park", "name": "Test Park"}),
            _poly(
                [(25.0005, 60.0003), (25.0008, 60.0003), (25.0008, 60.0006), (25.0005, 60.0006)],
                {"tags": {"building": "yes", "building:levels": "2"}},
            ),
            {
                "type": "Feature",
                "id": "way/77",
                "properties": {"highway": "footway"},
                "geometry": {"type": "LineString", "coordinates": [[25.0, 60.0008], [25.002, 60.0008]]},
            },
            {
                "type": "Feature",
                "properties": {"natural": "tree", "genus": "Tilia"},
                "geometry": {"type": "Point", "coordinates": [25.0015, 60.0002]},
            },
            {"type": "Feature", "properties": {"highway": "footway"}, "geometry": None},
        ],
    )
    out = tmp_path / "o"
    assert main(["site", str(src), "--out", str(out), "-q"]) == 0
    summary = json.loads((out / "site.json").read_text())
    assert summary["lot_name"] == "Test Park" and summary["crs"] == "EPSG:32635"
    assert summary["counts"] == {"building": 1, "existing_tree": 1, "path": 1}
    assert summary["warnings"] == {"GeoJSON feature without a geometry": 1}
    # 0.002° × 0.001° at 60° N ≈ 111.0 m × 111.4 m
    assert summary["lot_area_m2"] == pytest.approx(111.4 * 111.0, rel=0.01)


def test_lot_from_a_geojson_polygon(tmp_path: Path) -> None:
    lot = tmp_path / "lot.geojson"
    # a rectangle inside Kaisaniemi park
    _write_geojson(
        lot,
        [
            _poly(
                [(24.9440, 60.1735), (24.9460, 60.1735), (24.9460, 60.1745), (24.9440, 60.1745)],
                {"name": "my plot"},
            )
        ],
    )
    out = tmp_path / "o"
    assert main(["site", str(HELSINKI), "--lot", str(lot), "--out", str(out), "-q"]) == 0
    summary = json.loads((out / "site.json").read_text())
    assert summary["lot_id"] == "geojson:lot.geojson" and summary["lot_name"] == "my plot"
    assert summary["counts"].get("path", 0) > 0  # the park's footways are context of the plot
