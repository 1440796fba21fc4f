"""Blockers on real geometry: the attachment loop with the mid-level learns from objects in the
way, wherever they stand, and calls a task unsolvable only when no order works.

The scenes pair 19 mm cubes with the L tetromino (20 mm cubes): a cube standing in the L's inner
corner, 0.5 mm from both arms, has no grasp (every pair of opposite faces has one face against
the L, and the bottom rests on the table). So an L placed around a cube's start blocks picking
the cube, and an L still standing around a cube's goal blocks placing it.
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path

import pytest
import trimesh

from tamp.core.oracle import MidLevelOracle
from tamp.core.pddl import DOMAINS_DIR, GroundAction
from tamp.core.scene import load_scene
from tamp.core.solve import solve_task
from tamp.core.world import build_world

# the slow tier: every test builds and solves tasks (seconds each)
pytestmark = pytest.mark.slow

CUBE = 0.019  # m, side of the test cube
NOTCH = (0.0, 0.010)  # m, centre of the L's inner corner cell in the L's frame
#: Table cells far enough apart (>= 0.12 m) that only deliberate neighbours interact.
CELLS = [(x, y) for y in (-0.22, -0.08, 0.06, 0.20) for x in (0.40, 0.54)]


def _write_task(folder: Path, cubes: dict, ell: tuple, ell_name: str = "ell") -> tuple:
    """A packing task: ``cubes`` name -> (start cell, goal cell); the L from/to ``ell`` cells,
    each cell optionally wrapped: ("wrap", cell) puts the L's inner corner on that cell."""
    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(CUBE, CUBE, CUBE)).export(folder / "cube.stl")

    def ell_xy(spec):
        if spec[0] == "wrap":
            x, y = spec[1]
            return (x - NOTCH[0], y - NOTCH[1])
        return spec[1]

    lines = []
    z = CUBE / 2
    for name, (s, g) in cubes.items():
        lines += [
            f"[objects.{name}]",
            'mesh = "cube.stl"',
            f"start = {{ xyz = [{s[0]}, {s[1]}, {z}] }}",
            f"goal = {{ xyz = [{g[0]}, {g[1]}, {z}] }}",
        ]
    (sx, sy), (gx, gy) = ell_xy(ell[0]), ell_xy(ell[1])
    lines += [
        f"[objects.{ell_name}]",
        'mesh = "puzzle_l"',
        f"start = {{ xyz = [{sx}, {sy}, 0.0] }}",
        f"goal = {{ xyz = [{gx}, {gy}, 0.0] }}",
    ]
    (folder / "scene.toml").write_text("\n".join(lines) + "\n")
    names = [*cubes, ell_name]
    init = " ".join(
        f"(at-start {n}) (goal-slot {n} s_{n}) (slot-free s_{n}) (waiting {n} c0)" for n in names
    )
    (folder / "problem.pddl").write_text(
        f"(define (problem blockers) (:domain packing)"
        f" (:objects {' '.join(names)} - item {' '.join(f's_{n}' for n in names)} - slot)"
        f" (:init {init}) (:goal (and {' '.join(f'(packed {n} s_{n})' for n in names)})))\n"
    )
    return (DOMAINS_DIR / "packing" / "domain.pddl", folder / "problem.pddl", folder / "scene.toml")


def _pack(name: str) -> GroundAction:
    return GroundAction("pack", (name, f"s_{name}"))


def _brute_force(world, names) -> tuple[str, ...] | None:
    """The first order in which the mid-level accepts every action, each object's check made
    with the objects before it at their goals and the ones after it at their starts."""
    oracle = MidLevelOracle(world, movable=names)
    for order in itertools.permutations(names):
        if all(
            oracle.query(_pack(o), tuple(order[:i]), tuple(order[i + 1 :])).ok
            for i, o in enumerate(order)
        ):
            return order
    return None


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def test_placed_object_blocking_every_start_grasp_is_learned(tmp_path, cache):
    # the L's goal wraps the cube's start: once the L is placed the cube cannot be picked up,
    # so the cube must go first (before, the start stage named no blocker and the loop
    # concluded "infeasible in every context": unsolvable)
    files = _write_task(
        tmp_path, {"cube": (CELLS[0], CELLS[5])}, (("at", CELLS[3]), ("wrap", CELLS[0]))
    )
    events: list[str] = []
    result = solve_task(files, motion=False, cache_dir=cache, on_event=events.append)
    assert result.status == "solved" and result.ok, result.report
    assert result.order == ("cube", "ell")
    (fact,) = result.learned  # the planner tried the L first
    assert fact.nogood.obj == "cube" and fact.nogood.stage == "start"
    assert fact.nogood.blockers == ("ell",) and fact.nogood.unmoved == ()
    assert fact.pddl == "(after ell cube)"


def test_unmoved_object_blocking_a_goal_must_move_first(tmp_path, cache):
    # the L still stands around the cube's goal: it must be moved out of the way first
    files = _write_task(
        tmp_path,
        {"cube": (CELLS[0], CELLS[5])},
        (("wrap", CELLS[5]), ("at", CELLS[2])),
        ell_name="bell",  # the planner's first plan then moves the cube first
    )
    result = solve_task(files, motion=False, cache_dir=cache)
    assert result.status == "solved" and result.ok, result.report
    assert result.order == ("bell", "cube")
    (fact,) = result.learned
    assert fact.nogood.obj == "cube" and fact.nogood.stage == "goal"
    assert fact.nogood.unmoved == ("bell",) and fact.nogood.blockers == ()
    assert fact.pddl == "(after cube bell)" and "move bell first" in fact.text


def test_loop_agrees_with_brute_force_on_random_problems(tmp_path, cache):
    """Random layouts of two cubes and an L whose start and goal may wrap cube goals and
    starts: whenever the loop says unsolvable, no order is accepted by the mid-level, and the
    loop's order is one the mid-level accepts."""
    rng = random.Random(3)
    outcomes = {"solved": 0, "unsolvable": 0}
    for k in range(4):
        cells = rng.sample(CELLS, 6)
        cubes = {"cube_1": (cells[0], cells[1]), "cube_2": (cells[2], cells[3])}
        if k == 0:  # a cycle: the L sits on cube_1's goal and goes around cube_1's start
            ell = (("wrap", cells[1]), ("wrap", cells[0]))
        else:
            starts, goals = [cells[0], cells[2]], [cells[1], cells[3]]
            ell = (
                ("wrap", rng.choice(goals)) if rng.random() < 0.7 else ("at", cells[4]),
                ("wrap", rng.choice(starts)) if rng.random() < 0.7 else ("at", cells[5]),
            )
        files = _write_task(tmp_path / f"task{k}", cubes, ell)
        result = solve_task(files, motion=False, cache_dir=cache)
        world = build_world(load_scene(files[2]), cache_dir=cache)
        expected = _brute_force(world, ["cube_1", "cube_2", "ell"])
        assert result.status == ("solved" if expected else "unsolvable"), result.report
        outcomes[result.status] += 1
        if expected:
            assert result.ok
            oracle = MidLevelOracle(world, movable=["cube_1", "cube_2", "ell"])
            order = result.order
            assert all(
                oracle.query(_pack(o), order[:i], order[i + 1 :]).ok for i, o in enumerate(order)
            )
    assert outcomes["solved"] and outcomes["unsolvable"]
