"""``tamp grasps`` and ``tamp objects`` through ``tamp.tools.cli.main``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from midlevel.objects import catalogue
from tamp.tools.cli import main


def test_grasps_json(tmp_path, capsys):
    out = tmp_path / "g.json"
    code = main(["grasps", "puzzle_l", "--json", str(out), "--cache-dir", str(tmp_path / "c")])
    assert code == 0
    stdout = capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert set(doc) == {"object", "gripper", "mu", "grasps"}
    assert doc["object"] == "puzzle_l" and doc["gripper"] == "panda" and doc["mu"] == 0.3
    assert f"{len(doc['grasps'])} grasps" in stdout
    assert len(doc["grasps"]) >= 300
    for g in doc["grasps"]:
        assert set(g) == {"pose_in_object", "width", "contacts", "normals", "quality",
                          "seat_points", "seat_spread", "seat_tilt", "robustness"}  # fmt: skip
        assert min(g["seat_points"]) >= 3 and 0.0 < g["robustness"] <= 1.0
        T = np.array(g["pose_in_object"])
        c = np.array(g["contacts"])
        n = np.array(g["normals"])
        assert T.shape == (4, 4) and c.shape == (2, 3) and n.shape == (2, 3)
        assert np.allclose(T[3], [0, 0, 0, 1])
        # row-major: the translation is the last column, halfway between the contacts
        assert np.allclose(T[:3, 3], c.mean(axis=0), atol=1e-9)
        assert np.allclose(T[:3, 1] * g["width"], c[0] - c[1], atol=1e-9)
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
        assert 0.0 <= g["quality"] <= 1.0


def test_grasps_options(tmp_path, capsys):
    out = tmp_path / "p.json"
    argv = ["grasps", "capacitor", "--gripper", "panda", "--mu", "0.5", "--seed", "2"]
    assert main([*argv, "--no-cache", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["gripper"] == "panda" and doc["mu"] == 0.5
    assert max(g["width"] for g in doc["grasps"]) <= 0.08


def test_missing_file_is_a_one_line_error(capsys):
    code = main(["grasps", "nonexistent.stl"])
    err = capsys.readouterr().err
    assert code != 0
    assert err.count("\n") == 1 and "nonexistent.stl" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["grasps", "puzzle_l", "--mu", "0"], "--mu"),
        (["grasps", "puzzle_l", "--mu", "-1"], "--mu"),
        (["grasps", "puzzle_l", "--gripper", "nope"], "unknown gripper"),
        (["grasps", "teapot"], "known objects"),
        (["grasps", "puzzle_l", "--scale", "0"], "scale"),
    ],
)
def test_bad_input(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error (input):") and needle in err and err.count("\n") == 1


def test_objects_lists_the_catalogue(capsys):
    assert main(["objects"]) == 0
    out = capsys.readouterr().out
    for name, desc in catalogue().items():
        assert name in out and desc in out
    assert "60 x 40 x 20" in out
