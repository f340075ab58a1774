"""The acoustic diffusion model: analytic free field, steady = transient, attenuation orderings, the site."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyamg
import pytest
import scipy.sparse as sp
import shapely

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError, InputError
from greenscapes.pipeline import load_site
from greenscapes.report.acoustic_plots import acoustic_slice_picture, transient_picture
from greenscapes.sim.acoustic_grid import (
    AcousticConfig,
    Crowns,
    VoxelGrid,
    free_path_m,
    mean_chord_m,
    stencil_form,
    stencil_gauss_seidel,
    stencil_matrix,
    update_stencil_form,
)
from greenscapes.sim.acoustics import MAX_COARSE, AcousticModel, road_source_xy, site_set_up, source_roads

H = 2.0


def _belt(x_m: float, y_m: float, thickness_m: float, length_m: float, k_ac: float = 0.5) -> Crowns:
    """One elongated crown (a belt along y, 10 m high) with a large tree's descriptors."""
    chord = mean_chord_m(np.array([6.0]), np.array([6.0]), np.array([7.0]))
    return Crowns(
        centre_m=np.array([[x_m, y_m, 6.0]]),
        axes_m=np.array([[thickness_m / 2, length_m / 2, 5.0]]),
        free_path_m=free_path_m(np.array([k_ac]), chord),
        s_rand=np.array([0.997]),
        d_n=np.array([0.78]),
        mu=np.array([[0.0, 0.04, 0.999]]),
    )


@pytest.fixture(scope="module")
def strip() -> AcousticModel:
    """An open 120 m × 80 m × 16 m site, source at (10, 40) m, receivers behind x = 60 m at x = 80 m,
    in front at x = 30 m and beside (y = 72 m, past the end of a 50 m belt centred at y = 30 m)."""
    grid = VoxelGrid((0.0, 0.0), (8, 40, 60), H)
    receivers = [[80.0, y, 2.0] for y in (30.0, 35.0, 40.0)] + [[30.0, 30.0, 2.0], [80.0, 72.0, 2.0]]
    return AcousticModel.from_grid(
        grid, np.zeros(grid.size, bool), np.array([10.0, 40.0, 0.5]), np.array(receivers), AcousticConfig()
    )


def test_free_field_matches_the_analytic_solution() -> None:
    """Ē(r) = Q/(4πD r)·exp(−r·√(λ/D)) for constant D, λ.

    Full space in effect: a 61³ grid with the source at the centre voxel, 30 cells from the E = 0
    faces and from the (reflecting) ground, κ = h·√(λ/D) = 0.2 so the images are ~e⁻¹² weaker; the
    discrete source is q = Q/h³ in its voxel. The shell mean of Ē/Ē_exact over voxels with
    |r/h − R| < ½ is within 3 % for R = 3..15 cells; single voxels differ by the lattice anisotropy
    (≤ 7 % at R = 3 on the axes, within 3 % from R = 5)."""
    n = 61
    config = AcousticConfig(voxel_m=H, height_m=n * H, air_absorption_db_per_km=346.0, rtol=1e-10)
    grid = VoxelGrid((0.0, 0.0), (n, n, n), H)
    c = n // 2
    src = np.full(3, (c + 0.5) * H)
    model = AcousticModel.from_grid(grid, np.zeros(grid.size, bool), src, src[None], config)
    d, lam = config.air_diffusion_m2_s, config.air_decay_per_s
    assert H * np.sqrt(lam / d) == pytest.approx(0.2, rel=0.01)
    k, j, i = np.indices(grid.shape) - c
    r = np.sqrt(i * i + j * j + k * k) * H
    with np.errstate(divide="ignore"):
        exact = config.source_energy_j / (4 * np.pi * d * r) * np.exp(-r * np.sqrt(lam / d))
    ratio = model.free.reshape(grid.shape) / exact
    for shell in range(3, 16):
        sel = np.abs(r / H - shell) < 0.5
        assert ratio[sel].mean() == pytest.approx(1.0, abs=0.03), shell
        assert np.all(np.abs(ratio[sel] - 1) < (0.07 if shell < 5 else 0.03)), shell


