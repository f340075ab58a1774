"""``greenscapes batch``: every lot of a district designed on Dask, resumable and fault tolerant.

1. Every check first (the dask extra, the file, ``--out``, the preset, the style options, the map
   metric), so a bad input is one line and nothing is written.
2. The file is read once (:func:`~greenscapes.site.read.read_features`) and the lots selected
   (:func:`~greenscapes.batch.lots.select_lots`); each lot's window of features is cut from the
   one read (:class:`~greenscapes.site.read.FeatureIndex`).
3. The cluster: a ``distributed`` LocalCluster of ``workers`` single-threaded processes (default:
   every core), or the running scheduler at ``scheduler`` (its workers must see the file and
   ``--out`` at the same paths). Each worker warms up before the lots start
   (:func:`~greenscapes.batch.task.warm_up`: the batch's placement on the demo site and the merged
   files the workers write, so imports, the species library, the style's code paths, the compiled
   kernels, fonts and GDAL drivers), and the client imports what the merge needs: both are counted
   in the cluster start, which is timed apart from the lots.
4. One task per lot (:func:`~greenscapes.batch.task.run_lot`), seeded from (lot id, seed); a lot
   whose folder holds a finished record of the same key
   (:func:`~greenscapes.batch.keys.finished_record`) is not designed again. A worker that dies
   takes its task with it; the scheduler runs it again on another worker (tasks are idempotent).
   A task that kills its worker every time is failed after distributed's ``allowed-failures``.
   The tasks run largest lot first (a task's priority is its lot's rank by area), so the longest
   lots do not start last and leave one worker finishing alone.
5. The merged outputs (:mod:`~greenscapes.batch.merge`, :mod:`~greenscapes.batch.city_scene`,
   :mod:`~greenscapes.batch.city_map`, and the district exports of
   :mod:`~greenscapes.export.canopy_rasters` and :mod:`~greenscapes.export.cityjson`) are rebuilt
   in lot order from the lots' outputs (as the tasks returned them, or read from the folders of
   lots finished before), each file written whole by one rename; the client and the workers
   write them at the same time (:func:`_merge`), without the cyclic garbage collector
   (:func:`~greenscapes.gc_pause.paused_gc`).

Output folder::

    manifest.json   command, configuration, input file hash, versions, the lot query
    summary.csv     one row per lot: id, name, area, status and reason, plants per class,
                    metrics prior (and refined), wall time
    layout.geojson  every plant of the district, with its lot_id
    scene.glb       the district's plants by instancing (EXT_mesh_gpu_instancing), lots as grass
    city_map.png    lots coloured by --map-metric, plants drawn
    exports/        the district's inventory.csv and plants.gpkg, its CDSM and TDSM (cdsm.tif,
                    tdsm.tif: 1 m pixels in its UTM zone) and its CityJSON (scene.city.json:
                    plants and lots)
    lots/way-ID/    each lot's folder: with refinement the ``greenscapes design`` folder, without
                    it layout.geojson, metrics.json, exports/inventory.csv, manifest.json; and the
                    resume record batch_lot.json
"""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenscapes.batch.keys import finished_record, lot_key, lot_seed
from greenscapes.batch.lots import LotChoice, LotQuery, district_frame, lot_folder_name, select_lots
from greenscapes.batch.task import DONE, FAILED, SKIPPED, BatchRequest, LotTask, run_lot, warm_up
from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError, InputError
from greenscapes.export.outdir import check_output_dir, write_atomic, write_json
from greenscapes.gc_pause import paused_gc
from greenscapes.progress import QUIET, Progress

#: The batch's command in its manifest.
COMMAND = "batch"
#: The lot folders' parent in ``--out``.
LOTS_DIR = "lots"
#: The prefix of a merged file being written, renamed to its name when every one is done.
_STAGING = ".staging."


@dataclass(frozen=True)
class ClusterSpec:
    """Where the lots run: the running scheduler at ``scheduler``, else a LocalCluster of
    ``workers`` processes (None: one per core)."""

    scheduler: str | None = None
    workers: int | None = None


def _check_dask() -> None:
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise ConfigError("greenscapes batch needs the dask extra: pip install 'greenscapes[dask]'")


