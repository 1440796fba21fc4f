import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from lowlevel.errors import InputError
from lowlevel.kinematics import SMALL_BATCH_MAX
from lowlevel.robot import Robot
from lowlevel.robot_loading import example_robot_data_dir
from lowlevel.robots import load_robot
from lowlevel.tool import Tool, ToolPart
from lowlevel.transform import make_transform, rpy_to_matrix


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def box_gripper(width=0.08):
    """A parametric box gripper: palm plus two fingers, TCP between the fingertips."""
    palm = trimesh.creation.box([0.04, 0.12, 0.05])
    finger = trimesh.creation.box([0.02, 0.01, 0.06])
    parts = [
        ToolPart("palm", palm.vertices, palm.faces, make_transform(None, [0, 0, 0.025])),
        ToolPart(
            "finger_l",
            finger.vertices,
            finger.faces,
            make_transform(None, [0, width / 2 + 0.005, 0.08]),
        ),
        ToolPart(
            "finger_r",
            finger.vertices,
            finger.faces,
            make_transform(None, [0, -width / 2 - 0.005, 0.08]),
        ),
    ]
    return Tool(tuple(parts), make_transform(None, [0, 0, 0.1]), flange_frame="tool0")


def urdf_limits(path, names):
    root = ET.parse(path).getroot()
    lim = {j.get("name"): j.find("limit") for j in root.iter("joint")}
    lo = np.array([float(lim[n].get("lower")) for n in names])
    hi = np.array([float(lim[n].get("upper")) for n in names])
    vel = np.array([float(lim[n].get("velocity")) for n in names])
    return lo, hi, vel


def pin_tcp(robot, q, width=0.0):
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.full_configuration(q, width))
    pin.updateFramePlacements(robot.model, data)
    return robot.T_world_base @ data.oMf[robot.model.getFrameId(robot.tcp_frame)].homogeneous


def test_panda_loads_with_urdf_limits(panda):
    assert panda.n_arm == 7
    assert panda.arm_joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.jaw_joint_names == ("panda_finger_joint1", "panda_finger_joint2")
    assert panda.tcp_frame == "panda_hand_tcp"
    lo, hi, vel = urdf_limits(panda.urdf_path, panda.arm_joint_names)
    np.testing.assert_allclose(panda.q_lower, lo)
    np.testing.assert_allclose(panda.q_upper, hi)
    np.testing.assert_allclose(panda.velocity_limits, vel)
    assert panda.within_limits(panda.q_home)
    assert panda.width_limits == pytest.approx((0.0, 0.08))
    assert example_robot_data_dir() in panda.urdf_path.parents


def test_panda_tcp_is_hand_offset(panda):
    data = panda.model.createData()
    q = panda.q_home
    pin.forwardKinematics(panda.model, data, panda.full_configuration(q))
    pin.updateFramePlacements(panda.model, data)
    hand = data.oMf[panda.model.getFrameId("panda_hand")].homogeneous
    np.testing.assert_allclose(panda.fk(q), hand @ make_transform(None, [0, 0, 0.1034]), atol=1e-12)


