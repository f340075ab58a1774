"""The CMA-ES search's path in attribute space among the species kernels (the method paper's Fig. 8),
from a run's ``trajectory.npz``.

The plane is the PCA of the species means of the classes the run plants: z = [a, b, c, k_shade,
k_bio, k_ac] is standardised per attribute by the spread s of those means (the attributes have
different units), z̃ = (z − z̄)/s, and P (2, 6) holds the two leading right-singular vectors of the
centred means. A kernel N(μ_j, diag σ_j²) maps to the centre P·μ̃_j and the covariance
P·diag(σ_j/s)²·Pᵀ, drawn as its 1σ and 2σ ellipses; an instance's z′ per generation (the search
distribution's mean, the prior first) maps to P·z̃′, a path. The instances whose z′ moved most
(standardised 6-D distance from the prior to the last generation) are drawn and numbered.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from greenscapes.errors import InputError
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.report.plots import pyplot
from greenscapes.site.raster import PALETTE_RGB

_ARRAYS = ("z_prime", "cls", "species_prior", "species_refined", "species_mu", "species_sigma",
           "species_class", "species_name", "attributes")  # fmt: skip
_SUBSTITUTED = "#d62728"


@dataclass(frozen=True, slots=True)
class Trajectory:
    """The arrays of ``trajectory.npz`` (written by ``greenscapes design``).

    Attributes
    ----------
    z_prime : (G + 1, m, 6)
        z′ of the search distribution's mean per generation, the prior first.
    cls, species_prior, species_refined : (m,)
        Class index and species index (prior, refined) of each refined instance.
    mu, sigma : (J, 6)
        The species kernels' means and standard deviations.
    species_class : (J,)
        Class index of each species.
    names : (J,)
        Scientific names.
    attributes : (6,)
        Names of the six components of z.
    """

    z_prime: np.ndarray
    cls: np.ndarray
    species_prior: np.ndarray
    species_refined: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    species_class: np.ndarray
    names: np.ndarray
    attributes: np.ndarray


def read_trajectory(path: Path) -> Trajectory:
    """The arrays of a ``trajectory.npz``.

    Raises
    ------
    InputError
        The file is not an ``.npz`` archive, lacks an array, or its shapes do not agree.
    """
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in _ARRAYS}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):
        raise InputError(f"{path}: not a NumPy .npz archive") from None
    except KeyError as exc:
        raise InputError(f"{path}: has no array {exc.args[0]!r}") from None
    z, mu = arrays["z_prime"], arrays["species_mu"]
    m, j = arrays["cls"].shape[0], mu.shape[0]
    if z.ndim != 3 or z.shape[1:] != (m, 6) or mu.shape != (j, 6) or arrays["species_sigma"].shape != (j, 6):
        raise InputError(f"{path}: z_prime {z.shape}, cls ({m},), species_mu {mu.shape} do not agree")
    return Trajectory(arrays["z_prime"], arrays["cls"], arrays["species_prior"], arrays["species_refined"],
                      mu, arrays["species_sigma"], arrays["species_class"], arrays["species_name"],
                      arrays["attributes"])  # fmt: skip


@dataclass(frozen=True, slots=True)
class Pca:
    """The plane of the figure: z ↦ P·(z − z̄)/s (module docstring).

    Attributes
    ----------
    centre, scale : (6,)
        z̄ and s of the fitted means.
    axes : (2, 6)
        P.
    explained : (2,)
        Fraction of the means' standardised variance along each axis.
    """

    centre: np.ndarray
    scale: np.ndarray
    axes: np.ndarray
    explained: np.ndarray

    @classmethod
    def fit(cls, mu: np.ndarray) -> Pca:
        """The PCA of the kernel means ``mu`` (J, 6), J ≥ 2 (axes past the rank are zero)."""
        scale = mu.std(axis=0)
        scale[scale == 0] = 1.0
        m = (mu - mu.mean(axis=0)) / scale
        _, sv, vt = np.linalg.svd(m, full_matrices=False)
        axes = np.zeros((2, mu.shape[1]))
        axes[: min(2, len(vt))] = vt[:2]
        var = np.zeros(2)
        var[: min(2, len(sv))] = sv[:2] ** 2
        return cls(mu.mean(axis=0), scale, axes, var / max(float(np.sum(sv**2)), 1e-300))

    def project(self, z: np.ndarray) -> np.ndarray:
        """(..., 6) attribute vectors → (..., 2) plane coordinates."""
        return ((z - self.centre) / self.scale) @ self.axes.T

    def covariance(self, sigma: np.ndarray) -> np.ndarray:
        """(J, 6) standard deviations → (J, 2, 2) projected covariances P·diag(σ/s)²·Pᵀ."""
        return np.einsum("ik,jk,lk->jil", self.axes, (sigma / self.scale) ** 2, self.axes)


def kernels_shown(traj: Trajectory) -> np.ndarray:
    """Indices of the species of the classes the run plants (all species if fewer than three)."""
    shown = np.flatnonzero(np.isin(traj.species_class, np.unique(traj.cls)))
    return shown if len(shown) >= 3 else np.arange(len(traj.mu))


def moved_most(traj: Trajectory, pca: Pca, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` instances whose z′ moved farthest from the prior to the last generation,
    farthest first, and their distances: the 6-D norm of the step in units of the spread s."""
    step = (traj.z_prime[-1] - traj.z_prime[0]) / pca.scale
    distance = np.linalg.norm(step, axis=1)
    order = np.argsort(-distance, kind="stable")[:count]
    return order, distance[order]


def _class_colour(index: int) -> tuple[float, float, float]:
    r, g, b = PALETTE_RGB[PLANT_CLASSES[int(index)]]
    return (r / 255, g / 255, b / 255)


