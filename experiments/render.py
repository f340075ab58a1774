"""docs/RESULTS.md from the experiments' JSON records: every number is read from a record the run
wrote (``results/NAME.json``), the paper's from :mod:`paper`; nothing else is typed in."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import paper

Record = dict[str, Any]


def f(value: Any, digits: int = 3) -> str:
    """A number to ``digits`` significant figures ("—" for None or NaN)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}"
    return f"{value:.{digits}g}"


def pm(stat: dict[str, Any] | None, digits: int = 3) -> str:
    """μ ± σ (n) of a :func:`common.mean_std` record."""
    if not stat or stat.get("mean") is None:
        return "—"
    sd = "" if stat.get("std") is None else f" ± {f(stat['std'], 2)}"
    return f"{f(stat['mean'], digits)}{sd}"


def table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def img(name: str, alt: str) -> str:
    return f"![{alt}](results/{name})\n"


#: What each term of the robustness tables measures, and the unit of its target; the target is
#: read from the preset the experiment refined toward (its record's ``settings.preset``).
TERM_NAME = {"svf": ("SVF", ""), "skyline": ("skyline fit", ""), "path_shade": ("path shade", ""),
             "acoustic": ("mean ΔL", " dB"), "biomass": ("biomass", " t/ha")}  # fmt: skip


def _targets(preset_name: str) -> dict[str, str]:
    """Term → its target in the preset with its unit ("0.75", "0.8 dB")."""
    from greenscapes.optimize.objective import preset

    return {t.name: f"{f(t.target)}{TERM_NAME[t.name][1]}" for t in preset(preset_name).terms
            if t.target is not None and t.name in TERM_NAME}  # fmt: skip


def term_label(term: str, preset_name: str) -> str:
    """A robustness table's row label: the term and its target in the preset."""
    if term == "cost":
        return "**total cost E**"
    name, unit = TERM_NAME[term]
    return f"{name}, deviation from {_targets(preset_name)[term]}" + (f" [{unit.strip()}]" if unit else "")


def robustness(r: Record) -> str:
    s = r["settings"]
    goals = ", ".join(f"{TERM_NAME[t][0]} {v}" for t, v in _targets(s["preset"]).items())
    out = [
        "## 1. Robustness over independent priors (the paper's Table 1)\n",
        f"The `{s['preset']}` preset ({goals}). Per term: the absolute deviation of its metric from "
        "the target, μ ± σ over the runs. "
        "The real park is the site's mapped trees as they stand (`--prior existing`, scored, not refined). "
        f"Paper: total cost {paper.TABLE1_COST_REAL} (real) / {paper.TABLE1_COST_PRIOR[0]} ± "
        f"{paper.TABLE1_COST_PRIOR[1]} (prior) / {paper.TABLE1_COST_OPTIMISED[0]} ± "
        f"{paper.TABLE1_COST_OPTIMISED[1]} (optimised), N = {paper.TABLE1_RUNS}.\n",
    ]
    for name, site in r["sites"].items():
        conf = s[name]
        g = site["runs"][0] if site["runs"] else {}
        out.append(
            f"### {site['title']}: N = {conf['runs']} priors (seeds 0–{conf['runs'] - 1}), "
            f"G = {conf['generations']} generations, λ = {f(g.get('population'))}, "
            f"{f(g.get('instances'))} plants (first run), real park {f(site['reference']['instances'])} "
            "mapped trees\n"
        )
        rows = [
            [term_label(t, s["preset"]), f(v["real"]), pm(v["prior"]), pm(v["optimised"])]
            for t, v in site["table"].items()
        ]
        out.append(table(["term", "real park", "prior", "optimised"], rows))
        out.append(
            f"\nOptimised / prior cost per run: {pm(site['ratio'])} (worst {f(site['worst_ratio'])}).\n"
        )
    return "\n".join(out)


def ablation(r: Record) -> str:
    a, m = r["arms"], r["metrics"]
    s = r["settings"]
    rows = [
        [label, pm(a[k]), pm(m[k]["path_shade"]), pm(m[k]["biomass"]), paper_v]
        for label, k, paper_v in (
            ("random", "random", "—"),
            ("random + CMA-ES", "random_cma", f(paper.TABLE2_RANDOM_CMA)),
            ("prior", "prior", "—"),
            ("prior + CMA-ES", "prior_cma", f(paper.TABLE2_PRIOR_CMA)),
        )
    ]
    return "\n".join(
        [
            "## 2. Component ablation (the paper's Table 2)\n",
            f"Demo site, N = {s['seeds']} seeds per arm, G = {s['generations']} generations, objective "
            "`experiments/objectives/shade-biomass.toml`: E = ((shade − 0.30)/0.10)² + ((biomass − 24 "
            "t/ha)/9)² "
            "+ 0.1·reg. Random: the style's plants placed uniformly on the planting mask and repaired "
            "(`--prior random`).\n",
            table(["arm", "cost E", "path shade", "biomass [t/ha]", "paper"], rows),
            f"\nRandom + CMA-ES ends at {f(r['random_over_prior_refined'])}× the cost of prior + CMA-ES "
            "(paper: "
            f"{f(paper.TABLE2_RANDOM_CMA / paper.TABLE2_PRIOR_CMA)}×). Prior + CMA-ES below the prior "
            "on every seed: "
            f"{f(r['prior_cma_below_prior'])}.\n",
        ]
    )


