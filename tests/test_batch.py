"""greenscapes batch: lot selection, seeds, a placement batch of a few Helsinki lots on a real
LocalCluster, its merged outputs and instanced scene, resume, a killed worker, bad input."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import rasterio
import shapely
import trimesh

from greenscapes.batch.city_scene import CITY_TRIANGLES, INSTANCING
from greenscapes.batch.keys import RECORD_FILE, lot_seed
from greenscapes.batch.lots import LotQuery, district_frame, parse_bbox, select_lots
from greenscapes.batch.runner import ClusterSpec, run_batch
from greenscapes.batch.task import BatchRequest
from greenscapes.cli import main
from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError, InputError
from greenscapes.layout.repair import RepairField, Standing, violations
from greenscapes.pipeline.site import load_site
from greenscapes.site.geojson import load_json
from greenscapes.site.read import read_features
from tests.paths import HELSINKI

pytestmark = pytest.mark.skipif(
    not HELSINKI.exists(), reason="needs ../shared/data/osm/helsinki_center.osm.pbf"
)

#: Eight small grass lots east of the Esplanadi (about 0.1 ha each).
BBOX = "24.9485,60.1705,24.9530,60.1742"
#: Two lots north of Kaisaniemi, one of them with 1 m² of grass: it fails.
FAILING_BBOX = "24.9420,60.1760,24.9460,60.1775"
LOTS = "leisure=park,leisure=garden,landuse=grass"
PROMPT = "shrub borders along the paths"
CONFIG = SiteConfig(margin_m=20.0, resolution_m=0.5)
MERGED = ("summary.csv", "layout.geojson", "scene.glb", "city_map.png", "exports/inventory.csv",
          "exports/plants.gpkg", "exports/cdsm.tif", "exports/tdsm.tif",
          "exports/scene.city.json")  # fmt: skip


def _batch(out: Path, bbox: str = BBOX, cluster: ClusterSpec | None = None, min_area: float = 500.0) -> dict:
    query = LotQuery.parse(LOTS, bbox, min_area)
    return run_batch(HELSINKI, query, BatchRequest(PROMPT, refine=False), out, CONFIG,
                     cluster or ClusterSpec(workers=2))  # fmt: skip


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "summary.csv").open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _without_wall_time(out: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(out)]


def _merged_bytes(out: Path) -> dict[str, bytes]:
    """The merged outputs, summary.csv without its wall_s column (a measurement)."""
    files = {name: (out / name).read_bytes() for name in MERGED if name != "summary.csv"}
    files["summary.csv"] = json.dumps(_without_wall_time(out)).encode()
    return files


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("batch") / "district"
    return out, _batch(out)


def test_lot_seed_is_stable_across_processes_and_lots() -> None:
    code = "from greenscapes.batch.keys import lot_seed; print(lot_seed('way/28238099', 3))"
    env = os.environ | {"PYTHONHASHSEED": "12345", "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert int(other.stdout) == lot_seed("way/28238099", 3)
    assert lot_seed("way/28238099", 3) != lot_seed("way/28238099", 4) != lot_seed("way/28238098", 3)
    assert 0 <= lot_seed("relation/1", 0) < 1 << 63


def test_selection_skips_lots_nested_in_larger_ones_and_honours_bbox_and_area() -> None:
    read = read_features(HELSINKI)
    every = select_lots(read, LotQuery.parse(LOTS, None, 500.0))
    by_id = {c.lot_id: c for c in every}
    assert len(every) == 40 and all(c.area_m2 >= 500 for c in every)
    # the botanic garden lies inside Kaisaniemen puisto: designing both would plant it twice
    assert by_id["way/122869882"].skipped == "within relation/6627217, a larger lot of this batch"
    assert by_id["relation/6627217"].skipped is None
    assert [c.lot_id for c in every] == sorted(by_id, key=lambda i: (i.split("/")[0], int(i.split("/")[1])))
    boxed = select_lots(read, LotQuery.parse(LOTS, BBOX, 500.0))
    assert len(boxed) == 8 and {c.lot_id for c in boxed} < set(by_id)
    with pytest.raises(InputError, match="no lot matches"):
        select_lots(read, LotQuery.parse(LOTS, BBOX, 1e6))
    with pytest.raises(InputError, match="no lot matches"):
        select_lots(read, LotQuery.parse("leisure=stadium", None, 0.0))


@pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "25,60,24,61", "24,61,25,60", "0,0,200,1", "nan,0,1,1"])
def test_bad_bbox_is_a_config_error(text: str) -> None:
    with pytest.raises(ConfigError, match="--bbox"):
        parse_bbox(text)


def test_placement_batch_writes_every_lot_and_the_merged_outputs(clean: tuple[Path, dict]) -> None:
    out, result = clean
    rows = _rows(out)
    assert result["done"] == len(rows) == 8 and result["failed"] == result["skipped"] == 0
    assert [r["lot_id"] for r in rows] == sorted(
        (r["lot_id"] for r in rows), key=lambda i: int(i.split("/")[1])
    )
    plants = sum(int(r["plants"]) for r in rows)
    assert plants > 50 and all(r["infeasible"] == "0" for r in rows)
    assert all(
        int(r["plants"]) == sum(int(r[c]) for c in ("large_tree", "small_tree", "shrub")) for r in rows
    )
    layout = load_json(out / "layout.geojson")
    design = [f for f in layout["features"] if f["properties"]["source"] == "design"]
    assert len(design) == plants == result["plants"] - sum(int(r["standing_trees"]) for r in rows)
    assert layout["greenscapes_batch"]["lots"] == [r["lot_id"] for r in rows]
    with (out / "exports" / "inventory.csv").open(encoding="utf-8") as fh:
        inventory = list(csv.DictReader(fh))
    assert len(inventory) == len(layout["features"]) and [int(r["tree_id"]) for r in inventory][-1] == len(
        inventory
    )
    assert (out / "city_map.png").stat().st_size > 10_000
    for row in rows:  # every lot folder: its layout, record and exports; its plants pass the validator
        folder = out / "lots" / row["lot_id"].replace("/", "-")
        assert {"layout.geojson", "metrics.json", "manifest.json", RECORD_FILE} <= {
            p.name for p in folder.iterdir()
        }
        assert (folder / "exports" / "inventory.csv").is_file()


def test_lot_plants_pass_the_repair_validator_when_read_back(clean: tuple[Path, dict]) -> None:
    """Read back from layout.geojson (7 decimals: about 1 cm), the plants break no footprint or
    spacing rule (radii 2 cm smaller) and every centre lies within 2 cm of the planting mask (a
    pushed centre may sit at a pixel's edge, and the rounding moves it across)."""
    out, _ = clean
    row = max(_rows(out), key=lambda r: int(r["plants"]))
    layout = load_json(out / "lots" / row["lot_id"].replace("/", "-") / "layout.geojson")
    loaded = load_site(HELSINKI, row["lot_id"], CONFIG)
    field = RepairField.from_masks(loaded.masks)
    props = [f["properties"] for f in layout["features"]]
    lonlat = np.array([f["geometry"]["coordinates"] for f in layout["features"]])
    xy = loaded.site.frame.lonlat_to_local(lonlat[:, 0], lonlat[:, 1])
    radius = np.array([0.5 * (p["crown_radius_a_m"] + p["crown_radius_b_m"]) for p in props]) - 0.02
    cls = np.array([["large_tree", "small_tree", "shrub"].index(p["class"]) for p in props])
    new = np.array([p["source"] == "design" for p in props])
    bad = violations(
        xy[new], radius[new], cls[new], field, standing=Standing(xy[~new], radius[~new], cls[~new])
    )
    assert new.sum() == int(row["plants"]) > 20
    assert set(bad) <= {"", "centre not plantable"}
    off = xy[new][bad == "centre not plantable"]
    nudged = [field.plantable(off + d) for d in 0.02 * np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])]
    assert np.logical_or.reduce(nudged).all() if len(off) else True


