"""Low-level motion of regrasp plans (tamp.core.motion) on the default Panda.

Every property is checked independently of the planner: collisions with a fresh
:class:`RobotCollisionChecker` at a finer joint interpolation than the planner's, TCP lines
with forward kinematics, the object's motion re-derived from the waypoints alone, and the
whole plan with the independent validator :func:`tamp.checks.validate.validate_plan`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import LowLevelError
from lowlevel.ik import solve_ik, solve_ik_path
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.trajectory import ActionTrajectory, SegmentKind, densify
from lowlevel.transform import invert, make_transform, rotation_angle
from midlevel.keyposes import KeyPose
from tamp.core.motion import CARTESIAN_PAIRS, MotionSettings, plan_keypose_motion
from tamp.core.plan_io import trajectory_json
from tamp.formats import parse_plan

SCENE = Path(__file__).resolve().parents[3] / "examples" / "scenes" / "puzzle_flip.toml"
FINE = 0.005  # rad: independent checks interpolate 4x finer than the planner's 0.02
OPEN = 0.08  # m, the Panda's jaws fully open
CUBE = trimesh.creation.box([0.03, 0.03, 0.03])
#: the moved object rests out of the way (behind-left of the robot) in the synthetic queries
T_CUBE = make_transform(None, [-0.45, 0.45, 0.015])


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


def table() -> CollisionScene:
    scene = CollisionScene()
    scene.add_halfspace("table")
    return scene


def keypose(robot, kind: str, q, T_world_object=T_CUBE, width: float = OPEN) -> KeyPose:
    q = np.asarray(q, dtype=np.float64)
    return KeyPose(kind, q, width, T_world_object, robot.fk(q), False)


def plan_pair(robot, scene, q_a, q_b, settings=None, label="query"):
    """plan_keypose_motion for the free pair home -> pregrasp, the cube resting at T_CUBE,
    as the plan file's ``"trajectory"`` entry."""
    keys = [keypose(robot, "home", q_a), keypose(robot, "pregrasp", q_b)]
    traj = plan_keypose_motion(
        robot, scene, CUBE.vertices, CUBE.faces, keys, np.eye(4)[None], settings, label=label
    )
    assert isinstance(traj, ActionTrajectory)
    return trajectory_json(traj)


def with_cube(scene: CollisionScene) -> CollisionScene:
    out = scene.copy()
    out.add("cube", mesh_geometry(CUBE.vertices, CUBE.faces), T_CUBE)
    return out


def assert_dense_valid(robot, checker, Q, width, attached=None):
    """Every state of ``Q`` interpolated at FINE is within limits and collision-free."""
    D = densify(np.asarray(Q), FINE)
    assert np.all(robot.within_limits(D)), "a waypoint leaves the joint limits"
    ok = checker.is_valid_batch(D, width, attached)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        pairs = checker.check(D[i], width, attached).pairs
        pytest.fail(f"interpolated state {i} of {len(D)} collides: {pairs}")
    return D


def assert_free_trajectory(robot, scene, traj, q_a, q_b):
    Q = np.array(traj["q"])
    np.testing.assert_array_equal(Q[0], q_a)
    np.testing.assert_array_equal(Q[-1], q_b)
    assert traj["keypose"][0] == 0 and traj["keypose"][-1] == 1
    assert [s["kind"] for s in traj["segments"]] == ["free"]
    D = assert_dense_valid(robot, RobotCollisionChecker(robot, with_cube(scene)), Q, OPEN)
    # densify keeps every waypoint and never steps more than the resolution
    assert np.max(np.linalg.norm(np.diff(densify(Q, 0.02), axis=0), axis=1)) <= 0.02 + 1e-12
    return D


# --------------------------------------------------------------------------------------------
# free motions


def test_free_motion_between_two_key_configurations(robot):
    scene = table()
    T = make_transform(np.diag([1.0, -1.0, -1.0]), [0.4, -0.3, 0.15])  # TCP pointing down
    ik = solve_ik(robot, T, q_ref=robot.q_home)
    assert ik.success[0]
    q_a, q_b = np.asarray(robot.q_home, dtype=np.float64), ik.q[0]
    traj = plan_pair(robot, scene, q_a, q_b)
    assert_free_trajectory(robot, scene, traj, q_a, q_b)
    times = np.array(traj["times"])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    # the time stamps respect the URDF velocity limits
    dq = np.abs(np.diff(np.array(traj["q"]), axis=0))
    assert np.all(dq <= np.diff(times)[:, None] * robot.velocity_limits * (1 + 1e-9))


