import json
import math
import time

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import Polygon, box

from greenscapes.sim.style_metrics import (
    _edge_distance_m,
    best_mirror_axis,
    canopy_cover,
    clark_evans_r,
    layout_descriptors,
    linearity_pct,
    mirror_symmetry,
    open_lawn_fraction,
    orientation_entropy,
    row_fraction,
    soft_orientation_entropy,
    style_descriptors,
    to_epsg3857,
)


def _grid(nx: int, ny: int, dx: float, dy: float) -> np.ndarray:
    x, y = np.meshgrid(np.arange(nx) * dx, np.arange(ny) * dy)
    return np.column_stack([x.ravel() + 385_000.0, y.ravel() + 6_700_000.0])


def _rotate(xy: np.ndarray, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return xy @ np.array([[c, s], [-s, c]])


def test_web_mercator_of_known_points() -> None:
    xy = to_epsg3857(np.array([[0.0, 0.0], [180.0, 0.0], [-180.0, 0.0], [0.0, 45.0]]))
    assert np.allclose(xy[0], 0.0, atol=1e-6)
    assert xy[1, 0] == pytest.approx(20037508.342789244, abs=1e-3)  # π·6378137 m
    assert xy[2, 0] == pytest.approx(-20037508.342789244, abs=1e-3)
    # y = R·ln tan(π/4 + φ/2)
    assert xy[3, 1] == pytest.approx(6378137.0 * math.log(math.tan(math.pi / 4 + math.radians(45) / 2)))


def test_square_grid_entropy_is_ln2() -> None:
    # Each point's tied nearest neighbours point north–south and east–west equally often
    assert orientation_entropy(_grid(10, 10, 4.0, 4.0)) == pytest.approx(math.log(2.0), abs=1e-12)


def test_square_grid_rotated_off_the_bin_edges_is_ln2() -> None:
    xy = _rotate(_grid(12, 12, 5.0, 5.0), 17.0)
    assert orientation_entropy(xy) == pytest.approx(math.log(2.0), abs=1e-9)


def test_rectangular_grid_entropy_is_zero() -> None:
    assert orientation_entropy(_grid(8, 12, 6.0, 4.0)) == 0.0
    assert orientation_entropy(_rotate(_grid(8, 12, 6.0, 4.0), 33.0)) == 0.0


def test_straight_row_has_zero_entropy_and_full_linearity() -> None:
    xy = np.column_stack([np.linspace(0.0, 90.0, 10), np.linspace(0.0, 45.0, 10)])
    assert orientation_entropy(xy) == 0.0
    assert linearity_pct(xy) == 100.0  # the two ends count: both neighbours on one side (α = 0°)


def test_uniform_random_points() -> None:
    rng = np.random.default_rng(42)
    n = 2000
    xy = rng.uniform(0.0, 500.0, size=(n, 2))
    h = orientation_entropy(xy)
    # Plug-in entropy of a uniform 36-bin histogram is biased low by about (36 − 1)/(2n)
    assert 3.5 < h < math.log(36.0)
    # Poisson points: the directions to NN1 and NN2 are independent and uniform, so the angle
    # between them is uniform on [0°, 180°] and P(linear) = 2·5°/180° ≈ 5.56 %
    expected = 100.0 * 2 * 5.0 / 180.0
    sigma = 100.0 * math.sqrt(expected / 100 * (1 - expected / 100) / n)  # ≈ 0.51 %
    assert abs(linearity_pct(xy) - expected) < 4 * sigma


def test_linearity_is_rotation_and_translation_invariant() -> None:
    rng = np.random.default_rng(7)
    xy = rng.uniform(0.0, 200.0, size=(500, 2))
    base = linearity_pct(xy)
    for deg in (13.0, 90.0, 211.0):
        moved = _rotate(xy, deg) + np.array([1e5, -3e4])
        assert abs(linearity_pct(moved) - base) <= 100.0 / len(xy)
        assert orientation_entropy(moved) == pytest.approx(orientation_entropy(_rotate(xy, deg)), abs=1e-9)


def test_right_angle_is_not_linear() -> None:
    # Every point of an L of three: the corner sees its neighbours at 90°, the ends at 45°
    assert linearity_pct(np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])) == 0.0


