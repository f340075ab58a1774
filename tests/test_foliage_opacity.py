"""One source of foliage opacity: the ray caster's crown transmissivity follows k_shade = z[3], the
attribute the shade model reads (``sim.raycast.crown_transmissivity``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.layout.viewpoints import choose_viewpoints
from greenscapes.pipeline import load_site, style_scene
from greenscapes.plants.species import load_library
from greenscapes.scene import Scene, StaticScene, build_scene
from greenscapes.sim.raycast import RayGeometry, crown_transmissivity, site_buildings
from greenscapes.sim.shade import ShadeModel
from greenscapes.sim.sky import sky_view_factor
from greenscapes.sim.sun import SunConfig, site_sun_path
from greenscapes.sim.views import render_all, render_viewpoint


def _with_k_shade(scene: Scene, i: int, k: float) -> Scene:
    z0 = scene.z0.copy()
    z0[i, 3] = k
    return replace(scene, z0=z0)


def test_species_k_shade_gives_the_table_transmissivity_and_the_same_views() -> None:
    """Every instance at its species' k_shade: τ is the table's, bit for bit, so every view buffer is
    the one the species' τ gives (no output changes for existing scenes)."""
    scene = style_scene(load_site(None, None, SiteConfig()), "picturesque", repaired=True)
    lib = scene.static.library
    table = np.array([s.transmissivity for s in lib.species])[scene.species]
    geom = RayGeometry.from_scene(scene)
    assert np.array_equal(geom.crown_tau, table)
    old = replace(geom, crown_tau=np.ascontiguousarray(table))
    vp = scene.static.viewpoints
    for new_b, old_b in zip(render_all(geom, vp), render_all(old, vp), strict=True):
        for key in new_b:
            np.testing.assert_array_equal(new_b[key], old_b[key])


def test_transmissivity_mapping() -> None:
    """τ_i = τ_j^(ln(1 − k_i)/ln(1 − k_j)): k_j gives τ_j, k → 0 gives τ → 1, k → 1 gives τ → 0,
    decreasing in between, for every species."""
    lib = load_library()
    species = np.arange(len(lib))
    k_j = lib.mu[:, 3]
    table = np.array([s.transmissivity for s in lib.species])
    assert np.array_equal(crown_transmissivity(lib, species, k_j), table)
    assert np.all(crown_transmissivity(lib, species, np.zeros(len(lib))) == 1.0)
    tiny = crown_transmissivity(lib, species, np.full(len(lib), 1e-9))
    assert np.all(tiny < 1.0) and np.all(tiny > 1.0 - 1e-6)
    assert np.all(crown_transmissivity(lib, species, np.full(len(lib), 1.0)) < 1e-3)
    ks = np.linspace(0.0, 0.99, 50)
    taus = np.array([crown_transmissivity(lib, species, np.full(len(lib), k)) for k in ks])
    assert np.all(np.diff(taus, axis=0) < 0)
    # the optical depth scales with LAD: doubling −ln(1 − k) squares τ
    k2 = 1.0 - (1.0 - k_j) ** 2
    np.testing.assert_allclose(crown_transmissivity(lib, species, k2), table**2, rtol=1e-12)


def test_more_k_shade_less_sky_more_path_shade() -> None:
    """Raising one instance's k_shade lowers the sky view factor of the viewpoint beside it and raises
    the path shade, monotonically (one crown standing over the viewpoint's path)."""
    loaded = load_site(None, None, SiteConfig())
    site, masks = loaded.site, loaded.masks
    lib = load_library()
    static = StaticScene(site, masks, choose_viewpoints(site, masks), lib)
    vp = static.viewpoints
    xy, az = vp.xy_m[0], float(vp.azimuth_deg[0])
    tree = lib.index("Tilia cordata")
    # a lime 3 m beside the viewpoint: in its fisheye and shading the path around it
    beside = np.array([xy + np.array([3.0, 0.0])])
    scene = build_scene(beside, np.array([5.0]), np.array([lib.class_index[tree]]), static, seed=0,
                        species=np.array([tree]))  # fmt: skip
    shade_model = ShadeModel(site, masks, site_sun_path(site, SunConfig()))
    buildings = site_buildings(site)
    svf, shade = [], []
    for k in (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9):
        s = _with_k_shade(scene, 0, k)
        geom = RayGeometry.from_scene(s, buildings=buildings)
        b = render_viewpoint(geom, xy, vp.eye_height_m, az)
        svf.append(sky_view_factor(b["fisheye_transmittance"]))
        shade.append(shade_model.evaluate(s).path_shade)
    assert np.all(np.diff(svf) < 0), svf
    assert np.all(np.diff(shade) > 0), shade
    # k_shade 0: the crown casts no shade (its trunk, opaque, still hides a little sky)
    bare = replace(scene, xy_m=np.zeros((0, 2)), cls=scene.cls[:0], species=scene.species[:0],
                   z0=scene.z0[:0], scale=scene.scale[:0], existing=scene.existing[:0])  # fmt: skip
    assert shade[0] == shade_model.evaluate(bare).path_shade
