"""The physics simulator (`tamp simulate`) on plans of two arms: the handover of
examples/arms/flip_handover.toml holds up in MuJoCo, a receiver that never closes its hand
drops the object and is reported, and one arm regrasps from the table what the other placed.

The plan is made once per module (motion planned, about 12 s without a warm cache). The checks
recompute from every simulation step (a recorder reads MuJoCo's state) what the report states
from its waypoint samples: both TCPs against the planned key poses, the object in the hand(s)
that plan to hold it at every step, the settled object against its goal.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from lowlevel.errors import InputError
from tamp.checks.simulate import FINAL_MAX_DEG, FINAL_MAX_MM, HELD_MAX_MM, simulate_plan
from tamp.checks.simulate.model import build_model
from tamp.checks.simulate.render import key_frames
from tamp.core.plan_io import plan_json, write_plan
from tamp.core.reorient_arms import plan_object_with_arms
from tamp.core.scene import load_scene
from tamp.core.world import build_world
from tamp.formats import parse_plan
from tamp.tools.cli import main

ROOT = Path(__file__).resolve().parents[3]
SCENE = ROOT / "examples" / "arms" / "flip_handover.toml"


@pytest.fixture(scope="module")
def handover_plan(tmp_path_factory) -> Path:
    """The two-arm handover plan of flip_handover.toml, written to a plan file."""
    return _make_plan(SCENE, tmp_path_factory.mktemp("handover"), handovers=1)


def _make_plan(scene: Path, folder: Path, handovers: int) -> Path:
    """Plan ``scene``'s puzzle_l with its arms (motion planned) into ``folder``/plan.json."""
    world = build_world(load_scene(scene))
    result, _, plan = plan_object_with_arms(world, "puzzle_l", motion=True)
    assert result.handovers == handovers
    out = folder / "plan.json"
    write_plan(out, plan_json(plan))
    return out


class _Steps:
    """Every simulation step of the actions: time (s from the action's start), each arm's
    TCP pose, the object's pose and each arm's jaw width (sum of its finger joints, m)."""

    def __init__(self, obj: str) -> None:
        self.obj = obj
        self.t: list[float] = []
        self.tcp: dict[str, list[np.ndarray]] = {}
        self.width: dict[str, list[float]] = {}
        self.object: list[np.ndarray] = []

    def __call__(self, sim, data, index: int, t: float) -> None:
        if index < 0:
            return
        self.t.append(t)
        for arm in sim.arms:
            self.tcp.setdefault(arm.name, []).append(_pose(data, arm.tcp_body))
            self.width.setdefault(arm.name, []).append(float(data.qpos[arm.finger_qpos].sum()))
        self.object.append(_pose(data, sim.object_bodies[self.obj]))


