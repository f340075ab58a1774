"""A planted belt between the main road and the receivers raises the receivers' mean attenuation on a
real site (the demo, Vanha kirkkopuisto), and a deeper belt raises it more."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from greenscapes.config import SiteConfig
from greenscapes.evaluate import Evaluator
from greenscapes.layout.viewpoints import choose_viewpoints
from greenscapes.pipeline import load_site
from greenscapes.plants.species import load_library
from greenscapes.scene import Scene, StaticScene, build_scene
from greenscapes.sim.acoustics import source_roads

#: The belt: privet (a dense 4 m shrub) of crown radius 2 m, 3 m apart along each row, rows 3 m
#: apart from the planting edge nearest the road inwards, within 60 m of the source; odd rows are
#: shifted by half a spacing (staggered).
SPECIES, RADIUS_M, SPACING_M, ROW_GAP_M, REACH_M = "Ligustrum vulgare", 2.0, 3.0, 3.0, 60.0
#: Band width [m] of the planting pixels a row is drawn from.
BAND_M = 0.4


def _belt_rows(static: StaticScene, source_xy: np.ndarray, n_rows: int) -> list[np.ndarray]:
    """Per row, (m, 2) plant centres on planting pixels at distance d₀ + k·ROW_GAP_M (d₀ the planting's
    nearest approach) from the source's road, ordered and spaced along the row."""
    masks = static.masks
    rows, cols = np.nonzero(masks.planting)
    xy = masks.grid.pixel_to_world_xy(np.column_stack([cols + 0.5, rows + 0.5]))
    xy = xy[np.hypot(*(xy - source_xy).T) <= REACH_M]
    road = source_roads(static.site)
    d = shapely.distance(shapely.points(xy), road)
    # the direction along the edge: the principal axis of the first row's band
    first = xy[d < d.min() + BAND_M]
    axis = np.linalg.svd(first - first.mean(axis=0), full_matrices=False)[2][0]
    out = []
    for k in range(n_rows):
        band = xy[(d >= d.min() + k * ROW_GAP_M) & (d < d.min() + k * ROW_GAP_M + BAND_M)]
        t = band @ axis
        order = np.argsort(t, kind="stable")
        chosen, next_t = [], t.min() + (k % 2) * SPACING_M / 2
        for i in order:
            if t[i] >= next_t:
                chosen.append(i)
                next_t = t[i] + SPACING_M
        out.append(band[chosen])
    return out


def _present(value: float | None) -> float:
    assert value is not None
    return value


@pytest.fixture(scope="module")
def belts() -> tuple[Evaluator, list[Scene]]:
    loaded = load_site(None, None, SiteConfig())
    site, masks = loaded.site, loaded.masks
    lib = load_library()
    static = StaticScene(site, masks, choose_viewpoints(site, masks), lib)
    evaluator = Evaluator(static)
    rows = _belt_rows(static, evaluator.acoustic_model.source_m[:2], 3)
    j = lib.index(SPECIES)
    scenes = []
    for n in range(4):
        xy = np.vstack([np.zeros((0, 2)), *rows[:n]])
        scenes.append(build_scene(xy, np.full(len(xy), RADIUS_M), np.full(len(xy), lib.class_index[j]),
                                  static, seed=0, species=np.full(len(xy), j)))  # fmt: skip
    return evaluator, scenes


def test_a_deeper_belt_attenuates_more(belts: tuple[Evaluator, list[Scene]]) -> None:
    """acoustic_db_mean(no belt) < (1 row) < (2 rows) < (3 rows); the rows stand on the planting mask
    between the road and the receivers."""
    evaluator, scenes = belts
    masks = evaluator.static.masks
    road = source_roads(evaluator.static.site)
    receivers = evaluator.acoustic_model.receivers_m[:, :2]
    deepest = scenes[-1].xy_m
    rows, cols = masks.grid.pixel_index(deepest)
    assert np.all(masks.planting[rows, cols]) and len(deepest) > 30
    assert max(road.distance(shapely.Point(p)) for p in deepest) < min(
        road.distance(shapely.Point(p)) for p in receivers
    )
    means = [_present(evaluator.values(s)["acoustic_db_mean"]) for s in scenes]
    print("acoustic_db_mean, 0-3 rows [dB]:", means)
    assert means[0] == 0.0
    assert means[0] < means[1] < means[2] < means[3], means
    # the receiver nearest the source stands right behind the belt: it hears the most of it
    nearest = int(np.argmin(np.hypot(*(receivers - evaluator.acoustic_model.source_m[:2]).T)))
    per_receiver = evaluator.acoustic_model.evaluate(scenes[-1]).attenuation_db
    assert per_receiver[nearest] == per_receiver.max()