def blocked_query(robot):
    """Two collision-free configurations whose straight joint line crosses a box obstacle."""
    q_a = np.array(robot.q_home, dtype=np.float64)
    q_b = q_a.copy()
    q_a[0], q_b[0] = -0.9, 0.9  # swing the arm about the base through the front
    scene = table()
    box = trimesh.creation.box([0.12, 0.12, 0.3])
    scene.add_mesh("pillar", box.vertices, box.faces, make_transform(None, [0.32, 0.0, 0.5]))
    return scene, q_a, q_b


@pytest.fixture(scope="module")
def around_obstacle(robot):
    scene, q_a, q_b = blocked_query(robot)
    return scene, q_a, q_b, plan_pair(robot, scene, q_a, q_b, MotionSettings(seed=3))


def test_motion_around_an_obstacle_that_blocks_the_straight_line(robot, around_obstacle):
    scene, q_a, q_b, traj = around_obstacle
    checker = RobotCollisionChecker(robot, with_cube(scene))
    assert checker.is_valid(q_a, OPEN) and checker.is_valid(q_b, OPEN)
    line = densify(np.stack([q_a, q_b]), FINE)
    blocked = ~checker.is_valid_batch(line, OPEN)
    assert blocked.any()
    hits = {pair for q in line[blocked] for pair in checker.check(q, OPEN).pairs}
    assert any("pillar" in pair for pair in hits)
    D = assert_free_trajectory(robot, scene, traj, q_a, q_b)
    assert len(traj["q"]) > 2  # not the straight line
    assert len(D) > len(line)  # a detour is longer than the blocked straight line


def test_same_seed_gives_identical_trajectories(robot, around_obstacle):
    scene, q_a, q_b, first = around_obstacle
    again = plan_pair(robot, scene, q_a, q_b, MotionSettings(seed=3))
    for key in ("q", "gripper_width", "holding", "transfer", "keypose", "times"):
        assert again[key] == first[key], key
    other = plan_pair(robot, scene, q_a, q_b, MotionSettings(seed=4))
    assert_free_trajectory(robot, scene, other, q_a, q_b)


def bottle(robot, q, width=OPEN):
    """A closed box around the hand at ``q`` (3 mm clearance) whose only opening is a prism
    just wider than link 7: the hand fits through it in no orientation."""
    G = robot.geom_poses(np.asarray(q)[None], width)[0]

    def bounds(links):
        pts = []
        for g, T in zip(robot.collision_geoms, G, strict=True):
            if g.link not in links:
                continue
            if g.kind == "mesh":
                v = g.vertices
            else:  # boxes: their 8 corners
                h = np.asarray(g.params)
                v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
            pts.append(v @ T[:3, :3].T + T[:3, 3])
        pts = np.concatenate(pts)
        return pts.min(axis=0), pts.max(axis=0)

    hand_lo, hand_hi = bounds(set(robot.touch_links))
    link_lo, link_hi = bounds({"panda_link7"})
    c = 3e-3
    cavity_lo, cavity_hi = hand_lo - c, hand_hi + c
    outer_lo, outer_hi = cavity_lo - 0.01, cavity_hi + 0.01
    hole_lo = np.array([link_lo[0] - c, link_lo[1] - c, link_lo[2] - c])
    hole_hi = np.array([link_hi[0] + c, link_hi[1] + c, outer_hi[2] + 0.05])

    def box(lo, hi):
        return trimesh.creation.box(hi - lo, make_transform(None, (lo + hi) / 2))

    shell = box(outer_lo, outer_hi).difference(box(cavity_lo, cavity_hi))
    shell = shell.difference(box(hole_lo, hole_hi))
    # the hand is wider than the opening along y: it cannot leave upwards
    assert hand_hi[1] - hand_lo[1] > np.linalg.norm((hole_hi - hole_lo)[:2])
    return shell


