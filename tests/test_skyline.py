import numpy as np
import pytest

from greenscapes.sim.skyline import (
    TARGET_AMPLITUDE_PX,
    TARGET_WAVELENGTH_PX,
    detrend,
    flatness,
    periodicity,
    skyline_metrics,
    skyline_profile,
    target_fit,
    user_target,
)

SKY, VEGETATION, BUILDING, GROUND = 0, 1, 2, 3
H, W = 240, 320


def _from_profile(top_row: np.ndarray, h: int = H) -> np.ndarray:
    """Class buffer with SKY above ``top_row[x]`` (the first non-sky row) and BUILDING from there down."""
    rows = np.arange(h)[:, None]
    return np.where(rows < np.asarray(top_row)[None, :], SKY, BUILDING).astype(np.uint8)


def _crowns(period_px: float, radius_px: float, offset_px: float = 0.0, horizon: int = 160) -> np.ndarray:
    """Equal semi-elliptic crowns (half-width r, height 0.8 r) every ``period_px`` on a horizon line."""
    cls = np.full((H, W), GROUND, np.uint8)
    cls[:horizon] = SKY
    yy, xx = np.mgrid[:H, :W] + 0.5
    for cx in np.arange(offset_px - period_px / 2.0, W + period_px, period_px):
        cls[((xx - cx) / radius_px) ** 2 + ((yy - horizon) / (0.8 * radius_px)) ** 2 <= 1.0] = VEGETATION
    return cls


def test_flat_wall() -> None:
    y = skyline_profile(_from_profile(np.full(W, 100)))
    assert y.shape == (W,) and np.all(y == 99.0)
    assert flatness(y) == pytest.approx(1.0, abs=1e-9)
    assert periodicity(y) == (0.0, 0.0)
    assert periodicity(np.array([1.0, 5.0, 2.0, 7.0])) == (0.0, 0.0)  # too short for 3 periods
    assert periodicity(np.array([])) == (0.0, 0.0)


@pytest.mark.parametrize("slope", [1, 2, -1])
def test_detrend_removes_a_slanted_roof(slope: int) -> None:
    x = np.arange(100)
    y = skyline_profile(_from_profile(120 + slope * (x - 50), h=300)[:, :100])
    assert np.all(np.diff(y) == slope)
    assert np.max(np.abs(detrend(y))) < 1e-9
    assert flatness(y) == pytest.approx(1.0, abs=1e-9)
    assert periodicity(y)[0] == 0.0


def test_staircase_roof_is_nearly_flat() -> None:
    x = np.arange(W)
    y = skyline_profile(_from_profile(np.floor(60 + 0.3 * x).astype(int)))
    assert 0.8 < flatness(y) < 1.0


def test_detrend_of_a_line_plus_signal() -> None:
    x = np.arange(200.0)
    s = np.sin(2 * np.pi * x / 20.0)
    d = detrend(3.0 - 0.7 * x + s)
    assert np.allclose(d, detrend(s), atol=1e-9)
    assert abs(d.mean()) < 1e-9 and abs(np.dot(x - x.mean(), d)) < 1e-6
    assert detrend(np.array([5.0])).tolist() == [0.0]


@pytest.mark.parametrize("period_px", [16.0, 24.0, 37.0, 50.0, 64.0, 80.0])
@pytest.mark.parametrize("radius_frac", [0.3, 0.5])
def test_row_of_crowns_is_periodic(period_px: float, radius_frac: float) -> None:
    y = skyline_profile(_crowns(period_px, radius_frac * period_px, offset_px=0.37 * period_px))
    score, wavelength_px = periodicity(y)
    assert score > 0.8
    assert wavelength_px == pytest.approx(period_px, rel=0.05)
    assert flatness(y) < 0.8


def test_random_skylines_are_not_periodic() -> None:
    rng = np.random.default_rng(7)
    for _ in range(10):
        assert periodicity(rng.normal(100.0, 5.0, W))[0] < 0.2
    # crowns of random size at random places: some structure, far less than an allée
    for _ in range(5):
        cls = np.full((H, W), GROUND, np.uint8)
        cls[:160] = SKY
        yy, xx = np.mgrid[:H, :W] + 0.5
        for cx, r in zip(rng.uniform(0, W, 8), rng.uniform(6, 40, 8), strict=True):
            cls[((xx - cx) / r) ** 2 + ((yy - 160) / (0.8 * r)) ** 2 <= 1.0] = VEGETATION
        assert periodicity(skyline_profile(cls))[0] < 0.7


