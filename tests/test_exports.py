"""The exports (issue 16), each read back with its ecosystem's reader: rasterio (CDSM/TDSM), pandas
(inventory), geopandas/pyogrio (GeoPackage), cjio and the CityJSON 2.0 rules (CityJSON); and
``greenscapes export`` on a design run folder."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import geopandas as gpd
import numpy as np
import pandas as pd
import pyogrio
import pyproj
import pytest
import rasterio

from greenscapes.cli import build_parser, main
from greenscapes.config import SiteConfig
from greenscapes.export.canopy_rasters import (
    CDSM_DESCRIPTION,
    CDSM_FILE,
    DISTRICT_RESOLUTION_M,
    TDSM_DESCRIPTION,
    TDSM_FILE,
    crown_height_rasters,
    inventory_crowns,
    write_district_rasters,
)
from greenscapes.export.cityjson import (
    CITYJSON_FILE,
    SCALE_M,
    cityjson_document,
    district_cityjson_document,
)
from greenscapes.export.gpkg import ELLIPSE_VERTICES, GPKG_FILE
from greenscapes.export.inventory import COLUMNS, INVENTORY_FILE, dbh_coefficients, inventory_table
from greenscapes.export.rasters import utm_geotransform
from greenscapes.pipeline import LoadedSite, load_site, style_scene
from greenscapes.pipeline.export import EXPORT_FORMATS, write_exports
from greenscapes.scene import Scene

EXPORT_FILES = {CDSM_FILE, TDSM_FILE, INVENTORY_FILE, GPKG_FILE, CITYJSON_FILE}


@pytest.fixture(scope="module")
def demo() -> LoadedSite:
    return load_site(None, None, SiteConfig())


@pytest.fixture(scope="module")
def scene(demo: LoadedSite) -> Scene:
    return style_scene(demo, "picturesque", 0, repaired=True)


@pytest.fixture(scope="module")
def exported(scene: Scene, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("exports") / "exports"
    write_exports(scene, out)
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small design run folder, shared by the command tests."""
    out = tmp_path_factory.mktemp("design") / "run"
    args = ["design", "--prompt", "picturesque", "--generations", "2", "--executor", "serial"]
    assert main([*args, "--out", str(out), "-q"]) == 0
    return out


def _isolated_trees(scene: Scene, k: int) -> np.ndarray:
    """Indices of the k tallest trees whose centre lies under no other crown."""
    centres, axes = scene.crowns()
    d = centres[None, :, :2] - centres[:, None, :2]  # d[i, j] = centre j − centre i
    q = 1.0 - (d[..., 0] / axes[:, None, 0]) ** 2 - (d[..., 1] / axes[:, None, 1]) ** 2  # j under i
    np.fill_diagonal(q, -1.0)
    alone = np.flatnonzero(~(q > 0).any(axis=0) & (scene.cls < 2))
    return alone[np.argsort(-scene.z[alone, 2])][:k]