def _warm_up_client() -> None:
    """Import what the client runs after the lots (the merge's GeoJSON, pandas and CSV writers; the
    workers make the other merged files), counted in the cluster start as the workers' warm-up is."""
    from greenscapes.batch import city_map, city_scene, merge  # noqa: F401
    from greenscapes.export import geojson, gpkg, inventory  # noqa: F401


def _check(path: Path, request: BatchRequest, out_dir: Path, map_metric: str) -> None:
    """Everything that can be checked before the file is read (module docstring, step 1)."""
    from greenscapes.batch.city_map import DEFAULT_MAP_METRIC
    from greenscapes.batch.merge import summary_columns
    from greenscapes.layout.styles import resolve_style
    from greenscapes.optimize.objective import preset

    _check_dask()
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    check_output_dir(out_dir, COMMAND)
    if not request.prompt.strip():
        raise ConfigError("batch: give --prompt, the design strategy of every lot")
    resolve_style(request.prompt, request.density_factor, request.spacing_m, request.mix)
    if request.refine:
        preset(request.preset)
    columns = summary_columns(request.refine)
    if map_metric != DEFAULT_MAP_METRIC and map_metric not in columns[columns.index("plants") : -1]:
        numeric = columns[columns.index("plants") : -1]
        raise ConfigError(f"--map-metric {map_metric!r}: choose {DEFAULT_MAP_METRIC} or a column of "
                          f"summary.csv: {', '.join(numeric)}")  # fmt: skip


