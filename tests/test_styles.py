"""Style templates, prompt resolution, the style engine and the style descriptors across styles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import shapely
from scipy.optimize import linear_sum_assignment

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError
from greenscapes.layout.context import SiteContext
from greenscapes.layout.extract import extract_instances
from greenscapes.layout.instances import Instances
from greenscapes.layout.procedural import propose
from greenscapes.layout.styles import STYLE_ORDER, Irregularity, Style, load_styles, parse_mix, resolve_style
from greenscapes.layout.vlm import annotation_prompts
from greenscapes.pipeline import LoadedSite, load_site
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.sim.style_metrics import style_descriptors
from greenscapes.site.raster import PALETTE_RGB, conditioning_image
from tests.paths import HELSINKI

SITES = {"demo": (None, None), "kaisaniemi": (HELSINKI, "relation/6627217")}


@pytest.fixture(scope="module", params=sorted(SITES))
def site(request: pytest.FixtureRequest) -> tuple[LoadedSite, SiteContext, np.ndarray]:
    path, lot = SITES[request.param]
    loaded = load_site(path, lot, SiteConfig())
    return loaded, loaded.context(), conditioning_image(loaded.masks)


def test_seventeen_templates_and_the_annotation_template() -> None:
    styles = load_styles()
    assert len(styles) == 17 and tuple(styles) == STYLE_ORDER
    for style in styles.values():
        assert style.layers and style.summary and "{" not in style.prompt
        assert "#" in style.prompt  # palette colours filled in
    boxes = annotation_prompts()["boxes"]
    assert "box_2d" in boxes and "0 to 1000" in boxes


@pytest.mark.parametrize(
    ("prompt", "name"),
    [
        ("formal, with allées", "formal"),
        ("picturesque clumps and open lawns", "picturesque"),
        ("modernist groves", "modernist"),
        ("a noise belt along the road", "infrastructural"),
        ("Japanese stroll garden", "east_asian"),
        ("an orchard with berry hedges", "agroecological"),
        ("garden rooms enclosed by hedges", "garden_rooms"),
        ("a dense Miyawaki pocket forest", "woodland"),
        ("shade for the paths in heat waves", "shade_paths"),
        ("tree-lined avenues", "allee"),
        ("post-modernist", "post_modernist"),  # not "modernist": the longer phrase wins
        ("a post modern collage", "post_modernist"),
    ],
)
def test_prompts_resolve_to_the_style_they_name(prompt: str, name: str) -> None:
    res = resolve_style(prompt)
    assert res.style.name == name and res.matched


def test_unmatched_prompt_falls_back_and_overrides_apply() -> None:
    res = resolve_style("something lovely")
    assert not res.matched and res.style.name == "semi_random"
    res = resolve_style("picturesque", density_factor=2.0, spacing_m=6.0, mix={"large_tree": 1.0})
    style = res.style
    clumps = next(layer for layer in style.layers if layer.kind == "clumps")
    assert style.layer_params(clumps)["density_per_ha"] == 2 * clumps.params["density_per_ha"]
    assert style.layer_params(clumps)["mix"] == {"large_tree": 1.0}
    assert res.style.overrides == {"density_factor": 2.0, "spacing_m": 6.0, "mix": {"large_tree": 1.0}}
    with pytest.raises(ConfigError):
        resolve_style("formal", mix={"oak": 1.0})
    with pytest.raises(ConfigError):
        parse_mix("large_tree=lots")


@pytest.mark.parametrize("name", STYLE_ORDER)
def test_every_style_plants_on_grass_only(
    name: str, site: tuple[LoadedSite, SiteContext, np.ndarray]
) -> None:
    loaded, ctx, base = site
    proposal = propose(ctx, base, load_styles()[name], seed=3)
    truth = proposal.truth
    assert len(truth) >= 3  # parkland on a 1 ha park holds about three trees
    assert loaded.masks.grid.lookup_px(loaded.masks.planting, truth.uv_px, False).all()
    changed = np.any(proposal.image != base, axis=2)
    assert not (changed & ~loaded.masks.editable).any()  # painted on grass only
    canopy = {PALETTE_RGB[c] for c in PLANT_CLASSES}
    assert {tuple(px) for px in proposal.image[changed].reshape(-1, 3)} <= canopy


def test_every_planting_layer_places_plants(site: tuple[LoadedSite, SiteContext, np.ndarray]) -> None:
    """Each layer that plants (all but the open-lawn reservations) places something on both parks;
    a layer parameter read with another meaning (the arcs' radius as crown radii) left one empty."""
    _, ctx, base = site
    for name in STYLE_ORDER:
        counts = propose(ctx, base, load_styles()[name], seed=3).layer_counts
        checked = [(kind, n) for kind, n in counts if kind != "open_lawn"]
        assert all(n > 0 for _, n in checked), (name, counts)


def test_same_seed_same_proposal(site: tuple[LoadedSite, SiteContext, np.ndarray]) -> None:
    _, ctx, base = site
    style = load_styles()["picturesque"]
    a, b, c = propose(ctx, base, style, 5), propose(ctx, base, style, 5), propose(ctx, base, style, 6)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.truth.uv_px, b.truth.uv_px)
    assert not np.array_equal(a.truth.uv_px, c.truth.uv_px)