def test_cdsm_and_tdsm_are_umep_height_rasters_on_the_site_grid(scene: Scene, exported: Path) -> None:
    frame, masks = scene.static.site.frame, scene.static.masks
    centres, axes = scene.crowns()
    res = masks.grid.resolution_m
    with rasterio.open(exported / CDSM_FILE) as cdsm_file, rasterio.open(exported / TDSM_FILE) as tdsm_file:
        for f in (cdsm_file, tdsm_file):
            assert f.crs.to_epsg() == frame.epsg and f.count == 1 and f.dtypes == ("float32",)
            assert f.transform.almost_equals(utm_geotransform(masks, frame))
            assert (f.height, f.width) == masks.grid.shape and f.nodata is None
        cdsm, tdsm = cdsm_file.read(1), tdsm_file.read(1)
        trees = _isolated_trees(scene, 3)
        assert len(trees) == 3
        ox, oy = frame.origin_xy_m
        for i in trees:
            row, col = cdsm_file.index(centres[i, 0] + ox, centres[i, 1] + oy)
            a, b, h = axes[i]
            # the ellipsoid top drops by h·(1 − √(1 − (δ/min(a, b))²)) over half a pixel diagonal δ
            tolerance = h * (1.0 - math.sqrt(1.0 - (res / math.sqrt(2.0) / min(a, b)) ** 2)) + 1e-4
            assert cdsm[row, col] == pytest.approx(centres[i, 2] + h, abs=tolerance)
            assert tdsm[row, col] == pytest.approx(centres[i, 2] - h, abs=1e-4)  # the crown base c·ρ
    assert float(cdsm.max()) <= float((centres[:, 2] + axes[:, 2]).max()) + 1e-4
    assert (tdsm[cdsm == 0] == 0).all() and (tdsm <= cdsm).all() and (tdsm[cdsm > 0] > 0).any()
    # the pixel farthest from every plant (on a coarse sample) lies outside every crown: 0
    rows, cols = np.meshgrid(np.arange(0, cdsm.shape[0], 8), np.arange(0, cdsm.shape[1], 8), indexing="ij")
    xy = masks.grid.pixel_to_world_xy(np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5]))
    far = np.argmax(np.min(np.hypot(*(xy[:, None, :] - centres[None, :, :2]).transpose(2, 0, 1)), axis=1))
    assert np.min(np.hypot(*(xy[far] - centres[:, :2]).T)) > axes[:, :2].max()
    assert cdsm.ravel()[np.ravel_multi_index((rows.ravel()[far], cols.ravel()[far]), cdsm.shape)] == 0.0


def test_an_inventory_plant_rasterises_to_its_hand_computed_heights(tmp_path: Path) -> None:
    """One plant at a pixel centre of the 1 m district grid: crown 6 m east–west (a = 3), 4 m
    north–south (b = 2), from 2 m to 8 m (cz = 5, h = 3); its lot's bounds are smaller than the
    crown, which the grid covers whole: x ∈ [x − 3, x + 3] → 7 columns, y ∈ [y − 2, y + 2] → 5 rows,
    edges on whole metres."""
    x, y = 386010.5, 6672010.5
    table = pd.DataFrame({"x_m": [x], "y_m": [y], "total_height_m": [8.0], "crown_base_height_m": [2.0],
                          "crown_width_ew_m": [6.0], "crown_width_ns_m": [4.0]})  # fmt: skip
    centres, axes = inventory_crowns(table)
    assert centres.tolist() == [[x, y, 5.0]] and axes.tolist() == [[3.0, 2.0, 3.0]]
    paths = tmp_path / CDSM_FILE, tmp_path / TDSM_FILE
    grid = write_district_rasters(table, (x - 1.0, y - 1.0, x + 1.0, y + 1.0), "EPSG:32635", paths)
    with rasterio.open(paths[0]) as cdsm_file, rasterio.open(paths[1]) as tdsm_file:
        for f, description in ((cdsm_file, CDSM_DESCRIPTION), (tdsm_file, TDSM_DESCRIPTION)):
            assert f.crs.to_epsg() == 32635 and f.count == 1 and f.dtypes == ("float32",) and f.nodata is None
            assert f.descriptions == (description,) and f.tags(1)["units"] == "m"
            assert f.profile["compress"] == "deflate" and f.transform == grid.pixel_to_world
            assert f.res == (DISTRICT_RESOLUTION_M, DISTRICT_RESOLUTION_M)
            assert tuple(f.bounds) == (386007.0, 6672008.0, 386014.0, 6672013.0)
        cdsm, tdsm = cdsm_file.read(1), tdsm_file.read(1)

        def at(raster: np.ndarray, dx_m: float, dy_m: float) -> float:
            return float(raster[cdsm_file.index(x + dx_m, y + dy_m)])

        assert at(cdsm, 0, 0) == 8.0 and at(tdsm, 0, 0) == 2.0  # q = 1: the top c, the base c·ρ
        assert at(cdsm, 1, 0) == pytest.approx(5.0 + 3.0 * math.sqrt(8 / 9))  # q = 1 − (1/3)²
        assert at(cdsm, -2, 1) == pytest.approx(5.0 + 3.0 * math.sqrt(11 / 36))  # q = 1 − 4/9 − 1/4
        assert at(tdsm, -2, 1) == 2.0
        assert at(cdsm, 3, 0) == at(cdsm, 0, -2) == at(tdsm, 3, 0) == 0.0  # on the crown's rim: q = 0
    # pixel centres with (dx/3)² + (dy/2)² < 1: 5 in the row of the centre, 5 in each row beside it
    assert (cdsm > 0).sum() == (tdsm > 0).sum() == 15