METRIC_LABEL = {
    "svf": "SVF",
    "skyline_fit": "skyline fit",
    "path_shade": "path shade",
    "acoustic_db_mean": "mean ΔL [dB]",
    "biomass_t_per_ha": "biomass [t/ha]",
}


def objectives(r: Record) -> str:
    t = r["table"]
    metrics = list(METRIC_LABEL)
    rows = []
    for name, v in t.items():
        cells = []
        for m in metrics:
            x = v["metrics"][m]
            change = None if x["reference"] is None or x["refined"] is None else x["refined"] - x["reference"]
            mark = "**" if m == v["dominant"] else ""
            cells.append(
                f"{mark}{f(x['reference'])} → {f(x['refined'])} "
                f"({'+' if (change or 0) >= 0 else ''}{f(change, 2)}){mark}"
            )
        rows.append([name, *cells, f(v["substitutions"]), f(v["moved"] > 0)])
    s = r["settings"]
    return "\n".join(
        [
            "## 3. One objective at a time (the paper's Fig. 12)\n",
            f"Kaisaniemen puisto's {f(r['instances'])} mapped trees as the reference layout, refined as "
            "design plants "
            f"(positions and classes fixed), G = {s['generations']} generations per preset. Each cell: "
            "reference → "
            "refined (change); the preset's own term in bold; substitutions = plants whose species "
            "changed.\n",
            table(
                ["preset", *[METRIC_LABEL[m] for m in metrics], "substitutions", "own term moved its way"],
                rows,
            ),
            "\n" + img(r["figures"]["plans"], "Fig. 12 plans: (a) reference, (b)-(f) one preset each"),
            img(r["figures"]["views"], "Fig. 12 eye-level views at viewpoint 0"),
        ]
    )


def styles(r: Record) -> str:
    rows = [
        [style, pm(v["orientation_entropy"]), pm(v["linearity_pct"]), f(v["orientation_entropy"]["n"])]
        for style, v in r["per_style"].items()
    ]
    rows += [
        [f"{site} (mapped trees)", f(v["orientation_entropy"]), f(v["linearity_pct"]), "1"]
        for site, v in r["real_parks"].items()
    ]
    s = r["settings"]
    return "\n".join(
        [
            "## 4. Style descriptors (the paper's Fig. 14)\n",
            f"Sites: {', '.join(s['sites'])}; {s['seeds']} seeds per site and style; the lot's mapped "
            "trees removed "
            "before proposing. H: orientation entropy [nats]; linearity: % of trees with collinear nearest "
            "neighbours (EPSG:3857).\n",
            table(["layout", "H", "linearity [%]", "samples"], rows),
            f"\nLeave-one-out nearest-centroid accuracy of the style from (H, linearity): "
            f"**{f(r['loo_accuracy'])}** over {f(r['samples'])} layouts (chance {f(r['chance'])}).\n",
            img(r["figure"], "Fig. 14: orientation entropy vs linearity"),
        ]
    )


def surrogates(r: Record) -> str:
    rows = [
        [label, f(v["n"]), f(v["r2"]), f(v["bias"]), f(v["rmse"]), f(v["pearson_r"])]
        for label, v in (
            ("path shade, per cell × hour", r["shade_cells"]),
            ("path shade, hourly mean", r["shade_hourly"]),
            ("SVF per viewpoint (plants only)", r["svf"]),
        )
    ]
    per = [
        [
            k,
            f(v["plants"]),
            f(v["shade_cells"]["r2"]),
            f(v["shade_cells"]["bias"]),
            f(v["svf"]["r2"]),
            f(v["svf"]["bias"]),
        ]
        for k, v in r["per_scene"].items()
    ]
    return "\n".join(
        [
            "## 5. Surrogates against independent references\n",
            "### Path shade and SVF against rays through the leaf-card meshes (embree)\n",
            f"Demo site, styles {', '.join(r['settings']['styles'])} (seed 0), buildings left out of both. "
            "Bias = surrogate − reference.\n",
            table(["quantity", "samples", "R²", "bias", "RMSE", "Pearson r"], rows),
            "\n" + table(["scene", "plants", "shade R²", "shade bias", "SVF R²", "SVF bias"], per),
            "\n" + img(r["figure"], "surrogates against mesh rays"),
        ]
    )


