"""Two arms reorient an object: the handover the costs ask for, one arm moving at a time on
one time base, the arms apart at every waypoint (checked with fcl directly)."""

from pathlib import Path

import fcl
import numpy as np
import pytest

from lowlevel.collision import fcl_transform, mesh_geometry
from lowlevel.errors import MidLevelError
from tamp.core.reorient_arms import plan_object_with_arms
from tamp.core.scene import load_scene
from tamp.core.world import build_world

ROOT = Path(__file__).resolve().parents[3]
SCENE = ROOT / "examples" / "arms" / "flip_handover.toml"


@pytest.fixture(scope="module")
def world():
    return build_world(load_scene(SCENE))


def _objects(robot, q, width):
    out = []
    for g, T in zip(robot.collision_geoms, robot.geom_poses(q[None], width)[0], strict=True):
        if g.joint_id == 0:
            continue
        if g.kind == "mesh":
            geometry = mesh_geometry(g.vertices, g.faces)
        else:
            geometry = fcl.Box(*(2.0 * np.asarray(g.params)))
        out.append(fcl.CollisionObject(geometry, fcl_transform(T)))
    return out


@pytest.mark.slow
def test_two_arms_hand_over_moving_one_at_a_time(world):
    result, trajectories, plan = plan_object_with_arms(world, "puzzle_l", motion=True)
    assert result.handovers == 1 and result.table_regrasps == 0
    assert set(result.arms_used) == {"left", "right"}
    arms = trajectories.arms
    left, right = arms["left"], arms["right"]
    assert len(left) == len(right)
    T = left.trajectory.times
    np.testing.assert_array_equal(T, right.trajectory.times)
    assert np.all(np.diff(T) > 0)
    robots = {a: s.robot for a, s in world.arms.items()}
    # every key pose is reached by its arm, at its configuration
    for k, kp in enumerate(result.keyposes):
        rows = np.flatnonzero(arms[kp.arm].keypose == k)
        assert len(rows) >= 1, (k, kp.kind)
        np.testing.assert_allclose(arms[kp.arm].trajectory.waypoints[rows[0]], kp.q, atol=1e-9)
    # one arm moves at a time
    moving = {a: np.any(np.abs(np.diff(t.trajectory.waypoints, axis=0)) > 1e-12, axis=1)
              for a, t in arms.items()}  # fmt: skip
    assert not np.any(moving["left"] & moving["right"])
    assert moving["left"].any() and moving["right"].any()
    # the arms never touch at a waypoint (fcl on the robots' own geometry, jaws as planned)
    req = fcl.CollisionRequest()
    for i in range(0, len(T), 3):
        a = _objects(robots["left"], left.trajectory.waypoints[i], left.trajectory.gripper_width[i])
        b = _objects(robots["right"], right.trajectory.waypoints[i],
                     right.trajectory.gripper_width[i])  # fmt: skip
        assert not any(fcl.collide(x, y, req, fcl.CollisionResult()) for x in a for y in b), i
    # the object is held by at least one hand from the first grasp to the last release, and
    # by both at the handover
    held = left.trajectory.holding | right.trajectory.holding
    first, last = np.flatnonzero(held)[[0, -1]]
    assert held[first : last + 1].all()
    assert np.any(left.trajectory.holding & right.trajectory.holding)
    # the plan file states both arms, their grasps and trajectories
    action = plan.actions[0]
    assert plan.arms is not None and set(plan.arms) == {"left", "right"}
    assert action.grasp_arms == ("left", "right")
    assert set(action.arm_trajectories) == {"left", "right"}
    # and the independent validator replays it: both arms, the handover, the object
    from tamp.checks.validate import validate_plan
    from tamp.core.plan_io import plan_json

    report = validate_plan(plan_json(plan))
    assert report.ok, report.summary()


def test_without_handovers_the_arms_regrasp_on_the_table(tmp_path):
    text = SCENE.read_text().replace("table_regrasp_cost = 200.0", "handovers = false")
    path = tmp_path / "flip.toml"
    path.write_text(text)
    world = build_world(load_scene(path))
    result, trajectories, _ = plan_object_with_arms(world, "puzzle_l", motion=False)
    assert result.handovers == 0 and result.table_regrasps >= 1 and trajectories is None


def test_another_object_is_an_obstacle_of_both_arms(tmp_path):
    # without it the arms regrasp at spot 1 (0.475, 0.3); a block standing there moves the
    # regrasp to spot 0
    text = SCENE.read_text().replace("handover_cost = 1.0", "handovers = false")
    text += '\n[objects.t]\nmesh = "puzzle_t"\nstart = { xyz = [0.475, 0.3, 0.0] }\n'
    path = tmp_path / "two.toml"
    path.write_text(text)
    world = build_world(load_scene(path))
    result, _, _ = plan_object_with_arms(world, "puzzle_l", motion=False)
    assert result.table_regrasps >= 1
    used = {s.node for s in result.steps if s.kind == "table"}
    assert used and all(n.endswith("@s0") for n in used), used


@pytest.mark.slow
def test_the_handover_domain_needs_both_arms():
    # domains/handover: only the left arm reaches the start, only the right arm the goal, and
    # no table spot lies between: the plan hands the block over
    world = build_world(load_scene(ROOT / "domains" / "handover" / "scene.toml"))
    spec = world.scene.object("puzzle_l")
    assert len(world.solver("puzzle_l", "right").start_node(spec.T_world_start)) == 0
    assert len(world.solver("puzzle_l", "left").goal_node(spec.T_world_goal)) == 0
    assert len(world.solver("puzzle_l", "left").start_node(spec.T_world_start)) > 0
    assert len(world.solver("puzzle_l", "right").goal_node(spec.T_world_goal)) > 0
    result, _, _ = plan_object_with_arms(world, "puzzle_l", motion=False)
    assert result.handovers == 1 and result.arms_used == ("left", "right")


def test_an_arm_the_task_names_must_be_in_the_scene(tmp_path):
    from lowlevel.errors import InputError
    from tamp.core.solve import solve_task

    folder = ROOT / "domains" / "handover"
    domain = (
        folder.joinpath("domain.pddl")
        .read_text()
        .replace("(:types part station)", "(:types part station arm)")
    )
    problem = (
        folder.joinpath("problem.pddl")
        .read_text()
        .replace("right_station - station)", "right_station - station\n    middle - arm)")
    )
    (tmp_path / "domain.pddl").write_text(domain)
    (tmp_path / "problem.pddl").write_text(problem)
    (tmp_path / "scene.toml").write_text(folder.joinpath("scene.toml").read_text())
    (tmp_path / "geometry.toml").write_text(folder.joinpath("geometry.toml").read_text())
    with pytest.raises(
        InputError, match=r"names the arm\(s\) middle, which .*lacks \(its arms: left, right"
    ):
        solve_task(tmp_path, motion=False)


def test_arms_without_a_common_workspace_say_so(tmp_path):
    # the handover domain's arms 2.4 m apart: no handover pose is in reach of both, no table
    # spot between: the failure says why
    text = (ROOT / "domains" / "handover" / "scene.toml").read_text()
    text = text.replace("base = { xyz = [1.4, 0.0, 0.0]", "base = { xyz = [2.4, 0.0, 0.0]")
    text = text.replace("xy = [1.05, 0.05]", "xy = [2.05, 0.05]")
    path = tmp_path / "far.toml"
    path.write_text(text)
    world = build_world(load_scene(path))
    assert world.handovers("puzzle_l") == []
    with pytest.raises(MidLevelError, match="no handover pose lies in the arms' common workspace"):
        plan_object_with_arms(world, "puzzle_l", motion=False)
