"""Command-line interface: argument parsing only; the work is in :mod:`greenscapes.pipeline`.

Every :class:`~greenscapes.errors.GreenscapesError` (and every usage error) becomes one line on
stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

# One BLAS thread unless the user says otherwise, set before NumPy loads: the results are then the
# same on every machine and worker count (OpenBLAS's threaded reductions change the last digits of
# the acoustic solve), and threaded OpenBLAS stalls when other processes hold the cores (one dot
# product over the demo's 118k voxels: 8 ms with default threads, 31 µs with one, measured under
# load). The hot loops are single-threaded numba kernels, so nothing is lost.
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from greenscapes import __version__  # noqa: E402
from greenscapes.config import EXISTING_TREE_MODES, SiteConfig  # noqa: E402
from greenscapes.errors import ConfigError, GreenscapesError  # noqa: E402

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit 2."""

    def error(self, message: str) -> NoReturn:
        where = self.prog.removeprefix("greenscapes").strip()
        raise ConfigError(f"{where + ': ' if where else ''}{message} (see --help)")


def _positive(name: str, what: str = "number of metres"):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a positive {what}, got {text!r}")
        return value

    return parse


def _count(name: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a whole number, got {text!r}") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be at least 1, got {text!r}")
        return value

    return parse


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be >= 0, got {text!r}")
    return value


def _factor(name: str):
    return _positive(name, "factor")


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--margin must be a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"--margin must be >= 0 m, got {text!r}")
    return value


def _add_proposal_arguments(parser: argparse.ArgumentParser, prior_help: str | None = None) -> None:
    """The arguments ``propose`` and ``design`` share: the site, the proposal, the VLM backend."""
    parser.add_argument("file", nargs="?", type=Path, help="OSM or GeoJSON site file; default: the demo site")
    parser.add_argument("--lot", help="as for 'greenscapes site'")
    parser.add_argument("--prompt", default="", help="the design strategy, e.g. 'formal, with allées'")
    parser.add_argument(
        "--sketch",
        type=Path,
        help="your own drawing in the palette on site.png (PNG), instead of the style engine",
    )
    parser.add_argument(
        "--boxes",
        type=Path,
        help="instances as VLM boxes (JSON list of box_2d + label), instead of extraction",
    )
    parser.add_argument(
        "--prior",
        help=prior_help
        or "start from what grows: 'existing' (the site's mapped trees) or a tree inventory (GeoJSON / CSV)",
    )
    parser.add_argument("--seed", type=_seed, default=0, help="random seed, >= 0 (default: %(default)s)")
    parser.add_argument(
        "--density", type=_factor("--density"), help="density factor over the style's own (e.g. 1.5)"
    )
    parser.add_argument(
        "--spacing", type=_positive("--spacing"), help="in-row spacing of tree rows and grids [m]"
    )
    parser.add_argument("--mix", help="class mix, e.g. large_tree=0.5,small_tree=0.3,shrub=0.2")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--resolution", type=_positive("--resolution"), help="metres per pixel")
    parser.add_argument(
        "--margin", type=_non_negative, default=SiteConfig().margin_m, help="context kept around the lot [m]"
    )
    vlm = parser.add_argument_group("VLM backends (pip install 'greenscapes[vlm]'; see the README)")
    vlm.add_argument("--backend", choices=("offline", "gemini", "openai"), default="offline",
                     help="who paints the proposal (default: %(default)s)")  # fmt: skip
    vlm.add_argument("--image-model", help="image-editing model (gemini default: gemini-2.5-flash-image)")
    vlm.add_argument("--annotation-model", help="model of the box / dot / viewpoint passes")
    vlm.add_argument("--base-url", help="endpoint, e.g. http://localhost:11434/v1 for a local server")
    vlm.add_argument(
        "--openai-image-edit",
        action="store_true",
        default=None,
        help="the OpenAI-compatible endpoint implements /images/edits: let it paint",
    )
    vlm.add_argument("--vlm-timeout", type=_positive("--vlm-timeout"), help="per-request timeout [s] (60)")
    vlm.add_argument("--vlm-attempts", type=_count("--vlm-attempts"), help="attempts per pass (3)")
    vlm.add_argument(
        "--vlm-config", type=Path, help="VLM config file (default: ~/.config/greenscapes/vlm.toml)"
    )


