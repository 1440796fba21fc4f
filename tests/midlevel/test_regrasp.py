"""The regrasp sequence solver on the default Panda: key poses, cases, reasons, determinism."""

import numpy as np
import pytest
import trimesh

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.transform import invert, make_transform
from midlevel.grasps import plan_grasps
from midlevel.gripper import get_gripper
from midlevel.objects import load_object
from midlevel.placements import plan_placements
from midlevel.regrasp import RegraspSolver, RegraspSpot
from midlevel.regrasp_search import RegraspFailure, RegraspPlan
from midlevel.resting_poses import placement_at

SPOTS = (RegraspSpot((0.45, -0.25), 0.0), RegraspSpot((0.45, 0.25), 0.5))


@pytest.fixture(scope="module")
def setup():
    obj = load_object("puzzle_l")
    gripper = get_gripper("panda")
    robot = load_robot("panda")
    grasps = plan_grasps(obj, gripper)
    placements = plan_placements(obj, grasps, gripper)
    scene = CollisionScene()
    scene.add_halfspace("table")
    solver = RegraspSolver(obj, gripper, robot, grasps, placements, scene, SPOTS)
    return obj, robot, grasps, placements, scene, solver


def pose(setup, i, xy, yaw):
    obj, _, _, placements, _, _ = setup
    return placement_at(placements[i], xy, yaw, obj.center_of_mass)


def check_plan(setup, plan: RegraspPlan, T_start, T_goal, scene=None):
    """Independent checks of every key pose of a plan."""
    obj, robot, grasps, _, base_scene, _ = setup
    scene = base_scene if scene is None else scene
    geom = mesh_geometry(obj.vertices, obj.faces)
    free = RobotCollisionChecker(robot, scene)
    kinds = [k.kind for k in plan.keyposes]
    assert kinds[0] == "home" and kinds[-1] == "home"
    assert len(kinds) == 2 + 6 * (plan.regrasps + 1)
    np.testing.assert_allclose(plan.keyposes[0].T_world_object, T_start, atol=1e-9)
    np.testing.assert_allclose(plan.keyposes[-1].T_world_object, T_goal, atol=1e-9)
    transfer = -1
    for k, key in enumerate(plan.keyposes):
        assert robot.within_limits(key.q)
        # IK-valid: the TCP pose is the forward kinematics of q
        np.testing.assert_allclose(robot.fk(key.q), key.T_world_tcp, atol=1e-9)
        if key.kind == "pregrasp":
            transfer += 1
        if key.kind == "home":
            assert free.is_valid(key.q, key.gripper_width)
            continue
        T_object_tcp = grasps.T_object_tcp[key.grasp_id]
        np.testing.assert_allclose(plan.grasps_in_object[transfer], T_object_tcp)
        expected_tcp = key.T_world_object @ T_object_tcp
        # the hand is where the grasp says, relative to the object (1e-4 m / 1e-3 rad IK tolerance)
        offset = {"pregrasp": -0.05, "release": -0.05}.get(key.kind, 0.0)
        expected_tcp = expected_tcp @ make_transform(None, [0, 0, offset])
        assert np.linalg.norm(key.T_world_tcp[:3, 3] - expected_tcp[:3, 3]) < 2e-4, (k, key.kind)
        R_err = key.T_world_tcp[:3, :3].T @ expected_tcp[:3, :3]
        assert np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1)) < 2e-3
        if key.holding:
            assert key.gripper_width == pytest.approx(grasps.widths[key.grasp_id])
        if key.kind in ("lift", "lower"):
            # held object: rigid with the TCP, collision-free, nothing else touching
            held = AttachedBody("object", geom, invert(T_object_tcp))
            assert free.is_valid(key.q, key.gripper_width, attached=held), (k, key.kind)
            assert key.T_world_object[2, 3] > 0.04 - 1e-9 or key.node == "goal"
        else:
            with_object = scene.copy()
            with_object.add("object", geom, key.T_world_object)
            width = min(grasps.widths[key.grasp_id] + 0.02, robot.width_limits[1])
            if not key.holding:
                assert key.gripper_width == pytest.approx(width)
            assert RobotCollisionChecker(robot, with_object).is_valid(key.q, width), (k, key.kind)
    # consecutive key poses: the object moves only while held
    for a, b in zip(plan.keyposes[:-1], plan.keyposes[1:], strict=True):
        if not (a.holding and b.holding):
            np.testing.assert_allclose(a.T_world_object, b.T_world_object, atol=1e-9)