def test_crown_rasters_equal_a_brute_force_over_every_pixel_and_crown() -> None:
    """The compiled per-crown box loop against the definition evaluated for every (pixel, crown)
    pair at once: overlapping crowns, crowns over the grid's edges and narrower than a pixel; the
    highest crown top gives both heights."""
    from greenscapes.geo import Grid

    rng = np.random.default_rng(3)
    n = 60
    centres = np.column_stack([rng.uniform(-5, 45, n), rng.uniform(-5, 35, n), rng.uniform(2, 12, n)])
    axes = np.column_stack([rng.uniform(0.2, 7, n), rng.uniform(0.2, 7, n), rng.uniform(0.5, 4, n)])
    grid = Grid.covering((0.0, 0.0, 40.0, 30.0), 0.7)
    cdsm, tdsm = crown_height_rasters(centres, axes, grid)
    rows, cols = np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]), indexing="ij")
    xy = grid.pixel_to_world_xy(np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5]))
    du = (xy[:, None, :] - centres[None, :, :2]) / axes[None, :, :2]  # (pixels, crowns, 2)
    q = 1 - du[..., 0] ** 2 - du[..., 1] ** 2
    top = np.where(q > 0, centres[:, 2] + axes[:, 2] * np.sqrt(np.maximum(q, 0)), 0.0)
    best = np.argmax(top, axis=1)  # the first of the highest
    expected_cdsm = top.max(axis=1)
    expected_tdsm = np.where(expected_cdsm > 0, (centres[:, 2] - axes[:, 2])[best], 0.0)
    assert (expected_cdsm > 0).mean() > 0.3
    np.testing.assert_allclose(cdsm.ravel(), expected_cdsm.astype(np.float32), rtol=0, atol=1e-5)
    np.testing.assert_allclose(tdsm.ravel(), expected_tdsm.astype(np.float32), rtol=0, atol=1e-5)
    overlap = (top > 0).sum(axis=1) > 1
    assert overlap.sum() > 50


def test_inventory_crowns_are_the_scene_crowns(scene: Scene) -> None:
    """The crowns from a real scene's inventory are :meth:`Scene.crowns` in UTM, to the inventory's
    rounding: each column is rounded to 1 mm, so x, y, the widths' halves, (t ± β)/2 are off by at
    most 0.5 mm."""
    centres, axes = inventory_crowns(inventory_table(scene))
    expected_centres, expected_axes = scene.crowns()
    expected_centres[:, :2] += scene.static.site.frame.origin_xy_m
    assert len(centres) == len(scene) > 50
    assert np.abs(centres - expected_centres).max() <= 5e-4 + 1e-9
    assert np.abs(axes - expected_axes).max() <= 5e-4 + 1e-9


