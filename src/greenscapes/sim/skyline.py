"""Skyline descriptors of an eye-level segmentation buffer (METHODS.md, "Skyline").

The skyline y(x) is read from the class buffer (SKY = 0; rows top → bottom, columns left → right,
pinhole camera with the horizon at the vertical centre), linearly detrended, and summarised by three
scores in [0, 1]: flatness, periodicity (with its wavelength) and the fit to a target profile. All
lengths are image pixels: the scores depend on the camera resolution, and the constants below are
chosen for eye-level buffers of a few hundred pixels.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Class code of sky pixels in a segmentation buffer.
SKY = 0
#: Pixel scale of :func:`flatness`: a detrended skyline whose roughness sum (std + mean |Δy| + RMS Δ²y)
#: is 8 px scores e⁻¹ ≈ 0.37. 8 px is 6 % of the 128-px-high default eye view: over 512 columns,
#: steps of 1 or 2 px every 64 columns score 0.92 and 0.85, random 0–1 px jitter in every column 0.76,
#: and a row of crowns 30 px tall 0.22.
FLATNESS_SCALE_PX = 8.0
#: Half-width of the autocorrelation search window of :func:`periodicity`, relative to the
#: FFT-implied wavelength λ_F (one FFT bin at k ≈ n/λ_F spans λ_F·(1 ± 1/k), ≤ ±25 % from k = 4 on).
AUTOCORR_WINDOW = 0.25
#: Fewest repetitions in view for a period to count: the dominant frequency is searched among the FFT bins
#: k ≥ 3 (wavelengths ≤ n/3). One or two big bumps (a single crown, a red-noise skyline) are not "periodic".
MIN_PERIODS = 3
#: Default target of :func:`target_fit`: a sinusoid of 8 px amplitude (the flatness scale, so the target
#: is visibly "not flat") and 64 px wavelength (eight crowns across the 512-px-wide default eye view).
#: A profile given as numbers (:func:`user_target`, ``--skyline-target``) replaces it.
TARGET_AMPLITUDE_PX = 8.0
TARGET_WAVELENGTH_PX = 64.0


def skyline_profile(eye_cls: np.ndarray) -> np.ndarray:
    """(w,) skyline row y(x) of an (h, w) class buffer, float [px, row index from the top].

    Per column, y = r − 1 with r the first non-sky row from the top (the last sky row before it);
    sky seen below that obstacle (gaps in crowns) is ignored. Special columns:

    - no sky at the top (r = 0): missing, linearly interpolated from the nearest valid columns
      (constant beyond the first/last valid column);
    - all sky (nothing rendered below the horizon): treated as open horizon, y = h//2 − 1, the last
      row whose centre lies above the horizon line at h/2 (what an open ground plane would give).

    When every column is missing (the view is blocked at the top), y ≡ −1: a flat skyline above the
    image.
    """
    cls = np.asarray(eye_cls)
    if cls.ndim != 2 or cls.shape[0] < 1 or cls.shape[1] < 1:
        raise ValueError(f"eye-level buffer must be (h, w) with h, w ≥ 1, got shape {cls.shape}")
    h = cls.shape[0]
    obstacle = cls != SKY
    first = np.argmax(obstacle, axis=0)
    y = np.where(obstacle.any(axis=0), first - 1.0, h // 2 - 1.0)
    missing = y < 0.0
    if missing.all():
        return np.full(cls.shape[1], -1.0)
    if missing.any():
        x = np.arange(y.size)
        y[missing] = np.interp(x[missing], x[~missing], y[~missing])
    return y


def detrend(y: np.ndarray) -> np.ndarray:
    """y − (a + b·x), the residual of the least-squares line through (x, y(x)), x = 0 … n − 1.

    A single sample is returned as 0 (its own mean).
    """
    y = np.asarray(y, dtype=np.float64)
    if y.size < 2:
        return y - y.mean() if y.size else y.copy()
    x = np.arange(y.size, dtype=np.float64)
    xc = x - x.mean()
    slope = np.dot(xc, y - y.mean()) / np.dot(xc, xc)
    return y - y.mean() - slope * xc


def flatness(y: np.ndarray, scale_px: float = FLATNESS_SCALE_PX) -> float:
    """exp(−(std(d) + mean|Δd| + RMS Δ²d) / scale_px) of the detrended profile d = detrend(y).

    1 for any straight line (level or slanted), decreasing with the spread, the step size and the
    curvature of the skyline. Terms needing more samples than available count as 0.
    """
    d = detrend(y)
    if d.size == 0:
        return 1.0
    rough = float(np.std(d))
    if d.size >= 2:
        rough += float(np.mean(np.abs(np.diff(d))))
    if d.size >= 3:
        rough += float(np.sqrt(np.mean(np.diff(d, n=2) ** 2)))
    return float(np.exp(-rough / scale_px))


def periodicity(y: np.ndarray) -> tuple[float, float]:
    """(score ∈ [0, 1], wavelength [px]) of the detrended profile d; (0, 0) when d is flat or too short.

    score = ½ (P + R):

    - P, the dominant-frequency power ratio: with |D_k|² the power spectrum of d (k = 1 … n/2, DC
      excluded) and k* its maximum over k ≥ :data:`MIN_PERIODS`,
      P = (|D_{k*−1}|² + |D_{k*}|² + |D_{k*+1}|²) / Σ_k |D_k|². The two neighbour bins hold the leakage
      of a period that does not divide n; harmonics of a non-sinusoidal period (round crowns) are not
      counted, so P < 1 for them.
    - R, the strongest autocorrelation peak within λ_F·(1 ± :data:`AUTOCORR_WINDOW`) around the
      FFT-implied wavelength λ_F = n/k*, lags restricted to ≤ n/2 (at least two periods in view):
      r(τ) = Σ_i d_i d_{i+τ} / √(Σ_{i<n−τ} d_i² · Σ_{i≥τ} d_i²), the correlation of the overlapping
      parts, clipped at 0. R = 0 when the window holds no admissible lag.

    The wavelength is the lag of that peak, refined by the vertex of the parabola through r(τ−1), r(τ),
    r(τ+1) when τ is a local maximum (sub-pixel, |shift| ≤ ½ px); λ_F when the window is empty.
    """
    d = detrend(y)
    n = d.size
    if n < 2 * MIN_PERIODS or np.max(np.abs(d)) < 1e-9:
        return 0.0, 0.0
    power = np.abs(np.fft.rfft(d)) ** 2  # index = frequency bin k
    k = MIN_PERIODS + int(np.argmax(power[MIN_PERIODS:]))
    ratio = float(power[k - 1 : k + 2].sum() / power[1:].sum())
    lam_fft = n / k
    lo = max(2, int(np.ceil(lam_fft * (1.0 - AUTOCORR_WINDOW))))
    hi = min(n // 2, int(np.floor(lam_fft * (1.0 + AUTOCORR_WINDOW))))
    if hi < lo:
        return 0.5 * ratio, lam_fft
    r = _overlap_autocorr(d, hi + 1)
    tau = lo + int(np.argmax(r[lo : hi + 1]))
    peak = max(float(r[tau]), 0.0)
    return 0.5 * (ratio + min(peak, 1.0)), _parabolic_peak(r, tau)


def _overlap_autocorr(d: np.ndarray, max_lag: int) -> np.ndarray:
    """r(τ), τ = 0 … max_lag, normalised over the overlapping parts (see :func:`periodicity`).

    Numerators from one full correlation, denominators from cumulative sums of d²:
    Σ_{i<n−τ} d_i² = S_{n−τ}, Σ_{i≥τ} d_i² = S_n − S_τ with S_k = Σ_{i<k} d_i².
    """
    n = d.size
    lags = np.arange(max_lag + 1)
    num = np.correlate(d, d, mode="full")[n - 1 : n + max_lag]
    cs = np.concatenate([[0.0], np.cumsum(d * d)])
    den = np.sqrt(cs[n - lags] * (cs[n] - cs[lags]))
    return np.divide(num, den, out=np.zeros(max_lag + 1), where=den > 0.0)


def _parabolic_peak(r: np.ndarray, tau: int) -> float:
    """Sub-sample position of the maximum of r near the integer lag tau (vertex of the 3-point parabola)."""
    if tau <= 0 or tau >= r.size - 1:
        return float(tau)
    left, mid, right = r[tau - 1], r[tau], r[tau + 1]
    den = left - 2.0 * mid + right
    if mid < left or mid < right or den >= 0.0:  # not a local maximum (window edge, plateau)
        return float(tau)
    return float(tau + 0.5 * (left - right) / den)


def target_profile(
    y: np.ndarray, amplitude_px: float = TARGET_AMPLITUDE_PX, wavelength_px: float = TARGET_WAVELENGTH_PX
) -> np.ndarray:
    """The default target, detrended and phase-aligned to the skyline y (see :func:`target_fit`)."""
    d = detrend(y)
    basis = _sinusoid_basis(d.size, float(wavelength_px))
    (a, b), *_ = np.linalg.lstsq(basis, d, rcond=None)
    phi = np.arctan2(b, a) if np.hypot(a, b) > 0.0 else 0.0
    return amplitude_px * (np.cos(phi) * basis[:, 0] + np.sin(phi) * basis[:, 1])


@lru_cache(maxsize=8)
def _sinusoid_basis(n: int, wavelength_px: float) -> np.ndarray:
    """(n, 2) the detrended sin(2πx/λ) and cos(2πx/λ), x = 0 … n − 1; cached, read-only."""
    x = np.arange(n, dtype=np.float64)
    omega = 2.0 * np.pi / wavelength_px
    basis = np.column_stack([detrend(np.sin(omega * x)), detrend(np.cos(omega * x))])
    basis.setflags(write=False)
    return basis


def target_fit(
    y: np.ndarray,
    target: np.ndarray | None = None,
    amplitude_px: float = TARGET_AMPLITUDE_PX,
    wavelength_px: float = TARGET_WAVELENGTH_PX,
) -> float:
    """Agreement of the detrended skyline d with a detrended target t, in [0, 1] (1 = identical).

        fit = 1 − RMS(d − t) / (RMS(d) + RMS(t)),

    bounded by the triangle inequality; 1 when both are flat. A flat skyline against a non-flat target
    scores 0, and so does d = −t.

    The default target is a sinusoid of the given amplitude and wavelength, phase-aligned by least
    squares: with s, c the detrended sin(2πx/λ), cos(2πx/λ), fit d ≈ a·s + b·c (free amplitude), take
    the phase φ = atan2(b, a) and set t = A·(cos φ·s + sin φ·c). A skyline that is itself such a
    sinusoid of amplitude A is therefore matched exactly, whatever its phase. A user ``target`` (same
    length as y) is detrended and compared as given, without alignment; ``amplitude_px`` and
    ``wavelength_px`` are then ignored.
    """
    d = detrend(y)
    if target is None:
        t = target_profile(y, amplitude_px, wavelength_px)
    else:
        t = detrend(target)
        if t.shape != d.shape:
            raise ValueError(f"target profile has shape {t.shape}, the skyline {d.shape}")
    scale = _rms(d) + _rms(t)
    if scale == 0.0:
        return 1.0
    return float(1.0 - _rms(d - t) / scale)


def _rms(v: np.ndarray) -> float:
    """Root mean square of v (0 for an empty array)."""
    return float(np.sqrt(np.mean(v**2))) if v.size else 0.0


def user_target(heights_px: np.ndarray, width_px: int) -> np.ndarray:
    """A target profile given as numbers, as a (w,) skyline row profile for :func:`target_fit`.

    ``heights_px`` are skyline heights [px, up positive; any offset] at k ≥ 2 evenly spaced points
    from the left to the right edge of the view; they are linearly interpolated at the w column
    centres, x_j = (j + ½)/w·(k − 1), and negated (rows count downward). Offsets and linear trends
    do not matter: :func:`target_fit` detrends both profiles.
    """
    h = np.asarray(heights_px, dtype=np.float64).reshape(-1)
    if h.size < 2 or not np.all(np.isfinite(h)):
        raise ValueError("a target profile needs at least two finite numbers")
    x = (np.arange(width_px) + 0.5) / width_px * (h.size - 1)
    return -np.interp(x, np.arange(h.size), h)


def skyline_metrics(eye_cls: np.ndarray, target_heights_px: np.ndarray | None = None) -> dict[str, float]:
    """{"flatness", "periodicity", "wavelength_px", "fit"} of an eye-level class buffer.

    The scores of :func:`flatness`, :func:`periodicity` and :func:`target_fit` of :func:`skyline_profile`,
    with the module's default constants; the fit is to the default sinusoid, or to the profile given
    as numbers (:func:`user_target`).
    """
    y = skyline_profile(eye_cls)
    score, wavelength_px = periodicity(y)
    target = None if target_heights_px is None else user_target(target_heights_px, y.size)
    return {
        "flatness": flatness(y),
        "periodicity": score,
        "wavelength_px": wavelength_px,
        "fit": target_fit(y, target),
    }
