"""Screenshot the summary of a study's report.html in headless chromium, and measure its figures.

    python scripts/report_screenshot.py studies/quick/report.html summary.png

Debian's chromium and chromedriver (``apt-get install chromium chromium-driver``), driven by
selenium: nothing is downloaded. The window is WIDTH px wide at 100 % zoom, so the page shows
at its default width (the body's 1,200 px); the screenshot runs from the top of the page to the
first numbered section (the summary). It also prints, for every figure, the smallest text in
pixels as the browser shows it: the font recorded in the PNG (rlbam.reporting.legibility) x the
PNG's dpi / 72 x the width the browser gives the image / its natural width.
"""

from __future__ import annotations

import argparse
import base64
import io
from pathlib import Path
from typing import Any

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
WIDTH = 1280  # a laptop's browser window; wider than the page's 1,200 px body


def browser(width: int = WIDTH, height: int = 900) -> Any:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", f"--window-size={width},{height}",
                "--force-device-scale-factor=1", "--no-proxy-server", "--disable-background-networking",
                "--hide-scrollbars"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)


SUMMARY_END = """
const hs = [...document.querySelectorAll('h2')];
const end = hs.find(h => /^1\\./.test(h.textContent));
return end ? end.getBoundingClientRect().top + window.scrollY : document.body.scrollHeight;
"""

FIGURES = """
return [...document.querySelectorAll('figure img')].map(
  img => ({src: img.src, shown: img.clientWidth, natural: img.naturalWidth, alt: img.alt}));
"""

BANNER = """
const b = document.querySelector('.banner');
if (!b) return null;
const r = b.getBoundingClientRect();
return {top: r.top, bottom: r.bottom, text: b.textContent, viewport: window.innerHeight};
"""


def figure_text_px(figures: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each embedded figure's smallest text, in px as shown (None where the PNG records none)."""
    from PIL import Image

    from rlbam.reporting.legibility import KEY

    out = []
    for f in figures:
        data = base64.b64decode(f["src"].split(",", 1)[1])
        with Image.open(io.BytesIO(data)) as image:
            pt, dpi = image.info.get(KEY), image.info.get("dpi", (72.0, 72.0))[0]
        scale = f["shown"] / f["natural"] if f["natural"] else 0.0
        px = float(pt) * float(dpi) / 72.0 * scale if pt is not None else None
        out.append({"figure": f["alt"][:60], "png_width": f["natural"], "shown_width": round(f["shown"], 1),
                    "smallest_text_pt": None if pt is None else float(pt), "smallest_text_px": px})
    return out


def screenshot(report: str | Path, out: str | Path, width: int = WIDTH) -> dict[str, Any]:
    """The summary of ``report`` as a PNG at ``out``; returns the banner's box and each figure's text size."""
    driver = browser(width)
    try:
        driver.get(Path(report).resolve().as_uri())
        end = float(driver.execute_script(SUMMARY_END))
        driver.set_window_size(width, int(end) + 140)  # the browser's own bar stays out of the page
        banner = driver.execute_script(BANNER)
        figures = figure_text_px(driver.execute_script(FIGURES))
        driver.save_screenshot(str(out))
        inner = driver.execute_script("return [window.innerWidth, document.body.getBoundingClientRect().width]")
    finally:
        driver.quit()
    return {"screenshot": str(out), "window_width": inner[0], "body_width": inner[1], "banner": banner,
            "figures": figures}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("report", type=Path, help="a report.html written by rlbam study / rlbam report")
    parser.add_argument("out", type=Path, help="the PNG to write")
    parser.add_argument("--width", type=int, default=WIDTH, help=f"browser window width in px (default {WIDTH})")
    args = parser.parse_args()
    result = screenshot(args.report, args.out, args.width)
    print(f"wrote {result['screenshot']} (window {result['window_width']} px, page body {result['body_width']:.0f} px)")
    if result["banner"]:
        print(f"banner at {result['banner']['top']:.0f}-{result['banner']['bottom']:.0f} px: "
              f"{result['banner']['text'][:100]}...")
    else:
        print("no banner (paper scale)")
    for f in result["figures"]:
        px = f["smallest_text_px"]
        print(f"  {f['figure']:<60} PNG {f['png_width']} px shown at {f['shown_width']} px: smallest text "
              f"{f['smallest_text_pt']} pt = {px:.1f} px" if px is not None else f"  {f['figure']}: no record")


if __name__ == "__main__":
    main()
