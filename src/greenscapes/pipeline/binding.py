"""A layout carries its site: which file (path and SHA-256), which lot, which configuration.

``layout.geojson`` holds the record as the foreign member ``greenscapes_site`` of its
FeatureCollection (RFC 7946 §6.1), so that ``greenscapes evaluate`` finds the layout's site and
checks it, and refuses with one line when it cannot: the file moved or changed, another file or
lot is named, the configuration differs, or a plant lies outside the lot. Never a silent default.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenscapes.config import EXISTING_TREE_MODES, SiteConfig
from greenscapes.errors import InputError
from greenscapes.export.manifest import sha256_file
from greenscapes.pipeline.site import DEMO_SITE, LoadedSite

#: The FeatureCollection member that holds the record.
BINDING_KEY = "greenscapes_site"
_DEMO = "demo"


def site_binding(loaded: LoadedSite, out_dir: Path) -> dict[str, Any]:
    """The record of ``loaded``'s site for a layout written into ``out_dir``.

    ``file`` is absolute (``"demo"`` for the embedded demo site), ``file_relative`` relative to
    ``out_dir`` (found again when both are moved together); ``lot`` reloads the same lot (its OSM
    id, or the GeoJSON polygon file); ``config`` holds the resolved resolution, so the grid is the
    same even where the default would be derived.
    """
    site, config = loaded.site, loaded.config
    demo = site.source.resolve() == DEMO_SITE.resolve()
    spec = loaded.lot_spec
    lot_file = spec.polygon_file.resolve() if spec.polygon_file else None
    record: dict[str, Any] = {
        "file": _DEMO if demo else str(site.source.resolve()),
        "file_relative": None if demo else os.path.relpath(site.source.resolve(), out_dir.resolve()),
        "sha256": sha256_file(site.source),
        "lot": str(lot_file) if lot_file else _lot_to_reload(loaded),
        "lot_id": site.lot_id,
        "lot_name": site.lot_name,
        "config": {
            "margin_m": config.margin_m,
            "resolution_m": loaded.masks.grid.resolution_m,
            "existing_trees": config.existing_trees,
        },
    }
    if lot_file:
        record["lot_sha256"] = sha256_file(lot_file)
    return record


def _lot_to_reload(loaded: LoadedSite) -> str | None:
    """What ``--lot`` reloads the same lot: its OSM id, else the tag that chose it, else nothing
    (the default lot; a GeoJSON site's features have no OSM id)."""
    spec, lot_id = loaded.lot_spec, loaded.site.lot_id
    if lot_id.startswith(("way/", "relation/")):
        return lot_id
    return f"{spec.tag[0]}={spec.tag[1]}" if spec.tag else None


@dataclass(frozen=True)
class BoundSite:
    """Where and how to load a layout's site."""

    path: Path | None  # None: the demo site
    lot: str | None
    config: SiteConfig


def _site_file(layout: Path, record: dict[str, Any], given: Path | None) -> Path | None:
    """The site file of a record: ``given`` (checked against the hash), else the recorded one."""
    want = record["sha256"]
    if given is not None:
        if sha256_file(given) != want:
            raise InputError(
                f"{layout}: was designed on {record['file']} (lot {record['lot_id']}); --site {given} "
                "is another file (SHA-256 differs)"
            )
        return given
    if record["file"] == _DEMO:
        if sha256_file(DEMO_SITE) != want:
            raise InputError(f"{layout}: was designed on another version of the embedded demo site")
        return None
    candidates = [Path(record["file"])]
    if record.get("file_relative"):
        candidates.append(layout.resolve().parent / record["file_relative"])
    for path in candidates:
        if path.is_file():
            if sha256_file(path) != want:
                raise InputError(
                    f"{layout}: its site file {path} has changed since the layout was made (SHA-256 "
                    "differs); give the original with --site"
                )
            return path
    raise InputError(f"{layout}: its site file {record['file']} is missing (moved?); give it with --site")


def resolve_site(
    layout: Path,
    record: dict[str, Any] | None,
    site: Path | None,
    lot: str | None,
    margin_m: float | None,
) -> BoundSite:
    """The site to evaluate ``layout`` on, from its record and the command-line options.

    Raises
    ------
    InputError
        No record and no ``--site``; the recorded file missing or changed; ``--site`` or ``--lot``
        naming another file or lot; ``--margin`` differing from the record.
    """
    if record is None:
        if site is None:
            raise InputError(
                f"{layout}: records no site (not written by greenscapes); give its site with --site FILE "
                "[--lot LOT]"
            )
        return BoundSite(site, lot, SiteConfig() if margin_m is None else SiteConfig(margin_m=margin_m))
    try:
        config = record["config"]
        if config["existing_trees"] not in EXISTING_TREE_MODES:
            raise ValueError(config["existing_trees"])
        path = _site_file(layout, record, site)
        recorded_lot = None if record["lot"] is None else str(record["lot"])
        margin = float(config["margin_m"])
        resolution = float(config["resolution_m"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{layout}: its '{BINDING_KEY}' record is malformed") from None
    if lot is not None and lot not in (recorded_lot, record.get("lot_id")):
        raise InputError(f"{layout}: was designed on lot {record['lot_id']}, not on --lot {lot}")
    if margin_m is not None and margin_m != margin:
        raise InputError(f"{layout}: was designed with --margin {margin:g}, not {margin_m:g}")
    if "lot_sha256" in record:
        lot_file = Path(str(recorded_lot))
        if not lot_file.is_file() or sha256_file(lot_file) != record["lot_sha256"]:
            raise InputError(f"{layout}: its lot polygon file {lot_file} is missing or has changed")
    return BoundSite(path, recorded_lot, SiteConfig(margin_m=margin, resolution_m=resolution,
                                                    existing_trees=config["existing_trees"]))  # fmt: skip
