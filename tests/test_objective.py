"""The objective: terms by hand, the presets, and malformed objective files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from greenscapes.errors import ConfigError
from greenscapes.optimize.objective import TERMS, load_objective, parse_objective, preset, presets

_TERMS = """
[terms.svf]
mode = "target"
target = 0.75
scale = 0.1
weight = 2.0
rationale = "r"
[terms.skyline]
metric = "flatness"
mode = "raise"
scale = 0.5
weight = 1.0
rationale = "r"
[terms.path_shade]
mode = "lower"
scale = 0.2
weight = 1.0
rationale = "r"
[terms.acoustic]
mode = "raise"
scale = 1.0
weight = 0.0
rationale = "r"
[terms.biomass]
mode = "target"
target = 10.0
scale = 5.0
weight = 1.0
rationale = "r"
[regularizer]
weight = 0.5
rationale = "r"
"""


def _doc(text: str = _TERMS) -> str:
    return 'name = "t"\nsummary = "s"\n' + text


def test_cost_by_hand(tmp_path: Path) -> None:
    path = tmp_path / "o.toml"
    path.write_text(_doc(), encoding="utf-8")
    objective = load_objective(path)
    metrics = {"svf": 0.85, "skyline_flatness": 0.4, "path_shade": 0.3, "acoustic_db_mean": 2.0,
               "biomass_t_per_ha": 20.0}  # fmt: skip
    terms = objective.term_values(metrics)
    assert terms["svf"] == pytest.approx(1.0)  # ((0.85 - 0.75)/0.1)²
    assert terms["skyline"] == pytest.approx(-0.8)  # raise: −0.4/0.5
    assert terms["path_shade"] == pytest.approx(1.5)  # lower: +0.3/0.2
    assert terms["acoustic"] == pytest.approx(-2.0)  # reported, weight 0
    assert terms["biomass"] == pytest.approx(4.0)
    # E = 2·1 + 1·(−0.8) + 1·1.5 + 0·(−2) + 1·4 + 0.5·reg
    assert objective.cost(metrics, regularizer=0.2) == pytest.approx(2.0 - 0.8 + 1.5 + 4.0 + 0.1)
    assert objective.metrics_needed()[1] == "skyline_flatness"
    # a weighted metric that is absent or not finite makes the cost infinite; an unweighted one not
    assert objective.cost(metrics | {"svf": None}) == math.inf
    assert objective.cost(metrics | {"svf": math.nan}) == math.inf
    assert math.isfinite(objective.cost(metrics | {"acoustic_db_mean": None}))


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda t: t.replace('rationale = "r"\n[terms.skyline]', "[terms.skyline]"), "rationale"),
        (lambda t: t.replace('mode = "lower"', 'mode = "down"'), "'mode' must be one of"),
        (lambda t: t.replace("weight = 2.0", "weight = -1.0"), "'weight' must be >= 0"),
        (lambda t: t.replace("scale = 0.1", "scale = 0.0"), "'scale' must be > 0"),
        (lambda t: t.replace('metric = "flatness"', 'metric = "beauty"'), "'metric' must be one of"),
        (lambda t: t.replace("target = 0.75\n", ""), "'target' must be a finite number"),
        (lambda t: t.replace("[terms.biomass]", "[terms.biomasss]"), "terms must be exactly"),
        (lambda t: t.replace("[regularizer]\nweight = 0.5", "[regularizer]\nweight = nan"), "finite"),
        (
            lambda t: t.replace("weight = 2.0", "weight = 0.0").replace("weight = 1.0", "weight = 0.0"),
            "weight 0",
        ),
    ],
)
def test_malformed_objectives_are_one_line_config_errors(change, needle: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(_doc(change(_TERMS)), encoding="utf-8")
    with pytest.raises(ConfigError, match=needle) as info:
        load_objective(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.toml"
    bad.write_text("name = ", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_objective(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_objective(tmp_path / "nope.toml")


def test_presets() -> None:
    """Every preset parses, has every term with a rationale, and the named ones exist; the
    dominant-term presets weigh their own term most."""
    found = presets()
    for name in (
        "targets",
        "skyline-sine",
        "open-sky",
        "least-shade",
        "quiet",
        "most-biomass",
        "shade-paths",
    ):
        assert name in found, name
    assert all(t.mode == "target" for t in found["targets"].terms)
    assert next(t for t in found["targets"].terms if t.name == "svf").target == 0.75
    dominant = {"skyline-sine": ("skyline", "raise"), "open-sky": ("svf", "raise"),
                "least-shade": ("path_shade", "lower"), "quiet": ("acoustic", "raise"),
                "most-biomass": ("biomass", "raise"), "shade-paths": ("path_shade", "raise")}  # fmt: skip
    for name, (term, mode) in dominant.items():
        terms = {t.name: t for t in found[name].terms}
        assert terms[term].mode == mode and terms[term].weight == max(t.weight for t in terms.values()), name
        assert [t.name for t in found[name].terms] == list(TERMS)
    with pytest.raises(ConfigError, match="no such preset"):
        preset("prettiest")


def test_parse_needs_the_names() -> None:
    with pytest.raises(ConfigError, match="'name' and 'summary'"):
        parse_objective({"terms": {}}, "x")
