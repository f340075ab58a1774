"""``report.html`` and ``greenscapes report``: one self-contained offline page of a design run.

The page is checked as text (every section, no remote URL, the pictures valid PNGs, the scenes
those of the run) and, under the ``browser`` marker, in Debian's Chromium driven by Playwright from
``file://``: no console error, no request but file:/data:/blob:, a drawn 3D canvas that the
prior/refined toggle changes. Without Chromium the browser tests fail (CI installs it, see
``.ci/run``); set ``GREENSCAPES_NO_BROWSER=1`` to skip them instead.
"""

from __future__ import annotations

import base64
import gzip
import io
import json
import os
import shutil
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from greenscapes.cli import main
from greenscapes.report.page import write_report
from tests.test_design_command import ARGS

SECTIONS = {
    "design",
    "site",
    "plans",
    "metrics",
    "convergence",
    "scene",
    "fig4",
    "fig5",
    "fig6",
    "fig7",
    "fig8",
}
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]


class _Page(HTMLParser):
    """Every element's attributes, and the text of the scene data scripts."""

    def __init__(self) -> None:
        super().__init__()
        self.elements: list[tuple[str, dict[str, str | None]]] = []
        self.scripts: dict[str, str] = {}
        self.title = ""
        self._in: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        self.elements.append((tag, attributes))
        if tag == "script" and attributes.get("id"):
            self._in = attributes["id"]
            self.scripts[self._in] = ""
        elif tag == "title":
            self._in = "<title>"

    def handle_data(self, data: str) -> None:
        if self._in == "<title>":
            self.title += data
        elif self._in is not None:
            self.scripts[self._in] += data

    def handle_endtag(self, tag: str) -> None:
        if tag in ("script", "title"):
            self._in = None


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A design run of two generations on the demo site (serial), as test_design_command makes one."""
    out = tmp_path_factory.mktemp("report") / "run"
    assert main([*ARGS, "--generations", "2", "--executor", "serial", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def report(run: Path) -> Path:
    assert main(["report", str(run), "-q"]) == 0
    return run / "report.html"


def test_every_section_is_there(report: Path) -> None:
    page = _parse(report)
    ids = {a.get("id") for tag, a in page.elements if tag == "section"}
    assert ids == SECTIONS
    assert "Vanha kirkkopuisto" in page.title
    text = report.read_text(encoding="utf-8")
    for needle in ("picturesque clumps and open lawns", "Picturesque landscape park", "targets", "cost E(θ)"):
        assert needle in text, needle


def test_no_remote_reference(report: Path) -> None:
    page = _parse(report)
    for tag, attributes in page.elements:
        for key in ("src", "href"):
            value = (attributes.get(key) or "").strip().lower()
            assert not value.startswith(("http://", "https://", "//")), (tag, key, value[:80])
            if value:
                assert value.startswith(("data:", "#")), (tag, key, value[:80])
        assert tag != "link", attributes
        assert not (tag == "script" and attributes.get("src")), attributes


def test_pictures_are_valid_pngs(report: Path) -> None:
    images = [a for tag, a in _parse(report).elements if tag == "img"]
    # site map, proposal, plans, convergence, 2 × (acoustic, path shade), 2 × 2 fisheye, 2 × 2 × 2 eye, Fig. 8
    assert len(images) == 2 + 1 + 1 + 4 + 4 + 8 + 1
    for attributes in images:
        src = attributes["src"] or ""
        assert src.startswith("data:image/png;base64,"), src[:40]
        data = base64.b64decode(src.split(",", 1)[1], validate=True)
        with Image.open(io.BytesIO(data)) as image:
            image.verify()
        with Image.open(io.BytesIO(data)) as image:
            assert image.format == "PNG"
            assert (str(image.width), str(image.height)) == (attributes["width"], attributes["height"])
        assert attributes.get("alt")


def test_the_scenes_are_the_runs(run: Path, report: Path) -> None:
    scripts = _parse(report).scripts
    for name, file in (("glb-prior", "scene_prior.glb"), ("glb-refined", "scene.glb")):
        assert gzip.decompress(base64.b64decode(scripts[name])) == (run / file).read_bytes()


def test_metrics_table_prior_refined_target(run: Path, report: Path) -> None:
    record = json.loads((run / "metrics.json").read_text())
    text = report.read_text(encoding="utf-8")
    assert f"{record['prior']['cost']:,.3f}" in text and f"{record['refined']['cost']:,.3f}" in text
    assert "toward 0.750 ± 0.050" in text  # the SVF target of the targets preset
    assert 'class="num better"' in text  # the cost fell


def test_same_folder_same_bytes(run: Path, report: Path, tmp_path: Path) -> None:
    again = write_report(run, tmp_path / "again.html")
    assert again.read_bytes() == report.read_bytes()


def test_an_older_run_moved_elsewhere_gets_notes(run: Path, tmp_path: Path) -> None:
    """No trajectory.npz and no scene_prior.glb (a run made before they were written), and the folder
    moved: the report needs nothing outside it."""
    old = tmp_path / "moved" / "old"
    shutil.copytree(
        run, old, ignore=shutil.ignore_patterns("trajectory.npz", "scene_prior.glb", "report.html")
    )
    page = write_report(old)
    assert page == old / "report.html"
    text = page.read_text(encoding="utf-8")
    assert "trajectory.npz is not in this run folder" in text
    assert "scene_prior.glb is not in this run folder" in text
    scripts = _parse(page).scripts
    assert "glb-refined" in scripts and "glb-prior" not in scripts
    assert sorted(p.name for p in old.iterdir() if p.name.startswith(".")) == []


def _bad_metrics(folder: Path, text: str) -> Path:
    folder.mkdir()
    (folder / "metrics.json").write_text(text)
    return folder


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda d: d / "nothing", "no such run folder"),
        (lambda d: (d / "file.txt").write_text("x") and d / "file.txt", "no such run folder"),
        (lambda d: (d / "empty").mkdir() or d / "empty", "has no metrics.json"),
        (lambda d: _bad_metrics(d / "broken", '{"prior": '), "metrics.json: invalid JSON"),
        (lambda d: _bad_metrics(d / "other", '{"prior": {}}'), "metrics.json: not a design run's metrics"),
        (lambda d: _bad_metrics(d / "list", "[1, 2]"), "metrics.json: not a design run's metrics"),
    ],
    ids=["missing", "a file", "no metrics", "broken JSON", "not a design record", "a list"],
)
def test_bad_input_is_one_line_and_exit_2(make: Any, needle: str, tmp_path: Path, capsys) -> None:
    folder = make(tmp_path)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(folder) in lines[0] and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_a_broken_record_beside_metrics_names_its_file(run: Path, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(run / "metrics.json", folder)
    (folder / "manifest.json").write_text("{not json")
    assert main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{folder / 'manifest.json'}: invalid JSON" in err, err
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "metrics.json"]


def test_out_file_and_its_refusals(run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "page.html"
    assert main(["report", str(run), "--out", str(out), "-q"]) == 0
    assert out.is_file() and capsys.readouterr().out == ""
    assert main(["report", str(run), "--out", str(out), "-q"]) == 0  # a previous report is replaced
    foreign = tmp_path / "notes.html"
    foreign.write_text("<p>mine</p>")
    refusals = [(foreign, "not a greenscapes report"), (tmp_path / "no" / "r.html", "does not exist"),
                (tmp_path, "is a folder")]  # fmt: skip
    for target, needle in refusals:
        assert main(["report", str(run), "--out", str(target)]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert foreign.read_text() == "<p>mine</p>"
    assert main(["report", str(run), "--out", str(foreign), "--overwrite", "-q"]) == 0


# --- in the browser ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chromium() -> Iterator[Any]:
    """Debian's Chromium under Playwright; a failure without it unless GREENSCAPES_NO_BROWSER=1."""
    executable = shutil.which("chromium")
    if executable is None:
        if os.environ.get("GREENSCAPES_NO_BROWSER") == "1":
            pytest.skip("GREENSCAPES_NO_BROWSER=1: browser tests skipped")
        pytest.fail("no chromium on PATH: 'apt-get install chromium' (as .ci/run does), "
                    "or set GREENSCAPES_NO_BROWSER=1 to skip the browser tests")  # fmt: skip
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


