"""Draw docs/styles_contact_sheet.png: the main styles' proposals (the style engine's own images) on
the demo site (Vanha kirkkopuisto), Kaisaniemen puisto, Esplanadinpuisto, the largest park of the
Monaco extract and Finsbury Circus Gardens (London).

    python scripts/make_contact_sheet.py [--seed 1] [--styles formal,picturesque,modernist,...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from greenscapes.config import SiteConfig
from greenscapes.layout.procedural import propose
from greenscapes.layout.styles import load_styles
from greenscapes.pipeline import load_site
from greenscapes.site.raster import conditioning_image

REPO = Path(__file__).resolve().parents[1]
OSM = REPO.parent / "shared" / "data" / "osm"
SITES = (
    (None, None, "Vanha kirkkopuisto (demo)"),
    (OSM / "helsinki_center.osm.pbf", "relation/6627217", "Kaisaniemen puisto"),
    (OSM / "helsinki_center.osm.pbf", "way/28328802", "Esplanadinpuisto"),
    (OSM / "monaco.osm.pbf", None, "Monaco, largest park"),
    (OSM / "london_moorgate.osm.pbf", "way/23105395", "Finsbury Circus"),
)
TILE_W_PX = 420
LABEL_PX = 22


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--styles", default="formal,picturesque,modernist,woodland,infrastructural")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "styles_contact_sheet.png")
    args = parser.parse_args()
    names = args.styles.split(",")
    rows: list[list[tuple[str, Image.Image]]] = []
    for path, lot, title in SITES:
        loaded = load_site(path, lot, SiteConfig())
        ctx = loaded.context()
        base = conditioning_image(loaded.masks)
        r, c = np.nonzero(loaded.masks.lot)
        pad = int(0.08 * max(np.ptp(r), np.ptp(c)))
        box = (max(c.min() - pad, 0), max(r.min() - pad, 0), c.max() + pad, r.max() + pad)
        tiles = []
        for name in names:
            image = Image.fromarray(propose(ctx, base, load_styles()[name], args.seed).image).crop(box)
            height = round(image.height * TILE_W_PX / image.width)
            tiles.append(
                (f"{name} - {title} (seed {args.seed})", image.resize((TILE_W_PX, height), Image.LANCZOS))
            )
        rows.append(tiles)
    heights = [max(t.height for _, t in tiles) + LABEL_PX for tiles in rows]
    sheet = Image.new("RGB", (TILE_W_PX * len(names), sum(heights)), "white")
    draw = ImageDraw.Draw(sheet)
    y = 0
    for tiles, h in zip(rows, heights, strict=True):
        for col, (label, tile) in enumerate(tiles):
            sheet.paste(tile, (col * TILE_W_PX, y + LABEL_PX))
            draw.text((col * TILE_W_PX + 6, y + 5), label, fill="black")
        y += h
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.out, optimize=True)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
