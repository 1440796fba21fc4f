"""`tamp view`: the viewer scene of shipped plans (bodies, key poses, the held object), the
page (self-contained, deterministic), serving it, bad input, and the page in a real headless
browser (Debian's chromium driven by Playwright): the timeline moved to a key pose, a
screenshot, the moved object's colour where its position projects."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tamp.cli import main
from tamp.formats import parse_plan
from tamp.view.page import page_html, scene_json
from tamp.view.scene import OBJECT_COLORS, scene_from_plan_file
from tamp.view.server import serve_page
from tests.shipped import SHIPPED

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None)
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


def test_import_is_lazy():
    code = (
        "import sys, tamp.cli; tamp.cli.build_parser(); "
        "print(sorted(m for m in ('viser', 'matplotlib', 'pinocchio', 'trimesh', 'playwright', "
        "'midlevel.grasps') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    "argv, words",
    [
        (["view", "missing.json", "--html", "x.html"], "plan file not found"),
        (["view", "notes.txt", "--html", "x.html"], "give a plan (.json)"),
        (["view", "plan.json", "--grasps", "--html", "x.html"], "for an OBJECT"),
        (["view", "missing.json", "--layers", "visual,bogus"], "unknown layer 'bogus'"),
        (["view", "missing.json", "--port", "70000"], "--port must be"),
        (["view", "no_such_object", "--grasps", "--html", "x.html"], "no_such_object"),
    ],
)
def test_bad_input_is_one_line(argv, words, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "plan.json").write_text("{}")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error (") and words in err[0], err


def test_a_file_that_is_not_a_plan(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something-else"}')
    assert main(["view", str(bad), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a plan file" in err[0]


def _plan(path: Path):
    return parse_plan(json.loads(path.read_text()), str(path))


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_plan_has_its_bodies_and_key_poses(name, shipped):
    """Every shipped plan: robot links, every object, obstacle and the table are bodies; one
    timeline entry per key pose, at its exact waypoint; the held object follows the TCP with
    its grasp; every moved object ends at its goal."""
    path = shipped(name)
    plan = _plan(path)
    scene = scene_from_plan_file(path)
    names = scene.body_names()
    assert len(names) == len(set(names))
    for obj in plan.objects:
        assert f"object/{obj}" in names
    for o in plan.world.obstacles:
        assert f"obstacle/{o.name}" in names
    assert "table" in names
    visual = [b for b in scene.bodies if b.layer == "visual" and b.kind in ("robot", "hand")]
    collision = [b for b in scene.bodies if b.layer == "collision"]
    assert len(visual) >= len(plan.robot.joint_names) and collision
    assert any(b.kind == "hand" for b in visual)
    assert len(scene.keyposes) == sum(len(a.keyposes) for a in plan.actions)
    assert np.all(np.diff(scene.times) >= 0)
    for kp in scene.keyposes:
        a = plan.actions[kp.action]
        k = a.keyposes[kp.index]
        T = scene.pose(f"object/{a.object}", kp.sample)
        assert np.allclose(T, np.array(k.object_pose), atol=2e-3), (name, kp.label)
        if a.trajectory is not None and a.trajectory.times is not None:
            row = a.trajectory.keypose.index(kp.index)
            t0 = scene.times[scene.actions[kp.action][1]]
            assert abs(scene.times[kp.sample] - t0 - a.trajectory.times[row]) < 1e-9
    for a in plan.actions:
        goal = plan.objects[a.object].goal_pose
        T = scene.pose(f"object/{a.object}", len(scene.times) - 1)
        assert np.allclose(T, np.array(goal), atol=2e-3)


def test_page_is_self_contained_and_deterministic(shipped, tmp_path):
    path = shipped("packing")
    scene = scene_from_plan_file(path)
    page = page_html(scene)
    assert page == page_html(scene_from_plan_file(path))
    low = page.lower()
    assert "<script src" not in low and "<link" not in low and "import(" not in low
    assert page.count("</script>") == 3  # scene data, three.js, the viewer
    doc = scene_json(scene)
    assert [b["name"] for b in doc["bodies"]] == scene.body_names()
    assert len(doc["keyposes"]) == len(scene.keyposes)
    labels = [k.label for k in scene.keyposes]
    assert any(lab.startswith("grasp item_") and "at grasp " in lab for lab in labels)
    assert any(lab.startswith("place item_") and "spot " in lab for lab in labels)
    # the grasp and placement layers: glyphs for every placement visited, placement ghosts
    assert any(line.layer == "grasps" for line in scene.lines)
    assert any(b.layer == "placements" for b in scene.bodies)
    out = tmp_path / "deep" / "view.html"
    assert main(["view", str(path), "--html", str(out), "--no-overlays"]) == 0
    assert out.stat().st_size < 8e6
    assert "placements at the regrasp spots" in out.read_text()


def test_scene_file_and_object_pages(tmp_path):
    out = tmp_path / "scene.html"
    assert main(["view", str(ROOT / "domains" / "packing" / "scene.toml"), "--html", str(out)]) == 0
    doc = _page_json(out.read_text())
    names = [b["name"] for b in doc["bodies"]]
    assert {"object/item_1", "goal/item_1", "obstacle/box", "table"} <= set(names)
    assert any(lab["text"].startswith("regrasp spot") for lab in doc["labels"])
    out = tmp_path / "obj.html"
    assert main(["view", "puzzle_l", "--grasps", "--placements", "--html", str(out)]) == 0
    doc = _page_json(out.read_text())
    texts = [lab["text"] for lab in doc["labels"]]
    assert any("drop probability" in t and "margin" in t and "grasps" in t for t in texts)
    assert any(line["layer"] == "grasps" for line in doc["lines"])


def _page_json(page: str) -> dict:
    start = page.index('<script id="scene-data" type="application/json">')
    start = page.index(">", start) + 1
    return json.loads(page[start : page.index("</script>", start)])


def test_server_serves_the_page_and_stops():
    server = serve_page("<html>viewer</html>", port=0)
    try:
        assert server.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(server.url, timeout=10) as r:
            assert r.status == 200 and r.read() == b"<html>viewer</html>"
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(server.url + "other.js", timeout=10)
        assert err.value.code == 404
    finally:
        server.stop()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(server.url, timeout=2)


# ---------------------------------------------------------------------------------------------
# in a real browser
# ---------------------------------------------------------------------------------------------
def _project(camera: dict, point: np.ndarray, width: int, height: int) -> tuple[float, float]:
    """Pixel ``(x, y)`` of the world ``point`` for the page's initial camera (z up)."""
    eye, target = np.array(camera["position"]), np.array(camera["target"])
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = point - eye
    x, y, z = d @ r, d @ u, d @ f
    tan = np.tan(np.radians(camera["fov_deg"]) / 2.0)
    ndc_x = x / (z * tan * width / height)
    ndc_y = y / (z * tan)
    return (ndc_x + 1) / 2 * width, (1 - ndc_y) / 2 * height


