"""Handover poses between two Pandas facing each other: every returned pair checked
independently (IK, collisions of both arms by fcl on their geometry poses, the hands'
distance), and determinism."""

import fcl
import numpy as np
import pytest

from lowlevel.collision import CollisionScene, fcl_transform, mesh_geometry
from lowlevel.robot_collision import fcl_geometry
from lowlevel.robot_obstacles import add_robot_bodies
from lowlevel.robots import load_robot
from lowlevel.transform import make_transform
from midlevel.grasps import plan_grasps
from midlevel.gripper import get_gripper
from midlevel.handover import HANDOVER_MARGIN, handover_nodes, sample_handover_poses
from midlevel.objects import load_object
from midlevel.placements import plan_placements
from midlevel.regrasp import RegraspSolver, RegraspSpot

BASE_DISTANCE = 0.95
SPOTS = (RegraspSpot((0.475, -0.3), 0.0), RegraspSpot((0.475, 0.3), 0.5))


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def two_arms(spots=SPOTS):
    """Two Pandas facing each other BASE_DISTANCE apart along x, each a solver whose static
    world is the table and the other arm at home; the object, grasps, placements."""
    obj = load_object("puzzle_l")
    gripper = get_gripper("panda")
    left = load_robot("panda", T_world_base=make_transform(_rz(0.0), [0.0, 0.0, 0.0]))
    right = load_robot("panda", T_world_base=make_transform(_rz(np.pi), [BASE_DISTANCE, 0.0, 0.0]))
    grasps = plan_grasps(obj, gripper)
    placements = plan_placements(obj, grasps, gripper)
    solvers = {}
    for name, robot, other, other_name in (
        ("left", left, right, "right"),
        ("right", right, left, "left"),
    ):
        scene = CollisionScene()
        scene.add_halfspace("table")
        add_robot_bodies(scene, other, other.q_home, other.width_limits[1], other_name)
        solvers[name] = RegraspSolver(obj, gripper, robot, grasps, placements, scene, spots)
    return obj, gripper, grasps, solvers


@pytest.fixture(scope="module")
def arms():
    return two_arms()


@pytest.fixture(scope="module")
def nodes(arms):
    _, _, _, s = arms
    return handover_nodes(s["left"], s["right"], 3, seed=7, arms=("left", "right"))


_GEOMETRIES: dict[int, list] = {}


def _geometries(key, make):
    if key not in _GEOMETRIES:
        _GEOMETRIES[key] = make()
    return _GEOMETRIES[key]


def _robot_objects(robot, q, width):
    geoms = _geometries(id(robot), lambda: [fcl_geometry(g) for g in robot.collision_geoms])
    poses = robot.geom_poses(np.asarray(q)[None], float(width))[0]
    return [
        (g, fcl.CollisionObject(geo, fcl_transform(T)))
        for g, geo, T in zip(robot.collision_geoms, geoms, poses, strict=True)
    ]


def _collide(a, b) -> bool:
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def _arms_clear(ra, qa, wa, rb, qb, wb) -> bool:
    oa, ob = _robot_objects(ra, qa, wa), _robot_objects(rb, qb, wb)
    return not any(_collide(x, y) for _, x in oa for _, y in ob)


def _table_clear(robot, q, width) -> bool:
    table = CollisionScene()
    table.add_halfspace("table")
    body = table.body("table").obj
    return not any(_collide(o, body) for g, o in _robot_objects(robot, q, width) if g.joint_id)


def _hand_distance(gripper, T_tcp_a, wa, T_tcp_b, wb) -> float:
    geoms = _geometries(
        id(gripper), lambda: [mesh_geometry(p.vertices, p.faces) for p in gripper.parts]
    )

    def objs(T, w):
        return [
            fcl.CollisionObject(geo, fcl_transform(T @ P))
            for geo, P in zip(geoms, gripper.part_poses(w), strict=True)
        ]

    return min(
        float(fcl.distance(x, y, fcl.DistanceRequest(), fcl.DistanceResult()))
        for x in objs(T_tcp_a, wa)
        for y in objs(T_tcp_b, wb)
    )


