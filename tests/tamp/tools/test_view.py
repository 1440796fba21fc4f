"""`tamp view`: the viewer scene of shipped plans (bodies, key poses, the held object), the
page (self-contained, deterministic), serving it, bad input, and the page in a real headless
browser (Debian's chromium driven by Playwright): the timeline moved to a key pose, a
screenshot, the moved object's colour where its position projects."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tamp.formats import parse_plan
from tamp.tools.cli import main
from tamp.tools.view.model import OBJECT_COLORS
from tamp.tools.view.page import page_html, scene_json
from tamp.tools.view.scene import scene_from_plan_file
from tamp.tools.view.server import serve_page
from tests.shipped import SHIPPED
from tests.tamp.tools.browser import (
    NEEDS_CHROMIUM,
    VIEWPORT,
    colour_pixels,
    inside,
    open_page,
    to_canvas,
    world_vertices,
)

ROOT = Path(__file__).resolve().parents[3]


def test_import_is_lazy():
    code = (
        "import sys, tamp.tools.cli; tamp.tools.cli.build_parser(); "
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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
@pytest.mark.slow
@NEEDS_CHROMIUM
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
    page = open_page(browser, html.as_uri() + "?ui=0")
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
    view = page.evaluate("window.viewer.projection()")
    assert (view["width"], view["height"]) == (VIEWPORT["width"], VIEWPORT["height"])  # ui=0
    T = scene.pose(f"object/{first}", scene.keyposes[i].sample)
    centre = to_canvas(view, T[None, :3, 3])[0]
    color = OBJECT_COLORS[list(plan.objects).index(first) % len(OBJECT_COLORS)]
    assert colour_pixels(img, color, centre, 40) >= 20, (centre, name)
    page.close()
    # the same key pose from the URL (counted from 1), and the page served on localhost
    server = serve_page(html.read_text(), port=0)
    try:
        page2 = open_page(browser, f"{server.url}?ui=0&key={i + 1}")
        assert abs(page2.evaluate("window.viewer.time()") - scene.keyposes[i].time) < 1e-3
        assert page2.evaluate("window.viewer.bodies") == bodies
        page2.close()
    finally:
        server.stop()


@pytest.mark.slow
@NEEDS_CHROMIUM
@pytest.mark.parametrize("name", ["packing", "puzzle_flip_ur5"])
def test_viewer_frames_the_scene_then_the_object_and_hand_at_every_key_pose(
    name, shipped, browser, tmp_path
):
    """With the panels shown: the page opens on the whole scene (every vertex of every body
    shown at time 0 projects inside the canvas); at every key pose the moved object and the
    hand project inside the canvas, the object large enough to read (but at home, where the
    hand is far from it), and the object's colour shows inside its projected box (what is
    drawn is what the matrices say); a resized window frames the key pose again."""
    plan_path = shipped(name)
    html = tmp_path / "view.html"
    assert main(["view", str(plan_path), "--html", str(html), "--no-overlays"]) == 0
    scene = scene_from_plan_file(plan_path, overlays=False)
    page = open_page(browser, html.as_uri())
    view = page.evaluate("window.viewer.projection()")
    assert 0 < view["height"] < VIEWPORT["height"]  # the panels take their share
    shown = [b for b in scene.bodies if b.layer in scene.layers_on and b.window is None]
    assert any(b.kind == "table" for b in shown) and any(b.kind == "robot" for b in shown)
    for b in shown:
        xy = to_canvas(view, world_vertices(scene, b.name, 0))
        assert inside(xy, view), (b.name, xy.min(axis=0), xy.max(axis=0), view)
    hands = [b.name for b in scene.bodies if b.kind == "hand" and b.layer == "visual"]
    assert hands
    objects = list(_plan(plan_path).objects)
    colours = {o: OBJECT_COLORS[j % len(OBJECT_COLORS)] for j, o in enumerate(objects)}
    from PIL import Image

    for i, k in enumerate(scene.keyposes):
        drawn = page.evaluate("window.viewer.frames")
        page.evaluate(f"window.viewer.gotoKey({i})")
        page.wait_for_function(f"window.viewer.frames > {drawn}", timeout=30_000)
        view = page.evaluate("window.viewer.projection()")
        obj = to_canvas(view, world_vertices(scene, f"object/{k.object}", k.sample))
        assert inside(obj, view), (i, k.label, obj.min(axis=0), obj.max(axis=0), view)
        hand = np.concatenate([to_canvas(view, world_vertices(scene, h, k.sample)) for h in hands])
        assert inside(hand, view), (i, k.label, hand.min(axis=0), hand.max(axis=0))
        span = obj.max(axis=0) - obj.min(axis=0)
        if k.kind != "home":  # at home the hand is far from the object; elsewhere at it
            assert span.max() > 0.08 * min(view["width"], view["height"]), (i, k.label, span)
        if i % 6 == 0:  # a few screenshots: the object's colour inside its box
            shot = tmp_path / f"key{i}.png"
            page.locator("#view canvas").screenshot(path=str(shot))
            img = np.asarray(Image.open(shot).convert("RGB"))
            scale = img.shape[1] / view["width"]
            lo, hi = obj.min(axis=0) * scale, obj.max(axis=0) * scale
            centre, radius = (lo + hi) / 2, float(np.max(hi - lo)) / 2
            assert colour_pixels(img, colours[k.object], centre, radius) >= 30, (i, k.label)
    # a narrower, taller window: the last key pose is framed again
    drawn = page.evaluate("window.viewer.frames")
    page.set_viewport_size({"width": 520, "height": 820})
    page.wait_for_function(f"window.viewer.frames > {drawn}", timeout=30_000)
    view = page.evaluate("window.viewer.projection()")
    assert view["width"] == 520
    obj = to_canvas(view, world_vertices(scene, f"object/{k.object}", k.sample))
    assert inside(obj, view), (obj.min(axis=0), obj.max(axis=0), view)
    page.close()


@pytest.mark.slow
@NEEDS_CHROMIUM
def test_url_key_counts_from_one_like_the_label(shipped, browser, tmp_path):
    """`?key=N` shows the key pose the label calls "key pose N/n"; a key out of range says
    so on the page and shows the nearest."""
    plan_path = shipped("packing")
    html = tmp_path / "view.html"
    assert main(["view", str(plan_path), "--html", str(html), "--no-overlays"]) == 0
    scene = scene_from_plan_file(plan_path, overlays=False)
    n = len(scene.keyposes)
    for key in (1, 10, n):
        page = open_page(browser, f"{html.as_uri()}?key={key}")
        info = page.inner_text("#keyinfo")
        assert f"at key pose {key}/{n} " in info, info
        assert scene.keyposes[key - 1].label in info
        assert abs(page.evaluate("window.viewer.time()") - scene.keyposes[key - 1].time) < 1e-3
        assert page.evaluate("document.getElementById('keys').value") == str(key - 1)
        assert page.inner_text("#notice") == ""
        page.close()
    for key, shown in ((0, 1), (n + 5, n), ("abc", 1)):
        page = open_page(browser, f"{html.as_uri()}?key={key}")
        assert f"numbered 1 to {n}" in page.inner_text("#notice")
        assert f"at key pose {shown}/{n} " in page.inner_text("#keyinfo")
        page.close()


@pytest.mark.slow
def test_an_arm_by_its_urdf_is_shown_with_its_visual_meshes_in_colour(tmp_path):
    # the Kinova (continuous joints, COLLADA meshes, URDF materials) with the Franka hand
    root = Path(__file__).resolve().parents[3]
    plan_file = tmp_path / "plan.json"
    scene_file = root / "examples" / "robots" / "kinova" / "flip.toml"
    argv = ["reorient", str(scene_file), "--object", "puzzle_l", "--json", str(plan_file)]
    assert main(argv + ["--no-motion"]) == 0
    plan = _plan(plan_file)
    scene = scene_from_plan_file(plan_file)
    visual = [b for b in scene.bodies if b.layer == "visual" and b.kind == "robot"]
    assert len(visual) >= len(plan.robot.joint_names)
    # the URDF's materials colour the visual meshes (its grey 0.3 and its default white)
    colours = {tuple(round(c, 2) for c in b.color) for b in visual}
    assert (0.3, 0.3, 0.3) in colours
    # the held object follows the TCP through every key pose of the plan
    a = plan.actions[0]
    for kp in scene.keyposes:
        T = scene.pose(f"object/{a.object}", kp.sample)
        assert np.allclose(T, np.array(a.keyposes[kp.index].object_pose), atol=2e-3)