def _glb_json(path: Path) -> tuple[dict[str, Any], bytes]:
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<III", data)
    assert (magic, version, length) == (0x46546C67, 2, len(data))
    n, kind = struct.unpack_from("<II", data, 12)
    assert kind == 0x4E4F534A
    binary = data[20 + n + 8 :]
    return json.loads(data[20 : 20 + n]), binary


def test_city_scene_instances_one_light_mesh_per_species(clean: tuple[Path, dict], tmp_path: Path) -> None:
    out, result = clean
    document, binary = _glb_json(out / "scene.glb")
    assert document["extensionsRequired"] == [INSTANCING]
    plants = [n for n in document["nodes"] if "extensions" in n]
    species = {f["properties"]["species"] for f in load_json(out / "layout.geojson")["features"]}
    assert len(plants) == len(species)
    counts = [document["accessors"][n["extensions"][INSTANCING]["attributes"]["TRANSLATION"]]["count"]
              for n in plants]  # fmt: skip
    assert sum(counts) == result["plants"]
    for node in plants:
        indices = document["accessors"][document["meshes"][node["mesh"]]["primitives"][0]["indices"]]
        assert indices["count"] // 3 <= CITY_TRIANGLES
    assert len(binary) == document["buffers"][0]["byteLength"]
    assert (out / "scene.glb").stat().st_size < 200 * 1024 + 30 * result["plants"]
    scene = trimesh.load(out / "scene.glb", force="scene")  # a glTF reader takes the file
    assert "lots" in scene.geometry
    if os.environ.get("GREENSCAPES_GLTF_VALIDATOR"):
        from tests.test_gltf import _validator_report

        report = _validator_report(out / "scene.glb", tmp_path)
        assert report["numErrors"] == 0, report["messages"]