def test_too_few_points() -> None:
    assert orientation_entropy(np.zeros((0, 2))) == 0.0
    assert orientation_entropy(np.array([[1.0, 2.0]])) == 0.0
    assert linearity_pct(np.array([[0.0, 0.0], [1.0, 1.0]])) == 0.0


def test_style_descriptors_of_a_lonlat_row() -> None:
    lon = np.linspace(24.950, 24.952, 9)
    d = style_descriptors(np.column_stack([lon, np.full(9, 60.17)]))
    assert d == {"orientation_entropy": 0.0, "linearity_pct": 100.0}


def test_bearings_either_side_of_north_share_a_bin() -> None:
    # A north–south row zigzagging by ±1°: bearings 1° and 179° mod 180° fall in the bin around 0°
    y = np.arange(20) * 5.0
    x = np.where(np.arange(20) % 2 == 0, 0.0, 5.0 * math.tan(math.radians(1.0)))
    assert orientation_entropy(np.column_stack([x, y])) == 0.0


# --- soft orientation entropy ---

#: Entropy of one bearing's quadratic-B-spline weights when it sits on a bin centre: (1/8, 3/4, 1/8)
H_ON_CENTRE = -(0.75 * math.log(0.75) + 2 * 0.125 * math.log(0.125))
ROTATIONS_DEG = np.arange(0.0, 10.0 + 1e-9, 0.5)


def test_soft_entropy_of_one_bearing_is_the_kernel_entropy() -> None:
    # A north–south row: every bearing is 0° (a bin centre), weights 1/8, 3/4, 1/8
    row = np.column_stack([np.zeros(10), np.arange(10) * 5.0])
    assert soft_orientation_entropy(row) == pytest.approx(H_ON_CENTRE, abs=1e-12)
    # Halfway between two centres (2.5°): weights 1/2, 1/2
    assert soft_orientation_entropy(_rotate(row, -2.5)) == pytest.approx(math.log(2.0), abs=1e-9)


def test_soft_entropy_of_square_grid_stays_in_its_bounds_at_every_rotation() -> None:
    # Two bearings 90° apart with equal weight: H = ln 2 + H(one kernel) ∈ [ln 4, ln 2 + H_ON_CENTRE]
    h = np.array([soft_orientation_entropy(_rotate(_grid(12, 12, 5.0, 5.0), deg)) for deg in ROTATIONS_DEG])
    assert np.all(h >= math.log(4.0) - 1e-9)
    assert np.all(h <= math.log(2.0) + H_ON_CENTRE + 1e-9)
    assert h.max() - h.min() <= 0.1
    assert h.max() < 1.5


def test_soft_entropy_is_rotation_stable_where_the_hard_one_is_not() -> None:
    # A square grid planted with 5 cm errors: its bearings spread by ~0.7°, so the hard histogram
    # jumps as the grid's rotation carries them across bin edges; the soft one does not
    rng = np.random.default_rng(3)
    xy = _grid(20, 20, 6.0, 6.0) + rng.normal(0.0, 0.05, size=(400, 2))
    soft = [soft_orientation_entropy(_rotate(xy, deg)) for deg in ROTATIONS_DEG]
    hard = [orientation_entropy(_rotate(xy, deg)) for deg in ROTATIONS_DEG]
    assert max(soft) - min(soft) <= 0.1
    assert max(hard) - min(hard) > 0.3


def test_soft_entropy_of_random_points_is_high_and_of_grids_low() -> None:
    xy = np.random.default_rng(42).uniform(0.0, 500.0, size=(2000, 2))
    assert 3.0 < soft_orientation_entropy(xy) <= math.log(36.0)
    assert soft_orientation_entropy(_grid(10, 10, 4.0, 4.0)) < 1.5
    # A rectangular grid has one bearing: between ln 2 and H_ON_CENTRE at any rotation
    for deg in (0.0, 2.5, 13.0):
        h = soft_orientation_entropy(_rotate(_grid(8, 12, 6.0, 4.0), deg))
        assert math.log(2.0) - 1e-9 <= h <= H_ON_CENTRE + 1e-9


