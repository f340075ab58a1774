"""The method paper's figures for a run, prior vs refined side by side: the acoustic slice (Fig. 4),
path shade with biomass (Fig. 5), upward fisheye views with their sky view factor (Fig. 6),
eye-level skylines against the target (Fig. 7), from the pictures ``greenscapes design`` wrote into
``prior/`` and ``refined/``; and the CMA-ES trajectory among the species kernels (Fig. 8), drawn
from ``trajectory.npz``.
"""

from __future__ import annotations

import re

import numpy as np

from greenscapes.plants.species import PLANT_CLASSES
from greenscapes.report.html import Section, esc, figure, figure_png, img, note, pair, picture, section
from greenscapes.report.run_folder import RunFolder
from greenscapes.report.trajectory_plot import Trajectory, read_trajectory, trajectory_figure

#: Viewpoints shown in Fig. 6 and 7 (the first ones the run pictured).
VIEWS_SHOWN = 2
#: Instances drawn in Fig. 8.
PATHS_SHOWN = 12


def _side_by_side(run: RunFolder, name: str, alt: str) -> str:
    """prior/NAME | refined/NAME as two captioned figures."""
    sides = ("prior", "refined")
    return pair(*(picture(run.file(f"{side}/{name}"), f"{alt}, {side}", side) for side in sides))


def viewpoints_pictured(run: RunFolder) -> list[int]:
    """The viewpoint indices K of the ``fisheye_K.png`` in ``prior/`` or ``refined/``, ascending."""
    folders = [run.path / side for side in ("prior", "refined") if (run.path / side).is_dir()]
    names = [p.name for folder in folders for p in folder.iterdir()]
    return sorted({int(m.group(1)) for name in names if (m := re.fullmatch(r"fisheye_(\d+)\.png", name))})


def _views(run: RunFolder, names: tuple[str, ...], alt: str) -> str:
    shown = viewpoints_pictured(run)[:VIEWS_SHOWN]
    if not shown:
        return note("no viewpoint pictures in prior/ or refined/")
    blocks = []
    for k in shown:
        blocks.append(f"<h3>viewpoint {k}</h3>")
        blocks += [_side_by_side(run, name.format(k=k), f"{alt} {k}") for name in names]
    return "".join(blocks)


def _moves_table(traj: Trajectory, shown: np.ndarray, moved: np.ndarray) -> str:
    """The drawn instances: their number, class, species prior → refined, distance moved."""
    rows = []
    for number, (i, distance) in enumerate(zip(shown, moved, strict=True), start=1):
        before, after = traj.species_prior[i], traj.species_refined[i]
        change = esc(traj.names[before]) + (f" → <b>{esc(traj.names[after])}</b>" if after != before else "")
        rows.append(f"<tr><td>{number}</td><td>{esc(PLANT_CLASSES[int(traj.cls[i])])}</td><td>{change}</td>"
                    f'<td class="num">{distance:.2f}</td></tr>')  # fmt: skip
    substituted = int(np.sum(traj.species_prior != traj.species_refined))
    head = "<tr><th>#</th><th>class</th><th>species: prior → refined</th><th>z′ moved [spreads]</th></tr>"
    return (f"<p>{substituted} of {len(traj.cls)} refined instances changed species.</p>"
            f'<table class="moves"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>')  # fmt: skip


def _trajectory(run: RunFolder) -> str:
    path = run.file("trajectory.npz")
    if path is None:
        return note("trajectory.npz is not in this run folder (a run made before it was written): no Fig. 8")
    traj = read_trajectory(path)
    if traj.z_prime.shape[0] < 2 or not len(traj.cls):
        return note("trajectory.npz holds no generation of a search (nothing was refined): no Fig. 8")
    fig, shown, moved = trajectory_figure(traj, PATHS_SHOWN)
    picture_ = figure(img(figure_png(fig), "CMA-ES trajectory in attribute space"))
    return picture_ + _moves_table(traj, shown, moved)


def _acoustic(run: RunFolder) -> str:
    """Fig. 4's pair, or why there is none: no acoustic metric for the prior (a lot without a road
    for the noise source, or without a receiver 15 m from it) and no picture."""
    prior = (run.metrics.get("prior") or {}).get("metrics") or {}
    if run.file("prior/acoustic.png") is None and prior.get("acoustic_db_mean") is None:
        return note("no acoustic slice: the acoustic terms cannot be computed on this lot (no road on the "
                    "site for the noise source, or no receiver 15 m from it)")  # fmt: skip
    return _side_by_side(run, "acoustic.png", "acoustic slice")


def paper_figures(run: RunFolder) -> list[Section]:
    """Fig. 4–8 as sections."""
    specs = [
        ("fig4", "Fig. 4", "Fig. 4 · acoustic slice",
         "Excess attenuation of the road's noise in a vertical slice from the source across the lot.",
         _acoustic(run)),
        ("fig5", "Fig. 5", "Fig. 5 · path shade and biomass",
         "Shade on the paths over the sun hours of the day, and the plants' biomass.",
         _side_by_side(run, "path_shade.png", "path shade")),
        ("fig6", "Fig. 6", "Fig. 6 · sky view",
         "Upward fisheye views at the first viewpoints (red triangles on the plans), with their sky view "
         "factor.",
         _views(run, ("fisheye_{k}.png",), "fisheye view at viewpoint")),
        ("fig7", "Fig. 7", "Fig. 7 · eye-level skyline",
         "Eye-level views at the same viewpoints: the skyline against its target, and the shaded render.",
         _views(run, ("eye_{k}.png", "eye_{k}_shaded.png"), "eye-level view at viewpoint")),
        ("fig8", "Fig. 8", "Fig. 8 · CMA-ES trajectory in attribute space",
         "The paths of the search distribution's mean z′ per generation among the species kernels (1σ, 2σ), "
         "in the PCA plane of the species means of the classes planted; a star: the refined layout's "
         "species differs from the prior's.",
         _trajectory(run)),
    ]  # fmt: skip
    return [(ident, label, section(ident, title, body, intro)) for ident, label, title, intro, body in specs]
