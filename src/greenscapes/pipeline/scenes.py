"""Scenes of a loaded site: new plants repaired around the trees kept standing, and both built
into one scene; and a named style's scene in one call (for benchmarks and tests)."""

from __future__ import annotations

import dataclasses

import numpy as np

from greenscapes.layout.repair import RepairField, RepairResult, Standing, repair, violations
from greenscapes.pipeline.site import LoadedSite
from greenscapes.scene import MAX_SCALE, MIN_SCALE, Scene, StaticScene, build_scene, draw_species
from greenscapes.site.raster import conditioning_image, rasterize_site


def repaired_scene(
    loaded: LoadedSite,
    static: StaticScene,
    xy_m: np.ndarray,
    radius_m: np.ndarray,
    cls: np.ndarray,
    seed: int,
    field: RepairField,
) -> tuple[Scene, RepairResult]:
    """Repair new plants ((n, 2) centres [m], (n,) crown radii [m], (n,) classes) with the site's
    repair ``field`` around the trees kept standing, and build the scene of both: the kept new
    plants first (species drawn with ``seed`` before the repair, which checks the crowns at the
    sizes the scene gives them), then the standing trees (``existing``)."""
    kept = loaded.kept
    lib = static.library
    cls = np.asarray(cls, np.int64)
    # species first, so that the repair checks the crowns the scene will have: a detected radius
    # outside the species' scale range [MIN_SCALE, MAX_SCALE] is drawn at the range's edge
    drawn = draw_species(lib, cls, np.random.default_rng(seed))
    mean_r = 0.5 * (lib.mu[drawn, 0] + lib.mu[drawn, 1])
    radius = np.clip(np.asarray(radius_m, float) / mean_r, MIN_SCALE, MAX_SCALE) * mean_r
    fixed = repair(xy_m, radius, cls, field, standing=Standing(kept.xy_m, kept.radius_m, kept.cls))
    n_new = int(np.count_nonzero(fixed.kept))
    scene = build_scene(
        np.vstack([fixed.xy_m[fixed.kept], kept.xy_m]),
        np.concatenate([radius[fixed.kept], kept.radius_m]),
        np.concatenate([cls[fixed.kept], kept.cls]),
        static,
        seed,
        species=np.concatenate([drawn[fixed.kept], kept.species]),
        existing=np.arange(n_new + len(kept)) >= n_new,
    )
    return scene, fixed


def style_scene(loaded: LoadedSite, style: str, seed: int = 0, repaired: bool = False) -> Scene:
    """The offline engine's proposal of a named style on a loaded site as a scene, from the painted
    truth (exact centres and radii, before extraction), with the path-network viewpoints; species
    drawn with the same seed. ``repaired``: made feasible around the standing trees and with them
    in the scene, as ``greenscapes propose`` builds it; else the new plants alone, unrepaired."""
    from greenscapes.layout.procedural import propose
    from greenscapes.layout.styles import load_styles
    from greenscapes.layout.viewpoints import choose_viewpoints
    from greenscapes.plants.species import load_library

    site, masks = loaded.site, loaded.masks
    static = StaticScene(site, masks, choose_viewpoints(site, masks), load_library())
    truth = propose(loaded.context(), conditioning_image(masks), load_styles()[style], seed).truth
    xy, radius, cls = truth.xy_m(masks.grid), truth.radius_m(masks.grid), truth.cls
    if repaired:
        return repaired_scene(loaded, static, xy, radius, cls, seed, RepairField.from_masks(masks))[0]
    return build_scene(xy, radius, cls, static, seed=seed)


def design_violations(scene: Scene, field: RepairField, design: np.ndarray | None = None) -> np.ndarray:
    """(m,) the repair's violation of each design plant of ``scene`` ("" where it keeps every rule;
    :func:`~greenscapes.layout.repair.violations`) against the others and the standing trees;
    ``design``, a mask, names the design plants (default: those not ``existing``)."""
    design = ~scene.existing if design is None else design
    kept, radius = ~design, scene.crown_radius_m()
    standing = Standing(scene.xy_m[kept], radius[kept], scene.cls[kept])
    return violations(scene.xy_m[design], radius[design], scene.cls[design], field, standing=standing)


def standing_as_design(scene: Scene, loaded: LoadedSite) -> tuple[Scene, RepairField]:
    """The standing trees of a ``--prior existing`` (or inventory) scene as design plants, so that
    the refinement scales them and swaps their species at their mapped positions, as the method's
    paper refines its real park; and the repair field they are checked on, the lot rasterised
    without the standing crowns carved out of the planting mask (they are what is refined now).

    A tree that breaks one of the repair's rules as it stands (a centre off the planting mask, a
    trunk footprint over a path or a wall, two mapped crowns closer than the spacing) has no
    feasible size box and stays standing as it is; that is repeated against the trees it leaves
    standing until every design tree keeps the rules.
    """
    field = RepairField.from_masks(rasterize_site(loaded.site, loaded.config))
    design = scene.existing.copy()
    while design.any():
        bad = design_violations(scene, field, design) != ""
        if not bad.any():
            break
        design[np.flatnonzero(design)[bad]] = False
    return dataclasses.replace(scene, existing=scene.existing & ~design), field