def test_district_rasters_and_cityjson_hold_every_plant_of_the_inventory(clean: tuple[Path, dict]) -> None:
    """The CDSM/TDSM on 1 m pixels in the district frame's UTM zone cover every designed lot; at each
    plant's centre pixel the CDSM is at least its top minus the drop h·(1 − √(1 − (δ/min(a, b))²)) of the
    crown over δ = r/√2 (half a pixel diagonal: the farthest a pixel centre lies from the plant's),
    for crowns wider than δ (another crown can only raise it), and nowhere above the tallest top.
    The CityJSON reads in cjio with one SolitaryVegetationObject per plant and one LandUse per lot."""
    from tests.test_exports import _CJIO_READ

    out, _ = clean
    exports = out / "exports"
    choices = select_lots(read_features(HELSINKI), LotQuery.parse(LOTS, BBOX, 500.0))
    frame = district_frame([c.feature.geometry for c in choices])
    done = [r["lot_id"] for r in _rows(out) if r["status"] == "done"]
    inventory = pd.read_csv(exports / "inventory.csv")
    with rasterio.open(exports / "cdsm.tif") as cdsm_file, rasterio.open(exports / "tdsm.tif") as tdsm_file:
        assert cdsm_file.crs.to_epsg() == tdsm_file.crs.to_epsg() == frame.epsg
        assert cdsm_file.transform == tdsm_file.transform and cdsm_file.shape == tdsm_file.shape
        assert cdsm_file.res == (1.0, 1.0) and cdsm_file.dtypes == ("float32",) and cdsm_file.nodata is None
        lots = frame.to_local(
            np.array([c.feature.geometry for c in choices if c.lot_id in done], dtype=object)
        )
        x0, y0, x1, y1 = shapely.total_bounds(lots) + np.tile(frame.origin_xy_m, 2)
        left, bottom, right, top = cdsm_file.bounds
        assert left <= x0 and bottom <= y0 and right >= x1 and top >= y1
        cdsm, tdsm = cdsm_file.read(1), tdsm_file.read(1)
        xy = inventory["x_m"].to_numpy(), inventory["y_m"].to_numpy()
        rows, cols = np.asarray(rasterio.transform.rowcol(cdsm_file.transform, *xy))
    t, base = inventory["total_height_m"].to_numpy(), inventory["crown_base_height_m"].to_numpy()
    half = 0.5 * (t - base)
    radius = 0.5 * np.minimum(inventory["crown_width_ew_m"], inventory["crown_width_ns_m"]).to_numpy()
    delta = 1.0 / np.sqrt(2.0)
    wide = radius > delta
    drop = half[wide] * (1.0 - np.sqrt(1.0 - (delta / radius[wide]) ** 2))
    assert wide.sum() > 0.9 * len(inventory)
    assert (cdsm[rows, cols][wide] >= t[wide] - drop - 1e-4).all()
    assert cdsm.max() <= t.max() + 1e-4 and cdsm.max() >= (t[wide] - drop).max() - 1e-4
    assert (tdsm[cdsm == 0] == 0).all() and (tdsm <= cdsm).all()
    bases = np.unique(tdsm[cdsm > 0])  # each a plant's crown base (float32)
    assert (np.abs(bases[:, None] - base[None, :]).min(axis=1) <= 1e-5).all()
    path = exports / "scene.city.json"
    read = subprocess.run(
        [sys.executable, "-c", _CJIO_READ, str(path)], capture_output=True, text=True, check=True
    )
    assert json.loads(read.stdout) == {"version": "2.0", "epsg": frame.epsg, "vegetation": len(inventory)}
    objects = load_json(path)["CityObjects"]
    plants = {k: o for k, o in objects.items() if o["type"] == "SolitaryVegetationObject"}
    assert list(plants) == [f"plant-{i}" for i in inventory["tree_id"]]
    assert [p["attributes"]["species"] for p in plants.values()] == inventory["species"].tolist()
    assert [p["attributes"]["height"] for p in plants.values()] == inventory["total_height_m"].tolist()
    assert [o["attributes"]["osm_id"] for o in objects.values() if o["type"] == "LandUse"] == done


