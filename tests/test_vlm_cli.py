"""``greenscapes propose --backend …`` and ``--proposals K`` through the command line."""

from __future__ import annotations

import json
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from greenscapes import pipeline
from greenscapes.cli import main
from tests.test_propose_command import OUTPUTS
from tests.vlm_replies import PROMPT, Recorded, recorded
from tests.vlm_server import Reply, VlmServer, gemini_error

pytestmark = pytest.mark.vlm

KEY = "AIza-test-SECRET-never-written-0042"
PROPOSAL_FILES = {
    "proposal.png",
    "proposal_overlay.png",
    "instances.geojson",
    "viewpoints.geojson",
    "proposal.json",
    "layout.geojson",
    "scene.glb",
    "repair.json",
}


@pytest.fixture(autouse=True)
def no_user_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Neither the user's key nor their config file reaches a test."""
    for name in ("GEMINI_API_KEY", "GOOGLE_API_KEY", "OPENAI_API_KEY", "GREENSCAPES_VLM_CONFIG"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))


@pytest.fixture(scope="module")
def server() -> Iterator[VlmServer]:
    srv = VlmServer()
    with srv.running():
        yield srv


@pytest.fixture(scope="module")
def rec() -> Recorded:
    return recorded()


def _no_site(*args: object) -> None:
    raise AssertionError("the site was loaded before the backend was checked")


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--backend", "gemini"], "needs an API key: set GEMINI_API_KEY"),
        (
            ["--backend", "openai", "--base-url", f"http://127.0.0.1:{_closed_port()}/v1"],
            "endpoint unreachable",
        ),
        (["--backend", "gemini", "--vlm-config", "missing.toml"], "missing.toml: VLM config file not found"),
        (["--backend", "claude"], "invalid choice"),
        (["--proposals", "0"], "--proposals must be at least 1"),
        (["--sketch", "x.png", "--proposals", "2"], "apply to style proposals"),
    ],
)
def test_fails_fast_with_one_line(
    args: list[str],
    needle: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(pipeline, "load_site", _no_site)
    out = tmp_path / "o"
    assert main(["propose", "--prompt", "formal", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and not out.exists()


def test_missing_extra(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "openai", None)
    assert main(["propose", "--prompt", "formal", "--backend", "openai", "--out", str(tmp_path / "o")]) == 2
    assert "pip install 'greenscapes[vlm]'" in capsys.readouterr().err


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_three_offline_proposals_side_by_side(tmp_path: Path) -> None:
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert (
            main(["propose", "--prompt", PROMPT, "--proposals", "3", "--seed", "2", "--out", str(out), "-q"])
            == 0
        )
        runs.append(_files(out))
    assert runs[0] == runs[1]  # deterministic
    a = tmp_path / "a"
    for i in (1, 2, 3):
        assert {p.name for p in (a / f"proposal_{i}").iterdir()} == PROPOSAL_FILES
        assert json.loads((a / f"proposal_{i}" / "proposal.json").read_text())["seed"] == 1 + i
    assert not (a / "proposal.png").exists() and (a / "site.png").exists()
    summary = json.loads((a / "proposals.json").read_text())["proposals"]
    assert [row["folder"] for row in summary] == ["proposal_1", "proposal_2", "proposal_3"]
    assert len({(a / f"proposal_{i}" / "proposal.png").read_bytes() for i in (1, 2, 3)}) == 3
    manifest = json.loads((a / "manifest.json").read_text())
    assert [p["backend"] for p in manifest["proposals"]] == ["offline"] * 3
    one = tmp_path / "one"
    assert main(["propose", "--prompt", PROMPT, "--seed", "2", "--out", str(one), "-q"]) == 0
    single = _files(one)
    assert set(single) >= OUTPUTS and not (one / "proposal_1").exists()
    for name in PROPOSAL_FILES:
        assert single[name] == runs[0][f"proposal_1/{name}"], name


def _script_good(server: VlmServer, rec: Recorded) -> None:
    server.script(
        edit=[Reply(image_png=rec.good_png)],
        boxes=[Reply(text=rec.boxes_json)],
        viewpoints=[Reply(text=rec.viewpoints_json)],
    )


def _assert_key_nowhere(out: Path, out_text: str, err_text: str) -> None:
    assert KEY not in out_text and KEY not in err_text
    for name, data in _files(out).items():
        assert KEY.encode() not in data, name


def test_gemini_through_the_cli(
    server: VlmServer,
    rec: Recorded,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("GEMINI_API_KEY", KEY)
    _script_good(server, rec)
    out = tmp_path / "g"
    args = ["propose", "--prompt", PROMPT, "--backend", "gemini", "--base-url", server.url, "--out", str(out)]
    assert main([*args, "--image-model", "img-test", "--vlm-timeout", "5"]) == 0
    assert {p.name for p in out.iterdir()} >= OUTPUTS
    assert server.log[0].path == "/v1beta/models/img-test:generateContent"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["proposer"]["backend"] == "gemini" and manifest["proposer"]["image_model"] == "img-test"
    (proposal,) = manifest["proposals"]
    assert proposal["backend"] == "gemini" and proposal["edit"]["model"] == "img-test"
    assert proposal["edit"]["prompt"] == rec.inputs.style.prompt and proposal["instances_from"] == "boxes"
    record = json.loads((out / "proposal.json").read_text())
    assert record["source"] == "gemini:style:picturesque" and record["viewpoints_from"] == "vlm"
    streams = capsys.readouterr()
    assert "wrote" in streams.out
    _assert_key_nowhere(out, streams.out, streams.err)


def test_gemini_fallback_through_the_cli(
    server: VlmServer,
    rec: Recorded,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    config = tmp_path / "vlm.toml"
    config.write_text(f'attempts = 1\n[gemini]\napi_key = "{KEY}"\nbase_url = "{server.url}"\n')
    server.script(edit=[Reply(status=503, error=gemini_error(503, "UNAVAILABLE"))])
    out = tmp_path / "f"
    args = ["propose", "--prompt", PROMPT, "--backend", "gemini", "--vlm-config", str(config)]
    assert main([*args, "--proposals", "2", "--out", str(out), "-q"]) == 0
    streams = capsys.readouterr()
    err = streams.err
    assert err.count("\n") == 2 and err.count("gemini") == 2 and "HTTP 503" in err
    manifest = json.loads((out / "manifest.json").read_text())
    assert [p["backend"] for p in manifest["proposals"]] == ["offline", "offline"]
    assert all("HTTP 503" in p["fallback_reason"] for p in manifest["proposals"])
    assert (out / "proposal_2" / "proposal.json").exists()
    _assert_key_nowhere(out, streams.out, streams.err)
