import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.transform import rpy_to_matrix
from tamp.scene import load_scene, parse_pose

EXAMPLE = """
[robot]
name = "panda"
base = { xyz = [0.1, 0.0, 0.0] }

[planner]
mu = 0.4
omega = 0.04

[[obstacles]]
name = "wall"
mesh = "wall.stl"
pose = { xyz = [0.5, 0.3, 0.0], rpy = [0, 0, 1.0] }

[[regrasp]]
xy = [0.4, -0.2]

[objects.part]
mesh = "puzzle_t"
start = { xyz = [0.5, 0.0, 0.0] }
goal = { matrix = [[1, 0, 0, 0.4], [0, 1, 0, 0.2], [0, 0, 1, 0.0], [0, 0, 0, 1]] }
backward = [0, 0, 2]
"""


def test_scene_file_is_parsed_with_paths_relative_to_it(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(EXAMPLE)
    scene = load_scene(path)
    assert scene.planner.mu == 0.4 and scene.planner.omega == 0.04
    np.testing.assert_allclose(scene.robot.T_world_base[:3, 3], [0.1, 0, 0])
    (wall,) = scene.obstacles
    assert wall.mesh == str(tmp_path / "wall.stl")
    np.testing.assert_allclose(wall.T_world_obstacle[:3, :3], rpy_to_matrix(0, 0, 1.0))
    part = scene.object("part")
    assert part.mesh == "puzzle_t"
    np.testing.assert_allclose(part.T_world_goal[:3, 3], [0.4, 0.2, 0.0])
    np.testing.assert_allclose(part.backward, [0, 0, 1])
    assert scene.regrasp[0].xy == (0.4, -0.2)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[objects.a]\nstart = { xyz = [0, 0] }\n", "three finite numbers"),
        ("[objects.a]\nmesh = 'x'\n", "missing start"),
        ("[planner]\nmu = -1\n", "mu must be > 0"),
        ("[robots]\n", "unknown sections"),
        ("[objects.a\n", "TOML syntax error"),
        (
            "[objects.a]\nstart = { matrix = [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]] }\n",
            "not a rigid",
        ),
    ],
)
def test_bad_scene_files_give_one_line_errors(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        load_scene(path)
    assert "\n" not in str(info.value)


def test_missing_scene_and_unknown_object(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_scene(tmp_path / "nope.toml")
    path = tmp_path / "scene.toml"
    path.write_text(EXAMPLE)
    with pytest.raises(InputError, match="no object 'other'"):
        load_scene(path).object("other")


def test_pose_tables():
    T = parse_pose({"xyz": [1, 2, 3], "rpy": [0.1, 0.2, 0.3]}, "x")
    np.testing.assert_allclose(T[:3, :3], rpy_to_matrix(0.1, 0.2, 0.3))
    with pytest.raises(InputError, match="unknown pose keys"):
        parse_pose({"position": [0, 0, 0]}, "x")