def _canvas(page: Any) -> np.ndarray:
    return np.asarray(
        Image.open(io.BytesIO(page.locator("#viewer canvas").screenshot())).convert("RGB"), float
    )


@pytest.mark.browser
def test_the_page_draws_its_scenes_offline(chromium: Any, report: Path) -> None:
    page = chromium.new_page(viewport={"width": 1200, "height": 900})
    errors: list[str] = []
    requests: list[str] = []
    failed: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    page.on("requestfailed", lambda r: failed.append(r.url))
    page.goto(report.as_uri())
    page.wait_for_selector("#viewer[data-state=refined], #viewer[data-state=error]", timeout=90_000)
    assert page.get_attribute("#viewer", "data-state") == "refined", page.inner_text(".viewer-status")
    refined = _canvas(page)
    assert refined.std() > 12 and len(np.unique(refined.reshape(-1, 3), axis=0)) > 200
    page.click("button[data-scene=prior]")
    page.wait_for_selector("#viewer[data-state=prior]", timeout=30_000)
    prior = _canvas(page)
    assert prior.shape == refined.shape and np.abs(prior - refined).mean() > 0.2
    assert page.get_attribute("button[data-scene=prior]", "aria-pressed") == "true"
    assert errors == [] and failed == []
    assert requests and all(u.startswith(("file://", "data:", "blob:")) for u in requests), requests
    page.close()


@pytest.mark.browser
def test_without_javascript_everything_but_the_3d_view_shows(chromium: Any, report: Path) -> None:
    context = chromium.new_context(java_script_enabled=False)
    page = context.new_page()
    page.goto(report.as_uri())
    widths = page.eval_on_selector_all("img", "els => els.map(e => e.complete ? e.naturalWidth : 0)")
    assert widths and all(w > 0 for w in widths)
    assert page.inner_text("#viewer .viewer-status").startswith("The 3D view needs JavaScript")
    assert page.is_visible("table.metrics")
    context.close()
