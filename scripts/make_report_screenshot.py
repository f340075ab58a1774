"""Draw docs/report.png: a full-page screenshot of a design run's report.html, 1200 px wide, taken by
Debian's Chromium under Playwright once the 3D view has drawn the refined scene, reduced to 100
colours by pngquant (Debian package ``pngquant``; no dithering, so that flat colours stay flat and
the file stays near half a megabyte).

    python scripts/make_report_screenshot.py RUN_DIR [--out docs/report.png]

The run folder of the picture in the repository: ``greenscapes design --prompt "picturesque clumps
and open lawns" --generations 30 --executor serial --out RUN_DIR``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from pathlib import Path

from greenscapes.report.page import write_report

REPO = Path(__file__).resolve().parents[1]
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "report.png")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        page_path = write_report(args.run_dir, Path(tmp) / "report.html")
        raw = Path(tmp) / "raw.png"
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto(page_path.as_uri())
            page.wait_for_selector("#viewer[data-state=refined]", timeout=120_000)
            page.screenshot(path=str(raw), full_page=True)
            browser.close()
        subprocess.run(["pngquant", "--force", "--speed", "1", "--nofs", "--strip", "100",
                        "--output", str(args.out), str(raw)], check=True)  # fmt: skip
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
