"""Recorded VLM replies built from the demo site's real conditioning image.

A good edit is the offline engine's painted proposal; the other replies are made from it (paths
painted over, a wrong size) or are what a model gets wrong (garbage, truncated JSON).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.ndimage import distance_transform_edt

from greenscapes.config import SiteConfig
from greenscapes.layout.styles import resolve_style
from greenscapes.layout.viewpoints import choose_viewpoints
from greenscapes.layout.vlm import Candidate, OfflineProposer, ProposalInputs
from greenscapes.layout.vlm_validate import encode_png
from greenscapes.pipeline import LoadedSite, load_site
from greenscapes.site.raster import PALETTE_RGB, conditioning_image

PROMPT = "picturesque clumps and open lawns"
LABELS = ("large_tree", "small_tree", "shrub")


@dataclass(frozen=True)
class Recorded:
    """The demo site, its proposal inputs, the offline proposal (seed 0) and the replies."""

    loaded: LoadedSite
    inputs: ProposalInputs
    offline: Candidate
    good_png: bytes
    small_path_edit_png: bytes
    small_path_changed_fraction: float
    paths_painted_png: bytes
    wrong_size_png: bytes
    boxes_json: str
    dots_json: str
    viewpoints_json: str
    viewpoints_off_path: int


def _boxes(candidate: Candidate, shape: tuple[int, int]) -> list[dict[str, object]]:
    rows, cols = shape
    inst = candidate.instances
    return [
        {
            "box_2d": [
                round(1000 * (v - r) / rows),
                round(1000 * (u - r) / cols),
                round(1000 * (v + r) / rows),
                round(1000 * (u + r) / cols),
            ],
            "label": LABELS[int(c)],
        }
        for c, (u, v), r in zip(inst.cls, inst.uv_px, inst.radius_px, strict=True)
    ]


def _dots(candidate: Candidate, shape: tuple[int, int]) -> list[dict[str, object]]:
    rows, cols = shape
    inst = candidate.instances
    return [
        {"point": [round(1000 * v / rows), round(1000 * u / cols)], "label": LABELS[int(c)],
         "size": round(2000 * r / cols)}
        for c, (u, v), r in zip(inst.cls, inst.uv_px, inst.radius_px, strict=True)
    ]  # fmt: skip


@cache
def recorded() -> Recorded:
    """Build (once) the demo site and the recorded replies."""
    loaded = load_site(None, None, SiteConfig())
    masks = loaded.masks
    base = conditioning_image(masks)
    style = resolve_style(PROMPT).style
    inputs = ProposalInputs(masks, base, loaded.context(), style)
    offline = OfflineProposer().propose(inputs, 0)
    rows, cols = masks.grid.shape
    fixed = ~masks.editable
    path_rc = np.argwhere(masks.paths & fixed)
    small = offline.image.copy()
    n_small = int(0.01 * fixed.sum())
    small[path_rc[:n_small, 0], path_rc[:n_small, 1]] = PALETTE_RGB["large_tree"]
    painted = offline.image.copy()
    painted[masks.paths] = PALETTE_RGB["large_tree"]
    views = choose_viewpoints(loaded.site, masks)
    uv = masks.grid.world_to_pixel(views.xy_m)
    points = [
        {"point": [round(1000 * v / rows), round(1000 * u / cols)], "azimuth_deg": float(az)}
        for (u, v), az in zip(uv, views.azimuth_deg, strict=True)
    ]
    far = np.argwhere(distance_transform_edt(~masks.paths) > 50)[0]
    points.append({"point": [round(1000 * far[0] / rows), round(1000 * far[1] / cols)], "azimuth_deg": 10})
    return Recorded(
        loaded=loaded,
        inputs=inputs,
        offline=offline,
        good_png=encode_png(offline.image),
        small_path_edit_png=encode_png(small),
        small_path_changed_fraction=n_small / float(fixed.sum()),
        paths_painted_png=encode_png(painted),
        wrong_size_png=encode_png(offline.image[: rows // 2, : cols // 2].copy()),
        boxes_json=json.dumps(_boxes(offline, (rows, cols))),
        dots_json=json.dumps(_dots(offline, (rows, cols))),
        viewpoints_json=json.dumps(points),
        viewpoints_off_path=1,
    )