def test_soft_entropy_wider_kernel_and_bad_bandwidths() -> None:
    row = np.column_stack([np.zeros(10), np.arange(10) * 5.0])
    # h = 2w: the bearing's weights are B₂(j/2) for j = −2…2 ∝ (1/8, 1/2, 3/4, 1/2, 1/8)
    w = np.array([1 / 8, 1 / 2, 3 / 4, 1 / 2, 1 / 8])
    p = w / w.sum()
    expected = float(-(p * np.log(p)).sum())
    assert soft_orientation_entropy(row, bandwidth_deg=10.0) == pytest.approx(expected, abs=1e-12)
    for bad in (1.0, 0.0, 61.0):
        with pytest.raises(ValueError, match="bandwidth"):
            soft_orientation_entropy(row, bandwidth_deg=bad)
    assert soft_orientation_entropy(np.array([[1.0, 2.0]])) == 0.0


# --- row fraction ---


def _allee(across_m: float, spacing_m: float = 6.0, trees: int = 20) -> np.ndarray:
    x = np.arange(trees) * spacing_m
    return np.vstack([np.column_stack([x, np.zeros(trees)]), np.column_stack([x, np.full(trees, across_m)])])


def test_double_allee_is_all_rows() -> None:
    # Rows 8 m apart, 6 m in-row spacing: the paper's linearity sees the inner trees' two along-row
    # neighbours (100 %) but not the 4 end trees (nearest along, second across: 90°), so 36/40
    allee = _allee(8.0)
    assert row_fraction(allee) == 1.0
    assert linearity_pct(allee) == 90.0
    assert row_fraction(_rotate(allee, 37.0) + np.array([1e5, -3e4])) == 1.0


def test_close_double_allee_is_all_rows_but_not_linear() -> None:
    # Rows 4 m apart: every tree's nearest neighbour is across the allée, its second along it
    # (α = 90°), so the paper's linearity is 0 while the row test finds both rows whole
    allee = _allee(4.0)
    assert row_fraction(allee) == 1.0
    assert linearity_pct(allee) == 0.0


def test_random_points_are_hardly_rows() -> None:
    xy = np.random.default_rng(0).uniform(0.0, 200.0, size=(300, 2))
    assert row_fraction(xy) < 0.15


def test_jittered_row_still_counts() -> None:
    # 30 trees 6 m apart with 1 m gaussian offsets across the row: with a 1.5 m tolerance about
    # 13 % lie beyond it from the row's axis, yet most sit in a locally fitted run
    for seed in range(5):
        rng = np.random.default_rng(seed)
        row = np.column_stack([np.arange(30) * 6.0, rng.normal(0.0, 1.0, 30)])
        assert row_fraction(row, tolerance_m=1.5) > 0.7


def test_gaps_in_a_row() -> None:
    line = np.column_stack([np.arange(4) * 6.0, np.zeros(4)])
    assert row_fraction(line) == 1.0
    # Three trees and a fourth 40 m on along the same line: 40 m > 2.5 × the median spacing (6 m)
    far = np.vstack([line[:3], [[52.0, 0.0]]])
    assert row_fraction(far) == 0.0
    # One tree missing from a row of 10: a 12 m gap is within 2.5 × 6 m, the row stays whole
    holed = np.column_stack([np.delete(np.arange(11) * 6.0, 5), np.zeros(10)])
    assert row_fraction(holed) == 1.0
    # Three missing (24 m > 15 m): two rows of 4, and a third of 3 is too short
    split = np.column_stack([np.r_[np.arange(4) * 6.0, 42.0 + np.arange(4) * 6.0, 84.0 + np.arange(3) * 6.0],
                             np.zeros(11)])  # fmt: skip
    assert row_fraction(split) == pytest.approx(8 / 11)


def test_points_off_the_line_are_not_in_the_row() -> None:
    # 10 trees in a row and 2 more 3 m beside it: those two are in no run
    row = np.column_stack([np.arange(10) * 6.0, np.zeros(10)])
    xy = np.vstack([row, [[15.0, 3.0], [33.0, -3.0]]])
    assert row_fraction(xy) == pytest.approx(10 / 12)
    # Within a 3.5 m tolerance they are: each is a near neighbour of the two row trees beside it
    assert row_fraction(xy, tolerance_m=3.5) == 1.0


