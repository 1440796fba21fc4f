import json

import numpy as np
import pytest

from lowlevel.transform import rpy_to_matrix
from tamp.tools.cli import main
from tamp.tools.commands.placements import parse_obstacle


@pytest.fixture
def cache_dir(tmp_path):
    return str(tmp_path / "cache")


def run(capsys, *argv):
    rc = main(list(argv))
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_placements_json_has_the_documented_layout(tmp_path, capsys, cache_dir):
    out = tmp_path / "out" / "p.json"
    rc, stdout, _ = run(capsys, "placements", "puzzle_l", "--json", str(out), "--cache-dir",
                        cache_dir, "--seed", "1")  # fmt: skip
    assert rc == 0
    assert "cache miss" in stdout and "placements: 6" in stdout
    doc = json.loads(out.read_text())
    assert {"object", "gripper", "mu", "grasps", "placements"} <= set(doc)
    assert (doc["object"], doc["gripper"], doc["mu"]) == ("puzzle_l", "panda", 0.3)
    assert len(doc["grasps"]) > 0 and len(doc["placements"]) == 6
    for g in doc["grasps"][:20]:
        assert np.shape(g["pose_in_object"]) == (4, 4)
        assert np.shape(g["contacts"]) == (2, 3) and np.shape(g["normals"]) == (2, 3)
        assert 0 < g["width"] <= 0.085 and 0 <= g["quality"] <= 1
    n = len(doc["grasps"])
    for p in doc["placements"]:
        assert np.shape(p["pose"]) == (4, 4)
        assert p["margin"] > 0 and 0 < p["drop_probability"] <= 1
        assert all(0 <= i < n for i in p["grasps"]) and p["grasps"] == sorted(set(p["grasps"]))
    assert sum(p["drop_probability"] for p in doc["placements"]) == pytest.approx(1.0)
    rc, stdout, _ = run(capsys, "placements", "puzzle_l", "--cache-dir", cache_dir, "--seed", "1")
    assert rc == 0 and stdout.count("cache hit") == 2
    # each placement's line states its margin, relative margin, fragility and drop probability
    out_lines = stdout.splitlines()
    # each placement: its "#K" line (face, rpy, whether it holds) and the line after it
    lines = [
        line + " " + out_lines[k + 1]
        for k, line in enumerate(out_lines)
        if line.lstrip().startswith("#")
    ]
    assert len(lines) == 6
    for line, p in zip(lines, doc["placements"], strict=True):
        assert f"margin {1000 * p['margin']:.2f} mm" in line
        assert f"{100 * p['relative_margin']:.0f} % of the support's inradius" in line
        assert f"fragility {p['fragility']:.2f}" in line
        assert f"drop probability {p['drop_probability']:.3f}" in line
        # and the face it rests on and its orientation, as a scene goal would write them:
        # the rpy gives the pose's rotation, the face is the one whose outward normal points
        # down in that pose
        R = np.asarray(p["pose"])[:3, :3]
        np.testing.assert_allclose(rpy_to_matrix(*p["rpy"]), R, atol=1e-9)
        assert f"on {p['support_face']}" in line
        down = R.T @ [0.0, 0.0, -1.0]
        axis = int(np.argmax(np.abs(down)))
        if abs(down[axis]) > 0.9999:
            assert p["support_face"] == f"its {'+' if down[axis] > 0 else '-'}{'xyz'[axis]} face"
        else:
            assert p["support_face"].startswith("a slanted face")
        assert p["index"] == lines.index(line)


@pytest.mark.slow
def test_an_obstacle_removes_grasps_and_is_drawn(tmp_path, capsys, cache_dir):
    free, walled, png = tmp_path / "free.json", tmp_path / "walled.json", tmp_path / "p.png"
    assert run(capsys, "placements", "puzzle_t", "--json", str(free), "--no-cache")[0] == 0
    rc, stdout, _ = run(capsys, "placements", "puzzle_t", "--obstacle", "interlock_base@0.06,0,0",
                        "--json", str(walled), "--png", str(png), "--cache-dir", cache_dir)  # fmt: skip
    assert rc == 0 and "obstacles: interlock_base" in stdout
    a, b = json.loads(free.read_text()), json.loads(walled.read_text())
    assert a["grasps"] == b["grasps"]
    for pa, pb in zip(a["placements"], b["placements"], strict=True):
        assert pa["pose"] == pb["pose"]
        assert set(pb["grasps"]) <= set(pa["grasps"])
    assert sum(len(p["grasps"]) for p in b["placements"]) < sum(
        len(p["grasps"]) for p in a["placements"]
    )
    assert b["obstacles"] == [
        {"name": "interlock_base", "mesh": "interlock_base", "position": [0.06, 0.0, 0.0]}
    ]
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--obstacle", "puzzle_l@0.1,0"], "--obstacle 'puzzle_l@0.1,0'"),
        (["--obstacle", "puzzle_l"], "expected MESH@x,y,z"),
        (["--obstacle", "puzzle_l@a,b,c"], "three finite numbers"),
        (["--obstacle", "@1,2,3"], "expected MESH@x,y,z"),
        (["--obstacle", "no_such_mesh@0,0,0"], "no_such_mesh"),
        (["--gripper", "claw"], "claw"),
        (["--mu", "-1"], "--mu"),
    ],
)
def test_bad_input_gives_one_line_error(capsys, cache_dir, argv, fragment):
    rc, stdout, stderr = run(capsys, "placements", "puzzle_l", "--cache-dir", cache_dir, *argv)
    assert rc == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error (input):")
    assert fragment in lines[0]


def test_unknown_object_is_an_input_error(capsys, cache_dir):
    rc, _, stderr = run(capsys, "placements", "not_an_object", "--cache-dir", cache_dir)
    assert rc == 2 and stderr.startswith("error (input):") and "not_an_object" in stderr


def test_parse_obstacle_accepts_paths_with_at_signs():
    assert parse_obstacle("dir@2/mesh.stl@0.1,-0.2,3e-2") == ("dir@2/mesh.stl", (0.1, -0.2, 0.03))


def test_bench_midlevel_writes_rows(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc, stdout, _ = run(capsys, "bench", "midlevel", "--objects", "puzzle_l", "capacitor",
                        "--json", str(out))  # fmt: skip
    assert rc == 0 and "puzzle_l" in stdout
    rows = json.loads(out.read_text())
    assert [r["object"] for r in rows] == ["puzzle_l", "capacitor"]
    for r in rows:
        assert {"object", "grasps", "placements", "grasps_s", "placements_s"} <= set(r)
        assert r["grasps"] > 0 and r["placements"] > 0 and r["grasps_s"] > 0
