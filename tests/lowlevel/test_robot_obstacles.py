"""A robot frozen at a configuration as obstacles of another arm."""

import fcl
import numpy as np
import pytest

from lowlevel.collision import CollisionScene, fcl_transform, mesh_geometry
from lowlevel.errors import InputError
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_obstacles import add_robot_bodies, robot_body_names
from lowlevel.robots import load_robot
from lowlevel.transform import make_transform, rotation_about_axis


@pytest.fixture(scope="module")
def arms():
    """Two Pandas 0.9 m apart, facing each other."""
    left = load_robot("panda", T_world_base=make_transform(None, [0.0, 0.0, 0.0]))
    right = load_robot(
        "panda",
        T_world_base=make_transform(rotation_about_axis([0, 0, 1], np.pi), [0.9, 0.0, 0.0]),
    )
    return left, right


def _direct_collision(a, qa, b, qb) -> bool:
    """Independent: every pair of the two arms' moving geometries (hulls, the fingers' boxes)
    through fcl directly."""
    Pa = a.geom_poses(qa[None], 0.08)[0]
    Pb = b.geom_poses(qb[None], 0.08)[0]

    def objects(robot, P):
        out = []
        for g, T in zip(robot.collision_geoms, P, strict=True):
            if g.joint_id == 0:
                continue
            if g.kind == "mesh":
                geometry = mesh_geometry(g.vertices, g.faces)
            else:
                assert g.kind == "box", g.kind  # the Panda's fingers
                geometry = fcl.Box(*(2.0 * np.asarray(g.params)))
            out.append(fcl.CollisionObject(geometry, fcl_transform(T)))
        return out

    req = fcl.CollisionRequest()
    return any(
        fcl.collide(x, y, req, fcl.CollisionResult()) > 0
        for x in objects(a, Pa)
        for y in objects(b, Pb)
    )


def test_the_other_arm_is_an_obstacle_named_by_its_links(arms):
    left, right = arms
    scene = CollisionScene()
    names = add_robot_bodies(scene, right, right.q_home, 0.08, "right")
    assert names and all(n.startswith("right/") for n in names)
    assert set(names) <= set(robot_body_names(right, "right"))
    checker = RobotCollisionChecker(left, scene)
    rng = np.random.default_rng(2)
    Q = rng.uniform(left.q_lower, left.q_upper, (300, left.n_arm))
    agree = hits = 0
    for q in Q:
        report = checker.check(q, 0.08)
        arm_pairs = [p for p in report.pairs if any(s.startswith("right/") for s in p)]
        direct = _direct_collision(left, q, right, right.q_home)
        hits += direct
        agree += bool(arm_pairs) == direct
    assert hits > 0 and agree == len(Q)


def test_the_arm_moves_by_adding_it_again(arms):
    left, right = arms
    scene = CollisionScene()
    add_robot_bodies(scene, right, right.q_home, 0.08, "right")
    n = len(scene)
    q = right.q_home.copy()
    q[0] += 0.5
    add_robot_bodies(scene, right, q, 0.08, "right")
    assert len(scene) == n  # replaced, not duplicated
    with pytest.raises(InputError, match="prefix"):
        add_robot_bodies(scene, right, q, 0.08, "a/b")