def _approach(widths, robot):
    return np.minimum(widths + 0.02, robot.width_limits[1])


def test_sampled_poses_lie_in_the_stated_box(arms):
    obj, _, _, s = arms
    P = sample_handover_poses(s["left"], s["right"], 50, seed=3)
    assert P.shape == (50, 4, 4)
    com = P[:, :3, :3] @ obj.center_of_mass + P[:, :3, 3]
    assert np.all(np.abs(com[:, 0] - BASE_DISTANCE / 2) <= 0.10 + 1e-12)
    assert np.all(np.abs(com[:, 1]) <= 0.15 + 1e-12)
    assert np.all((com[:, 2] >= 0.25) & (com[:, 2] <= 0.45))
    for T in P:
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        assert (obj.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min() > 0.0


@pytest.mark.slow
def test_every_pair_is_valid_independently(arms, nodes):
    _, gripper, grasps, s = arms
    left, right = s["left"].robot, s["right"].robot
    assert nodes, "no handover pose kept"
    for node in nodes:
        assert len(node) > 0
        assert node.arms == ("left", "right")
        T = node.T_world_object
        for k, (ga, gb) in enumerate(node.pairs):
            wa, wb = float(grasps.widths[ga]), float(grasps.widths[gb])
            qa, qb = node.q_grasp_a[k], node.q_grasp_b[k]
            pa, pb = node.q_pregrasp_a[k], node.q_pregrasp_b[k]
            for robot, q, g in ((left, qa, ga), (right, qb, gb)):
                assert robot.within_limits(q)
                T_expected = T @ grasps.T_object_tcp[g]
                T_fk = robot.fk(q)
                assert np.linalg.norm(T_fk[:3, 3] - T_expected[:3, 3]) < 2e-4
                R_err = T_fk[:3, :3].T @ T_expected[:3, :3]
                assert np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1)) < 2e-3
            # the arms against each other: both at the grasp, and each pre-grasp (open)
            # against the other at its grasp
            assert _arms_clear(left, qa, wa, right, qb, wb)
            assert _arms_clear(left, pa, _approach(wa, left), right, qb, wb)
            assert _arms_clear(right, pb, _approach(wb, right), left, qa, wa)
            for robot, q, w in ((left, qa, wa), (right, qb, wb), (left, pa, wa), (right, pb, wb)):
                assert _table_clear(robot, q, w)
            d = _hand_distance(gripper, left.fk(qa), wa, right.fk(qb), wb)
            assert d >= HANDOVER_MARGIN - 2e-4


@pytest.mark.slow
def test_pairs_use_grasps_usable_by_each_arm_alone(nodes):
    for node in nodes:
        assert np.all(np.isin(node.pairs[:, 0], node.node_a.grasp_ids))
        assert np.all(np.isin(node.pairs[:, 1], node.node_b.grasp_ids))
        assert len(np.unique(node.pairs, axis=0)) == len(node.pairs)


@pytest.mark.slow
def test_same_seed_same_poses_and_pairs(arms, nodes):
    _, _, _, s = arms
    again = handover_nodes(s["left"], s["right"], 3, seed=7, arms=("left", "right"))
    assert [n.name for n in again] == [n.name for n in nodes]
    for a, b in zip(again, nodes, strict=True):
        np.testing.assert_array_equal(a.T_world_object, b.T_world_object)
        np.testing.assert_array_equal(a.pairs, b.pairs)
        np.testing.assert_array_equal(a.q_grasp_a, b.q_grasp_a)
    P1 = sample_handover_poses(s["left"], s["right"], 3, seed=7)
    P2 = sample_handover_poses(s["left"], s["right"], 3, seed=8)
    assert not np.allclose(P1, P2)
