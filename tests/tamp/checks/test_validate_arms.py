"""The plan validator on plans of two arms: two shipped Pandas 0.95 m apart facing each other
(a scene with ``[[robots]]``), a flip of puzzle_l that the dual-arm regrasp planner solves
with a handover, written as a plan file; then corrupted copies, each violation checked to be
found and to name its arm. The corruptions are made and checked with the planners' own
kinematics and collision models (lowlevel), independent of the validator's."""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

from midlevel.dual_regrasp import DualCosts, DualPlan, plan_dual
from midlevel.resting_poses import placement_at
from tamp.checks.validate import ValidationReport, validate_plan
from tamp.core.plan import PlanAction, describe_world
from tamp.core.plan_io import plan_json
from tamp.core.scene import load_scene
from tamp.core.world import build_world
from tests.midlevel.test_handover import _arms_clear

pytestmark = pytest.mark.slow

SCENE = """
[[robots]]
arm = "left"
name = "panda"
base = { xyz = [0.0, 0.0, 0.0] }

[[robots]]
arm = "right"
name = "panda"
base = { xyz = [0.95, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793] }

[[regrasp]]
xy = [0.475, -0.3]
yaw = 0.0

[[regrasp]]
xy = [0.475, 0.3]
yaw = 0.5

[objects.puzzle_l]
start = { xyz = [0.475, 0.0, 0.0] }
"""
HANDOVER_CHEAP = DualCosts(handover=1.0, table_regrasp=200.0)


@pytest.fixture(scope="module")
def dual(tmp_path_factory):
    """``(world, plan dict, dual plan)``: the flip planned with a handover."""
    folder = tmp_path_factory.mktemp("dual")
    (folder / "scene.toml").write_text(SCENE)
    world = build_world(load_scene(folder / "scene.toml"), cache_dir=folder / "cache")
    obj = world.objects["puzzle_l"]
    arms = {a: world.solver("puzzle_l", a) for a in world.arms}
    pls, com = arms["left"].placements, obj.center_of_mass
    R = [placement_at(p, (0.0, 0.0), 0.0, com)[:3, :3] for p in pls]
    dots = np.array([[a[:, 2] @ b[:, 2] for b in R] for a in R])
    i, j = np.unravel_index(np.argmin(dots), dots.shape)  # upside down
    T_s = placement_at(pls[i], (0.475, 0.0), 0.0, com)
    T_g = placement_at(pls[j], (0.475, 0.1), 0.3, com)
    plan = plan_dual(obj, arms, T_s, T_g, costs=HANDOVER_CHEAP, handover_poses=6, seed=1)
    assert isinstance(plan, DualPlan) and plan.handovers == 1 and plan.table_regrasps == 0
    transfers = [s for s in plan.steps if s.kind == "transfer"]
    action = PlanAction(
        "(reorient puzzle_l)",
        "puzzle_l",
        plan.handovers + plan.table_regrasps,
        tuple(s.node for s in transfers) + (transfers[-1].to_node,),
        tuple(s.grasp_id for s in transfers),
        np.array([arms[s.arm].grasps.T_object_tcp[s.grasp_id] for s in transfers]),
        np.array([arms[s.arm].grasps.widths[s.grasp_id] for s in transfers]),
        plan.keyposes,
        grasp_arms=tuple(s.arm for s in transfers),
    )
    described = describe_world(world, goals=["puzzle_l"])
    o = dataclasses.replace(described.objects["puzzle_l"], T_world_start=T_s, T_world_goal=T_g)
    described = dataclasses.replace(described, objects={"puzzle_l": o})
    data = json.loads(json.dumps(plan_json(described.with_actions([action]))))
    return world, data, plan


def _keys(data: dict) -> list[dict]:
    return data["actions"][0]["keyposes"]


def _of(data: dict, arm: str, kind: str) -> int:
    """The index of ``arm``'s first key pose of ``kind``."""
    return next(k for k, kp in enumerate(_keys(data)) if kp["arm"] == arm and kp["kind"] == kind)


def _corrupt(data: dict, edit) -> dict:
    bad = copy.deepcopy(data)
    edit(bad)
    bad.pop("keyposes", None)  # the one-action copy of the key poses
    return bad


def _named(report: ValidationReport, kind: str, arm: str) -> list:
    return [v for v in report.violations if v.kind == kind and v.arm == arm]


