"""Screenshots of the main pages of the built site, with headless Chromium.

For looking at the pages as a reader does (a wide screen and a phone), after
a build:

    python -m sphinx -W --keep-going -b html docs docs/_build/html
    python docs/screenshots.py                  # desktop, 1280 px wide
    python docs/screenshots.py --phone          # and 390 px wide
    python docs/screenshots.py getting_started api/generated/ahvctl.simulate

writes ``<page>.png`` (and ``<page>.phone.png``) into
``docs/_build/screenshots``.  The browser is, in this order: ``--browser``,
the ``AHVCTL_CHROMIUM`` environment variable, the first of chromium,
chromium-browser, google-chrome, google-chrome-stable and chrome on the
PATH (Debian: ``apt-get install chromium``), else playwright's Chromium
(``pip install playwright``, with its browser installed); the command-line
browser is given the window size, so the shots are as tall as the window,
and playwright takes whole pages.  Without any browser the script stops
with one line saying so (exit status 2).  Not part of the tests: it needs a
browser and a built site.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
SITE = DOCS / "_build" / "html"
OUT = DOCS / "_build" / "screenshots"

#: The pages a first-time reader sees (docnames of the built site).
PAGES = [
    "index",
    "getting_started",
    "model",
    "reproduction",
    "conventions",
    "glossary",
    "about",
    "gallery/index",
    "gallery/notebooks/03_design_your_gains",
    "gallery/examples/fig1_loop",
    "api/index",
    "api/generated/ahvctl",
    "api/generated/ahvctl.simulate",
    "api/generated/ahvctl.sim.loop",
    "api/generated/ahvctl.blocks.observer",
]
#: (suffix, width, height) of a shot.
DESKTOP = ("", 1280, 2400)
PHONE = (".phone", 390, 1800)
COMMAND_LINE_BROWSERS = ("chromium", "chromium-browser", "google-chrome",
                         "google-chrome-stable", "chrome")
#: Milliseconds the page may run before the shot (MathJax, fonts).
SETTLE_MS = 3000


class NoBrowser(RuntimeError):
    """No headless browser to take the screenshots with."""


def find_browser(explicit: str | None = None) -> tuple[str, str | None]:
    """("cli", executable) or ("playwright", None); NoBrowser if none."""
    wanted = explicit or os.environ.get("AHVCTL_CHROMIUM")
    if wanted:
        path = shutil.which(wanted) or (wanted if Path(wanted).is_file()
                                        else None)
        if path is None:
            raise NoBrowser(f"no browser at {wanted!r}")
        return "cli", path
    for name in COMMAND_LINE_BROWSERS:
        path = shutil.which(name)
        if path:
            return "cli", path
    if _playwright_chromium():
        return "playwright", None
    raise NoBrowser(
        "no headless browser found: none of "
        + ", ".join(COMMAND_LINE_BROWSERS)
        + " is on the PATH and playwright's Chromium is not installed "
        "(apt-get install chromium, or pip install playwright and its "
        "browser)")


def _playwright_chromium() -> bool:
    """Whether playwright and its Chromium can be launched."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return False
    try:
        with sync_playwright() as p:
            p.chromium.launch().close()
    except Exception:       # the package without its browser, or no display
        return False
    return True


def shoot_cli(browser: str, url: str, png: Path, width: int,
              height: int) -> None:
    """One screenshot with ``chromium --headless --screenshot``."""
    with tempfile.TemporaryDirectory() as profile:
        cmd = [browser, "--headless", "--disable-gpu", "--hide-scrollbars",
               "--no-first-run", "--no-default-browser-check",
               f"--user-data-dir={profile}",
               f"--window-size={width},{height}",
               f"--virtual-time-budget={SETTLE_MS}",
               f"--screenshot={png}", url]
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            cmd.insert(1, "--no-sandbox")      # Chromium refuses root else
        res = subprocess.run(cmd, capture_output=True, text=True,
                             timeout=120, check=False)
    if res.returncode != 0 or not png.is_file():
        tail = (res.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"{browser} failed on {url}: {tail}")


def shoot_playwright(jobs: list[tuple[str, Path, int, int]]) -> None:
    """Whole-page screenshots with playwright's Chromium."""
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        browser = p.chromium.launch()
        try:
            for url, png, width, height in jobs:
                page = browser.new_page(viewport={"width": width,
                                                  "height": height})
                page.goto(url)
                page.wait_for_timeout(SETTLE_MS)
                page.screenshot(path=str(png), full_page=True)
                page.close()
        finally:
            browser.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pages", nargs="*", help="docnames (default: the main "
                    "pages: " + ", ".join(PAGES) + ")")
    ap.add_argument("--site", type=Path, default=SITE,
                    help="the built site (default docs/_build/html)")
    ap.add_argument("--out", type=Path, default=OUT,
                    help="where the PNG files go (default "
                    "docs/_build/screenshots)")
    ap.add_argument("--phone", action="store_true",
                    help="also take each page 390 px wide")
    ap.add_argument("--browser", help="a Chromium executable")
    args = ap.parse_args(argv)
    prog = Path(sys.argv[0]).name or "screenshots.py"
    pages = args.pages or PAGES
    missing = [p for p in pages if not (args.site / f"{p}.html").is_file()]
    if not (args.site / "index.html").is_file():
        print(f"{prog}: no built site in {args.site}: build it first "
              "(python -m sphinx -W --keep-going -b html docs "
              "docs/_build/html)", file=sys.stderr)
        return 2
    if missing:
        print(f"{prog}: no such page(s) in {args.site}: {missing}",
              file=sys.stderr)
        return 2
    try:
        kind, browser = find_browser(args.browser)
    except NoBrowser as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    sizes = [DESKTOP, PHONE] if args.phone else [DESKTOP]
    jobs = []
    for page in pages:
        for suffix, width, height in sizes:
            png = args.out / f"{page.replace('/', '.')}{suffix}.png"
            url = (args.site / f"{page}.html").resolve().as_uri()
            jobs.append((url, png, width, height))
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        if kind == "playwright":
            shoot_playwright(jobs)
        else:
            for url, png, width, height in jobs:
                shoot_cli(browser, url, png, width, height)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    print(f"{len(jobs)} screenshots in {args.out} "
          f"({'playwright' if kind == 'playwright' else browser})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
