"""The ``[robot]`` section of scene files: a shipped robot by name, or an arm by its URDF."""

from pathlib import Path

import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.robot_loading import example_robot_data_dir
from tamp.core.scene import GripperUrdfSpec, load_scene

_OBJECT = """
[objects.puzzle_l]
start = { xyz = [0.5, 0.0, 0.0] }
"""
UR5_URL = "package://example-robot-data/robots/ur_description/urdf/ur5_joint_limited_robot.urdf"


def _scene(tmp_path: Path, robot: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(f"[robot]\n{robot}\n{_OBJECT}")
    return path


def test_an_arm_by_package_url_with_a_gripper_on_its_flange(tmp_path):
    scene = load_scene(
        _scene(
            tmp_path,
            f'urdf = "{UR5_URL}"\nflange = "tool0"\ngripper = "robotiq85"\n'
            "T_flange_tcp = { xyz = [0.0, 0.0, 0.15] }\n"
            'arm_joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", '
            '"wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]\n'
            "limits.elbow_joint = { velocity = 1.5, acceleration = 3.0 }\n"
            "base = { xyz = [0.1, 0.0, 0.0] }",
        )
    )
    r = scene.robot
    share = example_robot_data_dir()
    assert Path(r.urdf) == share / "robots/ur_description/urdf/ur5_joint_limited_robot.urdf"
    assert r.flange == "tool0" and r.tcp_frame is None and r.gripper == "robotiq85"
    assert r.T_flange_tcp is not None
    assert np.allclose(r.T_flange_tcp[:3, 3], [0.0, 0.0, 0.15])
    assert r.arm_joints is not None and len(r.arm_joints) == 6
    assert r.limits["elbow_joint"].velocity == pytest.approx(1.5)
    assert r.limits["elbow_joint"].lower is None
    assert np.allclose(r.T_world_base[:3, 3], [0.1, 0.0, 0.0])
    assert r.name == "ur5_joint_limited_robot"


def test_a_gripper_given_by_its_urdf_is_resolved_beside_the_scene(tmp_path):
    (tmp_path / "hand.urdf").write_text("<robot name='hand'/>")
    scene = load_scene(
        _scene(
            tmp_path,
            f'urdf = "{UR5_URL}"\nflange = "tool0"\n'
            'gripper = { urdf = "hand.urdf", tcp_frame = "tcp", finger_joints = ["f1"] }',
        )
    )
    g = scene.robot.gripper
    assert isinstance(g, GripperUrdfSpec)
    assert Path(g.urdf) == (tmp_path / "hand.urdf").resolve()
    assert g.tcp_frame == "tcp" and g.finger_joints == ("f1",)
    assert scene.robot.gripper_name == "hand"


def test_a_shipped_robot_keeps_its_defaults(tmp_path):
    r = load_scene(_scene(tmp_path, 'name = "ur5"')).robot
    assert (r.name, r.urdf, r.gripper, r.srdf, r.flange) == ("ur5", None, "robotiq85", None, None)
    r = load_scene(_scene(tmp_path, "")).robot
    assert (r.name, r.gripper) == ("panda", "panda")


@pytest.mark.parametrize(
    "robot, words",
    [
        (f'name = "ur5"\nurdf = "{UR5_URL}"\nflange = "tool0"\ngripper = "robotiq85"',
         "give name (a shipped robot) or urdf (your own), not both"),
        (f'urdf = "{UR5_URL}"\ngripper = "robotiq85"', "a urdf needs flange"),
        (f'urdf = "{UR5_URL}"\nflange = "tool0"', "a urdf needs gripper"),
        (f'urdf = "{UR5_URL}"\nflange = "tool0"\ntcp_frame = "tool0"\ngripper = "robotiq85"',
         "not both"),
        (f'urdf = "{UR5_URL}"\ntcp_frame = "tool0"\ngripper = "robotiq85"\n'
         "T_flange_tcp = { xyz = [0, 0, 0.1] }", "T_flange_tcp needs flange"),
        ('name = "ur5"\nflange = "tool0"', "flange needs urdf"),
        ('name = "ur5"\nsrdf = "x.srdf"', "srdf needs urdf"),
        (f'urdf = "{UR5_URL}"\nflange = "tool0"\ngripper = "robotiq85"\n'
         "limits.elbow_joint = { lower = 1.0, upper = 0.5 }", "lower must be below upper"),
        (f'urdf = "{UR5_URL}"\nflange = "tool0"\ngripper = "robotiq85"\n'
         "limits.elbow_joint = { speed = 1.0 }", "speed"),
        ('urdf = "package://no_such_package/robot.urdf"\nflange = "f"\ngripper = "robotiq85"',
         "unknown package 'no_such_package'"),
        ('name = "ur5"\ngripper = { urdf = "hand.urdf" }', "a gripper URDF needs an arm"),
    ],
)  # fmt: skip
def test_robot_sections_that_cannot_work_are_refused_naming_the_key(tmp_path, robot, words):
    with pytest.raises(InputError) as info:
        load_scene(_scene(tmp_path, robot))
    message = str(info.value)
    assert "robot" in message and words in message


@pytest.mark.parametrize(
    "text, words",
    [
        ('[robot]\nname = "panda"\n[[robots]]\narm = "a"\nname = "panda"\n',
         "give [robot] (one arm) or [[robots]] (several), not both"),
        ('[[robots]]\narm = "a"\nname = "panda"\n[[robots]]\narm = "a"\nname = "ur5"\n',
         "arm names must differ: a given twice"),
        ('[[robots]]\nname = "panda"\n', "arm"),
    ],
)  # fmt: skip
def test_several_arms_are_named_once_each(tmp_path, text, words):
    path = tmp_path / "scene.toml"
    path.write_text(text + _OBJECT)
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert words in str(info.value)


def test_a_single_robot_is_the_arm_named_arm(tmp_path):
    scene = load_scene(_scene(tmp_path, 'name = "ur5"'))
    assert scene.arm_names == ("arm",) and scene.robots == (scene.robot,)