def _propose_request(args: argparse.Namespace) -> Any:
    """The ProposeRequest of ``propose`` or ``design`` arguments."""
    from greenscapes import pipeline
    from greenscapes.layout.styles import parse_mix
    from greenscapes.layout.vlm_config import VlmSettings

    if not (args.prompt or args.sketch or args.boxes or args.prior):
        raise ConfigError(f"{args.command}: give --prompt, --sketch, --boxes or --prior")
    vlm = VlmSettings(
        backend=args.backend,
        image_model=args.image_model,
        annotation_model=args.annotation_model,
        base_url=args.base_url,
        image_edit=args.openai_image_edit,
        timeout_s=args.vlm_timeout,
        attempts=args.vlm_attempts,
        config_file=args.vlm_config,
    )
    return pipeline.ProposeRequest(
        prompt=args.prompt,
        seed=args.seed,
        sketch=args.sketch,
        boxes=args.boxes,
        prior=args.prior,
        density_factor=args.density,
        spacing_m=args.spacing,
        mix=parse_mix(args.mix) if args.mix else None,
        proposals=getattr(args, "proposals", 1),
        vlm=vlm,
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``greenscapes`` argument parser with all subcommands."""
    parser = _Parser(prog="greenscapes", description="Vegetation design for urban lots from OpenStreetMap.")
    parser.add_argument("--version", action="version", version=f"greenscapes {__version__}")
    common = _Parser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    writes = _Parser(add_help=False)
    writes.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a non-empty --out folder (a previous run of the same command is replaced anyway)",
    )
    existing = _Parser(add_help=False)
    existing.add_argument(
        "--existing",
        choices=EXISTING_TREE_MODES,
        default="keep",
        help="the lot's mapped trees and tree rows: keep them standing (drawn, scored, never planted "
        "over), remove them, or ignore the mapping (default: %(default)s)",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    site = sub.add_parser(
        "site",
        parents=[common, writes, existing],
        help="read a site and write its masks and conditioning image",
    )
    site.add_argument(
        "file", nargs="?", type=Path, help="OSM XML (.osm/.bz2/.gz), PBF or GeoJSON; default: the demo site"
    )
    site.add_argument(
        "--lot",
        help="way/ID, relation/ID, key=value (e.g. 'name=Vanha kirkkopuisto') or a GeoJSON polygon "
        "file; default: the largest leisure=park",
    )
    site.add_argument("--out", type=Path, required=True, help="output folder")
    site.add_argument(
        "--resolution",
        type=_positive("--resolution"),
        help="metres per pixel (default: lot + margin fits in 1024 px)",
    )
    site.add_argument(
        "--margin",
        type=_non_negative,
        default=SiteConfig().margin_m,
        help="context kept around the lot [m] (default: %(default)s)",
    )
    propose = sub.add_parser(
        "propose",
        parents=[common, writes, existing],
        help="propose a layout for a prompt and extract its instances",
    )
    _add_proposal_arguments(propose)
    propose.add_argument(
        "--proposals",
        type=_count("--proposals"),
        default=1,
        help="style proposals kept side by side, seeds seed … seed+K−1 (default: %(default)s)",
    )
    design = sub.add_parser(
        "design",
        parents=[common, writes, existing],
        help="the main job: propose, repair, score and refine a layout with CMA-ES toward an objective",
    )
    _add_proposal_arguments(design, prior_help="'existing' (refine the mapped trees), 'random' (the "
                            "style's plants placed at random: the paper's random initialisation) or a "
                            "tree inventory (GeoJSON / CSV)")  # fmt: skip
    goal = design.add_mutually_exclusive_group()
    goal.add_argument(
        "--preset", default="targets", help="objective preset (greenscapes presets; default: %(default)s)"
    )
    goal.add_argument("--objective", type=Path, help="objective TOML file (see the presets for the form)")
    design.add_argument("--generations", type=_count("--generations"), default=100,
                        help="CMA-ES generations G (default: %(default)s)")  # fmt: skip
    design.add_argument("--sigma0", type=_factor("--sigma0"), default=0.5, help="initial step (default: 0.5)")
    design.add_argument("--executor", choices=("serial", "processes", "dask"), default="processes",
                        help="where candidates are scored (default: %(default)s, every core)")  # fmt: skip
    design.add_argument("--workers", type=_count("--workers"), help="worker processes (default: every core)")
    design.add_argument("--scheduler", help="address of a running Dask scheduler (with --executor dask)")
    design.add_argument("--resume", type=Path, help="continue the killed run whose --out this is")
    _add_batch_parser(sub, common, existing)
    evaluate = sub.add_parser(
        "evaluate",
        parents=[common, writes],
        help="score a layout: views, sky view factor, skyline, shade, acoustics, biomass",
    )
    evaluate.add_argument("layout", type=Path, help="layout.geojson from 'greenscapes propose'")
    evaluate.add_argument(
        "--site",
        type=Path,
        help="the site's OSM or GeoJSON file: needed when the layout records none; else checked "
        "against the recorded one",
    )
    evaluate.add_argument("--lot", help="as for 'greenscapes site' (checked against the layout's)")
    evaluate.add_argument("--out", type=Path, required=True, help="output folder")
    evaluate.add_argument(
        "--margin", type=_non_negative, help="context kept [m] (default: the layout's, else 50)"
    )
    evaluate.add_argument(
        "--skyline-target",
        type=Path,
        help="target skyline: heights [px] across the view, a text or JSON list",
    )
    evaluate.add_argument(
        "--source", help="noise source 'x,y' in the site's local metres (default: main road)"
    )
    evaluate.add_argument("--date", help="sun path date YYYY-MM-DD (default: the summer solstice)")
    export = sub.add_parser(
        "export",
        parents=[common, writes],
        help="a design run's layout for other tools: UMEP CDSM/TDSM, tree inventory, GeoPackage, CityJSON",
    )
    export.add_argument("run_dir", type=Path, help="the output folder of 'greenscapes design'")
    export.add_argument(
        "--format",
        choices=("cdsm", "inventory", "cityjson", "gpkg", "all"),
        default="all",
        help="what to write (default: %(default)s)",
    )
    export.add_argument("--out", type=Path, required=True, help="output folder")
    report = sub.add_parser(
        "report",
        parents=[common],
        help="rebuild a design run's report.html: one offline page with the plans, metrics, figures, 3D view",
    )
    report.add_argument("run_dir", type=Path, help="the output folder of 'greenscapes design'")
    report.add_argument("--out", type=Path, help="the page's file (default: RUN_DIR/report.html)")
    report.add_argument(
        "--overwrite", action="store_true", help="replace an --out file that is not a greenscapes report"
    )

    sub.add_parser("styles", parents=[common], help="list the style templates")
    sub.add_parser("presets", parents=[common], help="list the objective presets of 'design'")

    species = sub.add_parser("species", parents=[common], help="list the species library (or show one)")
    species.add_argument("--json", action="store_true", help="print the library as JSON")
    species_sub = species.add_subparsers(dest="species_command", parser_class=_Parser)
    show = species_sub.add_parser(
        "show", parents=[common, writes], help="write one species' mesh, picture, descriptors"
    )
    show.add_argument("name", help="scientific or common name, e.g. 'Tilia cordata'")
    show.add_argument("--out", type=Path, required=True, help="output folder")
    show.add_argument("--seed", type=_seed, default=0, help="mesh seed (default: %(default)s)")
    return parser


def _add_batch_parser(sub: Any, common: argparse.ArgumentParser, existing: argparse.ArgumentParser) -> None:
    """``greenscapes batch``: every lot of a district."""
    from greenscapes.batch.lots import DEFAULT_LOT_TAGS, DEFAULT_MIN_AREA_M2
    from greenscapes.batch.task import BATCH_RESOLUTION_M, PLACEMENT_MARGIN_M

    batch = sub.add_parser(
        "batch",
        parents=[common, existing],
        help="design every lot of a district (parks, gardens, grass) on Dask; resumable",
    )
    batch.add_argument("file", type=Path, help="the district's OSM file (PBF, XML) or GeoJSON, read once")
    batch.add_argument("--lots", default=DEFAULT_LOT_TAGS,
                       help="tags of the lots, key=value,… (default: %(default)s)")  # fmt: skip
    batch.add_argument("--bbox", help="W,S,E,N [°]: only lots whose inside point lies in it")
    batch.add_argument("--min-area", type=float, default=DEFAULT_MIN_AREA_M2,
                       help="smallest lot [m²] (default: %(default)s)")  # fmt: skip
    batch.add_argument("--prompt", default="", help="the design strategy of every lot")
    batch.add_argument(
        "--seed", type=_seed, default=0, help="batch seed; each lot's comes from it and its id"
    )
    batch.add_argument("--density", type=_factor("--density"), help="density factor over the style's own")
    batch.add_argument(
        "--spacing", type=_positive("--spacing"), help="in-row spacing of tree rows and grids [m]"
    )
    batch.add_argument("--mix", help="class mix, e.g. large_tree=0.5,small_tree=0.3,shrub=0.2")
    batch.add_argument(
        "--preset", default="targets", help="objective preset of the refinement (default: %(default)s)"
    )
    batch.add_argument("--refine", action=argparse.BooleanOptionalAction, default=True,
                       help="score and refine every lot (design), or --no-refine: place and repair "
                       "only")  # fmt: skip
    batch.add_argument("--generations", type=_count("--generations"), default=100,
                       help="CMA-ES generations G per lot (default: %(default)s)")  # fmt: skip
    where = batch.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", help="address of a running Dask scheduler (workers must see FILE and --out)"
    )
    where.add_argument(
        "--workers", type=_count("--workers"), help="LocalCluster worker processes (default: every core)"
    )
    batch.add_argument("--resolution", type=_positive("--resolution"), default=BATCH_RESOLUTION_M,
                       help="metres per pixel of every lot (default: %(default)s)")  # fmt: skip
    batch.add_argument("--margin", type=_non_negative,
                       help=f"context kept around each lot [m] (default: {SiteConfig().margin_m:g} with "
                       f"refinement, {PLACEMENT_MARGIN_M:g} without)")  # fmt: skip
    batch.add_argument("--map-metric", default="plants_per_ha",
                       help="what colours the lots of city_map.png: plants_per_ha or a summary.csv "
                       "column")  # fmt: skip
    batch.add_argument("--out", type=Path, required=True, help="output folder (a rerun into it resumes)")


def _batch(args: argparse.Namespace, progress: Any) -> int:
    from greenscapes.batch.lots import LotQuery
    from greenscapes.batch.runner import ClusterSpec, run_batch
    from greenscapes.batch.task import PLACEMENT_MARGIN_M, BatchRequest
    from greenscapes.layout.styles import parse_mix

    query = LotQuery.parse(args.lots, args.bbox, args.min_area)
    request = BatchRequest(prompt=args.prompt, seed=args.seed, refine=args.refine, preset=args.preset,
                           generations=args.generations, density_factor=args.density, spacing_m=args.spacing,
                           mix=parse_mix(args.mix) if args.mix else None)  # fmt: skip
    margin_m = (
        args.margin
        if args.margin is not None
        else SiteConfig().margin_m
        if args.refine
        else PLACEMENT_MARGIN_M
    )
    config = SiteConfig(margin_m=margin_m, resolution_m=args.resolution, existing_trees=args.existing)
    result = run_batch(args.file, query, request, args.out, config, ClusterSpec(args.scheduler, args.workers),
                       args.map_metric, progress)  # fmt: skip
    if not args.quiet:
        t = result["timings_s"]
        print(f"{result['lots']} lots: {result['done']} done ({result['resumed']} from a previous run), "
              f"{result['failed']} failed, {result['skipped']} skipped; {result['plants']:,} plants in "
              f"{t['total']:.1f} s (cluster start {t['cluster_start']:.1f} s apart)")  # fmt: skip
        print(f"wrote {args.out}")
    return 0


def _print_species(as_json: bool) -> None:
    import json

    from rich.console import Console
    from rich.table import Table

    from greenscapes.plants.species import load_library

    lib = load_library()
    if as_json:
        print(json.dumps([s.to_json() for s in lib.species], indent=2, ensure_ascii=False))
        return
    table = Table(title=f"{len(lib)} species; z = [a, b, c, k_shade, k_bio, k_ac]")
    for col in ("name", "class", "shape", "a m", "b m", "c m", "k_shade", "k_bio kg/m³", "k_ac", "π"):
        table.add_column(col, justify="left" if col in ("name", "class", "shape") else "right")
    for s in lib.species:
        z = s.z_mean
        table.add_row(s.name, s.cls, s.crown_shape, *(f"{v:.2f}" for v in z), f"{s.prior_weight:.3f}")
    Console(width=140).print(table)


def _point(option: str, text: str | None) -> tuple[float, float] | None:
    """'x,y' → (x, y) [m]; a malformed value is a ConfigError naming the option."""
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"{option}: expected 'x,y' in metres, got {text!r}") from None
    return x, y


def _print_metrics(metrics: dict[str, Any]) -> None:
    """The metrics tables of ``evaluate``; an absent metric (None) prints as "—"."""
    from rich.console import Console
    from rich.table import Table

    def num(value: float | None, spec: str) -> str:
        return "—" if value is None else format(value, spec)

    keys = ("svf", "skyline_flatness", "skyline_periodicity", "skyline_fit")
    table = Table(title=f"views of {metrics['instances']} instances")
    table.add_column("viewpoint")
    for key in keys:
        table.add_column(key, justify="right")
    for v in metrics["viewpoints"]:
        table.add_row(str(v["index"]), *(num(v.get(k), ".3f") for k in keys))
    table.add_row("mean", *(num(metrics.get(k), ".3f") for k in keys), style="bold")
    console = Console()
    console.print(table)
    scene = Table(title="scene", show_header=False)
    scene.add_row("path shade (mean over the sun hours)", num(metrics.get("path_shade"), ".3f"))
    scene.add_row("shaded fraction of the paths", num(metrics.get("shaded_fraction"), ".3f"))
    scene.add_row("acoustic excess attenuation (mean over the receivers), dB",
                  num(metrics.get("acoustic_db_mean"), ".2f"))  # fmt: skip
    scene.add_row("acoustic excess attenuation (energy mean), dB", num(metrics.get("acoustic_db"), ".2f"))
    receivers = " ".join(num(r["attenuation_db"], ".1f") for r in metrics["receivers"])
    scene.add_row("receivers, dB", receivers or "—")
    scene.add_row("biomass, kg", num(metrics.get("biomass_kg"), ",.0f"))
    scene.add_row("biomass per hectare of lot, t/ha", num(metrics.get("biomass_t_per_ha"), ".1f"))
    console.print(scene)


def _print_proposal(record: dict[str, Any], prefix: str) -> None:
    """One line: the style (or source), the backend, counts per class and the style descriptors."""
    style = record["style"]["name"] if record["style"] else record["source"]
    note = "" if not record["style"] or record["style"]["matched_prompt"] else " (no style named; default)"
    proposer = record.get("proposer")
    by = f" [{proposer['backend']}]" if proposer and proposer["backend"] != "offline" else ""
    counts = ", ".join(f"{k} {v}" for k, v in record["counts"].items())
    d = record["style_descriptors"]
    print(
        f"{prefix}style {style}{note}{by}: {counts}; orientation entropy {d['orientation_entropy']:.2f}, "
        f"linearity {d['linearity_pct']:.1f} %"
    )


def _format(value: object) -> str:
    return f"{value:,}" if isinstance(value, (int, float)) else str(value or "—")


def _print_site_summary(summary: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title="site", show_header=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    for key in (
        "lot_id",
        "lot_name",
        "crs",
        "lot_area_m2",
        "editable_area_m2",
        "planting_area_m2",
        "resolution_m",
        "width_px",
        "height_px",
    ):
        table.add_row(key, _format(summary[key]))
    for cls, n in summary["counts"].items():
        table.add_row(f"count {cls}", str(n))
    for reason, n in summary["warnings"].items():
        table.add_row("skipped/repaired", f"{n} × {reason}")
    Console().print(table)


def _run(args: argparse.Namespace) -> int:
    from greenscapes import pipeline
    from greenscapes.progress import Progress

    progress = Progress(enabled=not args.quiet)
    if args.command == "site":
        config = SiteConfig(margin_m=args.margin, resolution_m=args.resolution, existing_trees=args.existing)
        summary = pipeline.run_site(args.file, args.lot, args.out, config, args.overwrite, progress)
        if not args.quiet:
            _print_site_summary(summary)
            print(f"wrote {args.out}")
        return 0
    if args.command == "propose":
        request = _propose_request(args)
        config = SiteConfig(margin_m=args.margin, resolution_m=args.resolution, existing_trees=args.existing)
        records = pipeline.run_propose(
            args.file, args.lot, request, args.out, config, overwrite=args.overwrite, progress=progress
        )
        if not args.quiet:
            for i, record in enumerate(records, start=1):
                _print_proposal(record, f"proposal {i}: " if len(records) > 1 else "")
            print(f"wrote {args.out}")
        return 0
    if args.command == "design":
        return _design(args, progress)
    if args.command == "batch":
        return _batch(args, progress)
    if args.command == "presets":
        from greenscapes.optimize.objective import presets

        for objective in presets().values():
            print(f"{objective.name:14s} {objective.summary}")
        return 0
    if args.command == "evaluate":
        evaluation = pipeline.EvaluateRequest(
            args.layout,
            site=args.site,
            lot=args.lot,
            margin_m=args.margin,
            skyline_target=args.skyline_target,
            source_m=_point("--source", args.source),
            date=args.date,
        )
        metrics = pipeline.run_evaluate(evaluation, args.out, args.overwrite, progress)
        if not args.quiet:
            _print_metrics(metrics)
            print(f"wrote {args.out}")
        return 0
    if args.command == "export":
        from greenscapes.pipeline.export import EXPORT_FORMATS, run_export

        formats = EXPORT_FORMATS if args.format == "all" else (args.format,)
        written = run_export(args.run_dir, formats, args.out, args.overwrite, progress)
        if not args.quiet:
            print(f"wrote {args.out}: {', '.join(written)}")
        return 0
    if args.command == "report":
        from greenscapes.pipeline.report import run_report

        path = run_report(args.run_dir, args.out, args.overwrite, progress)
        if not args.quiet:
            print(f"wrote {path}")
        return 0
    if args.command == "styles":
        from greenscapes.layout.styles import load_styles

        for style in load_styles().values():
            print(f"{style.name:16s} {style.summary}")
        return 0
    if args.command == "species":
        if args.species_command == "show":
            record = pipeline.run_species_show(args.name, args.out, seed=args.seed, overwrite=args.overwrite)
            if not args.quiet:
                keys = ("species", "triangles", "s_rand", "d_n", "hit_fraction")
                print(
                    ", ".join(
                        f"{k}={record[k]:.3f}" if isinstance(record[k], float) else f"{k}={record[k]}"
                        for k in keys
                    )
                )
                print(f"wrote {args.out}")
        else:
            _print_species(args.json)
        return 0
    raise AssertionError(f"unhandled command {args.command}")  # pragma: no cover


def _design(args: argparse.Namespace, progress: Any) -> int:
    from greenscapes.optimize.objective import load_objective, preset
    from greenscapes.optimize.refine import RefineConfig
    from greenscapes.pipeline.design import DesignRequest, run_design

    if args.scheduler and args.executor != "dask":
        raise ConfigError("--scheduler needs --executor dask")
    objective = load_objective(args.objective) if args.objective else preset(args.preset)
    request = DesignRequest(
        propose=_propose_request(args),
        objective=objective,
        refine=RefineConfig(generations=args.generations, sigma0=args.sigma0, seed=args.seed),
        executor=args.executor,
        workers=args.workers,
        scheduler=args.scheduler,
    )
    config = SiteConfig(margin_m=args.margin, resolution_m=args.resolution, existing_trees=args.existing)
    record = run_design(args.file, args.lot, request, args.out, config, args.overwrite, args.resume, progress)
    if not args.quiet:
        _print_design(record)
        print(f"wrote {args.out}")
    return 0


def _print_design(record: dict[str, Any]) -> None:
    """The prior vs refined table: every term's metric, the cost."""
    from rich.console import Console
    from rich.table import Table

    objective = record["objective"]
    table = Table(title=f"objective {objective['name']}: prior vs refined")
    for col in ("term", "metric", "mode", "target", "prior", "refined"):
        table.add_column(col, justify="left" if col in ("term", "metric", "mode") else "right")
    for name, term in objective["terms"].items():
        metric = term["metric"]
        values = [record[k]["metrics"].get(metric) for k in ("prior", "refined")]
        target = "—" if term["target"] is None else f"{term['target']:g}"
        table.add_row(name, metric, term["mode"], target, *(_format_metric(v) for v in values))
    table.add_row("cost", "", "", "", f"{record['prior']['cost']:.4g}", f"{record['refined']['cost']:.4g}",
                  style="bold")  # fmt: skip
    Console().print(table)


def _format_metric(value: float | None) -> str:
    return "—" if value is None else f"{value:,.3f}" if abs(value) < 100 else f"{value:,.0f}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``greenscapes`` console script; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        return _run(args)
    except GreenscapesError as exc:
        print(f"greenscapes: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("greenscapes: interrupted", file=sys.stderr)
        return 130
