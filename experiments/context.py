"""The settings an experiment runs with: where it writes, quick or full, and its executor."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenscapes.export.outdir import write_json


@dataclass(frozen=True)
class Context:
    """``out``: the folder of RESULTS.md; figures and JSON records go to ``out/results/``. ``quick``:
    every experiment small (the CI test). ``executor``/``workers``: where the demo's candidates are
    scored (the method's runs on the demo use ``processes``, every core)."""

    out: Path
    quick: bool
    executor: str = "processes"
    workers: int | None = None

    @property
    def results(self) -> Path:
        """``out/results/``, created."""
        folder = self.out / "results"
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    def pick(self, quick: Any, full: Any) -> Any:
        """The quick or the full setting."""
        return quick if self.quick else full

    def figure(self, name: str) -> Path:
        """The path of a figure ``results/NAME``."""
        return self.results / name

    def save(self, name: str, record: dict[str, Any]) -> None:
        """``results/NAME.json``."""
        write_json(self.results / f"{name}.json", record)
