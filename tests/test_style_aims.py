"""Every style that states ``[aims]`` lands inside them on every shared site (its default proposal,
two seeds, the lot's mapped trees removed so that the layout is the style's alone), and the
irregularity of a style moves its plants as stated."""

from __future__ import annotations

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.layout.context import main_axis
from greenscapes.layout.styles import Irregularity, load_styles
from greenscapes.pipeline import load_site, style_scene
from greenscapes.sim.style_metrics import layout_descriptors

from .paths import OSM_DIR as OSM

SITES = {
    "demo": (None, None),
    "kaisaniemi": (OSM / "helsinki_center.osm.pbf", "relation/6627217"),
    "esplanadi": (OSM / "helsinki_center.osm.pbf", "way/28328802"),
    "monaco": (OSM / "monaco.osm.pbf", None),
    "finsbury": (OSM / "london_moorgate.osm.pbf", "way/23105395"),
}
AIMED = [name for name, style in load_styles().items() if style.aims]


def test_the_main_styles_state_their_aims() -> None:
    assert {"formal", "picturesque", "woodland", "modernist", "infrastructural"} <= set(AIMED)


@pytest.mark.parametrize("site", ["esplanadi", "kaisaniemi"])
def test_formal_is_mirrored_about_a_straight_main_path(site: str) -> None:
    """Where the lot has a straight main path the formal plan's main axis runs along it, and 0.8 or
    more of its trees have a twin across it (the issue's bar); the demo's informal path net has none."""
    path, lot = SITES[site]
    loaded = load_site(path, lot, SiteConfig(existing_trees="remove"))
    axis = main_axis(loaded.site)
    assert axis.main_path and not main_axis(load_site(None, None, SiteConfig()).site).main_path
    for seed in (0, 1):
        scene = style_scene(loaded, "formal", seed, repaired=True)
        got = layout_descriptors(scene.xy_m, scene.crown_radius_m(), scene.cls, loaded.site.lot,
                                 axis=(np.array(axis.point_m), axis.bearing_deg))  # fmt: skip
        assert got["mirror_symmetry"] >= 0.8, (seed, got["mirror_symmetry"])
        assert got["mirror_axis_bearing_deg"] == pytest.approx(axis.bearing_deg)


@pytest.mark.parametrize("site", list(SITES))
def test_every_style_lands_inside_its_aims(site: str) -> None:
    path, lot = SITES[site]
    loaded = load_site(path, lot, SiteConfig(existing_trees="remove"))
    lot_m, planting = loaded.context().lot, loaded.masks.grid.mask_polygon(loaded.masks.planting)
    axis = main_axis(loaded.site)
    line = (np.array(axis.point_m), axis.bearing_deg)
    missed = []
    for name in AIMED:
        for seed in (0, 1):
            scene = style_scene(loaded, name, seed, repaired=True)
            got = layout_descriptors(
                scene.xy_m, scene.crown_radius_m(), scene.cls, lot_m, planting, axis=line
            )
            for key, (lo, hi) in load_styles()[name].aims.items():
                if got[key] is None or not lo <= got[key] <= hi:
                    missed.append(f"{name} seed {seed}: {key} {got[key]} not in [{lo}, {hi}]")
    assert not missed, "\n".join(missed)


def test_denser_woodland_than_picturesque_on_the_demo() -> None:
    loaded = load_site(None, None, SiteConfig())
    lot_m = loaded.context().lot
    got = {}
    for name in ("picturesque", "woodland"):
        scene = style_scene(loaded, name, 0, repaired=True)
        got[name] = layout_descriptors(scene.xy_m, scene.crown_radius_m(), scene.cls, lot_m)
    # the issue asks 25 % of the lot for the demo's picturesque proposal
    assert got["picturesque"]["canopy_cover_lot"] >= 0.25
    assert got["woodland"]["trees_per_ha"] >= 1.3 * got["picturesque"]["trees_per_ha"]
    assert got["woodland"]["canopy_cover_lot"] >= got["picturesque"]["canopy_cover_lot"]


def test_irregularity_is_checked_and_applied() -> None:
    with pytest.raises(ValueError):
        Irregularity(missing=1.0)
    with pytest.raises(ValueError):
        Irregularity(tolerance_m=-0.1)
    from greenscapes.layout.primitives import Candidates
    from greenscapes.layout.procedural import MAX_AGE_FACTOR, MIN_AGE_FACTOR, _irregular

    n = 4000
    cand = Candidates(np.zeros((n, 2)), np.full(n, 5.0), np.zeros(n, np.int64), np.arange(n), 0.8)
    twin = np.ones((n, 2))
    twin = _irregular(cand, twin, Irregularity(0.5, 0.1, 0.2), np.random.default_rng(0))
    kept = len(cand.xy)
    assert 0.87 * n < kept < 0.93 * n and len(cand.radius) == len(cand.cls) == kept
    assert np.std(cand.xy) == pytest.approx(0.5, rel=0.05)
    assert twin is not None and not np.allclose(twin - 1.0, cand.xy)  # the twin moves on its own
    ratio = np.log(cand.radius / 5.0)
    assert cand.radius.min() / 5.0 >= MIN_AGE_FACTOR and cand.radius.max() / 5.0 <= MAX_AGE_FACTOR
    assert np.std(ratio) == pytest.approx(0.2, rel=0.1)
