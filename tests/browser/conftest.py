"""The browser the dashboard's tests drive: Debian's Chromium through Playwright, headless, with
software WebGL."""

import time
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"  # screenshots


@pytest.fixture
def browser():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no browser: {CHROMIUM} is not installed (apt-get install chromium)")
    playwright = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def open_page(browser, port: int, height: int = 800):
    """A page on the dashboard at `port`, once its server answers."""
    page = browser.new_page(viewport={"width": 1280, "height": height})
    for _ in range(50):
        try:
            page.goto(f"http://127.0.0.1:{port}")
            return page
        except Exception:
            time.sleep(0.2)
    page.goto(f"http://127.0.0.1:{port}")  # the last try raises what went wrong
    return page