def test_enclosed_goal_fails_within_the_budget_naming_the_segment(robot):
    q_b = np.array(robot.q_home, dtype=np.float64)
    q_a = q_b.copy()
    q_a[0] = 1.2
    scene = table()
    shell = bottle(robot, q_b)
    scene.add_mesh("bottle", shell.vertices, shell.faces)
    checker = RobotCollisionChecker(robot, with_cube(scene))
    assert checker.is_valid(q_a, OPEN) and checker.is_valid(q_b, OPEN)
    assert not checker.is_valid_batch(densify(np.stack([q_a, q_b]), FINE), OPEN).all()
    t0 = time.perf_counter()
    with pytest.raises(LowLevelError, match=r"trapped 0->1 \(home -> pregrasp\): no collision"):
        plan_pair(robot, scene, q_a, q_b, MotionSettings(time_limit=0.5), label="trapped")
    assert time.perf_counter() - t0 < 20.0  # does not hang (not a speed target)


# --------------------------------------------------------------------------------------------
# a full regrasp plan from the shipped scene


@pytest.fixture(scope="module")
def flip(robot):
    from tamp.core.motion import plan_action_motion
    from tamp.core.scene import load_scene
    from tamp.core.world import build_world

    scene = load_scene(SCENE)
    world = build_world(scene, use_cache=False)
    spec = scene.object("puzzle_l")
    plan = world.solver("puzzle_l").reorient(spec.T_world_start, spec.T_world_goal, spec.backward)
    assert plan.ok and plan.regrasps >= 1
    traj = plan_action_motion(world, "puzzle_l", plan)
    assert isinstance(traj, ActionTrajectory)
    return world, spec, plan, trajectory_json(traj)


@pytest.mark.slow
def test_action_trajectory_is_typed_with_enum_kinds(flip):
    from midlevel.keyposes import KeyPoseKind
    from tamp.core.motion import plan_action_motion

    world, _, plan, written = flip
    assert all(isinstance(k.kind, KeyPoseKind) for k in plan.keyposes)
    traj = plan_action_motion(world, "puzzle_l", plan)
    assert len(traj) == len(written["q"]) and traj.q.shape[1] == 7
    kinds = [s.kind for s in traj.segments]
    assert all(isinstance(k, SegmentKind) for k in kinds) and SegmentKind.CARTESIAN in kinds
    assert [s["kind"] for s in written["segments"]] == [str(k) for k in kinds]
    motion = [s for s in traj.segments if s.kind != SegmentKind.GRIPPER]
    assert [s.from_keypose for s in motion] == list(range(len(plan.keyposes) - 1))
    assert SegmentKind.GRIPPER in kinds
    again, first = json.loads(json.dumps(trajectory_json(traj))), json.loads(json.dumps(written))
    for seg in again["segments"] + first["segments"]:
        assert seg.pop("planning_time_s") >= 0.0
    assert again == first  # deterministic, and JSON keeps the kinds as plain strings