def test_row_fraction_does_not_depend_on_point_order() -> None:
    rng = np.random.default_rng(11)
    xy = np.vstack([_allee(8.0) + 300.0, rng.uniform(0.0, 400.0, size=(400, 2))])
    base = row_fraction(xy)
    assert 0.05 < base < 0.5
    for seed in range(3):
        assert row_fraction(xy[np.random.default_rng(seed).permutation(len(xy))]) == base


def test_row_fraction_small_inputs() -> None:
    assert row_fraction(np.zeros((0, 2))) == 0.0
    assert row_fraction(np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0]])) == 0.0  # fewer than min_run
    assert row_fraction(np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0]]), min_run=3) == 1.0
    with pytest.raises(ValueError):
        row_fraction(np.zeros((5, 2)), min_run=1)


def test_row_fraction_of_3000_points_is_fast() -> None:
    rng = np.random.default_rng(5)
    x, y = np.meshgrid(np.arange(60) * 6.0, np.arange(50) * 7.0)
    grid = np.column_stack([x.ravel(), y.ravel()]) + rng.normal(0.0, 0.3, size=(3000, 2))
    start = time.perf_counter()
    f = row_fraction(grid)
    assert time.perf_counter() - start < 2.0
    assert f > 0.95


# --- Clark–Evans ---


def test_clark_evans_of_poisson_points_is_one_with_donnelly() -> None:
    # σ(R) ≈ 0.26136 / (0.5·√n) ≈ 0.012 for n = 2,000
    xy = np.random.default_rng(1).uniform(0.0, 1000.0, size=(2000, 2))
    assert abs(clark_evans_r(xy, 1000.0**2, perimeter_m=4000.0) - 1.0) < 0.05
    # Without the edge correction R is biased high
    assert clark_evans_r(xy, 1000.0**2) > clark_evans_r(xy, 1000.0**2, perimeter_m=4000.0)


def test_clark_evans_of_a_cluster_process_is_low() -> None:
    # Thomas process: 40 parents, 50 offspring each, gaussian σ = 3 m, in a 500 m square
    rng = np.random.default_rng(2)
    parents = rng.uniform(0.0, 500.0, size=(40, 2))
    xy = np.repeat(parents, 50, axis=0) + rng.normal(0.0, 3.0, size=(2000, 2))
    assert clark_evans_r(xy, 500.0**2, perimeter_m=2000.0) < 0.7


def test_clark_evans_of_a_hexagonal_lattice_is_the_maximum() -> None:
    a = 5.0
    i, j = np.meshgrid(np.arange(40), np.arange(40))
    xy = np.column_stack([((i + 0.5 * (j % 2)) * a).ravel(), (j * a * math.sqrt(3.0) / 2.0).ravel()])
    # Over the lattice's own Voronoi cells (√3/2·a² each) R = a / (0.5·√(√3/2)·a) = 2√2 / 3^¼
    assert clark_evans_r(xy, len(xy) * math.sqrt(3.0) / 2.0 * a**2) == pytest.approx(
        2.0 * math.sqrt(2.0) / 3.0**0.25, rel=1e-12
    )
    x0, y0, x1, y1 = xy[:, 0].min(), xy[:, 1].min(), xy[:, 0].max(), xy[:, 1].max()
    area = (x1 - x0 + a) * (y1 - y0 + a * math.sqrt(3.0) / 2.0)
    assert clark_evans_r(xy, area) > 1.9


def test_clark_evans_by_hand() -> None:
    # The corners of a 10 m square: r̄_obs = 10 m, n = 4, A = 100 m², P = 40 m
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
    assert clark_evans_r(xy, 100.0) == pytest.approx(10.0 / 2.5)
    expected = 0.5 * math.sqrt(100.0 / 4) + (0.0514 + 0.041 / 2.0) * 40.0 / 4
    assert clark_evans_r(xy, 100.0, perimeter_m=40.0) == pytest.approx(10.0 / expected)
    assert math.isnan(clark_evans_r(xy[:1], 100.0))


# --- canopy cover ---


def test_canopy_cover_of_one_disc() -> None:
    square = box(0.0, 0.0, 100.0, 100.0)
    assert canopy_cover(np.array([[50.0, 50.0]]), 5.0, square) == pytest.approx(math.pi * 25 / 1e4, rel=5e-3)


