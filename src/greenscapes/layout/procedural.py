"""The offline style engine: a style template + a site + a seed → a painted proposal.

Layers run in template order, each from its own child of the seed's random stream (so adding a
layer does not reshuffle the others). With ``symmetry = "main_axis"`` only candidates on one side
of the lot's main axis are kept and each is placed together with its mirror image. The style's
irregularity (missing plants, planting tolerance, mixed ages) is applied to each layer's candidates
before placement, from a child of the layer's stream. Accepted crowns
are painted as filled discs in their canopy colour on editable grass only, large trees first and
shrubs last; the exact instance list is kept as the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import label

from greenscapes.layout.context import SiteContext
from greenscapes.layout.instances import Instances
from greenscapes.layout.placement import MAX_BEYOND_FRACTION, MIN_EDITABLE_FRACTION, Placer
from greenscapes.layout.primitives import GENERATORS, Candidates, Env
from greenscapes.layout.styles import Irregularity, Style
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.raster import PALETTE_RGB

#: The range of the crown-radius factor of :class:`~greenscapes.layout.styles.Irregularity`'s ages.
MIN_AGE_FACTOR, MAX_AGE_FACTOR = 0.6, 1.4


@dataclass(frozen=True)
class Proposal:
    """A painted proposal and the instances it holds."""

    image: np.ndarray
    truth: Instances
    style: Style
    seed: int
    layer_counts: tuple[tuple[str, int], ...]


def paint(base: np.ndarray, editable: np.ndarray, instances: Instances) -> np.ndarray:
    """Paint crowns as filled discs (pixel centres within r of the centre) on editable pixels.

    Only the part of a disc connected to its centre is painted: a crown overhanging a path does
    not reappear as a separate fragment beyond it. Large trees first, shrubs last, so that a
    shrub beside a tree stays visible.
    """
    image = base.copy()
    h, w = editable.shape
    order = np.argsort(instances.cls, kind="stable")
    for i in order:
        (u, v), r = instances.uv_px[i], instances.radius_px[i]
        c0, c1 = max(int(u - r), 0), min(int(u + r) + 2, w)
        r0, r1 = max(int(v - r), 0), min(int(v + r) + 2, h)
        if c0 >= c1 or r0 >= r1:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = ((cc + 0.5 - u) ** 2 + (rr + 0.5 - v) ** 2 <= r * r) & editable[r0:r1, c0:c1]
        parts, n = label(disc)
        if n > 1:
            centre = parts[min(max(int(v) - r0, 0), r1 - r0 - 1), min(max(int(u) - c0, 0), c1 - c0 - 1)]
            disc = (parts == centre) & (centre > 0)
        image[r0:r1, c0:c1][disc] = PALETTE_RGB[PLANT_CLASSES[int(instances.cls[i])]]
    return image


def _mirror(env: Env, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(keep mask for the t ≥ 0 side, mirror images) about the main axis."""
    st = env.to_frame(xy, env.ctx.axis_rad)
    keep = st[:, 1] >= -1e-6
    st[:, 1] *= -1.0
    return keep, env.from_frame(st, env.ctx.axis_rad)


def _irregular(
    cand: Candidates, mirror: np.ndarray | None, irregularity: Irregularity, rng: np.random.Generator
) -> np.ndarray | None:
    """Apply a style's :class:`~greenscapes.layout.styles.Irregularity` to a layer's candidates in
    place (and return the mirror images, moved independently): missing plants dropped, positions
    moved by the planting tolerance, crowns of mixed ages."""
    n = len(cand.xy)
    kept = rng.random(n) >= irregularity.missing
    ages = np.clip(np.exp(irregularity.age_spread * rng.standard_normal(n)), MIN_AGE_FACTOR, MAX_AGE_FACTOR)
    moved = irregularity.tolerance_m * rng.standard_normal((n, 2))
    moved_twin = irregularity.tolerance_m * rng.standard_normal((n, 2))
    cand.xy, cand.cls, cand.group = (cand.xy + moved)[kept], cand.cls[kept], cand.group[kept]
    cand.radius = (cand.radius * ages)[kept]
    return None if mirror is None else (mirror + moved_twin)[kept]


def propose(ctx: SiteContext, base_image: np.ndarray, style: Style, seed: int) -> Proposal:
    """Run the style's layers on the site (:func:`place`) and paint the result onto ``base_image``."""
    truth, counts = place(ctx, style, seed)
    return Proposal(paint(base_image, ctx.editable, truth), truth, style, seed, counts)


def place(ctx: SiteContext, style: Style, seed: int) -> tuple[Instances, tuple[tuple[str, int], ...]]:
    """The style's instances on the site (the truth a proposal paints) and, per layer in template
    order, (layer kind, plants it added): the placement without the painting (``greenscapes
    batch --no-refine`` plants from it directly)."""
    streams = np.random.SeedSequence(seed).spawn(len(style.layers))
    max_r = max(hi for _, hi in style.sizes_m.values())
    max_r = max(max_r, *(float(np.max(lyr.params.get("radius_m", 0))) for lyr in style.layers))
    placer = Placer(ctx, max_radius_m=max_r * (MAX_AGE_FACTOR if style.irregularity.age_spread else 1.0))
    counts: list[tuple[str, int]] = []
    for layer, stream in zip(style.layers, streams, strict=True):
        params = style.layer_params(layer)
        sizes = style.sizes_m
        if "radius_m" in params:
            sizes = {c: tuple(params["radius_m"]) for c in PLANT_CLASSES}
        env = Env(ctx, sizes, np.random.default_rng(stream), next_group=1_000_000 * (len(counts) + 1),
                  open_areas=tuple(placer.open_areas))  # fmt: skip
        cand = GENERATORS[layer.kind](env, params)
        for disc in cand.reserve:
            placer.reserve_open(*disc)
        mirror = None
        if style.symmetry == "main_axis" and len(cand.xy):
            keep, mirror_all = _mirror(env, cand.xy)
            cand.xy, cand.radius, cand.cls, cand.group = (
                cand.xy[keep],
                cand.radius[keep],
                cand.cls[keep],
                cand.group[keep],
            )
            mirror = mirror_all[keep]
        if not params.get("regular", False) and len(cand.xy):
            mirror = _irregular(cand, mirror, style.irregularity, np.random.default_rng(stream.spawn(1)[0]))
        first = len(placer.cls)
        clearance = float(params.get("clearance_m", 0.0))
        between = float(params.get("between", 1.0))
        placer.min_editable = float(params.get("on_grass", MIN_EDITABLE_FRACTION))
        placer.max_beyond = float(params.get("beyond", MAX_BEYOND_FRACTION))
        added = placer.place(cand.xy, cand.radius, cand.cls, cand.group, cand.touch, mirror, cand.limit,
                             clearance, between, int(params.get("min_trees", 0)))  # fmt: skip
        if "min_run" in params:
            added -= placer.prune_groups(first, int(params["min_run"]))
        counts.append((layer.kind, added))
    return placer.instances(), tuple(counts)
