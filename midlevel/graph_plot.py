"""Pictures of the two-layer regrasp graph (paper Fig. 9), headless (matplotlib Agg)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["plot_regrasp_graph"]

_COLORS = {"start": "#1f5fd6", "goal": "#d62828", "regrasp": "#f2c14e"}


def _layout(graph) -> dict[str, np.ndarray]:
    """First-layer node positions: start left, goal right, regrasp placements on a circle."""
    names = list(graph.nodes)
    regrasp = [n for n in names if graph.nodes[n].role == "regrasp"]
    pos = {graph.start: np.array([-1.6, 0.0]), graph.goal: np.array([1.6, 0.0])}
    for i, n in enumerate(regrasp):
        a = 2 * np.pi * i / max(len(regrasp), 1) + np.pi / 2
        pos[n] = np.array([np.cos(a), np.sin(a)])
    return pos


def plot_regrasp_graph(graph, path, out: str | os.PathLike, title: str = "") -> Path:
    """Draw the first layer (placements joined by shared grasps) and the second layer (one
    small node per feasible grasp, one segment per shared grasp) side by side; start blue,
    goal red, intermediate placements yellow, the found path highlighted in green.

    Args:
        graph: a :class:`~midlevel.regrasp_graph.RegraspGraph`.
        path: its :class:`~midlevel.regrasp_graph.GraphPath` or ``None``.
        out: PNG file to write (parent folders are created).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = _layout(graph)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 6.2))
    on_path = set()
    if path is not None:
        on_path = {frozenset(e) for e in zip(path.nodes[:-1], path.nodes[1:], strict=True)}
    # first layer
    for u, v, data in graph.first.edges(data=True):
        hot = frozenset((u, v)) in on_path
        ax1.plot(
            [pos[u][0], pos[v][0]],
            [pos[u][1], pos[v][1]],
            color="#2a9d47" if hot else "#bbbbbb",
            lw=3.0 if hot else 0.6 + 0.02 * min(data["shared"], 60),
            zorder=2 if hot else 1,
        )
    for n, data in graph.first.nodes(data=True):
        role = data["role"]
        ax1.scatter(*pos[n], s=420, marker="s", color=_COLORS[role], edgecolor="k", zorder=3)
        ax1.annotate(
            f"{n}\n{data['grasps']}", pos[n], ha="center", va="center", fontsize=6, zorder=4
        )
    ax1.set_title("first layer: placements (rectangles), shared grasps (edges)")
    # second layer: grasp nodes on a small ring around their placement
    gpos = {}
    for n, node in graph.nodes.items():
        k = len(node.grasp_ids)
        ang = 2 * np.pi * np.arange(k) / max(k, 1)
        ring = 0.22 if node.role == "regrasp" else 0.35
        for g, a in zip(node.grasp_ids, ang, strict=True):
            gpos[(n, int(g))] = pos[n] + ring * np.array([np.cos(a), np.sin(a)])
    path_edges = set()
    if path is not None:
        for u, v, g in zip(path.nodes[:-1], path.nodes[1:], path.grasp_ids, strict=True):
            path_edges.add(frozenset(((u, g), (v, g))))
    segs = [
        (gpos[a], gpos[b]) for a, b in graph.second.edges() if frozenset((a, b)) not in path_edges
    ]
    if segs:
        from matplotlib.collections import LineCollection

        ax2.add_collection(LineCollection(segs, colors="#999999", linewidths=0.15, alpha=0.5))
    for e in path_edges:
        a, b = tuple(e)
        ax2.plot([gpos[a][0], gpos[b][0]], [gpos[a][1], gpos[b][1]], color="#2a9d47", lw=2.5)
    for n, node in graph.nodes.items():
        pts = np.array([gpos[(n, int(g))] for g in node.grasp_ids]).reshape(-1, 2)
        if len(pts):
            ax2.scatter(
                pts[:, 0], pts[:, 1], s=6, color=_COLORS[node.role], edgecolor="k", linewidths=0.2
            )
    ax2.set_title("second layer: grasps (circles), one segment per shared grasp")
    for ax in (ax1, ax2):
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_xlim(-2.2, 2.2)
        ax.set_ylim(-1.5, 1.5)
    if title:
        fig.suptitle(title)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return out