def acoustic(r: Record) -> str:
    rows = [
        [
            f(d["depth_m"]),
            f(d["plants"]),
            f(d["mean_db"]),
            f(d["mean_db"] / d["depth_m"]),
            f"{f(d['iso_db'][0])} / {f(d['iso_db'][1])}",
        ]
        for d in r["depths"]
    ]
    sens = [
        [x["constant"], f(x["default"]), f(x["value"]), f(x["mean_db"]), f(x["change_db"], 2)]
        for x in r["sensitivity"]
    ]
    return "\n".join(
        [
            "### Acoustics: ΔL behind a vegetation belt against ISO 9613-2\n",
            "A dense two-layer belt (Tilia cordata every 6 m over Ligustrum vulgare every 3 m, 80 m "
            "long) on an "
            "open synthetic site; source 0.5 m high 10 m in front, receivers 2 m high 5 m behind. Reference: "
            "ISO 9613-2:1996 Annex A, Table A.1 (attenuation through dense foliage, d_f the path length "
            "through "
            "it): 1 dB for 10–20 m, 0.05 dB/m (500 Hz) and 0.06 dB/m (1 kHz) for 20–200 m.\n",
            table(
                [
                    "belt depth [m]",
                    "plants",
                    "ΔL model [dB]",
                    "model [dB/m]",
                    "ISO A_fol 500 Hz / 1 kHz [dB]",
                ],
                rows,
            ),
            f"\nSensitivity of ΔL ({f(r['settings']['sensitivity_depth_m'])} m belt, default "
            f"{f(r['default_db'])} dB) to the uncalibrated constants:\n",
            table(["constant", "default", "value", "ΔL [dB]", "change [dB]"], sens),
        ]
    )


def runtime(r: Record) -> str:
    rows = [
        [
            name,
            f(v["plants"]),
            f(v["dimension"]),
            f(v["population"]),
            f(v["median_generation_s"]),
            f(v["per_100_s"] / 60),
        ]
        for name, v in r["sites"].items()
    ]
    rows.append(
        ["paper (laptop GPU)", "—", "—", "—", f(paper.RUNTIME_GENERATION_S), f(paper.RUNTIME_100_MIN)]
    )
    growth = [
        [f(g["plants"]), f(g["dimension"]), f(g["population"]), f(g["median_generation_s"])]
        for g in r["growth"]
    ]
    s = r["settings"]
    return "\n".join(
        [
            "## 6. Runtime\n",
            f"`targets`, README prompt, seed 0, executor `{s['executor']}` on this 2-core machine (shared), "
            f"{s['generations']} timed generations per run; 100 generations = set-up + executor start + "
            "100 × "
            "the median generation.\n",
            table(
                [
                    "site",
                    "plants",
                    "search dimension n",
                    "λ",
                    "s / generation (median)",
                    "min / 100 generations",
                ],
                rows,
            ),
            "\nGrowth with the number of plants (Kaisaniemen puisto, the first m plants of the "
            "agroecological "
            "proposal):\n",
            table(["plants", "n", "λ", "s / generation"], growth),
            "\n" + img(r["figure"], "time per generation vs plants"),
        ]
    )


SECTIONS: dict[str, Callable[[Record], str]] = {
    "robustness": robustness,
    "ablation": ablation,
    "objectives": objectives,
    "styles": styles,
    "surrogates": surrogates,
    "acoustic_belt": acoustic,
    "runtime": runtime,
}


#: The sections in the order of the issue, by the JSON record they are drawn from.
ORDER = ("robustness", "ablation", "objectives", "styles", "surrogates", "acoustic_belt", "runtime")


def document(records: dict[str, Record], run: Record | None) -> str:
    """RESULTS.md from the records present (a section not run says so)."""
    head = [
        "# Results: the method paper's experiments on our sites\n",
        "Generated by `python experiments/run.py` from the JSON records in `results/` (every number below "
        "is read from them; the paper's figures are the constants of `experiments/paper.py`, from "
        "`../shared/METHODS.md` and the issue). Do not edit by hand.\n",
    ]
    if run is not None:
        quick = " (**quick run**: N = 2 and a few generations; not the results)" if run.get("quick") else ""
        walls = ", ".join(f"{k} {f(v / 60, 2)} min" for k, v in run["experiments"].items())
        head.append(
            f"Last invocation: wall time **{f(run['wall_s'] / 60, 3)} min** on this 2-core machine{quick}; "
            f"{walls}.\n"
        )
    body = []
    for name in ORDER:
        if name in records:
            r = records[name]
            body.append(
                SECTIONS[name](r) + f"\n_Wall time {f(r['wall_s'] / 60, 2)} min"
                f"{' (quick)' if r.get('quick') else ''}._\n"
            )
            from findings import findings

            body.append("**Verdict.**\n\n" + findings(name, r))
        else:
            body.append(f"## {name}\n\nNot run yet (`python experiments/run.py {name}`).\n")
    return "\n".join(head + body)


def write(ctx: Any) -> Any:
    """Render ``ctx.out/RESULTS.md`` from ``ctx.results/*.json``; returns its path."""
    from greenscapes.site.geojson import load_json

    folder = ctx.results
    records = {p.stem: load_json(p) for p in sorted(folder.glob("*.json"))}
    run = records.pop("run", None)
    path = ctx.out / "RESULTS.md"
    path.write_text(document(records, run), encoding="utf-8")
    return path
