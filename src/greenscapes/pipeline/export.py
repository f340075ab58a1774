"""``greenscapes export``: a design run's refined layout for other tools (README "Exports").

Formats (:data:`EXPORT_FORMATS`), each a file of the output folder:

- ``cdsm``: ``cdsm.tif`` and ``tdsm.tif``, canopy and trunk-zone heights for UMEP/SOLWEIG
  (:mod:`greenscapes.export.canopy_rasters`);
- ``inventory``: ``inventory.csv``, a tree inventory in i-Tree Eco's fields
  (:mod:`greenscapes.export.inventory`);
- ``gpkg``: ``plants.gpkg``, plant points and crown outlines (:mod:`greenscapes.export.gpkg`);
- ``cityjson``: ``scene.city.json``, CityJSON 2.0 trees, lot and buildings
  (:mod:`greenscapes.export.cityjson`).

The layout is read back onto its own site from its site record, as ``greenscapes evaluate`` does
(:mod:`greenscapes.pipeline.binding`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from greenscapes.errors import ConfigError, InputError
from greenscapes.export.canopy_rasters import write_canopy_rasters
from greenscapes.export.cityjson import CITYJSON_FILE, write_cityjson
from greenscapes.export.gpkg import GPKG_FILE, write_gpkg
from greenscapes.export.inventory import INVENTORY_FILE, write_inventory_csv
from greenscapes.export.manifest import manifest
from greenscapes.export.outdir import check_output_dir, staged_output, write_json
from greenscapes.pipeline.binding import BINDING_KEY, resolve_site
from greenscapes.pipeline.site import load_site
from greenscapes.progress import QUIET, Progress
from greenscapes.scene import Scene

#: Each format's writer, called with the scene and the output folder.
_WRITERS: dict[str, Callable[[Scene, Path], Any]] = {
    "cdsm": write_canopy_rasters,
    "inventory": lambda scene, out: write_inventory_csv(scene, out / INVENTORY_FILE),
    "gpkg": lambda scene, out: write_gpkg(scene, out / GPKG_FILE),
    "cityjson": lambda scene, out: write_cityjson(scene, out / CITYJSON_FILE),
}
#: The formats of ``--format`` (``all``: every one).
EXPORT_FORMATS: tuple[str, ...] = tuple(_WRITERS)
#: The refined layout of a design run folder.
LAYOUT_FILE = "layout.geojson"


def write_exports(scene: Scene, out_dir: Path, formats: Sequence[str] = EXPORT_FORMATS) -> None:
    """Write the files of ``formats`` for ``scene`` into ``out_dir`` (created if needed)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in formats:
        _WRITERS[name](scene, out_dir)


def run_export(
    run_dir: Path,
    formats: Sequence[str],
    out_dir: Path,
    overwrite: bool = False,
    progress: Progress = QUIET,
) -> list[str]:
    """``greenscapes export``: the files of ``formats`` for the refined layout of the design run
    folder ``run_dir``, loaded on its recorded site, written whole into ``out_dir``; returns the
    names of the files written.

    Raises
    ------
    InputError
        ``run_dir`` is not a folder or has no ``layout.geojson``; the layout's site cannot be found
        (:func:`~greenscapes.pipeline.binding.resolve_site`) or a plant lies outside its lot.
    """
    from greenscapes.layout.from_layout import layout_scene, read_layout_file
    from greenscapes.layout.viewpoints import choose_viewpoints
    from greenscapes.plants.species import load_library
    from greenscapes.scene import StaticScene

    unknown = sorted(set(formats) - set(EXPORT_FORMATS))
    if unknown:
        raise ConfigError(f"unknown export format {unknown[0]!r}: choose from {', '.join(EXPORT_FORMATS)}")
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: no such run folder")
    layout_path = run_dir / LAYOUT_FILE
    if not layout_path.is_file():
        raise InputError(f"{run_dir}: has no {LAYOUT_FILE}; expected a 'greenscapes design' run folder")
    check_output_dir(out_dir, "export", overwrite)
    layout = read_layout_file(layout_path)
    bound = resolve_site(layout_path, layout.members.get(BINDING_KEY), None, None, None)
    with progress.step("site and layout read") as info:
        loaded = load_site(bound.path, bound.lot, bound.config)
        static = StaticScene(
            loaded.site, loaded.masks, choose_viewpoints(loaded.site, loaded.masks), load_library()
        )
        scene = layout_scene(layout, static)
        info["detail"] = f"{loaded.describe()}; {len(scene)} plants"
    with staged_output(out_dir, "export", overwrite) as stage, progress.step("exports written"):
        write_exports(scene, stage, formats)
        record = manifest("export", {"site": loaded.config, "formats": list(formats)}, [layout_path])
        record["site"] = layout.members.get(BINDING_KEY)
        write_json(stage / "manifest.json", record)
        written = sorted(p.name for p in stage.iterdir())
    return written
