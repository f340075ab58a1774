"""``greenscapes design`` end to end: outputs, the same files on every executor, resume after a
real kill -9, bad input."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from greenscapes.cli import main

ARGS = ["design", "--prompt", "picturesque clumps and open lawns", "--seed", "2", "-q"]


def _files(folder: Path) -> dict[str, bytes]:
    """Every file of a run folder; history.csv without its wall_s column (a measurement)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            data = path.read_bytes()
            if path.name == "history.csv":
                rows = list(csv.DictReader(io.StringIO(data.decode())))
                data = json.dumps([{k: v for k, v in r.items() if k != "wall_s"} for r in rows]).encode()
            out[str(path.relative_to(folder))] = data
    return out


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("design") / "serial"
    assert main([*ARGS, "--generations", "3", "--executor", "serial", "--out", str(out)]) == 0
    return out


def test_outputs(serial: Path) -> None:
    names = {p.name for p in serial.iterdir()}
    assert {
        "layout.geojson",
        "layout_prior.geojson",
        "scene.glb",
        "metrics.json",
        "history.csv",
        "manifest.json",
        "convergence.png",
        "prior",
        "refined",
        "site_map.png",
        "proposal.png",
        "report.html",
        "scene_prior.glb",
        "trajectory.npz",
    } <= names
    with np.load(serial / "trajectory.npz") as t:  # the prior, then one mean per generation
        assert t["z_prime"].shape == (4, len(t["cls"]), 6)
        assert np.allclose(t["z_prime"][0], t["species_mu"][t["species_prior"]], atol=1e-5)
    record = json.loads((serial / "metrics.json").read_text())
    assert record["objective"]["name"] == "targets" and record["generations"] == 3
    for key in ("prior", "refined"):
        assert set(record[key]) >= {"metrics", "terms", "cost", "instances"}
        assert "acoustic_db_mean" in record[key]["metrics"]
    assert record["refined"]["cost"] <= record["prior"]["cost"]
    rows = list(csv.DictReader((serial / "history.csv").open()))
    assert [int(r["generation"]) for r in rows] == [1, 2, 3]
    assert {"generation", "best_cost", "mean_cost", "substitutions", "wall_s", "term_svf"} <= set(rows[0])
    assert {p.name for p in (serial / "refined").iterdir()} >= {"fisheye_0.png", "eye_0.png", "acoustic.png",
                                                                 "path_shade.png"}  # fmt: skip
    assert not list(serial.parent.glob(".*checkpoint*"))
    # the refined layout is scored on its own site by evaluate, as any layout
    assert main(["evaluate", str(serial / "layout.geojson"), "--out", str(serial.parent / "e"), "-q"]) == 0


def test_every_executor_writes_the_same_files(serial: Path, tmp_path: Path) -> None:
    for executor, workers in (("processes", "2"), ("processes", "1"), ("dask", "2")):
        out = tmp_path / f"{executor}{workers}"
        args = [*ARGS, "--generations", "3", "--executor", executor, "--workers", workers, "--out", str(out)]
        assert main(args) == 0
        assert _files(out) == _files(serial), (executor, workers)


def test_a_running_dask_scheduler_by_address_writes_the_same_files(serial: Path, tmp_path: Path) -> None:
    """--scheduler ADDRESS: a scheduler and one worker started as the dask-scheduler and dask-worker
    commands would be (separate processes), the run sent to it by address."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = tmp_path / "scheduler"
        args = [*ARGS, "--generations", "3", "--executor", "dask", "--scheduler", cluster.scheduler_address,
                "--out", str(out)]  # fmt: skip
        assert main(args) == 0
    assert _files(out) == _files(serial)


def test_resume_after_kill_9_ends_with_the_uninterrupted_files(serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    command = [sys.executable, "-m", "greenscapes", *ARGS, "--generations", "3", "--executor", "serial",
               "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(command, env=env)
    state = tmp_path / ".killed.checkpoint" / "state.pkl"
    deadline = time.monotonic() + 120
    while not state.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert state.exists(), "no checkpoint was written"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    assert (
        main([*ARGS, "--generations", "3", "--executor", "serial", "--out", str(out), "--resume", str(out)])
        == 0
    )
    assert _files(out) == _files(serial)
    assert not state.parent.exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--preset", "prettiest"], "no such preset"),
        (["--generations", "0"], "--generations must be at least 1"),
        (["--objective", "missing.toml"], "no such file"),
        (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
        (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler needs --executor dask"),
    ],
)
def test_bad_design_input(
    args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main([*ARGS, "--generations", "2", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not out.exists()


def test_resume_of_another_configuration_is_refused(serial: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "r"
    (tmp_path / ".r.checkpoint").mkdir()
    import pickle

    with (tmp_path / ".r.checkpoint" / "state.pkl").open("wb") as fh:
        pickle.dump({"key": "another", "search": None}, fh)
    assert main([*ARGS, "--generations", "2", "--out", str(out), "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert "another configuration" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_prior_existing_without_mapped_trees_refines_nothing_and_says_so(tmp_path: Path) -> None:
    """The demo lot has no mapped trees: ``--prior existing`` has nothing to refine, so no search runs
    (pycma refuses a dimension of 0) and the refined layout is the prior."""
    out = tmp_path / "none"
    assert main(["design", "--prior", "existing", "--generations", "2", "--executor", "serial",
                 "--out", str(out), "-q"]) == 0  # fmt: skip
    record = json.loads((out / "metrics.json").read_text())
    assert record["search_dimension"] == 0 and record["population"] == 0
    assert record["refined"]["cost"] == record["prior"]["cost"]