def test_district_cityjson_of_a_scene_inventory_has_the_scene_plants(scene: Scene) -> None:
    """The district document of one lot's inventory describes the plants as the single-lot one:
    the same ids, templates, anchors and attributes, the scales (s_xy, s_z) = ((a + b)/(a_j + b_j),
    c/c_j) recovered from sizes rounded to 1 mm: a + b and c are off by at most 0.5 mm, so by 5e-4
    relative on sizes over 1 m; the rounded attributes to 1 mm."""
    z = scene.z
    assert min((z[:, 0] + z[:, 1]).min(), z[:, 2].min()) > 1.0
    site, frame = scene.static.site, scene.static.site.frame
    lot = (site.lot_id, site.lot_name, frame.to_lonlat(site.lot))
    district = district_cityjson_document(inventory_table(scene), [lot], frame, scene.static.library)
    single = cityjson_document(scene)
    plants = {k: v for k, v in single["CityObjects"].items() if v["type"] == "SolitaryVegetationObject"}
    assert [k for k in district["CityObjects"] if k.startswith("plant-")] == list(plants)
    assert district["geometry-templates"] == single["geometry-templates"]
    assert district["transform"] == single["transform"]
    lots = [o for o in district["CityObjects"].values() if o["type"] == "LandUse"]
    assert [o["attributes"] for o in lots] == [single["CityObjects"]["lot"]["attributes"]]
    for key, plant in plants.items():
        other = district["CityObjects"][key]
        got, want = other["geometry"][0], plant["geometry"][0]
        assert got["template"] == want["template"]
        assert district["vertices"][got["boundaries"][0]] == single["vertices"][want["boundaries"][0]]
        assert np.allclose(got["transformationMatrix"], want["transformationMatrix"], rtol=5e-4, atol=0)
        for name, value in plant["attributes"].items():
            if isinstance(value, float):
                assert other["attributes"][name] == pytest.approx(value, abs=1e-3 + 1e-9)
            else:
                assert other["attributes"][name] == value


def test_inventory_csv_reads_back_with_units_and_a_dbh_from_the_crown(scene: Scene, exported: Path) -> None:
    table = pd.read_csv(exported / INVENTORY_FILE)
    assert tuple(table.columns) == COLUMNS and len(table) == len(scene)
    numeric = [c for c in COLUMNS if c not in ("tree_id", "species", "common_name", "class", "source")]
    assert all(c.endswith(("_m", "_deg", "_cm", "_kg")) for c in numeric)
    z = scene.z
    assert np.allclose(table["crown_width_ew_m"], 2 * z[:, 0], atol=1e-3)  # a: east–west
    assert np.allclose(table["crown_width_ns_m"], 2 * z[:, 1], atol=1e-3)  # b: north–south
    assert np.allclose(table["total_height_m"], z[:, 2], atol=1e-3)
    to_utm = pyproj.Transformer.from_crs(4326, scene.static.site.frame.epsg, always_xy=True)
    x, y = to_utm.transform(table["lon_deg"].to_numpy(), table["lat_deg"].to_numpy())
    assert np.allclose(x, table["x_m"], atol=0.01) and np.allclose(y, table["y_m"], atol=0.01)
    trees = table[table["class"] != "shrub"]
    assert (trees["dbh_cm"] > 0).all() and table.loc[table["class"] == "shrub", "dbh_cm"].isna().all()
    assert (table["biomass_kg"] > 0).all()
    grew = 0
    for _, group in trees.groupby("species"):
        ordered = group.assign(d=group["crown_width_ns_m"] + group["crown_width_ew_m"]).sort_values("d")
        assert (np.diff(ordered["dbh_cm"]) >= 0).all()
        grew += int((np.diff(ordered["dbh_cm"]) > 0).sum())
    assert grew > 0


def test_the_dbh_table_covers_every_tree_species_with_a_sane_exponent(scene: Scene) -> None:
    table = dbh_coefficients()
    lib = scene.static.library
    trees = {s.name for s in lib.species if s.cls != "shrub"}
    assert set(table) == trees
    for k, beta in table.values():
        assert 0.5 < beta < 2.0 and 0.5 < k < 10.0
    # a mature Norway maple (crown 14 m across) has a DBH of about half a metre
    k, beta = table["Acer platanoides"]
    assert 40 < k * 14.0**beta < 80


def test_geopackage_has_plants_and_crowns_in_the_utm_crs(scene: Scene, exported: Path) -> None:
    layers = dict(pyogrio.list_layers(exported / GPKG_FILE))
    assert layers == {"plants": "Point", "crowns": "Polygon"}
    plants = gpd.read_file(exported / GPKG_FILE, layer="plants")
    crowns = gpd.read_file(exported / GPKG_FILE, layer="crowns")
    epsg = scene.static.site.frame.epsg
    assert plants.crs.to_epsg() == epsg and crowns.crs.to_epsg() == epsg
    assert len(plants) == len(crowns) == len(scene)
    assert set(COLUMNS) <= set(plants.columns)
    assert np.allclose(plants.geometry.x, plants["x_m"]) and np.allclose(plants.geometry.y, plants["y_m"])
    ellipse = math.pi * crowns["crown_width_ns_m"] * crowns["crown_width_ew_m"] / 4
    inscribed = ELLIPSE_VERTICES / (2 * math.pi) * math.sin(2 * math.pi / ELLIPSE_VERTICES)
    assert np.allclose(crowns.area, ellipse * inscribed, rtol=1e-3)
    assert crowns.geometry.contains(plants.geometry).all()


