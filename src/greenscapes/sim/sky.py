"""Planar (cosine-weighted) sky view factor from an upward fisheye buffer (METHODS.md, "Sky view factor").

The planar SVF of a point with sky visibility V(θ, φ) ∈ [0, 1] (θ zenith angle, φ azimuth) is

    ψ = (1/π) ∫₀^{2π} ∫₀^{π/2} V(θ, φ) · cosθ · sinθ dθ dφ,

so that ψ = 1 under an open hemisphere. The renderer delivers, per fisheye pixel, the transmittance T
of that pixel's ray (1 open sky, a product of crown transmittances τ through vegetation, 0 when
blocked), so V = T and the integral becomes a weighted pixel sum ψ ≈ Σ_p w_p·T_p
(:func:`fisheye_weights`). Fisheye conventions: an image looking straight up, size × size pixels,
the horizon (θ = 90°) on the inscribed circle; pixel (i, j) has its centre at (i + 0.5, j + 0.5)
and the normalised radius ρ = |centre − image centre| / (size/2).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

#: Projections accepted by :func:`fisheye_weights`: ρ(θ) of the fisheye lens.
PROJECTIONS = ("orthographic", "equisolid")


def fisheye_weights(size_px: int, projection: str) -> np.ndarray:
    """(size_px, size_px) pixel weights w_p ≥ 0, Σ w_p = 1, with ψ = Σ_p w_p·V_p.

    With ρ the normalised image radius, a pixel covers the image area dA = ρ dρ dφ (the disc has area
    π), and the weight follows from writing the SVF integrand in image coordinates:

    - ``"orthographic"``, ρ = sinθ: ρ dρ = sinθ cosθ dθ, hence ψ = (1/π) ∬ V dA, the sky fraction of
      the disc: **w_p uniform** (the cosine weighting is built into the projection);
    - ``"equisolid"``, ρ = √2·sin(θ/2): ρ² = 1 − cosθ, so ρ dρ = ½ sinθ dθ and the solid angle
      dΩ = sinθ dθ dφ = 2 dA (equal solid angle per image area); ψ = (1/π) ∬ V cosθ dΩ
      = (2/π) ∬ V (1 − ρ²) dA: **w_p ∝ cosθ_p = 1 − ρ_p²**.

    Pixels whose centre lies outside the disc (ρ > 1) get weight 0. The weights are evaluated at the
    pixel centres and divided by their sum, so an all-sky image yields exactly ψ = 1; the
    discretisation error of the staircase disc edge (the pixel area inside the disc differs from π by
    O(1/size)) is thereby absorbed in the normalisation rather than appearing as a bias of open
    ground. The residual error is the midpoint-rule error of the blocked region's boundary, O(1/size).

    Parameters
    ----------
    size_px
        Image side [px], ≥ 1.
    projection
        One of :data:`PROJECTIONS`.

    Returns
    -------
    numpy.ndarray
        Float64 weights; a fresh array the caller may modify.
    """
    return _weights(int(size_px), projection).copy()


@lru_cache(maxsize=16)
def _weights(size_px: int, projection: str) -> np.ndarray:
    """Cached, read-only weights of :func:`fisheye_weights`."""
    if size_px < 1:
        raise ValueError(f"fisheye size must be ≥ 1 px, got {size_px}")
    if projection not in PROJECTIONS:
        raise ValueError(f"unknown fisheye projection {projection!r}; expected one of {PROJECTIONS}")
    rho2 = _rho(size_px) ** 2
    inside = rho2 <= 1.0
    raw = np.where(inside, 1.0, 0.0) if projection == "orthographic" else np.where(inside, 1.0 - rho2, 0.0)
    w = raw / raw.sum()
    w.setflags(write=False)
    return w


@lru_cache(maxsize=16)
def _disc(size_px: int, projection: str) -> tuple[np.ndarray, np.ndarray]:
    """The (size, size) mask of the pixels inside the disc (ρ ≤ 1) and their weights of
    :func:`fisheye_weights`, row-major; cached, read-only."""
    w = _weights(size_px, projection)
    inside = _rho(size_px) <= 1.0
    disc_w = w[inside]
    inside.setflags(write=False)
    disc_w.setflags(write=False)
    return inside, disc_w


def _rho(size_px: int) -> np.ndarray:
    """(size, size) normalised radius ρ of the pixel centres."""
    c = (np.arange(size_px) + 0.5 - size_px / 2.0) / (size_px / 2.0)
    return np.hypot(c[:, None], c[None, :])


def sky_view_factor(transmittance: np.ndarray, projection: str = "orthographic") -> float:
    """Planar SVF ψ = Σ_p w_p·T_p of a square fisheye transmittance buffer.

    Parameters
    ----------
    transmittance
        (size, size) fraction of sky light along each pixel's ray, in [0, 1]. NaN (e.g. unrendered
        pixels outside the disc) counts as 0.
    projection
        Lens projection of the buffer, see :func:`fisheye_weights`.

    Returns
    -------
    float
        ψ ∈ [0, 1]; 1 for an all-sky image (exactly, up to rounding).
    """
    t = np.asarray(transmittance)
    if t.ndim != 2 or t.shape[0] != t.shape[1]:
        raise ValueError(f"fisheye buffer must be square (size, size), got shape {t.shape}")
    return disc_sky_view_factor(t[_disc(t.shape[0], projection)[0]], t.shape[0], projection)


def disc_sky_view_factor(
    disc_transmittance: np.ndarray, size_px: int, projection: str = "orthographic"
) -> float:
    """:func:`sky_view_factor` of the pixels inside the disc alone (ρ ≤ 1, row-major: the valid
    pixels of :func:`~greenscapes.sim.views.fisheye_rays`), ψ = Σ_p w_p·T_p; the same value, bit for
    bit, without the image. NaN counts as 0."""
    w = _disc(int(size_px), projection)[1]
    t = np.asarray(disc_transmittance, dtype=np.float64)
    if t.shape != w.shape:
        raise ValueError(f"a {size_px} px fisheye has {len(w)} pixels in its disc, got shape {t.shape}")
    return float(np.sum(w * np.nan_to_num(t, nan=0.0)))


def svf_from_horizon(elevation_deg: np.ndarray) -> float:
    """Planar SVF from horizon elevation angles h_k at equally spaced azimuths.

    Above a horizon of elevation h the sky is open for θ < 90° − h, and
    (1/π)∫₀^{π/2−h} cosθ sinθ dθ = cos²h / (2π) per unit azimuth, so

        ψ = 1 − mean_k sin² h_k.

    Negative elevations (a horizon below eye level) count as 0: only the upper hemisphere is integrated.
    An independent check of :func:`sky_view_factor` (no image, no projection).

    Parameters
    ----------
    elevation_deg
        (n,) horizon elevation [deg] at n equally spaced azimuths, n ≥ 1.
    """
    h = np.radians(np.clip(np.asarray(elevation_deg, dtype=np.float64), 0.0, 90.0))
    if h.size == 0:
        raise ValueError("svf_from_horizon needs at least one azimuth")
    return float(1.0 - np.mean(np.sin(h) ** 2))


def canyon_svf(height_m: float, width_m: float) -> float:
    """Analytic planar SVF at the floor centre of an infinitely long street canyon.

    In the cross-section the sky is seen between the two wall tops at elevation β = atan(2H/W); the
    view factor of that opening for an infinitely long strip is ψ = cos β = cos(atan(2H/W))
    (Oke 1988; Johnson & Watson 1984).

    Parameters
    ----------
    height_m
        Wall height H [m] above the viewer, ≥ 0.
    width_m
        Wall-to-wall distance W [m], > 0.
    """
    if width_m <= 0.0 or height_m < 0.0:
        raise ValueError(f"canyon needs W > 0 and H ≥ 0, got H={height_m}, W={width_m}")
    return math.cos(math.atan(2.0 * height_m / width_m))