def test_rerun_skips_finished_lots_and_rebuilds_the_same_outputs(
    clean: tuple[Path, dict], tmp_path: Path
) -> None:
    first, _ = clean
    out = tmp_path / "district"
    shutil.copytree(first, out)
    before = _merged_bytes(out)
    again = _batch(out)
    assert again["designed"] == 0 and again["resumed"] == 8
    assert _merged_bytes(out) == before
    # a lot whose record is gone, and one whose file was truncated, are designed again
    folders = sorted((out / "lots").iterdir())
    (folders[0] / RECORD_FILE).unlink()
    (folders[1] / "layout.geojson").write_text("{}", encoding="utf-8")
    third = _batch(out)
    assert third["designed"] == 2 and third["resumed"] == 6
    assert _merged_bytes(out) == before


def test_a_killed_worker_changes_nothing(clean: tuple[Path, dict], tmp_path: Path) -> None:
    from distributed import Client, LocalCluster

    first, _ = clean
    out = tmp_path / "district"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as watcher:  # fmt: skip
        done: dict[str, Any] = {}
        runner = threading.Thread(
            target=lambda: done.update(_batch(out, cluster=ClusterSpec(cluster.scheduler_address)))
        )
        runner.start()
        killed = None
        deadline = time.monotonic() + 60
        while killed is None and runner.is_alive() and time.monotonic() < deadline:
            busy = [
                w
                for w, keys in watcher.processing().items()
                if any(str(k).startswith("greenscapes-") for k in keys)
            ]
            if busy:
                pids = watcher.run(os.getpid, workers=busy[:1])
                killed = pids[busy[0]]
                os.kill(killed, signal.SIGKILL)
            time.sleep(0.005)
        runner.join(timeout=120)
    assert killed is not None, "no lot was running to kill"
    assert done["done"] == 8 and done["failed"] == 0
    assert _merged_bytes(out) == _merged_bytes(first)
    assert not [p for p in (out / "lots").iterdir() if p.name.startswith(".")]  # no staging left


def test_failing_lot_is_recorded_and_the_batch_goes_on(tmp_path: Path) -> None:
    out = tmp_path / "district"
    result = _batch(out, FAILING_BBOX, ClusterSpec(workers=1))
    rows = {r["lot_id"]: r for r in _rows(out)}
    assert result["done"] == 1 and result["failed"] == 1
    assert rows["way/586357279"]["status"] == "failed"
    assert "has no plantable grass" in rows["way/586357279"]["reason"]
    assert "\n" not in rows["way/586357279"]["reason"]
    assert rows["way/586357277"]["status"] == "done" and int(rows["way/586357277"]["plants"]) > 0


def _cli_error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(["batch", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("greenscapes: error:")
    return err


def test_bad_input_is_one_line_and_writes_nothing(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "out"
    base = ["--prompt", PROMPT, "--no-refine", "--out", str(out), "-q"]
    assert "nowhere.pbf: no such file" in _cli_error(capsys, str(tmp_path / "nowhere.pbf"), *base)
    assert "--bbox" in _cli_error(capsys, str(HELSINKI), "--bbox", "1,2,3", *base)
    assert "--preset 'nope'" in _cli_error(capsys, str(HELSINKI), "--prompt", PROMPT, "--preset", "nope",
                                           "--out", str(out))  # fmt: skip
    assert "no lot matches" in _cli_error(capsys, str(HELSINKI), "--lots", "leisure=stadium", *base)
    assert "cannot reach the Dask scheduler" in _cli_error(capsys, str(HELSINKI), "--scheduler",
                                                          "tcp://127.0.0.1:9", "--bbox", BBOX,
                                                          *base)  # fmt: skip
    assert "--map-metric" in _cli_error(capsys, str(HELSINKI), "--map-metric", "beauty", *base)
    assert not out.exists()
    afile = tmp_path / "afile"
    afile.write_text("x", encoding="utf-8")
    assert "is not a directory" in _cli_error(capsys, str(HELSINKI), "--prompt", PROMPT, "--out", str(afile))
    assert afile.read_text(encoding="utf-8") == "x"


def test_without_dask_batch_says_so(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.setitem(sys.modules, "distributed", None)
    err = _cli_error(capsys, str(HELSINKI), "--prompt", PROMPT, "--out", str(tmp_path / "out"))
    assert "pip install 'greenscapes[dask]'" in err