def test_zero_regrasps_when_start_and_goal_share_grasps(setup):
    solver = setup[-1]
    T_start, T_goal = pose(setup, 0, (0.5, 0.0), 0.3), pose(setup, 0, (0.4, 0.2), -0.4)
    plan = solver.reorient(T_start, T_goal)
    assert isinstance(plan, RegraspPlan)
    assert plan.regrasps == 0
    assert plan.path.nodes == ("start", "goal")
    check_plan(setup, plan, T_start, T_goal)


def test_regrasp_needed_when_start_and_goal_share_no_grasp(setup):
    solver = setup[-1]
    T_start, T_goal = pose(setup, 0, (0.5, 0.0), 0.3), pose(setup, 1, (0.4, 0.2), 0.0)
    start = solver.evaluate_pose("start", "start", T_start)
    goal = solver.evaluate_pose("goal", "goal", T_goal)
    assert len(start) and len(goal)
    assert len(np.intersect1d(start.grasp_ids, goal.grasp_ids)) == 0
    plan = solver.reorient(T_start, T_goal)
    assert isinstance(plan, RegraspPlan)
    assert plan.regrasps >= 1
    assert all(n.startswith("p") for n in plan.path.nodes[1:-1])
    check_plan(setup, plan, T_start, T_goal)


@pytest.mark.slow
def test_unreachable_goal_is_infeasible_because_of_ik(setup):
    solver = setup[-1]
    T_start, T_goal = pose(setup, 0, (0.5, 0.0), 0.3), pose(setup, 0, (1.6, 0.0), 0.0)
    result = solver.reorient(T_start, T_goal)
    assert isinstance(result, RegraspFailure)
    assert result.stage == "goal"
    assert result.removed["ik"] > 0
    assert "ik" in result.reason and "puzzle_l" in result.reason
    assert result.blockers == ()


@pytest.mark.slow
def test_goal_enclosed_by_a_placed_object_names_the_blocker(setup):
    obj, _, _, _, _, solver = setup
    T_start, T_goal = pose(setup, 0, (0.5, 0.0), 0.3), pose(setup, 0, (0.4, 0.2), 0.0)
    # a ring of walls 3 cm high, 2 mm away from the object: no finger fits
    lo, hi = obj.mesh.bounds
    c = T_goal[:3, 3]
    walls = CollisionScene()
    import trimesh

    ring = trimesh.creation.box([0.2, 0.2, 0.03]).difference(
        trimesh.creation.box([hi[0] - lo[0] + 0.004, hi[1] - lo[1] + 0.004, 0.05])
    )
    walls.add_mesh(
        "neighbour", ring.vertices, ring.faces, make_transform(None, [c[0], c[1], 0.015])
    )
    result = solver.reorient(T_start, T_goal, obstacles=walls, movable=["neighbour"])
    assert isinstance(result, RegraspFailure)
    assert result.stage == "goal"
    assert result.removed["collision:neighbour"] > 0
    assert result.blockers == ("neighbour",)


def test_goal_in_collision_is_an_input_error(setup):
    from lowlevel.errors import InputError

    solver = setup[-1]
    T_start = pose(setup, 0, (0.5, 0.0), 0.3)
    T_goal = pose(setup, 0, (0.4, 0.2), 0.0) @ make_transform(None, [0, 0, -0.01])
    with pytest.raises(InputError, match="goal pose"):
        solver.reorient(T_start, T_goal)


