"""One lot of a batch: a Dask task that designs it and writes its folder, or records why not.

A task is idempotent: it writes the lot's folder through a staging folder that replaces the old
one whole (:func:`~greenscapes.export.outdir.staged_output`), the record ``batch_lot.json`` last,
so a task killed with its worker leaves either the previous folder or the finished one, and the
rescheduled task writes the same bytes.

Two modes:

- *Placement only* (``refine=False``): the site from the lot's window of features
  (:func:`~greenscapes.pipeline.site.load_site`), the style engine's instances placed directly
  (:func:`~greenscapes.layout.procedural.place`: no painting, no extraction), species drawn and
  the plants repaired around the standing trees
  (:func:`~greenscapes.pipeline.scenes.repaired_scene`), the result checked with the repair's
  validator (:func:`~greenscapes.layout.repair.violations`). The folder holds ``layout.geojson``
  (with its site record, so ``greenscapes evaluate`` and ``export`` take it),
  ``exports/inventory.csv``, ``metrics.json`` (plants per class, the repair's counts, biomass) and
  the record. No surrogate metric is computed in this mode but the biomass, which needs no
  simulation.
- *Design* (``refine=True``): ``greenscapes design`` on the lot
  (:func:`~greenscapes.pipeline.design.run_design`, serial executor: the lots are the parallel
  unit), its whole folder, then the record.

A lot that fails with an error of the project's kinds (:class:`~greenscapes.errors.GreenscapesError`:
no plantable grass, an unreadable geometry) is *failed* with that one-line reason, and the failure is
recorded in the lot's folder (it is the same on a rerun). Any other exception (a bug, memory) is
failed with ``<Type>: <message>`` and not recorded, so a rerun tries the lot again.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from greenscapes.batch.keys import file_sizes, write_record
from greenscapes.config import SiteConfig
from greenscapes.errors import GreenscapesError
from greenscapes.export.outdir import staged_output, write_json
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.site.features import ReadResult

#: Status of a lot in summary.csv.
DONE, FAILED, SKIPPED = "done", "failed", "skipped"
#: The lot folder's command in its manifest (so that a rerun may replace it).
LOT_COMMAND = "batch-lot"
#: What a placement task returns beside its record: its ``layout.geojson`` features and its
#: inventory table (:func:`~greenscapes.export.inventory.inventory_table`).
OUTPUTS = ("layout", "inventory")
#: A batch's default pixel size [m]: one resolution for every lot of a district (the single-lot
#: default, lot + margin in 1024 px, would give a small lot 0.1 m pixels and a park 0.6 m).
BATCH_RESOLUTION_M = 0.5
#: A placement-only batch's default margin [m]: the placement needs the context next to the lot
#: (setbacks of at most 2 m, the road a belt faces, the buildings a grid aligns to); the 50 m of a
#: design are the reach of its shade, views and noise, which placement does not compute.
PLACEMENT_MARGIN_M = 20.0


@dataclass(frozen=True)
class BatchRequest:
    """What every lot of a batch is designed with.

    Attributes
    ----------
    prompt
        The design strategy (resolved to a style, :func:`~greenscapes.layout.styles.resolve_style`).
    seed
        The batch seed; each lot's is :func:`~greenscapes.batch.keys.lot_seed` of it.
    refine
        Score and refine each lot (``design``), or place only.
    preset, generations
        The objective preset and the CMA-ES generations G of ``refine``.
    density_factor, spacing_m, mix
        The style's overrides, as for ``greenscapes propose``.
    """

    prompt: str
    seed: int = 0
    refine: bool = True
    preset: str = "targets"
    generations: int = 100
    density_factor: float | None = None
    spacing_m: float | None = None
    mix: dict[str, float] | None = None

    def to_json(self) -> dict[str, Any]:
        """The request as JSON (manifest and resume key)."""
        return {"prompt": self.prompt, "seed": self.seed, "refine": self.refine, "preset": self.preset,
                "generations": self.generations, "density_factor": self.density_factor,
                "spacing_m": self.spacing_m, "mix": self.mix}  # fmt: skip


@dataclass(frozen=True)
class LotTask:
    """One lot to design (picklable: it crosses to a Dask worker).

    Attributes
    ----------
    lot_id, name
        The lot's OSM reference and name.
    features
        The lot's window of the district's features (:class:`~greenscapes.site.read.FeatureIndex`).
    request, config
        The batch request and the site configuration.
    seed
        The lot's own seed.
    lot_dir
        The lot's output folder.
    key
        The resume key (:func:`~greenscapes.batch.keys.lot_key`).
    """

    lot_id: str
    name: str | None
    features: ReadResult
    request: BatchRequest
    config: SiteConfig
    seed: int
    lot_dir: Path
    key: str


@dataclass
class _Clock:
    """Wall time [s] per stage of one lot, from its start."""

    stages_s: dict[str, float] = field(default_factory=dict)
    start_s: float = field(default_factory=time.perf_counter)

    def total_s(self) -> float:
        """Wall time [s] since the start, to the millisecond."""
        return round(time.perf_counter() - self.start_s, 3)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        yield
        self.stages_s[name] = round(self.stages_s.get(name, 0.0) + time.perf_counter() - t0, 6)


def run_lot(task: LotTask) -> dict[str, Any]:
    """Design one lot (module docstring); returns its record: ``row`` (its summary.csv fields:
    status, reason, plants per class, metrics, wall time ``wall_s``), ``stages_s`` (wall time per
    stage) and ``key`` (None when nothing was recorded, so that a rerun tries again); and, for a
    lot placed now, its :data:`OUTPUTS`: the plants as its ``layout.geojson`` features and its
    inventory table, which the merge takes as they are instead of reading the folder back."""
    from greenscapes.export.outdir import check_output_dir

    clock = _Clock()
    base = {"lot_id": task.lot_id, "name": task.name, "seed": task.seed}
    try:
        check_output_dir(task.lot_dir, LOT_COMMAND, overwrite=True)
        if not task.request.refine:
            row, outputs = _place(task, clock, base)
            return _record(task, row, clock, None) | outputs
        row = base | {"status": DONE, "reason": ""} | _design(task, clock) | {"wall_s": clock.total_s()}
    except GreenscapesError as exc:
        row = base | {"status": FAILED, "reason": " ".join(str(exc).split()), "wall_s": clock.total_s()}
        with staged_output(task.lot_dir, LOT_COMMAND, overwrite=True) as stage:
            write_record(stage, _record(task, row, clock, stage))
        return _record(task, row, clock, None)
    except Exception as exc:
        reason = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        return {"key": None, "row": base | {"status": FAILED, "reason": reason, "wall_s": clock.total_s()},
                "stages_s": clock.stages_s}  # fmt: skip
    write_record(task.lot_dir, _record(task, row, clock, task.lot_dir))
    return _record(task, row, clock, None)


def _record(task: LotTask, row: dict[str, Any], clock: _Clock, folder: Path | None) -> dict[str, Any]:
    """The lot's record: key, row, stage times and, for ``folder``, its files' sizes."""
    record = {"key": task.key, "lot_id": task.lot_id, "row": row, "stages_s": clock.stages_s}
    return record if folder is None else record | {"files": file_sizes(folder)}


def _counts(cls: np.ndarray) -> dict[str, int]:
    return {c: int(np.count_nonzero(cls == i)) for i, c in enumerate(PLANT_CLASSES)}


def _place(task: LotTask, clock: _Clock, base: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Placement only (module docstring): writes the lot's folder, its record last; returns the
    summary row (``base`` and the lot's fields) and the :data:`OUTPUTS`."""
    from greenscapes.export.geojson import layout_features, write_feature_collection
    from greenscapes.export.inventory import INVENTORY_FILE, inventory_csv, inventory_table
    from greenscapes.export.manifest import manifest
    from greenscapes.layout.procedural import place
    from greenscapes.layout.repair import RepairField
    from greenscapes.layout.styles import resolve_style
    from greenscapes.pipeline.binding import BINDING_KEY, site_binding
    from greenscapes.pipeline.scenes import design_violations, repaired_scene
    from greenscapes.pipeline.site import load_site
    from greenscapes.plants.species import load_library
    from greenscapes.scene import StaticScene
    from greenscapes.sim.biomass import biomass_kg
    from greenscapes.viewpoint import Viewpoints

    request = task.request
    with clock.stage("site"):
        loaded = load_site(task.features.path, task.lot_id, task.config, features=task.features)
    site, masks = loaded.site, loaded.masks
    with clock.stage("context"):
        context = loaded.context()
    with clock.stage("placement"):
        style = resolve_style(request.prompt, request.density_factor, request.spacing_m, request.mix).style
        truth, layers = place(context, style, task.seed)
    with clock.stage("repair"):
        none = Viewpoints(np.zeros((0, 2)), np.zeros(0))
        static = StaticScene(site, masks, none, load_library())
        xy, radius = truth.xy_m(masks.grid), truth.radius_m(masks.grid)
        repair_field = RepairField.from_masks(masks)
        scene, fixed = repaired_scene(loaded, static, xy, radius, truth.cls, task.seed, repair_field)
    with clock.stage("validate"):
        design, kept = ~scene.existing, scene.existing
        bad = design_violations(scene, repair_field)
    biomass = float(biomass_kg(scene).sum())
    counts = _counts(scene.cls[design])
    row = base | {"status": DONE, "reason": "", "area_m2": round(site.lot_area_m2, 1), "style": style.name,
                  **counts,
           "plants": int(np.count_nonzero(design)), "standing_trees": int(np.count_nonzero(kept)),
           "infeasible": int(np.count_nonzero(bad != "")), "prior_biomass_kg": round(biomass, 1),
           "prior_biomass_t_per_ha": round(biomass / 1000.0 / (site.lot_area_m2 / 1e4), 4)}  # fmt: skip
    with clock.stage("write"), staged_output(task.lot_dir, LOT_COMMAND, overwrite=True) as stage:
        binding = site_binding(loaded, task.lot_dir)
        features = layout_features(scene)
        write_feature_collection(stage / "layout.geojson", features, {BINDING_KEY: binding})
        (stage / "exports").mkdir()
        inventory = inventory_table(scene)
        (stage / "exports" / INVENTORY_FILE).write_text(inventory_csv(inventory), encoding="utf-8")
        write_json(stage / "metrics.json", {"lot_id": task.lot_id, "name": task.name, "style": style.name,
                                            "layers": [list(x) for x in layers], "plants": counts,
                                            "repair": fixed.summary(),
                                            "biomass_kg": round(biomass, 1)})  # fmt: skip
        record = manifest(
            LOT_COMMAND, {"request": request.to_json(), "site": task.config}, [], seed=task.seed
        )
        record["site"] = binding
        write_json(stage / "manifest.json", record)
        row["wall_s"] = clock.total_s()
        write_record(stage, _record(task, row, clock, stage))
    return row, {"layout": features, "inventory": inventory}


