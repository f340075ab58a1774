"""``greenscapes report``: rebuild the report page of a design run folder
(:func:`greenscapes.report.page.write_report`: one offline ``report.html``).

The page is written over a previous greenscapes report, never over another file unless told
(``overwrite``), so that a typo in ``--out`` cannot destroy someone's document.
"""

from __future__ import annotations

from pathlib import Path

from greenscapes.errors import OutputError
from greenscapes.progress import QUIET, Progress
from greenscapes.report.page import GENERATOR, REPORT_FILE, write_report
from greenscapes.report.run_folder import read_run


def _is_report(path: Path) -> bool:
    """Whether ``path`` is a page that greenscapes wrote (its generator meta tag, in its head)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return GENERATOR.encode() in head


def run_report(
    run_dir: Path, out: Path | None = None, overwrite: bool = False, progress: Progress = QUIET
) -> Path:
    """Write the report page of ``run_dir`` to ``out`` (default ``run_dir/report.html``); returns
    the path written.

    Raises
    ------
    InputError
        ``run_dir`` is not a design run folder, or one of its files is broken.
    OutputError
        ``out`` is a folder, its folder does not exist, or it is a file that is no greenscapes
        report and ``overwrite`` is not given.
    """
    read_run(run_dir)  # the input is checked before anything is looked at on the output side
    target = run_dir / REPORT_FILE if out is None else out
    if target.is_file() and not overwrite and not _is_report(target):
        raise OutputError(f"{target}: exists and is not a greenscapes report; give --overwrite to replace it")
    with progress.step("report written") as info:
        path = write_report(run_dir, target)
        info["detail"] = f"{path.stat().st_size / 1e6:.1f} MB"
    return path
