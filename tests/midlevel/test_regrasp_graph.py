import itertools

import numpy as np
import pytest

from midlevel.regrasp_graph import REGRASP_COST, NodeGrasps, RegraspGraph


def make_node(name, role, grasp_ids, rng, n=7):
    ids = np.array(sorted(grasp_ids), dtype=np.int64)
    k = len(ids)
    return NodeGrasps(
        name=name,
        role=role,
        T_world_object=np.eye(4),
        backward=np.array([0.0, 0.0, 1.0]),
        grasp_ids=ids,
        q_pregrasp=rng.normal(size=(k, n)),
        q_grasp=rng.normal(size=(k, n)),
        q_retract=rng.normal(size=(k, n)),
        T_world_tcp=np.tile(np.eye(4), (k, 1, 1)),
    )


def path_motion(graph, nodes, grasps, q_home):
    """Independent re-computation of the arm motion along a chosen path."""
    total = 0.0
    q_prev = q_home
    for u, v, g in zip(nodes[:-1], nodes[1:], grasps, strict=True):
        a, b = graph.nodes[u], graph.nodes[v]
        ia, ib = a.row(g), b.row(g)
        seq = [
            a.q_pregrasp[ia],
            a.q_grasp[ia],
            a.q_retract[ia],
            b.q_retract[ib],
            b.q_grasp[ib],
            b.q_pregrasp[ib],
        ]
        total += np.linalg.norm(seq[0] - q_prev)
        total += sum(np.linalg.norm(x - y) for x, y in zip(seq[:-1], seq[1:], strict=True))
        q_prev = seq[-1]
    return total + np.linalg.norm(q_home - q_prev)


def test_zero_regrasps_when_start_and_goal_share_a_grasp():
    rng = np.random.default_rng(0)
    nodes = [
        make_node("start", "start", [1, 2, 3], rng),
        make_node("goal", "goal", [3, 4], rng),
        make_node("p0@r0", "regrasp", [1, 4], rng),
    ]
    graph = RegraspGraph(nodes)
    path = graph.search(np.zeros(7))
    assert path.nodes == ("start", "goal")
    assert path.grasp_ids == (3,)
    assert path.regrasps == 0
    assert graph.second.number_of_edges() == 1 + 1 + 1  # start-goal:3, start-p0:1, goal-p0:4


def test_one_regrasp_when_start_and_goal_share_nothing():
    rng = np.random.default_rng(1)
    nodes = [
        make_node("start", "start", [1, 2], rng),
        make_node("goal", "goal", [7, 8], rng),
        make_node("p0@r0", "regrasp", [2, 7], rng),
        make_node("p1@r0", "regrasp", [1, 9], rng),
    ]
    graph = RegraspGraph(nodes)
    path = graph.search(np.zeros(7))
    assert path.nodes == ("start", "p0@r0", "goal")
    assert path.grasp_ids == (2, 7)
    assert path.regrasps == 1
    assert path.cost == pytest.approx(2 * REGRASP_COST + path.motion)


def test_no_path_returns_none():
    rng = np.random.default_rng(2)
    nodes = [
        make_node("start", "start", [1, 2], rng),
        make_node("goal", "goal", [7, 8], rng),
        make_node("p0@r0", "regrasp", [3, 4], rng),
    ]
    assert RegraspGraph(nodes).search(np.zeros(7)) is None


def test_grasp_choice_is_optimal_against_brute_force():
    rng = np.random.default_rng(3)
    for trial in range(5):
        nodes = [
            make_node("start", "start", rng.choice(12, 5, replace=False), rng),
            make_node("goal", "goal", rng.choice(np.arange(12, 24), 5, replace=False), rng),
            make_node(
                "a",
                "regrasp",
                np.r_[
                    rng.choice(12, 4, replace=False),
                    rng.choice(np.arange(12, 24), 4, replace=False),
                ],
                rng,
            ),
        ]
        graph = RegraspGraph(nodes)
        q_home = rng.normal(size=7)
        path = graph.search(q_home)
        assert path.nodes == ("start", "a", "goal"), trial
        s1 = np.intersect1d(nodes[0].grasp_ids, nodes[2].grasp_ids)
        s2 = np.intersect1d(nodes[2].grasp_ids, nodes[1].grasp_ids)
        best = min(
            path_motion(graph, path.nodes, (g1, g2), q_home) for g1, g2 in itertools.product(s1, s2)
        )
        assert path_motion(graph, path.nodes, path.grasp_ids, q_home) == pytest.approx(best)
        assert path.motion == pytest.approx(best)
