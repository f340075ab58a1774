"""The sections of the report page, each from the run folder's records and files: (id, navigation
label, HTML). A file that a section needs and the folder lacks becomes a note in its place.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from greenscapes.report.html import Section, esc, figure, figure_png, img, note, pair, picture, section
from greenscapes.report.metrics_table import metrics_table, number
from greenscapes.report.paper_figures import paper_figures
from greenscapes.report.plan_data import (
    plan_extent,
    read_context,
    read_plants,
    read_viewpoints,
    run_frame,
)
from greenscapes.report.plan_plot import plans_figure
from greenscapes.report.run_folder import RunFolder
from greenscapes.report.viewer import SCENES, viewer_block


def subtitle(run: RunFolder) -> str:
    """The line under the title: the command, the lot, the objective, the search."""
    site = run.manifest.get("site") or {}
    lot = site.get("lot_id") or run.site.get("lot_id")
    objective = run.metrics["objective"].get("name", "?")
    generations = run.metrics.get("generations")
    return " · ".join(str(p) for p in ("greenscapes design", lot, f"objective {objective}",
                                       f"{generations} generations" if generations is not None else None,
                                       f"seed {run.manifest['seed']}" if "seed" in run.manifest else None)
                      if p)  # fmt: skip


def _facts(rows: list[tuple[str, str]]) -> str:
    """A definition list of (term, HTML) rows."""
    return '<dl class="facts">' + "".join(f"<dt>{esc(k)}</dt><dd>{v}</dd>" for k, v in rows) + "</dl>"


def _style(proposal: dict[str, Any]) -> str:
    style = proposal.get("style")
    if not style:
        return esc(proposal.get("source") or "—")
    name = style.get("name")
    text = f"<b>{esc(style.get('title', name))}</b> ({esc(name)}): {esc(style.get('summary', ''))}"
    if style.get("matched_prompt") is False:
        text += " <i>(the prompt names no style: the default)</i>"
    if style.get("overrides"):
        text += "; overrides " + esc(", ".join(f"{k} {v}" for k, v in style["overrides"].items()))
    return text


def _plants(proposal: dict[str, Any], metrics: dict[str, Any]) -> str:
    counts = proposal.get("counts") or {}
    text = ", ".join(f"{n} {cls.replace('_', ' ')}s" for cls, n in counts.items())
    standing = (proposal.get("existing_trees") or {}).get("in_scene")
    if standing:
        text += f"; {standing} standing trees kept"
    return esc(text or f"{metrics['refined'].get('instances', '?')} in the scene")


def design_section(run: RunFolder) -> Section:
    """The prompt, the resolved style, the objective preset and the search."""
    request = (run.manifest.get("config") or {}).get("request") or {}
    prompt = request.get("prompt") or run.proposal.get("prompt")
    objective = run.metrics["objective"]
    m = run.metrics
    refine = run.manifest.get("refine") or {}
    search = (f"{m.get('generations', '?')} CMA-ES generations of λ = {m.get('population', '?')} candidates, "
              f"search dimension {m.get('search_dimension', '?')}, σ₀ {refine.get('sigma0', '?')}; the best "
              f"feasible layout from generation {m['refined'].get('generation', '?')}")  # fmt: skip
    preset = (f"<b>{esc(objective.get('name'))}</b>: {esc(objective.get('summary', ''))} "
              f"<i>({esc(objective.get('source', ''))})</i>")  # fmt: skip
    dropped = m.get("dropped_terms") or []  # a batch's lot without what some terms need
    if dropped:
        preset += f"; <b>weighted 0 on this lot</b>: {esc('; '.join(dropped))}"
    rows = [
        ("prompt", f'<span class="prompt">{esc(prompt)}</span>' if prompt else "— (no prompt)"),
        ("style", _style(run.proposal)),
        ("objective preset", preset),
        ("prior", esc(request.get("prior") or "the proposal, repaired")),
        ("plants", _plants(run.proposal, m)),
        ("search", esc(search)),
        ("seed", esc(run.manifest.get("seed", "—"))),
    ]
    return "design", "Design", section("design", "Design", _facts(rows))


def site_section(run: RunFolder) -> Section:
    """The site map and the proposal as extracted, with the lot's numbers."""
    s = run.site
    areas = ", ".join(
        f"{what} {number(s.get(key))} m²"
        for what, key in (
            ("lot", "lot_area_m2"),
            ("editable", "editable_area_m2"),
            ("planting", "planting_area_m2"),
        )
    )
    frame = f"{s.get('crs', '—')}, origin at the lot centroid; {s.get('resolution_m', '—')} m per pixel"
    lot = f"{run.lot_name} ({s.get('lot_id', '—')})"
    facts = (
        _facts([("lot", esc(lot)), ("areas", esc(areas)), ("frame", esc(frame))])
        if s
        else note("site.json: not in this run folder")
    )
    site_map = picture(run.file("site_map.png"), "site map", "the site: classes inside and around the lot")
    caption = "the proposal: extracted instances over the site, viewpoints as red wedges"
    proposal = picture(run.file("proposal_overlay.png"), "proposal", caption)
    pictures = pair(site_map, proposal)
    return "site", "Site", section("site", "Site", facts + pictures)