def _indices(boundaries: object) -> list[int]:
    """Every vertex index of nested boundaries."""
    if isinstance(boundaries, list):
        return [i for b in boundaries for i in _indices(b)]
    assert isinstance(boundaries, int)
    return [boundaries]


#: Nesting depth of the boundaries of each geometry type (CityJSON 2.0 §3.2).
_DEPTH = {"MultiSurface": 3, "Solid": 4, "MultiSolid": 5, "GeometryInstance": 1}


def _depth(boundaries: object) -> int:
    return 1 + _depth(boundaries[0]) if isinstance(boundaries, list) else 0


#: cjio reads the file in a child process: importing it rewires the json module's float encoder
#: (``json.encoder.c_make_encoder = None``) for the whole process, which would round every number
#: later written as JSON in the test session to cjio's precision.
_CJIO_READ = """
import json, sys
from cjio.cityjson import CityJSON
with open(sys.argv[1], encoding="utf-8") as fh:
    model = CityJSON(file=fh)
kinds = [o["type"] for o in model.j["CityObjects"].values()]
print(json.dumps({"version": model.get_version(), "epsg": model.get_epsg(),
                  "vegetation": kinds.count("SolitaryVegetationObject")}))
"""


def test_cityjson_follows_the_2_0_rules_and_reads_in_cjio(scene: Scene, exported: Path) -> None:
    path = exported / CITYJSON_FILE
    read = subprocess.run(
        [sys.executable, "-c", _CJIO_READ, str(path)], capture_output=True, text=True, check=True
    )
    seen = json.loads(read.stdout)
    assert seen == {"version": "2.0", "epsg": scene.static.site.frame.epsg, "vegetation": len(scene)}
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["transform"]["scale"] == [SCALE_M] * 3
    vertices = np.asarray(doc["vertices"])
    assert vertices.dtype.kind == "i" and len(np.unique(vertices, axis=0)) == len(vertices)
    templates = doc["geometry-templates"]
    n_template_vertices = len(templates["vertices-templates"])
    types = [o["type"] for o in doc["CityObjects"].values()]
    assert types.count("SolitaryVegetationObject") == len(scene)
    assert types.count("LandUse") == 1 and types.count("Building") > 0
    assert len(templates["templates"]) == len(set(scene.species.tolist()))
    for template in templates["templates"]:
        assert template["type"] == "MultiSurface" and isinstance(template["lod"], str)
        assert max(_indices(template["boundaries"])) < n_template_vertices
    lib = scene.static.library
    for obj in doc["CityObjects"].values():
        for geom in obj["geometry"]:
            assert _depth(geom["boundaries"]) == _DEPTH[geom["type"]]
            assert max(_indices(geom["boundaries"])) < len(vertices)
            if geom["type"] == "GeometryInstance":
                assert 0 <= geom["template"] < len(templates["templates"])
                assert len(geom["transformationMatrix"]) == 16
            else:
                assert isinstance(geom["lod"], str)
                rings = [r for s in geom["boundaries"] for r in (s if geom["type"] == "MultiSurface" else [])]
                assert all(len(r) >= 3 and r[0] != r[-1] for r in rings)
    # a plant's instance: its template's top scaled by s_z is its height, at its position
    k = int(np.argmax(scene.z[:, 2]))
    plant = doc["CityObjects"][f"plant-{k + 1}"]
    geom = plant["geometry"][0]
    t = geom["template"]
    used = sorted(set(scene.species.tolist()))
    assert used[t] == scene.species[k]
    assert plant["attributes"]["species"] == lib.species[scene.species[k]].name
    faces = templates["templates"][t]["boundaries"]
    top = max(templates["vertices-templates"][i][2] for i in _indices(faces))
    assert top * geom["transformationMatrix"][10] == pytest.approx(scene.z[k, 2], abs=1e-3)
    anchor = vertices[geom["boundaries"][0]] * SCALE_M + np.asarray(doc["transform"]["translate"])
    assert np.allclose(anchor[:2], scene.xy_m[k] + scene.static.site.frame.origin_xy_m, atol=SCALE_M)
    assert plant["attributes"]["height"] == pytest.approx(scene.z[k, 2], abs=1e-3)
    trunk = lib.species[scene.species[k]].trunk_diameter_m * scene.scale[k, 0]
    assert plant["attributes"]["trunkDiameter"] == pytest.approx(trunk, abs=1e-3)