def _mirror_gaps(loaded: LoadedSite, ctx: SiteContext, base: np.ndarray, style: Style) -> np.ndarray:
    """Per plant, the distance [m] from its mirror image about the main axis to the nearest plant."""
    truth = propose(ctx, base, style, 0).truth
    xy = truth.xy_m(loaded.masks.grid) - np.array(ctx.centre_m)
    c, s = np.cos(ctx.axis_rad), np.sin(ctx.axis_rad)
    st = np.column_stack([xy @ [c, s], xy @ [-s, c]])
    mirrored = st * [1.0, -1.0]
    return np.min(np.hypot(*(st[:, None, :] - mirrored[None, :, :]).transpose(2, 0, 1)), axis=1)


def test_formal_is_symmetric_about_the_main_axis(site: tuple[LoadedSite, SiteContext, np.ndarray]) -> None:
    """Drawn without irregularity, every plant has its exact mirror image; with the template's
    planting tolerance σ, twins moved independently, the mirror gap is that of two normal offsets
    (median σ·√2·√(2 ln 2) ≈ 1.67σ) except where a missing tree left a twin alone."""
    loaded, ctx, base = site
    formal = load_styles()["formal"]
    drawn = _mirror_gaps(loaded, ctx, base, replace(formal, irregularity=Irregularity()))
    assert np.median(drawn) < 1e-6 and np.mean(drawn < 1e-6) > 0.95
    planted = _mirror_gaps(loaded, ctx, base, formal)
    sigma = formal.irregularity.tolerance_m
    assert sigma > 0 and np.median(planted) < 2.5 * sigma and np.mean(planted < 4.0 * sigma) > 0.8


def test_style_descriptors_order_formal_modernist_picturesque(
    site: tuple[LoadedSite, SiteContext, np.ndarray],
) -> None:
    """Over 10 seeds, as drawn (without the templates' irregularity, which moves every style toward
    the real parks): formal has the lowest orientation entropy and the highest linearity,
    picturesque the highest entropy."""
    loaded, ctx, base = site
    means = {}
    for name in ("formal", "picturesque", "modernist"):
        values = []
        drawn = replace(load_styles()[name], irregularity=Irregularity())
        for seed in range(10):
            truth = propose(ctx, base, drawn, seed).truth
            values.append(style_descriptors(loaded.site.frame.local_to_lonlat(truth.xy_m(loaded.masks.grid))))
        means[name] = {k: float(np.mean([v[k] for v in values])) for k in values[0]}
    entropy = {n: m["orientation_entropy"] for n, m in means.items()}
    linearity = {n: m["linearity_pct"] for n, m in means.items()}
    assert min(entropy, key=entropy.__getitem__) == "formal", means
    assert max(entropy, key=entropy.__getitem__) == "picturesque", means
    assert max(linearity, key=linearity.__getitem__) == "formal", means


