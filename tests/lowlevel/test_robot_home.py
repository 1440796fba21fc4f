"""Checking and finding a home configuration: the verdicts checked against the collision
checker and the forward kinematics, the search's rule against a brute-force pass over the same
samples."""

from __future__ import annotations

import numpy as np
import pytest

from lowlevel.collision import CollisionScene
from lowlevel.collision_matrix import compute_collision_matrix, sample_configurations
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_home import (
    READY_DISTANCES,
    READY_HEIGHT,
    READY_SEEDS,
    arm_length,
    check_home,
    find_home,
)
from lowlevel.robot_loading import example_robot_data_dir
from lowlevel.robots import load_robot

UR5_URDF = example_robot_data_dir() / "robots/ur_description/urdf/ur5_joint_limited_robot.urdf"


def _table() -> CollisionScene:
    scene = CollisionScene()
    scene.add_halfspace("table")
    return scene


@pytest.fixture(scope="module")
def ur5() -> Robot:
    """The UR5 without an SRDF, its derived matrix applied."""
    robot = Robot.from_urdf(UR5_URDF, "tool0", name="ur5")
    return robot.with_disabled_pairs(compute_collision_matrix(robot, samples=2000).disabled_pairs)


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


def test_a_collision_free_home_passes(panda):
    table = _table()
    assert RobotCollisionChecker(panda, table).is_valid(panda.q_home, panda.width_limits[1])
    check_home(panda, panda.q_home, table)  # no error


def test_a_home_in_self_collision_names_the_pair(panda):
    checker = RobotCollisionChecker(panda, CollisionScene())
    Q = sample_configurations(panda, 300, np.random.default_rng(0))
    bad = int(np.flatnonzero(~checker.is_valid_batch(Q, panda.width_limits[1]))[0])
    pairs = checker.check(Q[bad], panda.width_limits[1]).pairs
    with pytest.raises(InputError) as err:
        check_home(panda, Q[bad])
    message = str(err.value)
    assert "panda.urdf" in message and "in collision" in message
    for a, b in pairs:
        assert f"{a} with {b}" in message


def test_a_home_through_the_table_names_the_table(ur5):
    # the UR5 stretched out at zeros lies on its table: its wrist reaches below z = 0
    q = np.zeros(ur5.n_arm)
    assert not RobotCollisionChecker(ur5, _table()).is_valid(q)
    with pytest.raises(InputError, match=r"ur5_joint_limited_robot\.urdf.* with table"):
        check_home(ur5, q, _table())
    check_home(ur5, q)  # without the table it is free


def test_a_home_outside_the_limits_names_the_joint(ur5):
    q = np.zeros(ur5.n_arm)
    q[2] = ur5.q_upper[2] + 0.5
    with pytest.raises(InputError, match="elbow_joint"):
        check_home(ur5, q)
    with pytest.raises(InputError, match="shape"):
        check_home(ur5, np.zeros(3))


def test_find_home_prefers_the_neutral_configuration(ur5):
    # no table and no height condition: zeros are free
    choice = find_home(ur5, min_tcp_height=None, ready=False)
    np.testing.assert_array_equal(choice.q, ur5.clip(np.zeros(ur5.n_arm)))
    assert choice.how == "neutral" and choice.tried == 1
    # at zeros the UR5's flange hangs just below its base's height: not a home above the table
    assert ur5.fk(choice.q)[2, 3] < 0.0
    assert find_home(ur5, samples=200, ready=False).how == "sampled"


def test_find_home_samples_when_the_neutral_one_fails(ur5):
    table = _table()
    choice = find_home(ur5, table, seed=4, samples=500, ready=False)
    assert choice.how == "sampled" and choice.tried == 501 and choice.seed == 4
    checker = RobotCollisionChecker(ur5, table)
    assert checker.is_valid(choice.q, ur5.width_limits[1])
    assert ur5.fk(choice.q)[2, 3] > 0.0 and ur5.within_limits(choice.q)
    # brute force over the same samples: no valid one lies nearer the middle of the limits
    Q = sample_configurations(ur5, 500, np.random.default_rng(4))
    mid, span = (ur5.q_lower + ur5.q_upper) / 2, ur5.q_upper - ur5.q_lower
    best = None
    for q in Q:
        if checker.check(q, ur5.width_limits[1]).in_collision or ur5.fk(q)[2, 3] <= 0.0:
            continue
        cost = float((((q - mid) / span) ** 2).sum())
        if best is None or cost < best[0]:
            best = (cost, q)
    assert best is not None
    np.testing.assert_array_equal(choice.q, best[1])
    # the same seed, the same home
    np.testing.assert_array_equal(
        find_home(ur5, table, seed=4, samples=500, ready=False).q, choice.q
    )


def test_find_home_says_how_many_it_tried(ur5):
    cage = _table()
    cage.add_box("cage", [3.0, 3.0, 3.0])  # every moving link inside a box
    with pytest.raises(InputError, match=r"ur5_joint_limited_robot\.urdf.*41 configurations"):
        find_home(ur5, cage, samples=40, ready=False)
    tried = len(READY_DISTANCES) * READY_SEEDS + 41
    with pytest.raises(InputError, match=rf"{tried} configurations tried \(5 ready poses"):
        find_home(ur5, cage, samples=40)


def test_find_home_first_looks_for_a_ready_pose_elbow_up(ur5):
    table = _table()
    choice = find_home(ur5, table, seed=0)
    assert choice.how.startswith("ready pose")
    distance = float(choice.how.split("down ")[1].split(" m")[0])
    height = float(choice.how.split("base, ")[1].split(" m")[0])
    length = arm_length(ur5)
    assert any(abs(distance - f * length) < 1e-3 for f in READY_DISTANCES)
    assert abs(height - READY_HEIGHT * length) < 1e-3
    T = ur5.fk(choice.q)
    # the TCP points straight down, in front of the base, at those distances
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-3)
    base = ur5.T_world_base
    expected = [base[0, 3] + distance, base[1, 3], height]  # the base faces +x (identity)
    np.testing.assert_allclose(T[:3, 3], expected, atol=2e-3)
    assert RobotCollisionChecker(ur5, table).is_valid(choice.q, ur5.width_limits[1])
    # elbow up: the elbow joint's frame stands above the shoulder's
    frames = ur5.link_poses(choice.q)
    assert frames["forearm_link"][2, 3] > frames["upper_arm_link"][2, 3]
    # the same seed, the same home
    np.testing.assert_array_equal(find_home(ur5, table, seed=0).q, choice.q)
    with pytest.raises(InputError, match="positive integer"):
        find_home(ur5, samples=0)


def test_arm_length_sums_the_segments_between_the_joints(ur5):
    # independent: pinocchio's joint placements at the neutral configuration, then the TCP
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(ur5.urdf_path))
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    points = [data.oMi[j].translation for j in range(1, model.njoints)]
    fid = model.getFrameId("tool0")
    pin.updateFramePlacements(model, data)
    points.append(data.oMf[fid].translation)
    expected = sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False))
    assert arm_length(ur5) == pytest.approx(expected, abs=1e-9)