def test_canopy_cover_of_two_overlapping_discs() -> None:
    r, d = 5.0, 6.0
    lens = 2 * r**2 * math.acos(d / (2 * r)) - d / 2 * math.sqrt(4 * r**2 - d**2)
    xy = np.array([[40.0, 50.0], [40.0 + d, 50.0]])
    expected = (2 * math.pi * r**2 - lens) / 1e4
    assert canopy_cover(xy, r, box(0.0, 0.0, 100.0, 100.0)) == pytest.approx(expected, rel=5e-3)


def test_canopy_cover_of_a_disc_half_outside() -> None:
    # Centred on the region's edge; with per-tree radii, the other disc wholly outside
    xy = np.array([[0.0, 50.0], [-20.0, 50.0]])
    cover = canopy_cover(xy, np.array([5.0, 8.0]), box(0.0, 0.0, 100.0, 100.0))
    assert cover == pytest.approx(0.5 * math.pi * 25 / 1e4, rel=5e-3)


def test_canopy_cover_edge_cases() -> None:
    assert canopy_cover(np.zeros((0, 2)), 3.0, box(0.0, 0.0, 10.0, 10.0)) == 0.0
    assert canopy_cover(np.array([[5.0, 5.0]]), 20.0, box(0.0, 0.0, 10.0, 10.0)) == pytest.approx(1.0)
    assert math.isnan(canopy_cover(np.array([[5.0, 5.0]]), 2.0, Polygon()))
    with pytest.raises(ValueError):
        canopy_cover(np.array([[5.0, 5.0]]), -1.0, box(0.0, 0.0, 10.0, 10.0))


# --- mirror symmetry ---


