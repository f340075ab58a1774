"""The report's metrics table: every metric of ``metrics.json``, prior vs refined vs the objective's
target, with units; the terms and the cost; the refined value marked better or worse where the
objective scores it (its term fell or rose); and the terms' rationales below it.
"""

from __future__ import annotations

import math
from typing import Any

from greenscapes.report.html import esc

#: Label and unit of each metric, in the table's order; other metrics follow under their key.
METRICS: dict[str, tuple[str, str]] = {
    "svf": ("sky view factor (mean over the viewpoints)", "0–1"),
    "skyline_flatness": ("skyline flatness", "0–1"),
    "skyline_periodicity": ("skyline periodicity", "0–1"),
    "skyline_fit": ("skyline fit to the target profile", "0–1"),
    "path_shade": ("path shade (mean over the sun hours)", "0–1"),
    "shaded_fraction": ("shaded fraction of the paths", "0–1"),
    "acoustic_db_mean": ("excess attenuation of road noise (mean over the receivers)", "dB"),
    "acoustic_db": ("excess attenuation of road noise (energy mean)", "dB"),
    "biomass_kg": ("above-ground biomass", "kg"),
    "biomass_t_per_ha": ("biomass per hectare of lot", "t/ha"),
}
_MODES = {"target": "toward", "raise": "raise", "lower": "lower"}


def number(value: Any) -> str:
    """A metric as text: a whole number as it is, else three decimals below 100 and none above
    (thousands separated); "—" if absent."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        return "—"
    if isinstance(value, int):
        return f"{value:,}"
    return f"{value:,.3f}" if abs(value) < 100 else f"{value:,.0f}"


def _finite(value: Any) -> float | None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else None


def _verdict(before: Any, after: Any) -> str:
    """CSS class of the refined cell: ``better`` if a term or cost fell, ``worse`` if it rose."""
    b, a = _finite(before), _finite(after)
    if b is None or a is None or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
        return ""
    return "better" if a < b else "worse"


def _goal(term: dict[str, Any]) -> str:
    mode = str(term.get("mode"))
    words = _MODES.get(mode, mode)
    if mode == "target":
        words += f" {number(term.get('target'))} ± {number(term.get('scale'))}"
    weight = _finite(term.get("weight"))
    return f"{words} (w {weight:g})" if weight is not None and weight != 1 else words


def _num(value: Any, verdict: str = "") -> str:
    """A right-aligned cell of a number (or of the text of one), marked ``better`` or ``worse``."""
    text = value if isinstance(value, str) else number(value)
    return f'<td class="{" ".join(filter(None, ("num", verdict)))}">{text}</td>'


def _row(cells: list[str], cls: str = "") -> str:
    attribute = f' class="{cls}"' if cls else ""
    return f"<tr{attribute}>{''.join(cells)}</tr>"


def _regulariser(summary: dict[str, Any], terms: dict[str, Any]) -> float | None:
    """w_reg·reg of a scene: its cost less Σ wᵢ·termᵢ (None where the cost or a weighted term is
    absent)."""
    cost = _finite(summary["cost"])
    if cost is None:
        return None
    for name, term in terms.items():
        weight = _finite(term.get("weight")) or 0.0
        value = _finite(summary["terms"].get(name))
        if weight and value is None:
            return None
        cost -= weight * (value or 0.0)
    return cost


def metrics_table(record: dict[str, Any]) -> str:
    """The HTML table (and the rationales) of a run's ``metrics.json`` record."""
    prior, refined = record["prior"], record["refined"]
    terms = (record.get("objective") or {}).get("terms") or {}
    by_metric = {t.get("metric"): (name, t) for name, t in terms.items()}
    keys = [k for k in METRICS if k in prior["metrics"]] + [k for k in prior["metrics"] if k not in METRICS]
    head = ("<tr><th>metric</th><th>unit</th><th>objective</th><th>prior</th><th>refined</th>"
            "<th>term prior → refined</th></tr>")  # fmt: skip
    rows = []
    for key in keys:
        label, unit = METRICS.get(key, (key, ""))
        name, term = by_metric.get(key, (None, None))
        before, after = prior["metrics"].get(key), refined["metrics"].get(key)
        if term is None:
            rows.append(_row([f"<td>{esc(label)}</td>", f"<td>{esc(unit)}</td>", "<td></td>", _num(before),
                              _num(after), "<td></td>"]))  # fmt: skip
            continue
        tb, ta = prior["terms"].get(name), refined["terms"].get(name)
        verdict = _verdict(tb, ta)
        rows.append(_row([
            f"<td>{esc(label)}</td>", f"<td>{esc(unit)}</td>",
            f'<td title="{esc(term.get("rationale", ""))}">{esc(name)}: {esc(_goal(term))}</td>',
            _num(before), _num(after, verdict), _num(f"{number(tb)} → {number(ta)}", verdict),
        ], "term"))  # fmt: skip
    reg = [_regulariser(summary, terms) for summary in (prior, refined)]
    empty = "<td></td>"
    rows.append(_row(["<td>regulariser w_reg·reg (cost − Σ wᵢ·termᵢ)</td>", empty, empty, _num(reg[0]),
                      _num(reg[1]), empty]))  # fmt: skip
    verdict = _verdict(prior["cost"], refined["cost"])
    rows.append(_row(["<td>cost E(θ) = Σ wᵢ·termᵢ + w_reg·reg</td>", empty, "<td>lower</td>",
                      _num(prior["cost"]), _num(refined["cost"], verdict), empty], "cost"))  # fmt: skip
    rows.append(_row(["<td>plants</td>", empty, empty, _num(prior.get("instances")),
                      _num(refined.get("instances")), empty]))  # fmt: skip
    table = f'<table class="metrics"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'
    return table + _rationales(record.get("objective") or {})


def _rationales(objective: dict[str, Any]) -> str:
    """The objective's terms and regulariser with the rationale of each number, as a list."""
    terms = (objective.get("terms") or {}).items()
    items = [f"<li><b>{esc(name)}</b> ({esc(t.get('metric'))}, {esc(_goal(t))}): "
             f"{esc(t.get('rationale', ''))}</li>" for name, t in terms]  # fmt: skip
    reg = objective.get("regularizer") or {}
    if reg:
        items.append(f"<li><b>regulariser</b> (w_reg {number(reg.get('weight'))}): "
                     f"{esc(reg.get('rationale', ''))}</li>")  # fmt: skip
    if not items:
        return ""
    summary = "<summary>why these targets</summary>"
    return f'<details class="rationale">{summary}<ul>{"".join(items)}</ul></details>'
