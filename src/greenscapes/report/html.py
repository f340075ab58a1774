"""The report page's HTML building blocks: escaped text, pictures as PNG data URIs, figures, pairs of
figures (prior | refined) and sections.

Every picture is inlined (``data:image/png;base64,…``), so that the page is one file that works
offline and can be mailed; its width and height are written from the PNG header, so that the page
does not reflow while it loads.
"""

from __future__ import annotations

import base64
import html
import io
import struct
from pathlib import Path
from typing import Any

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A section of the page: (id, navigation label, HTML).
Section = tuple[str, str, str]


def esc(text: object) -> str:
    """``text`` as HTML text or attribute value (``&``, ``<``, ``>``, quotes escaped)."""
    return html.escape(str(text), quote=True)


def png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) [px] of PNG bytes from their IHDR chunk, or None if ``data`` is not a PNG."""
    if len(data) < 24 or not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def figure_png(fig: Any, dpi: float = 100) -> bytes:
    """A matplotlib figure as palette PNG bytes (256 colours by median cut, no dithering: a third
    of the RGBA PNG's size, the plots' flat colours kept) without metadata, so that the same figure
    gives the same bytes; closes the figure."""
    from PIL import Image

    from greenscapes.report.plots import pyplot

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})
    pyplot().close(fig)
    buffer.seek(0)
    with Image.open(buffer) as image:
        rgb = image.convert("RGB")
    palette = rgb.quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = io.BytesIO()
    palette.save(out, format="PNG", optimize=True)
    return out.getvalue()


def note(text: str) -> str:
    """A paragraph that says what is not shown and why."""
    return f'<p class="note">{esc(text)}</p>'


def img(data: bytes, alt: str) -> str:
    """An ``<img>`` of PNG bytes as a data URI (a note if the bytes are not a PNG)."""
    size = png_size(data)
    if size is None:
        return note(f"{alt}: not a PNG picture")
    uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    return f'<img src="{uri}" width="{size[0]}" height="{size[1]}" alt="{esc(alt)}">'


def figure(body: str, caption: str = "") -> str:
    """A ``<figure>`` of ``body`` (HTML) with an optional caption (text)."""
    cap = f"<figcaption>{esc(caption)}</figcaption>" if caption else ""
    return f"<figure>{body}{cap}</figure>"


def picture(path: Path | None, alt: str, caption: str = "") -> str:
    """A run folder's PNG as a figure, or a note naming the missing file."""
    if path is None:
        return note(f"{alt}: not in this run folder")
    return figure(img(path.read_bytes(), alt), caption)


def pair(left: str, right: str, cls: str = "pair") -> str:
    """Two blocks side by side (one above the other on a narrow screen)."""
    return f'<div class="{cls}">{left}{right}</div>'


def section(ident: str, title: str, body: str, intro: str = "") -> str:
    """A ``<section id=…>`` with its heading, an optional introduction (text) and ``body`` (HTML)."""
    lead = f'<p class="intro">{esc(intro)}</p>' if intro else ""
    return f'<section id="{esc(ident)}"><h2>{esc(title)}</h2>{lead}{body}</section>'
