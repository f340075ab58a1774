"""Feasibility repair: property tests on synthetic and real sites, hand cases, style layouts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.ndimage import distance_transform_edt

from greenscapes.config import SiteConfig
from greenscapes.geo import Grid
from greenscapes.layout.context import build_context
from greenscapes.layout.procedural import propose
from greenscapes.layout.repair import REASONS, RepairConfig, RepairField, repair, violations
from greenscapes.layout.styles import load_styles
from greenscapes.pipeline import LoadedSite, load_site
from greenscapes.site.classes import CLASS_ID, EXCLUDED_CLASSES
from greenscapes.site.raster import Masks, conditioning_image
from tests.paths import HELSINKI

RADIUS_RANGE_M = ((5.0, 7.0), (3.0, 4.5), (1.2, 2.0))
SHRUB = 2
DEFAULT = RepairConfig()
SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --- synthetic sites ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float
    cls: str


def synthetic_masks(
    size_m: tuple[float, float],
    res_m: float,
    rects: list[Rect],
    lot_margin_m: float = 1.0,
    setback_m: float = 1.0,
) -> Masks:
    """A lot (the raster minus a margin) of grass with axis-aligned rectangles of other classes;
    planting = editable farther than ``setback_m`` (pixel centre to pixel centre) from exclusion."""
    w, h = size_m
    grid = Grid.covering((0.0, 0.0, w, h), res_m)
    rows, cols = np.indices(grid.shape)
    xy = grid.pixel_to_world_xy(np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5]))
    x, y = xy[:, 0].reshape(grid.shape), xy[:, 1].reshape(grid.shape)
    lot = (x > lot_margin_m) & (x < w - lot_margin_m) & (y > lot_margin_m) & (y < h - lot_margin_m)
    classes = np.where(lot, CLASS_ID["grass"], CLASS_ID["context"]).astype(np.uint8)
    for r in rects:
        classes[lot & (x > r.x0) & (x < r.x1) & (y > r.y0) & (y < r.y1)] = CLASS_ID[r.cls]
    editable = lot & (classes == CLASS_ID["grass"])
    exclusion = ~lot | np.isin(classes, [CLASS_ID[c] for c in EXCLUDED_CLASSES])
    planting = editable & (distance_transform_edt(~exclusion, sampling=res_m) > setback_m)
    paths = classes == CLASS_ID["path"]
    return Masks(grid, classes, lot, editable, planting, exclusion, paths, np.zeros_like(lot))


@st.composite
def sites(draw: st.DrawFn) -> Masks:
    w, h = draw(st.floats(25.0, 60.0)), draw(st.floats(25.0, 60.0))
    res = draw(st.sampled_from([0.25, 0.4, 0.5]))
    rects = []
    for _ in range(draw(st.integers(0, 4))):  # buildings, pitches, water: sides >= 2 m
        x0, y0 = draw(st.floats(0.0, w - 2.0)), draw(st.floats(0.0, h - 2.0))
        cls = draw(st.sampled_from(["building", "pitch", "water", "wood_scrub"]))
        rects.append(Rect(x0, y0, x0 + draw(st.floats(2.0, 15.0)), y0 + draw(st.floats(2.0, 15.0)), cls))
    for _ in range(draw(st.integers(0, 3))):  # paths across the lot, 1.5–3 m wide
        at, width = draw(st.floats(0.0, max(w, h))), draw(st.floats(1.5, 3.0))
        vertical = draw(st.booleans())
        rects.append(
            Rect(at, -1, at + width, h + 1, "path") if vertical else Rect(-1, at, w + 1, at + width, "path")
        )
    masks = synthetic_masks((w, h), res, rects)
    assume(masks.planting.any())
    return masks


def random_layout(rng: np.random.Generator, n: int, bounds: tuple[float, float, float, float]):
    """(xy_m, radius_m, cls): uniform in ``bounds``, random classes, radii in the typical ranges."""
    x0, y0, x1, y1 = bounds
    xy = rng.uniform([x0, y0], [x1, y1], size=(n, 2))
    cls = rng.integers(0, 3, size=n)
    lo, hi = np.array(RADIUS_RANGE_M).T
    return xy, rng.uniform(lo[cls], hi[cls]), cls


# --- the independent feasibility check ----------------------------------------------------------


def brute_force_problems(
    masks: Masks, xy: np.ndarray, radius: np.ndarray, cls: np.ndarray, footprint_factor: float = 0.5
) -> list[str]:
    """Re-check the default rules without the module: pixel lookups of points sampled densely in
    each footprint disc, and all pairwise distances."""
    obstacle = masks.exclusion | masks.paths | ~masks.lot
    rows_n, cols_n = masks.grid.shape
    res = masks.grid.resolution_m

    def blocked(points: np.ndarray) -> np.ndarray:
        rows, cols = masks.grid.pixel_index(points)
        inside = (rows >= 0) & (rows < rows_n) & (cols >= 0) & (cols < cols_n)
        out = ~inside
        out[inside] = obstacle[rows[inside], cols[inside]]
        return out

    problems = []
    for k, (p, r) in enumerate(zip(xy, radius, strict=True)):
        rows, cols = masks.grid.pixel_index(p[None])
        if not (0 <= rows[0] < rows_n and 0 <= cols[0] < cols_n and masks.planting[rows[0], cols[0]]):
            problems.append(f"{k}: centre")
        f = footprint_factor * r * (1 - 1e-9)  # sample strictly inside the open footprint disc
        g = np.arange(-f, f + 1e-12, res / 3)
        gx, gy = np.meshgrid(g, g)
        disc = np.column_stack([gx.ravel(), gy.ravel()])
        disc = disc[np.hypot(disc[:, 0], disc[:, 1]) < f]
        angle = np.linspace(0, 2 * np.pi, 256, endpoint=False)
        ring = f * np.column_stack([np.cos(angle), np.sin(angle)])
        if blocked(p + np.vstack([disc, ring])).any():
            problems.append(f"{k}: footprint")
    shrub = cls == SHRUB
    # trees with trees 0.6, shrubs with shrubs 0.75, a tree with a shrub 0.5
    s = np.where(shrub[:, None] != shrub[None, :], 0.5, np.where(shrub[:, None], 0.75, 0.6))
    need = np.maximum(s * (radius[:, None] + radius[None, :]), 1.0)
    dist = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    problems += [f"{i}, {j}: spacing" for i, j in zip(*np.nonzero(np.triu(dist < need, 1)), strict=True)]
    return problems


def assert_repair_properties(
    masks: Masks, field: RepairField, xy, radius, cls, config: RepairConfig = DEFAULT
) -> None:
    result = repair(xy, radius, cls, field, config)
    k = result.kept
    # feasible, by the module's check and independently
    assert (violations(result.xy_m[k], radius[k], cls[k], field, config) == "").all()
    assert brute_force_problems(masks, result.xy_m[k], radius[k], cls[k], config.footprint_factor) == []
    # consistent bookkeeping
    assert set(result.reason[~k]) <= set(REASONS) and (result.reason[k] == "").all()
    np.testing.assert_array_equal(result.xy_m[~k], xy[~k])
    np.testing.assert_allclose(result.moved_m[k], np.linalg.norm(result.xy_m[k] - xy[k], axis=1))
    assert ((result.status == "kept") == (k & (result.moved_m == 0))).all()
    # deterministic
    again = repair(xy, radius, cls, field, config)
    for name in ("xy_m", "kept", "status", "moved_m", "reason"):
        np.testing.assert_array_equal(getattr(again, name), getattr(result, name))
    # a feasible layout comes back unchanged: the repaired one, and the feasible part of the input
    ok = violations(xy, radius, cls, field, config) == ""
    for f_xy, f_r, f_c in ((result.xy_m[k], radius[k], cls[k]), (xy[ok], radius[ok], cls[ok])):
        same = repair(f_xy, f_r, f_c, field, config)
        assert (same.status == "kept").all()
        np.testing.assert_array_equal(same.xy_m, f_xy)


@SETTINGS
@given(
    masks=sites(), seed=st.integers(0, 2**32 - 1), n=st.integers(0, 40), factor=st.sampled_from([0.5, 1.0])
)
def test_synthetic_sites(masks: Masks, seed: int, n: int, factor: float) -> None:
    w = masks.grid.width_px * masks.grid.resolution_m
    h = masks.grid.height_px * masks.grid.resolution_m
    xy, radius, cls = random_layout(np.random.default_rng(seed), n, (-1.0, -1.0, w + 1.0, h + 1.0))
    config = RepairConfig(footprint_factor=factor)
    assert_repair_properties(masks, RepairField.from_masks(masks), xy, radius, cls, config)


# --- the demo site -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo() -> LoadedSite:
    return load_site(None, None, SiteConfig())


@pytest.fixture(scope="module")
def demo_field(demo: LoadedSite) -> RepairField:
    return RepairField.from_masks(demo.masks)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 250))
def test_demo_site_random_layouts(demo: LoadedSite, demo_field: RepairField, seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    xy, radius, cls = random_layout(rng, n, demo.site.lot.bounds)
    assert_repair_properties(demo.masks, demo_field, xy, radius, cls)
    # without identical input positions, a permuted input gives exactly the permuted result
    perm = rng.permutation(n)
    a, b = repair(xy, radius, cls, demo_field), repair(xy[perm], radius[perm], cls[perm], demo_field)
    np.testing.assert_array_equal(b.xy_m, a.xy_m[perm])
    np.testing.assert_array_equal(b.reason, a.reason[perm])


def test_kaisaniemi_dense_random_layout() -> None:
    loaded = load_site(HELSINKI, "relation/6627217", SiteConfig())
    xy, radius, cls = random_layout(np.random.default_rng(3), 1500, loaded.site.lot.bounds)
    field = RepairField.from_masks(loaded.masks)
    result = repair(xy, radius, cls, field)
    k = result.kept
    assert brute_force_problems(loaded.masks, result.xy_m[k], radius[k], cls[k]) == []
    assert (violations(result.xy_m[k], radius[k], cls[k], field, RepairConfig()) == "").all()
    assert result.summary()["moved"] > 100 and result.summary()["discarded_by_reason"]["spacing"] > 0


@pytest.mark.parametrize("style", ["picturesque", "formal", "border", "allee"])
def test_style_layouts_are_feasible_or_nearly(demo: LoadedSite, demo_field: RepairField, style: str) -> None:
    masks = demo.masks
    truth = propose(build_context(demo.site, masks), conditioning_image(masks), load_styles()[style], 0).truth
    xy, radius = truth.xy_m(masks.grid), truth.radius_m(masks.grid)
    before = violations(xy, radius, truth.cls, demo_field, RepairConfig())
    result = repair(xy, radius, truth.cls, demo_field)
    print(style, len(truth), "invalid before:", int((before != "").sum()), result.summary())
    assert (before != "").mean() <= 0.1
    assert result.summary()["discarded"] <= 0.05 * len(truth)
    k = result.kept
    assert (violations(result.xy_m[k], radius[k], truth.cls[k], demo_field, RepairConfig()) == "").all()


# --- hand cases ----------------------------------------------------------------------------------

RES = 0.25
PATH = Rect(-1.0, 18.0, 41.0, 21.0, "path")  # a 3 m path across the lot, edges on pixel edges


@pytest.fixture(scope="module")
def path_site() -> tuple[Masks, RepairField]:
    masks = synthetic_masks((40.0, 40.0), RES, [PATH])
    return masks, RepairField.from_masks(masks)


def test_shrub_on_a_path_moves_to_the_nearest_planting_cell(path_site) -> None:
    _, field = path_site
    result = repair(np.array([[20.0, 18.6]]), np.array([1.2]), np.array([SHRUB]), field)
    # Its pixel centre is (20.125, 18.625); the lowest path pixel centre is at y = 18.125, so the
    # nearest planting centre (> 1 m setback, pixel centre to pixel centre) is (20.125, 16.875).
    assert result.status[0] == "moved"
    np.testing.assert_allclose(result.xy_m[0], [20.125, 16.875])
    assert result.moved_m[0] == pytest.approx(0.6 + 1.0, abs=1.5 * RES)  # depth into the path + setback


def test_tree_on_a_path_moves_until_its_footprint_is_clear(path_site) -> None:
    _, field = path_site
    result = repair(np.array([[20.0, 18.6]]), np.array([6.0]), np.array([0]), field)
    clearance = 18.0 - result.xy_m[0, 1]  # to the path edge; the footprint radius is 3 m
    assert result.status[0] == "moved"
    assert 3.0 <= clearance <= 3.0 + 2 * RES
    assert result.xy_m[0, 0] == pytest.approx(20.0, abs=RES)
    assert result.moved_m[0] == pytest.approx(0.6 + 3.0, abs=2 * RES)


@pytest.mark.parametrize(
    ("cls", "radius", "spacing_m"),
    [
        ((1, 1), (3.0, 3.0), 0.6 * 6.0),
        ((0, SHRUB), (6.0, 1.5), 0.5 * 7.5),
        ((SHRUB, SHRUB), (0.5, 0.5), 1.0),
    ],
)
def test_overlapping_pair_is_pushed_apart_to_the_spacing(cls, radius, spacing_m) -> None:
    masks = synthetic_masks((60.0, 60.0), RES, [])
    xy = np.array([[29.5, 30.0], [30.0, 30.0]])
    result = repair(xy, np.array(radius), np.array(cls), RepairField.from_masks(masks))
    assert list(result.status) == ["moved", "moved"]
    assert np.linalg.norm(result.xy_m[1] - result.xy_m[0]) == pytest.approx(spacing_m, abs=1e-5)
    np.testing.assert_allclose(result.xy_m.mean(axis=0), [29.75, 30.0], atol=1e-9)  # each moves half
    np.testing.assert_allclose(result.xy_m[:, 1], 30.0, atol=1e-9)  # along the connecting line


def test_coincident_pair_is_split_along_x() -> None:
    masks = synthetic_masks((60.0, 60.0), RES, [])
    result = repair(
        np.array([[30.0, 30.0]] * 2), np.array([3.0, 3.0]), np.array([1, 1]), RepairField.from_masks(masks)
    )
    np.testing.assert_allclose(result.xy_m, [[28.2, 30.0], [31.8, 30.0]], atol=1e-5)


@pytest.fixture(scope="module")
def courtyard() -> tuple[Masks, RepairField]:
    """A 4 m × 4 m lawn enclosed by a building, in a lot with open lawn around it."""
    walls = [Rect(10, 10, 30, 18, "building"), Rect(10, 22, 30, 30, "building")]
    walls += [Rect(10, 10, 18, 30, "building"), Rect(22, 10, 30, 30, "building")]
    masks = synthetic_masks((40.0, 40.0), RES, walls)
    return masks, RepairField.from_masks(masks)


def test_tree_that_cannot_fit_an_enclosed_lawn_is_discarded(courtyard) -> None:
    _, field = courtyard
    result = repair(np.array([[20.1, 19.9]]), np.array([6.0]), np.array([0]), field)
    assert list(result.status) == ["discarded"] and list(result.reason) == ["footprint on obstacle"]
    np.testing.assert_array_equal(result.xy_m, [[20.1, 19.9]])


def test_shrub_fits_the_enclosed_lawn(courtyard) -> None:
    _, field = courtyard
    result = repair(np.array([[20.1, 19.9]]), np.array([1.2]), np.array([SHRUB]), field)
    assert list(result.status) == ["kept"]


def test_footprint_check_is_exact_on_the_raster(path_site) -> None:
    _, field = path_site
    r = np.array([6.0])  # footprint 3 m; the path's lower edge is y = 18
    for gap_m, expected in [(0.01, ""), (-0.01, "footprint on obstacle")]:
        xy = np.array([[20.0, 18.0 - 3.0 - gap_m]])
        assert list(violations(xy, r, np.array([0]), field, RepairConfig())) == [expected]
    strict = RepairConfig(footprint_factor=1.0)
    assert list(violations(np.array([[20.0, 14.99]]), r, np.array([0]), field, strict)) == [
        "footprint on obstacle"
    ]


def test_outside_raster_and_not_finite_are_discarded(path_site) -> None:
    _, field = path_site
    xy = np.array([[-100.0, 5.0], [np.nan, 5.0], [10.0, np.inf], [10.0, 5.0]])
    result = repair(xy, np.full(4, 1.5), np.full(4, SHRUB), field)
    assert list(result.reason) == ["outside raster"] * 3 + [""]
    assert result.summary()["discarded_by_reason"]["outside raster"] == 3


def test_empty_layout(path_site) -> None:
    _, field = path_site
    result = repair(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int), field)
    assert result.summary() == {
        "kept": 0,
        "moved": 0,
        "discarded": 0,
        "discarded_by_reason": dict.fromkeys(REASONS, 0),
        "max_moved_m": 0.0,
    }


def test_config_spacing_factor_is_symmetric_and_frozen() -> None:
    config = RepairConfig(
        spacing_factor={
            ("large_tree", "large_tree"): 0.8,
            ("small_tree", "large_tree"): 0.7,
            ("small_tree", "small_tree"): 0.75,
            ("shrub", "large_tree"): 0.4,
            ("small_tree", "shrub"): 0.5,
            ("shrub", "shrub"): 0.75,
        }
    )
    np.testing.assert_array_equal(config.factor_matrix, config.factor_matrix.T)
    assert (
        config.min_distance_m(np.array([0]), np.array([1]), np.array([5.0]), np.array([3.0]))[0] == 0.7 * 8.0
    )
    with pytest.raises(TypeError):
        config.spacing_factor[("shrub", "shrub")] = 1.0
    with pytest.raises(ValueError, match="symmetric"):
        RepairConfig(spacing_factor={**RepairConfig().spacing_factor, ("shrub", "large_tree"): 0.9})
    with pytest.raises(ValueError, match="every pair"):
        RepairConfig(spacing_factor={("shrub", "shrub"): 0.75})


def test_bad_instance_arrays_are_rejected(path_site) -> None:
    _, field = path_site
    with pytest.raises(ValueError, match="radii"):
        repair(np.zeros((1, 2)), np.array([0.0]), np.array([0]), field)
    with pytest.raises(ValueError, match="classes"):
        repair(np.zeros((1, 2)), np.array([1.0]), np.array([3]), field)
    with pytest.raises(ValueError, match="inconsistent"):
        repair(np.zeros((2, 2)), np.array([1.0]), np.array([0]), field)