def test_steady_solution_equals_the_time_integrated_transient(tmp_path: Path) -> None:
    """Δt·Σ Eⁿ of forward Euler from the impulse converges to A⁻¹q: within 1 % at the receivers."""
    grid = VoxelGrid((0.0, 0.0), (6, 12, 16), H)
    building = np.zeros(grid.shape, bool)
    building[:4, 2:5, 10:13] = True
    model = AcousticModel.from_grid(
        grid, building, np.array([3.0, 12.0, 0.5]), np.array([[26.0, 12.0, 2.0], [18.0, 20.0, 2.0]]),
        AcousticConfig(rtol=1e-8),
    )  # fmt: skip
    crowns = _belt(14.0, 12.0, 4.0, 12.0)
    steady, _ = (model.set_vegetation(crowns), model.solve_loaded())[1]
    run = model.transient(crowns, until=1e-7, sample_every=10)
    np.testing.assert_allclose(model.at_receivers(run.integral), model.at_receivers(steady), rtol=0.01)
    np.testing.assert_allclose(run.integral, steady, rtol=0.01, atol=1e-3 * steady.max())
    # the CFL step keeps forward Euler stable: no negative or growing energy at the receivers
    assert np.isfinite(run.receivers).all() and (run.receivers >= 0).all()
    assert (run.receivers[-1] < 1e-3 * run.receivers.max(axis=0)).all()
    transient_picture(run, tmp_path / "transient.png")
    assert (tmp_path / "transient.png").stat().st_size > 0


def test_no_vegetation_gives_zero_attenuation(strip: AcousticModel) -> None:
    result = strip.evaluate_crowns(Crowns.empty())
    assert result.iterations == 0 and result.acoustic_db == 0.0
    np.testing.assert_array_equal(result.attenuation_db, 0.0)
    far_away = _belt(60.0, 40.0, 4.0, 10.0)
    far_away = dataclasses.replace(far_away, centre_m=np.array([[500.0, 500.0, 6.0]]))
    np.testing.assert_array_equal(strip.evaluate_crowns(far_away).attenuation_db, 0.0)


def test_attenuation_grows_with_k_ac_and_belt_thickness(strip: AcousticModel) -> None:
    behind = slice(0, 3)
    by_k = [strip.evaluate_crowns(_belt(60.0, 40.0, 10.0, 70.0, k)).attenuation_db[behind].mean()
            for k in (0.2, 0.4, 0.6)]  # fmt: skip
    by_width = [strip.evaluate_crowns(_belt(60.0, 40.0, w, 70.0)).attenuation_db[behind].mean()
                for w in (4.0, 10.0, 20.0)]  # fmt: skip
    assert 0 < by_k[0] < by_k[1] < by_k[2]
    assert 0 < by_width[0] < by_width[1] < by_width[2]


def test_fig4_setup_orders_front_beside_behind(strip: AcousticModel, tmp_path: Path) -> None:
    """Fig. 4 set-up: the source near a corner (10, 40) m of the strip's west edge, a 50 m belt along
    y centred at (60, 30) m, 16 m thick. Receivers in front of the belt (30, 30) m gain a little
    (energy held back by the belt), the receiver beside it (80, 72) m past the belt's end is partly
    screened, those behind it (80, 30–40) m most: ΔL_front < ΔL_beside < ΔL_behind."""
    result = strip.evaluate_crowns(_belt(60.0, 30.0, 16.0, 50.0))
    front, beside, behind = (
        result.attenuation_db[3],
        result.attenuation_db[4],
        result.attenuation_db[:2].mean(),
    )
    assert front < beside < behind
    assert front < 0.1 and behind > 0.5
    acoustic_slice_picture(result, tmp_path / "level.png")
    acoustic_slice_picture(result, tmp_path / "dl.png", quantity="attenuation")
    assert (tmp_path / "level.png").stat().st_size > 0 and (tmp_path / "dl.png").stat().st_size > 0


