"""A scene's robot built from its URDF: the same robot as the shipped configuration when given
the same description, a computed collision matrix and a found home otherwise, and clear errors
before the mid-level runs."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_loading import example_robot_data_dir, parse_srdf
from lowlevel.robots import load_robot
from tamp.core.robot_setup import MIN_ARM_JOINTS, build_robot, hand_tool
from tamp.core.scene import load_scene
from tamp.formats.paths import resolve_reference

ROOT = Path(__file__).resolve().parents[3]
ROBOTS = "package://example-robot-data/robots"
UR5 = f"{ROBOTS}/ur_description/urdf/ur5_joint_limited_robot.urdf"
UR5_SRDF = f"{ROBOTS}/ur_description/srdf/ur5_joint_limited_robot.srdf"
UR5_HOME = "[0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, " \
    "-1.5707963267948966, 0.0]"  # fmt: skip
_OBJECT = "\n[objects.puzzle_l]\nstart = { xyz = [0.5, 0.0, 0.0] }\n"


def _scene(tmp_path: Path, robot: str, name: str = "scene.toml"):
    path = tmp_path / name
    path.write_text(f"[robot]\n{robot}\n{_OBJECT}")
    return load_scene(path)


def _build(tmp_path, robot: str):
    return build_robot(_scene(tmp_path, robot).robot, cache_dir=tmp_path / "cache")


def test_the_ur5_by_its_urdf_srdf_and_home_is_the_shipped_ur5(tmp_path):
    setup = _build(
        tmp_path,
        f'urdf = "{UR5}"\nsrdf = "{UR5_SRDF}"\nflange = "tool0"\ngripper = "robotiq85"\n'
        f"home = {UR5_HOME}",
    )
    named = build_robot(_scene(tmp_path, 'name = "ur5"', "named.toml").robot)
    a, b = setup.robot, named.robot
    assert a.arm_joint_names == b.arm_joint_names and a.tcp_frame == b.tcp_frame
    np.testing.assert_allclose(a.q_home, b.q_home)
    np.testing.assert_allclose(a.q_lower, b.q_lower)
    np.testing.assert_allclose(a.velocity_limits, b.velocity_limits)
    Q = np.random.default_rng(0).uniform(a.q_lower, a.q_upper, (50, a.n_arm))
    np.testing.assert_allclose(a.fk_batch(Q), b.fk_batch(Q), atol=1e-12)
    assert a.disabled_pairs == b.disabled_pairs
    assert a.touch_links == b.touch_links
    assert (setup.home_source, setup.collision_source) == ("scene", f"srdf {Path(UR5_SRDF).name}")
    assert setup.computed_pairs == frozenset()


def test_without_srdf_and_home_the_matrix_is_computed_and_a_home_found(tmp_path):
    setup = _build(tmp_path, f'urdf = "{UR5}"\nflange = "tool0"\ngripper = "robotiq85"')
    robot = setup.robot
    assert setup.collision_source.startswith("computed: ")
    assert setup.home_source.startswith("found: ready pose")
    assert setup.computed_pairs and setup.computed_pairs <= robot.disabled_pairs
    # the found home is free of the table and of itself, with the pairs the matrix left
    from lowlevel.collision import CollisionScene

    table = CollisionScene()
    table.add_halfspace("table")
    assert RobotCollisionChecker(robot, table).is_valid(robot.q_home, robot.width_limits[1])
    # the shipped SRDF disables every pair the computed matrix found adjacent
    disabled, _ = parse_srdf(resolve_reference(UR5_SRDF, None))
    assert frozenset(("base_link", "shoulder_link")) in setup.computed_pairs & disabled
    # a second build reads the matrix from the cache
    again = _build(tmp_path, f'urdf = "{UR5}"\nflange = "tool0"\ngripper = "robotiq85"')
    assert again.collision_source.endswith(", cached)")
    assert again.computed_pairs == setup.computed_pairs
    np.testing.assert_array_equal(again.robot.q_home, robot.q_home)


def test_a_catalogue_gripper_mounts_on_any_flange_at_its_offset(tmp_path):
    T = "{ xyz = [0.0, 0.0, 0.2], rpy = [0.0, 0.0, 0.5] }"
    setup = _build(
        tmp_path, f'urdf = "{UR5}"\nflange = "wrist_3_link"\ngripper = "panda"\nT_flange_tcp = {T}'
    )
    robot = setup.robot
    q = robot.q_home
    T_world_flange = robot.link_poses(q)["wrist_3_link"]
    c, s = np.cos(0.5), np.sin(0.5)
    T_flange_tcp = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0.2], [0, 0, 0, 1]])
    np.testing.assert_allclose(robot.fk(q), T_world_flange @ T_flange_tcp, atol=1e-9)
    # the hand's parts are the robot's geometry (the palm, both fingers), touching allowed
    assert {"palm", "finger_left", "finger_right"} <= set(robot.touch_links)
    tool = hand_tool(setup.gripper, T_flange_tcp, "wrist_3_link")
    np.testing.assert_allclose(robot.tool.T_flange_tcp, tool.T_flange_tcp)


def test_a_gripper_urdf_mounts_with_its_parts_named_after_it(tmp_path):
    urdf = ROOT / "examples/robots/grippers/parallel_gripper_85/urdf/parallel_gripper_85.urdf"
    setup = _build(
        tmp_path,
        f'urdf = "{UR5}"\nflange = "tool0"\ngripper = {{ urdf = "{urdf}", tcp_frame = "tcp" }}',
    )
    names = [p.name for p in setup.gripper.parts]
    assert all(n.startswith("parallel_gripper_85/") for n in names)
    assert "parallel_gripper_85/base_link" in names and "base_link" in setup.robot.link_names
    assert setup.gripper.max_width == pytest.approx(0.085)


def test_an_arm_of_fewer_than_six_joints_is_refused(tmp_path):
    with pytest.raises(InputError) as info:
        _build(tmp_path, f'urdf = "{ROBOTS}/so_arm_description/urdf/so100.urdf"\n'
               'flange = "gripper"\ngripper = "robotiq85"')  # fmt: skip
    message = str(info.value)
    assert "so100.urdf" in message and f"at least {MIN_ARM_JOINTS}" in message


def test_a_flange_not_in_the_urdf_is_named(tmp_path):
    with pytest.raises(
        InputError, match=r"flange frame 'tool9' not found in .*ur5_joint.*links: .*wrist_3_link"
    ):
        _build(tmp_path, f'urdf = "{UR5}"\nflange = "tool9"\ngripper = "robotiq85"')


def test_a_home_in_collision_names_the_pair(tmp_path):
    with pytest.raises(InputError) as info:
        _build(tmp_path, f'urdf = "{UR5}"\nflange = "tool0"\ngripper = "robotiq85"\n'
               "home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]")  # fmt: skip
    message = str(info.value)
    assert "ur5_joint_limited_robot.urdf" in message and "with table" in message
    assert "home from the scene" in message


def test_a_missing_mesh_is_named_before_planning(tmp_path):
    share = example_robot_data_dir()
    text = (share / "robots/ur_description/urdf/ur5_joint_limited_robot.urdf").read_text()
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text.replace("ur5/collision/forearm.stl", "ur5/collision/forearm_lost.stl"))
    with pytest.raises(InputError) as info:
        _build(tmp_path, 'urdf = "arm.urdf"\nflange = "tool0"\ngripper = "robotiq85"')
    message = str(info.value)
    assert "arm.urdf" in message and "forearm_link" in message and "forearm_lost.stl" in message


def test_a_gripper_urdf_without_a_prismatic_finger_is_refused(tmp_path):
    (tmp_path / "hand.urdf").write_text(
        "<robot name='hand'><link name='base'><collision><geometry><box size='0.05 0.05 0.05'/>"
        "</geometry></collision></link></robot>"
    )
    with pytest.raises(InputError, match=r"hand\.urdf.*prismatic"):
        _build(tmp_path, f'urdf = "{UR5}"\nflange = "tool0"\ngripper = {{ urdf = "hand.urdf" }}')


def test_an_arm_in_a_ros_package_is_written_to_the_plan_as_a_package_url(tmp_path, monkeypatch):
    # a user's description package: its URDF names its own meshes by package URL
    share = example_robot_data_dir() / "robots" / "ur_description"
    package = tmp_path / "ws" / "my_arm"
    (package / "urdf").mkdir(parents=True)
    shutil.copytree(share / "meshes" / "ur5" / "collision", package / "meshes")
    (package / "package.xml").write_text("<package><name>my_arm</name></package>")
    text = (share / "urdf" / "ur5_joint_limited_robot.urdf").read_text()
    text = text.replace(
        "package://example-robot-data/robots/ur_description/meshes/ur5/collision/",
        "package://my_arm/meshes/",
    )
    (package / "urdf" / "arm.urdf").write_text(text)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    scene = _scene(
        tmp_path, 'urdf = "package://my_arm/urdf/arm.urdf"\nflange = "tool0"\ngripper = "robotiq85"'
    )
    from tamp.core.plan import describe_world
    from tamp.core.plan_io import plan_json
    from tamp.core.world import build_world

    world = build_world(scene, cache_dir=tmp_path / "cache")
    setup = world.robot_setup
    assert setup is not None and setup.robot.n_arm == 6
    data = plan_json(describe_world(world, goals=[]))
    assert data["robot"]["urdf"] == "package://my_arm/urdf/arm.urdf"
    stated = {frozenset(p) for p in data["robot"]["disabled_collisions"]}
    assert stated == setup.computed_pairs
    json.dumps(data)


def test_the_shipped_robots_build_as_they_always_have(tmp_path):
    setup = build_robot(_scene(tmp_path, 'name = "panda"').robot)
    panda = load_robot("panda")
    assert setup.robot.disabled_pairs == panda.disabled_pairs
    np.testing.assert_array_equal(setup.robot.q_home, panda.q_home)
    assert (setup.home_source, setup.gripper.name) == ("shipped", "panda")


def test_an_srdf_gives_the_arm_joints_of_its_group_and_its_home_state(tmp_path):
    srdf = tmp_path / "arm.srdf"
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint"]  # fmt: skip
    home = [0.1, -1.5, 1.4, -1.5, -1.5, 0.2]
    state = "".join(f'<joint name="{j}" value="{v}"/>' for j, v in zip(joints, home, strict=True))
    srdf.write_text(
        '<robot name="ur5"><group name="manipulator">'
        + "".join(f'<joint name="{j}"/>' for j in joints)
        + f'</group><group_state name="home" group="manipulator">{state}</group_state>'
        '<disable_collisions link1="base_link" link2="shoulder_link" reason="Adjacent"/>'
        "</robot>"
    )
    setup = _build(tmp_path, f'urdf = "{UR5}"\nsrdf = "arm.srdf"\nflange = "tool0"\n'
                   'gripper = "robotiq85"')  # fmt: skip
    assert setup.robot.arm_joint_names == tuple(joints)
    np.testing.assert_allclose(setup.robot.q_home, home)
    assert setup.home_source == "srdf state 'home'" and setup.collision_source == "srdf arm.srdf"
    assert frozenset(("base_link", "shoulder_link")) in setup.robot.disabled_pairs


@pytest.mark.slow
def test_the_ur5_by_its_urdf_plans_like_the_named_one(tmp_path):
    # the flip of examples/scenes/puzzle_flip_ur5.toml with the UR5 given by its URDF, SRDF
    # and home instead of by name: the same key poses and the same trajectory
    from tamp.tools.cli import main

    named = ROOT / "examples" / "scenes" / "puzzle_flip_ur5.toml"
    text = named.read_text().replace(
        '[robot]\nname = "ur5"\n',
        f'[robot]\nurdf = "{UR5}"\nsrdf = "{UR5_SRDF}"\nflange = "tool0"\nhome = {UR5_HOME}\n',
    )
    assert text != named.read_text()
    by_urdf = tmp_path / "flip.toml"
    by_urdf.write_text(text)
    plans = {}
    for key, scene in (("named", named), ("urdf", by_urdf)):
        out = tmp_path / f"{key}.json"
        argv = ["reorient", str(scene), "--object", "puzzle_l", "--json", str(out)]
        assert main(argv + ["--no-cache"]) == 0
        plans[key] = json.loads(out.read_text())
    a, b = plans["named"]["actions"][0], plans["urdf"]["actions"][0]
    assert a["path"] == b["path"]
    qa = np.array([k["q"] for k in a["keyposes"]])
    qb = np.array([k["q"] for k in b["keyposes"]])
    np.testing.assert_allclose(qa, qb, atol=1e-9)
    np.testing.assert_allclose(a["trajectory"]["q"], b["trajectory"]["q"], atol=1e-9)
    assert plans["urdf"]["robot"]["config"] is None and plans["named"]["robot"]["config"] == "ur5"


def _two_pandas(distance: float) -> str:
    return (
        '[[robots]]\narm = "left"\nname = "panda"\nbase = { xyz = [0.0, 0.0, 0.0] }\n'
        '[[robots]]\narm = "right"\nname = "panda"\n'
        f"base = {{ xyz = [{distance}, 0.0, 0.0], rpy = [0.0, 0.0, 3.141592653589793] }}\n"
    )


def test_a_scene_with_two_arms_builds_each_with_its_base(tmp_path):
    from tamp.core.robot_setup import build_robots

    path = tmp_path / "two.toml"
    path.write_text(_two_pandas(1.0) + _OBJECT)
    scene = load_scene(path)
    assert scene.arm_names == ("left", "right") and scene.robot.arm == "left"
    arms = build_robots(scene.robots)
    assert list(arms) == ["left", "right"]
    T = arms["right"].robot.T_world_base
    np.testing.assert_allclose(T[:3, 3], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(T[:3, 0], [-1.0, 0.0, 0.0], atol=1e-12)
    from tamp.core.world import build_world

    world = build_world(scene, cache_dir=tmp_path / "cache")
    assert set(world.arms) == {"left", "right"} and world.robot is world.arms["left"].robot


def test_two_arms_whose_homes_collide_are_named(tmp_path):
    from tamp.core.robot_setup import build_robots

    path = tmp_path / "two.toml"
    path.write_text(_two_pandas(0.35) + _OBJECT)
    with pytest.raises(InputError) as info:
        build_robots(load_scene(path).robots)
    message = str(info.value)
    assert "arms 'left' and 'right' collide at their homes" in message and "right/panda" in message


def test_an_arms_own_problem_names_the_arm(tmp_path):
    from tamp.core.robot_setup import build_robots

    path = tmp_path / "two.toml"
    path.write_text(
        _two_pandas(1.0).replace(
            'arm = "right"\nname = "panda"\n',
            f'arm = "right"\nurdf = "{UR5}"\nflange = "tool9"\ngripper = "robotiq85"\n',
        )
        + _OBJECT  # fmt: skip
    )
    with pytest.raises(InputError, match=r"arm 'right': .*flange frame 'tool9'"):
        build_robots(load_scene(path).robots)


def test_the_panda_urdf_without_srdf_or_home_gets_a_free_home(tmp_path):
    # the shipped panda.urdf given as urdf (its hand in the URDF): no SRDF, no home
    from lowlevel.collision import CollisionScene

    setup = _build(
        tmp_path,
        f'urdf = "{ROBOTS}/panda_description/urdf/panda.urdf"\ntcp_frame = "panda_hand_tcp"\n'
        'gripper = "panda"',
    )
    robot = setup.robot
    assert setup.home_source.startswith("found: ready pose") and robot.n_arm == 7
    table = CollisionScene()
    table.add_halfspace("table")
    assert RobotCollisionChecker(robot, table).is_valid(robot.q_home, robot.width_limits[1])
    assert robot.fk(robot.q_home)[2, 3] > 0.1
