import json
from pathlib import Path

import numpy as np
import pytest

from tamp.formats import parse_plan, resolve_reference
from tamp.tools.cli import main

SCENES = Path(__file__).resolve().parents[3] / "examples" / "scenes"
SCENE = SCENES / "puzzle_flip.toml"


@pytest.mark.slow
def test_reorient_writes_a_replayable_plan(tmp_path, capsys):
    out = tmp_path / "plan.json"
    png = tmp_path / "graph.png"
    code = main(["reorient", str(SCENE), "--object", "puzzle_l", "--json", str(out), "--png", str(png),
                 "--cache-dir", str(tmp_path / "cache")])  # fmt: skip
    assert code == 0
    data = json.loads(out.read_text())
    assert data["regrasps"] >= 1
    keys = data["keyposes"]
    assert [k["kind"] for k in keys[:4]] == ["home", "pregrasp", "grasp", "lift"]
    assert len(keys) == 2 + 6 * (data["regrasps"] + 1)
    robot = data["robot"]
    assert robot["tcp_frame"] == "panda_hand_tcp"
    assert robot["urdf"] == "package://example-robot-data/robots/panda_description/urdf/panda.urdf"
    assert resolve_reference(robot["urdf"], tmp_path).is_file()
    assert data["format"] == "reorient-plan/6"
    parse_plan(data)  # the written plan matches its published format
    assert main(["validate", str(out)]) == 0
    assert len(robot["joint_names"]) == len(keys[0]["q"]) == 7
    assert data["objects"]["puzzle_l"]["mesh"] == "puzzle_l"
    action = data["actions"][0]
    assert len(action["grasps"]) == data["regrasps"] + 1
    # the held object is the TCP composed with the grasp of its transfer
    transfer = -1
    for k in keys:
        if k["kind"] == "pregrasp":
            transfer += 1
        if k["kind"] in ("lift", "lower"):
            T_grasp = np.array(action["grasps"][transfer]["grasp"])
            expected = np.array(k["tcp_pose"]) @ np.linalg.inv(T_grasp)
            np.testing.assert_allclose(np.array(k["object_pose"]), expected, atol=1e-9)
    assert png.stat().st_size > 10_000
    assert "regrasp" in capsys.readouterr().out


def test_reorient_bad_input_is_one_line(tmp_path, capsys):
    assert main(["reorient", str(tmp_path / "missing.toml"), "--object", "x"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not found" in err
    assert main(["reorient", str(SCENE), "--object", "nothing"]) == 2
    assert "no object 'nothing'" in capsys.readouterr().err


@pytest.mark.slow
def test_second_robot_configuration_ur5_with_robotiq(tmp_path):
    out = tmp_path / "plan.json"
    scene = SCENES / "puzzle_flip_ur5.toml"
    assert (
        main(["reorient", str(scene), "--object", "puzzle_l", "--json", str(out), "--no-cache"])
        == 0
    )
    data = json.loads(out.read_text())
    assert data["robot"]["name"] == "ur5" and data["robot"]["gripper"]["name"] == "robotiq85"
    assert not data["robot"]["gripper"]["in_urdf"] and data["robot"]["gripper"]["flange_frame"]
    assert len(data["keyposes"][0]["q"]) == 6
    assert data["regrasps"] >= 1
