"""Experiment 3, the method paper's Fig. 12: one objective at a time, from the real park.

The reference layout is Kaisaniemen puisto's mapped trees (``--prior existing``), refined as
``greenscapes design --prior existing`` refines them (positions and classes fixed, sizes and
species free; a tree that breaks the repair's rules as it stands stays standing:
:func:`~greenscapes.pipeline.scenes.standing_as_design`). One
run per dominant-term preset; per preset, every metric before and after, the dominant term's move
(the way its mode asks) and the substitutions (plants whose species differs from the reference's).
Figures: the plans (a) reference … (f) and the eye-level views at viewpoint 0.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from common import KAISANIEMI, Prepared, Units, prepare, refine
from context import Context
from greenscapes.optimize.objective import Objective, preset
from greenscapes.optimize.refine import RefineConfig
from greenscapes.pipeline.propose import ProposeRequest
from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.scene import Scene

NAME = "objectives"
PRESETS = ("skyline-sine", "open-sky", "least-shade", "quiet", "most-biomass")
#: The metrics of the table, in its order.
METRICS = ("svf", "skyline_fit", "path_shade", "acoustic_db_mean", "biomass_t_per_ha")
#: The viewpoint of the eye-level panel.
VIEW = 0


def settings(ctx: Context) -> dict[str, Any]:
    """G per preset (full: inside the 90-minute budget) and λ (quick: 4)."""
    return {
        "generations": ctx.pick(1, 15),
        "popsize": ctx.pick(4, None),
        "executor": ctx.pick("serial", ctx.executor),
    }


def dominant(goal: Objective, before: dict[str, Any]) -> tuple[str, int]:
    """The metric of the preset's one weighted term and the way it should move (+1 up, −1 down;
    a target: toward it from its value in the metrics ``before``)."""
    (term,) = [t for t in goal.terms if t.weight > 0]
    if term.mode == "target":
        assert term.target is not None
        return term.metric, 1 if term.target > float(before[term.metric]) else -1
    return term.metric, 1 if term.mode == "raise" else -1


def _one(ctx: Context, prep: Prepared, name: str, conf: dict[str, Any]) -> dict[str, Any]:
    goal = preset(name)
    config = RefineConfig(generations=conf["generations"], seed=0, popsize=conf["popsize"])
    record, refined = refine(prep, goal, config, conf["executor"], ctx.workers)
    metric, way = dominant(goal, record["prior_metrics"])
    before, after = record["prior_metrics"][metric], record["refined_metrics"][metric]
    record.update(
        dominant=metric,
        way=way,
        moved=way * (after - before),
        species=refined.species.tolist(),
        scale=refined.scale.tolist(),
    )
    return record


def _plants(scene: Scene) -> Any:
    from greenscapes.report.plan_data import Plants

    names = np.array([sp.name for sp in scene.static.library.species])
    return Plants(
        scene.xy_m,
        scene.crown_radius_m(),
        np.array(PLANT_CLASSES)[scene.cls],
        names[scene.species],
        scene.existing,
    )


def figures(ctx: Context, prep: Prepared, scenes: list[Scene], titles: list[str]) -> dict[str, str]:
    """``fig12_plans.png`` (every layout's plan, one species legend) and ``fig12_views.png`` (the
    shaded eye-level view at viewpoint 0 of each, from ``greenscapes evaluate``'s pictures)."""
    from PIL import Image

    from greenscapes.parallel import one_blas_thread
    from greenscapes.report.evaluate_pictures import evaluate_pictures
    from greenscapes.report.legend import caption, save_figure, save_png, side_by_side, stack
    from greenscapes.report.plan_data import plan_extent
    from greenscapes.report.plan_plot import plans_figure

    site = prep.made.loaded.site
    context = [(r.cls, r.geometry) for r in site.regions] + [("lot", site.lot)]
    layouts = [_plants(s) for s in scenes]
    fig = plans_figure(
        layouts,
        titles,
        context,
        prep.evaluator.static.viewpoints.xy_m[VIEW : VIEW + 1],
        plan_extent(context, layouts),
    )
    save_figure(fig, ctx.figure("fig12_plans.png"))
    panels = []
    with tempfile.TemporaryDirectory() as tmp, one_blas_thread():
        for k, (scene, title) in enumerate(zip(scenes, titles, strict=True)):
            folder = Path(tmp) / str(k)
            folder.mkdir()
            evaluate_pictures(folder, prep.evaluator, scene, prep.evaluator.evaluate(scene), None)
            with Image.open(folder / f"eye_{VIEW}_shaded.png") as img:
                panels.append(stack([caption([title], img.width), img.convert("RGB")]))
    rows = [side_by_side(panels[k], panels[k + 1]) for k in range(0, len(panels) - 1, 2)]
    save_png(stack(rows + panels[len(rows) * 2 :]), ctx.figure("fig12_views.png"))
    return {"plans": "fig12_plans.png", "views": "fig12_views.png"}


def run(ctx: Context) -> dict[str, Any]:
    """The reference and one refinement per preset, the table and the figures."""
    conf = settings(ctx)
    units = Units(ctx.out, NAME, {"settings": conf, "quick": ctx.quick})
    prep = prepare(KAISANIEMI, ProposeRequest("", prior="existing"))
    runs = {name: units.get(name, _one, ctx, prep, name, conf) for name in PRESETS}
    scenes = [prep.prior] + [
        prep.prior.substituted(np.array(r["species"]), np.array(r["scale"])) for r in runs.values()
    ]
    letters = "abcdef"
    titles = [f"({letters[0]}) reference: the mapped trees"] + [
        f"({letters[k + 1]}) {name}" for k, name in enumerate(PRESETS)
    ]
    table = {
        name: {
            "metrics": {
                m: {"reference": r["prior_metrics"][m], "refined": r["refined_metrics"][m]} for m in METRICS
            },
            "dominant": r["dominant"],
            "way": r["way"],
            "moved": r["moved"],
            "substitutions": r["substitutions"],
            "refined_plants": r["refined_instances"],
            "cost": {"reference": r["prior_cost"], "refined": r["refined_cost"]},
        }
        for name, r in runs.items()
    }
    out = {
        "settings": conf,
        "instances": len(prep.prior),
        "table": table,
        "figures": figures(ctx, prep, scenes, titles),
        "runs": {
            k: {key: v for key, v in r.items() if key not in ("species", "scale")} for k, r in runs.items()
        },
    }
    units.clear()
    return out
