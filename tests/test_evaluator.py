"""The Evaluator: all terms in one call, equal to the stage models, deterministic, site-bound."""

from __future__ import annotations

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.evaluate import METRIC_KEYS, Evaluator
from greenscapes.pipeline import load_site, style_scene
from greenscapes.scene import Scene, StaticScene
from greenscapes.sim.acoustics import AcousticModel
from greenscapes.sim.biomass import biomass_kg
from greenscapes.sim.raycast import RayGeometry
from greenscapes.sim.shade import ShadeModel
from greenscapes.sim.sky import sky_view_factor
from greenscapes.sim.sun import SunConfig, site_sun_path
from greenscapes.sim.views import render_all


@pytest.fixture(scope="module")
def scene() -> Scene:
    return style_scene(load_site(None, None, SiteConfig()), "picturesque")


@pytest.fixture(scope="module")
def evaluator(scene: Scene) -> Evaluator:
    return Evaluator(scene.static)


def test_all_terms_in_one_call(evaluator: Evaluator, scene: Scene) -> None:
    """Each term equals the stage model built on its own from the site (not the Evaluator's)."""
    m = evaluator.evaluate(scene)
    assert tuple(m.values) == METRIC_KEYS
    site, masks = scene.static.site, scene.static.masks
    shade = ShadeModel(site, masks, site_sun_path(site, SunConfig())).evaluate(scene)
    assert m.values["path_shade"] == shade.path_shade and m.values["shaded_fraction"] == shade.shaded_fraction
    assert m.values["biomass_kg"] == pytest.approx(biomass_kg(scene).sum())
    acoustic = AcousticModel(site, masks).evaluate(scene)
    np.testing.assert_array_equal(m.acoustic.attenuation_db, acoustic.attenuation_db)
    geom = RayGeometry.from_scene(scene)
    vp = scene.static.viewpoints
    svf = [sky_view_factor(b["fisheye_transmittance"], "orthographic") for b in render_all(geom, vp)]
    assert m.values["svf"] == pytest.approx(np.mean(svf))
    assert len(m.per_view) == len(scene.static.viewpoints) == len(m.buffers)
    assert set(m.timings_s) == {"geometry", "views", "shade", "acoustics", "biomass"}
    record = m.to_json()
    assert len(record["receivers"]) == 8 and len(record["path_shade_by_hour"]) == len(evaluator.sun.hours)


def test_two_evaluators_agree_to_the_bit(evaluator: Evaluator, scene: Scene) -> None:
    """A fresh Evaluator (whose multigrid set-up draws from numpy's global generator) gives the
    same numbers, whatever the global random state was."""
    np.random.seed(123)  # noqa: NPY002 - the legacy global state is what pyamg draws from
    np.random.rand(1000)  # noqa: NPY002
    again = Evaluator(scene.static).evaluate(scene).to_json()
    assert again == evaluator.evaluate(scene).to_json()


def test_an_empty_scene(evaluator: Evaluator, scene: Scene) -> None:
    empty = Scene(np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 6)),
                  np.zeros((0, 2)), scene.static)  # fmt: skip
    bare, full = evaluator.evaluate(empty).values, evaluator.evaluate(scene).values
    assert bare["acoustic_db"] == 0.0 and bare["biomass_kg"] == 0.0
    assert bare["svf"] > full["svf"] and bare["path_shade"] < full["path_shade"]


def test_a_scene_of_another_site(evaluator: Evaluator, scene: Scene, kaisaniemi) -> None:
    from greenscapes.site.raster import rasterize_site

    masks = rasterize_site(kaisaniemi, SiteConfig())
    other = StaticScene(kaisaniemi, masks, scene.static.viewpoints, scene.static.library)
    with pytest.raises(ValueError, match="another site"):
        evaluator.evaluate(Scene(scene.xy_m, scene.cls, scene.species, scene.z0, scene.scale, other))
