"""The lot's mapped trees: kept standing by default (drawn, scored, never planted over), removed,
or ignored; the repair around standing trees."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import shapely
from scipy.ndimage import distance_transform_edt

from greenscapes.cli import main
from greenscapes.config import SiteConfig
from greenscapes.layout.existing import TREE_ROW_SPACING_M
from greenscapes.layout.repair import DEFAULT_SPACING_FACTOR, RepairField, Standing, repair, violations
from greenscapes.pipeline import load_site
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.raster import PALETTE_RGB, conditioning_image
from tests.paths import OSM_DIR

LONDON = OSM_DIR / "london_moorgate.osm.pbf"
FINSBURY = "way/23105395"  # Finsbury Circus Gardens: 11 tree nodes and a ring tree row inside


def _points(layout: Path) -> list[dict]:
    return json.loads(layout.read_text())["features"]


def test_standing_trees_of_finsbury_circus() -> None:
    loaded = load_site(LONDON, FINSBURY, SiteConfig())
    site, trees = loaded.site, loaded.existing
    nodes = [t for t in site.trees if site.lot.covers(shapely.Point(t.x_m, t.y_m))]
    assert len(nodes) == 11
    row = site.regions_of("tree_row")[0].geometry.intersection(site.lot)
    n_row = len(trees) - 11
    assert abs(n_row - row.length / TREE_ROW_SPACING_M) <= 2  # one tree every 8 m, where no node stands
    assert all(site.lot.covers(shapely.Point(x, y)) for x, y in trees.xy_m)
    # every kept crown is taken out of the editable and planting masks, and drawn in its colour
    grid, masks = loaded.masks.grid, loaded.masks
    assert not grid.lookup(masks.editable, trees.xy_m, True).any()
    assert not grid.lookup(masks.planting, trees.xy_m, True).any()
    image = conditioning_image(masks)
    rows, cols = grid.pixel_index(trees.xy_m)
    assert (image[rows, cols] == PALETTE_RGB["existing_tree"]).all()
    # remove: the same trees are known, but the ground is plantable and nothing is drawn
    removed = load_site(LONDON, FINSBURY, SiteConfig(existing_trees="remove"))
    assert len(removed.existing) == len(trees) and len(removed.kept) == 0
    assert not removed.masks.standing.any() and removed.masks.planting.sum() > masks.planting.sum()
    assert len(load_site(LONDON, FINSBURY, SiteConfig(existing_trees="ignore")).existing) == 0


def test_propose_keeps_the_mapped_trees_and_plants_clear_of_them(tmp_path: Path) -> None:
    out = tmp_path / "fin"
    args = ["propose", str(LONDON), "--lot", FINSBURY, "--prompt", "picturesque clumps and open lawns"]
    assert main([*args, "--out", str(out), "-q"]) == 0
    points = _points(out / "layout.geojson")
    standing = [p for p in points if p["properties"]["source"] == "existing"]
    new = [p for p in points if p["properties"]["source"] == "design"]
    loaded = load_site(LONDON, FINSBURY, SiteConfig())
    assert len(standing) == len(loaded.existing) and new
    frame = loaded.site.frame

    def arrays(pts: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lonlat = np.array([p["geometry"]["coordinates"] for p in pts])
        xy = frame.lonlat_to_local(lonlat[:, 0], lonlat[:, 1])
        r = np.array([0.5 * (p["properties"]["crown_radius_a_m"] + p["properties"]["crown_radius_b_m"])
                      for p in pts])  # fmt: skip
        c = np.array([PLANT_CLASSES.index(p["properties"]["class"]) for p in pts])
        return xy, r, c

    sxy, sr, sc = arrays(standing)
    assert np.allclose(sxy, loaded.existing.xy_m, atol=0.02)
    xy, r, c = arrays(new)
    field = RepairField.from_masks(loaded.masks)
    # the new plants keep the spacing rule to the standing trees (and the scaled sizes are the
    # scene's, within the scale clamp, so check with the repaired radii of repair.json's input)
    assert (violations(xy, r, c, field, standing=Standing(sxy, sr, sc)) == "").all()
    trunk_gap = np.hypot(*(xy[:, None, :] - sxy[None]).transpose(2, 0, 1)).min()
    assert trunk_gap >= 4.0, trunk_gap  # nothing planted on top of a standing tree
    record = json.loads((out / "proposal.json").read_text())["existing_trees"]
    assert record["mode"] == "keep" and record["in_scene"] == len(standing)


def test_existing_remove_and_ignore_leave_them_out_of_the_scene(tmp_path: Path) -> None:
    for mode in ("remove", "ignore"):
        out = tmp_path / mode
        args = ["propose", str(LONDON), "--lot", FINSBURY, "--prompt", "woodland", "--existing", mode]
        assert main([*args, "--out", str(out), "-q"]) == 0
        assert all(p["properties"]["source"] == "design" for p in _points(out / "layout.geojson"))
        record = json.loads((out / "proposal.json").read_text())["existing_trees"]
        assert record["mode"] == mode and record["in_scene"] == 0


def test_prior_existing_is_the_standing_trees_alone(tmp_path: Path) -> None:
    out = tmp_path / "prior"
    assert (
        main(["propose", str(LONDON), "--lot", FINSBURY, "--prior", "existing", "--out", str(out), "-q"]) == 0
    )
    points = _points(out / "layout.geojson")
    assert points and all(p["properties"]["source"] == "existing" for p in points)


def test_repair_pushes_new_plants_off_a_standing_tree_which_never_moves() -> None:
    loaded = load_site(None, None, SiteConfig())
    field = RepairField.from_masks(loaded.masks)
    # a standing tree at the planting pixel farthest from every obstacle, a new tree 1 m from its
    # trunk and a shrub 6 m away
    depth = distance_transform_edt(loaded.masks.planting)
    row, col = np.unravel_index(np.argmax(depth), depth.shape)
    assert depth[row, col] * loaded.masks.grid.resolution_m > 8.0
    centre = loaded.masks.grid.pixel_to_world_xy(np.array([[col + 0.5, row + 0.5]]))[0]
    standing = Standing(centre[None], np.array([4.0]), np.array([0]))
    xy = centre + np.array([[1.0, 0.0], [0.0, -6.0]])
    radius, cls = np.array([3.0, 1.0]), np.array([0, 2])
    fixed = repair(xy, radius, cls, field, standing=standing)
    assert fixed.kept.all() and fixed.status.tolist() == ["moved", "kept"]
    # pushed along x away from the trunk, by the whole of D − d: the standing tree does not move
    s = DEFAULT_SPACING_FACTOR[("large_tree", "large_tree")]
    assert np.linalg.norm(fixed.xy_m[0] - centre) >= s * (4.0 + 3.0) - 1e-6
    assert fixed.xy_m[0, 0] > centre[0]
    assert (violations(fixed.xy_m, radius, cls, field, standing=standing) == "").all()
    assert (violations(fixed.xy_m, radius, cls, field) == "").all()
    # a layout feasible around the standing trees comes back unchanged (idempotence)
    assert (repair(fixed.xy_m, radius, cls, field, standing=standing).status == "kept").all()
    # and without the standing tree the first one would not have been moved
    assert repair(xy, radius, cls, field).status.tolist() == ["kept", "kept"]


def test_standing_trees_in_conflict_with_each_other_are_not_violations() -> None:
    loaded = load_site(None, None, SiteConfig())
    field = RepairField.from_masks(loaded.masks)
    rows, cols = np.where(loaded.masks.planting)
    p = loaded.masks.grid.pixel_to_world_xy(np.array([[cols[0] + 0.5, rows[0] + 0.5]]))[0]
    standing = Standing(p + np.array([[0.0, 0.0], [0.5, 0.0]]), np.array([5.0, 5.0]), np.array([0, 0]))
    far = np.array([[1e3, 1e3]])
    assert violations(far, np.array([1.0]), np.array([2]), field, standing=standing).tolist() == [
        "outside raster"
    ]
    assert (
        violations(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), field, standing=standing).size == 0
    )


def test_prior_existing_refines_the_mapped_trees_that_keep_the_rules() -> None:
    """``design --prior existing`` refines the mapped trees (the paper's real park), checked on the lot
    without their crowns carved out: those that keep every repair rule as they stand become design
    plants, the rest stay standing, each for a rule it breaks; the encoding then has a dimension."""
    from greenscapes.optimize.encoding import Encoding
    from greenscapes.pipeline.propose import ProposeRequest, make_proposals
    from greenscapes.pipeline.scenes import standing_as_design

    made = make_proposals(LONDON, FINSBURY, ProposeRequest("", prior="existing"), SiteConfig())
    scene = made.built[0].scene
    assert scene.existing.all()
    refined, field = standing_as_design(scene, made.loaded)
    design, kept = ~refined.existing, refined.existing
    r = scene.crown_radius_m()
    assert design.sum() >= 5, design.sum()
    standing = Standing(scene.xy_m[kept], r[kept], scene.cls[kept])
    bad = violations(scene.xy_m[design], r[design], scene.cls[design], field, standing=standing)
    assert (bad == "").all()
    if kept.any():  # each tree left standing breaks a rule beside the design trees
        alone = violations(scene.xy_m, r, scene.cls, field)
        assert (alone[kept] != "").all()
    # the carved masks would have refused every one of them: their own crowns are not plantable
    assert (violations(scene.xy_m, r, scene.cls, RepairField.from_masks(made.loaded.masks)) != "").all()
    assert Encoding.of(refined, field).dimension > 0