def _colour_pixels(img: np.ndarray, color, centre, radius: float) -> int:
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


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=BROWSER_FLAGS)
        yield b
        b.close()


def _open(browser, url: str):
    page = browser.new_page(viewport=VIEWPORT)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("window.viewer && window.viewer.ready", timeout=60_000)
    assert not errors, errors
    return page


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium executable found")
@pytest.mark.parametrize("name", ["packing", "puzzle_flip_ur5"])
def test_page_in_a_headless_browser(name, shipped, browser, tmp_path):
    """The --html page of a shipped plan: the scene holds the expected bodies; moved to the
    key pose where the first object is lifted, the screenshot shows that object's colour
    around the pixel its position projects to (and the picture is not blank)."""
    plan_path = shipped(name)
    plan = _plan(plan_path)
    html = tmp_path / "view.html"
    assert main(["view", str(plan_path), "--html", str(html)]) == 0
    scene = scene_from_plan_file(plan_path)
    page = _open(browser, html.as_uri() + "?ui=0")
    bodies = page.evaluate("window.viewer.bodies")
    assert bodies == scene.body_names()
    assert {f"object/{o}" for o in plan.objects} <= set(bodies)
    assert page.evaluate("JSON.parse(document.body.dataset.bodies)") == bodies

    first = plan.actions[0].object
    i = next(i for i, k in enumerate(scene.keyposes) if k.kind == "lift")
    drawn = page.evaluate("window.viewer.frames")
    page.evaluate(f"window.viewer.gotoKey({i})")
    page.wait_for_function(f"window.viewer.frames > {drawn}", timeout=30_000)
    assert abs(page.evaluate("window.viewer.time()") - scene.keyposes[i].time) < 1e-3
    from PIL import Image

    shot = tmp_path / "shot.png"
    page.screenshot(path=str(shot))
    img = np.asarray(Image.open(shot).convert("RGB"))
    assert img.shape[:2] == (VIEWPORT["height"], VIEWPORT["width"])
    assert img.reshape(-1, 3).std(axis=0).max() > 20  # not blank
    T = scene.pose(f"object/{first}", scene.keyposes[i].sample)
    centre = _project(scene_json(scene)["camera"], T[:3, 3], VIEWPORT["width"], VIEWPORT["height"])
    color = OBJECT_COLORS[list(plan.objects).index(first) % len(OBJECT_COLORS)]
    assert _colour_pixels(img, color, centre, 40) >= 20, (centre, name)
    page.close()
    # the same key pose from the URL, and the page served on localhost
    server = serve_page(html.read_text(), port=0)
    try:
        page2 = _open(browser, f"{server.url}?ui=0&key={i}")
        assert abs(page2.evaluate("window.viewer.time()") - scene.keyposes[i].time) < 1e-3
        assert page2.evaluate("window.viewer.bodies") == bodies
        page2.close()
    finally:
        server.stop()