@pytest.mark.slow
def test_plan_waypoints_hit_every_key_pose(flip):
    _, _, plan, traj = flip
    Q = np.array(traj["q"])
    K = np.array(traj["keypose"])
    n = len(plan.keyposes)
    at = np.flatnonzero(K >= 0)
    np.testing.assert_array_equal(K[at], np.arange(n))  # each key pose once, in order
    assert at[0] == 0 and at[-1] == len(Q) - 1
    for k, i in enumerate(at):
        np.testing.assert_array_equal(Q[i], plan.keyposes[k].q)
        assert traj["holding"][i] == plan.keyposes[k].holding
        assert traj["gripper_width"][i] == pytest.approx(plan.keyposes[k].gripper_width)
    segs = traj["segments"]
    W = np.array(traj["gripper_width"])
    assert segs[0]["start"] == 0 and segs[-1]["end"] == len(Q) - 1
    assert all(a["end"] == b["start"] for a, b in zip(segs[:-1], segs[1:], strict=True))
    # motion segments join consecutive key poses, the jaws still
    motion = [s for s in segs if s["kind"] != "gripper"]
    assert [(s["from"], s["to"]) for s in motion] == [(k, k + 1) for k in range(n - 1)]
    kinds = [(plan.keyposes[k].kind, plan.keyposes[k + 1].kind) for k in range(n - 1)]
    assert [s["kind"] for s in motion] == [
        "cartesian" if pair in CARTESIAN_PAIRS else "free" for pair in kinds
    ]
    assert all(s["planning_time_s"] > 0 for s in motion)
    for s in motion:
        assert np.ptp(W[s["start"] : s["end"] + 1]) == 0.0
    # a gripper segment wherever the width changes between two key poses: the arm still at
    # the key pose (closing at the grasp, where it ends on the key pose's waypoint; opening
    # at the place pose, where it starts on it)
    grip = {s["from"]: s for s in segs if s["kind"] == "gripper"}
    assert all(s["from"] == s["to"] for s in grip.values())
    for k in range(n - 1):
        wa, wb = plan.keyposes[k].gripper_width, plan.keyposes[k + 1].gripper_width
        if wa == pytest.approx(wb):
            continue
        at_k = k if wb > wa else k + 1
        s = grip[at_k]
        np.testing.assert_array_equal(
            Q[s["start"] : s["end"] + 1],
            Q[s["start"]][None].repeat(s["end"] - s["start"] + 1, axis=0),
        )
        np.testing.assert_array_equal(Q[s["start"]], plan.keyposes[at_k].q)
        assert W[s["start"]] == pytest.approx(wa) and W[s["end"]] == pytest.approx(wb)
    assert len(grip) == sum(
        plan.keyposes[k].gripper_width != pytest.approx(plan.keyposes[k + 1].gripper_width)
        for k in range(n - 1)
    )


@pytest.mark.slow
def test_cartesian_segments_keep_the_tcp_on_the_key_pose_line(robot, flip):
    _, _, plan, traj = flip
    Q = np.array(traj["q"])
    checked = 0
    for s in traj["segments"]:
        if s["kind"] != "cartesian":
            continue
        a, b = plan.keyposes[s["from"]], plan.keyposes[s["to"]]
        p_a, p_b = robot.fk(a.q)[:3, 3], robot.fk(b.q)[:3, 3]
        assert np.linalg.norm(p_b - p_a) > 0.04  # a primitive of length omega = 5 cm
        T = robot.fk_batch(densify(Q[s["start"] : s["end"] + 1], FINE))
        u = (p_b - p_a) / np.linalg.norm(p_b - p_a)
        rel = T[:, :3, 3] - p_a
        along = rel @ u
        off_line = np.linalg.norm(rel - along[:, None] * u, axis=1)
        assert off_line.max() < 1e-3, (s["from"], off_line.max())
        assert along.min() > -1e-3 and along.max() < np.linalg.norm(p_b - p_a) + 1e-3
        # the hand keeps its orientation along a primitive
        R_a = robot.fk(a.q)[:3, :3]
        angles = rotation_angle(R_a, T[:, :3, :3])
        assert np.max(angles) < 1e-2
        checked += 1
    assert checked == 4 * (plan.regrasps + 1)


@pytest.mark.slow
def test_held_object_moves_only_while_holding(robot, flip):
    world, spec, plan, traj = flip
    Q = np.array(traj["q"])
    H = np.array(traj["holding"])
    X = np.array(traj["transfer"])
    T_tcp = robot.fk_batch(Q)
    grasps = np.asarray(plan.grasps_in_object)
    # the object's pose re-derived from the waypoints alone: it rides with the hand
    # (FK @ inverse grasp) while held and stays where it was released otherwise
    T_obj = np.array(spec.T_world_start)
    poses = []
    for i in range(len(Q)):
        if H[i]:
            held = T_tcp[i] @ invert(grasps[X[i]])
            if i > 0 and not H[i - 1]:  # picked up where it rests: no jump
                assert np.linalg.norm(held[:3, 3] - T_obj[:3, 3]) < 1e-3
                assert rotation_angle(T_obj[:3, :3], held[:3, :3]) < 1e-2
            T_obj = held
        else:
            assert X[i] == -1
        poses.append(T_obj)
    poses = np.array(poses)
    np.testing.assert_allclose(poses[-1][:3, 3], spec.T_world_goal[:3, 3], atol=1e-3)
    assert rotation_angle(spec.T_world_goal[:3, :3], poses[-1][:3, :3]) < 1e-2
    # the key poses say the same
    K = np.array(traj["keypose"])
    for i in np.flatnonzero(K >= 0):
        np.testing.assert_allclose(poses[i], plan.keyposes[K[i]].T_world_object, atol=1e-3)
    # between two waypoints the object moves only if the hand holds it at both (closing and
    # opening the hand may shift it by the key poses' IK tolerance, well below a millimetre)
    moved = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) > 1e-3
    assert np.all(H[:-1][moved] & H[1:][moved])
    assert moved.any()
    assert np.array_equal(np.unique(X[H]), np.arange(plan.regrasps + 1))


