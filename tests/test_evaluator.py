"""The Evaluator: all terms in one call, equal to the stage models, deterministic, site-bound; the
values-only mode, the per-instance arrays and the site fingerprint."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from greenscapes.config import SiteConfig
from greenscapes.evaluate import METRIC_KEYS, Evaluator, EvaluatorConfig, scene_arrays, site_fingerprint
from greenscapes.pipeline import load_site, style_scene
from greenscapes.scene import Scene, StaticScene
from greenscapes.sim.acoustics import AcousticModel
from greenscapes.sim.biomass import biomass_kg
from greenscapes.sim.raycast import RayGeometry
from greenscapes.sim.shade import ShadeModel
from greenscapes.sim.sky import sky_view_factor
from greenscapes.sim.sun import SunConfig, site_sun_path
from greenscapes.sim.views import render_all
from greenscapes.site.raster import rasterize_site
from greenscapes.viewpoint import Viewpoints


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
    assert m.values["acoustic_db"] == acoustic.acoustic_db
    assert m.values["acoustic_db_mean"] == float(np.mean(acoustic.attenuation_db))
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
    bare: dict[str, Any] = evaluator.evaluate(empty).values
    full: dict[str, Any] = evaluator.evaluate(scene).values
    assert bare["acoustic_db"] == 0.0 and bare["biomass_kg"] == 0.0
    assert bare["svf"] > full["svf"] and bare["path_shade"] < full["path_shade"]


def test_a_scene_of_another_site(evaluator: Evaluator, scene: Scene, kaisaniemi) -> None:
    masks = rasterize_site(kaisaniemi, SiteConfig())
    other = StaticScene(kaisaniemi, masks, scene.static.viewpoints, scene.static.library)
    with pytest.raises(ValueError, match="another site"):
        evaluator.evaluate(Scene(scene.xy_m, scene.cls, scene.species, scene.z0, scene.scale, other))


def _other_scene(scene: Scene) -> Scene:
    """Every other plant of ``scene``, crowns 1.2× wider: another candidate on the same site."""
    keep = np.arange(len(scene)) % 2 == 0
    return Scene(scene.xy_m[keep], scene.cls[keep], scene.species[keep], scene.z0[keep],
                 scene.scale[keep] * [1.2, 1.0], scene.static, scene.existing[keep])  # fmt: skip


def test_values_only_equal_the_full_evaluation_bit_for_bit(evaluator: Evaluator, scene: Scene) -> None:
    """values() gives the headline values of evaluate(), bit for bit, whatever was evaluated before,
    and so does evaluate_arrays() from the scene's arrays."""
    other = _other_scene(scene)
    full = evaluator.evaluate(scene).values
    assert set(full) == set(METRIC_KEYS) and all(isinstance(v, float) for v in full.values())
    assert evaluator.values(scene) == full
    assert evaluator.values(other) == evaluator.evaluate(other).values != full
    assert evaluator.values(scene) == full  # after another scene
    arrays = scene_arrays(scene)
    assert evaluator.evaluate_arrays(**arrays, fingerprint=evaluator.fingerprint) == full
    assert list(arrays) == ["xy_m", "cls", "species", "z0", "scale", "existing"]


def test_bad_arrays_are_refused(evaluator: Evaluator, scene: Scene) -> None:
    arrays = scene_arrays(scene)
    fp = evaluator.fingerprint
    with pytest.raises(ValueError, match="z0: shape"):
        evaluator.evaluate_arrays(**(arrays | {"z0": scene.z0[:, :5]}), fingerprint=fp)
    with pytest.raises(ValueError, match="species"):
        evaluator.evaluate_arrays(**(arrays | {"species": scene.species + 1000}), fingerprint=fp)
    with pytest.raises(ValueError, match="another site"):
        evaluator.evaluate_arrays(**arrays, fingerprint="0" * 64)


