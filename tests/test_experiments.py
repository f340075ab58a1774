"""``experiments/run.py --quick`` (every experiment small) into a temporary folder: RESULTS.md and
every experiment's record, table and figure appear, and prior + CMA-ES costs less than the prior."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.paths import REPO

RUN = REPO / "experiments" / "run.py"
RECORDS = ("robustness", "ablation", "objectives", "styles", "surrogates", "acoustic_belt", "runtime", "run")
FIGURES = (
    "fig12_plans.png",
    "fig12_views.png",
    "fig14_styles.png",
    "surrogates_scatter.png",
    "runtime_growth.png",
)
HEADINGS = ("## 1. Robustness", "## 2. Component ablation", "## 3. One objective at a time", "## 4. Style",
            "## 5. Surrogates", "### Acoustics", "## 6. Runtime")  # fmt: skip


def _env() -> dict[str, str]:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src"), env.get("PYTHONPATH", "")])
    return env


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("experiments")
    done = subprocess.run([sys.executable, str(RUN), "--quick", "--out", str(out)], env=_env(),
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["wall_s"] > 0
    return out


@pytest.mark.slow
def test_quick_run_writes_every_record_table_and_figure(quick: Path) -> None:
    results = quick / "results"
    for name in RECORDS:
        assert (results / f"{name}.json").is_file(), name
    for name in FIGURES:
        assert (results / name).stat().st_size > 1000, name
    text = (quick / "RESULTS.md").read_text(encoding="utf-8")
    for heading in HEADINGS:
        assert heading in text, heading
    assert "Not run yet" not in text
    assert text.count("|---|") >= 9  # every section's tables
    assert not (results / ".partial").exists() or not any((results / ".partial").iterdir())


@pytest.mark.slow
def test_prior_plus_cma_costs_less_than_the_prior(quick: Path) -> None:
    record = json.loads((quick / "results" / "ablation.json").read_text(encoding="utf-8"))
    runs = record["runs"]["prior"]
    assert runs and all(r["refined_cost"] < r["prior_cost"] for r in runs)
    assert record["arms"]["prior_cma"]["mean"] < record["arms"]["prior"]["mean"]


def test_an_unknown_experiment_is_one_line_and_exit_2(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, str(RUN), "tables", "--out", str(tmp_path)], env=_env(),
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "unknown experiment 'tables'" in done.stderr
    assert not (tmp_path / "RESULTS.md").exists()
