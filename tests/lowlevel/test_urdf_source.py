"""URDF preparation (lowlevel.urdf_source) on small URDFs written here: continuous joints,
package / file / relative mesh paths, primitives and scaled meshes, limit overrides, mimic
joints, visual meshes, and the errors a user's own robot file can meet."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_loading import DEFAULT_ACCELERATION
from lowlevel.urdf_source import (
    JointLimits,
    example_robot_data_dir,
    package_resolver,
    prepare_urdf,
    visual_meshes,
)

LIMIT = '<limit lower="-1.5" upper="1.5" velocity="2.0" effort="10"/>'


def joint(name, parent, child, jtype="revolute", xyz="0 0 0.1", axis="0 0 1", extra=LIMIT):
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0.1 -0.2 0.3"/><axis xyz="{axis}"/>{extra}</joint>'
    )


def link(name, collision="", visual=""):
    return f'<link name="{name}">{collision}{visual}</link>'


def mesh_el(kind, filename, scale=None, xyz="0 0 0"):
    s = f' scale="{scale}"' if scale else ""
    return (
        f'<{kind}><origin xyz="{xyz}"/><geometry><mesh filename="{filename}"{s}/></geometry>'
        f"</{kind}>"
    )


def write_urdf(tmp_path, body, name="arm.urdf"):
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?><robot name="arm">{body}</robot>')
    return p


def stl(path, extents=(0.02, 0.04, 0.06)):
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents).export(path)
    return path


def simple_arm(tmp_path, j2="continuous", j2_extra=LIMIT, mesh="meshes/box.stl"):
    stl(tmp_path / "meshes" / "box.stl")
    body = (
        link("base", mesh_el("collision", mesh))
        + link("l1", mesh_el("collision", mesh))
        + link("l2", mesh_el("collision", mesh))
        + link("tcp")
        + joint("j1", "base", "l1")
        + joint("j2", "l1", "l2", jtype=j2, axis="0 1 0", extra=j2_extra)
        + joint("j_tcp", "l2", "tcp", jtype="fixed", extra="")
    )
    return write_urdf(tmp_path, body)


# --- continuous joints ------------------------------------------------------------------------
def test_continuous_joint_becomes_revolute_with_full_turn_limits(tmp_path):
    urdf = simple_arm(tmp_path, j2_extra='<limit velocity="3.5" effort="7"/>')
    prep = prepare_urdf(urdf)
    assert prep.continuous_joints == ("j2",)
    j2 = next(j for j in ET.fromstring(prep.xml).iter("joint") if j.get("name") == "j2")
    assert j2.get("type") == "revolute"
    lim = j2.find("limit")
    assert float(lim.get("lower")) == -2 * math.pi and float(lim.get("upper")) == 2 * math.pi
    assert float(lim.get("velocity")) == 3.5 and float(lim.get("effort")) == 7.0
    robot = Robot.from_urdf(urdf, "tcp")
    assert robot.continuous_joint_names == ("j2",)
    assert robot.model.nq == robot.model.nv == 2
    np.testing.assert_array_equal(robot.q_lower, [-1.5, -2 * math.pi])
    np.testing.assert_array_equal(robot.q_upper, [1.5, 2 * math.pi])
    np.testing.assert_array_equal(robot.velocity_limits, [2.0, 3.5])
    assert robot._arm_wraps.tolist() == [False, True]  # a full turn wraps in IK
    # FK against pinocchio's model of the original file (continuous: cos, sin)
    ref = pin.buildModelFromUrdf(str(urdf))
    data = ref.createData()
    rng = np.random.default_rng(3)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(20, 2))
    T = robot.fk_batch(Q)
    for q, T_q in zip(Q, T, strict=True):
        pin.framesForwardKinematics(ref, data, np.array([q[0], math.cos(q[1]), math.sin(q[1])]))
        np.testing.assert_allclose(
            T_q, data.oMf[ref.getFrameId("tcp", pin.FrameType.BODY)].homogeneous, atol=1e-12
        )


# --- mesh paths -------------------------------------------------------------------------------
def test_package_file_and_relative_mesh_paths(tmp_path):
    pkg_root = tmp_path / "pkgs"
    stl(pkg_root / "mypkg" / "meshes" / "a.stl")
    abs_mesh = stl(tmp_path / "elsewhere" / "b.stl")
    stl(tmp_path / "urdf" / "rel" / "c.stl")
    body = (
        link("base", mesh_el("collision", "package://mypkg/meshes/a.stl"))
        + link("l1", mesh_el("collision", abs_mesh.as_uri()))
        + link("l2", mesh_el("collision", "rel/c.stl"))
        + joint("j1", "base", "l1")
        + joint("j2", "l1", "l2")
    )
    (tmp_path / "urdf").mkdir(exist_ok=True)
    urdf = write_urdf(tmp_path / "urdf", body)
    prep = prepare_urdf(urdf, package_dirs=[pkg_root])
    files = [m.get("filename") for m in ET.fromstring(prep.xml).iter("mesh")]
    assert files == [
        str((pkg_root / "mypkg" / "meshes" / "a.stl").resolve()),
        str(abs_mesh.resolve()),
        str((tmp_path / "urdf" / "rel" / "c.stl").resolve()),
    ]
    # a caller's resolver replaces the default one
    seen = []

    def resolve(name):
        seen.append(name)
        return pkg_root / name

    prep2 = prepare_urdf(urdf, resolve_package=resolve)
    assert seen == ["mypkg"] and prep2.xml == prep.xml
    robot = Robot.from_urdf(urdf, "l2", package_dirs=[pkg_root])
    assert robot.link_names == ("base", "l1", "l2")


def test_example_robot_data_package_resolves_to_its_share_folder():
    assert package_resolver()("example-robot-data") == example_robot_data_dir()


def test_primitives_and_scaled_mesh_keep_working(tmp_path):
    mesh = stl(tmp_path / "m.stl", extents=(0.1, 0.2, 0.3))
    body = (
        link(
            "base",
            '<collision><origin xyz="0.1 0.2 0.3"/><geometry><box size="0.2 0.4 0.6"/>'
            "</geometry></collision>",
        )
        + link(
            "l1",
            '<collision><geometry><cylinder radius="0.05" length="0.3"/></geometry></collision>'
            '<collision><geometry><sphere radius="0.07"/></geometry></collision>',
        )
        + link("l2", mesh_el("collision", "m.stl", scale="2 1 0.5", xyz="0 0 0.05"))
        + joint("j1", "base", "l1")
        + joint("j2", "l1", "l2")
    )
    robot = Robot.from_urdf(write_urdf(tmp_path, body), "l2")
    g = {(x.link, x.kind): x for x in robot.collision_geoms}
    np.testing.assert_allclose(g["base", "box"].params, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(g["base", "box"].M_joint_geom[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(g["l1", "cylinder"].params, [0.05, 0.15])
    np.testing.assert_allclose(g["l1", "sphere"].params, [0.07])
    verts = g["l2", "mesh"].vertices
    src = trimesh.load(mesh, force="mesh")
    np.testing.assert_allclose(verts.min(0), src.bounds[0] * [2, 1, 0.5], atol=1e-9)
    np.testing.assert_allclose(verts.max(0), src.bounds[1] * [2, 1, 0.5], atol=1e-9)


# --- errors -----------------------------------------------------------------------------------
def test_missing_collision_mesh_names_file_link_and_where_it_looked(tmp_path):
    urdf = simple_arm(tmp_path, mesh="meshes/nope.stl")
    with pytest.raises(InputError) as info:
        Robot.from_urdf(urdf, "tcp")
    msg = str(info.value)
    assert str(urdf) in msg and "'base'" in msg and "'meshes/nope.stl'" in msg
    assert str((tmp_path / "meshes" / "nope.stl").resolve()) in msg


def test_unknown_package_names_what_was_searched(tmp_path):
    urdf = simple_arm(tmp_path, mesh="package://nopkg/box.stl")
    with pytest.raises(InputError) as info:
        prepare_urdf(urdf, package_dirs=[tmp_path / "a", tmp_path / "b"])
    msg = str(info.value)
    assert str(urdf) in msg and "'nopkg'" in msg and "package://nopkg/box.stl" in msg
    assert str(tmp_path / "a" / "nopkg") in msg and str(tmp_path / "b" / "nopkg") in msg


def test_missing_position_limits_can_be_overridden(tmp_path):
    urdf = simple_arm(tmp_path, j2="revolute", j2_extra='<limit velocity="1" effort="1"/>')
    with pytest.raises(InputError) as info:
        prepare_urdf(urdf)
    msg = str(info.value)
    assert str(urdf) in msg and "'j2'" in msg and "position limits" in msg
    assert "overridden" in msg
    robot = Robot.from_urdf(urdf, "tcp", joint_limits={"j2": JointLimits(lower=-0.5, upper=0.75)})
    np.testing.assert_array_equal(robot.q_lower, [-1.5, -0.5])
    np.testing.assert_array_equal(robot.q_upper, [1.5, 0.75])


@pytest.mark.parametrize("limit", ['<limit lower="-1" upper="1" effort="1"/>',
                                   '<limit lower="-1" upper="1" velocity="0" effort="1"/>'])  # fmt: skip
def test_missing_or_zero_velocity_limit_can_be_overridden(tmp_path, limit):
    urdf = simple_arm(tmp_path, j2="revolute", j2_extra=limit)
    with pytest.raises(InputError) as info:
        Robot.from_urdf(urdf, "tcp")
    msg = str(info.value)
    assert str(urdf) in msg and "'j2'" in msg and "velocity" in msg and "overridden" in msg
    robot = Robot.from_urdf(urdf, "tcp", joint_limits={"j2": JointLimits(velocity=0.8)})
    np.testing.assert_array_equal(robot.velocity_limits, [2.0, 0.8])


def test_unparsable_xml_and_unknown_override(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(InputError, match="not valid XML") as info:
        prepare_urdf(bad)
    assert str(bad) in str(info.value)
    urdf = simple_arm(tmp_path)
    with pytest.raises(InputError, match="unknown joints \\['nope'\\]") as info:
        Robot.from_urdf(urdf, "tcp", joint_limits={"nope": JointLimits(velocity=1.0)})
    assert str(urdf) in str(info.value)
    with pytest.raises(InputError, match="'j_tcp' is fixed"):
        prepare_urdf(urdf, joint_limits={"j_tcp": JointLimits(velocity=1.0)})
    with pytest.raises(InputError, match="positive"):
        JointLimits(acceleration=0.0)
    with pytest.raises(InputError, match="lower"):
        JointLimits(lower=1.0, upper=0.0)


def test_limit_overrides_and_acceleration_limits(tmp_path):
    urdf = simple_arm(tmp_path)
    robot = Robot.from_urdf(urdf, "tcp")
    np.testing.assert_array_equal(robot.acceleration_limits, [DEFAULT_ACCELERATION] * 2)
    robot = Robot.from_urdf(
        urdf,
        "tcp",
        joint_limits={
            "j1": JointLimits(lower=-0.25, velocity=0.5, acceleration=3.0),
            "j2": JointLimits(lower=-1.0, upper=1.0),
        },
    )
    np.testing.assert_array_equal(robot.q_lower, [-0.25, -1.0])
    np.testing.assert_array_equal(robot.q_upper, [1.5, 1.0])
    np.testing.assert_array_equal(robot.velocity_limits, [0.5, 2.0])
    np.testing.assert_array_equal(robot.acceleration_limits, [3.0, DEFAULT_ACCELERATION])
    assert not robot._arm_wraps.any()  # j2 no longer spans a full turn


# --- mimic joints -----------------------------------------------------------------------------
def mimic_arm(tmp_path):
    """j1 (arm) -> fixed -> j2 mimicking j1 (0.5, 0.1) -> j3 (arm) -> hand with two prismatic
    fingers, finger_r mimicking finger_l with multiplier -1 and offset 0.002."""
    box = '<collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision>'
    finger_lim = '<limit lower="-0.04" upper="0.04" velocity="0.1" effort="1"/>'
    body = (
        "".join(link(n, box) for n in ("base", "l1", "mount", "l2", "l3", "fl", "fr"))
        + link("tcp")
        + joint("j1", "base", "l1")
        + joint("mount_joint", "l1", "mount", jtype="fixed", extra="")
        + joint("j2", "mount", "l2", axis="0 1 0",
                extra=LIMIT + '<mimic joint="j1" multiplier="0.5" offset="0.1"/>')
        + joint("j3", "l2", "l3", axis="1 0 0")
        + joint("j_tcp", "l3", "tcp", jtype="fixed", extra="")
        + joint("finger_l", "l3", "fl", jtype="prismatic", axis="0 1 0", extra=finger_lim)
        + joint("finger_r", "l3", "fr", jtype="prismatic", axis="0 1 0",
                extra=finger_lim + '<mimic joint="finger_l" multiplier="-1" offset="0.002"/>')
    )  # fmt: skip
    return write_urdf(tmp_path, body)


def test_mimic_joints_follow_their_leaders(tmp_path):
    urdf = mimic_arm(tmp_path)
    robot = Robot.from_urdf(urdf, "tcp")
    assert robot.arm_joint_names == ("j1", "j3")
    assert robot.jaw_joint_names == ("finger_l", "finger_r")
    assert robot.mimic_joints["j2"].leader == "j1"
    assert robot.chain_mimic_joint_names == ("j2",)
    np.testing.assert_allclose(robot.width_limits, (-0.08, 0.08))
    # reference: pinocchio's own mimic joints on the same file
    ref = pin.buildModelFromUrdf(str(urdf), mimic=True)
    assert ref.nq == 3  # j1, j3, finger_l (mimic joints have no configuration of their own)
    data = ref.createData()
    fid = ref.getFrameId("tcp", pin.FrameType.BODY)
    rng = np.random.default_rng(11)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(50, 2))
    W = rng.uniform(0.0, 0.06, size=50)
    T = robot.fk_batch(Q)
    J = robot.jacobian_batch(Q)
    poses = robot.geom_poses(Q, W)
    for k, q in enumerate(Q):
        qr = np.zeros(ref.nq)
        for name, v in (("j1", q[0]), ("j3", q[1]), ("finger_l", W[k] / 2)):
            qr[ref.joints[ref.getJointId(name)].idx_q] = v
        pin.framesForwardKinematics(ref, data, qr)
        np.testing.assert_allclose(T[k], data.oMf[fid].homogeneous, atol=1e-9)
        J_ref = pin.computeFrameJacobian(ref, data, qr, fid, pin.LOCAL_WORLD_ALIGNED)
        iv = [ref.joints[ref.getJointId(n)].idx_v for n in ("j1", "j3")]
        np.testing.assert_allclose(J[k], J_ref[:, iv], atol=1e-9)
        for g, P in zip(robot.collision_geoms, poses[k], strict=True):
            f = ref.getFrameId(g.link, pin.FrameType.BODY)
            geom_in_link = np.linalg.inv(robot.model.frames[
                robot.model.getFrameId(g.link, pin.FrameType.BODY)].placement.homogeneous
            ) @ g.M_joint_geom  # fmt: skip
            np.testing.assert_allclose(P, data.oMf[f].homogeneous @ geom_in_link, atol=1e-9)
    with pytest.raises(InputError, match="'j2' .* mimics joint 'j1'"):
        Robot.from_urdf(urdf, "tcp", arm_joints=["j1", "j2", "j3"])


def test_fixed_joint_inside_the_chain(tmp_path):
    robot = Robot.from_urdf(mimic_arm(tmp_path), "tcp")
    chain_names = [robot.model.names[j] for j in robot._chain_ids]
    assert chain_names == ["j1", "j2", "j3"]  # mount_joint is fixed, inside the chain
    assert "mount" in robot.link_names


# --- visual meshes ----------------------------------------------------------------------------
def test_visual_meshes_colours_poses_and_scale(tmp_path):
    mesh = stl(tmp_path / "v.stl", extents=(0.1, 0.2, 0.3))
    visual_box = (
        '<visual><origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/>'
        '<geometry><box size="0.2 0.4 0.6"/></geometry><material name="red"/></visual>'
    )
    visual_mesh = (
        '<visual><geometry><mesh filename="v.stl" scale="2 2 2"/></geometry>'
        '<material name="inline"><color rgba="0 0.5 1 0.25"/></material></visual>'
    )
    body = (
        '<material name="red"><color rgba="1 0 0 1"/></material>'
        + link("base", visual=visual_box)
        + link("l1", visual=visual_mesh)
        + joint("j1", "base", "l1")
    )
    prep = prepare_urdf(write_urdf(tmp_path, body))
    vis = visual_meshes(prep)
    assert [v.link for v in vis] == ["base", "l1"]
    np.testing.assert_allclose(vis[0].rgba, [1, 0, 0, 1])
    np.testing.assert_allclose(vis[1].rgba, [0, 0.5, 1, 0.25])
    T_ref = np.eye(4)
    T_ref[:3, :3] = pin.rpy.rpyToMatrix(0.0, 0.0, math.pi / 2)
    T_ref[:3, 3] = [0.1, 0, 0]
    np.testing.assert_allclose(vis[0].T_link_visual, T_ref, atol=1e-12)
    np.testing.assert_allclose(np.ptp(vis[0].vertices, axis=0), [0.2, 0.4, 0.6])
    assert vis[1].filename == mesh.resolve()
    np.testing.assert_allclose(np.ptp(vis[1].vertices, axis=0), [0.2, 0.4, 0.6])
    lazy = visual_meshes(prep, load=False)
    assert lazy[1].vertices is None and lazy[1].filename == mesh.resolve()


def test_missing_visual_mesh_is_reported_by_visual_meshes(tmp_path):
    body = (
        link("base", visual=mesh_el("visual", "gone.stl")) + link("l1") + joint("j1", "base", "l1")
    )
    urdf = write_urdf(tmp_path, body)
    prep = prepare_urdf(urdf)  # planning does not need it
    with pytest.raises(InputError) as info:
        visual_meshes(prep)
    assert str(urdf) in str(info.value) and "'gone.stl'" in str(info.value)


def test_ik_of_an_arm_with_a_mimic_joint_in_its_chain(tmp_path):
    # one target (the small-batch path) and many (the batched path) both follow the follower
    from lowlevel.ik import IKParams, solve_ik

    robot = Robot.from_urdf(mimic_arm(tmp_path), "tcp")
    rng = np.random.default_rng(0)
    Q = rng.uniform(robot.q_lower, robot.q_upper, (60, 2))
    T = robot.fk_batch(Q)
    for n in (1, 60):
        result = solve_ik(robot, T[:n], q_ref=np.zeros(2), params=IKParams(n_restarts=8))
        assert result.success.all()
        reached = robot.fk_batch(result.q)
        np.testing.assert_allclose(reached[:, :3, 3], T[:n, :3, 3], atol=2e-4)


def test_sweep_bounds_hold_for_a_mimic_joint_in_the_chain(tmp_path):
    # j1 turns the arm; j2, 0.5 m out, mimics it three times as fast and swings a box 0.3 m
    # further: the box's path along a joint-space piece must stay within the bound
    box = '<collision><origin xyz="0.3 0 0"/><geometry><box size="0.02 0.02 0.02"/></geometry></collision>'
    body = (
        link("base") + link("l1") + link("l2", box) + link("tcp")
        + joint("j1", "base", "l1", xyz="0 0 0")
        + joint("j2", "l1", "l2", xyz="0.5 0 0",
                extra=LIMIT + '<mimic joint="j1" multiplier="3" offset="0"/>')
        + joint("j3", "l2", "tcp", xyz="0.3 0 0", axis="1 0 0")
    )  # fmt: skip
    robot = Robot.from_urdf(write_urdf(tmp_path, body), "tcp")
    assert robot.chain_mimic_joint_names == ("j2",)
    g = next(i for i, geom in enumerate(robot.collision_geoms) if geom.link == "l2")
    rng = np.random.default_rng(5)
    for _ in range(20):
        a, b = rng.uniform(robot.q_lower, robot.q_upper, (2, 2)) / 3.0
        bound = float(robot.sweep_bounds(np.stack([a, b]))[0])
        Q = a + np.linspace(0.0, 1.0, 401)[:, None] * (b - a)
        centre = robot.geom_poses(Q, 0.0)[:, g, :3, 3]
        path = float(np.linalg.norm(np.diff(centre, axis=0), axis=1).sum())
        assert path <= bound + 1e-9
