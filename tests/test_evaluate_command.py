"""``greenscapes evaluate``: metrics.json and pictures from a proposed layout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from greenscapes.cli import main


@pytest.fixture(scope="module")
def layout(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("p") / "woodland"
    assert main(["propose", "--prompt", "a dense woodland", "--out", str(out), "-q"]) == 0
    return out / "layout.geojson"


@pytest.fixture(scope="module")
def evaluated(layout: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output folder of one default evaluation of the layout, shared by the tests."""
    out = tmp_path_factory.mktemp("ev") / "default"
    assert main(["evaluate", str(layout), "--out", str(out), "-q"]) == 0
    return out


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def test_metrics_and_pictures(evaluated: Path) -> None:
    out = evaluated
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("svf", "skyline_flatness", "skyline_periodicity", "skyline_fit"):
        assert 0.0 <= metrics[key] <= 1.0
    views = metrics["viewpoints"]
    assert len(views) == 8 and all(0 <= v["svf"] <= 1 for v in views)
    assert metrics["svf"] == pytest.approx(sum(v["svf"] for v in views) / 8)
    for key in ("path_shade", "shaded_fraction"):
        assert 0.0 <= metrics[key] <= 1.0
    assert len(metrics["path_shade_by_hour"]) == 9  # 9-17 h solar time at the solstice in Helsinki
    assert metrics["path_shade"] == pytest.approx(
        sum(h["path_shade"] for h in metrics["path_shade_by_hour"]) / 9
    )
    assert len(metrics["receivers"]) == 8 and all(abs(r["z_m"] - 2.0) < 1e-9 for r in metrics["receivers"])
    assert -1.0 < metrics["acoustic_db"] < 20.0 and metrics["biomass_kg"] > 0.0
    names = {p.name for p in out.iterdir()}
    for i in range(8):
        assert {f"fisheye_{i}.png", f"eye_{i}.png", f"eye_{i}_shaded.png"} <= names
    assert {"path_shade.png", "acoustic.png", "manifest.json"} <= names


def test_fewer_trees_more_sky_less_shade_and_biomass(layout: Path, evaluated: Path, tmp_path: Path) -> None:
    """Dropping every other plant of the layout cannot lower the mean sky view factor, nor raise the
    path shade, and it lowers the biomass."""
    doc = json.loads(layout.read_text())
    sparse = tmp_path / "sparse.geojson"
    sparse.write_text(json.dumps({**doc, "features": doc["features"][::2]}))
    assert main(["evaluate", str(sparse), "--out", str(tmp_path / "sparse"), "-q"]) == 0
    runs = {"full": _metrics(evaluated), "sparse": _metrics(tmp_path / "sparse")}
    assert runs["sparse"]["svf"] >= runs["full"]["svf"]
    assert runs["sparse"]["path_shade"] <= runs["full"]["path_shade"]
    assert runs["sparse"]["biomass_kg"] < runs["full"]["biomass_kg"]


def test_a_skyline_target_given_as_numbers(layout: Path, evaluated: Path, tmp_path: Path) -> None:
    """A given profile replaces the default sinusoid in the fit (the other terms stay), and a flat
    profile scores 0 against every skyline that is not flat itself."""
    target = tmp_path / "target.txt"
    target.write_text("0, 10, 0, 10, 0, 10, 0, 10, 0\n")
    assert main(["evaluate", str(layout), "--out", str(tmp_path / "t"), "--skyline-target", str(target),
                 "-q"]) == 0  # fmt: skip
    given, default = _metrics(tmp_path / "t"), _metrics(evaluated)
    assert 0.0 <= given["skyline_fit"] <= 1.0
    assert [v["skyline_fit"] for v in given["viewpoints"]] != [
        v["skyline_fit"] for v in default["viewpoints"]
    ]
    assert given["svf"] == default["svf"] and given["skyline_flatness"] == default["skyline_flatness"]
    flat = tmp_path / "flat.json"
    flat.write_text("[5, 5, 5]")
    assert (
        main(["evaluate", str(layout), "--out", str(tmp_path / "f"), "--skyline-target", str(flat), "-q"])
        == 0
    )
    metrics = json.loads((tmp_path / "f" / "metrics.json").read_text())
    assert all(v["skyline_fit"] == 0.0 for v in metrics["viewpoints"] if v["skyline_flatness"] < 1.0)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--skyline-target", "TARGET"], "at least two finite numbers"),
        (["--source", "12;4"], "expected 'x,y'"),
        (["--source", "1e6,0"], "outside the site"),
        (["--date", "2025-13-40"], "date"),
    ],
)
def test_bad_evaluate_options(
    layout: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    target = tmp_path / "bad.txt"
    target.write_text("7\n")
    args = [str(target) if a == "TARGET" else a for a in args]
    out = tmp_path / "o"
    assert main(["evaluate", str(layout), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_layout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", str(tmp_path / "missing.geojson"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_same_layout_same_metrics(layout: Path, evaluated: Path, tmp_path: Path) -> None:
    assert main(["evaluate", str(layout), "--out", str(tmp_path / "b"), "-q"]) == 0
    assert (evaluated / "metrics.json").read_bytes() == (tmp_path / "b" / "metrics.json").read_bytes()
    assert (evaluated / "fisheye_0.png").read_bytes() == (tmp_path / "b" / "fisheye_0.png").read_bytes()
