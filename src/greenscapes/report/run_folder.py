"""A ``greenscapes design`` run folder, read for its report: the JSON records checked once, where they
enter, and the paths of the optional files.

Only ``metrics.json`` is required; every other file may be missing (an older run, a folder still
being staged), and the report then says so where the file would have been shown.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from greenscapes.errors import InputError
from greenscapes.site.geojson import load_json

#: The record every design run writes, and the keys the report reads from it.
METRICS_FILE = "metrics.json"
_METRICS_KEYS = ("objective", "prior", "refined")
_SUMMARY_KEYS = ("metrics", "cost")


def _optional_record(path: Path) -> dict[str, Any]:
    """The JSON object of ``path``, or ``{}`` when the file is missing."""
    if not path.is_file():
        return {}
    value = load_json(path)
    if not isinstance(value, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(value).__name__}")
    return value


@dataclass(frozen=True, slots=True)
class RunFolder:
    """The records of a design run folder.

    Attributes
    ----------
    path
        The folder.
    metrics
        ``metrics.json``: the objective, the prior's and the refined layout's metrics, terms, cost.
    manifest, proposal, site
        ``manifest.json`` (resolved configuration), ``proposal.json`` (resolved style),
        ``site.json`` (CRS, local origin, lot); ``{}`` where the file is missing.
    """

    path: Path
    metrics: dict[str, Any]
    manifest: dict[str, Any]
    proposal: dict[str, Any]
    site: dict[str, Any]

    def file(self, name: str) -> Path | None:
        """``path / name`` if that file exists, else None."""
        candidate = self.path / name
        return candidate if candidate.is_file() else None

    @property
    def lot_name(self) -> str:
        """The lot's name (else its id; else "design run")."""
        for record in (self.manifest.get("site") or {}, self.site):
            for key in ("lot_name", "lot_id"):
                if record.get(key):
                    return str(record[key])
        return "design run"


def read_run(run_dir: Path) -> RunFolder:
    """Read the records of the design run folder ``run_dir``.

    Raises
    ------
    InputError
        ``run_dir`` is not a folder, has no ``metrics.json``, or a JSON record is broken or not
        that of a design run.
    """
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: no such run folder")
    metrics_path = run_dir / METRICS_FILE
    if not metrics_path.is_file():
        raise InputError(f"{run_dir}: has no {METRICS_FILE}; expected a 'greenscapes design' run folder")
    metrics = load_json(metrics_path)
    if not isinstance(metrics, dict) or any(not isinstance(metrics.get(k), dict) for k in _METRICS_KEYS):
        raise InputError(f"{metrics_path}: not a design run's metrics (needs {', '.join(_METRICS_KEYS)})")
    for key in ("prior", "refined"):
        if any(k not in metrics[key] for k in _SUMMARY_KEYS):
            raise InputError(f"{metrics_path}: '{key}' lacks {' or '.join(_SUMMARY_KEYS)}")
    return RunFolder(
        path=run_dir,
        metrics=metrics,
        manifest=_optional_record(run_dir / "manifest.json"),
        proposal=_optional_record(run_dir / "proposal.json"),
        site=_optional_record(run_dir / "site.json"),
    )