def test_templates_are_data() -> None:
    from greenscapes.layout.styles import TEMPLATE_DIR

    assert sorted(p.stem for p in TEMPLATE_DIR.glob("*.toml")) == sorted([*STYLE_ORDER, "annotation"])


def _match(truth: Instances, found: Instances, cls: int) -> tuple[int, int, int, np.ndarray]:
    """(true positives, true count, found count, matched centre errors [px]) for one class: a
    detection matches a true crown of its class within max(1.5 px, r/2), one to one."""
    t, r = truth.uv_px[truth.cls == cls], truth.radius_px[truth.cls == cls]
    f = found.uv_px[found.cls == cls]
    if not len(t) or not len(f):
        return 0, len(t), len(f), np.zeros(0)
    dist = np.hypot(*(t[:, None, :] - f[None, :, :]).transpose(2, 0, 1))
    cost = np.where(dist <= np.maximum(1.5, 0.5 * r)[:, None], dist, 1e6)
    i, j = linear_sum_assignment(cost)
    ok = cost[i, j] < 1e6
    return int(ok.sum()), len(t), len(f), dist[i[ok], j[ok]]


def test_extraction_recovers_the_engines_instances(site: tuple[LoadedSite, SiteContext, np.ndarray]) -> None:
    """On the style engine's own images (truth known), over every style and two seeds: F1 ≥ 0.95
    per class (pooled, and per style wherever a class has ≥ 30 crowns), median centre error ≤ 1 px."""
    loaded, ctx, base = site
    unknown = ~loaded.masks.editable
    pooled = np.zeros((3, 3))
    errors: list[list[float]] = [[], [], []]
    for name in STYLE_ORDER:
        for seed in (0, 1):
            proposal = propose(ctx, base, load_styles()[name], seed)
            found = extract_instances(proposal.image, unknown=unknown)
            for c in range(3):
                tp, n_true, n_found, err = _match(proposal.truth, found, c)
                pooled[c] += (tp, n_true, n_found)
                errors[c] += list(err)
                if n_true >= 30:
                    assert 2 * tp / (n_true + n_found) >= 0.95, (
                        name,
                        seed,
                        PLANT_CLASSES[c],
                        tp,
                        n_true,
                        n_found,
                    )
    for c in range(3):
        tp, n_true, n_found = pooled[c]
        assert 2 * tp / (n_true + n_found) >= 0.95, (PLANT_CLASSES[c], pooled[c])
        assert np.median(errors[c]) <= 1.0


def test_the_noise_belt_rows_are_carried_past_the_footway() -> None:
    """On the demo, ringed by roads with a footway just inside the lot edge, the belt's rows planned
    on the path move inward onto the lawn (``skip_m``): every belt candidate then stands at least
    ``min_depth_m`` inside the planting, and the belt holds more rows' plants, deeper, than with
    the rows left where they fall (``skip_m`` 0: a row on the path vanishes there)."""
    from greenscapes.layout.primitives import Env, road_belt

    loaded = load_site(None, None, SiteConfig())
    ctx = loaded.context()
    style = load_styles()["infrastructural"]
    layer = next(lyr for lyr in style.layers if lyr.kind == "road_belt")
    params = style.layer_params(layer)

    def belt(p: dict) -> np.ndarray:
        return road_belt(Env(ctx, style.sizes_m, np.random.default_rng(0)), p).xy

    carried, fixed = belt(params), belt(params | {"skip_m": 0.0})
    assert params["skip_m"] > 0 and params["min_depth_m"] > 0
    assert ctx.plantable(carried).all()
    assert (ctx.depth_at(carried) >= params["min_depth_m"] - 1e-9).all()
    assert len(carried) > 1.3 * len(fixed)
    lot_edge = shapely.boundary(ctx.lot)
    depth = shapely.distance(lot_edge, shapely.points(carried))
    assert np.quantile(depth, 0.9) > np.quantile(shapely.distance(lot_edge, shapely.points(fixed)), 0.9)
