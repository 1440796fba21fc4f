"""The geometry files of the shipped tasks: resting starts, goals clear of everything, the
properties each task relies on (a regrasp, an order that matters, an unreachable slot)."""

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from lowlevel.collision import mesh_geometry
from midlevel.catalogue_meshes import assembly_directions, assembly_layout
from midlevel.fixtures import packing_box
from midlevel.regrasp_search import RegraspFailure, RegraspPlan
from tamp.core.learning import geometric_objects
from tamp.core.pddl import load_problem
from tamp.core.scene import load_scene
from tamp.core.world import build_world

DOMAINS = Path(__file__).resolve().parents[3] / "domains"
TASKS = ("packing", "packing_order", "assembly", "tool", "packing_unsolvable")


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    return {t: build_world(load_scene(DOMAINS / t / "scene.toml"), cache_dir=cache) for t in TASKS}


def _world_vertices(world, name, T):
    v = world.objects[name].vertices
    return v @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize("task", TASKS)
def test_scene_names_the_pddl_objects(task):
    problem = load_problem(DOMAINS / task / "domain.pddl", DOMAINS / task / "problem.pddl")
    scene = load_scene(DOMAINS / task / "scene.toml")
    assert set(geometric_objects(problem)) == set(scene.objects)
    assert all(o.T_world_goal is not None for o in scene.objects.values())


@pytest.mark.parametrize("task", TASKS)
def test_starts_rest_stably_and_apart(worlds, task):
    world = worlds[task]
    geoms = {}
    for name, spec in world.scene.objects.items():
        V = _world_vertices(world, name, spec.T_world_start)
        assert abs(V[:, 2].min()) < 1e-6, f"{name} does not rest on the table"
        low = V[V[:, 2] < 1e-4][:, :2]
        com = spec.T_world_start[:3, :3] @ world.objects[name].center_of_mass
        com = com + spec.T_world_start[:3, 3]
        hull = low[ConvexHull(low).vertices]
        assert Delaunay(hull).find_simplex(com[:2]) >= 0, f"{name} would tip over"
        r = np.linalg.norm(spec.T_world_start[:2, 3])
        assert 0.25 < r < 0.75, f"{name} starts {r:.2f} m from the robot base"
        geoms[name] = (mesh_geometry(world.objects[name].vertices, world.objects[name].faces), V)
    for (a, (_, Va)), (b, (_, Vb)) in itertools.combinations(geoms.items(), 2):
        gap = np.linalg.norm(Va.mean(0)[:2] - Vb.mean(0)[:2])
        assert gap > 0.1, f"{a} and {b} start {gap:.2f} m apart"
    for name, spec in world.scene.objects.items():
        lifted = spec.T_world_start.copy()
        lifted[2, 3] += 1e-3
        assert world.collision.colliding(geoms[name][0], lifted) == []


@pytest.mark.parametrize("task", TASKS)
def test_goals_clear_of_obstacles_and_each_other(worlds, task):
    world = worlds[task]
    specs = world.scene.objects
    geoms = {n: mesh_geometry(world.objects[n].vertices, world.objects[n].faces) for n in specs}

    def lifted(name):
        T = specs[name].T_world_goal.copy()
        T[2, 3] += 1e-3
        return T

    for name, spec in specs.items():
        assert world.collision.colliding(geoms[name], lifted(name)) == [], name
        assert _world_vertices(world, name, spec.T_world_goal)[:, 2].min() > -1e-6
    # two goals never interpenetrate: lifting one of them separates them (one rests on the other)
    for a, b in itertools.combinations(specs, 2):
        scene_a = world.object_scene({a: specs[a].T_world_goal})
        scene_b = world.object_scene({b: specs[b].T_world_goal})
        assert not (
            scene_b.colliding(geoms[a], lifted(a)) and scene_a.colliding(geoms[b], lifted(b))
        )