def _draw_kernels(
    ax: Any, traj: Trajectory, pca: Pca, species: np.ndarray, named: set[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Every kernel of ``species`` as its 1σ and 2σ ellipses, those in ``named`` labelled; returns
    the (lower, upper) corner of the 2σ ellipses' bounding box."""
    from matplotlib.patches import Ellipse

    centres = pca.project(traj.mu[species])
    cov = pca.covariance(traj.sigma[species])
    half = 2 * np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))  # 2σ half-extent per axis
    for centre, c2, j in zip(centres, cov, species, strict=True):
        vals, vecs = np.linalg.eigh(c2)
        vals = np.maximum(vals, 0.0)
        angle = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
        colour = _class_colour(traj.species_class[j])
        for k, style in ((1, {"alpha": 0.16, "lw": 0.8}), (2, {"alpha": 0.9, "lw": 0.6, "ls": "--"})):
            width, height = 2 * k * np.sqrt(vals[1]), 2 * k * np.sqrt(vals[0])
            ax.add_patch(Ellipse(tuple(centre), width, height, angle=angle, edgecolor=colour, zorder=1,
                                 facecolor=colour if k == 1 else "none", **style))  # fmt: skip
        if int(j) in named:
            ax.annotate(str(traj.names[j]), tuple(centre), fontsize=7, ha="center", va="center",
                        color="#222222", zorder=3, annotation_clip=True)  # fmt: skip
    return (centres - half).min(axis=0), (centres + half).max(axis=0)


def _square(ax: Any, lower: np.ndarray, upper: np.ndarray, pad: float) -> None:
    """Square, equal-scale limits around the box (lower, upper), ``pad`` of its size added."""
    centre, span = 0.5 * (lower + upper), float(np.max(upper - lower)) * (1 + 2 * pad)
    span = max(span, 1e-6)
    ax.set_xlim(centre[0] - span / 2, centre[0] + span / 2)
    ax.set_ylim(centre[1] - span / 2, centre[1] + span / 2)
    ax.set_aspect("equal", adjustable="box")


def _draw_paths(ax: Any, traj: Trajectory, pca: Pca, shown: np.ndarray, numbered: bool) -> np.ndarray:
    """The z′ paths of the instances ``shown`` (numbered from 1 if asked); returns their points."""
    points = []
    for number, i in enumerate(shown, start=1):
        path = pca.project(traj.z_prime[:, i].astype(float))
        points.append(path)
        substituted = traj.species_prior[i] != traj.species_refined[i]
        ax.plot(path[:, 0], path[:, 1], color="black", lw=1.0, marker=".", ms=2.5, zorder=4)
        ax.plot(*path[0], "o", mfc="white", mec="black", ms=5, zorder=5)
        ax.plot(*path[-1], "*" if substituted else "o", color=_SUBSTITUTED if substituted else "black",
                ms=10 if substituted else 4.5, zorder=6)  # fmt: skip
        if numbered:
            ax.annotate(str(number), tuple(path[-1]), xytext=(4, 4), textcoords="offset points", fontsize=9,
                        weight="bold", zorder=7)  # fmt: skip
    return np.vstack(points)


def trajectory_figure(traj: Trajectory, count: int = 12) -> tuple[Any, np.ndarray, np.ndarray]:
    """Fig. 8 (module docstring): on the left every kernel with the paths, on the right the paths
    close up, numbered, with the kernels of their species (prior and refined) named. Returns the
    figure, the indices of the instances drawn in their numbering and the distances they moved
    (:func:`moved_most`)."""
    from matplotlib.lines import Line2D

    plt = pyplot()
    species = kernels_shown(traj)
    pca = Pca.fit(traj.mu[species])
    shown, moved = moved_most(traj, pca, count)
    named = {int(j) for j in np.concatenate([traj.species_prior[shown], traj.species_refined[shown]])}
    fig, (whole, close) = plt.subplots(1, 2, figsize=(12.0, 6.6), layout="constrained")
    lower, upper = _draw_kernels(whole, traj, pca, species, set())
    points = _draw_paths(whole, traj, pca, shown, numbered=False)
    _square(whole, np.minimum(lower, points.min(axis=0)), np.maximum(upper, points.max(axis=0)), 0.03)
    _draw_kernels(close, traj, pca, species, named)
    _draw_paths(close, traj, pca, shown, numbered=True)
    _square(close, points.min(axis=0), points.max(axis=0), 0.12)
    handles = [Line2D([], [], color=_class_colour(c), lw=6, alpha=0.4, label=f"{PLANT_CLASSES[c]} kernels "
                      "(1σ filled, 2σ dashed)") for c in np.unique(traj.species_class[species])]  # fmt: skip
    handles += [
        Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="prior z′ (its species mean)"),
        Line2D(
            [], [], color="black", marker=".", lw=1, label=f"mean z′ over {len(traj.z_prime) - 1} generations"
        ),
        Line2D([], [], marker="*", color=_SUBSTITUTED, ls="none", ms=10, label="species substituted"),
    ]
    whole.legend(handles=handles, fontsize=7.5, loc="upper left")
    for ax, title in (
        (whole, "every kernel of the classes planted"),
        (close, f"the {len(shown)} paths close up"),
    ):
        ax.set_xlabel(f"PC 1 ({pca.explained[0]:.0%} of the standardised spread of the means)", fontsize=9)
        ax.set_ylabel(f"PC 2 ({pca.explained[1]:.0%})", fontsize=9)
        ax.set_title(title, fontsize=10)
    names = ", ".join(str(a) for a in traj.attributes)
    fig.suptitle(f"CMA-ES paths of the {len(shown)} instances whose z′ moved most, in the PCA plane of "
                 f"z = [{names}]", fontsize=10.5)  # fmt: skip
    return fig, shown, moved
