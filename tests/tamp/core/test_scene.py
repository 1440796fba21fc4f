from pathlib import Path

import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.transform import rpy_to_matrix
from tamp.core.scene import load_scene, parse_pose

ROOT = Path(__file__).resolve().parents[3]

EXAMPLE = """
[robot]
name = "panda"
base = { xyz = [0.1, 0.0, 0.0] }

[planner]
mu = 0.4
omega = 0.04
robust_grasp_weight = 5.0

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
    assert scene.planner.robust_grasp_weight == 5.0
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
        ("[objects.a]\nstart = { xyz = [0, 0] }\n", "objects.a.start.xyz: expected exactly 3"),
        ("[objects.a]\nmesh = 'x'\n", "objects.a.start: missing required key"),
        ("[planner]\nmu = -1\n", "planner.mu: must be > 0"),
        ("[planner]\nrobust_grasp_weight = -1\n", "planner.robust_grasp_weight: must be >= 0"),
        ("[robots]\n", r"robots: expected an array of tables: write \[\[robots\]\]"),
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
    with pytest.raises(InputError, match="x: position: unknown key"):
        parse_pose({"position": [0, 0, 0]}, "x")


def _error(tmp_path, text: str) -> str:
    path = tmp_path / "scene.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path) + ": ")
    return message.removeprefix(str(path) + ": ")


OBJECT = "[objects.item_1]\nstart = { xyz = [0.5, 0, 0] }\n"


@pytest.mark.parametrize(
    "text, message",
    [
        ("[planner]\nmuu = 0.3\n", "planner.muu: unknown key (did you mean 'mu'?)"),
        ('[robot]\ngripperr = "panda"\n', "robot.gripperr: unknown key (did you mean 'gripper'?)"),
        (
            OBJECT + "backwards = [0, 0, 1]\n",
            "objects.item_1.backwards: unknown key (did you mean 'backward'?)",
        ),
        (
            "[objects.a]\nstart = { xyz = [0, 0, 0], rpyy = [0, 0, 1] }\n",
            "objects.a.start.rpyy: unknown key (did you mean 'rpy'?)",
        ),
        (
            '[[obstacles]]\nmesh = "packing_box"\nposee = { xyz = [0, 0, 0] }\n',
            "obstacles[0].posee: unknown key (did you mean 'pose'?)",
        ),
        (
            "[[regrasp]]\nxy = [0.4, 0.2]\nyaww = 1\n",
            "regrasp[0].yaww: unknown key (did you mean 'yaw'?)",
        ),
        (
            "[robot]\nbase = { xyzz = [0, 0, 0] }\n",
            "robot.base.xyzz: unknown key (did you mean 'xyz'?)",
        ),
        ("[table]\nz = 0\n", "table: unknown key (valid keys: format,"),
        ('[robot]\nhome = "ready"\n', "robot.home: expected an array, got 'ready'"),
        ("[objects]\nx = 5\n", "objects.x: expected a table, got 5"),
        (
            '[obstacles]\nname = "box"\nmesh = "packing_box"\n',
            "obstacles: expected an array of tables: write [[obstacles]] for each entry, not "
            "[obstacles]",
        ),
        ("[planner]\nomega = inf\n", "planner.omega: expected a finite number, got inf"),
        ("[planner]\nmu = inf\n", "planner.mu: expected a finite number, got inf"),
        ("[planner]\nmu = nan\n", "planner.mu: expected a finite number, got nan"),
        ('[planner]\nmu = "0.3"\n', "planner.mu: expected a number, got '0.3'"),
        ("[planner]\nseed = 0.5\n", "planner.seed: expected an integer, got 0.5"),
        (OBJECT + "scale = 0\n", "objects.item_1.scale: must be > 0, got 0"),
        (OBJECT + "backward = [0, 0, 0]\n", "objects.item_1.backward: expected a non-zero"),
        (
            "[objects.a]\nstart = { matrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]] }\n",
            "objects.a.start.matrix: expected exactly 4 values, got 3",
        ),
        (
            "[objects.a]\nstart = { matrix = [[nan, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
            "[0, 0, 0, 1]] }\n",
            "objects.a.start.matrix[0][0]: expected a finite number, got nan",
        ),
        (
            "[objects.a]\nstart = { matrix = [[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
            "[0, 0, 0, 1]] }\n",
            "objects.a.start.matrix: not a rigid transform: rotation part has scale or skew",
        ),
        (
            "[objects.a]\nstart = { matrix = [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
            "[0, 0, 0, 1]] }\n",
            "objects.a.start.matrix: not a rigid transform: rotation part is a reflection",
        ),
        (
            "[objects.a]\nstart = { matrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], "
            "[0, 0, 1, 1]] }\n",
            "objects.a.start.matrix: not a rigid transform: last row must be [0, 0, 0, 1]",
        ),
        (
            'format = "reorient-scene/9"\n',
            "unknown scene format 'reorient-scene/9' (this version reads 'reorient-scene/1')",
        ),
    ],
)
def test_bad_keys_types_and_poses_name_the_key_path(tmp_path, text, message):
    assert _error(tmp_path, text).startswith(message)


def test_skewed_pose_reports_the_real_problem_once(tmp_path):
    text = "[objects.a]\nstart = { matrix = [[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]] }\n"
    message = _error(tmp_path, text)
    assert message.count("rigid") == 1 and "must be numbers" not in message


def test_cli_prints_one_input_error_line_for_a_misspelled_key(tmp_path, capsys):
    from tamp.tools.cli import main

    path = tmp_path / "scene.toml"
    path.write_text(OBJECT + 'mesh = "puzzle_l"\nbackwards = [0, 0, 1]\n')
    assert main(["reorient", str(path), "--object", "item_1", "--no-motion"]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"error (input): {path}: objects.item_1.backwards: unknown key (did you mean 'backward'?)\n"
    )


def test_format_key_and_scale_are_read(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(
        'format = "reorient-scene/1"\n[[obstacles]]\nmesh = "packing_box"\nscale = 0.5\n'
        + OBJECT
        + "scale = 0.001\n"
    )
    scene = load_scene(path)
    assert scene.obstacles[0].scale == 0.5 and scene.object("item_1").scale == 0.001


def test_millimetre_mesh_with_scale_loads_in_metres(tmp_path):
    import trimesh

    from tamp.core.world import build_world

    box = trimesh.creation.box((40.0, 20.0, 30.0))  # millimetres
    box.apply_translation((0, 0, 15.0))
    box.export(tmp_path / "part_mm.stl")
    fixture = trimesh.creation.box((100.0, 100.0, 10.0))
    fixture.export(tmp_path / "plate_mm.stl")
    path = tmp_path / "scene.toml"
    path.write_text(
        '[[obstacles]]\nname = "plate"\nmesh = "plate_mm.stl"\nscale = 0.001\n'
        "pose = { xyz = [0.5, 0.3, 0.005] }\n"
        '[objects.part]\nmesh = "part_mm.stl"\nscale = 0.001\n'
        "start = { xyz = [0.5, 0, 0] }\n"
    )
    world = build_world(load_scene(path), use_cache=False)
    np.testing.assert_allclose(world.objects["part"].extents, [0.04, 0.02, 0.03], atol=1e-9)
    np.testing.assert_allclose(world.obstacle_models["plate"].extents, [0.1, 0.1, 0.01], atol=1e-9)


def _key_paths(node, prefix=""):
    """Every key of a parsed TOML tree as ``(path, parent, key)``; paths as the errors spell
    them (``objects.item_1.start.xyz``, ``obstacles[0].pose``)."""
    if isinstance(node, dict):
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else key
            yield path, node, key
            yield from _key_paths(value, path)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _key_paths(value, f"{prefix}[{i}]")


SHIPPED_SCENES = sorted(
    [*(ROOT / "domains").glob("*/scene.toml"), *(ROOT / "examples" / "scenes").glob("*.toml")]
)


@pytest.mark.parametrize("path", SHIPPED_SCENES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_any_misspelled_key_anywhere_is_rejected_with_its_path(path):
    import copy
    import tomllib

    from tamp.core.scene import scene_from_dict

    data = tomllib.loads(path.read_text())
    scene_from_dict(data, path)  # the scene itself is fine
    paths = [(p, key) for p, _, key in _key_paths(data)]
    assert len(paths) > 10
    for i, (key_path, key) in enumerate(paths):
        if key_path.startswith("objects.") and key_path.count(".") == 1:
            continue  # object names are the user's own
        bad = copy.deepcopy(data)
        _, parent, _ = list(_key_paths(bad))[i]
        parent[key + "s"] = parent.pop(key)
        misspelled = key_path[: len(key_path) - len(key)] + key + "s"
        with pytest.raises(InputError) as info:
            scene_from_dict(bad, path)
        message = str(info.value)
        assert "\n" not in message
        if misspelled == "robots":  # a key of its own (several arms): its form is wrong
            assert "robots: expected an array of tables" in message, message
        else:
            assert f"{misspelled}: unknown key" in message, message
        assert f"did you mean '{key}'" in message, message


def test_goal_kind_and_grasp_region_are_read(tmp_path):
    text = (
        '[objects.d]\nmesh = "drill"\nstart = { xyz = [0.45, -0.15, 0.0] }\n'
        'goal = { xyz = [0.43, 0.2, 0.12] }\ngoal_kind = "hold"\n'
        "grasp_region = { lower = [-0.07, -0.02, 0.03], upper = [-0.03, 0.02, 0.1] }\n"
    )
    path = tmp_path / "s.toml"
    path.write_text(text)
    spec = load_scene(path).object("d")
    assert spec.hold and spec.goal_kind == "hold"
    lower, upper, axis, max_angle = spec.grasp_region
    assert (lower, upper, axis) == ((-0.07, -0.02, 0.03), (-0.03, 0.02, 0.1), None)
    assert max_angle == pytest.approx(np.radians(20.0)) and not spec.grasp_region_everywhere
    assert spec.use is None
    path.write_text(text.replace('"hold"', '"carry"'))
    with pytest.raises(InputError, match="objects.d.goal_kind"):
        load_scene(path)
    path.write_text(text.replace("upper = [-0.03", "upper = [-0.08"))
    with pytest.raises(InputError, match="objects.d.grasp_region: lower must be below upper"):
        load_scene(path)


def test_use_motion_and_region_options_are_read(tmp_path):
    text = (
        '[objects.d]\nmesh = "drill"\nstart = { xyz = [0.45, -0.15, 0.0] }\n'
        'goal = { xyz = [0.43, 0.2, 0.12] }\ngoal_kind = "hold"\nuse = [0.01, 0, 0]\n'
        "grasp_region = { lower = [-0.07, -0.02, 0.03], upper = [-0.03, 0.02, 0.1], "
        'axis = [0, 2, 0], max_angle_deg = 10, applies = "everywhere" }\n'
    )
    path = tmp_path / "s.toml"
    path.write_text(text)
    spec = load_scene(path).object("d")
    assert spec.use == (0.01, 0.0, 0.0) and spec.grasp_region_everywhere
    assert spec.grasp_region[2] == (0.0, 2.0, 0.0)
    assert spec.grasp_region[3] == pytest.approx(np.radians(10.0))
    for old, new, words in [
        ('goal_kind = "hold"', 'goal_kind = "place"', "objects.d: a use motion needs goal_kind"),
        ("use = [0.01, 0, 0]", "use = [0.5, 0, 0]", "between 0.1 mm and 100 mm, got 0.5 m"),
        ("axis = [0, 2, 0]", "axis = [0, 0, 0]", "objects.d.grasp_region: axis must not be zero"),
        ("max_angle_deg = 10", "max_angle_deg = 95", "objects.d.grasp_region.max_angle_deg"),
        ('"everywhere"', '"sometimes"', "objects.d.grasp_region.applies"),
    ]:
        path.write_text(text.replace(old, new))
        with pytest.raises(InputError, match=words):
            load_scene(path)
