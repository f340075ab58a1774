"""Output folders: never merged with foreign files, a previous run of the same command replaced
whole, the rest refused unless --overwrite; careless numbers refused with one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from greenscapes.cli import main


def _one_line(capsys: pytest.CaptureFixture[str], *needles: str) -> None:
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err


def test_a_foreign_folder_is_refused_unless_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    assert main(["site", "--out", str(out)]) == 2
    _one_line(capsys, "not empty", "--overwrite")
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    assert main(["site", "--out", str(out), "--overwrite", "-q"]) == 0
    assert not (out / "thesis.tex").exists() and (out / "site.png").exists()


def test_another_commands_run_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    assert main(["site", "--out", str(out), "-q"]) == 0
    before = sorted(p.name for p in out.iterdir())
    assert main(["propose", "--prompt", "formal", "--out", str(out)]) == 2
    _one_line(capsys, "a 'greenscapes site' run")
    assert sorted(p.name for p in out.iterdir()) == before
    assert json.loads((out / "manifest.json").read_text())["command"] == "site"


def test_an_empty_folder_is_used(tmp_path: Path) -> None:
    out = tmp_path / "empty"
    out.mkdir()
    assert main(["site", "--out", str(out), "-q"]) == 0
    assert (out / "site.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--seed", "1.5"], "--seed must be a whole number"),
        (["--density", "-2"], "--density must be a positive factor"),
        (["--spacing", "0"], "--spacing must be a positive number"),
        (["--prior", "existing"], "--prompt is not used with --prior"),
        (["--sketch", "a.png", "--boxes", "b.json"], "give one of --sketch, --boxes"),
        (["--prior", "existing", "--existing", "remove"], "--existing keep"),
        (["--existing", "felled"], "invalid choice"),
    ],
)
def test_careless_propose_options(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    prompt = (
        [] if "--sketch" in args or ("--existing" in args and "--prior" in args) else ["--prompt", "formal"]
    )
    assert main(["propose", *prompt, *args, "--out", str(out)]) == 2
    _one_line(capsys, needle)
    assert not out.exists()


def test_progress_on_stderr_unless_quiet(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["propose", "--prompt", "woodland", "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line.split(" (")[0].split(" in ")[0] for line in err] == [
        "greenscapes: site and inputs read", "greenscapes: proposed", "greenscapes: files written"
    ]  # fmt: skip
    assert main(["propose", "--prompt", "woodland", "--out", str(tmp_path / "b"), "-q"]) == 0
    assert capsys.readouterr().err == ""