def _mirrored_layout(
    axis_point: np.ndarray, bearing_deg: float, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """n points 2…30 m to the right of an axis, their mirror images, and classes (the same for both)."""
    rng = np.random.default_rng(seed)
    b = math.radians(bearing_deg)
    u, normal = np.array([math.sin(b), math.cos(b)]), np.array([math.cos(b), -math.sin(b)])
    along, off = rng.uniform(-40.0, 40.0, n), rng.uniform(2.0, 30.0, n)
    right = axis_point + along[:, None] * u + off[:, None] * normal
    left = axis_point + along[:, None] * u - off[:, None] * normal
    cls = rng.integers(0, 2, n)
    return np.vstack([right, left]), np.concatenate([cls, cls])


def test_a_mirrored_layout_is_symmetric() -> None:
    point = np.array([3.0, 7.0])
    xy, cls = _mirrored_layout(point, 30.0, 100, seed=0)
    assert mirror_symmetry(xy, point, 30.0, tolerance_m=0.01) == 1.0
    assert mirror_symmetry(xy, point, 210.0, tolerance_m=0.01, cls=cls) == 1.0  # same axis
    # Swap the classes of one side: no point 2 m or more off the axis finds its class mirrored
    swapped = np.concatenate([cls[:100], 1 - cls[100:]])
    assert mirror_symmetry(xy, point, 30.0, tolerance_m=0.01, cls=swapped) == 0.0
    assert mirror_symmetry(xy, point, 30.0, tolerance_m=0.01) == 1.0


def test_random_points_are_hardly_symmetric() -> None:
    # Expectation ≈ n·π·tol²/A + 2·tol·ℓ/A ≈ 0.06 + 0.02
    xy = np.random.default_rng(4).uniform(0.0, 100.0, size=(200, 2))
    assert mirror_symmetry(xy, np.array([50.0, 50.0]), 0.0, tolerance_m=1.0) < 0.2


def test_points_on_the_axis_are_their_own_mirror() -> None:
    axis = np.array([0.0, 0.0])
    assert mirror_symmetry(np.array([[0.5, 10.0]]), axis, 0.0, tolerance_m=1.0) == 1.0
    assert mirror_symmetry(np.array([[3.0, 10.0]]), axis, 0.0, tolerance_m=1.0) == 0.0
    # Bearing 90°: the axis runs east–west, (5, 3) mirrors to (5, −3)
    assert mirror_symmetry(np.array([[5.0, 3.0], [5.0, -3.0]]), axis, 90.0, tolerance_m=0.1) == 1.0
    assert math.isnan(mirror_symmetry(np.zeros((0, 2)), axis, 0.0))


def _rotated_rectangle(bearing_deg: float) -> Polygon:
    """A 160 m × 90 m rectangle centred at (500, 200) whose long sides have the given bearing."""
    return affinity.rotate(box(455.0, 120.0, 545.0, 280.0), -bearing_deg, origin=(500.0, 200.0))


def test_best_mirror_axis_finds_the_rectangle_axis() -> None:
    region = _rotated_rectangle(30.0)
    centre = np.array([500.0, 200.0])
    for bearing in (30.0, 120.0):  # the long axis, then the short one
        xy, cls = _mirrored_layout(centre, bearing, 60, seed=1)
        point, found = best_mirror_axis(xy, region, cls=cls)
        assert np.allclose(point, centre)
        assert found == pytest.approx(bearing, abs=1e-6)
        assert mirror_symmetry(xy, point, found, cls=cls) == 1.0


def test_best_mirror_axis_tries_the_candidates() -> None:
    region = _rotated_rectangle(30.0)
    centre = np.array([500.0, 200.0])
    xy, _ = _mirrored_layout(centre, 75.0, 60, seed=2)
    _, without = best_mirror_axis(xy, region, tolerance_m=0.5)
    assert without in (pytest.approx(30.0), pytest.approx(120.0))
    _, found = best_mirror_axis(xy, region, tolerance_m=0.5, candidates_deg=np.array([0.0, 255.0]))
    assert found == pytest.approx(75.0)


# --- open lawn ---


def test_open_lawn_without_trees() -> None:
    lawn = open_lawn_fraction(np.zeros((0, 2)), 5.0, box(0.0, 0.0, 100.0, 50.0))
    assert lawn["open_fraction"] == 1.0
    assert 25.0 - 1.0 <= lawn["largest_open_disc_m"] <= 25.0  # half the width, less ≤ h/√2


def test_open_lawn_with_one_tree_in_the_middle() -> None:
    region = box(0.0, 0.0, 100.0, 50.0)
    tree = np.array([[50.0, 25.0]])
    lawn = open_lawn_fraction(tree, 5.0, region)
    assert lawn["open_fraction"] == pytest.approx(1.0 - math.pi * 25.0 / 5000.0, abs=2e-3)
    # The largest disc touches the west edge, a long side and the crown: centre (ρ, 25 + δ) with
    # ρ = 25 − δ and ρ + 5 = √((50 − ρ)² + δ²), i.e. δ² + 110·δ − 275 = 0
    delta = (-110.0 + math.sqrt(110.0**2 + 4 * 275.0)) / 2.0
    rho = 25.0 - delta
    assert rho - 1.0 / math.sqrt(2.0) <= lawn["largest_open_disc_m"] <= rho + 1e-9
    # Crowns reaching twice as far leave π·(2r)² less open
    wide = open_lawn_fraction(tree, 5.0, region, reach_factor=2.0)
    assert wide["open_fraction"] == pytest.approx(1.0 - math.pi * 100.0 / 5000.0, abs=3e-3)
    assert wide["largest_open_disc_m"] == lawn["largest_open_disc_m"]  # the disc avoids the crown itself


def test_open_lawn_under_full_canopy_and_outside_cells() -> None:
    lawn = open_lawn_fraction(np.array([[5.0, 5.0]]), 20.0, box(0.0, 0.0, 10.0, 10.0))
    assert lawn == {"open_fraction": 0.0, "largest_open_disc_m": 0.0}
    thin = open_lawn_fraction(np.zeros((0, 2)), 1.0, box(0.0, 0.0, 10.0, 0.2), resolution_m=1.0)
    assert all(math.isnan(v) for v in thin.values())


def test_edge_distance_is_exact_for_mixed_radii() -> None:
    rng = np.random.default_rng(9)
    xy = rng.uniform(0.0, 100.0, size=(200, 2))
    r = rng.choice([0.5, 2.0, 12.0], size=200)
    q = rng.uniform(-10.0, 110.0, size=(500, 2))
    brute = (np.linalg.norm(q[:, None, :] - xy[None, :, :], axis=2) - r).min(axis=1)
    assert np.allclose(_edge_distance_m(xy, r, q), brute, atol=1e-12)


# --- all of them ---


def _park(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, Polygon]:
    """An allée of 2 × 20 large trees, 30 random small trees and 50 shrubs on a 200 m × 100 m lot."""
    rng = np.random.default_rng(seed)
    xy = np.vstack([_allee(8.0) + np.array([40.0, 46.0]), rng.uniform(0.0, 100.0, size=(80, 2)) * [2.0, 1.0]])
    cls = np.concatenate([np.zeros(40, int), np.ones(30, int), np.full(50, 2)])
    radius = np.where(cls == 0, 4.0, np.where(cls == 1, 2.5, 1.0))
    return xy, radius, cls, box(0.0, 0.0, 200.0, 100.0)


def test_layout_descriptors_of_a_park() -> None:
    xy, radius, cls, lot = _park(0)
    planting = box(20.0, 30.0, 180.0, 70.0)
    lonlat = np.column_stack([24.9 + xy[:, 0] / 55_000.0, 60.17 + xy[:, 1] / 111_000.0])
    d = layout_descriptors(xy, radius, cls, lot, planting=planting, lonlat_deg=lonlat)
    assert list(d) == [
        "trees_per_ha", "canopy_cover_lot", "canopy_cover_planting", "clark_evans_r", "mirror_symmetry",
        "mirror_axis_bearing_deg", "open_lawn_fraction", "largest_open_disc_m", "row_fraction",
        "soft_orientation_entropy", "orientation_entropy", "linearity_pct",
    ]  # fmt: skip
    json.dumps(d, allow_nan=False)
    assert all(type(v) is float for v in d.values())
    trees = cls < 2
    assert d["trees_per_ha"] == pytest.approx(70 / 2.0)
    assert d["canopy_cover_lot"] == canopy_cover(xy[trees], radius[trees], lot)
    assert d["canopy_cover_planting"] == canopy_cover(xy[trees], radius[trees], planting)
    assert d["clark_evans_r"] == clark_evans_r(xy[trees], 2e4, perimeter_m=600.0)
    assert d["row_fraction"] == row_fraction(xy[trees])
    assert d["row_fraction"] >= 40 / 70  # the allée at least
    assert d["soft_orientation_entropy"] == soft_orientation_entropy(xy[trees])
    assert d["mirror_axis_bearing_deg"] in (pytest.approx(0.0), pytest.approx(90.0))
    lawn = open_lawn_fraction(xy[trees], radius[trees], lot)
    assert d["open_lawn_fraction"] == lawn["open_fraction"]
    assert d["largest_open_disc_m"] == lawn["largest_open_disc_m"]
    assert {k: d[k] for k in ("orientation_entropy", "linearity_pct")} == style_descriptors(lonlat[trees])


def test_layout_descriptors_of_a_mirrored_lot() -> None:
    # The allée centred on the lot and mirrored about its long axis (east–west, 90°)
    xy, radius, cls = _allee(8.0) + np.array([43.0, 46.0]), 4.0, np.zeros(40, int)
    d = layout_descriptors(xy, radius, cls, box(0.0, 0.0, 200.0, 100.0))
    assert d["mirror_symmetry"] == 1.0
    assert d["mirror_axis_bearing_deg"] == pytest.approx(90.0)
    assert d["canopy_cover_planting"] is None
    assert "orientation_entropy" not in d


def test_layout_descriptors_with_fewer_than_two_trees() -> None:
    lot = box(0.0, 0.0, 100.0, 100.0)
    xy = np.array([[50.0, 50.0], [20.0, 20.0], [70.0, 30.0]])
    d = layout_descriptors(xy, 3.0, np.array([0, 2, 2]), lot, lonlat_deg=np.zeros((3, 2)))
    json.dumps(d, allow_nan=False)
    assert d["trees_per_ha"] == 1.0
    assert d["canopy_cover_lot"] == pytest.approx(math.pi * 9.0 / 1e4, rel=5e-3)
    assert d["open_lawn_fraction"] == pytest.approx(1.0 - math.pi * 9.0 / 1e4, abs=1e-3)
    for key in ("clark_evans_r", "mirror_symmetry", "mirror_axis_bearing_deg", "row_fraction",
                "soft_orientation_entropy", "orientation_entropy", "linearity_pct"):  # fmt: skip
        assert d[key] is None
    with pytest.raises(ValueError, match="lot"):
        layout_descriptors(xy, 3.0, np.array([0, 2, 2]), Polygon())
