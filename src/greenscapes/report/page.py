"""``report.html``: one self-contained, offline page of a ``greenscapes design`` run folder.

The page holds everything it shows: the pictures as PNG data URIs, the 3D viewer (three.js,
vendored) and the two scenes as base64, the CSS inline; a Content-Security-Policy forbids every
request, so that it opens the same from a mail attachment, a USB stick or ``file://``. Sections:
the design (prompt, resolved style, objective preset, search), the site, the plans of the prior and
the refined layout, the metrics table, the convergence, the 3D view, and the method paper's figures
prior vs refined: the acoustic slice (Fig. 4), path shade with biomass (Fig. 5), fisheye sky views
(Fig. 6), eye-level skylines (Fig. 7) and the CMA-ES trajectory among the species kernels (Fig. 8).
Everything but the 3D view works without JavaScript.

The page reads nothing outside the run folder (so it can be written into a folder still being
staged) and writes only its own file; the same folder gives the same bytes.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from greenscapes import __version__
from greenscapes.errors import OutputError
from greenscapes.export.outdir import write_atomic
from greenscapes.report import sections
from greenscapes.report.html import esc
from greenscapes.report.run_folder import RunFolder, read_run
from greenscapes.report.viewer import viewer_scripts

#: The report's file name in a run folder.
REPORT_FILE = "report.html"
#: The page's generator meta tag: how a report is told from other files.
GENERATOR = '<meta name="generator" content="greenscapes report">'
#: No request of any kind: scripts and styles inline, pictures as data URIs.
_CSP = "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data: blob:"


def report_html(run: RunFolder) -> str:
    """The page of a run folder's records and files, as HTML text."""
    css = (files("greenscapes") / "report" / "static" / "report.css").read_text(encoding="utf-8")
    parts = sections.all_sections(run)
    nav = "".join(f'<li><a href="#{esc(ident)}">{esc(label)}</a></li>' for ident, label, _ in parts)
    body = "\n".join(html for _, _, html in parts)
    title = f"{run.lot_name}: vegetation design"
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{_CSP}">
<meta name="viewport" content="width=device-width, initial-scale=1">
{GENERATOR}
<title>{esc(title)}</title>
<style>{css}</style>
</head>
<body>
<header><h1>{esc(title)}</h1><p class="sub">{esc(sections.subtitle(run))}</p></header>
<nav><ul>{nav}</ul></nav>
<main>
{body}
</main>
<footer><p>Written by greenscapes {esc(__version__)} from the run folder's files; one file, offline.
3D view: three.js (MIT licence), vendored.</p></footer>
{viewer_scripts()}
</body>
</html>
"""


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` (:func:`~greenscapes.export.outdir.write_atomic`), into an
    existing folder."""
    if not path.parent.is_dir():
        raise OutputError(f"{path}: its folder {path.parent} does not exist")
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or type(exc).__name__})") from None


def write_report(run_dir: Path, out: Path | None = None) -> Path:
    """Write the report page of the design run folder ``run_dir`` to ``out`` (default
    ``run_dir/report.html``); returns the path written.

    Raises
    ------
    InputError
        ``run_dir`` is not a design run folder (:func:`~greenscapes.report.run_folder.read_run`), or
        one of its files is broken.
    OutputError
        The folder of ``out`` does not exist.
    """
    run = read_run(run_dir)
    target = run_dir / REPORT_FILE if out is None else out
    if target.is_dir():
        raise OutputError(f"{target}: is a folder; give the report's file name")
    _write_atomic(target, report_html(run))
    return target
