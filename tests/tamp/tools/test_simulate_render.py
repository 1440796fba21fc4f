"""The simulation strip (`tamp simulate --png`): which moments it shows, their captions, the
layout that draws them, and the cameras that frame them.

The expected panels are counted from the plan itself (each action's grasp, lift, one
placement per regrasp of its path, its release; one final panel); the framing is checked by
projecting points with a pinhole camera written here from MuJoCo's free-camera convention.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tamp.checks.simulate.control import SETTLE_S
from tamp.checks.simulate.model import TIMESTEP
from tamp.checks.simulate.render import (
    COLUMNS,
    PANEL_SIZE,
    Recorder,
    fit_camera,
    key_frames,
    strip_layout,
)
from tamp.formats import parse_plan
from tamp.tools.cli import main

TIME = re.compile(r"t = (\d+(?:\.\d+)?) s")


def _plan(path):
    return parse_plan(json.loads(path.read_text()), str(path))


def _keypose_time(action, k: int) -> float:
    tr = action.trajectory
    return tr.times[tr.keypose.index(k)] - tr.times[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["packing", "puzzle_flip", "tool"])
def test_key_frames_are_the_moments_that_matter(name, shipped):
    """Per action: its first grasp, its first lift, one placement per regrasp (the path's
    regrasp nodes, in order), its release at the goal (a tool kept in the hand: its first
    hold and every use instead); then one final panel after the last action has settled.
    Captions say what happens, to which object, in which action, when."""
    plan = _plan(shipped(name))
    frames = key_frames(plan)
    expected = []
    for ai, a in enumerate(plan.actions):
        nodes = a.path[1:-1]  # between start and goal: the regrasp placements
        assert len(nodes) == a.regrasps
        expected += [(ai, "grasp"), (ai, "lift")] + [(ai, "regrasp")] * len(nodes)
        uses = sum(k.kind == "use" for k in a.keyposes)
        if any(k.kind == "hold" for k in a.keyposes):
            expected += [(ai, "hold")] + [(ai, "use")] * uses
        else:
            expected.append((ai, "release"))
    expected.append((len(plan.actions) - 1, "final"))
    assert [(f.action, f.kind) for f in frames] == expected
    if name == "tool":
        assert any(f.kind == "use" for f in frames)
    verbs = {"grasp": "grasp", "lift": "lift", "regrasp": "place", "release": "release"}
    verbs |= {"hold": "hold", "use": "use"}
    for f in frames:
        a = plan.actions[f.action]
        assert len(f.caption) == 2 and all(f.caption)
        assert re.search(rf"\baction {f.action + 1}\b", f.caption[1]), f.caption
        shown = float(TIME.search(f.caption[1]).group(1))
        assert abs(shown - f.time_s) <= 0.051
        if f.kind == "final":
            end = a.trajectory.times[-1] - a.trajectory.times[0]
            assert abs(f.time_s - end - SETTLE_S) < 1e-9
            continue
        assert a.name in f.caption[1] and f.object == a.object
        assert f.caption[0].startswith(f"{verbs[f.kind]} {a.object}")
        kp = a.keyposes[f.keypose]
        assert abs(f.time_s - _keypose_time(a, f.keypose)) < 1e-9
        if f.kind == "regrasp":
            assert kp.kind == "place" and kp.node in a.path[1:-1]
            m = re.fullmatch(r"p(\d+)@s(\d+)", kp.node)
            assert f"spot {m.group(2)} in placement p{m.group(1)}" in f.caption[0]
        else:
            assert kp.kind == f.kind
        if f.kind == "release":
            assert kp.node == "goal"
    for ai in range(len(plan.actions)):
        times = [f.time_s for f in frames if f.action == ai]
        assert times == sorted(times)


@pytest.mark.slow
def test_layout_of_the_packing_strip(shipped):
    """Large panels, COLUMNS a row, inside the sheet, not overlapping, each with its caption
    lines below its picture."""
    frames = key_frames(_plan(shipped("packing")))
    layout = strip_layout(frames)
    assert len(layout.panels) == len(frames) == 12
    assert [p.frame for p in layout.panels] == list(frames)
    W, H = layout.size
    boxes = np.array([p.image_box for p in layout.panels])
    assert np.all(boxes[:, 2] - boxes[:, 0] == PANEL_SIZE[0])
    assert np.all(boxes[:, 3] - boxes[:, 1] == PANEL_SIZE[1])
    assert PANEL_SIZE[0] >= 480 and PANEL_SIZE[1] >= 360
    assert np.all(boxes[:, :2] >= 0) and np.all(boxes[:, 2] <= W) and np.all(boxes[:, 3] <= H)
    rows = sorted(set(boxes[:, 1]))
    assert len(rows) == -(-len(frames) // COLUMNS)
    assert all(np.sum(boxes[:, 1] == r) <= COLUMNS for r in rows)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            apart = a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]
            assert apart, (a, b)
    for p in layout.panels:
        x0, y0, x1, y1 = p.image_box
        assert len(p.caption_xy) == len(p.frame.caption)
        below = [y for (x, y) in p.caption_xy]
        assert all(x0 <= x < x1 for x, _ in p.caption_xy)
        assert all(y1 <= y < H for y in below) and below == sorted(below)
        # the caption lies in no other panel's picture
        for q in layout.panels:
            qx0, qy0, qx1, qy1 = q.image_box
            assert not any(qx0 <= x < qx1 and qy0 <= y < qy1 for x, y in p.caption_xy)


def _project(points, lookat, distance, azimuth, elevation, fovy, aspect):
    """Normalised image coordinates ``(n, 2)`` (-1..1 inside the picture) of world points
    seen by a MuJoCo free camera: it stands ``distance`` behind ``lookat`` along its forward
    direction (azimuth in the x-y plane from +x, elevation above the horizon), z up."""
    az, el = np.radians(azimuth), np.radians(elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    eye = lookat - distance * forward
    right = np.cross(forward, [0, 0, 1])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = points - eye
    depth = d @ forward
    assert np.all(depth > 0)
    t = np.tan(np.radians(fovy) / 2)
    return np.stack([(d @ right) / (depth * t * aspect), (d @ up) / (depth * t)], axis=1)


@pytest.mark.parametrize("seed", range(6))
def test_fit_camera_frames_every_point_with_its_margin(seed):
    rng = np.random.default_rng(seed)
    centre = rng.uniform([0.2, -0.4, 0.0], [0.8, 0.4, 0.4])
    points = centre + rng.normal(size=(40, 3)) * rng.uniform(0.02, 0.2, size=3)
    az, el = rng.uniform(0, 360), rng.uniform(-70, -15)
    aspect, margin = PANEL_SIZE[0] / PANEL_SIZE[1], 0.08
    lookat, dist = fit_camera(points, az, el, 45.0, aspect, margin)
    ndc = _project(points, lookat, dist, az, el, 45.0, aspect)
    assert np.all(np.abs(ndc) <= 1 - margin + 1e-9)
    # tight: the points reach the margin on one axis, and sit centred on both
    assert np.max(np.abs(ndc)) > 1 - margin - 1e-6
    lo, hi = ndc.min(axis=0), ndc.max(axis=0)
    assert np.all(np.abs(lo + hi) < 0.05), (lo, hi)


@pytest.mark.slow
def test_cli_writes_the_strip_of_the_layout(shipped, tmp_path, capsys):
    """`tamp simulate --png`: one panel per key frame of the plan, the sheet the layout's
    size; the frames were taken at their times (every key frame recorded once)."""
    path = shipped("puzzle_flip")
    png = tmp_path / "strip.png"
    assert main(["simulate", str(path), "--png", str(png)]) in (0, 1)
    assert f"wrote {png}" in capsys.readouterr().out
    from PIL import Image

    frames = key_frames(_plan(path))
    with Image.open(png) as img:
        assert img.size == strip_layout(frames).size


@pytest.mark.slow
def test_recorder_takes_every_key_frame_at_its_time(shipped):
    from tamp.checks.simulate import simulate_plan

    plan = _plan(shipped("puzzle_flip"))
    recorder = Recorder(plan, "strip")
    seen: list[tuple[int, float]] = []

    def spy(sim, data, index, t):
        before = len(recorder.recorded)
        recorder(sim, data, index, t)
        for f in recorder.recorded[before:]:
            seen.append((index, t - f.time_s))

    simulate_plan(plan, base_dir=shipped("puzzle_flip").parent, recorder=spy)
    assert recorder.recorded == list(key_frames(plan))
    assert len(recorder.frames) == len(recorder.recorded)
    assert all(f.shape == (PANEL_SIZE[1], PANEL_SIZE[0], 3) for f in recorder.frames)
    for (index, late), f in zip(seen, recorder.recorded, strict=True):
        assert index == f.action and -0.5 * TIMESTEP <= late < 1.5 * TIMESTEP
