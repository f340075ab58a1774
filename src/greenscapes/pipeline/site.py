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
from greenscapes.export.rasters import write_masks_geotiff, write_png
from greenscapes.site.lot import LotSpec
from greenscapes.site.raster import Masks, conditioning_image, rasterize_site
from greenscapes.site.read import read_features
from greenscapes.site.site import Site, build_site
from greenscapes.site.summary import site_summary

#: The embedded demo: Vanha kirkkopuisto, Helsinki, clipped from OpenStreetMap
#: (© OpenStreetMap contributors, ODbL 1.0) by scripts/make_demo_site.py.
DEMO_SITE = Path(str(files("greenscapes") / "data" / "demo_site.osm"))
DEMO_LOT = "way/28238099"


@dataclass(frozen=True, slots=True)
class LoadedSite:
    """A site and its rasters, ready for the later stages."""

    site: Site
    masks: Masks
    lot_spec: LotSpec


def load_site(path: Path | None, lot: str | None, config: SiteConfig) -> LoadedSite:
    """Read ``path`` (the demo site when ``None``), choose the lot, rasterise it.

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
    site = build_site(read_features(path), spec, config)
    masks = rasterize_site(site, config)
    if not masks.planting.any():
        raise InputError(
            f"{path}: lot {site.lot_id} ({site.lot_name or 'unnamed'}) has no plantable grass "
            f"({masks.area_m2(masks.editable):.0f} m² of grass before setbacks)"
        )
    return LoadedSite(site=site, masks=masks, lot_spec=spec)


def write_site(stage: Path, loaded: LoadedSite) -> dict[str, Any]:
    """Write the site outputs into ``stage``; return the summary."""
    site, masks = loaded.site, loaded.masks
    summary = site_summary(site, masks)
    write_png(stage / "site.png", conditioning_image(masks))
    for name in ("lot", "editable", "planting", "exclusion", "paths"):
        write_png(stage / f"mask_{name}.png", getattr(masks, name))
    write_masks_geotiff(stage / "masks.tif", masks, site.frame)
    write_feature_collection(stage / "site.geojson", site_features(site))
    write_json(stage / "site.json", summary)
    return summary


def run_site(path: Path | None, lot: str | None, out_dir: Path, config: SiteConfig) -> dict[str, Any]:
    """``greenscapes site``: load, rasterise and write a site into ``out_dir``."""
    check_output_dir(out_dir)
    loaded = load_site(path, lot, config)
    with staged_output(out_dir) as stage:
        summary = write_site(stage, loaded)
        record = manifest("site", config, [loaded.site.source])
        record["lot"] = loaded.lot_spec.describe()
        write_json(stage / "manifest.json", record)
    return summary