def _last_states(data: dict, k: int, world) -> dict[str, tuple[np.ndarray, float]]:
    """Every arm's ``(q, width)`` at key pose ``k`` (its latest key pose, home before)."""
    state = {
        a: (np.asarray(s.robot.q_home), float(s.robot.width_limits[1]))
        for a, s in world.arms.items()
    }
    for kp in _keys(data)[: k + 1]:
        state[kp["arm"]] = (np.asarray(kp["q"]), kp["gripper_width"])
    return state


# --- key-pose-level plans -------------------------------------------------------------------
def test_the_dual_plan_is_valid_and_every_key_pose_state_is_checked(dual):
    world, data, plan = dual
    report = validate_plan(data)
    assert report.ok, report.summary()
    assert not report.motion_checked and report.coarse_actions == (0,)
    keys = _keys(data)
    # one state per key pose and the start; each arm moves at each of its own key poses
    assert report.n_states_checked == len(keys) + 1
    assert report.states_per_arm is not None
    for arm in world.arms:
        assert report.states_per_arm[arm] == sum(kp["arm"] == arm for kp in keys)
    # the handover is in the plan: the receiver closes while the giver holds
    assert any(kp["kind"] == "handover" and kp["arm"] == "right" for kp in keys)
    assert report.to_json()["states_per_arm"] == dict(report.states_per_arm)


def test_an_arm_moved_into_the_other_is_an_arm_collision_naming_it(dual):
    world, data, _ = dual
    k = _of(data, "right", "pregrasp")
    right = world.arms["right"].robot
    state = _last_states(data, k, world)
    q_left, w_left = state["left"]
    q0, w = np.asarray(_keys(data)[k]["q"]), _keys(data)[k]["gripper_width"]
    found = None
    for d1 in np.linspace(0.0, 0.8, 9):  # lean forward (joint 2) and stretch (joint 4)
        for d3 in np.linspace(0.0, 1.2, 7):
            q = q0 + np.array([0.0, d1, 0.0, d3, 0.0, 0.0, 0.0])
            if right.within_limits(q) and not _arms_clear(
                world.arms["left"].robot, q_left, w_left, right, q, w
            ):
                found = q
                break
        if found is not None:
            break
    assert found is not None, "no configuration of the right arm reaching into the left one"

    def edit(bad):
        kp = _keys(bad)[k]
        kp["q"] = found.tolist()
        kp["tcp_pose"] = right.fk(found).tolist()

    report = validate_plan(_corrupt(data, edit))
    hits = _named(report, "arm-collision", "right")
    assert hits, report.summary()
    assert all("left/" in v.detail and "right/" in v.detail for v in hits)
    assert all(v.segment == f"keypose {k} (pregrasp, right)" for v in hits), report.summary()


def test_a_receiver_grasp_off_by_2_cm_is_a_handover_violation(dual):
    world, data, _ = dual
    t = next(i for i, g in enumerate(data["actions"][0]["grasps"]) if g["arm"] == "right")

    def edit(bad):
        g = np.array(bad["actions"][0]["grasps"][t]["grasp"])
        g[:3, 3] += g[:3, :3] @ np.array([0.02, 0.0, 0.0])  # 2 cm across the jaws' plane
        bad["actions"][0]["grasps"][t]["grasp"] = g.tolist()

    report = validate_plan(_corrupt(data, edit))
    k = _of(data, "right", "handover")
    handover = _named(report, "handover", "right")
    assert handover and handover[0].index == k, report.summary()
    # the key pose itself: its object_pose is off the receiver's tcp_pose @ grasp
    assert any(v.index == k for v in _named(report, "keypose", "right"))
    assert not _named(report, "handover", "left")


def test_the_object_moving_with_no_hand_holding_it_is_found(dual):
    world, data, _ = dual
    k = _of(data, "left", "pregrasp")  # nobody holds the object yet

    def edit(bad):
        T = np.array(_keys(bad)[k]["object_pose"])
        T[:3, 3] += [0.05, 0.0, 0.0]
        _keys(bad)[k]["object_pose"] = T.tolist()

    report = validate_plan(_corrupt(data, edit))
    moved = _named(report, "object-teleport", "left")
    assert moved and moved[0].index == k, report.summary()
    assert "no hand holds it" in moved[0].detail


def test_the_object_moving_with_the_arm_that_does_not_hold_it(dual):
    world, data, _ = dual
    k = _of(data, "right", "pregrasp")  # the left hand holds the object here

    def edit(bad):
        T = np.array(_keys(bad)[k]["object_pose"])
        T[:3, 3] += [0.0, 0.0, 0.03]
        _keys(bad)[k]["object_pose"] = T.tolist()

    report = validate_plan(_corrupt(data, edit))
    moved = _named(report, "object-teleport", "right")
    assert moved and moved[0].index == k, report.summary()
    assert "held by left" in moved[0].detail