def plans_section(run: RunFolder) -> Section:
    """The plans of the prior and the refined layout (:mod:`greenscapes.report.plan_plot`)."""
    paths = [run.file("layout_prior.geojson"), run.file("layout.geojson")]
    intro = (
        "Every crown a circle of its plan radius (a + b)/2 in metres, coloured by species, the same "
        "colour on both plans; the legend counts each species on the prior and the refined plan."
    )
    if any(p is None for p in paths):
        body = note("layout_prior.geojson or layout.geojson: not in this run folder")
    else:
        prior_path, refined_path = (p for p in paths if p is not None)
        frame = run_frame(run.site, refined_path)
        layouts = [read_plants(prior_path, frame), read_plants(refined_path, frame)]
        context = read_context(run.file("site.geojson"), frame)
        viewpoints = read_viewpoints(run.file("viewpoints.geojson"), frame)
        titles = [f"prior: {len(layouts[0].xy_m)} plants",
                  f"refined (generation {run.metrics['refined'].get('generation', '?')}): "
                  f"{len(layouts[1].xy_m)} plants"]  # fmt: skip
        fig = plans_figure(layouts, titles, context, viewpoints, plan_extent(context, layouts))
        body = figure(img(figure_png(fig), "plans of the prior and the refined layout"))
    return "plans", "Plans", section("plans", "Plans: prior and refined", body, intro)


def metrics_section(run: RunFolder) -> Section:
    """The metrics table, prior vs refined vs the objective."""
    key = ('<p class="legend-note"><span class="better">better</span> the refined value\'s term fell '
           '(nearer its target, or further the way it asks); <span class="worse">worse</span> it rose. '
           "Each term's rationale shows on hovering its objective, and below the table.</p>")  # fmt: skip
    return "metrics", "Metrics", section("metrics", "Metrics: prior, refined, objective",
                                         metrics_table(run.metrics) + key)  # fmt: skip


def _history_line(path: Path | None) -> str:
    """The candidates of history.csv, as a sentence ("" without the file). No wall time: the page
    is the same, byte for byte, on every executor."""
    if path is None:
        return ""
    with path.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    try:
        finite = sum(int(r["feasible"]) for r in rows)
        candidates = sum(int(r["candidates"]) for r in rows)
    except (KeyError, ValueError):
        return ""
    unscored = candidates - finite
    tail = f", {unscored:,} of them with a metric that could not be computed." if unscored else "."
    return f"{candidates:,} candidates scored over {len(rows)} generations{tail}"


def convergence_section(run: RunFolder) -> Section:
    """convergence.png and a line of history.csv's totals."""
    body = picture(run.file("convergence.png"), "convergence", _history_line(run.file("history.csv")))
    return (
        "convergence",
        "Convergence",
        section("convergence", "Convergence", f'<div class="solo">{body}</div>'),
    )


def scene_section(run: RunFolder) -> Section:
    """The interactive 3D view of the prior and the refined scene."""
    intro = (
        "The scenes of scene_prior.glb and scene.glb: the species meshes placed and scaled, the ground "
        "by class colour, the buildings extruded to their heights. Needs JavaScript and WebGL."
    )
    body = viewer_block({name: run.file(file) for name, file in SCENES})
    return "scene", "3D view", section("scene", "3D view", body, intro)


def all_sections(run: RunFolder) -> list[Section]:
    """Every section of the page, in order."""
    return [design_section(run), site_section(run), plans_section(run), metrics_section(run),
            convergence_section(run), scene_section(run), *paper_figures(run)]  # fmt: skip