@pytest.mark.slow
def test_same_inputs_give_the_same_plan(setup):
    obj, robot, grasps, placements, scene, _ = setup
    T_start, T_goal = pose(setup, 0, (0.5, 0.0), 0.3), pose(setup, 1, (0.4, 0.2), 0.0)
    plans = []
    for _ in range(2):
        solver = RegraspSolver(obj, get_gripper("panda"), robot, grasps, placements, scene, SPOTS)
        plans.append(solver.reorient(T_start, T_goal))
    a, b = plans
    assert a.path == b.path
    for ka, kb in zip(a.keyposes, b.keyposes, strict=True):
        np.testing.assert_array_equal(ka.q, kb.q)


def test_new_start_pose_reuses_the_offline_part(setup):
    solver = setup[-1]
    T_goal = pose(setup, 1, (0.4, 0.2), 0.0)
    solver.reorient(pose(setup, 0, (0.5, 0.0), 0.3), T_goal)
    calls = []
    original = solver.evaluate_pose

    def counting(name, role, *args, **kwargs):
        calls.append(role)
        return original(name, role, *args, **kwargs)

    solver.evaluate_pose = counting
    try:
        plan = solver.reorient(pose(setup, 2, (0.55, -0.1), -0.5), T_goal)
    finally:
        del solver.evaluate_pose
    assert calls == ["start"]  # regrasp spots and goal came from the cache
    assert isinstance(plan, RegraspPlan)


def test_offline_part_persists_in_the_result_cache(setup, tmp_path):
    from midlevel.cache import ResultCache

    obj, robot, grasps, placements, scene, _ = setup
    T_start, T_goal = pose(setup, 0, (0.5, 0.0), 0.3), pose(setup, 1, (0.4, 0.2), 0.0)
    cache = ResultCache(tmp_path)
    first = RegraspSolver(
        obj, get_gripper("panda"), robot, grasps, placements, scene, SPOTS, cache=cache
    )
    plan_a = first.reorient(T_start, T_goal)
    second = RegraspSolver(
        obj, get_gripper("panda"), robot, grasps, placements, scene, SPOTS, cache=cache
    )
    roles = []
    original = second.evaluate_pose

    def counting(name, role, *args, **kwargs):
        roles.append(role)
        return original(name, role, *args, **kwargs)

    second.evaluate_pose = counting
    plan_b = second.reorient(T_start, T_goal)
    assert roles == []  # regrasp spots, the goal and the start came from the database
    assert plan_a.path == plan_b.path
    for ka, kb in zip(plan_a.keyposes, plan_b.keyposes, strict=True):
        np.testing.assert_array_equal(ka.q, kb.q)
    # another spot list is another key: recomputed
    third = RegraspSolver(
        obj, get_gripper("panda"), robot, grasps, placements, scene, SPOTS[:1], cache=cache
    )
    assert [n.name for n in third.regrasp_nodes()] == [f"p{i}@s0" for i in range(len(placements))]


def _clear(solver, node, rows, scene) -> np.ndarray:
    """(k,) bool, computed here: whether the grasps at ``rows`` of ``node`` clear ``scene``
    (the hand at the grasp, and the robot at pre-grasp and grasp with the jaws open, closed at
    the grasp width and at the retraction holding the object)."""
    from midlevel.placements import Placement, associate_grasps_report

    ids = node.grasp_ids[rows]
    _, (report,) = associate_grasps_report(
        [Placement(node.T_world_object, 0.0, ())], solver.grasps.subset(ids), solver.gripper,
        obstacles=scene, table=False,
    )  # fmt: skip
    ok = np.zeros(len(ids), dtype=bool)
    ok[np.asarray(report.grasp_ids, dtype=np.int64)] = True
    checker = RobotCollisionChecker(solver.robot, scene)
    widths = solver.grasps.widths[ids]
    open_w = solver.approach_width(widths)
    ok &= checker.is_valid_batch(node.q_pregrasp[rows], open_w)
    ok &= checker.is_valid_batch(node.q_grasp[rows], open_w)
    ok &= checker.is_valid_batch(node.q_grasp[rows], widths)
    geometry = mesh_geometry(solver.obj.vertices, solver.obj.faces)
    for i, g in enumerate(ids.tolist()):
        held = AttachedBody("obj", geometry, invert(solver.grasps.T_object_tcp[g]))
        ok[i] &= checker.is_valid(node.q_retract[rows[i]], float(widths[i]), attached=held)
    return ok


