"""Pictures of the acoustic model: the ear-height level map (as Fig. 4 of the Greenscapes paper)
and the transient at the receivers. Matplotlib Agg; every figure is closed after saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from greenscapes.sim.acoustics import AcousticResult, Transient

#: Dynamic range of the level map below its maximum [dB].
LEVEL_RANGE_DB = 60.0


def acoustic_slice_picture(
    result: AcousticResult, path: Path, quantity: str = "level", title: str = "", dpi: int = 110
) -> None:
    """Heat map of the ear-height slice with the source, foliage, buildings and receivers.

    Parameters
    ----------
    result
        An evaluation (:meth:`~greenscapes.sim.acoustics.AcousticModel.evaluate`).
    path
        PNG file to write.
    quantity
        ``"level"``: 10·log10(Ē_with) [dB re 1 J·s/m³], clipped to :data:`LEVEL_RANGE_DB` below the
        maximum; ``"attenuation"``: ΔL = −10·log10(Ē_with/Ē_free) [dB].
    title
        Figure title.
    dpi
        Resolution.

    The foliage outline is the contour of the column-maximum collision density at 1 % of its
    largest value; buildings are hatched grey; receivers are labelled with their ΔL [dB].
    """
    tiny = np.finfo(float).tiny
    if quantity == "level":
        field = 10.0 * np.log10(np.maximum(result.ear_with, tiny))
        vmax = float(field.max())
        cmap, vmin = "magma", vmax - LEVEL_RANGE_DB
        label = "level 10·log10(Ē) [dB re 1 J·s/m³]"
    elif quantity == "attenuation":
        field = -10.0 * np.log10(np.maximum(result.ear_with, tiny) / np.maximum(result.ear_free, tiny))
        vmax = max(float(np.abs(field).max()), 1e-3)
        cmap, vmin = "RdBu_r", -vmax
        label = "excess attenuation ΔL [dB]"
    else:
        raise ValueError(f"quantity must be 'level' or 'attenuation', not {quantity!r}")
    x0, x1, y0, y1 = result.extent_m
    fig, ax = plt.subplots(figsize=(8, 7), dpi=dpi)
    image = ax.imshow(
        field,
        origin="lower",
        extent=(x0, x1, y0, y1),
        interpolation="nearest",
        cmap=cmap,
        vmin=vmin,
        vmax=vmax,
    )
    fig.colorbar(image, ax=ax, shrink=0.8, label=label)
    ny, nx = field.shape
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    if result.building_cover.any():
        ax.contourf(xs, ys, result.building_cover.astype(float), levels=[0.5, 1.5], colors=["#9e9e9e"],
                    alpha=0.85, hatches=["//"])  # fmt: skip
    if result.vegetation_cover.max() > 0:
        level = 0.01 * float(result.vegetation_cover.max())
        ax.contour(xs, ys, result.vegetation_cover, levels=[level], colors=["#00c853"], linewidths=1.2)
    sx, sy = result.source_m[:2]
    ax.plot(sx, sy, marker="*", ms=16, color="#ffeb3b", mec="black", zorder=5, label="source")
    rx, ry = result.receivers_m[:, 0], result.receivers_m[:, 1]
    ax.plot(rx, ry, "o", ms=6, color="white", mec="black", zorder=5, label="receivers")
    for x, y, db in zip(rx, ry, result.attenuation_db, strict=True):
        box = {"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.75}
        ax.annotate(f"{db:+.2f} dB", (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8, bbox=box)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(title or f"ear height, acoustic_db = {result.acoustic_db:+.2f} dB")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def transient_picture(transient: Transient, path: Path, title: str = "", dpi: int = 110) -> None:
    """E(t) at each receiver, 10·log10 scale [dB re 1 J/m³], from a forward-Euler run."""
    fig, ax = plt.subplots(figsize=(7, 4), dpi=dpi)
    level = 10.0 * np.log10(np.maximum(transient.receivers, np.finfo(float).tiny))
    for r in range(level.shape[1]):
        ax.plot(transient.time_s * 1e3, level[:, r], lw=1.0, label=f"R{r + 1}")
    top = float(level.max())
    ax.set_ylim(top - LEVEL_RANGE_DB, top + 3.0)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("10·log10(E) [dB re 1 J/m³]")
    ax.set_title(title or f"impulse response, Δt = {transient.dt_s * 1e6:.0f} µs, {transient.steps} steps")
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
