"""``greenscapes design``: site → proposal → repair → scene → CMA-ES refinement → outputs.

The proposal is made as ``greenscapes propose`` makes it (one proposal; ``--prior existing`` or an
inventory refines the standing trees instead, positions fixed, as the method's paper does for its
real park, those that keep the repair's rules as they stand:
:func:`~greenscapes.pipeline.scenes.standing_as_design`; ``--prior random`` places the style's class
counts uniformly on the planting mask and repairs them, the paper's random initialisation). The
prior is scored with every surrogate, refined by :mod:`greenscapes.optimize.refine` on the chosen
executor, and the best feasible layout is
written beside it, with the report page (:func:`greenscapes.report.page.write_report`). After
every generation the search is checkpointed into a hidden folder beside ``--out``
(``.NAME.checkpoint/``, written atomically); ``--resume DIR`` continues a killed run from it and
ends with exactly the files of an uninterrupted run; the checkpoint is removed once the run's
folder is written. The executor and the worker count change where candidates are scored, never
their numbers, so they are not recorded: every executor writes the same files, byte for byte,
except the ``wall_s`` column of history.csv (a measurement).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import pickle
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from greenscapes.config import SiteConfig
from greenscapes.errors import ConfigError, InputError
from greenscapes.export.outdir import check_output_dir, staged_output, write_json
from greenscapes.optimize.objective import Objective
from greenscapes.optimize.refine import RefineConfig
from greenscapes.pipeline.propose import RANDOM_PRIOR, ProposeRequest, make_proposals, write_proposals
from greenscapes.progress import QUIET, Progress
from greenscapes.site.features import ReadResult

#: Bumped when the checkpoint's content changes meaning.
_CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class DesignRequest:
    """What ``greenscapes design`` asks for besides the site: the proposal, the objective, the
    search and where it runs. ``drop_absent_terms`` (``greenscapes batch``'s): a weighted term that
    cannot be computed on the lot (its metric absent for the prior: path shade without paths, the
    acoustic terms without a road) is weighted 0 for this lot, and named in metrics.json's
    ``dropped_terms``, instead of stopping the run."""

    propose: ProposeRequest
    objective: Objective
    refine: RefineConfig = field(default_factory=RefineConfig)
    executor: str = "processes"
    workers: int | None = None
    scheduler: str | None = None
    drop_absent_terms: bool = False


def _checkpoint_dir(out_dir: Path) -> Path:
    return out_dir.absolute().parent / f".{out_dir.name}.checkpoint"


def _run_key(request: DesignRequest, config: SiteConfig, site_sha: str) -> str:
    """What a resumed run must share with the killed one: the request, the site configuration and
    the site file's hash (the executor and the worker count do not change the result)."""
    record = {
        "version": _CHECKPOINT_VERSION,
        "propose": repr(request.propose),
        "objective": request.objective.to_json(),
        "refine": repr(request.refine),
        "site": repr(config),
        "sha256": site_sha,
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _save_checkpoint(folder: Path, key: str, search: Any) -> None:
    """The search state, atomically (temp file, fsync, rename)."""
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / "state.pkl.tmp"
    with tmp.open("wb") as fh:
        pickle.dump({"key": key, "search": search}, fh, protocol=pickle.HIGHEST_PROTOCOL)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, folder / "state.pkl")


def _load_checkpoint(folder: Path, key: str, resume: Path) -> Any:
    try:
        with (folder / "state.pkl").open("rb") as fh:
            state = pickle.load(fh)
    except FileNotFoundError:
        raise InputError(f"{resume}: no checkpoint of a design run to resume ({folder} is missing)") from None
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
        raise InputError(f"{resume}: the checkpoint cannot be read ({type(exc).__name__})") from None
    if not isinstance(state, dict) or state.get("key") != key:
        raise InputError(f"{resume}: the checkpoint is of another configuration (site, prompt, objective, "
                         "seed or generations differ); run without --resume")  # fmt: skip
    return state["search"]


def history_csv(rows: list[dict[str, Any]]) -> str:
    """history.csv: one row per generation, the columns in the order of the first row."""
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return buffer.getvalue()


def _generation_text(row: dict[str, Any]) -> str:
    """A generation's progress: the best cost and its terms, the mean, substitutions, wall time."""
    terms = ", ".join(f"{k[5:]} {v:.3g}" for k, v in row.items() if k.startswith("term_"))
    return (f"best cost {row['best_cost']:.4g} ({terms}), mean {row['mean_cost']:.4g}, "
            f"{row['substitutions']} substitutions, {row['wall_s']:.2f} s")  # fmt: skip


def run_design(
    path: Path | None,
    lot: str | None,
    request: DesignRequest,
    out_dir: Path,
    config: SiteConfig,
    overwrite: bool = False,
    resume: Path | None = None,
    progress: Progress = QUIET,
    warn: Callable[[str], None] | None = None,
    features: ReadResult | None = None,
) -> dict[str, Any]:
    """``greenscapes design`` (module docstring); returns metrics.json's record. ``features``: the
    site's features already read (``greenscapes batch``; see :func:`~.site.load_site`)."""
    from greenscapes.evaluate import Evaluator, EvaluatorConfig
    from greenscapes.export.geojson import layout_features, write_feature_collection
    from greenscapes.export.gltf import write_scene_glb
    from greenscapes.export.manifest import sha256_file
    from greenscapes.layout.repair import RepairField
    from greenscapes.optimize.encoding import Encoding
    from greenscapes.optimize.refine import start, step
    from greenscapes.parallel import EXECUTORS, EvaluationJob, make_executor, one_blas_thread
    from greenscapes.pipeline.binding import BINDING_KEY, site_binding
    from greenscapes.pipeline.export import write_exports
    from greenscapes.pipeline.scenes import design_violations, standing_as_design
    from greenscapes.report.convergence import convergence_picture
    from greenscapes.report.evaluate_pictures import evaluate_pictures
    from greenscapes.report.page import write_report

    if resume is not None and resume.absolute() != out_dir.absolute():
        raise ConfigError(f"--resume {resume} must name the run's --out folder ({out_dir})")

    def check() -> None:
        if request.executor not in EXECUTORS:
            raise ConfigError(f"--executor {request.executor!r}: choose one of {', '.join(EXECUTORS)}")
        check_output_dir(out_dir, "design", overwrite or resume is not None)

    propose = request.propose
    made = make_proposals(path, lot, propose, config, warn, progress, check, features)
    loaded, built = made.loaded, made.built[0]
    if propose.prior not in (None, RANDOM_PRIOR):  # the mapped (or inventory) trees are the design
        prior, field_ = standing_as_design(built.scene, loaded)
    else:
        prior, field_ = built.scene, RepairField.from_masks(loaded.masks)
    key = _run_key(request, config, sha256_file(loaded.site.source))
    checkpoint = _checkpoint_dir(out_dir)
    eval_config = EvaluatorConfig()
    with progress.step("evaluator set up and prior scored") as info, one_blas_thread():
        evaluator = Evaluator(prior.static, eval_config)
        evaluator.anchor(prior)  # as every worker does (parallel._Worker)
        prior_result = evaluator.evaluate(prior)
        info["detail"] = f"{len(prior)} plants"
    encoding = Encoding.of(prior, field_)
    prior_metrics = dict(prior_result.values)
    where = f"{loaded.site.source}: lot {loaded.site.lot_id}"
    objective, dropped = _lot_objective(request, prior_metrics, where)
    search = (_load_checkpoint(checkpoint, key, resume) if resume is not None
              else start(encoding, objective, prior_metrics, request.refine))  # fmt: skip
    job = EvaluationJob.of(prior, path, loaded.lot_spec.describe() if lot else None, config, eval_config,
                           encoding.index, evaluator.fingerprint)  # fmt: skip
    if search.generation < request.refine.generations and encoding.dimension:
        with progress.step(f"{request.executor} executor started"):
            executor = make_executor(request.executor, job, request.workers, request.scheduler)
        total = request.refine.generations
        try:
            with progress.bar("generation", total, search.generation) as update:
                while search.generation < total:
                    row = step(search, encoding, objective, executor.evaluate, request.refine)
                    _save_checkpoint(checkpoint, key, search)
                    update(row["generation"], _generation_text(row))
        finally:
            executor.close()
    refined = encoding.scene(search.best.decoded)
    bad = design_violations(refined, field_)
    if (bad != "").any():  # the bounds guarantee feasibility; this is a bug, not an input error
        raise AssertionError(f"the refined layout breaks the repair's rules: {sorted(set(bad) - {''})}")
    with progress.step("refined scene scored"), one_blas_thread():
        refined_result = evaluator.evaluate(refined)
    prior_cost = objective.cost(prior_metrics)
    record: dict[str, Any] = {
        "objective": objective.to_json(),
        "prior": _summary(objective, dict(prior_result.values), prior_cost, len(prior)),
        "refined": _summary(objective, dict(refined_result.values), search.best.cost, len(refined))
        | {"generation": search.best.generation},
        "generations": search.generation,
        "search_dimension": encoding.dimension,
        "population": int(search.es.popsize) if search.es is not None else 0,
        "dropped_terms": dropped,
    }
    with staged_output(out_dir, "design", True) as stage, progress.step("files written"):
        manifest = write_proposals(stage, made, propose, config, out_dir, "design")
        binding = site_binding(loaded, out_dir)
        shutil.move(stage / "layout.geojson", stage / "layout_prior.geojson")
        write_feature_collection(stage / "layout.geojson", layout_features(refined), {BINDING_KEY: binding})
        write_scene_glb(refined, stage / "scene.glb")
        write_scene_glb(prior, stage / "scene_prior.glb")
        _write_trajectory(stage / "trajectory.npz", search, encoding, refined)
        write_exports(refined, stage / "exports")
        for name, scene, result in (("prior", prior, prior_result), ("refined", refined, refined_result)):
            (stage / name).mkdir()
            evaluate_pictures(stage / name, evaluator, scene, result, None)
        (stage / "history.csv").write_text(history_csv(search.history), encoding="utf-8")
        convergence_picture(search.history, prior_cost, stage / "convergence.png")
        write_json(stage / "metrics.json", record)
        manifest["objective"] = objective.to_json()
        manifest["refine"] = {"generations": request.refine.generations, "sigma0": request.refine.sigma0,
                              "seed": request.refine.seed, "popsize": record["population"],
                              "dimension": encoding.dimension}  # fmt: skip
        write_json(stage / "manifest.json", manifest)
        write_report(stage)
    shutil.rmtree(checkpoint, ignore_errors=True)
    return record


def _lot_objective(
    request: DesignRequest, prior_metrics: Mapping[str, float | None], where: str
) -> tuple[Objective, list[str]]:
    """The objective the lot is refined toward, and ``term (metric: needs …)`` of each term dropped
    from it (:class:`DesignRequest`).

    Raises
    ------
    InputError
        A weighted term cannot be computed on the lot (the cost would be infinite for every
        layout) and the request does not drop it, or no weighted term can be computed.
    """
    from greenscapes.evaluate import ABSENT_NEEDS

    objective = request.objective
    absent = objective.absent_terms(prior_metrics)
    if not absent:
        return objective, []
    named = [f"{t.name} ({t.metric}: needs {ABSENT_NEEDS.get(t.metric, 'its metric')})" for t in absent]
    if not request.drop_absent_terms:
        raise InputError(f"{where}: the objective {objective.name!r} weighs terms that cannot be computed "
                         f"on this lot, {'; '.join(named)}; choose another --preset or an --objective "
                         "without them")  # fmt: skip
    if len(absent) == sum(t.weight != 0.0 for t in objective.terms):
        raise InputError(f"{where}: no weighted term of the objective {objective.name!r} can be computed "
                         f"on this lot: {'; '.join(named)}")  # fmt: skip
    return objective.without([t.name for t in absent]), named


def _write_trajectory(path: Path, search: Any, encoding: Any, refined: Any) -> None:
    """trajectory.npz: the search's path in attribute space and the species kernels it moves
    between (the method paper's Fig. 8). Arrays: ``z_prime`` (G + 1, m, 6) float32, the z′ of
    the search distribution's mean per generation (the prior first); ``cls``, ``species_prior``,
    ``species_refined`` (m,) of the refined instances; ``species_mu``, ``species_sigma`` (J, 6), the
    kernels' means and standard deviations (Σ_j = diag σ_j²); ``species_weight``, ``species_class``
    (J,); ``species_name`` (J,) scientific names; ``attributes`` the six z names."""
    lib = encoding.prior.static.library
    index = encoding.index
    z = np.stack(search.trajectory) if search.trajectory else np.zeros((0, len(index), 6), np.float32)
    with path.open("wb") as fh:
        np.savez_compressed(
            fh, z_prime=z, cls=encoding.prior.cls[index], species_prior=encoding.prior.species[index],
            species_refined=refined.species[index], species_mu=lib.mu, species_sigma=lib.sigma,
            species_weight=lib.weight, species_class=lib.class_index,
            species_name=np.array([sp.name for sp in lib.species]),
            attributes=np.array(["a", "b", "c", "k_shade", "k_bio", "k_ac"]),
        )  # fmt: skip


def _summary(
    objective: Objective, metrics: Mapping[str, float | None], cost: float, n: int
) -> dict[str, Any]:
    """Every metric, every term (None where its metric is absent) and the cost (regulariser
    included) of one scene."""
    terms = {k: v if math.isfinite(v) else None for k, v in objective.term_values(metrics).items()}
    return {"metrics": metrics, "terms": terms, "cost": cost, "instances": n}
