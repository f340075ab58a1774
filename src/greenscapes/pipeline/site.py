"""Loading a site (shared by every command) and ``greenscapes site``."""

from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

from greenscapes.config import SiteConfig
from greenscapes.errors import InputError
from greenscapes.export.geojson import site_features, write_feature_collection
from greenscapes.export.manifest import manifest
from greenscapes.export.outdir import check_output_dir, staged_output, write_json
from greenscapes.export.pictures import site_map_picture
from greenscapes.export.rasters import write_masks_geotiff, write_png
from greenscapes.layout.context import SiteContext, build_context
from greenscapes.layout.existing import ExistingInstances, inventory_trees, standing_trees
from greenscapes.plants.species import load_library
from greenscapes.progress import QUIET, Progress
from greenscapes.site.features import ReadResult
from greenscapes.site.lot import LotSpec
from greenscapes.site.raster import Masks, conditioning_image, rasterize_site
from greenscapes.site.read import read_site_features
from greenscapes.site.site import Site, build_site
from greenscapes.site.summary import site_summary

#: The embedded demo: Vanha kirkkopuisto, Helsinki, clipped from OpenStreetMap
#: (© OpenStreetMap contributors, ODbL 1.0) by scripts/make_demo_site.py.
DEMO_SITE = Path(str(files("greenscapes") / "data" / "demo_site.osm"))
DEMO_LOT = "way/28238099"


@dataclass(frozen=True, slots=True)
class LoadedSite:
    """A site and its rasters, ready for the later stages.

    Attributes
    ----------
    site, masks, lot_spec
        The site, its rasters and the ``--lot`` that chose it.
    config
        How it was cut out and rasterised (``existing_trees`` included).
    existing
        The trees standing on the lot (:func:`~greenscapes.layout.existing.standing_trees`);
        empty when ``config.existing_trees`` is ``ignore``.
    """

    site: Site
    masks: Masks
    lot_spec: LotSpec
    config: SiteConfig
    existing: ExistingInstances

    def describe(self) -> str:
        """One line: the lot's name (or id), its area and its standing trees."""
        site = self.site
        return (f"{site.lot_name or site.lot_id}, {site.lot_area_m2 / 1e4:.2f} ha, {len(self.existing)} "
                f"standing trees: {self.config.existing_trees}")  # fmt: skip

    def context(self) -> SiteContext:
        """The style engine's site facts, the kept trees' crowns among them."""
        return build_context(self.site, self.masks, (self.kept.xy_m, self.kept.radius_m))

    @property
    def kept(self) -> ExistingInstances:
        """The standing trees that stay in the design: all of them with ``keep``, else none."""
        return self.existing if self.config.existing_trees == "keep" else self.existing.subset([])


def load_site(
    path: Path | None,
    lot: str | None,
    config: SiteConfig,
    inventory: Path | None = None,
    features: ReadResult | None = None,
) -> LoadedSite:
    """Read ``path`` (the demo site when ``None``), choose the lot, find its standing trees (the
    mapped ones, or those of a tree ``inventory`` file instead), rasterise it.

    ``features``: the features of ``path`` around the lot, already read (``greenscapes batch``
    reads a district once and cuts each lot's window from it); the file is then not read again.

    Raises
    ------
    InputError
        Unreadable input, no such lot, or a lot without plantable grass.
    ConfigError
        An invalid ``--lot`` or resolution.
    """
    if path is None:
        path, lot = DEMO_SITE, lot or DEMO_LOT
    spec = LotSpec.parse(lot)
    read = read_site_features(path, spec, config.margin_m) if features is None else features
    site = build_site(read, spec, config)
    lib = load_library()
    existing = standing_trees(site, lib) if inventory is None else inventory_trees(inventory, site, lib)
    if config.existing_trees == "ignore":
        existing = existing.subset([])
    standing = (existing.xy_m, existing.radius_m) if config.existing_trees == "keep" else None
    masks = rasterize_site(site, config, standing)
    if not masks.planting.any():
        raise InputError(
            f"{path}: lot {site.lot_id} ({site.lot_name or 'unnamed'}) has no plantable grass "
            f"({masks.area_m2(masks.editable):.0f} m² of grass before setbacks)"
        )
    return LoadedSite(site, masks, spec, config, existing)


def write_site(stage: Path, loaded: LoadedSite) -> dict[str, Any]:
    """Write the site outputs into ``stage``; return the summary."""
    site, masks = loaded.site, loaded.masks
    summary = site_summary(site, masks)
    write_png(stage / "site.png", conditioning_image(masks))
    shown = loaded.existing  # drawn whatever becomes of them (keep, or remove: felled in the design)
    site_map_picture(
        site, masks, stage / "site_map.png", existing_xy_m=shown.xy_m, existing_radius_m=shown.radius_m
    )
    for name in ("lot", "editable", "planting", "exclusion", "paths"):
        write_png(stage / f"mask_{name}.png", getattr(masks, name))
    write_masks_geotiff(stage / "masks.tif", masks, site.frame)
    write_feature_collection(stage / "site.geojson", site_features(site))
    write_json(stage / "site.json", summary)
    return summary


def run_site(
    path: Path | None,
    lot: str | None,
    out_dir: Path,
    config: SiteConfig,
    overwrite: bool = False,
    progress: Progress = QUIET,
) -> dict[str, Any]:
    """``greenscapes site``: load, rasterise and write a site into ``out_dir``."""
    check_output_dir(out_dir, "site", overwrite)
    with progress.step("site read"):
        loaded = load_site(path, lot, config)
    with staged_output(out_dir, "site", overwrite) as stage:
        summary = write_site(stage, loaded)
        record = manifest("site", config, [loaded.site.source])
        record["lot"] = loaded.lot_spec.describe()
        write_json(stage / "manifest.json", record)
    return summary
