"""``greenscapes propose`` end to end: outputs, determinism, sketches, boxes, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from greenscapes.cli import main
from greenscapes.layout.extract import extract_instances
from greenscapes.plants.species import PLANT_CLASSES

OUTPUTS = {
    "proposal.png",
    "proposal_overlay.png",
    "instances.geojson",
    "viewpoints.geojson",
    "proposal.json",
    "site.png",
    "site_map.png",
    "site.json",
    "manifest.json",
    "layout.geojson",
    "scene.glb",
    "repair.json",
}


@pytest.fixture(scope="module")
def formal(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("p") / "formal"
    assert main(["propose", "--prompt", "formal, with allées", "--seed", "3", "--out", str(out), "-q"]) == 0
    return out


def test_outputs_and_record(formal: Path) -> None:
    assert {p.name for p in formal.iterdir()} >= OUTPUTS
    record = json.loads((formal / "proposal.json").read_text())
    assert record["style"]["name"] == "formal" and record["seed"] == 3
    assert set(record["style_descriptors"]) == {"orientation_entropy", "linearity_pct"}
    instances = json.loads((formal / "instances.geojson").read_text())["features"]
    assert sum(record["counts"].values()) == len(instances) > 10
    for f in instances:
        assert f["geometry"]["type"] == "Point" and f["properties"]["source"] == "style:formal"
        assert (
            f["properties"]["class"] in ("large_tree", "small_tree", "shrub")
            and f["properties"]["radius_m"] > 0
        )
    views = json.loads((formal / "viewpoints.geojson").read_text())["features"]
    assert len(views) == 8 and all(0 <= v["properties"]["azimuth_deg"] < 360 for v in views)


def test_instances_stand_on_editable_grass(formal: Path) -> None:
    site = json.loads((formal / "site.json").read_text())
    editable = np.asarray(Image.open(formal / "mask_editable.png")) > 0
    t = site["transform"]
    x0, y0 = site["origin_utm_m"]
    import pyproj

    tr = pyproj.Transformer.from_crs(4326, site["crs"], always_xy=True)
    for f in json.loads((formal / "instances.geojson").read_text())["features"]:
        x, y = tr.transform(*f["geometry"]["coordinates"])
        u = t[0] * (x - x0) + t[1] * (y - y0) + t[2]
        v = t[3] * (x - x0) + t[4] * (y - y0) + t[5]
        assert editable[int(v), int(u)]


def test_same_seed_byte_identical(formal: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    assert main(["propose", "--prompt", "formal, with allées", "--seed", "3", "--out", str(again), "-q"]) == 0
    for name in OUTPUTS | {"site.geojson"}:
        assert (again / name).read_bytes() == (formal / name).read_bytes(), name
    other = tmp_path / "other"
    assert main(["propose", "--prompt", "formal, with allées", "--seed", "4", "--out", str(other), "-q"]) == 0
    assert (other / "proposal.png").read_bytes() != (formal / "proposal.png").read_bytes()


def test_sketch_round_trip(formal: Path, tmp_path: Path) -> None:
    """A drawing in the palette on site.png is extracted like the engine's own image."""
    out = tmp_path / "sketch"
    assert main(["propose", "--sketch", str(formal / "proposal.png"), "--out", str(out), "-q"]) == 0
    a = json.loads((formal / "proposal.json").read_text())
    b = json.loads((out / "proposal.json").read_text())
    assert b["counts"] == a["counts"] and b["source"] == "sketch:proposal.png" and b["style"] is None


def test_boxes_input(formal: Path, tmp_path: Path) -> None:
    image = np.asarray(Image.open(formal / "proposal.png"))
    found = extract_instances(image)
    rows, cols = image.shape[:2]
    boxes = [
        {
            "box_2d": [
                round(1000 * (v - r) / rows),
                round(1000 * (u - r) / cols),
                round(1000 * (v + r) / rows),
                round(1000 * (u + r) / cols),
            ],
            "label": ["large_tree", "small_tree", "shrub"][c],
        }
        for c, (u, v), r in zip(found.cls, found.uv_px, found.radius_px, strict=True)
    ]
    path = tmp_path / "boxes.json"
    path.write_text(json.dumps(boxes))
    out = tmp_path / "boxes"
    assert main(["propose", "--boxes", str(path), "--out", str(out), "-q"]) == 0
    record = json.loads((out / "proposal.json").read_text())
    # every box is a crown of the engine's image, all on grass: the counts are the extracted ones
    assert record["dropped_off_grass"] == 0
    assert record["counts"] == dict(
        zip(PLANT_CLASSES, np.bincount(found.cls, minlength=3).tolist(), strict=True)
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--sketch", "missing.png"], "cannot read the sketch"),
        (["--boxes", "missing.json"], "missing.json"),
        ([], "give --prompt"),
        (["--prompt", "formal", "--mix", "oak=1"], "--mix"),
        (["--prompt", "formal", "--density", "-1"], "--density"),
    ],
)
def test_bad_input(args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(["propose", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and not out.exists()


def test_sketch_of_the_wrong_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "small.png"
    Image.fromarray(np.zeros((10, 10, 3), np.uint8)).save(png)
    assert main(["propose", "--sketch", str(png), "--out", str(tmp_path / "o")]) == 2
    assert "site raster is" in capsys.readouterr().err


def test_styles_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["styles"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 17 and lines[0].startswith("formal")
