"""The exact distance transforms and their windows against scipy on the whole raster: random
masks, and the setbacks, the style engine's distance maps and the repair's fields of real lots
(central Helsinki, the demo), at the batch's 0.5 m and at a resolution that is no power of two."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from greenscapes.config import SiteConfig
from greenscapes.layout.context import build_context
from greenscapes.layout.repair import RepairField
from greenscapes.pipeline.site import load_site
from greenscapes.site.classes import CLASS_ID
from greenscapes.site.distance import distance_px, distance_to_obstacles_px, mask_window
from greenscapes.site.raster import Masks
from tests.paths import HELSINKI

#: A large park with paths, buildings and water (Kaisaniemen puisto), a small grass lot, and a
#: lot whose grass is 1 m² (its planting mask is empty).
LOTS = ("relation/6627217", "way/8042613", "way/586357277")


def test_distance_px_is_scipy_bit_for_bit_on_random_masks() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        h, w = rng.integers(1, 70, 2)
        target = rng.random((h, w)) < rng.choice([0.002, 0.02, 0.2, 0.6, 0.95])
        target[rng.integers(h), rng.integers(w)] = True
        assert np.array_equal(distance_px(target), distance_transform_edt(~target))
        obstacle = rng.random((h, w)) < rng.choice([0.05, 0.3, 0.9])
        padded = np.pad(obstacle, 1, constant_values=True)
        assert np.array_equal(distance_to_obstacles_px(obstacle), distance_transform_edt(~padded)[1:-1, 1:-1])
    assert np.isinf(distance_px(np.zeros((3, 4), dtype=bool))).all()
    assert mask_window(np.zeros((3, 4), dtype=bool), 1) is None


def _reference_planting(masks: Masks, config: SiteConfig, sampled: bool) -> np.ndarray:
    """The planting mask by one scipy transform per setback value on the whole raster: with
    ``sampled``, in metres (``sampling=r``, the former code), else in pixels times r."""
    res = masks.grid.resolution_m
    clear = np.ones(masks.grid.shape, dtype=bool)
    by_value: dict[float, list[int]] = {}
    for cls, setback in config.setbacks_m.items():
        by_value.setdefault(float(setback), []).append(CLASS_ID[cls])
    by_value.setdefault(config.lot_edge_setback_m, [])
    for setback_m, ids in by_value.items():
        obstacle = np.isin(masks.classes, ids)
        if setback_m == config.lot_edge_setback_m:
            obstacle |= ~masks.lot
        if setback_m <= 0 or not obstacle.any():
            continue
        d = (
            distance_transform_edt(~obstacle, sampling=res)
            if sampled
            else distance_transform_edt(~obstacle) * res
        )
        clear &= d > setback_m
    return masks.editable & clear


@pytest.mark.skipif(not HELSINKI.exists(), reason="needs ../shared/data/osm/helsinki_center.osm.pbf")
@pytest.mark.parametrize("resolution_m", [0.5, 0.37])
@pytest.mark.parametrize("lot", LOTS)
def test_windowed_transforms_equal_the_whole_raster(lot: str, resolution_m: float) -> None:
    config = SiteConfig(margin_m=20.0, resolution_m=resolution_m)
    if lot == "way/586357277":
        config = SiteConfig(margin_m=0.0, resolution_m=resolution_m, lot_edge_setback_m=0.0)
    loaded = load_site(HELSINKI, lot, config)
    masks, res = loaded.masks, resolution_m
    assert np.array_equal(masks.planting, _reference_planting(masks, config, sampled=False))
    if resolution_m == 0.5:  # a power of two: the same bits as the former metric transform
        assert np.array_equal(masks.planting, _reference_planting(masks, config, sampled=True))
    context = build_context(loaded.site, masks)
    assert np.array_equal(context.depth_m, distance_transform_edt(masks.planting) * res)
    obstacle = masks.exclusion | masks.paths | ~masks.lot
    padded = np.pad(obstacle, 1, constant_values=True)
    outside = distance_transform_edt(~padded)[1:-1, 1:-1] * res
    assert np.array_equal(context.clear_m, outside - 0.5 * res)
    field = RepairField.from_masks(masks)
    inside = distance_transform_edt(padded)[1:-1, 1:-1] * res
    sdf = np.where(obstacle, 0.5 * res - inside, outside - 0.5 * res).astype(np.float32)
    assert np.array_equal(field.sdf_m, sdf)
    if resolution_m == 0.5:  # and the former metric transforms
        outside = distance_transform_edt(~padded, sampling=res)[1:-1, 1:-1]
        inside = distance_transform_edt(padded, sampling=res)[1:-1, 1:-1]
        sdf = np.where(obstacle, 0.5 * res - inside, outside - 0.5 * res).astype(np.float32)
        assert np.array_equal(field.sdf_m, sdf)
    # snapping inside the planting box (its own transform) and anywhere (the whole raster's)
    window = mask_window(masks.planting, 0)
    assert window is not None
    idx = distance_transform_edt(~masks.planting, return_distances=False, return_indices=True)
    whole = idx[0] * masks.grid.width_px + idx[1]
    assert np.array_equal(field.nearest_planting, whole)
    rows, cols = np.mgrid[window]
    centres = masks.grid.pixel_to_world_xy(np.column_stack([cols.ravel() + 0.5, rows.ravel() + 0.5]))
    snapped = field.snap(centres)
    r, c = np.divmod(whole[rows.ravel(), cols.ravel()], masks.grid.width_px)
    assert np.array_equal(snapped, masks.grid.pixel_to_world_xy(np.column_stack([c + 0.5, r + 0.5])))
