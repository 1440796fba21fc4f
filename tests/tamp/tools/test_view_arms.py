"""`tamp view` of a plan of two arms handing an object over (examples/arms/flip_handover.toml):
both arms' bodies and tracks named after the arm, each arm on its own trajectory on the one
time base (at a key pose of one arm, the other is where its last key pose left it), the TCP
tracks at the plan's TCP poses, the object following whichever hand holds it (both agree at
the handover), key poses captioned with their arm, the page deterministic and drawn in a
headless browser."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from lowlevel.errors import InputError
from tamp.checks.validate.robot import load_plan_robot
from tamp.formats import parse_plan
from tamp.tools.cli import main
from tamp.tools.view.model import OBJECT_COLORS
from tamp.tools.view.page import page_html, scene_json
from tamp.tools.view.scene import scene_from_plan, scene_from_plan_file, scene_from_scene_file
from tests.tamp.tools.browser import (
    NEEDS_CHROMIUM,
    colour_pixels,
    inside,
    open_page,
    to_canvas,
    world_vertices,
)

ROOT = Path(__file__).resolve().parents[3]
SCENE = ROOT / "examples" / "arms" / "flip_handover.toml"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def handover(tmp_path_factory) -> Path:
    """The handover plan of examples/arms/flip_handover.toml (motion on), as a file."""
    from tamp.core.plan_io import plan_json, write_plan  # heavy: the planner
    from tamp.core.reorient_arms import plan_object_with_arms  # heavy: the planner
    from tamp.core.scene import load_scene  # heavy: the planner
    from tamp.core.world import build_world  # heavy: the planner

    world = build_world(load_scene(SCENE))
    _, _, plan = plan_object_with_arms(world, "puzzle_l", motion=True)
    path = tmp_path_factory.mktemp("handover") / "handover.json"
    write_plan(path, plan_json(plan))
    return path


@pytest.fixture(scope="module")
def scene(handover):
    return scene_from_plan_file(handover, overlays=False)


def _plan(path: Path):
    return parse_plan(json.loads(path.read_text()), str(path))


def _track(scene, name: str) -> np.ndarray:
    return scene.tracks[scene.track_names.index(name)]


def _tcp_fk(robot, spec, q) -> np.ndarray:
    """``(4, 4)`` world TCP of the arm ``spec`` (``robot``: the validator's model of it) at
    joints ``q``."""
    data = robot.model.createData()
    w = np.array([spec.gripper.max_width])
    qf = robot.full_configurations(np.array([q], dtype=float), w)[0]
    pin.forwardKinematics(robot.model, data, qf)
    T = pin.updateFramePlacement(robot.model, data, robot.tcp_frame_id).homogeneous
    return np.array(spec.base_pose, dtype=float) @ T


def test_both_arms_have_their_bodies_and_tracks(handover, scene):
    plan = _plan(handover)
    assert plan.arms is not None and set(plan.arms) == {"left", "right"}
    names = scene.body_names()
    assert len(names) == len(set(names))
    assert "object/puzzle_l" in names and "table" in names
    for arm, spec in plan.arms.items():
        mine = [b for b in scene.bodies if b.name.startswith(f"{arm}/")]
        visual = [b for b in mine if b.layer == "visual" and b.kind in ("robot", "hand")]
        collision = [b for b in mine if b.layer == "collision"]
        assert len(visual) >= len(spec.joint_names) and collision, arm
        assert any(b.kind == "hand" for b in visual), arm
        assert {b.name.split("/")[1] for b in mine} == {"robot", "collision"}
        # one track per joint frame of the arm, and its TCP; every moving body of the arm on one
        tracks = [n for n in scene.track_names if n.startswith(f"{arm}/joint/")]
        assert {f"{arm}/joint/{j}" for j in spec.joint_names} <= set(tracks)
        assert f"{arm}/tcp" in scene.track_names
        moving = {scene.track_names[b.track] for b in mine if b.track >= 0}
        assert moving and all(t.startswith(f"{arm}/") for t in moving)
    # the two arms (the same robot) share their meshes: each mesh is stored once
    left = sorted(b.mesh for b in scene.bodies if b.name.startswith("left/"))
    right = sorted(b.mesh for b in scene.bodies if b.name.startswith("right/"))
    assert left == right


def test_every_key_pose_at_its_waypoint_with_the_arms_where_the_plan_puts_them(handover, scene):
    """One timeline entry per key pose, at the plan time where its arm arrives at it; there the
    arm's TCP track is the plan's tcp_pose, and every other arm's TCP is where its last key pose
    left it (at home before its first)."""
    plan = _plan(handover)
    assert plan.arms is not None
    (a,) = plan.actions
    assert len(scene.keyposes) == len(a.keyposes)
    assert sorted(k.index for k in scene.keyposes) == list(range(len(a.keyposes)))
    assert np.all(np.diff(scene.times) >= 0)
    assert np.all(np.diff([k.sample for k in scene.keyposes]) >= 0)
    assert a.arm_trajectories is not None
    robots = {arm: load_plan_robot(spec) for arm, spec in plan.arms.items()}
    last = {arm: _tcp_fk(robots[arm], spec, spec.home) for arm, spec in plan.arms.items()}
    t0 = scene.times[scene.actions[0][1]]
    for kp in sorted(scene.keyposes, key=lambda k: k.index):
        k = a.keyposes[kp.index]
        assert kp.arm == k.arm and kp.label.startswith(f"{k.arm}: "), kp.label
        tr = a.arm_trajectories[kp.arm]
        assert tr.times is not None
        row = tr.keypose.index(kp.index)
        assert abs(scene.times[kp.sample] - t0 - tr.times[row]) < 1e-9
        last[kp.arm] = np.array(k.tcp_pose)
        for arm in plan.arms:
            T = _track(scene, f"{arm}/tcp")[kp.sample]
            assert np.allclose(T, last[arm], atol=1e-6), (kp.label, arm)
        # the joint tracks are the validator's forward kinematics of the key pose's joints
        T = _tcp_fk(robots[kp.arm], plan.arms[kp.arm], k.q)
        assert np.allclose(T, k.tcp_pose, atol=1e-6)
    kinds = [k.kind for k in a.keyposes]
    assert kinds.count("handover") == 2
    labels = [k.label for k in scene.keyposes]
    assert any(lab.startswith("left: hand puzzle_l over to right") for lab in labels)
    assert any(lab.startswith("right: take puzzle_l from left") for lab in labels)


def test_the_object_follows_the_hand_that_holds_it(handover, scene):
    """At every key pose the object is at the plan's object_pose; wherever an arm's trajectory
    holds it (exactly at its waypoints), it is at that arm's TCP times its grasp, for both
    arms at once at the handover; it ends at its goal."""
    plan = _plan(handover)
    (a,) = plan.actions
    for kp in scene.keyposes:
        T = scene.pose("object/puzzle_l", kp.sample)
        assert np.allclose(T, np.array(a.keyposes[kp.index].object_pose), atol=2e-3), kp.label
    obj = _track(scene, "object/puzzle_l")
    assert a.arm_trajectories is not None
    left, right = a.arm_trajectories["left"], a.arm_trajectories["right"]
    both = [i for i, (x, y) in enumerate(zip(left.holding, right.holding, strict=True)) if x and y]
    assert both, "no waypoint where both hands hold"
    times = scene.times - scene.times[0]
    held = {"left": 0, "right": 0}
    for arm, tr in a.arm_trajectories.items():
        assert tr.times is not None
        tcp = _track(scene, f"{arm}/tcp")
        for i, k in enumerate(tr.transfer):
            if k < 0:
                continue
            s = int(np.argmin(np.abs(times - tr.times[i])))
            if abs(times[s] - tr.times[i]) > 1e-9:
                continue  # a waypoint between samples
            T_world_object = tcp[s] @ np.linalg.inv(np.array(a.grasps[k].grasp))
            assert np.allclose(obj[s], T_world_object, atol=2e-3), (arm, i)
            assert a.grasps[k].arm == arm
            held[arm] += 1
    assert held["left"] and held["right"]
    goal = plan.objects["puzzle_l"].goal_pose
    assert np.allclose(obj[-1], np.array(goal), atol=2e-3)


def test_page_builds_and_is_deterministic(handover, scene, tmp_path):
    page = page_html(scene)
    assert page == page_html(scene_from_plan_file(handover, overlays=False))
    low = page.lower()
    assert "<script src" not in low and "<link" not in low and "import(" not in low
    doc = scene_json(scene)
    assert [b["name"] for b in doc["bodies"]] == scene.body_names()
    assert [k["arm"] for k in doc["keyposes"]] == [k.arm for k in scene.keyposes]
    assert {line["name"] for line in doc["lines"]} == {"left tcp path 1", "right tcp path 1"}
    out = tmp_path / "view.html"
    assert main(["view", str(handover), "--html", str(out)]) == 0  # with the overlays
    assert out.stat().st_size < 8e6


def test_a_plan_of_arms_without_trajectories_is_shown_key_pose_to_key_pose(handover):
    data = json.loads(handover.read_text())
    for a in data["actions"]:
        del a["arm_trajectories"]
    plan = parse_plan(data, "keyposes.json")
    assert plan.arms is not None
    scene = scene_from_plan(plan, handover.parent, overlays=False)
    (a,) = plan.actions
    assert [k.index for k in scene.keyposes] == list(range(len(a.keyposes)))
    for kp in scene.keyposes:
        k = a.keyposes[kp.index]
        assert np.allclose(_track(scene, f"{kp.arm}/tcp")[kp.sample], k.tcp_pose, atol=1e-6)
        T = scene.pose("object/puzzle_l", kp.sample)
        assert np.allclose(T, np.array(k.object_pose), atol=2e-3), kp.label


def test_a_key_pose_at_no_waypoint_is_one_line(handover, tmp_path, capsys):
    data = json.loads(handover.read_text())
    tr = data["actions"][0]["arm_trajectories"]["right"]
    tr["keypose"] = [-1] * len(tr["keypose"])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(InputError, match="key pose 1 .right: home. is at no waypoint"):
        scene_from_plan_file(bad, overlays=False)
    assert main(["view", str(bad), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "at no waypoint of the right arm's trajectory" in err[0], err


def test_the_scene_file_of_two_arms_shows_both_at_home(handover):
    scene = scene_from_scene_file(SCENE)
    plan = _plan(handover)
    assert plan.arms is not None and len(scene.times) == 1
    for arm, spec in plan.arms.items():
        assert any(b.name.startswith(f"{arm}/robot/") for b in scene.bodies)
        T = _track(scene, f"{arm}/tcp")[0]
        assert np.allclose(T, _tcp_fk(load_plan_robot(spec), spec, spec.home), atol=1e-6)
    assert any(lab.text == "regrasp spot 1" for lab in scene.labels)


@NEEDS_CHROMIUM
def test_page_in_a_headless_browser(handover, scene, browser, tmp_path):
    """The page of the handover: the bodies of both arms drawn; at every key pose the object
    and the hand of the key pose's arm project inside the canvas; at the handover (both hands
    holding) the screenshot shows the object's colour where it projects."""
    from PIL import Image  # optional: only the browser tests read screenshots

    html = tmp_path / "view.html"
    assert main(["view", str(handover), "--html", str(html), "--no-overlays"]) == 0
    page = open_page(browser, html.as_uri())
    assert page.evaluate("window.viewer.bodies") == scene.body_names()
    color = OBJECT_COLORS[0]
    for i, k in enumerate(scene.keyposes):
        drawn = page.evaluate("window.viewer.frames")
        page.evaluate(f"window.viewer.gotoKey({i})")
        page.wait_for_function(f"window.viewer.frames > {drawn}", timeout=30_000)
        assert abs(page.evaluate("window.viewer.time()") - k.time) < 1e-3
        view = page.evaluate("window.viewer.projection()")
        obj = to_canvas(view, world_vertices(scene, "object/puzzle_l", k.sample))
        assert inside(obj, view), (i, k.label)
        hands = [
            b.name
            for b in scene.bodies
            if b.kind == "hand" and b.layer == "visual" and b.name.startswith(f"{k.arm}/")
        ]
        assert hands
        hand = np.concatenate([to_canvas(view, world_vertices(scene, h, k.sample)) for h in hands])
        assert inside(hand, view), (i, k.label)
        if k.kind == "handover":
            shot = tmp_path / f"key{i}.png"
            page.locator("#view canvas").screenshot(path=str(shot))
            img = np.asarray(Image.open(shot).convert("RGB"))
            assert img.reshape(-1, 3).std(axis=0).max() > 20  # not blank
            scale = img.shape[1] / view["width"]
            lo, hi = obj.min(axis=0) * scale, obj.max(axis=0) * scale
            centre, radius = (lo + hi) / 2, float(np.max(hi - lo)) / 2
            assert colour_pixels(img, color, centre, radius) >= 30, (i, k.label)
    page.close()