def _design(task: LotTask, clock: _Clock) -> dict[str, Any]:
    """``greenscapes design`` on the lot (module docstring); returns the row's fields."""
    from greenscapes.optimize.objective import preset
    from greenscapes.optimize.refine import RefineConfig
    from greenscapes.pipeline.design import DesignRequest, run_design
    from greenscapes.pipeline.propose import ProposeRequest
    from greenscapes.site.geojson import load_json

    request = task.request
    design = DesignRequest(
        propose=ProposeRequest(prompt=request.prompt, seed=task.seed, density_factor=request.density_factor,
                               spacing_m=request.spacing_m, mix=request.mix),
        objective=preset(request.preset),
        refine=RefineConfig(generations=request.generations, seed=task.seed % (1 << 32)),
        executor="serial",
        drop_absent_terms=True,
    )  # fmt: skip
    with clock.stage("design"):
        record = run_design(task.features.path, task.lot_id, design, task.lot_dir, task.config,
                            overwrite=True,
                            warn=lambda message: None, features=task.features)  # fmt: skip
    layout = load_json(task.lot_dir / "layout.geojson")
    props = [f["properties"] for f in layout["features"]]
    planted = [p["class"] for p in props if p["source"] == "design"]
    counts = {c: planted.count(c) for c in PLANT_CLASSES}
    binding = layout["greenscapes_site"]
    site = load_json(task.lot_dir / "site.json")
    row: dict[str, Any] = {"area_m2": round(float(site["lot_area_m2"]), 1), "style": _style_name(task),
                           **counts, "plants": len(planted), "standing_trees": len(props) - len(planted),
                           "infeasible": 0}  # fmt: skip
    for stage in ("prior", "refined"):
        for name, value in record[stage]["metrics"].items():
            row[f"{stage}_{name}"] = value
        row[f"{stage}_cost"] = record[stage]["cost"]
    prior_cost = record["prior"]["cost"]
    row["cost_ratio"] = record["refined"]["cost"] / prior_cost if prior_cost else None
    row["resolution_m"] = binding["config"]["resolution_m"]
    if record["dropped_terms"]:
        row["reason"] = f"designed without {'; '.join(record['dropped_terms'])}"
    return row


