"""Fixtures of the tools' tests: the headless browser of the viewer's tests (one per module)."""

import pytest

from tests.tamp.tools.browser import BROWSER_FLAGS, CHROMIUM


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install -e '.[dev]')"
    )
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=BROWSER_FLAGS)
        yield b
        b.close()