def test_a_key_pose_of_an_arm_not_in_arms_is_a_format_error(dual):
    _, data, _ = dual

    def edit(bad):
        _keys(bad)[3]["arm"] = "middle"

    report = validate_plan(_corrupt(data, edit))
    assert report.kinds() == {"format"}, report.summary()
    (v,) = report.violations
    assert "keyposes[3].arm" in v.detail and "middle" in v.detail


def test_the_first_arms_q_given_to_the_second_is_found(dual):
    world, data, _ = dual
    k = _of(data, "right", "lower")
    q_left = _keys(data)[_of(data, "left", "lift")]["q"]

    def edit(bad):
        _keys(bad)[k]["q"] = list(q_left)

    report = validate_plan(_corrupt(data, edit))
    # independent: the right arm's FK of the left arm's q is far from the stated tcp_pose
    right = world.arms["right"].robot
    T_fk = right.fk(np.asarray(q_left))
    assert np.linalg.norm(T_fk[:3, 3] - np.array(_keys(data)[k]["tcp_pose"])[:3, 3]) > 0.05
    hits = [v for v in _named(report, "keypose", "right") if v.index == k]
    assert hits and "FK(q) of right" in hits[0].detail, report.summary()
    assert not [v for v in report.violations if v.arm == "left" and v.kind == "keypose"]


def test_a_grasp_of_the_wrong_arm_is_a_format_error(dual):
    _, data, _ = dual

    def edit(bad):
        bad["actions"][0]["grasps"][0]["arm"] = "right"

    report = validate_plan(_corrupt(data, edit))
    assert report.kinds() == {"format"}
    assert "grasps[0].arm" in report.violations[0].detail


# --- trajectory-level plans -----------------------------------------------------------------
def _velocity_limits(world) -> dict[str, np.ndarray]:
    """Arm joint speed limits from each arm's URDF, read with pinocchio here."""
    import pinocchio as pin  # heavy: the test's own URDF reading

    out = {}
    for arm, setup in world.arms.items():
        model = pin.buildModelFromUrdf(str(setup.robot.urdf_path))
        idx = [model.joints[model.getJointId(n)].idx_v for n in setup.robot.arm_joint_names]
        out[arm] = np.array(model.velocityLimit[idx])
    return out


def arm_trajectories(data: dict, world, fraction: float = 0.5, step: float = 0.05) -> dict:
    """``arm_trajectories`` for the key poses of ``data``: the arm of each key pose moves to it
    by straight joint interpolation (``step`` rad at most per waypoint), the others repeat;
    the jaw closes on arrival at a key pose that takes the object and opens before leaving one
    that lets go (or before the move when only the width changes), the arm still; times at
    ``fraction`` of every joint's speed limit (and 0.05 m/s of jaw width)."""
    keys = _keys(data)
    arms = list(data["arms"])
    v_lim = _velocity_limits(world)
    home = {a: np.array(data["arms"][a]["home"]) for a in arms}
    cur = {a: (home[a], float(world.arms[a].robot.width_limits[1]), False, -1) for a in arms}
    rows = {a: [cur[a]] for a in arms}  # (q, width, holding, keypose)
    segments: dict[str, list[dict]] = {a: [] for a in arms}
    times = [0.0]

    def push(mover: str, q, w, h, key, seconds):
        for a in arms:
            rows[a].append((q, w, h, key) if a == mover else (rows[a][-1][0], rows[a][-1][1], rows[a][-1][2], -1))  # fmt: skip
        times.append(times[-1] + max(seconds, 1e-3))

    last_key = dict.fromkeys(arms, -1)
    for k, kp in enumerate(keys):
        a = kp["arm"]
        q0, w0, h0, _ = rows[a][-1]
        q1, w1, h1 = np.array(kp["q"]), kp["gripper_width"], kp["holding"]
        closes = h1 and not h0
        if not closes and abs(w1 - w0) > 1e-12:  # the jaw first, at the key pose it leaves
            start = len(rows[a]) - 1
            if last_key[a] >= 0:  # the arm stands at its last key pose
                rows[a][start] = (q0, w0, h0, last_key[a])
            push(a, q0, w1, h1 and h0, -1, abs(w1 - w0) / 0.05)
            frm = last_key[a] if last_key[a] >= 0 else k
            segments[a].append({"from": frm, "to": frm, "kind": "gripper", "start": start, "end": start + 1})  # fmt: skip
            if last_key[a] < 0:  # no key pose to stand at: carry this one
                rows[a][-1] = (q0, w1, h1 and h0, k)
        start = len(rows[a]) - 1
        n = max(1, int(np.ceil(np.max(np.abs(q1 - q0)) / step)))
        for i in range(1, n + 1):
            q = q0 + i / n * (q1 - q0)
            dt = float(np.max(np.abs(q1 - q0) / n / (fraction * v_lim[a])))
            last = i == n and not closes
            push(a, q, w0 if closes else w1, h0 and h1, k if last else -1, dt)
        if last_key[a] >= 0 and np.max(np.abs(q1 - q0)) > 0:
            segments[a].append({"from": last_key[a], "to": k, "kind": "free", "start": start, "end": len(rows[a]) - 1})  # fmt: skip
        if closes:
            start = len(rows[a]) - 1
            push(a, q1, w1, True, k, abs(w1 - w0) / 0.05)
            segments[a].append({"from": k, "to": k, "kind": "gripper", "start": start, "end": start + 1})  # fmt: skip
        last_key[a] = k
    out = {}
    for a in arms:
        q, w, h, key = zip(*rows[a], strict=True)
        out[a] = {
            "q": [list(map(float, x)) for x in q],
            "gripper_width": [float(x) for x in w],
            "holding": [bool(x) for x in h],
            "transfer": [0 if x else -1 for x in h],
            "keypose": [int(x) for x in key],
            "times": list(times),
            "segments": segments[a],
        }
    return out


