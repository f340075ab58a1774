"""A layout carries its site: ``evaluate`` finds and checks it, or refuses with one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from greenscapes.cli import main
from tests.paths import OSM_DIR

LONDON = OSM_DIR / "london_moorgate.osm.pbf"
FINSBURY = "way/23105395"


@pytest.fixture(scope="module")
def london(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Finsbury Circus proposal made from a copy of the London extract (so it can be moved)."""
    base = tmp_path_factory.mktemp("bind")
    site = base / "data" / "london.osm.pbf"
    site.parent.mkdir()
    shutil.copy(LONDON, site)
    out = base / "runs" / "london"
    assert (
        main(["propose", str(site), "--lot", FINSBURY, "--prompt", "woodland", "--out", str(out), "-q"]) == 0
    )
    return out


def _error(capsys: pytest.CaptureFixture[str], args: list[str], *needles: str) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err


def test_layout_records_its_site(london: Path) -> None:
    record = json.loads((london / "layout.geojson").read_text())["greenscapes_site"]
    assert record["lot_id"] == FINSBURY and record["lot_name"] == "Finsbury Circus Gardens"
    assert Path(record["file"]).name == "london.osm.pbf" and len(record["sha256"]) == 64
    assert record["config"] == {"margin_m": 50.0, "resolution_m": record["config"]["resolution_m"],
                                "existing_trees": "keep"}  # fmt: skip
    manifest = json.loads((london / "manifest.json").read_text())
    assert manifest["site"] == record


def test_evaluate_finds_the_site_without_being_told(london: Path, tmp_path: Path) -> None:
    """No --site: the London plants are scored on London, not on the demo site."""
    out = tmp_path / "e"
    assert main(["evaluate", str(london / "layout.geojson"), "--out", str(out), "-q"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    n = len(json.loads((london / "layout.geojson").read_text())["features"])
    assert metrics["instances"] == n
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["site"]["lot_id"] == FINSBURY
    assert Path(manifest["inputs"][0]["path"]).name == "london.osm.pbf"
    # the same with the right --site and --lot given
    again = tmp_path / "e2"
    site = Path(manifest["inputs"][0]["path"])
    args = ["evaluate", str(london / "layout.geojson"), "--site", str(site), "--lot", FINSBURY]
    assert main([*args, "--out", str(again), "-q"]) == 0
    assert (again / "metrics.json").read_text() == (out / "metrics.json").read_text()


def test_evaluate_refuses_another_site_file_or_lot(
    london: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    layout = str(london / "layout.geojson")
    demo = Path(__file__).parents[1] / "src" / "greenscapes" / "data" / "demo_site.osm"
    _error(capsys, ["evaluate", layout, "--site", str(demo), "--out", str(tmp_path / "a")], "another file")
    _error(capsys, ["evaluate", layout, "--lot", "way/1", "--out", str(tmp_path / "b")], "not on --lot way/1")
    _error(capsys, ["evaluate", layout, "--margin", "80", "--out", str(tmp_path / "c")], "--margin 50")
    assert not any(tmp_path.iterdir())


def test_evaluate_refuses_a_moved_or_changed_site_file(
    london: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "run"
    shutil.copytree(london, copy)
    record = json.loads((copy / "layout.geojson").read_text())["greenscapes_site"]
    site = Path(record["file"])
    moved = site.with_name("moved.osm.pbf")
    site.rename(moved)
    try:
        _error(capsys, ["evaluate", str(copy / "layout.geojson"), "--out", str(tmp_path / "a")], "is missing")
        # found again beside the layout when both move together (the relative path)
        (tmp_path / "data").mkdir()
        shutil.copy(moved, tmp_path / "data" / "london.osm.pbf")
        sub = tmp_path / "runs"
        sub.mkdir()
        shutil.copytree(copy, sub / "london")
        assert (
            main(["evaluate", str(sub / "london" / "layout.geojson"), "--out", str(tmp_path / "b"), "-q"])
            == 0
        )
        # a changed file is refused
        with (tmp_path / "data" / "london.osm.pbf").open("ab") as fh:
            fh.write(b"\0")
        (tmp_path / "c").mkdir()
        _error(capsys, ["evaluate", str(sub / "london" / "layout.geojson"), "--out", str(tmp_path / "d")],
               "has changed")  # fmt: skip
    finally:
        moved.rename(site)


def test_a_layout_without_a_record_needs_its_site(
    london: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads((london / "layout.geojson").read_text())
    del doc["greenscapes_site"]
    bare = tmp_path / "bare.geojson"
    bare.write_text(json.dumps(doc))
    _error(capsys, ["evaluate", str(bare), "--out", str(tmp_path / "a")], "records no site", "--site")
    # given the demo site instead, the London plants lie outside its lot: refused, not scored
    _error(capsys, ["evaluate", str(bare), "--site", str(Path(__file__).parents[1] / "src" / "greenscapes" /
           "data" / "demo_site.osm"), "--out", str(tmp_path / "b")], "outside lot way/28238099")  # fmt: skip
    record = json.loads((london / "layout.geojson").read_text())["greenscapes_site"]
    ok = ["evaluate", str(bare), "--site", record["file"], "--lot", FINSBURY, "--out", str(tmp_path / "c")]
    assert main([*ok, "-q"]) == 0


def test_an_empty_layout_is_the_bare_site(tmp_path: Path) -> None:
    out = tmp_path / "p"
    assert main(["propose", "--prompt", "woodland", "--out", str(out), "-q"]) == 0
    doc = json.loads((out / "layout.geojson").read_text())
    doc["features"] = []
    empty = tmp_path / "empty.geojson"
    empty.write_text(json.dumps(doc))
    assert main(["evaluate", str(empty), "--out", str(tmp_path / "e"), "-q"]) == 0
    metrics = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert metrics["instances"] == 0 and metrics["biomass_kg"] == 0.0 and 0.0 < metrics["svf"] <= 1.0