@pytest.mark.slow
def test_nodes_restricted_by_added_bodies_reuse_the_ik_and_check_the_bodies(setup, monkeypatch):
    """A query with bodies added to the static world (objects placed so far) reuses the IK of
    the static world's nodes and checks only the new bodies: no IK runs, the grasps kept are
    the static node's rows with their configurations, each clears the merged scene and each
    grasp dropped collides with an added body (both checked here)."""
    import midlevel.pose_checks as pose_checks

    obj, robot, grasps, placements, scene, _ = setup
    solver = RegraspSolver(obj, get_gripper("panda"), robot, grasps, placements, scene, SPOTS)
    T_start = pose(setup, 0, (0.5, 0.0), 0.3)
    base_nodes = [solver.start_node(T_start), *solver.regrasp_nodes()]
    # a block beside the start and another beside the first regrasp spot
    extra = CollisionScene()
    block = trimesh.creation.box([0.05, 0.05, 0.12])
    near_spot = (SPOTS[0].xy[0] + 0.07, SPOTS[0].xy[1])
    for name, xy in (("near_start", (0.5, 0.075)), ("near_spot", near_spot)):
        T = make_transform(None, [*xy, 0.06])
        extra.add(name, mesh_geometry(block.vertices, block.faces), T)
    merged = scene.copy()
    for name in extra.names:
        merged.add(name, extra.body(name).geometry, extra.body(name).T_world_body)

    calls = []
    real = pose_checks.solve_ik
    monkeypatch.setattr(pose_checks, "solve_ik", lambda *a, **k: calls.append(1) or real(*a, **k))
    nodes = [solver.start_node(T_start, extra), *solver.regrasp_nodes(extra)]
    assert calls == []  # the static world's IK was reused
    dropped_total = 0
    for node, base in zip(nodes, base_nodes, strict=True):
        rows = np.searchsorted(base.grasp_ids, node.grasp_ids)
        np.testing.assert_array_equal(base.grasp_ids[rows], node.grasp_ids)
        np.testing.assert_array_equal(base.q_grasp[rows], node.q_grasp)
        assert _clear(solver, base, rows, merged).all()
        dropped = np.setdiff1d(np.arange(len(base)), rows)
        assert not _clear(solver, base, dropped, extra).any()
        dropped_total += len(dropped)
    assert dropped_total > 0 and len(nodes[0]) < len(base_nodes[0])


def test_held_goal_in_mid_air_ends_holding_the_object(setup):
    """A held goal 10 cm above the table: the plan lowers the object into it and ends there,
    closed on the last transfer's grasp, with no release and no return home; the hand's pose
    (forward kinematics) holds the object exactly at the goal."""
    obj, robot, grasps, _, _, solver = setup
    T_start = pose(setup, 0, (0.5, 0.0), 0.3)
    T_goal = pose(setup, 0, (0.4, 0.2), -0.4)
    T_goal[2, 3] += 0.10
    plan = solver.reorient(T_start, T_goal, hold=True)
    assert isinstance(plan, RegraspPlan), plan
    kinds = [k.kind for k in plan.keyposes]
    assert kinds[0] == "home" and kinds[-2:] == ["lower", "hold"]
    assert kinds.count("release") == plan.regrasps and kinds.count("home") == 1
    last = plan.keyposes[-1]
    g = plan.path.grasp_ids[-1]
    assert last.holding and last.gripper_width == pytest.approx(grasps.widths[g])
    T_object = robot.fk(last.q) @ invert(grasps.T_object_tcp[g])
    np.testing.assert_allclose(T_object, T_goal, atol=1e-4)
    np.testing.assert_allclose(last.T_world_object, T_goal, atol=1e-9)
    # the same pose released in mid-air is planned as a place (the mid-level does not judge
    # stability; the scene check does): it ends with release and home
    placed = solver.reorient(T_start, T_goal)
    assert [k.kind for k in placed.keyposes][-2:] == ["release", "home"]


