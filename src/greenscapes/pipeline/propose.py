"""``greenscapes propose``: proposals for a prompt, their instances, repaired into feasible scenes."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError, InputError
from greenscapes.export.geojson import write_feature_collection
from greenscapes.export.manifest import manifest
from greenscapes.export.outdir import check_output_dir, staged_output, write_json
from greenscapes.export.rasters import write_png
from greenscapes.layout.context import main_axis
from greenscapes.layout.instances import Instances
from greenscapes.layout.vlm_config import VlmSettings
from greenscapes.pipeline.binding import BINDING_KEY, site_binding
from greenscapes.pipeline.site import LoadedSite, load_site, write_site
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.progress import QUIET, Progress
from greenscapes.site.raster import Masks, conditioning_image

if TYPE_CHECKING:
    from greenscapes.layout.context import SiteContext
    from greenscapes.layout.repair import RepairField
    from greenscapes.layout.styles import Resolution as StyleResolution
    from greenscapes.layout.vlm_config import Backend
    from greenscapes.scene import Scene
    from greenscapes.site.features import ReadResult
    from greenscapes.viewpoint import Viewpoints


@dataclass(frozen=True)
class ProposeRequest:
    """What ``greenscapes propose`` asks for.

    ``proposals`` is K, the number of style proposals kept side by side (seeds seed … seed + K − 1);
    ``vlm`` names the proposer backend (offline by default) and its settings.
    """

    prompt: str
    seed: int = 0
    sketch: Path | None = None
    boxes: Path | None = None
    prior: str | None = None
    density_factor: float | None = None
    spacing_m: float | None = None
    mix: dict[str, float] | None = None
    proposals: int = 1
    vlm: VlmSettings = field(default_factory=VlmSettings)

    @property
    def styled(self) -> bool:
        """Whether the proposal comes from a style (not from a sketch, boxes or the standing trees;
        ``prior="random"`` takes the style's class counts and sizes, placed at random)."""
        return self.sketch is None and self.boxes is None and self.prior in (None, RANDOM_PRIOR)


#: ``--prior random``: the style's plants placed uniformly on the planting mask (the method paper's
#: random initialisation), then repaired.
RANDOM_PRIOR = "random"


def _read_sketch(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """A user's drawing in the palette on site.png, as (rows, cols, 3) uint8, the size of the site raster."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            rgb = np.asarray(img.convert("RGB"))
    except (OSError, UnidentifiedImageError) as exc:
        raise InputError(f"{path}: cannot read the sketch as an image ({exc})") from None
    if rgb.shape[:2] != shape:
        raise InputError(
            f"{path}: the sketch is {rgb.shape[1]}×{rgb.shape[0]} px but the site raster is "
            f"{shape[1]}×{shape[0]} px; draw on site.png from 'greenscapes site'"
        )
    return rgb


@dataclass(frozen=True)
class _Proposed:
    """New plants of a proposal (pixel space), the picture they come from, where they come from,
    and its own viewpoints (None: the path network's). The standing trees are the site's."""

    image: np.ndarray
    instances: Instances
    source: str
    record: dict[str, Any]
    viewpoints: Viewpoints | None = None


def _on_grass(instances: Instances, masks: Masks) -> tuple[Instances, int]:
    """The instances whose centre lies on editable grass, and how many were dropped."""
    on_grass = masks.grid.lookup_px(masks.editable, instances.uv_px, False)
    return instances.subset(on_grass), int(np.count_nonzero(~on_grass))


def _styled_proposals(
    request: ProposeRequest,
    resolution: StyleResolution,
    loaded: LoadedSite,
    base: np.ndarray,
    backend: Backend | None,
    warn: Callable[[str], None],
) -> list[_Proposed]:
    """K proposals of the prompt's resolved style from the offline engine or a VLM backend."""
    from greenscapes.layout.procedural import paint
    from greenscapes.layout.vlm import ProposalInputs, make_proposer, propose_many

    masks = loaded.masks
    style = resolution.style
    inputs = ProposalInputs(masks, base, loaded.context(), style)
    out = []
    for candidate in propose_many(make_proposer(backend, warn), inputs, request.seed, request.proposals):
        instances, dropped = _on_grass(candidate.instances, masks)
        image = candidate.image
        if request.prior == RANDOM_PRIOR:
            instances = _placed_at_random(instances, inputs.context, int(candidate.record["seed"]))
            image = paint(base, masks.editable, instances)
        used = candidate.record["backend"]
        record = {
            "seed": candidate.record["seed"],
            "style": style.to_json() | {"matched_prompt": resolution.matched},
            "layer_counts": None
            if candidate.layer_counts is None
            else [list(c) for c in candidate.layer_counts],
            "proposer": candidate.record,
            "dropped_off_grass": dropped,
        }
        source = f"style:{style.name}" if used == "offline" else f"{used}:style:{style.name}"
        source += ":random" if request.prior == RANDOM_PRIOR else ""
        out.append(_Proposed(image, instances, source, record, candidate.viewpoints))
    return out


def _placed_at_random(instances: Instances, ctx: SiteContext, seed: int) -> Instances:
    """The same classes and sizes at points drawn uniformly over the planting mask."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x52_41_4E_44]))  # "RAND"
    xy = ctx.sample_planting(rng, len(instances))
    return Instances(instances.cls, ctx.grid.world_to_pixel(xy), instances.radius_px)


def _given_instances(request: ProposeRequest, loaded: LoadedSite, base: np.ndarray) -> _Proposed:
    """The plants a request gives itself: a sketch's or VLM boxes' instances (on the grass), or
    none beside the standing trees (``--prior``: mapped, or an inventory's)."""
    from greenscapes.layout.extract import extract_instances, instances_from_boxes
    from greenscapes.layout.procedural import paint
    from greenscapes.site.geojson import load_json

    masks = loaded.masks
    if request.prior is not None:
        none = Instances(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
        return _Proposed(base, none, loaded.existing.source, {"seed": request.seed, "style": None})
    image = base if request.sketch is None else _read_sketch(request.sketch, masks.grid.shape)
    named = request.sketch or request.boxes
    assert named is not None
    source = f"{'sketch' if request.sketch else 'boxes'}:{named.name}"
    if request.boxes is not None:
        instances = instances_from_boxes(load_json(request.boxes), masks.grid.shape, source)
        image = paint(image, masks.editable, instances)
    else:
        instances = extract_instances(image, unknown=~masks.editable)
    kept, dropped = _on_grass(instances, masks)
    return _Proposed(image, kept, source, {"seed": request.seed, "style": None, "dropped_off_grass": dropped})


def _warn_stderr(message: str) -> None:
    """One warning line on stderr."""
    print(f"greenscapes: warning: {' '.join(message.split())}", file=sys.stderr)


@dataclass(frozen=True)
class _Built:
    """A proposal made feasible and built: what its output folder needs."""

    proposed: _Proposed
    viewpoints: Viewpoints
    scene: Scene
    record: dict[str, Any]
    repair_record: dict[str, Any]
    instances_geojson: list[dict[str, Any]]


def _build(
    proposed: _Proposed,
    loaded: LoadedSite,
    request: ProposeRequest,
    viewpoints: Viewpoints,
    field: RepairField,
) -> _Built:
    """Repair a proposal's new plants with the site's repair ``field`` around the trees kept
    standing, build the scene of both, describe it."""
    from greenscapes.export.geojson import instance_features
    from greenscapes.pipeline.scenes import repaired_scene
    from greenscapes.plants.species import load_library
    from greenscapes.scene import StaticScene
    from greenscapes.sim.style_metrics import layout_descriptors, style_descriptors

    site, masks = loaded.site, loaded.masks
    instances, source = proposed.instances, proposed.source
    viewpoints = proposed.viewpoints or viewpoints
    xy = instances.xy_m(masks.grid)
    radius_m = instances.radius_m(masks.grid)
    static = StaticScene(site, masks, viewpoints, load_library())
    scene, fixed = repaired_scene(
        loaded, static, xy, radius_m, instances.cls, int(proposed.record["seed"]), field
    )
    per_instance = zip(instances.cls, fixed.status, fixed.moved_m, fixed.reason, strict=True)
    repair_record: dict[str, Any] = fixed.summary() | {
        "standing_trees": len(loaded.kept),
        "instances": [
            {"index": i, "class": PLANT_CLASSES[int(c)], "status": str(st), "moved_m": round(float(m), 3),
             "reason": str(r)}
            for i, (c, st, m, r) in enumerate(per_instance)
        ],
    }  # fmt: skip
    lonlat = site.frame.local_to_lonlat(scene.xy_m)
    axis = main_axis(site)
    record = proposed.record | {
        "prompt": request.prompt,
        "source": source,
        "counts": instances.counts(),
        "existing_trees": _existing_record(loaded),
        "style_descriptors": style_descriptors(lonlat),
        "layout_descriptors": layout_descriptors(
            scene.xy_m,
            scene.crown_radius_m(),
            scene.cls,
            site.lot,
            masks.grid.mask_polygon(masks.planting),
            lonlat,
            (np.array(axis.point_m), axis.bearing_deg),
        ),
        "viewpoints": len(viewpoints.xy_m),
        "viewpoints_from": "path network" if proposed.viewpoints is None else "vlm",
        "scene_instances": len(scene),
    }
    instances_geojson = instance_features(site.frame.local_to_lonlat(xy), instances.cls, radius_m, source)
    return _Built(proposed, viewpoints, scene, record, repair_record, instances_geojson)


def _existing_record(loaded: LoadedSite) -> dict[str, Any]:
    """What became of the lot's standing trees: the mode, how many, where they come from."""
    existing = loaded.existing
    by_class = {c: int(np.count_nonzero(existing.cls == i)) for i, c in enumerate(PLANT_CLASSES)}
    return {"mode": loaded.config.existing_trees, "source": existing.source, "trees": len(existing),
            "by_class": by_class, "in_scene": len(loaded.kept)}  # fmt: skip


def _write_proposal(
    folder: Path, built: _Built, loaded: LoadedSite, base: np.ndarray, binding: dict[str, Any]
) -> None:
    """The files of one proposal: pictures, instances, viewpoints, layout (with its site record
    ``binding``), scene, records."""
    from greenscapes.export.geojson import layout_features
    from greenscapes.export.gltf import write_scene_glb
    from greenscapes.export.pictures import overlay_picture
    from greenscapes.layout.viewpoints import viewpoints_geojson_features

    grid = loaded.masks.grid
    write_png(folder / "proposal.png", built.proposed.image)
    kept = loaded.kept
    overlay_picture(base, built.proposed.instances, built.viewpoints, grid, folder / "proposal_overlay.png",
                    existing_xy_m=kept.xy_m, existing_radius_m=kept.radius_m)  # fmt: skip
    write_feature_collection(folder / "instances.geojson", built.instances_geojson)
    write_feature_collection(
        folder / "viewpoints.geojson", viewpoints_geojson_features(built.viewpoints, loaded.site.frame)
    )
    write_feature_collection(folder / "layout.geojson", layout_features(built.scene), {BINDING_KEY: binding})
    write_scene_glb(built.scene, folder / "scene.glb")
    write_json(folder / "repair.json", built.repair_record)
    write_json(folder / "proposal.json", built.record)


def _summary_row(folder: str, record: dict[str, Any]) -> dict[str, Any]:
    """One proposal's line in proposals.json."""
    proposer = record.get("proposer") or {}
    keys = ("seed", "source", "counts", "style_descriptors", "scene_instances")
    return {"folder": folder, "backend": proposer.get("backend"), **{k: record[k] for k in keys}}


def _check_request(request: ProposeRequest, config: SiteConfig) -> None:
    """Refuse combinations that would drop part of the request without a word."""
    if request.proposals < 1:
        raise ConfigError(f"--proposals must be at least 1, got {request.proposals}")
    prior = None if request.prior == RANDOM_PRIOR else request.prior
    given = [name for name, v in (("--sketch", request.sketch), ("--boxes", request.boxes),
                                  ("--prior", prior)) if v is not None]  # fmt: skip
    if len(given) > 1:
        raise ConfigError(f"give one of {', '.join(given)}, not several")
    if not request.styled and (request.proposals > 1 or request.vlm.backend != "offline"):
        raise ConfigError(
            "--proposals and --backend apply to style proposals, not to --sketch, --boxes or --prior"
        )
    if given and request.prompt:
        raise ConfigError(
            f"--prompt is not used with {given[0]}, which gives the plants itself; drop --prompt, or drop "
            f"{given[0]} to plant the prompt's style (around the mapped trees: --existing keep)"
        )
    if prior is not None and config.existing_trees != "keep":
        raise ConfigError(
            f"--prior {request.prior} scores the standing trees as they are; it needs --existing keep, "
            f"not {config.existing_trees}"
        )


@dataclass(frozen=True)
class Proposals:
    """What proposing made: the loaded site, its conditioning image, the backend and the built
    proposals (repaired scenes with their records)."""

    loaded: LoadedSite
    base: np.ndarray
    backend: Backend | None
    built: list[_Built]
    inventory: Path | None


def make_proposals(
    path: Path | None,
    lot: str | None,
    request: ProposeRequest,
    config: SiteConfig,
    warn: Callable[[str], None] | None = None,
    progress: Progress = QUIET,
    check: Callable[[], None] | None = None,
    features: ReadResult | None = None,
) -> Proposals:
    """Check the request, read the site and the inputs, propose and repair (``propose`` and
    ``design`` alike). ``check`` runs the caller's own checks after the request's and before the
    site is read; ``features``: the site's features already read (:func:`load_site`)."""
    from greenscapes.layout.repair import RepairField
    from greenscapes.layout.styles import resolve_style
    from greenscapes.layout.viewpoints import choose_viewpoints
    from greenscapes.layout.vlm_config import resolve_backend

    _check_request(request, config)
    if check is not None:
        check()
    backend = resolve_backend(request.vlm) if request.styled else None
    resolution = None
    if request.styled:
        resolution = resolve_style(request.prompt, request.density_factor, request.spacing_m, request.mix)
    inventory = Path(request.prior) if request.prior not in (None, "existing", RANDOM_PRIOR) else None
    with progress.step("site and inputs read") as info:  # every input is checked in this step
        loaded = load_site(path, lot, config, inventory, features)
        base = conditioning_image(loaded.masks)
        given = None if resolution else [_given_instances(request, loaded, base)]
        info["detail"] = loaded.describe()
    with progress.step("proposed") as info:
        if resolution is not None:
            given = _styled_proposals(request, resolution, loaded, base, backend, warn or _warn_stderr)
        assert given is not None
        viewpoints = choose_viewpoints(loaded.site, loaded.masks)
        # the repair field depends on the site only: built once for all K proposals
        field = RepairField.from_masks(loaded.masks)
        built = [_build(p, loaded, request, viewpoints, field) for p in given]
        info["detail"] = ", ".join(f"{len(b.scene)} plants" for b in built)
    return Proposals(loaded, base, backend, built, inventory)


def write_proposals(stage: Path, made: Proposals, request: ProposeRequest, config: SiteConfig,
                    out_dir: Path, command: str) -> dict[str, Any]:  # fmt: skip
    """The site files, each proposal's files and the manifest into ``stage`` (the staging folder
    of ``out_dir``); returns the manifest record."""
    loaded, built = made.loaded, made.built
    folders = [""] if len(built) == 1 else [f"proposal_{i}" for i in range(1, len(built) + 1)]
    write_site(stage, loaded)
    binding = site_binding(loaded, out_dir)
    for name, b in zip(folders, built, strict=True):
        (stage / name).mkdir(exist_ok=True)
        _write_proposal(stage / name, b, loaded, made.base, binding)
    if len(built) > 1:
        write_json(
            stage / "proposals.json",
            {"proposals": [_summary_row(n, b.record) for n, b in zip(folders, built, strict=True)]},
        )
    inputs = [loaded.site.source, *([made.inventory] if made.inventory else [])]
    inputs += [p for p in (request.sketch, request.boxes) if p is not None]
    record = manifest(command, {"request": request, "site": config}, inputs, seed=request.seed)
    record["site"] = binding
    if request.styled:
        record["proposer"] = made.backend.describe() if made.backend else {"backend": "offline"}
        record["proposals"] = [b.record["proposer"] for b in built]
    return record


def run_propose(
    path: Path | None,
    lot: str | None,
    request: ProposeRequest,
    out_dir: Path,
    config: SiteConfig,
    warn: Callable[[str], None] | None = None,
    overwrite: bool = False,
    progress: Progress = QUIET,
) -> list[dict[str, Any]]:
    """``greenscapes propose``: layout proposals, their instances, viewpoints and descriptors,
    repaired around the standing trees into feasible scenes (layout.geojson, scene.glb,
    repair.json).

    One proposal writes its files into ``out_dir`` beside the site files; K > 1 write
    ``proposal_1/`` … ``proposal_K/`` (the same files each) and ``proposals.json`` (one line per
    proposal). The backend is checked (key, SDK, endpoint) before the site is read. ``warn``
    receives the fallback warnings (default: one line each on stderr). ``--prior existing`` (or
    an inventory file) makes the standing trees the whole layout. Returns the proposal records
    (proposal.json).
    """
    check_output_dir(out_dir, "propose", overwrite)
    made = make_proposals(path, lot, request, config, warn, progress)
    with staged_output(out_dir, "propose", overwrite) as stage, progress.step("files written"):
        write_json(stage / "manifest.json", write_proposals(stage, made, request, config, out_dir, "propose"))
    return [b.record for b in made.built]