@pytest.mark.slow
def test_free_segments_of_the_plan_are_collision_free(robot, flip):
    world, _, plan, traj = flip
    from lowlevel.collision import mesh_geometry as geometry

    obj = world.objects["puzzle_l"]
    g = geometry(obj.vertices, obj.faces)
    Q = np.array(traj["q"])
    W = np.array(traj["gripper_width"])
    free = RobotCollisionChecker(robot, world.collision)
    n_free = 0
    for s in traj["segments"]:
        if s["kind"] != "free":
            continue
        a, b = plan.keyposes[s["from"]], plan.keyposes[s["to"]]
        seg = Q[s["start"] : s["end"] + 1]
        np.testing.assert_array_equal(seg[0], a.q)
        np.testing.assert_array_equal(seg[-1], b.q)
        width = float(W[s["start"] : s["end"] + 1].max())
        if a.holding and b.holding:
            grasp = plan.grasps_in_object[traj["transfer"][s["start"]]]
            held = AttachedBody("puzzle_l", g, invert(grasp))
            assert_dense_valid(robot, free, seg, width, held)
        else:
            resting = world.collision.copy()
            resting.add("puzzle_l", g, a.T_world_object)
            assert_dense_valid(robot, RobotCollisionChecker(robot, resting), seg, width)
        n_free += 1
    # home -> pregrasp, lift -> lower per transfer, release -> pregrasp between, release -> home
    assert n_free == 2 * (plan.regrasps + 1) + 1


@pytest.mark.slow
def test_plan_with_motion_passes_the_validator(flip):
    from tamp.checks.validate import validate_plan
    from tamp.core.plan_io import action_json, world_json

    world, _, plan, traj = flip
    data = world_json(world)
    action = action_json("reorient puzzle_l", "puzzle_l", plan)
    action["trajectory"] = traj
    data["actions"] = [action]
    parse_plan(data)  # the plan as written matches the format
    report = validate_plan(data)
    assert report.ok, report.summary()
    assert report.motion_checked
    assert report.n_states_checked > len(traj["q"])


def test_batched_free_motion_matches_single_state_planning(robot, around_obstacle):
    """The free segment (planned with the batched collision checker) is the motion that
    plan_joint_motion finds with single-state checks only, for the same seed."""
    from lowlevel.motion import MotionParams, plan_joint_motion

    scene, q_a, q_b, traj = around_obstacle
    s = MotionSettings(seed=3)
    checker = RobotCollisionChecker(robot, with_cube(scene))
    params = MotionParams(
        time_limit=s.time_limit, seed=s.seed, resolution=s.resolution, simplify_time=s.time_limit
    )
    single = plan_joint_motion(
        lambda q: checker.is_valid(q, OPEN), q_a, q_b, robot.q_lower, robot.q_upper, params
    )
    assert single.method == traj["segments"][0]["method"] == "rrtconnect+simplify"
    np.testing.assert_array_equal(np.array(traj["q"]), single.waypoints)
    assert traj["segments"][0]["length_after_simplify"] == pytest.approx(
        single.length_after_simplify
    )


# --------------------------------------------------------------------------------------------
# the jaws: their own segments, at most the URDF finger speed


