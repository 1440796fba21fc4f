"""Start and goal poses inside the table, an obstacle or another object: one error line that
says so and by how much (the lift that frees the object), before any planning.

The depths are checked against the construction: a 30 mm tall box obstacle of known size and
poses moved by known amounts from resting ones."""

from __future__ import annotations

from pathlib import Path

import pytest
import trimesh

from tests.tamp.tools.test_cli_inputs import (
    FLIP,
    FLIP_START,
    no_planning,
    one_error,
    run,
    scene_file,
)
from tests.text import assert_text_close

__all__ = ["no_planning"]  # the fixture, imported for the tests below

#: puzzle_flip's goal: the L upside down, resting on the table (its lowest point at z = 0).
FLIP_GOAL = "goal = { xyz = [0.4, 0.2, 0.02], rpy = [3.141592653589793, 0.0, 0.0] }"
BOX_H = 0.03  # the box obstacle's height, m


def _with_box(tmp_path: Path, xy: tuple[float, float]) -> str:
    """puzzle_flip's scene text with its obstacle replaced by a 60 x 60 x 30 mm box (a mesh
    file) standing on the table at ``xy``."""
    path = tmp_path / "box.stl"
    box = trimesh.creation.box([0.06, 0.06, BOX_H])
    box.apply_translation([0.0, 0.0, BOX_H / 2])
    box.export(path)
    text = FLIP.replace('mesh = "interlock_base"', f'mesh = "{path.name}"')
    return text.replace(
        "pose = { xyz = [0.62, 0.0, 0.0] }", f"pose = {{ xyz = [{xy[0]}, {xy[1]}, 0.0] }}"
    )


def _error(capsys, scene: Path) -> str:
    return one_error(*run(capsys, "reorient", scene, "--object", "puzzle_l", "--no-cache")[::2])


def test_goal_inside_the_table(tmp_path, capsys, no_planning):
    text = FLIP.replace(FLIP_GOAL, FLIP_GOAL.replace("0.02]", "0.015]"))
    line = _error(capsys, scene_file(tmp_path, text))
    assert_text_close(
        line,
        "error (input): object puzzle_l: the goal pose is inside the table: its lowest point is "
        "5.0 mm below the table's top (z = 0)",
    )


def test_start_inside_the_table(tmp_path, capsys, no_planning):
    start = FLIP_START.replace("0.0, 0.0]", "0.0, -0.004]", 1)
    line = _error(capsys, scene_file(tmp_path, FLIP.replace(FLIP_START, start)))
    assert_text_close(
        line,
        "error (input): object puzzle_l: the start pose is inside the table: its lowest point "
        "is 4.0 mm below the table's top (z = 0)",
    )


def test_goal_sunk_into_an_obstacle_names_the_depth(tmp_path, capsys, no_planning):
    """The L's goal on the box's top (z = 30 mm) lowered by 7 mm: it reaches 7 mm into it."""
    text = _with_box(tmp_path, (0.4, 0.2))
    sunk = FLIP_GOAL.replace("0.02]", f"{0.02 + BOX_H - 0.007}]")
    line = _error(capsys, scene_file(tmp_path, text.replace(FLIP_GOAL, sunk)))
    assert_text_close(
        line,
        "error (input): object puzzle_l: the goal pose is inside block: it reaches 7.0 mm into it",
    )


def test_goal_resting_on_an_obstacle_is_no_overlap(tmp_path, capsys, monkeypatch):
    """The same goal exactly on the box's top touches it: no overlap error (the planner may
    run; the test stops it at the first grasp planning)."""
    import midlevel.grasps

    def stop(*args, **kwargs):
        raise RuntimeError("planning reached")

    monkeypatch.setattr(midlevel.grasps, "plan_grasps", stop)
    text = _with_box(tmp_path, (0.4, 0.2))
    on_top = FLIP_GOAL.replace("0.02]", f"{0.02 + BOX_H}]")
    with pytest.raises(RuntimeError, match="planning reached"):
        run(capsys, "reorient", scene_file(tmp_path, text.replace(FLIP_GOAL, on_top)),
            "--object", "puzzle_l", "--no-cache")  # fmt: skip


def test_start_beside_an_obstacle_it_overlaps(tmp_path, capsys, no_planning):
    """The L standing on the table with the box pushed into its side: freed when lifted over
    the box's 30 mm top."""
    text = _with_box(tmp_path, (0.53, 0.0))
    line = _error(capsys, scene_file(tmp_path, text))
    assert_text_close(
        line,
        "error (input): object puzzle_l: the start pose is inside block: it reaches 30.0 mm "
        "into it",
    )
