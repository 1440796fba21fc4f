"""Arms a user might bring, from example-robot-data (the Kinova with continuous joints and
COLLADA meshes, the xArm7, the UR10, the z1): they load, and the robot's kinematics agree with
pinocchio's model of the ORIGINAL URDF file (continuous joints as pinocchio makes them, with
configuration entries ``(cos θ, sin θ)``)."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from lowlevel.robot import Robot
from lowlevel.robot_geometry import collision_geoms
from lowlevel.robot_loading import example_robot_data_dir
from lowlevel.robots import load_robot
from lowlevel.transform import make_transform, rpy_to_matrix

ARMS = {
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "z1": ("z1_description/urdf/z1.urdf", "gripperStator"),
}
BASE = make_transform(rpy_to_matrix(0.2, -0.1, 0.5), [0.4, -0.2, 0.1])


def urdf_path(name):
    return example_robot_data_dir() / "robots" / ARMS[name][0]


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request):
    path, tcp = urdf_path(request.param), ARMS[request.param][1]
    robot = Robot.from_urdf(path, tcp, T_world_base=BASE)
    ref = pin.buildModelFromUrdf(str(path))
    return request.param, robot, ref


def reference_configuration(ref, robot, q):
    """pinocchio's configuration of the original model for arm configuration ``q``."""
    qr = np.array(pin.neutral(ref))
    for name, v in zip(robot.arm_joint_names, q, strict=True):
        jm = ref.joints[ref.getJointId(name)]
        if jm.nq == 2:  # continuous: (cos, sin)
            qr[jm.idx_q : jm.idx_q + 2] = (math.cos(v), math.sin(v))
        else:
            qr[jm.idx_q] = v
    return qr


def test_tcp_pose_and_jacobian_agree_with_pinocchio_on_the_original_urdf(arm):
    _, robot, ref = arm
    data = ref.createData()
    fid = ref.getFrameId(robot.tcp_frame, pin.FrameType.BODY)
    rng = np.random.default_rng(2024)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(50, robot.n_arm))
    T = robot.fk_batch(Q)
    J = robot.jacobian_batch(Q)
    _, T_tcp = robot.geom_and_tcp_poses(Q)
    for k, q in enumerate(Q):
        qr = reference_configuration(ref, robot, q)
        pin.framesForwardKinematics(ref, data, qr)
        T_ref = BASE @ data.oMf[fid].homogeneous
        np.testing.assert_allclose(T[k], T_ref, atol=1e-9)
        np.testing.assert_allclose(T_tcp[k], T_ref, atol=1e-9)
        J_ref = pin.computeFrameJacobian(ref, data, qr, fid, pin.LOCAL_WORLD_ALIGNED)
        iv = [ref.joints[ref.getJointId(n)].idx_v for n in robot.arm_joint_names]
        J_ref = J_ref[:, iv]
        np.testing.assert_allclose(J[k, :3], BASE[:3, :3] @ J_ref[:3], atol=1e-9)
        np.testing.assert_allclose(J[k, 3:], BASE[:3, :3] @ J_ref[3:], atol=1e-9)


def test_link_poses_agree_with_pinocchio_on_the_original_urdf(arm):
    _, robot, ref = arm
    data = ref.createData()
    rng = np.random.default_rng(7)
    for q in rng.uniform(robot.q_lower, robot.q_upper, size=(5, robot.n_arm)):
        pin.framesForwardKinematics(ref, data, reference_configuration(ref, robot, q))
        for link, T in robot.link_poses(q).items():
            T_ref = BASE @ data.oMf[ref.getFrameId(link, pin.FrameType.BODY)].homogeneous
            np.testing.assert_allclose(T, T_ref, atol=1e-9)


def test_limits_are_the_urdf_limits_with_continuous_joints_a_full_turn_each_way(arm):
    name, robot, _ = arm
    root = ET.parse(urdf_path(name)).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    continuous = [n for n in robot.arm_joint_names if joints[n].get("type") == "continuous"]
    assert robot.continuous_joint_names == tuple(continuous)
    for k, n in enumerate(robot.arm_joint_names):
        lim = joints[n].find("limit")
        if n in continuous:
            assert (robot.q_lower[k], robot.q_upper[k]) == (-2 * math.pi, 2 * math.pi)
        else:
            assert robot.q_lower[k] == float(lim.get("lower"))
            assert robot.q_upper[k] == float(lim.get("upper"))
        assert robot.velocity_limits[k] == float(lim.get("velocity"))
    assert robot.model.nq == robot.model.nv


def test_kinova_has_six_arm_joints_three_of_them_continuous():
    robot = Robot.from_urdf(urdf_path("kinova"), "j2s6s200_end_effector")
    assert robot.arm_joint_names == tuple(f"j2s6s200_joint_{i}" for i in range(1, 7))
    assert robot.continuous_joint_names == ("j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6")  # fmt: skip
    wraps = [n in robot.continuous_joint_names for n in robot.arm_joint_names]
    assert robot._arm_wraps.tolist() == wraps
    assert robot.within_limits(robot.q_home)


@pytest.mark.parametrize("name", ["kinova", "xarm7"])
def test_fixed_joints_inside_the_arm_chain(name):
    """The xArm7's world_joint and the Kinova's mounting block are fixed joints between the
    URDF root and the first arm joint; the chain skips them and FK (above) still agrees."""
    root = ET.parse(urdf_path(name)).getroot()
    parent_of = {j.find("child").get("link"): j for j in root.findall("joint")}
    first = Robot.from_urdf(urdf_path(name), ARMS[name][1]).arm_joint_names[0]
    j = next(j for j in root.findall("joint") if j.get("name") == first)
    up = parent_of.get(j.find("parent").get("link"))
    assert up is not None and up.get("type") == "fixed"


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_shipped_robots_build_the_same_models_as_from_the_file(name):
    """Preparing the URDF changes nothing for the shipped robots: the same pinocchio model and
    collision meshes as pinocchio's own loading of the file."""
    robot = load_robot(name)
    ref = pin.buildModelFromUrdf(str(robot.urdf_path))
    assert robot.model == ref
    geom = pin.buildGeomFromUrdf(
        ref,
        str(robot.urdf_path),
        pin.COLLISION,
        package_dirs=[str(example_robot_data_dir().parent)],
    )
    ref_geoms, _, _ = collision_geoms(ref, geom, None, None, None)
    assert len(robot.collision_geoms) == len(ref_geoms) > 0
    for g, r in zip(robot.collision_geoms, ref_geoms, strict=True):
        assert (g.link, g.joint_id, g.kind, g.params) == (r.link, r.joint_id, r.kind, r.params)
        np.testing.assert_array_equal(g.M_joint_geom, r.M_joint_geom)
        if g.kind == "mesh":
            np.testing.assert_array_equal(g.vertices, r.vertices)
    assert robot.continuous_joint_names == ()
