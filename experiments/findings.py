"""The plain-words verdict under each section of RESULTS.md: where we match the paper, where we fall
short and why, worded from the records' numbers (thresholds here, numbers from the records)."""

from __future__ import annotations

from typing import Any

import paper
from render import f

Record = dict[str, Any]
#: |bias| above which a surrogate counts as biased against its reference.
BIAS = 0.05
#: R² below which a surrogate does not follow its reference.
R2 = 0.7


def robustness(r: Record) -> list[str]:
    out = []
    for name, site in r["sites"].items():
        c = site["table"]["cost"]
        opt, prior = c["optimised"]["mean"], c["prior"]["mean"]
        if opt is None or prior is None:
            continue
        ours = opt / prior if prior else None
        theirs = paper.TABLE1_COST_OPTIMISED[0] / paper.TABLE1_COST_PRIOR[0]
        verdict = "as much as" if ours is not None and ours <= theirs * 1.2 else "less than"
        out.append(
            f"{site['title']}: the refinement takes the mean cost {f(prior)} → {f(opt)} (×{f(ours, 2)}), "
            f"{verdict} the paper's ×{f(theirs, 2)} ({paper.TABLE1_COST_PRIOR[0]} → "
            f"{paper.TABLE1_COST_OPTIMISED[0]}), with G = {r['settings'][name]['generations']} generations "
            "where the paper runs its full budget; the costs are not on the same scale (our targets and "
            "scales are the `targets` preset's, measured on the demo)."
        )
        if site["table"]["cost"]["real"] is not None and site["table"]["cost"]["real"] < prior:
            out.append(
                f"{site['title']}: the real park ({f(site['table']['cost']['real'])}) is closer to the "
                "targets than the priors, unlike the paper's (1.30 vs 0.40): the targets were chosen inside "
                "the range of feasible layouts, and the mapped park already lies there."
            )
    return out


def ablation(r: Record) -> list[str]:
    ratio = r["random_over_prior_refined"]
    theirs = paper.TABLE2_RANDOM_CMA / paper.TABLE2_PRIOR_CMA
    out = []
    if ratio is not None:
        if ratio >= 0.5 * theirs:
            out.append(
                f"The prior carries the refinement as in the paper: random + CMA-ES ends {f(ratio, 2)}× "
                f"farther from the joint target than prior + CMA-ES (paper {f(theirs, 2)}×)."
            )
        else:
            out.append(
                f"The prior helps less than in the paper: random + CMA-ES ends {f(ratio, 2)}× the cost of "
                f"prior + CMA-ES, against the paper's {f(theirs, 2)}×. Likely cause: our random "
                "initialisation keeps the style's class counts and sizes (only the positions are random), "
                "so biomass, which the sizes set, starts as close to its target as the prior's; and the "
                "objective has two terms that sizes alone can move."
            )
    if not r["prior_cma_below_prior"]:
        out.append("On some seed prior + CMA-ES did not improve on the prior within G generations.")
    return out


def objectives(r: Record) -> list[str]:
    still = [k for k, v in r["table"].items() if not v["moved"] > 0]
    out = []
    if still:
        out.append(
            "Presets that did not move their own term the way they ask in G = "
            f"{r['settings']['generations']} "
            f"generations: {', '.join(still)}. With the real park's trees as design plants the positions "
            "are fixed and the sizes are bound by the repair's spacing rules among the mapped trees, so "
            "there is little room; this is a defect of the experiment's budget or of the bounds, to look at "
            "with the full run."
        )
    else:
        out.append("Every preset moved its own term the way it asks.")
    return out


def styles(r: Record) -> list[str]:
    acc = r["loo_accuracy"]
    if acc is None:
        return []
    if acc >= 0.9:
        return [f"The three styles separate in (H, linearity): {f(acc)} leave-one-out accuracy."]
    return [
        f"The styles separate only partly in (H, linearity): {f(acc)} leave-one-out accuracy (chance "
        f"{f(r['chance'])}). The per-style means above show which pair overlaps; the paper's claim that the "
        "two descriptors tell formal from picturesque from modernist holds only as far as this accuracy."
    ]


