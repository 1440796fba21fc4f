"""``tamp robot check``: its report against the robot model and the matrix computed directly,
the cached matrix (a second call hits, a changed URDF misses), tolerant loading of a URDF
with a broken collision mesh, and bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from lowlevel.collision import CollisionScene
from lowlevel.collision_matrix import (
    compute_collision_matrix,
    geometry_pairs,
    sample_configurations,
)
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_loading import example_robot_data_dir
from midlevel.cache import cached_collision_matrix, collision_matrix_key
from tamp.tools.cli import main
from tamp.tools.commands.run.robot import REACH_BAND, default_tcp_frame

ROBOTS = example_robot_data_dir() / "robots"
UR5_URDF = ROBOTS / "ur_description" / "urdf" / "ur5_joint_limited_robot.urdf"
UR5_SRDF = ROBOTS / "ur_description" / "srdf" / "ur5_joint_limited_robot.srdf"
PANDA_URDF = ROBOTS / "panda_description" / "urdf" / "panda.urdf"
SCENE = Path(__file__).resolve().parents[3] / "examples" / "scenes" / "puzzle_flip.toml"
SAMPLES = 600


def _report(capsys, *argv) -> dict:
    assert main(["robot", "check", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _copy_urdf(tmp_path: Path, edit=lambda text: text) -> Path:
    """The UR5's URDF in ``tmp_path`` (its package:// mesh URLs still resolve)."""
    path = tmp_path / "ur5_copy.urdf"
    path.write_text(edit(UR5_URDF.read_text()))
    return path


def test_the_report_describes_the_robot(tmp_path, capsys):
    out = _report(capsys, UR5_URDF, "--samples", SAMPLES, "--cache-dir", tmp_path)
    robot = Robot.from_urdf(UR5_URDF, "tool0")
    assert out["tcp_frame"] == "tool0"
    assert [j["name"] for j in out["joints"]] == list(robot.arm_joint_names)
    np.testing.assert_array_equal([j["lower"] for j in out["joints"]], robot.q_lower)
    np.testing.assert_array_equal([j["upper"] for j in out["joints"]], robot.q_upper)
    np.testing.assert_array_equal([j["velocity"] for j in out["joints"]], robot.velocity_limits)
    # the matrix is the one computed directly
    m = compute_collision_matrix(robot, samples=SAMPLES, seed=0)
    cm = out["collision_matrix"]
    assert [(d["links"][0], d["links"][1], d["reason"]) for d in cm["disabled"]] == list(m.disabled)
    assert [tuple(p) for p in cm["checked"]] == list(m.checked)
    assert cm["counts"] == m.counts() and cm["cache_hit"] is False
    assert out["unloaded_meshes"] == []
    # the reach: recomputed from the same samples
    derived = robot.with_disabled_pairs(m.disabled_pairs)
    table = CollisionScene()
    table.add_halfspace("table")
    Q = sample_configurations(robot, SAMPLES, np.random.default_rng(0))
    Q = Q[RobotCollisionChecker(derived, table).is_valid_batch(Q)]
    p = robot.fk_batch(Q)[:, :3, 3]
    band = (p[:, 2] >= REACH_BAND[0]) & (p[:, 2] <= REACH_BAND[1])
    assert out["reach"] == pytest.approx(np.hypot(p[band, 0], p[band, 1]).max(), abs=1e-12)
    assert out["reach_samples"] == int(band.sum())


def test_the_text_report_and_the_srdf_comparison(tmp_path, capsys):
    argv = ["robot", "check", str(UR5_URDF), "--srdf", str(UR5_SRDF), "--samples", "300"]
    assert main([*argv, "--no-cache"]) == 0
    text = capsys.readouterr().out
    robot = Robot.from_urdf(UR5_URDF, "tool0")
    for name, lo, hi, v in zip(
        robot.arm_joint_names, robot.q_lower, robot.q_upper, robot.velocity_limits, strict=True
    ):
        line = re.search(rf"^  {name}: \[(\S+), (\S+)\] rad, (\S+) rad/s$", text, re.MULTILINE)
        assert line is not None, name
        shown = [float(x) for x in line.groups()]
        np.testing.assert_allclose(shown, [lo, hi, v], atol=1e-3)  # printed to 3-4 decimals
    assert "TCP frame: tool0" in text
    counts = re.search(r"(\d+) adjacent, (\d+) default, (\d+) always, (\d+) never", text)
    assert counts is not None
    n_disabled = sum(int(c) for c in counts.groups())
    assert len(re.findall(r"^  disabled ", text, re.MULTILINE)) == n_disabled
    alike = re.search(r"SRDF .*: (\d+) of (\d+) pairs classified alike", text)
    assert alike is not None
    assert int(alike.group(2)) == len(geometry_pairs(robot))
    assert "collision meshes not loaded: none" in text


