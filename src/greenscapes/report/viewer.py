"""The report's interactive 3D view: the vendored three.js bundle and the viewer script inlined, the
prior and the refined scene (``scene_prior.glb``, ``scene.glb``) inlined as base64.

Everything is inline because Chromium blocks ES-module imports and ``fetch()`` from ``file://``
pages. The scenes are gzipped before the base64 (a quarter smaller: the page stays small enough to
mail) and the viewer unpacks them itself (``atob``, the browser's ``DecompressionStream``), so the
page makes no request of any kind. ``vendor/viewer.bundle.js`` is made by
``scripts/vendor_viewer.sh`` (see ``vendor/README.md``).
"""

from __future__ import annotations

import base64
import gzip
from importlib.resources import files
from pathlib import Path

from greenscapes.report.html import note

_HERE = files("greenscapes") / "report"
#: The scenes the view switches between: (name, file of the run folder).
SCENES = (("prior", "scene_prior.glb"), ("refined", "scene.glb"))


def viewer_scripts() -> str:
    """The two ``<script>`` elements that run the view: three.js (vendored) and the viewer."""
    bundle = (_HERE / "vendor" / "viewer.bundle.js").read_text(encoding="utf-8")
    viewer = (_HERE / "static" / "viewer.js").read_text(encoding="utf-8")
    return f"<script>{bundle}</script>\n<script>{viewer}</script>"


def viewer_block(glb: dict[str, Path | None]) -> str:
    """The view's HTML: the canvas, the prior/refined buttons, the state line (which says, until the
    viewer replaces it, that the view needs JavaScript), the scenes as gzipped base64 data; a note
    where a scene is missing."""
    present = {name: path for name, path in glb.items() if path is not None}
    if not present:
        return note("no scene.glb in this run folder: no 3D view")
    data = "".join(
        f'<script type="application/octet-stream" id="glb-{name}" data-encoding="gzip+base64">'
        f"{base64.b64encode(gzip.compress(path.read_bytes(), 6, mtime=0)).decode('ascii')}</script>"
        for name, path in present.items()
    )
    buttons = "".join(
        f'<button type="button" data-scene="{name}" aria-pressed="false" disabled>{name}</button>'
        for name, _ in SCENES
    )
    missing = [f"{dict(SCENES)[n]} is not in this run folder (an older run): only the {', '.join(present)} "
               "scene is shown" for n in glb if glb[n] is None]  # fmt: skip
    return (
        '<div id="viewer" data-state="loading">'
        f'<div class="viewer-bar"><span class="toggle" role="group" aria-label="scene">{buttons}</span>'
        '<span class="viewer-status" aria-live="polite">The 3D view needs JavaScript and WebGL (everything '
        "else on this page works without).</span>"
        '<span class="hint">drag: orbit · right-drag: pan · wheel: zoom</span></div>'
        '<canvas aria-label="3D view of the layout"></canvas></div>'
        + "".join(note(m) for m in missing)
        + data
    )