@pytest.fixture(scope="module")
def timed(dual):
    world, data, _ = dual
    out = copy.deepcopy(data)
    out["actions"][0]["arm_trajectories"] = arm_trajectories(data, world)
    out.pop("keyposes", None)
    return out


def test_a_timed_dual_plan_is_replayed_on_one_time_base(dual, timed):
    world, data, _ = dual
    report = validate_plan(timed, resolution=0.02)
    trajs = timed["actions"][0]["arm_trajectories"]
    assert report.motion_checked and report.coarse_actions == ()
    # the straight joint moves of this plan clear everything: nothing to report
    assert report.ok, report.summary()
    # every interval is cut finely enough for its fastest joint, over both arms
    Q = {a: np.array(t["q"]) for a, t in trajs.items()}
    steps = np.max([np.max(np.abs(np.diff(q, axis=0)), axis=1) for q in Q.values()], axis=0)
    W = {a: np.array(t["gripper_width"]) for a, t in trajs.items()}
    jaw = np.max([np.abs(np.diff(w)) for w in W.values()], axis=0)
    expected = int(np.sum(np.maximum(1, np.maximum(np.ceil(steps / 0.02), np.ceil(jaw / 2e-3)))))
    assert report.n_states_checked == expected + 1
    assert report.states_per_arm is not None
    assert sum(report.states_per_arm.values()) <= report.n_states_checked + len(trajs)


def test_too_fast_a_trajectory_is_an_arm_speed_violation_naming_the_arm(dual, timed):
    world, _, _ = dual
    fast = copy.deepcopy(timed)
    trajs = fast["actions"][0]["arm_trajectories"]
    t = np.array(trajs["left"]["times"]) / 4.0  # at half the limit: now twice over it
    for traj in trajs.values():
        traj["times"] = t.tolist()
    report = validate_plan(fast, resolution=0.05)
    v_lim = _velocity_limits(world)
    for arm in ("left", "right"):
        Q = np.array(trajs[arm]["q"])
        speed = np.abs(np.diff(Q, axis=0)) / np.diff(t)[:, None]
        over = np.flatnonzero((speed > v_lim[arm]).any(axis=0))
        assert len(over), "the test's trajectory does not exceed the limit"
        hits = _named(report, "arm-speed", arm)
        assert hits, report.summary()
        named = {v.detail.split(": ", 1)[1].split(" ")[0] for v in hits}
        joints = world.arms[arm].robot.arm_joint_names
        assert named == {joints[j] for j in over}


def test_trajectories_of_different_lengths_are_a_format_error(timed):
    bad = copy.deepcopy(timed)
    traj = bad["actions"][0]["arm_trajectories"]["right"]
    for key in ("q", "gripper_width", "holding", "transfer", "keypose", "times"):
        traj[key] = traj[key][:-1]
    report = validate_plan(bad)
    assert report.kinds() == {"format"}, report.summary()
    assert "one time base" in report.violations[0].detail


def test_a_missing_arm_trajectory_is_a_format_error(timed):
    bad = copy.deepcopy(timed)
    del bad["actions"][0]["arm_trajectories"]["right"]
    report = validate_plan(bad)
    assert report.kinds() == {"format"}
    assert "no trajectory for right" in report.violations[0].detail