def _urdf_finger_limit(robot) -> float:
    """The smallest velocity limit (m/s) of the URDF's prismatic finger joints, read from the
    XML itself."""
    import xml.etree.ElementTree as ET

    root = ET.parse(robot.urdf_path).getroot()
    limits = [
        float(j.find("limit").get("velocity"))
        for j in root.iter("joint")
        if j.get("type") == "prismatic" and "finger" in j.get("name", "")
    ]
    assert limits
    return min(limits)


@pytest.mark.slow
def test_finger_speeds_stay_within_the_urdf_limit(robot, flip):
    _, _, plan, written = flip
    q = np.array(written["q"])
    w = np.array(written["gripper_width"])
    t = np.array(written["times"])
    limit = _urdf_finger_limit(robot)
    assert limit == pytest.approx(0.2)
    dt, dw = np.diff(t), np.abs(np.diff(w))
    moving = dw > 1e-12
    assert moving.any() and np.all(dt[moving] > 0)
    finger_speed = dw[moving] / 2.0 / dt[moving]  # each finger moves half the width change
    assert finger_speed.max() <= limit * (1 + 1e-9)
    assert finger_speed.max() >= 0.5 * limit  # the limit is what times the jaw steps
    # the arm joints stay within theirs too
    arm = np.abs(np.diff(q, axis=0))[dt > 0] / dt[dt > 0, None]
    assert np.all(arm <= np.asarray(robot.velocity_limits) * (1 + 1e-9))


@pytest.mark.slow
def test_closing_and_opening_keep_the_arm_still(flip):
    _, _, plan, written = flip
    q = np.array(written["q"])
    w = np.array(written["gripper_width"])
    key = np.array(written["keypose"])
    dq = np.abs(np.diff(q, axis=0)).max(axis=1)
    dw = np.abs(np.diff(w))
    jaws = np.flatnonzero(dw > 1e-12)
    assert len(jaws) >= 4  # close and open at every transfer, and more on the way
    assert np.all(dq[jaws] == 0.0)  # the arm is still while the jaws move ...
    assert np.all(dw[dq > 0.0] <= 1e-12)  # ... and the jaws while the arm moves
    # the hand closes on arriving at each grasp key pose and opens before leaving the release
    kinds = [k.kind for k in plan.keyposes]
    for k, kind in enumerate(kinds):
        i = int(np.flatnonzero(key == k)[0])
        if kind == "grasp":
            assert dw[i - 1] > 0 and dq[i - 1] == 0.0 and w[i] < w[i - 1]
        if kind == "release":
            j = int(np.flatnonzero(key == k - 1)[0])  # the place key pose
            assert dw[j] > 0 and dq[j] == 0.0 and w[j + 1] > w[j]


def test_a_straight_move_whose_null_space_drifts_still_ends_at_its_key_configuration(robot):
    """The Panda moves its TCP 5 cm straight down. IK tracked along the line from the top
    configuration reaches the bottom pose at the configuration it drifts to, while the bottom
    key configuration is another one of the same pose, 0.3-0.6 rad away in the arm's null
    space (the mid-level, which tracks from the bottom outwards in fewer steps, may land
    there). The move must still end at the key configuration: a self-motion with the TCP held
    at the pose, in small steps; no "configuration jump"."""
    from tamp.core.segments import _track_line

    T_a = make_transform(robot.fk(robot.q_home)[:3, :3], [0.5, 0.1, 0.3])
    q_a = solve_ik(robot, T_a, robot.q_home).q[0]
    T_b = T_a.copy()
    T_b[2, 3] -= 0.05
    q_b0 = solve_ik(robot, T_b, q_a).q[0]
    seed = q_b0.copy()
    seed[0] += 0.4
    seed[2] -= 0.4
    q_b = solve_ik(robot, T_b, seed).q[0]
    np.testing.assert_allclose(robot.fk(q_b), T_b, atol=1e-4)
    assert 0.3 < np.max(np.abs(q_b - q_b0)) < 0.8
    Q = _track_line(robot, q_a, q_b, T_a, T_b, 11, 0.25)
    assert Q is not None
    np.testing.assert_array_equal(Q[0], q_a)
    np.testing.assert_array_equal(Q[-1], q_b)
    assert np.max(np.abs(np.diff(Q, axis=0))) <= 0.25
    T = robot.fk_batch(Q)
    p = T[:, :3, 3]
    # on the segment: x, y fixed, z between the two ends (independent of the planner's line)
    np.testing.assert_allclose(p[:, :2], np.repeat(T_a[None, :2, 3], len(Q), axis=0), atol=2e-4)
    assert np.all((p[:, 2] <= T_a[2, 3] + 2e-4) & (p[:, 2] >= T_b[2, 3] - 2e-4))
    assert np.all(rotation_angle(T[:, :3, :3], T_a[:3, :3]) < 1e-3)


