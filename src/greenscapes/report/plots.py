"""Pictures: species kernels in a PCA plane and a shaded render of a mesh (matplotlib), and the
segmentation pictures of the views with their legends (PIL).

Matplotlib is imported when a matplotlib picture is drawn, with the non-interactive Agg backend;
every figure is closed after saving. The view pictures need no matplotlib.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image, ImageDraw

from greenscapes.plants.species import PLANT_CLASSES, SpeciesLibrary
from greenscapes.report.legend import (
    Entry,
    caption,
    dashed_polyline,
    legend_strip,
    polyline,
    rgb,
    save_png,
    stack,
)
from greenscapes.site.raster import PALETTE_RGB

if TYPE_CHECKING:
    import trimesh


def pyplot() -> ModuleType:
    """matplotlib.pyplot on the Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_CLASS_COLOURS = {"large_tree": "#1b5e20", "small_tree": "#00897b", "shrub": "#8e24aa"}


def kernel_pca(lib: SpeciesLibrary) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project the kernels N(μ_j, Σ_j) onto the first two principal axes of the means.

    z is standardised per component by the spread s of the means across species (the components
    have different units); with P (2, 6) the leading right-singular vectors of the centred,
    standardised means M̃, the kernel j maps to the centre P·μ̃_j and covariance P·diag(σ_j/s)²·Pᵀ.

    Returns
    -------
    centres : (J, 2)
    covariances : (J, 2, 2)
    explained : (2,) fraction of the variance of the means along each axis
    """
    scale = lib.mu.std(axis=0)
    scale[scale == 0] = 1.0
    m = (lib.mu - lib.mu.mean(axis=0)) / scale
    _, sv, vt = np.linalg.svd(m, full_matrices=False)
    p = vt[:2]
    centres = m @ p.T
    var = (lib.sigma / scale) ** 2
    cov = np.einsum("ik,jk,lk->jil", p, var, p)
    return centres, cov, (sv[:2] ** 2) / np.sum(sv**2)


def plot_species_kernels(lib: SpeciesLibrary, highlight: int | None, path: Path) -> None:
    """All kernels as 2-σ ellipses in the PCA plane, coloured by class, one highlighted."""
    from matplotlib.patches import Ellipse

    plt = pyplot()
    centres, cov, explained = kernel_pca(lib)
    fig, ax = plt.subplots(figsize=(8, 6.5), dpi=110)
    for j, sp in enumerate(lib.species):
        vals, vecs = np.linalg.eigh(cov[j])
        angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
        chosen = j == highlight
        ax.add_patch(
            Ellipse(
                tuple(centres[j]), 4 * np.sqrt(vals[1]), 4 * np.sqrt(vals[0]), angle=angle,
                facecolor=_CLASS_COLOURS[sp.cls], alpha=0.55 if chosen else 0.12,
                edgecolor="black" if chosen else _CLASS_COLOURS[sp.cls], lw=2.0 if chosen else 0.6,
            )
        )  # fmt: skip
        ax.annotate(sp.name, centres[j], fontsize=9 if chosen else 6, weight="bold" if chosen else "normal",
                    ha="center", va="center")  # fmt: skip
    for cls in PLANT_CLASSES:
        ax.scatter([], [], color=_CLASS_COLOURS[cls], label=cls.replace("_", " "))
    ax.autoscale_view()
    ax.set_xlabel(f"PC 1 ({explained[0]:.0%} of the spread of the means)")
    ax.set_ylabel(f"PC 2 ({explained[1]:.0%})")
    title = "species kernels N(μ, Σ) in z = [a, b, c, k_shade, k_bio, k_ac], 2-σ ellipses"
    ax.set_title(
        title if highlight is None else f"{title}\nhighlighted: {lib.species[highlight].name}", fontsize=9
    )
    ax.legend(loc="best", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def render_mesh(mesh: trimesh.Trimesh, path: Path, title: str = "", elevation_deg: float = 12.0) -> None:
    """A Lambert-shaded orthographic render of a coloured mesh (light from the upper left)."""
    import trimesh
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    plt = pyplot()
    tris = mesh.triangles
    assert isinstance(mesh.visual, trimesh.visual.ColorVisuals)
    colours = mesh.visual.face_colors[:, :3] / 255.0
    light = np.array([-0.4, -0.5, 0.77])
    shade = 0.45 + 0.55 * np.abs(mesh.face_normals @ (light / np.linalg.norm(light)))
    fig = plt.figure(figsize=(5, 6), dpi=120)
    ax = fig.add_subplot(projection="3d", proj_type="ortho")
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colours * shade[:, None], edgecolors="none"))
    lo, hi = mesh.bounds
    half = 0.5 * float(np.max(hi - lo))
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(0.0, 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elevation_deg, azim=-60)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


#: Segmentation colours of the view buffers: sky, vegetation, building, ground.
VIEW_COLOURS = np.array([[150, 200, 255], [40, 120, 50], [190, 50, 50], [150, 140, 120]], dtype=np.uint8)
#: Vegetation by plant class (the palette's canopy colours, as on the site pictures).
PLANT_VIEW_COLOURS = np.array([PALETTE_RGB[c] for c in PLANT_CLASSES], dtype=np.uint8)
#: Outside the fisheye circle (as the shaded half).
NEUTRAL_RGB = (255, 255, 255)
#: The fisheye's rim, drawn just outside the circle.
RIM_RGB = (175, 175, 175)
SKYLINE_RGB = (255, 255, 255)
SKYLINE_EDGE_RGB = (30, 30, 30)
TARGET_RGB = (255, 150, 0)
#: Least width [px] of an eye-level picture (narrower buffers are enlarged by a whole factor).
EYE_MIN_WIDTH_PX = 800


def segmentation_picture(
    cls: np.ndarray,
    instance: np.ndarray,
    valid: np.ndarray | None = None,
    plant_class: np.ndarray | None = None,
) -> np.ndarray:
    """(h, w, 3) uint8: class colours, each vegetation or building instance a little lighter or
    darker (a fixed function of its id) so that neighbouring crowns read apart.

    ``valid`` (h, w) bool: pixels outside it (around a fisheye circle) are :data:`NEUTRAL_RGB`, the
    ones just outside its rim :data:`RIM_RGB`. ``plant_class`` (n,) the plant class of each
    vegetation instance: vegetation is then coloured by class (:data:`PLANT_VIEW_COLOURS`).
    """
    cls = np.clip(np.asarray(cls), 0, 3)
    instance = np.asarray(instance)
    out = VIEW_COLOURS[cls]
    # per-instance colours, a lookup table per class: base · (0.8 + 0.4·frac(0.618034·id))
    for c in (1, 2):
        sel = (cls == c) & (instance >= 0)
        if not sel.any():
            continue
        ids = instance[sel]
        table_ids = np.arange(int(ids.max()) + 1)
        base = np.broadcast_to(VIEW_COLOURS[c].astype(float), (len(table_ids), 3)).copy()
        if c == 1 and plant_class is not None and len(plant_class):
            pc = np.asarray(plant_class, dtype=np.int64)
            known = table_ids < len(pc)
            base[known] = PLANT_VIEW_COLOURS[pc[table_ids[known]]]
        shade = 0.8 + 0.4 * ((table_ids * 0.618034) % 1.0)
        out[sel] = np.clip(base * shade[:, None], 0, 255).astype(np.uint8)[ids]
    if valid is not None:
        inside = np.asarray(valid, dtype=bool).reshape(cls.shape)
        out[~inside] = NEUTRAL_RGB
        out[_rim(inside)] = RIM_RGB
    return out


def _rim(inside: np.ndarray) -> np.ndarray:
    """Pixels outside ``inside`` with a 4-neighbour inside it."""
    grown = inside.copy()
    grown[1:] |= inside[:-1]
    grown[:-1] |= inside[1:]
    grown[:, 1:] |= inside[:, :-1]
    grown[:, :-1] |= inside[:, 1:]
    return grown & ~inside


def view_legend(plant_class: np.ndarray | None = None) -> list[Entry]:
    """Legend rows of :func:`segmentation_picture`: sky, vegetation (by class when ``plant_class``
    is given), building, ground."""
    sky, veg, bld, ground = (rgb(c) for c in VIEW_COLOURS)
    if plant_class is None:
        plants = [Entry("vegetation", veg)]
    else:
        plants = [Entry(c.replace("_", " "), PALETTE_RGB[c]) for c in PLANT_CLASSES]
    return [Entry("sky", sky), *plants, Entry("building", bld), Entry("ground", ground)]


def fisheye_pair_picture(
    cls: np.ndarray,
    instance: np.ndarray,
    shaded: np.ndarray,
    valid: np.ndarray,
    path: Path,
    title: str = "",
    plant_class: np.ndarray | None = None,
) -> None:
    """Write the upward fisheye as segmentation | shaded, neutral outside the circle, with a caption
    and a legend of the segmentation colours."""
    inside = np.asarray(valid, dtype=bool).reshape(cls.shape)
    seg = segmentation_picture(cls, instance, inside, plant_class)
    pair = np.concatenate([seg, shaded], axis=1)
    picture = Image.fromarray(pair)
    lines = [title] if title else []
    lines.append("left: what each ray hits; right: shaded, sun at its highest; north up, east right")
    top = caption(lines, picture.width, size=10, pad=4)
    strip = legend_strip(tuple(view_legend(plant_class)), picture.width, size=10)
    save_png(stack([top, picture, strip]), path)


def eye_level_picture(
    cls: np.ndarray,
    instance: np.ndarray,
    skyline_px: np.ndarray,
    target_px: np.ndarray,
    path: Path,
    title: str = "",
    plant_class: np.ndarray | None = None,
) -> None:
    """The eye-level view with the skyline y(x) (white) and its target (orange, dashed) drawn over it,
    a title above and a legend below.

    ``skyline_px`` and ``target_px`` are rows from the top (the last sky row,
    :func:`~greenscapes.sim.skyline.skyline_profile`); the lines run along the lower edge of that row.
    """
    h, w = cls.shape
    s = max(1, math.ceil(EYE_MIN_WIDTH_PX / w))
    seg = segmentation_picture(cls, instance, plant_class=plant_class)
    picture = Image.fromarray(seg)
    if s > 1:
        picture = picture.resize((w * s, h * s), Image.Resampling.NEAREST)
    draw = ImageDraw.Draw(picture)
    x = (np.arange(w) + 0.5) * s
    sky = np.column_stack([x, (np.asarray(skyline_px, dtype=float) + 1.0) * s])
    goal = np.column_stack([x, (np.asarray(target_px, dtype=float) + 1.0) * s])
    polyline(draw, sky, SKYLINE_EDGE_RGB, 4)
    polyline(draw, sky, SKYLINE_RGB, 2)
    dashed_polyline(draw, goal, TARGET_RGB, 2)
    entries = [
        Entry("skyline", SKYLINE_RGB, "line", outline=SKYLINE_EDGE_RGB),
        Entry("target skyline", TARGET_RGB, "dashed"),
        *view_legend(plant_class),
    ]
    top = caption([title], picture.width, size=13, pad=4) if title else None
    strip = legend_strip(tuple(entries), picture.width, size=11)
    save_png(stack([p for p in (top, picture, strip) if p is not None]), path)
