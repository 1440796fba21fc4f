"""Goals written as a stable placement: ``goal = { placement = K, xy = [x, y], yaw, on }``.

The poses they give are checked against the hand-written goals of the shipped packing task
(each found again as a placement of its block, turned about the vertical), and a scene whose
goal is written this way is solved and its plan replayed by the validator."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lowlevel.errors import InputError
from midlevel.objects import load_object
from midlevel.placements import stable_placements
from tamp.core.goals import surface_heights
from tamp.core.scene import load_scene
from tamp.tools.cli import main

ROOT = Path(__file__).resolve().parents[3]
PACKING = ROOT / "domains" / "packing"
FLIP = ROOT / "examples" / "scenes" / "puzzle_flip.toml"
FLIP_GOAL = "goal = { xyz = [0.4, 0.2, 0.02], rpy = [3.141592653589793, 0.0, 0.0] }"


def as_placement(mesh: str, T_goal: np.ndarray) -> tuple[int, float, tuple[float, float]]:
    """``(K, yaw, xy)`` such that placement K of ``mesh`` turned by ``yaw`` has the rotation of
    ``T_goal`` and its centre of mass above ``xy``."""
    obj = load_object(mesh)
    for k, p in enumerate(stable_placements(obj)):
        M = T_goal[:3, :3] @ p.T_world_object[:3, :3].T
        if M[2, 2] > 1.0 - 1e-9:  # a turn about the vertical only
            com = T_goal[:3, :3] @ obj.center_of_mass + T_goal[:3, 3]
            return k, math.atan2(M[1, 0], M[0, 0]), (float(com[0]), float(com[1]))
    raise AssertionError(f"no placement of {mesh} has the goal's rotation")


def test_packing_goals_written_as_placements_in_the_box(tmp_path):
    """Every packing goal, written as its placement lowered onto the box (the box floor,
    5 mm above the table), gives the hand-written pose of the shipped scene."""
    shipped = load_scene(PACKING / "scene.toml")
    text = (PACKING / "scene.toml").read_text()
    for name, spec in shipped.objects.items():
        k, yaw, xy = as_placement(spec.mesh, spec.T_world_goal)
        lines = text.split(f"[objects.{name}]")
        head, rest = lines[0], lines[1].splitlines(keepends=True)
        rest = [
            f'goal = {{ placement = {k}, xy = [{xy[0]!r}, {xy[1]!r}], yaw = {yaw!r}, on = "box" }}\n'
            if line.startswith("goal =")
            else line
            for line in rest
        ]
        text = head + f"[objects.{name}]" + "".join(rest)
    path = tmp_path / "scene.toml"
    path.write_text(text)
    assert text.count("placement =") == 3
    scene = load_scene(path)
    for name, spec in shipped.objects.items():
        got = scene.object(name)
        assert got.goal_placement is not None and got.goal_placement.on == "box"
        np.testing.assert_allclose(got.T_world_goal, spec.T_world_goal, atol=1e-9)


@pytest.mark.slow
def test_placement_goal_on_the_table_solves_and_validates(tmp_path, capsys):
    """puzzle_flip with its goal written as "the L upside down at (0.4, 0.2)": the same pose
    as the shipped scene's; reoriented with motion, validated in the run and again from the
    plan file."""
    shipped = load_scene(FLIP).object("puzzle_l")
    k, yaw, xy = as_placement("puzzle_l", shipped.T_world_goal)
    text = FLIP.read_text().replace(
        FLIP_GOAL, f"goal = {{ placement = {k}, xy = [{xy[0]!r}, {xy[1]!r}], yaw = {yaw!r} }}"
    )
    scene = tmp_path / "flip.toml"
    scene.write_text(text)
    np.testing.assert_allclose(
        load_scene(scene).object("puzzle_l").T_world_goal, shipped.T_world_goal, atol=1e-9
    )
    plan = tmp_path / "plan.json"
    argv = ["reorient", str(scene), "--object", "puzzle_l", "--json", str(plan), "--no-cache"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "validation: valid" in out
    assert main(["validate", str(plan)]) == 0
    data = json.loads(plan.read_text())
    np.testing.assert_allclose(
        data["objects"]["puzzle_l"]["goal_pose"], shipped.T_world_goal, atol=1e-9
    )


@pytest.mark.parametrize(
    ("goal", "words"),
    [
        (
            "goal = { placement = 99, xy = [0.4, 0.2] }",
            "objects.puzzle_l.goal: placement 99: puzzle_l has {n} stable placements (0 to {m}",
        ),
        (
            'goal = { placement = 0, xy = [0.4, 0.2], on = "shelf" }',
            "objects.puzzle_l.goal.on: no obstacle 'shelf' in the scene (obstacles: block)",
        ),
        (
            'goal = { placement = 0, xy = [0.1, -0.4], on = "block" }',
            "objects.puzzle_l.goal: placement 0 of puzzle_l at xy = [0.1, -0.4] is not above block",
        ),
        ("goal = { placement = 0, xy = [0.4] }", "objects.puzzle_l.goal.xy: expected exactly 2"),
        (
            "goal = { placement = 0, xy = [0.4, 0.2], rpy = [0, 0, 0] }",
            "objects.puzzle_l.goal.rpy: unknown key",
        ),
    ],
)
def test_bad_placement_goals_name_the_key(tmp_path, goal, words):
    n = len(stable_placements(load_object("puzzle_l")))
    path = tmp_path / "scene.toml"
    path.write_text(FLIP.read_text().replace(FLIP_GOAL, goal))
    with pytest.raises(InputError) as err:
        load_scene(path)
    assert words.format(n=n, m=n - 1) in str(err.value)
    assert str(err.value).startswith(str(path))


def test_placement_lowered_onto_a_block_top(tmp_path):
    """Lowered onto the interlock base (20 mm tall, a 21 mm slot along x on top): placement 0
    of the L set across the slot rests on the base's top face, 20 mm up."""
    path = tmp_path / "scene.toml"
    goal = 'goal = { placement = 0, xy = [0.62, 0.0], yaw = 1.5707963267948966, on = "block" }'
    path.write_text(FLIP.read_text().replace(FLIP_GOAL, goal))
    spec = load_scene(path).object("puzzle_l")
    obj = load_object("puzzle_l")
    V = obj.vertices @ spec.T_world_goal[:3, :3].T + spec.T_world_goal[:3, 3]
    top = float(load_object("interlock_base").vertices[:, 2].max())
    assert V[:, 2].min() == pytest.approx(top, abs=1e-9)


def test_surface_heights_against_a_box():
    """Heights under and over points, against a 40 x 20 x 10 mm box standing on z = 0 at the
    origin: its top (z = 10 mm) under points above its footprint, its bottom (z = 0) over
    points below it, nothing beside it."""
    box = trimesh.creation.box([0.04, 0.02, 0.01])
    box.apply_translation([0.0, 0.0, 0.005])
    tri = box.vertices[box.faces]
    P = np.array([[0.0, 0.0, 0.05], [0.019, 0.009, 0.02], [0.03, 0.0, 0.05], [0.0, 0.0, -0.01]])
    below = surface_heights(P, tri, +1)
    assert below[:2] == pytest.approx([0.01, 0.01]) and np.isneginf(below[2:]).all()
    above = surface_heights(P, tri, -1)
    assert np.isposinf(above[:3]).all() and above[3] == pytest.approx(0.0)
