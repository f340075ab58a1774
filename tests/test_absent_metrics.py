"""Every metric finite or explicitly absent: ``greenscapes evaluate`` end to end on synthetic GeoJSON
lots without paths (path shade absent, receivers on the grass), wholly within 15 m of the main
road (no receivers: the acoustic terms absent too) and without any road (no noise source: the
acoustic terms absent, no acoustic picture); metrics.json is strict JSON, the table prints "—".
``greenscapes design`` stops on a weighted absent term; a batch's lot is designed without it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from greenscapes.cli import main

#: A building east of the lot and a primary road (the noise source) north of it.
BUILDING = [(25.0024, 60.0003), (25.0028, 60.0003), (25.0028, 60.0006), (25.0024, 60.0006)]


def _poly(coords: list[tuple[float, float]], props: dict, ident: str) -> dict:
    return {"type": "Feature", "id": ident, "properties": props,
            "geometry": {"type": "Polygon", "coordinates": [[*coords, coords[0]]]}}  # fmt: skip


def _site(path: Path, lot: list[tuple[float, float]], road_lat: float | None) -> Path:
    """A park polygon (``way/1``), a 3-storey building and a primary road along latitude
    ``road_lat`` (None: no road); no footway."""
    features = [
        _poly(lot, {"leisure": "park", "name": "No Path Park"}, "way/1"),
        _poly(BUILDING, {"building": "yes", "building:levels": "3"}, "way/2"),
    ]
    if road_lat is not None:
        line = {"type": "LineString", "coordinates": [[24.999, road_lat], [25.003, road_lat]]}
        road = {"type": "Feature", "id": "way/3", "properties": {"highway": "primary"}, "geometry": line}
        features.append(road)
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def _strict(text: str) -> dict[str, Any]:
    """metrics.json parsed with NaN and ±Infinity refused."""

    def refuse(token: str) -> float:
        raise AssertionError(f"metrics.json holds {token}")

    return json.loads(text, parse_constant=refuse)


def _walk_numbers(value: Any) -> list[float]:
    if isinstance(value, dict):
        return [x for v in value.values() for x in _walk_numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _walk_numbers(v)]
    return [float(value)] if isinstance(value, (int, float)) and not isinstance(value, bool) else []


def _evaluate(
    site: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], heard: bool = True
) -> tuple[dict[str, Any], str]:
    proposal = tmp_path / "p"
    assert main(["propose", str(site), "--lot", "way/1", "--prompt", "a dense woodland",
                 "--out", str(proposal), "-q"]) == 0  # fmt: skip
    capsys.readouterr()
    out = tmp_path / "e"
    assert main(["evaluate", str(proposal / "layout.geojson"), "--out", str(out)]) == 0
    table = capsys.readouterr().out
    metrics = _strict((out / "metrics.json").read_text())
    assert all(math.isfinite(x) for x in _walk_numbers(metrics))
    pictures = {p.name for p in out.iterdir()}
    assert "path_shade.png" in pictures and ("acoustic.png" in pictures) == heard
    return metrics, table


def test_a_lot_without_paths(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 111 m park without footways: path shade absent (null, "—"), everything else finite; the 8
    receivers stand on the grass, at least 15 m from the road."""
    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    metrics, table = _evaluate(_site(tmp_path / "site.geojson", lot, 59.9998), tmp_path, capsys)
    assert metrics["path_shade"] is None and metrics["shaded_fraction"] is None
    assert all(h["path_shade"] is None for h in metrics["path_shade_by_hour"])
    for key in ("svf", "skyline_flatness", "acoustic_db", "acoustic_db_mean", "biomass_kg"):
        assert isinstance(metrics[key], float), key
    assert len(metrics["receivers"]) == 8
    assert metrics["acoustic_db_mean"] == pytest.approx(
        sum(r["attenuation_db"] for r in metrics["receivers"]) / 8, abs=1e-12
    )
    shade_row = next(line for line in table.splitlines() if "path shade" in line)
    assert "—" in shade_row