@pytest.mark.parametrize("task", ["packing", "packing_order"])
def test_packing_goals_are_inside_the_box(worlds, task):
    world = worlds[task]
    (box,) = [o for o in world.scene.obstacles if o.name == "box"]
    lo, hi = packing_box().mesh.bounds  # outer bounds; walls and floor are 5 mm
    inner_lo, inner_hi = lo + [0.005, 0.005, 0.005], hi - [0.005, 0.005, 0.0]
    T_box_world = np.linalg.inv(box.T_world_obstacle)
    for name, spec in world.scene.objects.items():
        V = _world_vertices(world, name, T_box_world @ spec.T_world_goal)
        assert np.all(V[:, :2] >= inner_lo[:2] - 1e-6) and np.all(V[:, :2] <= inner_hi[:2] + 1e-6)
        assert abs(V[:, 2].min() - inner_lo[2]) < 1e-6, f"{name} is not on the box floor"


def test_packing_item_2_shares_no_grasp_between_start_and_goal(worlds):
    world = worlds["packing"]
    spec = world.scene.object("item_2")
    solver = world.solver("item_2")
    start = solver.evaluate_pose("start", "start", spec.T_world_start)
    goal = solver.evaluate_pose("goal", "goal", spec.T_world_goal, spec.backward)
    assert len(start) > 0 and len(goal) > 0
    assert np.intersect1d(start.grasp_ids, goal.grasp_ids).size == 0


@pytest.mark.slow
def test_packing_order_geometry(worlds):
    world = worlds["packing_order"]
    specs = world.scene.objects

    def query(name, placed):
        s = specs[name]
        obstacles = world.object_scene({p: specs[p].T_world_goal for p in placed})
        return world.solver(name).reorient(
            s.T_world_start, s.T_world_goal, s.backward, obstacles, list(placed)
        )

    bad = query("puzzle_t", ["puzzle_z"])
    assert isinstance(bad, RegraspFailure) and bad.stage == "goal" and bad.blockers == ("puzzle_z",)
    assert bad.removed["collision:puzzle_z"] > 0
    placed = []
    for name in ("puzzle_t", "puzzle_l", "puzzle_z"):
        assert isinstance(query(name, placed), RegraspPlan), name
        placed.append(name)


def test_assembly_goals_follow_the_layout(worlds):
    world = worlds["assembly"]
    layout, directions = assembly_layout(), assembly_directions()
    base = world.scene.object("block_base").T_world_goal
    for name, mesh in (("block_base", "interlock_base"), ("block_middle", "interlock_middle"),
                       ("block_top", "interlock_top")):  # fmt: skip
        spec = world.scene.object(name)
        np.testing.assert_allclose(spec.T_world_goal, base @ layout[mesh], atol=1e-9)
        np.testing.assert_allclose(spec.backward, -(base[:3, :3] @ directions[mesh]), atol=1e-9)


def test_tool_goal_is_off_the_table_bit_down(worlds):
    world = worlds["tool"]
    spec = world.scene.object("drill")
    V = _world_vertices(world, "drill", spec.T_world_goal)
    assert V[:, 2].min() > 0.02
    tip_object = world.objects["drill"].vertices[np.argmax(world.objects["drill"].vertices[:, 0])]
    tip = spec.T_world_goal[:3, :3] @ tip_object + spec.T_world_goal[:3, 3]
    assert np.isclose(tip[2], V[:, 2].min(), atol=1e-9)  # the bit is the lowest point
    np.testing.assert_allclose(spec.T_world_goal[:3, :3] @ [1, 0, 0], [0, 0, -1], atol=1e-9)


def test_unsolvable_slot_is_out_of_reach(worlds):
    world = worlds["packing_unsolvable"]
    spec = world.scene.object("item_3")
    assert np.linalg.norm(spec.T_world_goal[:2, 3]) > 1.0
    goal = world.solver("item_3").goal_node(spec.T_world_goal, spec.backward)
    assert len(goal) == 0 and goal.removed["ik"] > 0