def test_a_second_call_hits_the_cache_and_a_changed_urdf_misses(tmp_path):
    urdf = _copy_urdf(tmp_path)
    robot = Robot.from_urdf(urdf, "tool0")
    cache = tmp_path / "cache"
    first, hit1 = cached_collision_matrix(robot, cache, True, samples=300, seed=2)
    second, hit2 = cached_collision_matrix(robot, cache, True, samples=300, seed=2)
    assert (hit1, hit2) == (False, True)
    assert second == first == compute_collision_matrix(robot, samples=300, seed=2)
    # another seed or sample count: another entry
    assert cached_collision_matrix(robot, cache, True, samples=300, seed=3)[1] is False
    assert cached_collision_matrix(robot, cache, True, samples=301, seed=2)[1] is False
    # the URDF's content changes (a comment only): the key changes, the entry misses
    key = collision_matrix_key(robot, 300, 2)
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    assert collision_matrix_key(robot, 300, 2) != key
    assert cached_collision_matrix(robot, cache, True, samples=300, seed=2)[1] is False
    # use_cache=False neither reads nor writes
    assert cached_collision_matrix(robot, cache, False, samples=300, seed=2)[1] is False


def test_the_command_reports_a_cache_hit(tmp_path, capsys):
    argv = [UR5_URDF, "--samples", 200, "--cache-dir", tmp_path]
    assert _report(capsys, *argv)["collision_matrix"]["cache_hit"] is False
    assert _report(capsys, *argv)["collision_matrix"]["cache_hit"] is True
    assert _report(capsys, *argv, "--no-cache")["collision_matrix"]["cache_hit"] is False


def test_a_broken_collision_mesh_is_left_out_and_listed(tmp_path, capsys):
    broken = tmp_path / "broken.stl"
    broken.write_text("not a mesh")

    def edit(text: str) -> str:  # the forearm's collision mesh: a broken file
        start = text.index('<link name="forearm_link">')
        col = text.index("<collision>", start)
        m = re.compile(r'filename="[^"]+"').search(text, col)
        assert m is not None
        return text[: m.start()] + f'filename="{broken}"' + text[m.end() :]

    urdf = _copy_urdf(tmp_path, edit)
    out = _report(capsys, urdf, "--samples", 200, "--no-cache")
    assert len(out["unloaded_meshes"]) == 1
    assert "forearm_link" in out["unloaded_meshes"][0] and "broken.stl" in out["unloaded_meshes"][0]
    listed = {lk for d in out["collision_matrix"]["disabled"] for lk in d["links"]}
    listed |= {lk for p in out["collision_matrix"]["checked"] for lk in p}
    assert "forearm_link" not in listed and "upper_arm_link" in listed


def test_the_default_tcp_is_the_last_link_of_the_chain():
    assert default_tcp_frame(UR5_URDF) == "tool0"
    assert default_tcp_frame(PANDA_URDF) == "panda_hand_tcp"  # not a finger


@pytest.mark.slow
def test_a_scene_file_gives_its_robot(capsys):
    out = _report(capsys, SCENE, "--samples", 200, "--no-cache")
    assert out["robot"] == "panda" and out["tcp_frame"] == "panda_hand_tcp"
    assert len(out["joints"]) == 7


def test_bad_input_is_an_input_error(tmp_path, capsys):
    text = tmp_path / "robot.txt"
    text.write_text("x")
    assert main(["robot", "check", str(text)]) == 2
    assert "error (input)" in capsys.readouterr().err
    assert main(["robot", "check", str(tmp_path / "missing.urdf")]) == 2
    assert "URDF file not found" in capsys.readouterr().err
    assert main(["robot", "check", str(UR5_URDF), "--tcp-frame", "nowhere"]) == 2
    assert "nowhere" in capsys.readouterr().err
    assert main(["robot", "check", str(UR5_URDF), "--samples", "0"]) == 2
    assert "--samples" in capsys.readouterr().err
    assert main(["robot"]) == 1  # no subcommand: the help
    assert "check" in capsys.readouterr().out