def surrogates(r: Record) -> list[str]:
    out = []
    s = r["shade_cells"]
    if abs(s["bias"]) > BIAS or s["r2"] is None or s["r2"] < R2:
        out.append(
            f"Path shade disagrees with the mesh rays: bias {f(s['bias'])} (surrogate − reference), R² "
            f"{f(s['r2'])}. Likely causes: the propagation's pyramid spreads a crown's shadow over 2q + 1 "
            "cells q layers down, so a 15 m tree shades path cells metres beyond its sharp shadow, where "
            "the paths are (trees stand on grass beside them); the gain κ was fitted to the mean shade "
            "under a crown at a vertical sun (1 − τ), not to sharp oblique shadows. Described for a later "
            "issue (recalibrate κ and the spread against this reference), not fixed here."
        )
    else:
        out.append(f"Path shade follows the mesh rays (R² {f(s['r2'])}, bias {f(s['bias'])}).")
    v = r["svf"]
    if abs(v["bias"]) > BIAS or v["r2"] is None or v["r2"] < R2:
        out.append(f"SVF disagrees with the mesh rays: bias {f(v['bias'])}, R² {f(v['r2'])}.")
    else:
        out.append(
            f"SVF of the ellipsoid crowns with transmissivity follows the meshes (R² {f(v['r2'])}, bias "
            f"{f(v['bias'])}): the crowns' τ and envelope stand in for the leaf cards."
        )
    return out


def acoustic_belt(r: Record) -> list[str]:
    long = [d for d in r["depths"] if d["depth_m"] >= 20]
    if not long:
        return []
    per_m = sum(d["mean_db"] for d in long) / sum(d["depth_m"] for d in long)
    iso = r["iso_db_per_m_500_1000"][1]
    big = max(r["sensitivity"], key=lambda x: abs(x["change_db"]))
    return [
        f"Our belt attenuates {f(per_m, 2)} dB per metre of belt (belts ≥ 20 m), {f(per_m / iso, 2)}× ISO "
        f"9613-2's {iso} dB/m at 1 kHz: the model {'over' if per_m > iso else 'under'}states the foliage "
        "term. Likely cause: the diffusion model's foliage decay (absorption α_leaf and the scattering "
        "loss η "
        "per collision, with collision densities from k_ac) is not calibrated to measured belts; ISO's table "
        "is itself a conservative engineering value. The most sensitive constant is "
        f"`{big['constant']}` ({f(big['change_db'], 2)} dB at {f(big['value'])}); a calibration of the three "
        "constants against ISO 9613-2 or measured belts is left to a later issue."
    ]


def runtime(r: Record) -> list[str]:
    out = []
    for name, v in r["sites"].items():
        out.append(
            f"{name}: {f(v['median_generation_s'], 2)} s a generation, "
            f"{f(paper.RUNTIME_GENERATION_S / v['median_generation_s'], 2)}× faster than the paper's "
            f"{paper.RUNTIME_GENERATION_S} s on a laptop GPU (our surrogates are coarser: 256 px fisheyes, "
            "1 m shade voxels, 2 m acoustic voxels)."
        )
    g = r["growth"]
    if len(g) >= 2 and g[-1]["plants"] > g[0]["plants"]:
        import math

        slope = math.log(g[-1]["median_generation_s"] / g[0]["median_generation_s"]) / math.log(
            g[-1]["plants"] / g[0]["plants"]
        )
        out.append(
            f"Time per generation grows as plants^{f(slope, 2)} from {f(g[0]['plants'])} to "
            f"{f(g[-1]['plants'])} plants (the largest proposal the offline engine makes on the lot)."
        )
    return out


VERDICTS = {
    "robustness": robustness,
    "ablation": ablation,
    "objectives": objectives,
    "styles": styles,
    "surrogates": surrogates,
    "acoustic_belt": acoustic_belt,
    "runtime": runtime,
}


def findings(name: str, r: Record) -> str:
    """The verdict paragraph of a section."""
    lines = VERDICTS[name](r)
    return "".join(f"- {line}\n" for line in lines) if lines else ""
