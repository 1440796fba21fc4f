"""The headless browser of the viewer's tests (Debian's chromium through playwright): its
launch flags (the ``browser`` fixture is in conftest.py), and helpers that project world points into the page's
canvas and count pixels of a colour (shared by test_view.py and test_view_arms.py)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None)
#: The browser tests need a chromium executable (Debian's package: apt-get install chromium).
NEEDS_CHROMIUM = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no chromium executable found: install Debian's chromium (apt-get install chromium) "
    "to run the browser tests",
)
BROWSER_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = {"width": 960, "height": 640}


def to_canvas(view: dict, points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` canvas pixels of world ``points`` ``(n, 3)`` through the page's camera, as
    ``window.viewer.projection()`` reports it (three.js column-major matrices, the canvas
    size in CSS pixels); every point must lie in front of the camera."""
    P = np.array(view["projection"], dtype=float).reshape(4, 4).T
    V = np.array(view["view"], dtype=float).reshape(4, 4).T
    clip = np.c_[points, np.ones(len(points))] @ (P @ V).T
    assert np.all(clip[:, 3] > 0), "a point behind the camera"
    ndc = clip[:, :2] / clip[:, 3:]
    return np.c_[(ndc[:, 0] + 1) / 2 * view["width"], (1 - ndc[:, 1]) / 2 * view["height"]]


def world_vertices(scene, body: str, sample: int) -> np.ndarray:
    b = next(x for x in scene.bodies if x.name == body)
    T = scene.pose(body, sample)
    V = scene.meshes[b.mesh].vertices
    return V @ T[:3, :3].T + T[:3, 3]


def inside(xy: np.ndarray, view: dict) -> bool:
    return bool(
        np.all(xy >= 0) and np.all(xy[:, 0] <= view["width"]) and np.all(xy[:, 1] <= view["height"])
    )


def colour_pixels(img: np.ndarray, color, centre, radius: float) -> int:
    """How many pixels within ``radius`` px of ``centre`` have the chromaticity of ``color``
    (shading changes brightness, not the proportions of red, green and blue)."""
    h, w, _ = img.shape
    yy, xx = np.mgrid[0:h, 0:w]
    near = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= radius**2
    rgb = img[..., :3].astype(float)
    s = rgb.sum(axis=2)
    chroma = rgb / np.maximum(s, 1.0)[..., None]
    want = np.asarray(color) / np.sum(color)
    match = (np.abs(chroma - want).max(axis=2) < 0.07) & (s > 90)
    return int(np.sum(match & near))


def open_page(browser, url: str):
    page = browser.new_page(viewport=VIEWPORT)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("window.viewer && window.viewer.ready", timeout=60_000)
    assert not errors, errors
    return page
