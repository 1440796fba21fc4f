"""The regrasp graph picture: the path drawn through exactly the nodes it visits, the legend's
colours in the image, the second layer without the grasps off the path."""

import numpy as np
import pytest
from PIL import Image

from midlevel.graph_plot import COLORS, first_layer_layout, plot_regrasp_graph
from midlevel.regrasp_graph import RegraspGraph
from tests.midlevel.test_regrasp_graph import make_node


def _graph():
    rng = np.random.default_rng(3)
    nodes = [
        make_node("start", "start", [1, 2, 3], rng),
        make_node("goal", "goal", [7, 8], rng),
        make_node("p0@s0", "regrasp", [2, 5], rng),
        make_node("p1@s0", "regrasp", [5, 7], rng),
        make_node("p2@s0", "regrasp", [1, 3, 8, 9], rng),  # start -> p2 -> goal is shorter
        make_node("p0@s1", "regrasp", [3, 7], rng),
        make_node("p1@s1", "regrasp", [9], rng),
    ]
    graph = RegraspGraph(nodes)
    return graph, graph.search(np.zeros(7))


def _distance_to_segment(p, a, b):
    d = b - a
    t = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
    return float(np.linalg.norm(a + t * d - p))


def test_the_path_runs_through_the_nodes_it_visits_only():
    graph, path = _graph()
    assert path is not None and path.regrasps == 1
    pos = first_layer_layout(graph, path)
    assert set(pos) == set(graph.nodes)
    xs = [pos[n][0] for n in path.nodes]
    assert all(pos[n][1] == 0.0 for n in path.nodes) and xs == sorted(xs)
    assert xs[0] == 0.0 and xs[-1] == 1.0
    others = [n for n in graph.nodes if n not in path.nodes]
    for a, b in zip(path.nodes[:-1], path.nodes[1:], strict=True):
        for n in others:
            assert _distance_to_segment(pos[n], pos[a], pos[b]) > 0.5
    # placements off the path sit in one row per regrasp spot
    assert {pos[n][1] for n in others if n.endswith("@s0")} == {1.0}
    assert {pos[n][1] for n in others if n.endswith("@s1")} == {-1.0}


def _has_colour(img: np.ndarray, hex_color: str, tol: int = 12, at_least: int = 30) -> bool:
    rgb = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.abs(img[..., :3].astype(int) - rgb).max(axis=2) <= tol)) >= at_least


@pytest.mark.slow
def test_picture_shows_start_goal_path_colours(tmp_path):
    graph, path = _graph()
    out = plot_regrasp_graph(graph, path, tmp_path / "g" / "graph.png", title="test")
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[1] >= 1000 and img.shape[0] >= 600
    for role in ("start", "goal", "regrasp", "path"):
        assert _has_colour(img, COLORS[role]), role
    # no path: still a picture, without the path colour
    out2 = plot_regrasp_graph(graph, None, tmp_path / "none.png")
    img2 = np.asarray(Image.open(out2).convert("RGB"))
    assert not _has_colour(img2, COLORS["path"], at_least=400)
    assert _has_colour(img, COLORS["path"], at_least=400)