def _style_name(task: LotTask) -> str:
    from greenscapes.layout.styles import resolve_style

    request = task.request
    return resolve_style(request.prompt, request.density_factor, request.spacing_m, request.mix).style.name


def warm_up(request: BatchRequest, config: SiteConfig) -> None:
    """Place the embedded demo site with the batch's request (placement only) and configuration
    into a temporary folder, deleted after, then write there the merged files that a batch's
    workers write (:func:`~greenscapes.batch.runner._merge`: the city map, scene.glb, the
    GeoPackage, the district's rasters and CityJSON) for it: a worker then has imported the
    pipeline and the writers, read the species library, run the style's code paths, loaded its
    compiled kernels (numba's cache), matplotlib's fonts and GDAL's drivers before its first lot,
    so that a lot's wall time is its own, and so is the merge's."""
    import dataclasses
    import tempfile

    from greenscapes.batch.city_map import DEFAULT_MAP_METRIC, city_map_picture
    from greenscapes.batch.city_scene import write_city_scene
    from greenscapes.batch.lots import district_frame
    from greenscapes.batch.merge import district_inventory, write_district_exports
    from greenscapes.export.gpkg import write_inventory_gpkg
    from greenscapes.pipeline.site import DEMO_LOT, DEMO_SITE
    from greenscapes.site.lot import LotSpec
    from greenscapes.site.read import read_site_features

    features = read_site_features(DEMO_SITE, LotSpec.parse(DEMO_LOT), config.margin_m)
    lot = next(f.geometry for f in features.features if f.ref == DEMO_LOT)
    frame = district_frame([lot])
    placement = dataclasses.replace(request, refine=False)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        record = run_lot(LotTask(DEMO_LOT, None, features, placement, config, 0, folder / "lot", ""))
        if record["row"]["status"] != DONE:
            return
        rows = [(record["row"], lot)]
        city_map_picture(rows, record["layout"], frame, DEFAULT_MAP_METRIC, folder / "map.png")
        write_city_scene(record["layout"], [lot], frame, folder / "scene.glb")
        inventory = district_inventory([(DEMO_LOT, record["inventory"])], frame)
        if len(inventory):
            write_inventory_gpkg(inventory, frame.crs, folder / "plants.gpkg")
            paths = (folder / "cdsm.tif", folder / "tdsm.tif", folder / "city.json")
            write_district_exports(inventory, [(DEMO_LOT, None, lot)], frame, paths)