def test_export_command_writes_every_format_of_a_design_run(run: Path, tmp_path: Path) -> None:
    assert {p.name for p in (run / "exports").iterdir()} == EXPORT_FILES  # design writes them too
    out = tmp_path / "all"
    assert main(["export", str(run), "--format", "all", "--out", str(out), "-q"]) == 0
    assert {p.name for p in out.iterdir()} == EXPORT_FILES | {"manifest.json"}
    assert json.loads((out / "manifest.json").read_text())["command"] == "export"
    layout = json.loads((run / "layout.geojson").read_text())
    table = pd.read_csv(out / INVENTORY_FILE)
    assert len(table) == len(layout["features"])
    design = pd.read_csv(run / "exports" / INVENTORY_FILE)
    assert (table["species"] == design["species"]).all()
    assert np.allclose(table["total_height_m"], design["total_height_m"], atol=0.01)
    # one format into the same folder: the previous export run is replaced whole
    assert main(["export", str(run), "--format", "cdsm", "--out", str(out), "-q"]) == 0
    assert {p.name for p in out.iterdir()} == {CDSM_FILE, TDSM_FILE, "manifest.json"}


def test_every_export_format_is_a_cli_choice() -> None:
    for name in (*EXPORT_FORMATS, "all"):
        assert build_parser().parse_args(["export", "run", "--format", name, "--out", "x"]).format == name


@pytest.mark.parametrize(
    "args",
    [
        ["export", "{tmp}/no-such-run", "--out", "{tmp}/out"],
        ["export", "{tmp}", "--out", "{tmp}/out"],  # a folder that is not a run
        ["export", "{tmp}", "--format", "shapefile", "--out", "{tmp}/out"],
    ],
)
def test_export_bad_input_is_one_line_and_exit_2(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([a.format(tmp=tmp_path) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("greenscapes: error:") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_the_mapped_trees_of_a_real_park_export_with_their_tagged_species(tmp_path: Path) -> None:
    """``--prior existing`` on Kaisaniemen puisto: its 183 standing trees, the two tagged
    ``genus=Betula`` (``species=Pendula``, a mistagged epithet) as the library's Betula pendula at
    their mapped positions, in the inventory and the GeoPackage."""
    from greenscapes.pipeline.propose import ProposeRequest, make_proposals
    from tests.paths import OSM_DIR

    made = make_proposals(OSM_DIR / "helsinki_center.osm.pbf", "relation/6627217",
                          ProposeRequest(prompt="", prior="existing"), SiteConfig())  # fmt: skip
    scene = made.built[0].scene
    write_exports(scene, tmp_path, ("inventory", "gpkg"))
    table = pd.read_csv(tmp_path / INVENTORY_FILE)
    assert len(table) == 183 and (table["source"] == "existing").all()
    ox, oy = scene.static.site.frame.origin_xy_m
    tagged = [t for t in made.loaded.site.trees if t.genus == "Betula"]
    assert len(tagged) == 2
    for tree in tagged:
        at = np.hypot(table["x_m"] - (tree.x_m + ox), table["y_m"] - (tree.y_m + oy)) < 0.01
        assert at.sum() == 1
        assert table.loc[at, "species"].item() == "Betula pendula"
    points = gpd.read_file(tmp_path / GPKG_FILE, layer="plants")
    assert (points["species"] == "Betula pendula").sum() >= 2