def test_numpy_fk_and_jacobian_match_pinocchio(panda):
    rng = np.random.default_rng(3)
    Q = rng.uniform(panda.q_lower, panda.q_upper, size=(40, 7))
    T = panda.fk_batch(Q)
    J = panda.jacobian_batch(Q)
    data = panda.model.createData()
    fid = panda.model.getFrameId(panda.tcp_frame)
    for q, Ti, Ji in zip(Q, T, J, strict=True):
        qf = panda.full_configuration(q, 0.03)
        np.testing.assert_allclose(Ti, pin_tcp(panda, q, 0.03), atol=1e-9)
        Jp = pin.computeFrameJacobian(panda.model, data, qf, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(Ji, Jp[:, :7], atol=1e-9)
    np.testing.assert_allclose(panda.fk(Q[0]), T[0], atol=1e-12)


def test_base_pose_moves_everything():
    T_base = make_transform(rpy_to_matrix(0.1, -0.2, 0.7), [0.3, -0.1, 0.75])
    moved = load_robot("panda", T_world_base=T_base)
    plain = load_robot("panda")
    q = moved.q_home + 0.1
    np.testing.assert_allclose(moved.fk(q), T_base @ plain.fk(q), atol=1e-12)
    Jm, Jp = moved.jacobian_batch(q[None])[0], plain.jacobian_batch(q[None])[0]
    R = T_base[:3, :3]
    np.testing.assert_allclose(Jm[:3], R @ Jp[:3], atol=1e-12)
    np.testing.assert_allclose(Jm[3:], R @ Jp[3:], atol=1e-12)
    with pytest.raises(InputError):
        moved.T_world_base = np.diag([1.0, 1.0, -1.0, 1.0])


def test_geometry_poses_match_pinocchio_geometry_model(panda):
    gm = pin.buildGeomFromUrdf(
        panda.model,
        str(panda.urdf_path),
        pin.COLLISION,
        package_dirs=[str(example_robot_data_dir().parent)],
    )
    gd = pin.GeometryData(gm)
    data = panda.model.createData()
    rng = np.random.default_rng(5)
    n = SMALL_BATCH_MAX + 1
    Q = rng.uniform(panda.q_lower, panda.q_upper, size=(n, 7))
    widths = rng.uniform(0.0, 0.08, size=n)
    G_numpy, T_numpy = panda.geom_and_tcp_poses(Q, widths)  # above the cut-off: numpy
    tcp = panda.model.getFrameId(panda.tcp_frame)
    for i, (q, w) in enumerate(zip(Q, widths, strict=True)):
        G_pin, T_pin = panda.geom_and_tcp_poses(q[None], w)  # one state: pinocchio
        pin.updateGeometryPlacements(panda.model, data, gm, gd, panda.full_configuration(q, w))
        pin.updateFramePlacements(panda.model, data)
        for k in range(len(gm.geometryObjects)):
            np.testing.assert_allclose(G_numpy[i, k], gd.oMg[k].homogeneous, atol=1e-12)
            np.testing.assert_allclose(G_pin[0, k], gd.oMg[k].homogeneous, atol=1e-12)
        np.testing.assert_allclose(T_numpy[i], data.oMf[tcp].homogeneous, atol=1e-12)
        np.testing.assert_allclose(T_pin[0], data.oMf[tcp].homogeneous, atol=1e-12)


def test_jaw_width_separates_fingers(panda):
    for width in (0.0, 0.03, 0.08):
        poses = panda.link_poses(panda.q_home, width)
        T_hand_l = np.linalg.inv(poses["panda_hand"]) @ poses["panda_leftfinger"]
        T_hand_r = np.linalg.inv(poses["panda_hand"]) @ poses["panda_rightfinger"]
        assert T_hand_l[1, 3] - T_hand_r[1, 3] == pytest.approx(width, abs=1e-12)
    # widths beyond the jaw travel are clipped
    poses = panda.link_poses(panda.q_home, 0.5)
    d = np.linalg.inv(poses["panda_hand"]) @ poses["panda_leftfinger"]
    assert d[1, 3] == pytest.approx(0.04)


def test_within_limits_and_clip(panda):
    q = panda.q_home.copy()
    assert panda.within_limits(q)
    q[3] = 0.5  # joint 4 upper limit is -0.0698
    assert not panda.within_limits(q)
    assert panda.within_limits(panda.clip(q))
    Q = np.stack([panda.q_home, q])
    np.testing.assert_array_equal(panda.within_limits(Q), [True, False])


def test_ur5_loads_and_fk_matches_pinocchio():
    ur5 = load_robot("ur5")
    assert ur5.n_arm == 6 and ur5.tcp_frame == "tool0"
    assert ur5.jaw_joint_names == ()
    np.testing.assert_allclose(ur5.q_upper, np.pi, atol=1e-9)
    rng = np.random.default_rng(7)
    Q = rng.uniform(ur5.q_lower, ur5.q_upper, size=(20, 6))
    T = ur5.fk_batch(Q)
    for q, Ti in zip(Q, T, strict=True):
        np.testing.assert_allclose(Ti, pin_tcp(ur5, q), atol=1e-9)


def test_ur5_with_tool_adds_tcp_and_parts():
    tool = box_gripper()
    ur5 = load_robot("ur5", tool=tool)
    plain = load_robot("ur5")
    assert ur5.tcp_frame == "tool_tcp"
    q = ur5.q_home + 0.2
    np.testing.assert_allclose(ur5.fk(q), plain.fk(q) @ tool.T_flange_tcp, atol=1e-12)
    assert {"palm", "finger_l", "finger_r"} <= set(ur5.link_names)
    assert set(ur5.touch_links) == {"palm", "finger_l", "finger_r"}
    poses = ur5.link_poses(q)
    np.testing.assert_allclose(
        poses["finger_l"], plain.fk(q) @ tool.parts[1].T_flange_part, atol=1e-12
    )


def test_from_urdf_generic_and_errors(tmp_path):
    d = example_robot_data_dir() / "robots" / "panda_description"
    robot = Robot.from_urdf(d / "urdf" / "panda.urdf", "panda_link8")
    assert robot.arm_joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    with pytest.raises(InputError, match="URDF file not found"):
        Robot.from_urdf(tmp_path / "missing.urdf", "tcp")
    with pytest.raises(InputError, match="TCP frame 'nope' not found") as info:
        Robot.from_urdf(d / "urdf" / "panda.urdf", "nope")
    assert "\n" not in str(info.value)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(InputError, match="cannot parse URDF"):
        Robot.from_urdf(bad, "a")
    with pytest.raises(InputError, match="unknown robot"):
        load_robot("kuka")
    with pytest.raises(InputError):
        load_robot("panda").fk(np.zeros(6))