def test_interpolation_over_missing_columns() -> None:
    top = 50 + np.arange(W) // 4  # staircase roof
    cls = _from_profile(top)
    cls[:, 100:120] = BUILDING  # a tower through the top edge: no sky in those columns
    cls[:, :5] = VEGETATION  # a crown hiding the left edge
    y = skyline_profile(cls)
    expected = (top - 1).astype(float)
    expected[100:120] = np.interp(np.arange(100, 120), [99, 120], [expected[99], expected[120]])
    expected[:5] = expected[5]
    assert np.allclose(y, expected)


def test_special_columns() -> None:
    cls = _from_profile(np.full(8, 3), h=10)
    cls[:, 2] = SKY  # nothing rendered below the horizon: the horizon row
    cls[5:, 3] = SKY  # sky seen through a gap below the first obstacle is ignored
    assert skyline_profile(cls).tolist() == [2.0, 2.0, 4.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    assert np.all(skyline_profile(np.full((6, 4), VEGETATION, np.uint8)) == -1.0)
    with pytest.raises(ValueError):
        skyline_profile(np.zeros(5, np.uint8))


@pytest.mark.parametrize("phase", [0.0, 1.0, 2.5, -2.0])
def test_target_fit_of_the_default_sinusoid(phase: float) -> None:
    x = np.arange(W)
    exact = 100.0 + TARGET_AMPLITUDE_PX * np.sin(2 * np.pi * x / TARGET_WAVELENGTH_PX + phase) + 0.05 * x
    assert target_fit(exact) == pytest.approx(1.0, abs=1e-9)
    rendered = skyline_profile(_from_profile(np.round(exact).astype(int)))
    fit = target_fit(rendered)
    assert fit > 0.95
    assert target_fit(np.full(W, 100.0)) == 0.0
    wrong = 100.0 + TARGET_AMPLITUDE_PX * np.sin(2 * np.pi * x / (0.5 * TARGET_WAVELENGTH_PX) + phase)
    assert target_fit(wrong) < 0.5 * fit
    assert target_fit(100.0 + 3.0 * (exact - 100.0)) < fit


def test_target_fit_with_a_user_target() -> None:
    t = np.abs(np.sin(np.arange(W) / 15.0)) * 20.0
    assert target_fit(t + 7.0, target=t) == pytest.approx(1.0)
    assert target_fit(-t, target=t) == pytest.approx(0.0)
    assert target_fit(np.zeros(W), target=np.zeros(W)) == 1.0
    with pytest.raises(ValueError):
        target_fit(t, target=t[:-1])


def test_skyline_metrics() -> None:
    m = skyline_metrics(_crowns(40.0, 16.0))
    assert set(m) == {"flatness", "periodicity", "wavelength_px", "fit"}
    assert all(isinstance(v, float) for v in m.values())
    assert m["periodicity"] > 0.8 and m["wavelength_px"] == pytest.approx(40.0, rel=0.05)
    flat = skyline_metrics(_from_profile(np.full(W, 100)))
    assert flat == {"flatness": 1.0, "periodicity": 0.0, "wavelength_px": 0.0, "fit": 0.0}


def test_a_target_given_as_numbers_is_resampled_across_the_view() -> None:
    """Heights at k points, up positive, become the row profile of a skyline with those heights."""
    heights = np.array([0.0, 30.0, 0.0, 30.0, 0.0])
    t = user_target(heights, W)
    x = (np.arange(W) + 0.5) / W * 4.0
    np.testing.assert_allclose(t, -np.interp(x, np.arange(5), heights))
    # a skyline drawing exactly that zig-zag (offset 120 rows down) fits it perfectly, its mirror does not
    rows = np.round(120.0 + t).astype(int)
    assert skyline_metrics(_from_profile(rows + 1), heights)["fit"] > 0.97
    assert skyline_metrics(_from_profile(np.round(120.0 - t).astype(int) + 1), heights)["fit"] < 0.1
    for bad in ([1.0], [0.0, np.nan]):
        with pytest.raises(ValueError, match="two finite"):
            user_target(np.array(bad), W)


def test_overlap_autocorrelation_equals_the_plain_loop() -> None:
    from greenscapes.sim.skyline import _overlap_autocorr

    rng = np.random.default_rng(3)
    for n in (7, 64, 333):
        d = rng.normal(size=n)
        d[: n // 3] = 0.0  # zero overlaps at some lags
        ref = []
        for tau in range(n // 2 + 1):
            a, b = d[: n - tau], d[tau:]
            den = np.sqrt(np.dot(a, a) * np.dot(b, b))
            ref.append(np.dot(a, b) / den if den > 0.0 else 0.0)
        np.testing.assert_allclose(_overlap_autocorr(d, n // 2), ref, atol=1e-12)