def test_a_lot_within_15_m_of_the_road(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 39 m × 9 m strip 5 m from a primary road: no room for a receiver 15 m from the road, so the
    acoustic terms are absent as well as the path shade; the views and biomass are there."""
    lot = [(25.0, 60.0), (25.0007, 60.0), (25.0007, 60.00008), (25.0, 60.00008)]
    metrics, table = _evaluate(_site(tmp_path / "site.geojson", lot, 60.000125), tmp_path, capsys)
    for key in ("path_shade", "shaded_fraction", "acoustic_db", "acoustic_db_mean"):
        assert metrics[key] is None, key
    assert metrics["receivers"] == [] and isinstance(metrics["svf"], float)
    assert metrics["biomass_kg"] > 0
    rows = [line for line in table.splitlines() if "acoustic" in line or "receivers, dB" in line]
    assert rows and all("—" in line for line in rows)


def test_a_lot_without_a_road(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """No road on the site and no source given: no noise source, so the acoustic terms are absent
    (null, "—"), there are no receivers and no source, no acoustic picture; the views and the
    biomass are computed as on the same lot with its road."""
    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    metrics, table = _evaluate(_site(tmp_path / "site.geojson", lot, None), tmp_path, capsys, heard=False)
    for key in ("acoustic_db", "acoustic_db_mean", "path_shade", "shaded_fraction"):
        assert metrics[key] is None, key
    assert metrics["receivers"] == [] and metrics["source_m"] is None
    assert isinstance(metrics["svf"], float) and metrics["biomass_kg"] > 0
    rows = [line for line in table.splitlines() if "acoustic" in line or "receivers, dB" in line]
    assert rows and all("—" in line for line in rows)


def test_a_geojson_site_without_feature_ids_is_found_again(tmp_path: Path) -> None:
    """The lot of a GeoJSON site whose features carry no id (``feature/0``) is recorded as the
    default lot, and evaluate reloads it without being told."""
    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    site = _site(tmp_path / "site.geojson", lot, 59.9998)
    doc = json.loads(site.read_text())
    for feature in doc["features"]:
        del feature["id"]
    site.write_text(json.dumps(doc))
    out = tmp_path / "p"
    assert main(["propose", str(site), "--prompt", "a dense woodland", "--out", str(out), "-q"]) == 0
    record = json.loads((out / "layout.geojson").read_text())["greenscapes_site"]
    assert record["lot_id"].startswith("feature/") and record["lot"] is None
    assert main(["evaluate", str(out / "layout.geojson"), "--out", str(tmp_path / "e"), "-q"]) == 0


def test_design_on_a_lot_without_paths_names_the_term_it_cannot_pursue(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The targets preset weighs path shade: on a lot without paths every layout's cost would be
    infinite, so design stops with one line naming the term, exit 2, nothing written."""
    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    site = _site(tmp_path / "site.geojson", lot, 59.9998)
    out = tmp_path / "d"
    code = main(["design", str(site), "--lot", "way/1", "--prompt", "a dense woodland", "--generations", "1",
                 "--executor", "serial", "-q", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert "path_shade (path_shade: needs paths in the lot)" in err
    assert "cannot be computed on this lot" in err and "acoustic" not in err  # the road is there
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_design_leaves_an_unweighted_absent_term_null(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """most-biomass reports path shade with weight 0: the lot without paths is designed, and the
    term is null in metrics.json (strict JSON)."""
    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    site = _site(tmp_path / "site.geojson", lot, 59.9998)
    out = tmp_path / "d"
    args = ["design", str(site), "--lot", "way/1", "--prompt", "a dense woodland", "--generations", "1",
            "--preset", "most-biomass", "--executor", "serial", "-q", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    record = _strict((out / "metrics.json").read_text())
    for stage in ("prior", "refined"):
        assert record[stage]["terms"]["path_shade"] is None and record[stage]["metrics"]["path_shade"] is None
        assert math.isfinite(record[stage]["terms"]["biomass"])


def test_design_without_a_road_names_the_acoustic_term_or_designs_without_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On a lot with neither paths nor a road, targets weighs two terms that cannot be computed:
    design names both in one line (exit 2, nothing written); most-biomass, which weighs neither,
    designs it with the acoustic terms null, and its report says why Fig. 4 is missing."""
    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    site = _site(tmp_path / "site.geojson", lot, None)
    base = ["design", str(site), "--lot", "way/1", "--prompt", "a dense woodland", "--generations", "1",
            "--executor", "serial", "-q"]  # fmt: skip
    out = tmp_path / "d"
    assert main([*base, "--out", str(out)]) == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "path_shade (path_shade: needs paths in the lot)" in err
    assert "acoustic (acoustic_db_mean: needs a road" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert main([*base, "--preset", "most-biomass", "--out", str(out)]) == 0
    record = _strict((out / "metrics.json").read_text())
    assert record["dropped_terms"] == []
    for stage in ("prior", "refined"):
        assert record[stage]["metrics"]["acoustic_db_mean"] is None
        assert record[stage]["terms"]["acoustic"] is None
    assert not (out / "prior" / "acoustic.png").exists() and (out / "prior" / "path_shade.png").exists()
    assert "no acoustic slice: the acoustic terms cannot be computed on this lot" in (
        (out / "report.html").read_text(encoding="utf-8")
    )


def test_a_batch_lot_is_designed_without_the_terms_it_cannot_compute(tmp_path: Path) -> None:
    """A batch's task (``run_lot``, refinement on) on the lot without paths or road: done, the two
    terms weighted 0 and named in metrics.json and in the row's reason; its cost is the remaining
    terms' (cost = Σ over the weighted terms left + regulariser, finite) and refined ≤ prior; the
    lot's report page says so."""
    from greenscapes.batch.task import DONE, BatchRequest, LotTask, run_lot
    from greenscapes.config import SiteConfig
    from greenscapes.optimize.objective import preset
    from greenscapes.site.lot import LotSpec
    from greenscapes.site.read import read_site_features

    lot = [(25.0, 60.0), (25.002, 60.0), (25.002, 60.001), (25.0, 60.001)]
    site = _site(tmp_path / "site.geojson", lot, None)
    config = SiteConfig(margin_m=50.0, resolution_m=0.5)
    features = read_site_features(site, LotSpec.parse("way/1"), config.margin_m)
    request = BatchRequest(prompt="a dense woodland", generations=2)
    record = run_lot(LotTask("way/1", "No Path Park", features, request, config, 7, tmp_path / "lot", "k"))
    row = record["row"]
    assert row["status"] == DONE, row["reason"]
    assert row["reason"] == (
        "designed without path_shade (path_shade: needs paths in the lot); acoustic (acoustic_db_mean: "
        "needs a road (the noise source) and receivers 15 m from it)"
    )
    metrics = _strict((tmp_path / "lot" / "metrics.json").read_text())
    assert [d.split(" ")[0] for d in metrics["dropped_terms"]] == ["path_shade", "acoustic"]
    weights = {name: term["weight"] for name, term in metrics["objective"]["terms"].items()}
    full = {t.name: t.weight for t in preset("targets").terms}
    assert weights == full | {"path_shade": 0.0, "acoustic": 0.0} and full["acoustic"] > 0
    assert math.isfinite(row["prior_cost"]) and row["refined_cost"] <= row["prior_cost"]
    page = (tmp_path / "lot" / "report.html").read_text(encoding="utf-8")
    assert "weighted 0 on this lot</b>: path_shade (path_shade: needs paths in the lot); acoustic" in page
