"""Done-when of the repair: zero infeasible instances after repair on every shared OSM file and
every style (extraction included), and the propose command's scene outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import shape

from greenscapes.cli import main
from greenscapes.config import SiteConfig
from greenscapes.layout.extract import extract_instances
from greenscapes.layout.procedural import propose
from greenscapes.layout.repair import RepairField, repair, violations
from greenscapes.layout.styles import STYLE_ORDER, load_styles
from greenscapes.pipeline import load_site
from greenscapes.site.raster import conditioning_image
from tests.paths import OSM_DIR


@pytest.mark.parametrize("path", sorted(OSM_DIR.iterdir()), ids=lambda p: p.name)
def test_no_infeasible_instance_after_repair(path: Path) -> None:
    loaded = load_site(path, None, SiteConfig())
    masks = loaded.masks
    ctx, base, field = (
        loaded.context(),
        conditioning_image(masks),
        RepairField.from_masks(masks),
    )
    total = 0
    for name in STYLE_ORDER:
        image = propose(ctx, base, load_styles()[name], seed=0).image
        found = extract_instances(image, unknown=~masks.editable)
        xy, radius = found.xy_m(masks.grid), found.radius_m(masks.grid)
        fixed = repair(xy, radius, found.cls, field)
        kept = fixed.kept
        assert not any(violations(fixed.xy_m[kept], radius[kept], found.cls[kept], field)), name
        assert np.all(fixed.moved_m[fixed.status == "kept"] == 0)
        total += int(kept.sum())
    assert total > 17


def test_propose_writes_the_feasible_scene(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert main(["propose", "--prompt", "picturesque clumps and open lawns", "--out", str(out), "-q"]) == 0
    summary = json.loads((out / "repair.json").read_text())
    assert summary["kept"] + summary["moved"] + summary["discarded"] == len(summary["instances"])
    layout = json.loads((out / "layout.geojson").read_text())
    record = json.loads((out / "proposal.json").read_text())
    assert len(layout["features"]) == record["scene_instances"] == summary["kept"] + summary["moved"]
    keys = {"class", "species", "crown_radius_a_m", "crown_radius_b_m", "height_m", "biomass_kg"}
    for f in layout["features"]:
        assert keys <= set(f["properties"]) and f["properties"]["biomass_kg"] > 0
        geom = shape(f["geometry"])
        assert geom.geom_type == "Point" and -180 <= geom.x <= 180 and -90 <= geom.y <= 90
    lot = next(shape(f["geometry"]) for f in json.loads((out / "site.geojson").read_text())["features"]
               if f["properties"]["class"] == "lot")  # fmt: skip
    assert all(
        lot.buffer(1e-5).contains(shapely.Point(f["geometry"]["coordinates"])) for f in layout["features"]
    )
    assert (out / "scene.glb").stat().st_size > 10_000


def test_propose_from_the_existing_trees(tmp_path: Path) -> None:
    out = tmp_path / "e"
    helsinki = OSM_DIR / "helsinki_center.osm.pbf"
    assert main(["propose", str(helsinki), "--lot", "relation/6627217", "--prior", "existing",
                 "--out", str(out), "-q"]) == 0  # fmt: skip
    record = json.loads((out / "proposal.json").read_text())
    assert record["source"] == "existing:osm" and record["scene_instances"] > 20
    layout = json.loads((out / "layout.geojson").read_text())["features"]
    assert any(f["properties"]["species"].startswith(("Tilia", "Acer", "Ulmus", "Quercus")) for f in layout)