def _pose(data, body: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T


def _angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _run(data: dict, folder: Path):
    plan = parse_plan(data)
    steps = _Steps(plan.actions[0].object)
    report = simulate_plan(plan, base_dir=folder, recorder=steps)
    return plan, report, steps


def _holding_pieces(traj, times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(len(t),)`` bool: the arm holds throughout the trajectory piece containing each
    time (both of its waypoints hold)."""
    hold = np.asarray(traj.holding, dtype=bool)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    return hold[i] & hold[i + 1] & (t <= times[-1])


def _planned_in_hand(action, traj) -> dict[int, np.ndarray]:
    """Transfer -> the object's planned pose in the TCP frame (from its first key pose)."""
    out = {}
    transfer = np.asarray(traj.transfer)
    for c in sorted({int(c) for c in transfer if c >= 0}):
        kp = action.keyposes[int(traj.keypose[int(np.flatnonzero(transfer == c)[0])])]
        out[c] = np.linalg.solve(np.asarray(kp.tcp_pose), np.asarray(kp.object_pose))
    return out


def _in_hand_errors_mm(plan, steps: _Steps) -> dict[str, np.ndarray]:
    """Arm -> ``(n_steps,)``: how far (mm) the object is from where the plan has it in that
    hand, at every step where the arm plans to hold it throughout (NaN elsewhere)."""
    action = plan.actions[0]
    times = np.asarray(next(iter(action.arm_trajectories.values())).times)
    times = times - times[0]
    t = np.asarray(steps.t)
    out = {}
    for arm, traj in action.arm_trajectories.items():
        planned = _planned_in_hand(action, traj)
        holds = _holding_pieces(traj, times, t)
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
        err = np.full(len(t), np.nan)
        for k in np.flatnonzero(holds):
            c = int(traj.transfer[i[k]])
            in_hand = np.linalg.solve(steps.tcp[arm][k], steps.object[k])
            err[k] = 1000.0 * np.linalg.norm(in_hand[:3, 3] - planned[c][:3, 3])
        out[arm] = err
    return out


@pytest.mark.slow
def test_handover_is_held_throughout_and_placed_at_the_goal(handover_plan, capsys):
    data = json.loads(handover_plan.read_text())
    plan, report, steps = _run(data, handover_plan.parent)
    action = plan.actions[0]
    assert report.ok, report.summary()
    # the report names both arms: the left gives, the right receives
    a = report.actions[0]
    assert a.arms == ("left", "right") and not a.dropped
    assert [t.arm for t in a.transfers] == ["left", "right"]
    assert a.transfers[0].handed_to == "right" and a.transfers[1].handed_to is None
    assert all(t.held for t in a.transfers)
    line = report.summary().splitlines()[0]
    assert "held by left, handed over to right, held by right, never dropped" in line

    # every arm is at every key pose of its own when its trajectory says so (the second
    # arm's base pose and joints are the plan's)
    times = np.asarray(next(iter(action.arm_trajectories.values())).times)
    times = times - times[0]
    t = np.asarray(steps.t)
    for arm, traj in action.arm_trajectories.items():
        for row, k in enumerate(traj.keypose):
            if k < 0 or action.keyposes[k].arm != arm:
                continue
            s = int(np.argmin(np.abs(t - times[row])))
            planned = np.asarray(action.keyposes[k].tcp_pose)
            assert np.linalg.norm(steps.tcp[arm][s][:3, 3] - planned[:3, 3]) < 2e-3, (arm, k)

    # at every step one hand at least holds the object where the plan has it, and while
    # both plan to hold it (the handover) both do
    errors = _in_hand_errors_mm(plan, steps)
    left, right = errors["left"], errors["right"]
    planned_any = ~np.isnan(left) | ~np.isnan(right)
    best = np.fmin(left, right)
    assert planned_any.sum() > 1000
    assert np.all(best[planned_any] < HELD_MAX_MM), float(np.nanmax(best))
    both = ~np.isnan(left) & ~np.isnan(right)
    assert both.any()
    assert np.all(left[both] < HELD_MAX_MM) and np.all(right[both] < HELD_MAX_MM)

    # settled at the goal, within the report's tolerances
    goal = np.asarray(plan.objects[action.object].goal_pose)
    final = steps.object[-1]
    assert 1000.0 * np.linalg.norm(final[:3, 3] - goal[:3, 3]) < FINAL_MAX_MM
    assert _angle_deg(final, goal) < FINAL_MAX_DEG
    assert report.plan_duration_s == pytest.approx(float(times[-1]))

    # the CLI: exit 0, the report JSON names the arms of the transfers
    out = handover_plan.parent / "report.json"
    assert main(["simulate", str(handover_plan), "--json", str(out)]) == 0
    assert "handed over to right" in capsys.readouterr().out
    saved = json.loads(out.read_text())["actions"][0]
    assert saved["arms"] == ["left", "right"] and saved["dropped"] is False
    assert [(x["arm"], x["handed_to"]) for x in saved["transfers"]] == [
        ("left", "right"),
        ("right", None),
    ]


def _receiver_never_closes(data: dict) -> dict:
    """The plan with the receiver's jaws kept at their open width from its handover key pose
    on (its ``holding`` flags unchanged)."""
    data = copy.deepcopy(data)
    action = data["actions"][0]
    receiver = action["grasps"][1]["arm"]
    traj = action["arm_trajectories"][receiver]
    open_width = data["arms"][receiver]["gripper"]["max_width"]
    handover = next(
        k
        for k, kp in enumerate(action["keyposes"])
        if kp["kind"] == "handover" and kp["arm"] == receiver
    )
    start = traj["keypose"].index(handover)
    traj["gripper_width"][start:] = [open_width] * (len(traj["q"]) - start)
    for kp in action["keyposes"][handover:]:
        if kp["arm"] == receiver:
            kp["gripper_width"] = open_width
    return data


@pytest.mark.slow
def test_a_receiver_that_never_closes_drops_it(handover_plan, tmp_path, capsys):
    data = _receiver_never_closes(json.loads(handover_plan.read_text()))
    plan, report, steps = _run(data, handover_plan.parent)
    action = plan.actions[0]
    # the corruption did what it says: after the handover the right hand never closes
    # below the width it approached with (it opens fully instead)
    assert action.arm_trajectories is not None
    right = action.arm_trajectories["right"]
    times = np.asarray(right.times)
    t = np.asarray(steps.t)
    row = next(
        r for r, k in enumerate(right.keypose) if k >= 0 and action.keyposes[k].kind == "handover"
    )
    width = np.asarray(steps.width["right"])[t >= times[row] - times[0]]
    assert np.min(width) > right.gripper_width[row - 1] - 1e-3
    assert plan.arms is not None
    assert width[-1] == pytest.approx(plan.arms["right"].gripper.max_width, abs=1e-3)

    # physics: once the giver lets go, the object is in neither hand, and it does not end at
    # its goal
    errors = _in_hand_errors_mm(plan, steps)
    best = np.fmin(errors["left"], errors["right"])
    assert np.nanmax(best) > HELD_MAX_MM
    goal = np.asarray(plan.objects[action.object].goal_pose)
    final = steps.object[-1]
    assert 1000.0 * np.linalg.norm(final[:3, 3] - goal[:3, 3]) > FINAL_MAX_MM

    # the report: dropped, the receiver's transfer not held, the arm named
    a = report.actions[0]
    assert not report.ok and a.dropped
    first_drop = float(t[np.flatnonzero(best > HELD_MAX_MM)[0]])
    assert a.dropped_s is not None and a.dropped_s >= first_drop - 0.5
    assert a.transfers[0].held and not a.transfers[1].held and a.transfers[1].arm == "right"
    assert any("dropped at" in f for f in report.failures)
    assert any("not held in transfer 2 (by right)" in f for f in report.failures)
    assert any("final pose" in f for f in report.failures)
    assert "DROPPED at" in report.summary().splitlines()[0]
    # the CLI exits 1
    path = tmp_path / "open.json"
    path.write_text(json.dumps(data))
    assert main(["simulate", str(path)]) == 1
    assert "FAIL action 1" in capsys.readouterr().out


def _collides(model, g1: int, g2: int) -> bool:
    """MuJoCo's contact filter for two geoms of different bodies (contype/conaffinity)."""
    ct, ca = model.geom_contype, model.geom_conaffinity
    return bool((ct[g1] & ca[g2]) or (ct[g2] & ca[g1]))


@pytest.mark.slow
def test_the_arms_collide_with_each_other_not_with_themselves(handover_plan):
    data = json.loads(handover_plan.read_text())
    sim = build_model(parse_plan(data), base_dir=handover_plan.parent)
    model = sim.model
    assert [a.name for a in sim.arms] == ["left", "right"]
    names = [model.body(int(b)).name for b in model.geom_bodyid]
    left = [g for g, n in enumerate(names) if n.startswith("left/")]
    right = [g for g, n in enumerate(names) if n.startswith("right/")]
    assert left and right and len(left) + len(right) == int(np.count_nonzero(sim.robot_geom))
    assert all(sim.geom_arm[g] == 0 for g in left) and all(sim.geom_arm[g] == 1 for g in right)
    assert all(_collides(model, a, b) for a in left for b in right)
    assert not any(_collides(model, a, b) for a in left for b in left)
    assert not any(_collides(model, a, b) for a in right for b in right)
    table = names.index("world")
    obj = [g for g, n in enumerate(names) if n.startswith("object/")]
    assert all(_collides(model, g, table) and _collides(model, g, obj[0]) for g in left + right)

    # the right arm moved onto the left one: MuJoCo finds contacts between their links
    # (and none between the links of one arm)
    overlap = copy.deepcopy(data)
    overlap["arms"]["right"]["base_pose"] = overlap["arms"]["left"]["base_pose"]
    sim2 = build_model(parse_plan(overlap), base_dir=handover_plan.parent)
    state = mujoco.MjData(sim2.model)
    arms = parse_plan(overlap).arms
    assert arms is not None
    home = np.asarray(arms["left"].home)
    for arm in sim2.arms:
        state.qpos[arm.arm_qpos] = home
    mujoco.mj_forward(sim2.model, state)
    pairs = [
        (int(sim2.geom_arm[state.contact.geom1[i]]), int(sim2.geom_arm[state.contact.geom2[i]]))
        for i in range(state.ncon)
    ]
    assert any({a, b} == {0, 1} for a, b in pairs)
    assert not any(a == b and a >= 0 for a, b in pairs)

    # the strip shows the handover, when the receiver is at its key pose
    frames = key_frames(parse_plan(data))
    handover = [f for f in frames if f.kind == "handover"]
    assert len(handover) == 1 and handover[0].arm == "right"
    trajectories = parse_plan(data).actions[0].arm_trajectories
    assert trajectories is not None
    traj = trajectories["right"]
    assert traj.times is not None
    row = list(traj.keypose).index(handover[0].keypose)
    assert handover[0].time_s == pytest.approx(traj.times[row] - traj.times[0])


@pytest.mark.slow
def test_a_missing_arm_urdf_names_the_arm(handover_plan, tmp_path, capsys):
    data = json.loads(handover_plan.read_text())
    data["arms"]["right"]["urdf"] = "missing/robot.urdf"
    with pytest.raises(InputError, match=r"arms\.right\.urdf: missing/robot\.urdf"):
        build_model(parse_plan(data), base_dir=tmp_path)
    no_times = json.loads(handover_plan.read_text())
    no_times["actions"][0]["arm_trajectories"]["right"]["times"] = None
    no_times["actions"][0]["arm_trajectories"]["left"]["times"] = None
    path = tmp_path / "untimed.json"
    path.write_text(json.dumps(no_times))
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "arm_trajectories.left.times" in err[0]


@pytest.mark.slow
def test_one_arm_takes_from_the_table_what_the_other_placed(tmp_path):
    """flip_handover.toml without handovers, the object starting near the right arm and its
    goal near the left: the right hand places it on a regrasp spot, the left takes it there."""
    text = (
        SCENE.read_text()
        .replace("table_regrasp_cost = 200.0", "handovers = false")
        .replace("start = { xyz = [0.475, 0.0, 0.0] }", "start = { xyz = [0.25, 0.0, 0.0] }")
        .replace("xy = [0.475, 0.1], yaw = 0.3", "xy = [0.72, 0.0], yaw = 0.3")
    )
    scene = tmp_path / "table.toml"
    scene.write_text(text)
    path = _make_plan(scene, tmp_path, handovers=0)
    data = json.loads(path.read_text())
    assert [g["arm"] for g in data["actions"][0]["grasps"]] == ["right", "left"]
    plan, report, steps = _run(data, tmp_path)
    assert report.ok, report.summary()
    a = report.actions[0]
    assert [t.arm for t in a.transfers] == ["right", "left"] and not a.dropped
    assert all(t.held and t.handed_to is None for t in a.transfers)
    # the object rested on the table between the two hands: it was in neither
    errors = _in_hand_errors_mm(plan, steps)
    neither = np.isnan(errors["left"]) & np.isnan(errors["right"])
    held = ~neither
    first, last = np.flatnonzero(held)[[0, -1]]
    assert neither[first:last].any()
    best = np.fmin(errors["left"], errors["right"])
    assert np.all(best[held] < HELD_MAX_MM)
    # between them it lay where the plan releases it: the right hand's release key pose
    action = plan.actions[0]
    release = next(k for k in action.keyposes if k.kind == "release" and k.arm == "right")
    spot = steps.object[first + int(np.flatnonzero(neither[first:last])[0])]
    planned = np.asarray(release.object_pose)
    assert 1000.0 * np.linalg.norm(spot[:3, 3] - planned[:3, 3]) < FINAL_MAX_MM
    assert a.transfers[0].rest is not None and a.transfers[0].rest.mm < FINAL_MAX_MM
    goal = np.asarray(plan.objects["puzzle_l"].goal_pose)
    assert 1000.0 * np.linalg.norm(steps.object[-1][:3, 3] - goal[:3, 3]) < FINAL_MAX_MM
    assert _angle_deg(steps.object[-1], goal) < FINAL_MAX_DEG