@pytest.mark.slow
def test_the_grasp_sample_never_hides_a_grasp_of_the_start_or_the_goal(setup):
    """A solver that samples only 8 of puzzle_l's grasps for its regrasp graph: the start and
    the goal still test every grasp (a start whose few accessible grasps are all outside the
    sample is not infeasible), and an infeasible verdict counts every grasp against a check,
    none against the sample's cap."""
    from midlevel.regrasp import RegraspParams

    obj, robot, grasps, placements, scene, _ = setup
    small = RegraspSolver(
        obj, get_gripper("panda"), robot, grasps, placements, scene, SPOTS,
        RegraspParams(max_grasps=8),
    )  # fmt: skip
    assert len(small.candidate_ids) == 8 < len(small.usable_ids) == len(grasps)
    T_start = pose(setup, 0, (0.5, 0.0), 0.3)
    start = small.evaluate_pose("start", "start", T_start)
    outside = np.setdiff1d(start.grasp_ids, small.candidate_ids)
    assert len(outside) > 0
    # the start and the goal share grasps that the sample lacks: no regrasp needed
    T_goal = pose(setup, 0, (0.45, 0.15), -0.4)
    plan = small.reorient(T_start, T_goal)
    assert isinstance(plan, RegraspPlan) and plan.regrasps == 0
    check_plan(setup, plan, T_start, T_goal)
    far = small.reorient(T_start, pose(setup, 0, (1.6, 0.0), 0.0))
    assert isinstance(far, RegraspFailure) and far.stage == "goal"
    assert sum(far.removed.values()) == len(grasps)


def test_select_placements_keeps_robust_and_spread_ones():
    """The 128-sided prism lying on its side: 130 stable placements when none is merged. With
    12 places the regrasp spots get the two caps (the most robust) and ten side faces spread
    around the axis, no two within 20 degrees; with 24 (more than 360 / 20 = 18 sides fit)
    the spread ones come first and the places left are filled, each index once."""
    import dataclasses

    import trimesh

    from midlevel.objects import ObjectModel
    from midlevel.placements import PlacementParams, stable_placements
    from midlevel.regrasp_selection import select_placements

    mesh = trimesh.creation.cylinder(radius=0.02, height=0.08, sections=128)
    every = PlacementParams(distinct_angle=0, cluster_angle=0, drop_test=False)
    placements = stable_placements(ObjectModel("c", mesh, "t"), every)
    assert len(placements) == 130
    # the sides roll (they do not hold): taken as holding here, to test the spread alone
    placements = [dataclasses.replace(p, holds=True) for p in placements]
    down = np.array([-p.T_world_object[2, :3] for p in placements])
    caps = {i for i in range(130) if abs(down[i][2]) > 0.999}
    assert len(caps) == 2
    for limit in (12, 24):
        chosen = select_placements(placements, limit).tolist()
        assert len(chosen) == limit == len(set(chosen)) and caps <= set(chosen)
        sides = [i for i in chosen if i not in caps]
        d = down[sides]
        cos = d @ d.T
        np.fill_diagonal(cos, -1.0)
        far_apart = np.sum(np.all(cos < np.cos(0.35) + 1e-9, axis=1))
        assert far_apart >= (len(sides) if limit == 12 else 0)
    assert select_placements(placements, None).tolist() == list(range(130))