def test_deterministic_and_jacobi_agrees(strip: AcousticModel) -> None:
    crowns = _belt(60.0, 40.0, 10.0, 70.0)
    first = strip.evaluate_crowns(crowns)
    strip.evaluate_crowns(_belt(40.0, 20.0, 6.0, 20.0))  # another scene in between
    again = strip.evaluate_crowns(crowns)
    np.testing.assert_array_equal(first.attenuation_db, again.attenuation_db)
    np.testing.assert_array_equal(first.ear_with, again.ear_with)
    jacobi = AcousticModel.from_grid(strip.grid, strip.building, strip.source_m, strip.receivers_m,
                                     AcousticConfig(preconditioner="jacobi", rtol=1e-8))  # fmt: skip
    np.testing.assert_allclose(jacobi.evaluate_crowns(crowns).attenuation_db, first.attenuation_db, atol=0.01)


@pytest.mark.parametrize(
    "bad",
    [{"voxel_m": 0.0}, {"leaf_absorption": 1.5}, {"preconditioner": "ilu"}, {"rtol": -1.0},
     {"stability_safety": 1.0}, {"receiver_height_m": 30.0}, {"n_receivers": 0},
     {"receiver_tol_db": 0.0}],
)  # fmt: skip
def test_bad_config(bad: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        AcousticConfig(**bad)  # type: ignore[arg-type]


def test_demo_site_source_receivers_and_no_road() -> None:
    loaded = load_site(None, None, SiteConfig())
    site, masks = loaded.site, loaded.masks
    sx, sy = road_source_xy(site)
    primary = [r for r in site.regions_of("road") if r.road_class == "primary"]
    assert min(r.geometry.distance(shapely.Point(sx, sy)) for r in primary) < 1e-6
    model = AcousticModel(site, masks)
    assert model.receivers_m.shape == (8, 3) and np.all(model.receivers_m[:, 2] == 2.0)
    rows, cols = masks.grid.pixel_index(model.receivers_m[:, :2])
    assert np.all(masks.paths[rows, cols] & masks.lot[rows, cols])
    assert len({tuple(r) for r in model.receivers_m}) == 8
    assert model.building.any()
    no_road = dataclasses.replace(site, regions=tuple(r for r in site.regions if r.cls != "road"))
    with pytest.raises(InputError, match="no road"):
        AcousticModel(no_road, masks)
    with pytest.raises(InputError, match="outside the site"):
        AcousticModel(site, masks, source=(1e5, 0.0))


@pytest.mark.parametrize("where", ["demo", "kaisaniemi"])
def test_receivers_stand_on_the_paths_away_from_the_source(
    where: str, request: pytest.FixtureRequest
) -> None:
    """8 distinct receivers on path pixels inside the lot, each at least 15 m from the source point
    and from the main road it stands for, evenly spread (no two within 20 m), deterministic."""
    if where == "demo":
        loaded = load_site(None, None, SiteConfig())
        site, masks = loaded.site, loaded.masks
    else:
        from greenscapes.site.raster import rasterize_site

        site = request.getfixturevalue("kaisaniemi")
        masks = rasterize_site(site, SiteConfig())
    placed = site_set_up(site, masks)
    recv, src = placed.receivers_m, placed.source_m
    assert placed.receiver_surface == "paths" and recv.shape == (8, 3)
    rows, cols = masks.grid.pixel_index(recv[:, :2])
    assert np.all(masks.paths[rows, cols] & masks.lot[rows, cols])
    assert np.all(shapely.contains_xy(site.lot, recv[:, 0], recv[:, 1]))
    assert np.all(np.hypot(*(recv[:, :2] - src[:2]).T) >= 15.0)
    roads = source_roads(site)
    assert min(roads.distance(shapely.Point(p)) for p in recv[:, :2]) >= 15.0
    gaps = np.hypot(*(recv[:, None, :2] - recv[None, :, :2]).transpose(2, 0, 1))
    assert gaps[np.triu_indices(8, 1)].min() > 20.0
    assert np.array_equal(site_set_up(site, masks).receivers_m, recv)


def test_receivers_fall_back_to_grass_then_to_fewer() -> None:
    """Without paths far enough the receivers stand on the lot's grass; when nothing lies far enough
    there are none, and both means are NaN (absent for the Evaluator), without a solve."""
    loaded = load_site(None, None, SiteConfig())
    site, masks = loaded.site, loaded.masks
    no_paths = dataclasses.replace(masks, paths=np.zeros_like(masks.paths))
    grass = site_set_up(site, no_paths)
    assert grass.receiver_surface == "grass" and len(grass.receivers_m) == 8
    rows, cols = masks.grid.pixel_index(grass.receivers_m[:, :2])
    assert np.all(masks.editable[rows, cols])
    none = site_set_up(site, masks, AcousticConfig(min_source_distance_m=1e4))
    assert none.receiver_surface == "none" and none.receivers_m.shape == (0, 3)
    grid = VoxelGrid((0.0, 0.0), (4, 10, 10), H)
    model = AcousticModel.from_grid(grid, np.zeros(grid.size, bool), np.array([10.0, 10.0, 0.5]),
                                    np.zeros((0, 3)), AcousticConfig())  # fmt: skip
    result = model.evaluate_crowns(_belt(12.0, 10.0, 4.0, 8.0))
    assert result.attenuation_db.shape == (0,) and np.isnan(result.acoustic_db)
    assert np.isnan(result.attenuation_db_mean)


def test_far_receivers_match_a_tight_solve() -> None:
    """Three walls with alternating gaps between the source and the far receivers (Ē there 10³–10¹⁰
    below the near receiver's): every ΔL within 0.05 dB of a 10⁻¹⁰ solve. The residual stop alone
    with the constant-candidate hierarchy (the former solver) was off by 0.09 dB at the farthest."""
    grid = VoxelGrid((0.0, 0.0), (8, 30, 100), H)
    building = np.zeros(grid.shape, bool)
    building[:6, 4:30, 20:24] = True  # wall at x = 40–48 m, gap at y < 8 m
    building[:6, 0:22, 50:54] = True  # wall at x = 100–108 m, gap at y > 44 m
    building[:6, 4:30, 75:79] = True  # wall at x = 150–158 m, gap at y < 8 m
    receivers = np.array([[20.0, 30.0, 2.0], [80.0, 30.0, 2.0], [130.0, 50.0, 2.0], [190.0, 50.0, 2.0]])
    belts = [_belt(30.0, 12.0, 10.0, 24.0), _belt(76.0, 30.0, 8.0, 50.0), _belt(120.0, 50.0, 8.0, 20.0)]
    crowns = Crowns(
        *(np.concatenate([getattr(b, f.name) for b in belts]) for f in dataclasses.fields(Crowns))
    )
    model = AcousticModel.from_grid(grid, building, np.array([6.0, 30.0, 0.5]), receivers, AcousticConfig())
    free = model.at_receivers(model.free)
    assert free[0] / free[1:].max() > 1e3 and free[0] / free[-1] > 1e9
    result = model.evaluate_crowns(crowns)
    tight = model.result(*model.solve_loaded(rtol=1e-10, tol_db=1e-6))
    assert np.all(result.attenuation_db[1:] > 0.5)
    np.testing.assert_allclose(result.attenuation_db, tight.attenuation_db, atol=0.05)
    assert result.acoustic_db == pytest.approx(tight.acoustic_db, abs=0.05)


def test_stencil_gauss_seidel_equals_the_csr_sweep() -> None:
    """The stencil-form sweep of the finest level against pyamg's CSR Gauss–Seidel (forward, then
    backward) on a random symmetric 7-point operator, and after rewriting some of its rows (the
    stencil form keeps the upper neighbours only: A must stay symmetric)."""
    shape = (3, 4, 5)
    rng = np.random.default_rng(3)
    a = stencil_matrix(shape)
    off = a.copy()
    off.data[:] = -rng.uniform(0.1, 1.0, len(a.data))
    off = sp.triu(off, k=1)
    off = (off + off.T).tocsr()
    matrix = off + sp.diags(-np.asarray(off.sum(axis=1)).ravel() + rng.uniform(0.5, 1.0, a.shape[0]))
    matrix = matrix.tocsr()
    matrix.sort_indices()
    inv_diag, face = stencil_form(matrix, shape)
    b = rng.normal(size=a.shape[0])
    for _ in range(2):
        x = rng.normal(size=a.shape[0])
        fast = x.astype(np.float32)
        stencil_gauss_seidel(fast, b.astype(np.float32), inv_diag, face, shape)
        ref = x.copy()
        n = len(b)
        for start, stop, step in ((0, n, 1), (n - 1, -1, -1)):
            pyamg.amg_core.gauss_seidel(matrix.indptr, matrix.indices, matrix.data, ref, b, start, stop, step)
        np.testing.assert_allclose(fast, ref, rtol=1e-4, atol=1e-5)
        rows = np.array([0, 7, 31, 59])  # new decay on these rows (A stays symmetric)
        diagonal = matrix.indptr[rows] + np.array([np.flatnonzero(matrix[r].indices == r)[0] for r in rows])
        matrix.data[diagonal] *= 1.5
        update_stencil_form(matrix, shape, rows, inv_diag, face)


def test_single_level_hierarchy_solves_exactly() -> None:
    """A grid below the coarsest size: the preconditioner is the dense Cholesky factor of the
    free-field matrix, and ΔL still matches a tight solve."""
    grid = VoxelGrid((0.0, 0.0), (3, 8, 12), H)
    model = AcousticModel.from_grid(grid, np.zeros(grid.shape, bool), np.array([3.0, 8.0, 0.5]),
                                    np.array([[20.0, 8.0, 2.0]]), AcousticConfig())  # fmt: skip
    assert grid.size <= MAX_COARSE
    result = model.evaluate_crowns(_belt(12.0, 8.0, 4.0, 10.0))
    tight = model.result(*model.solve_loaded(rtol=1e-12, tol_db=1e-8))
    assert result.iterations > 0 and result.attenuation_db[0] > 0
    np.testing.assert_allclose(
        result.attenuation_db, tight.attenuation_db, atol=AcousticConfig().receiver_tol_db
    )


def test_anchored_solves_match_a_tight_solve_in_fewer_iterations(strip: AcousticModel) -> None:
    """Anchored on one belt, a wider belt converges from the anchor's correction in fewer iterations
    than from zero, within 0.05 dB of a 10⁻¹⁰ solve at every receiver; the anchor's own planting
    reproduces its solve, and the result does not depend on what was solved in between."""
    model = strip
    near, candidate = _belt(60.0, 30.0, 8.0, 50.0), _belt(60.0, 30.0, 10.0, 54.0)
    try:
        model.set_vegetation(candidate)
        cold_iterations = model.solve_loaded()[1]
        tight = model.receiver_terms(model.solve_loaded(rtol=1e-10, tol_db=1e-6)[0])[0]
        model.anchor(near)
        model.set_vegetation(candidate)
        warm, warm_iterations = model.solve_loaded()
        assert warm_iterations < cold_iterations
        np.testing.assert_allclose(model.receiver_terms(warm)[0], tight, atol=0.05)
        model.set_vegetation(_belt(40.0, 20.0, 4.0, 20.0))
        model.solve_loaded()
        model.set_vegetation(candidate)
        again, _ = model.solve_loaded()
        assert np.array_equal(again, warm)
    finally:
        model.anchor(None)  # the module's fixture is shared