@contextmanager
def _client(spec: ClusterSpec, progress: Progress) -> Iterator[Any]:
    """A ``distributed`` client of a new LocalCluster or of the scheduler ``spec`` names."""
    import importlib.util

    from distributed import Client

    from greenscapes.parallel import local_cluster

    _warm_up_client()
    cluster = None
    served = True  # a running scheduler says itself whether it serves one
    try:
        if spec.scheduler is None:
            served = importlib.util.find_spec("bokeh") is not None
            cluster = local_cluster(spec.workers, dashboard_address=":0")
            client = Client(cluster)
        else:
            client = Client(spec.scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise ConfigError(f"--scheduler {spec.scheduler}: cannot reach the Dask scheduler ({exc})") from None
    try:
        link = client.dashboard_link if served else None
        progress.line(
            f"Dask dashboard at {link}" if link else "Dask dashboard not served (pip install bokeh)"
        )
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_batch(
    path: Path,
    query: LotQuery,
    request: BatchRequest,
    out_dir: Path,
    config: SiteConfig,
    cluster: ClusterSpec | None = None,
    map_metric: str = "plants_per_ha",
    progress: Progress = QUIET,
) -> dict[str, Any]:
    """``greenscapes batch`` (module docstring).

    Returns
    -------
    dict
        ``lots`` (selected), ``designed`` (run now), ``resumed`` (finished before), ``done``,
        ``failed``, ``skipped``, ``plants``, ``rows`` (summary.csv's rows) and ``timings_s``
        (``read``, ``prepare`` (the lots' keys, resume checks and windows), ``cluster_start``, ``lots``,
        ``cluster_stop``, ``merge``, ``total`` without the cluster start),
        ``lot_stages_s`` (wall time per stage summed over the lots designed now).

    Raises
    ------
    InputError
        The file is missing or unreadable, or no lot matches.
    ConfigError, OutputError
        A bad option, an unreachable scheduler, an ``--out`` that cannot be written.
    """
    from greenscapes.export.manifest import manifest, sha256_file
    from greenscapes.site.read import FeatureIndex, read_features

    t_start = time.perf_counter()
    _check(path, request, out_dir, map_metric)
    timings: dict[str, float] = {}
    with progress.step("district read") as info:
        read = read_features(path)
        choices = select_lots(read, query)
        index = FeatureIndex(read)
        info["detail"] = f"{len(read.features)} features, {len(choices)} lots"
    timings["read"] = time.perf_counter() - t_start
    t_prepare = time.perf_counter()
    sha = sha256_file(path)
    configuration = {"request": request.to_json(), "site": repr(config)}
    lots_dir = out_dir / LOTS_DIR
    tasks, records, areas = [], {}, {}
    for choice in choices:
        if choice.skipped:
            continue
        key = lot_key(sha, choice.lot_id, configuration)
        folder = lots_dir / lot_folder_name(choice.lot_id)
        done = finished_record(folder, key)
        if done is not None:
            records[choice.lot_id] = done
            continue
        window = index.window(choice.feature.geometry, config.margin_m)
        seed = lot_seed(choice.lot_id, request.seed)
        tasks.append(LotTask(choice.lot_id, choice.name, window, request, config, seed, folder, key))
        areas[choice.lot_id] = choice.area_m2
    t0 = time.perf_counter()
    timings["prepare"] = t0 - t_prepare
    with _client(cluster or ClusterSpec(), progress) as client:
        client.run(warm_up, request, config)
        timings["cluster_start"] = time.perf_counter() - t0
        record = manifest(COMMAND, {"request": request.to_json(), "site": config}, [path], seed=request.seed)
        record["lots"] = {"query": query.describe(), "selected": len(choices)}
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json(out_dir / "manifest.json", record)  # first: the folder is a batch's from now on
        t_lots = time.perf_counter()
        records |= _run_tasks(client, tasks, areas, len(records), progress)
        t_merge = time.perf_counter()
        timings["lots"] = t_merge - t_lots
        _remove_stale_staging(lots_dir)
        rows = _rows(choices, records)
        with progress.step("district outputs merged"), paused_gc():
            plants = _merge(client, out_dir, choices, rows, records, request, map_metric,
                            {"file": str(path.resolve()), "sha256": sha})  # fmt: skip
        t_stop = time.perf_counter()
        timings["merge"] = t_stop - t_merge
    timings["cluster_stop"] = time.perf_counter() - t_stop
    timings["total"] = time.perf_counter() - t_start - timings["cluster_start"]
    counts = {status: sum(r["status"] == status for r in rows) for status in (DONE, FAILED, SKIPPED)}
    stages: dict[str, float] = {}
    for task in tasks:
        for name, seconds in records[task.lot_id].get("stages_s", {}).items():
            stages[name] = stages.get(name, 0.0) + seconds
    resumed = len(choices) - len(tasks) - counts[SKIPPED]
    return {"lots": len(choices), "designed": len(tasks), "resumed": resumed, **counts, "plants": plants,
            "rows": rows, "timings_s": timings, "lot_stages_s": stages}  # fmt: skip


def _run_tasks(
    client: Any, tasks: list[LotTask], areas_m2: dict[str, float], resumed: int, progress: Progress
) -> dict[str, dict[str, Any]]:
    """Run the lots' tasks, the largest lot (``areas_m2``) first; returns lot id → record. A task
    lost with its workers more often than distributed allows is failed with the scheduler's reason
    (and not recorded: a rerun tries it)."""
    from distributed import as_completed

    total = resumed + len(tasks)
    token = uuid.uuid4().hex[:8]
    largest_first = sorted(tasks, key=lambda task: -areas_m2[task.lot_id])
    futures = {client.submit(run_lot, task, key=f"greenscapes-{lot_folder_name(task.lot_id)}-{token}",
                             priority=len(tasks) - rank, pure=False): task
               for rank, task in enumerate(largest_first)}  # fmt: skip
    records: dict[str, dict[str, Any]] = {}
    failed = 0
    with progress.bar("lots", total, resumed) as update:
        for future in as_completed(futures):
            task = futures[future]
            try:
                record = future.result()
            except Exception as exc:
                reason = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
                record = {"key": None, "row": {"lot_id": task.lot_id, "name": task.name, "seed": task.seed,
                                               "status": FAILED, "reason": reason}}  # fmt: skip
            records[task.lot_id] = record
            failed += record["row"]["status"] == FAILED
            finished = resumed + len(records)
            update(finished, f"{failed} failed, {len(tasks) - len(records)} running or queued")
    return records


def _remove_stale_staging(lots_dir: Path) -> None:
    """Remove the staging and old folders that tasks killed with their workers left (hidden
    ``.NAME.staging-*`` / ``.NAME.old-*`` beside the lot folders)."""
    import shutil

    for path in lots_dir.glob(".*"):
        if ".staging-" in path.name or ".old-" in path.name:
            shutil.rmtree(path, ignore_errors=True)


def _rows(choices: list[LotChoice], records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """summary.csv's rows in lot order: a skipped lot's from its choice, the others' records'."""
    rows = []
    for choice in choices:
        if choice.skipped:
            rows.append({"lot_id": choice.lot_id, "name": choice.name, "area_m2": round(choice.area_m2, 1),
                         "status": SKIPPED, "reason": choice.skipped})  # fmt: skip
        else:
            rows.append(records[choice.lot_id]["row"])
    return rows


def _merge(
    client: Any,
    out_dir: Path,
    choices: list[LotChoice],
    rows: list[dict[str, Any]],
    records: dict[str, dict[str, Any]],
    request: BatchRequest,
    map_metric: str,
    source: dict[str, Any],
) -> int:
    """Write the merged outputs (module docstring, step 5) from the lots' ``records`` (with their
    outputs when placed now); returns the number of plants.

    The client writes summary.csv, layout.geojson, the inventory's CSV and scene.glb; the workers
    of ``client`` make the rest at the same time (the city map, held by matplotlib's GIL, took half
    the merge's time in one process): the city map, the GeoPackage and the district's rasters and
    CityJSON (:func:`~greenscapes.batch.merge.write_district_exports`). scene.glb and the workers'
    files go to staging files, renamed when all are done.
    """
    from greenscapes.batch.city_map import city_map_picture
    from greenscapes.batch.city_scene import write_city_scene
    from greenscapes.batch.merge import (
        district_inventory,
        lot_outputs,
        merged_features,
        rows_csv,
        summary_columns,
        write_district_exports,
    )
    from greenscapes.batch.task import OUTPUTS
    from greenscapes.export.canopy_rasters import CDSM_FILE, TDSM_FILE
    from greenscapes.export.cityjson import CITYJSON_FILE
    from greenscapes.export.geojson import feature_collection_text
    from greenscapes.export.gpkg import GPKG_FILE, write_inventory_gpkg
    from greenscapes.export.inventory import INVENTORY_FILE, inventory_csv

    done = [(c, r) for c, r in zip(choices, rows, strict=True) if r["status"] == DONE]
    outputs = []
    for choice, _ in done:
        record = records[choice.lot_id]
        folder = out_dir / LOTS_DIR / lot_folder_name(choice.lot_id)
        outputs.append((choice.lot_id, record if all(k in record for k in OUTPUTS) else lot_outputs(folder)))
    frame = district_frame([c.feature.geometry for c in choices])
    exports = out_dir / "exports"
    for stale in [*out_dir.glob(f"{_STAGING}*"), *exports.glob(f"{_STAGING}*")]:
        stale.unlink()
    staged: list[tuple[Path, Path]] = []

    def staging(path: Path) -> Path:
        staged.append((path.with_name(_STAGING + path.name), path))
        return staged[-1][0]

    write_atomic(out_dir / "summary.csv", rows_csv(rows, summary_columns(request.refine)))
    members = source | {"crs": frame.crs, "lots": [lot_id for lot_id, _ in outputs]}
    plants = merged_features([(lot_id, out["layout"]) for lot_id, out in outputs])
    lots = [(r, c.feature.geometry) for c, r in zip(choices, rows, strict=True)]
    picture = staging(out_dir / "city_map.png")
    futures = [client.submit(city_map_picture, lots, plants, frame, map_metric, picture, pure=False)]
    write_atomic(out_dir / "layout.geojson", feature_collection_text(plants, {"greenscapes_batch": members}))
    inventory = district_inventory([(lot_id, out["inventory"]) for lot_id, out in outputs], frame)
    if len(inventory):  # a district without plants has no rasters, CityJSON or GeoPackage
        exports.mkdir(parents=True, exist_ok=True)
        shapes = [(c.lot_id, c.name, c.feature.geometry) for c, _ in done]
        paths = tuple(staging(exports / name) for name in (CDSM_FILE, TDSM_FILE, CITYJSON_FILE))
        futures.append(client.submit(write_district_exports, inventory, shapes, frame, paths, pure=False))
        futures.append(client.submit(write_inventory_gpkg, inventory, frame.crs, staging(exports / GPKG_FILE),
                                     pure=False))  # fmt: skip
    write_atomic(exports / INVENTORY_FILE, inventory_csv(inventory))
    write_city_scene(plants, [c.feature.geometry for c, _ in done], frame, staging(out_dir / "scene.glb"))
    client.gather(futures)
    for staging_path, path in staged:
        os.replace(staging_path, path)
    return len(plants)
