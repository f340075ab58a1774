"""A named style's scene on a loaded site, built in one call (for benchmarks and tests)."""

from __future__ import annotations

from greenscapes.pipeline.site import LoadedSite
from greenscapes.scene import Scene
from greenscapes.site.raster import conditioning_image


def style_scene(loaded: LoadedSite, style: str, seed: int = 0, repaired: bool = False) -> Scene:
    """The offline engine's proposal of a named style on a loaded site as a scene, from the painted
    truth (exact centres and radii, before extraction), made feasible by :func:`repair` when
    ``repaired``, with the path-network viewpoints; species drawn with the same seed. For benchmarks
    and tests."""
    from greenscapes.layout.context import build_context
    from greenscapes.layout.procedural import propose
    from greenscapes.layout.repair import RepairField, repair
    from greenscapes.layout.styles import load_styles
    from greenscapes.layout.viewpoints import choose_viewpoints
    from greenscapes.plants.species import load_library
    from greenscapes.scene import StaticScene, build_scene

    site, masks = loaded.site, loaded.masks
    static = StaticScene(site, masks, choose_viewpoints(site, masks), load_library())
    truth = propose(build_context(site, masks), conditioning_image(masks), load_styles()[style], seed).truth
    xy, radius, cls = truth.xy_m(masks.grid), truth.radius_m(masks.grid), truth.cls
    if repaired:
        fixed = repair(xy, radius, cls, RepairField.from_masks(masks))
        xy, radius, cls = fixed.xy_m[fixed.kept], radius[fixed.kept], cls[fixed.kept]
    return build_scene(xy, radius, cls, static, seed=seed)
