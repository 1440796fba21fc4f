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


def _regrasp_node(name, grasp_ids, rng, placement_index, q_retract=None):
    node = make_node(name, "regrasp", grasp_ids, rng)
    if q_retract is None:
        return node
    return NodeGrasps(
        name=node.name,
        role=node.role,
        T_world_object=node.T_world_object,
        backward=node.backward,
        grasp_ids=node.grasp_ids,
        q_pregrasp=node.q_pregrasp,
        q_grasp=node.q_grasp,
        q_retract=np.tile(q_retract, (len(node), 1)),
        T_world_tcp=node.T_world_tcp,
        placement_index=placement_index,
    )


def test_a_robust_intermediate_placement_is_preferred_to_a_fragile_one_with_less_motion():
    """Start and goal share no grasp; two placements each join them in one regrasp. The
    fragile one (placement 0) is much closer in joint space to the start and goal, so by
    motion alone it wins (as it does with every placement robust); with its fragility the
    robust one (placement 1) is chosen, still with one regrasp."""
    rng = np.random.default_rng(5)
    start = make_node("start", "start", [1, 2], rng)
    goal = make_node("goal", "goal", [7, 8], rng)
    q_near = np.mean([start.q_retract[0], goal.q_retract[0]], axis=0)
    fragile = _regrasp_node("p0@s0", [1, 7], rng, 0, q_retract=q_near)
    robust = _regrasp_node("p1@s0", [2, 8], rng, 1, q_retract=q_near + 50.0)
    nodes = [start, goal, fragile, robust]
    by_motion = RegraspGraph(nodes).search(np.zeros(7))
    assert by_motion.nodes == ("start", "p0@s0", "goal") and by_motion.fragility == 0.0
    graph = RegraspGraph(nodes, fragility=[0.6, 0.0])
    path = graph.search(np.zeros(7))
    assert path.nodes == ("start", "p1@s0", "goal")
    assert path.regrasps == 1 and path.fragility == 0.0
    assert path.motion > by_motion.motion + 50.0


def test_a_fragile_placement_is_used_when_it_is_the_only_way_and_fewest_regrasps_win():
    """The fragile placement 0 joins start and goal in one regrasp; the robust placements 1
    and 2 need two. Fewest regrasps come first, so the fragile placement is used (and its
    fragility is reported); without it, the robust two-regrasp path is found."""
    rng = np.random.default_rng(6)
    start = make_node("start", "start", [1, 2], rng)
    goal = make_node("goal", "goal", [7, 8], rng)
    fragile = _regrasp_node("p0@s0", [1, 7], rng, 0, q_retract=np.zeros(7))
    robust_a = _regrasp_node("p1@s0", [2, 5], rng, 1, q_retract=np.zeros(7))
    robust_b = _regrasp_node("p2@s0", [5, 8], rng, 2, q_retract=np.zeros(7))
    fragility = [0.9, 0.0, 0.0]
    path = RegraspGraph([start, goal, fragile, robust_a, robust_b], fragility).search(np.zeros(7))
    assert path.nodes == ("start", "p0@s0", "goal")
    assert path.regrasps == 1 and path.fragility == pytest.approx(0.9)
    path = RegraspGraph([start, goal, robust_a, robust_b], fragility).search(np.zeros(7))
    assert path.nodes == ("start", "p1@s0", "p2@s0", "goal")
    assert path.regrasps == 2 and path.fragility == 0.0


def test_among_fragile_placements_the_least_fragile_is_used():
    rng = np.random.default_rng(8)
    start = make_node("start", "start", [1, 2], rng)
    goal = make_node("goal", "goal", [7, 8], rng)
    a = _regrasp_node("p0@s0", [1, 7], rng, 0, q_retract=np.zeros(7))
    b = _regrasp_node("p1@s0", [2, 8], rng, 1, q_retract=np.full(7, 30.0))
    path = RegraspGraph([start, goal, a, b], [0.8, 0.3]).search(np.zeros(7))
    assert path.nodes == ("start", "p1@s0", "goal") and path.fragility == pytest.approx(0.3)
    with pytest.raises(ValueError, match="fragilit"):
        RegraspGraph([start, goal, a, b], [0.8, 1.5])


def test_grasp_costs_make_the_choice_prefer_robust_grasps():
    """Start and goal share grasps 0..5; the motion alone picks one of them. Given a grasp
    cost of ``w * (1 - robustness)``, the choice is the brute-force minimum of motion plus
    cost: with a large weight the most robust shared grasp, with none the motion's choice."""
    rng = np.random.default_rng(7)
    nodes = [
        make_node("start", "start", range(6), rng),
        make_node("goal", "goal", range(6), rng),
    ]
    q_home = rng.normal(size=7)
    plain_graph = RegraspGraph(nodes)
    plain = plain_graph.search(q_home)
    names = ("start", "goal")
    robustness = np.full(6, 0.25)
    robustness[(plain.grasp_ids[0] + 3) % 6] = 1.0  # a robust grasp the motion does not pick
    for weight in (0.0, 0.5, 100.0):
        cost = weight * (1.0 - robustness)
        path = RegraspGraph(nodes, None, cost).search(q_home)
        best = min(range(6), key=lambda g: path_motion(plain_graph, names, (g,), q_home) + cost[g])
        assert path.grasp_ids == (best,)
        if weight == 0.0:
            assert path.grasp_ids == plain.grasp_ids
        if weight == 100.0:
            assert robustness[path.grasp_ids[0]] == 1.0
    with pytest.raises(ValueError, match="grasp costs"):
        RegraspGraph(nodes, None, np.full(6, -1.0))
