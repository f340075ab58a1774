"""Layout descriptors of generated styles over sites and seeds, and how well they tell the styles apart.

For benchmarks and the experiments (``benchmarks/bench_styles.py``, ``experiments/styles.py``): per
site (its mapped trees removed, so that the layout is the style's own), style and seed, the
:func:`~greenscapes.sim.style_metrics.layout_descriptors` of the offline engine's repaired proposal;
the same descriptors of the site's mapped trees (the real park beside the generated ones); and the
leave-one-out nearest-centroid accuracy of the style from chosen descriptors.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.layout.context import main_axis
from greenscapes.pipeline.scenes import style_scene
from greenscapes.pipeline.site import load_site
from greenscapes.sim.style_metrics import layout_descriptors

#: Fewest mapped trees for which a site's real park is described.
MIN_MAPPED_TREES = 10


@dataclass(frozen=True)
class SurveySite:
    """A site of the survey: OSM file (None: the embedded demo) and lot (None: the file's default)."""

    name: str
    path: Path | None
    lot: str | None


def survey_sites(osm_dir: Path) -> tuple[SurveySite, ...]:
    """Every shared OSM site with a park lot: the demo, Kaisaniemen puisto, Esplanadinpuisto, Monaco's
    default lot and Finsbury Circus Gardens (``osm_dir``: the shared data's ``osm/``)."""
    helsinki = osm_dir / "helsinki_center.osm.pbf"
    return (
        SurveySite("demo", None, None),
        SurveySite("kaisaniemi", helsinki, "relation/6627217"),
        SurveySite("esplanadi", helsinki, "way/28328802"),
        SurveySite("monaco", osm_dir / "monaco.osm.pbf", None),
        SurveySite("finsbury", osm_dir / "london_moorgate.osm.pbf", "way/23105395"),
    )


def survey(
    sites: Sequence[SurveySite], styles: Sequence[str], seeds: int
) -> tuple[list[dict[str, Any]], dict[str, dict[str, float | None]]]:
    """Per site, style and seed a row ``{"site", "style", "seed", "descriptors"}``; and per site
    with at least :data:`MIN_MAPPED_TREES` mapped trees, the descriptors of those trees."""
    rows: list[dict[str, Any]] = []
    real: dict[str, dict[str, float | None]] = {}
    for site in sites:
        loaded = load_site(site.path, site.lot, SiteConfig(existing_trees="remove"))
        lot_m, frame = loaded.context().lot, loaded.site.frame
        axis = main_axis(loaded.site)
        axis_line = (np.array(axis.point_m), axis.bearing_deg)
        planting = loaded.masks.grid.mask_polygon(loaded.masks.planting)
        kept = load_site(site.path, site.lot, SiteConfig()).existing
        if len(kept) >= MIN_MAPPED_TREES:
            real[site.name] = layout_descriptors(kept.xy_m, kept.radius_m, kept.cls, lot_m, None,
                                                 frame.local_to_lonlat(kept.xy_m), axis_line)  # fmt: skip
        for style in styles:
            for seed in range(seeds):
                scene = style_scene(loaded, style, seed, repaired=True)
                d = layout_descriptors(scene.xy_m, scene.crown_radius_m(), scene.cls, lot_m, planting,
                                       frame.local_to_lonlat(scene.xy_m), axis_line)  # fmt: skip
                rows.append({"site": site.name, "style": style, "seed": seed, "descriptors": d})
    return rows, real


def feature_matrix(
    rows: Sequence[Mapping[str, Any]], features: Sequence[str]
) -> tuple[np.ndarray, list[str], list[Mapping[str, Any]]]:
    """(n, k) features of the rows where every one is defined, their styles and the rows used."""
    usable = [r for r in rows if all(r["descriptors"].get(f) is not None for f in features)]
    x = np.array([[r["descriptors"][f] for f in features] for r in usable], dtype=float).reshape(
        -1, len(features)
    )
    return x, [str(r["style"]) for r in usable], usable


def loo_accuracy(x: np.ndarray, labels: Sequence[str]) -> float:
    """Leave-one-out nearest-centroid accuracy on standardised features.

    Each feature is standardised over all n samples, z = (x − x̄)/σ (σ = 0: left as x − x̄); sample i
    is assigned the label whose centroid over the other n − 1 samples is nearest in Euclidean
    distance; the accuracy is the share of samples assigned their own label (NaN for none).
    """
    if not len(x):
        return float("nan")
    sd = x.std(axis=0)
    z = (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)
    lab = np.array(labels)
    right = 0
    for i in range(len(z)):
        rest = np.arange(len(z)) != i
        names = sorted(set(lab[rest]))
        centroids = np.array([z[rest & (lab == n)].mean(axis=0) for n in names])
        right += names[int(np.argmin(np.linalg.norm(centroids - z[i], axis=1)))] == lab[i]
    return right / len(z)