def test_fingerprint_same_site_loaded_twice(evaluator: Evaluator, scene: Scene) -> None:
    """The same site loaded again (as a worker process would) has the same fingerprint: the other
    Evaluator accepts the arrays, and gives the same values; its own scenes are accepted too."""
    fp = evaluator.fingerprint
    assert len(fp) == 64 and fp == evaluator.fingerprint
    again = style_scene(load_site(None, None, SiteConfig()), "picturesque")
    assert again.static is not scene.static and again.static.site is not scene.static.site
    worker = Evaluator(again.static)
    assert worker.fingerprint == fp
    assert worker.evaluate_arrays(**scene_arrays(scene), fingerprint=fp) == evaluator.values(scene)
    assert evaluator.values(again) == evaluator.values(scene)  # a scene of the reloaded site


def test_fingerprint_refuses_another_lot_margin_or_config(
    evaluator: Evaluator, scene: Scene, kaisaniemi
) -> None:
    """Another lot, another margin, another evaluator configuration or other viewpoints: another
    fingerprint, and arrays made for it are refused."""
    static, config = scene.static, evaluator.config
    fp = evaluator.fingerprint
    assert site_fingerprint(static, config) == fp
    other_lot = StaticScene(kaisaniemi, rasterize_site(kaisaniemi, SiteConfig()), static.viewpoints,
                            static.library)  # fmt: skip
    margin = load_site(None, None, SiteConfig(margin_m=40.0))
    other_margin = StaticScene(margin.site, margin.masks, static.viewpoints, static.library)
    few_views = StaticScene(static.site, static.masks, Viewpoints(static.viewpoints.xy_m[:4],
                            static.viewpoints.azimuth_deg[:4]), static.library)  # fmt: skip
    others = [
        site_fingerprint(other_lot, config),
        site_fingerprint(other_margin, config),
        site_fingerprint(static, EvaluatorConfig(source_m=(0.0, 0.0))),
        site_fingerprint(static, config, SiteConfig()),
        site_fingerprint(few_views, config),
    ]
    assert len({fp, *others}) == 6
    for other in others:
        with pytest.raises(ValueError, match="another site or configuration"):
            evaluator.evaluate_arrays(**scene_arrays(scene), fingerprint=other)
    with pytest.raises(ValueError, match="another site"):
        evaluator.values(Scene(scene.xy_m, scene.cls, scene.species, scene.z0, scene.scale, other_margin))


def test_no_viewpoints_no_view_metrics(evaluator: Evaluator, scene: Scene) -> None:
    """Without viewpoints the view terms are absent (None), not NaN; the others are there."""
    static = scene.static
    blind = StaticScene(static.site, static.masks, Viewpoints(np.zeros((0, 2)), np.zeros(0)), static.library)
    ev = Evaluator(blind)
    s = Scene(scene.xy_m, scene.cls, scene.species, scene.z0, scene.scale, blind)
    m = ev.evaluate(s)
    assert all(m.values[k] is None for k in ("svf", "skyline_flatness", "skyline_periodicity", "skyline_fit"))
    assert m.values["path_shade"] == evaluator.values(scene)["path_shade"]
    assert ev.values(s) == m.values and m.per_view == [] and m.buffers == []
    json.dumps(m.to_json(), allow_nan=False)


def test_an_anchored_evaluator_agrees_with_a_plain_one(scene: Scene) -> None:
    """Anchored on the scene, another scene's acoustic terms lie within the solver's stop of an
    un-anchored Evaluator's (every other term to the bit), values() still equals evaluate(), and the
    order of evaluation does not matter."""
    plain, anchored = Evaluator(scene.static), Evaluator(scene.static)
    anchored.anchor(scene)
    other = _other_scene(scene)
    got, want = anchored.values(other), plain.values(other)
    for key in want:
        if key.startswith("acoustic"):
            assert got[key] == pytest.approx(want[key], abs=0.05)
        else:
            assert got[key] == want[key], key
    assert anchored.evaluate(other).values == got
    anchored.values(scene)
    assert anchored.values(other) == got


def test_biomass_per_hectare_of_the_lot(evaluator: Evaluator, scene: Scene) -> None:
    """biomass_t_per_ha = Σ biomass [kg] / 1000 / (lot area [m²] / 10⁴)."""
    values = evaluator.values(scene)
    lot_ha = scene.static.site.lot_area_m2 / 1e4
    assert values["biomass_t_per_ha"] == pytest.approx(values["biomass_kg"] / 1000.0 / lot_ha, rel=1e-12)