def test_a_steep_but_smooth_stretch_is_refined_and_a_branch_switch_is_not(robot):
    """Tracked in three points 25 mm apart, the 5 cm straight move steps more than 0.1 rad at
    once; the mid-level, which checks the same move in coarse steps, accepts it. Refined, the
    steps shrink below 0.1 rad with the TCP on the line: the move is kept. A path whose middle
    point is on another branch of the same pose (0.3 rad away in the null space) does not
    shrink: it stays a configuration jump."""
    from tamp.core.segments import _refine, _track_line

    T_a = make_transform(robot.fk(robot.q_home)[:3, :3], [0.5, 0.1, 0.3])
    q_a = solve_ik(robot, T_a, robot.q_home).q[0]
    T_b = T_a.copy()
    T_b[2, 3] -= 0.05
    q_b = solve_ik(robot, T_b, q_a).q[0]
    coarse, ok = solve_ik_path(robot, T_a, T_b, 3, q_a, 1.0)
    assert ok and np.max(np.abs(np.diff(coarse, axis=0))) > 0.02
    step = 0.5 * float(np.max(np.abs(np.diff(coarse, axis=0))))  # half the coarse step
    Q = _track_line(robot, q_a, q_b, T_a, T_b, 3, step)
    assert Q is not None and len(Q) > 3
    assert np.max(np.abs(np.diff(Q, axis=0))) <= step + 1e-12
    p = robot.fk_batch(Q)[:, :3, 3]
    np.testing.assert_allclose(p[:, :2], np.repeat(T_a[None, :2, 3], len(Q), axis=0), atol=2e-4)
    # the middle point moved to another configuration of the same pose
    T_mid = T_a.copy()
    T_mid[2, 3] -= 0.025
    seed = coarse[1].copy()
    seed[0] += 0.4
    seed[2] -= 0.4
    other = solve_ik(robot, T_mid, seed).q[0]
    np.testing.assert_allclose(robot.fk(other)[:3, 3], T_mid[:3, 3], atol=1e-4)
    assert np.max(np.abs(other - coarse[1])) > 0.3
    jumpy = np.array(coarse)
    jumpy[1] = other
    assert _refine(robot, jumpy, T_a, T_b, 0.1) is None


@pytest.mark.slow
def test_cached_trajectory_is_the_planned_one_and_keyed_on_the_scene(flip, tmp_path, monkeypatch):
    """With a result cache, a motion asked again is read back: the same trajectory (every array
    and segment) without planning; another scene (a body moved) is planned anew."""
    import dataclasses

    import tamp.core.motion as motion_module

    world, _, plan, written = flip
    cached_world = dataclasses.replace(world, cache_dir=tmp_path, use_cache=True)
    first = motion_module.plan_action_motion(cached_world, "puzzle_l", plan)
    calls = []
    real = motion_module.plan_keypose_motion
    monkeypatch.setattr(
        motion_module, "plan_keypose_motion", lambda *a, **k: calls.append(1) or real(*a, **k)
    )
    again = motion_module.plan_action_motion(cached_world, "puzzle_l", plan)
    assert calls == []
    a, b = trajectory_json(again), trajectory_json(first)
    assert a == b and a["q"] == written["q"]
    assert [s.kind for s in again.segments] == [s.kind for s in first.segments]
    # a body the motion must now clear: another key, planned again
    box = trimesh.creation.box([0.02, 0.02, 0.02])
    far = CollisionScene()
    far.add(
        "far_box", mesh_geometry(box.vertices, box.faces), make_transform(None, [-0.5, 0.6, 0.01])
    )
    motion_module.plan_action_motion(cached_world, "puzzle_l", plan, obstacles=far)
    assert calls == [1]
