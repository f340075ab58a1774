"""Pictures of the acoustic model: the ear-height level map (as Fig. 4 of the Greenscapes paper)
and the transient at the receivers.

The map is drawn with PIL on a :class:`~greenscapes.report.canvas.MetreMap` (colour map looked up in
matplotlib's registry, no figure); the transient plot is a matplotlib figure (Agg, imported when it
is drawn). Both are written without metadata, so the same result gives the same bytes.

What the numbers are (:func:`acoustic_labels`): receiver r shows its excess attenuation
ΔL_r = −10·log10(Ē_with(r)/Ē_free(r)) [dB]; the caption gives their arithmetic mean (1/R)·Σ ΔL_r and
the energy mean −10·log10(Σ Ē_with / Σ Ē_free) (``acoustic_db``), which weighs each receiver by its
free-field energy, so the receivers nearest the source count most. With equal free-field energies
it is −10·log10((1/R)·Σ 10^(−ΔL_r/10)).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from greenscapes.report.canvas import (
    MetreMap,
    boundary,
    colorize,
    colormap_lut,
    colour_bar,
    hatch,
    smooth_level_mask,
    with_axes,
)
from greenscapes.report.legend import (
    BLACK,
    TEXT,
    WHITE,
    Entry,
    caption,
    draw_symbol,
    font,
    legend_panel,
    pad,
    save_figure,
    save_png,
    scale_and_north,
    side_by_side,
    stack,
)
from greenscapes.sim.acoustics import AcousticResult, Transient

#: Dynamic range of the level map below its maximum [dB].
LEVEL_RANGE_DB = 60.0


@dataclass(frozen=True, slots=True)
class AcousticLabels:
    """The words drawn on the acoustic picture.

    Attributes
    ----------
    receivers
        Per receiver ``"R{i} ΔL {x:+.1f} dB"`` (i from 0, the index in metrics.json).
    title
        What the map shows.
    means
        The arithmetic mean and the energy mean of the receivers' ΔL, each named, with its formula.
    note
        What ΔL is and why the two means differ.
    arithmetic_mean_db, energy_mean_db
        The two numbers [dB].
    """

    receivers: tuple[str, ...]
    title: str
    means: str
    note: str
    arithmetic_mean_db: float
    energy_mean_db: float


def energy_mean_db(attenuation_db: np.ndarray) -> float:
    """−10·log10((1/R)·Σ 10^(−ΔL_r/10)) [dB]: the energy mean of equally loud receivers."""
    a = np.asarray(attenuation_db, dtype=float)
    return float(-10.0 * np.log10(np.mean(10.0 ** (-a / 10.0))))


def acoustic_labels(
    attenuation_db: np.ndarray,
    energy_mean: float | None = None,
    arithmetic_mean: float | None = None,
    height_m: float | None = None,
) -> AcousticLabels:
    """The receiver labels and the caption of :func:`acoustic_slice_picture`.

    Parameters
    ----------
    attenuation_db
        (R,) ΔL per receiver [dB].
    energy_mean
        ``acoustic_db`` = −10·log10(Σ Ē_with / Σ Ē_free); ``None``: receivers taken as equally loud,
        −10·log10((1/R)·Σ 10^(−ΔL_r/10)) (:func:`energy_mean_db`).
    arithmetic_mean
        (1/R)·Σ ΔL_r when already computed (the metrics' ``acoustic_db_mean``); ``None``: computed.
    height_m
        Receiver height [m], named in the title.
    """
    a = np.asarray(attenuation_db, dtype=float).ravel()
    arith = float(np.mean(a)) if arithmetic_mean is None else float(arithmetic_mean)
    if energy_mean is None:
        energy, formula = energy_mean_db(a), "−10·log10(mean of 10^(−ΔL/10))"
    else:
        energy, formula = float(energy_mean), "−10·log10(ΣĒ_with / ΣĒ_free)"
    at = f" at {height_m:g} m above ground" if height_m is not None else ""
    n = len(a)
    return AcousticLabels(
        receivers=tuple(f"R{i} ΔL {x:+.1f} dB" for i, x in enumerate(a)),
        title=f"excess attenuation by the vegetation{at}",
        means=(
            f"arithmetic mean of the {n} receivers' ΔL {arith:+.2f} dB;  "
            f"energy mean {formula} {energy:+.2f} dB"
        ),
        note=(
            "ΔL = −10·log10(Ē_with / Ē_free) at each receiver, Ē the time-integrated sound energy with "
            "and without the vegetation;\nthe energy mean weighs each receiver by its sound energy, "
            "so the receivers nearest the source count most"
        ),
        arithmetic_mean_db=arith,
        energy_mean_db=energy,
    )


#: Buildings: grey at this opacity over the field, hatched darker.
BUILDING_RGB = np.array([158.0, 158.0, 158.0])
BUILDING_ALPHA = 0.85
HATCH_RGB = (70, 70, 70)
FOLIAGE_RGB = (0, 200, 83)
SOURCE_RGB = (255, 235, 59)


def _label(
    draw: ImageDraw.ImageDraw, xy: tuple[float, float], text: str, anchor: str, bold: bool = False
) -> None:
    """Text on a white box with a grey edge."""
    f = font(11, bold)
    x0, y0, x1, y1 = draw.textbbox(xy, text, font=f, anchor=anchor)
    draw.rounded_rectangle((x0 - 3, y0 - 2, x1 + 3, y1 + 2), radius=3, fill=WHITE, outline=(120, 120, 120))
    draw.text(xy, text, font=f, fill=TEXT, anchor=anchor)


def acoustic_slice_picture(
    result: AcousticResult,
    path: Path,
    quantity: str = "level",
    title: str = "",
    dpi: int = 110,
    arithmetic_mean_db: float | None = None,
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
        First line of the caption (default: :attr:`AcousticLabels.title`); the means follow.
    dpi
        Size: the map is 6.2 in wide at this many pixels per inch.
    arithmetic_mean_db
        The receivers' arithmetic mean ΔL when known (else computed from ``result``).

    The foliage outline is the contour of the column-maximum collision density at 1 % of its
    largest value (bilinear between the cell centres); buildings are hatched grey; receivers are
    labelled "R{i} ΔL {x} dB" (:func:`acoustic_labels`).
    """
    tiny = np.finfo(float).tiny
    if quantity == "level":
        field = 10.0 * np.log10(np.maximum(result.ear_with, tiny))
        vmax = float(field.max())
        cmap, vmin = "magma", vmax - LEVEL_RANGE_DB
        label = "sound level with the vegetation, 10·log10(Ē) [dB re 1 J·s/m³]"
    elif quantity == "attenuation":
        field = -10.0 * np.log10(np.maximum(result.ear_with, tiny) / np.maximum(result.ear_free, tiny))
        vmax = max(float(np.abs(field).max()), 1e-3)
        cmap, vmin = "RdBu_r", -vmax
        label = "excess attenuation ΔL [dB]"
    else:
        raise ValueError(f"quantity must be 'level' or 'attenuation', not {quantity!r}")
    height = float(np.mean(result.receivers_m[:, 2])) if len(result.receivers_m) else None
    words = acoustic_labels(result.attenuation_db, result.acoustic_db, arithmetic_mean_db, height)
    extent = tuple(float(v) for v in result.extent_m)
    lut = colormap_lut(cmap)
    mm = MetreMap.fit(extent, round(6.2 * dpi), max_height_px=round(7.0 * dpi))
    image = colorize(mm.sample(field, extent, "lower"), lut, vmin, vmax)
    building = mm.sample(result.building_cover.astype(float), extent, "lower") > 0.5
    if building.any():
        image[building] = BUILDING_ALPHA * BUILDING_RGB + (1 - BUILDING_ALPHA) * image[building]
        image[building & hatch(building.shape)] = HATCH_RGB
        image[boundary(building)] = HATCH_RGB
    entries = [
        Entry("noise source", SOURCE_RGB, "star", outline=BLACK),
        Entry("receiver, labelled with its ΔL", WHITE, "receiver", outline=BLACK),
        Entry("building", (158, 158, 158), "hatched", outline=HATCH_RGB),
    ]
    if result.vegetation_cover.max() > 0:
        level = 0.01 * float(result.vegetation_cover.max())
        foliage = smooth_level_mask(result.vegetation_cover, level, mm, extent)
        image[boundary(foliage, 2)] = FOLIAGE_RGB
        entries.append(Entry("foliage outline", FOLIAGE_RGB, "line", outline=FOLIAGE_RGB))
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    ((su, sv),) = mm.to_px(np.asarray(result.source_m[:2], dtype=float))
    draw_symbol(draw, entries[0], (round(su) - 11, round(sv) - 11, round(su) + 11, round(sv) + 11))
    _label(draw, (su - 10, sv + 10), "noise source", "ra", bold=True)
    east = mm.size[0] * 0.75
    for (u, v), text in zip(mm.to_px(result.receivers_m[:, :2]), words.receivers, strict=True):
        draw.ellipse((u - 4, v - 4, u + 4, v + 4), fill=WHITE, outline=BLACK, width=1)
        if u > east:
            _label(draw, (u - 6, v - 6), text, "rd")
        else:
            _label(draw, (u + 6, v - 6), text, "ld")
    framed, (_, top) = with_axes(picture, mm)
    bar, start = colour_bar(lut, vmin, vmax, mm.size[1], label)
    bar = pad(bar, left=12, top=max(0, top - start), right=12)
    legend = legend_panel([(None, entries)], size=12)
    side = stack([legend, scale_and_north(mm.px_per_m, mm.size[0], min_width=legend.width)])
    body = side_by_side(side_by_side(framed, bar), pad(side, top=top))
    head = caption([title or words.title, words.means], body.width, size=14)
    note = caption(words.note.split("\n"), body.width, size=11, bold_first=False)
    save_png(stack([head, body, note]), path)


def transient_picture(transient: Transient, path: Path, title: str = "", dpi: int = 110) -> None:
    """E(t) at each receiver, 10·log10 scale [dB re 1 J/m³], from a forward-Euler run."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), dpi=dpi)
    ax = fig.add_axes((0.11, 0.13, 0.85, 0.78))
    level = 10.0 * np.log10(np.maximum(transient.receivers, np.finfo(float).tiny))
    for r in range(level.shape[1]):
        ax.plot(transient.time_s * 1e3, level[:, r], lw=1.0, label=f"R{r}")
    top = float(level.max())
    ax.set_ylim(top - LEVEL_RANGE_DB, top + 3.0)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("10·log10(E) [dB re 1 J/m³]")
    ax.set_title(title or f"impulse response, Δt = {transient.dt_s * 1e6:.0f} µs, {transient.steps} steps")
    ax.legend(fontsize=7, ncol=4)
    save_figure(fig, path)
