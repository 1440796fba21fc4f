"""Pictures of the two-layer regrasp graph (paper Figs. 7-8), headless (matplotlib Agg).

First layer (as the paper's Fig. 8(a)): one box per object pose (start, goal, and each
placement ``p<i>`` on regrasp spot ``s<j>``) with its feasible grasp count; an edge joins two
poses that share grasps, labelled with how many. The chosen path runs along the middle row
(start on the left, goal on the right, the placements it visits between them, in order), so
that it is drawn through exactly the nodes it visits; the other placements stand in one row
per regrasp spot above and below, and edges that would pass over a node are drawn as arcs.

Second layer: only the grasps of the chosen path: one column per visited pose with its grasp
count, one line per transfer labelled with the grasp used and how many grasps the two poses
share, and the regrasps (a change of grasp at a placement) marked.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Patch

if TYPE_CHECKING:
    from midlevel.regrasp_graph import GraphPath, RegraspGraph

__all__ = ["COLORS", "first_layer_layout", "plot_regrasp_graph"]

#: Colours of the pictures: start, goal, other placements, the chosen path.
COLORS = {"start": "#1f5fd6", "goal": "#d62828", "regrasp": "#f2c14e", "path": "#2a9d47"}
_EDGE = "#a0a0a0"
_SPOT = re.compile(r"@s(\d+)$")


def _spot(name: str) -> int:
    m = _SPOT.search(name)
    return int(m.group(1)) if m else 0


def first_layer_layout(graph: RegraspGraph, path: GraphPath | None) -> dict[str, np.ndarray]:
    """Node positions ``(2,)`` of the first layer: the path's nodes on ``y = 0`` from
    ``x = 0`` (start) to ``x = 1`` (goal) in path order; every other placement in a row of its
    regrasp spot (spot 0 at ``y = 1``, spot 1 at ``y = -1``, spot 2 at ``y = 2``, ...), spread
    over ``0.1 <= x <= 0.9`` in placement order."""
    names = list(graph.nodes)
    on = list(path.nodes) if path is not None else [graph.start, graph.goal]
    pos: dict[str, np.ndarray] = {}
    for i, n in enumerate(on):
        pos[n] = np.array([i / max(len(on) - 1, 1), 0.0])
    rows: dict[int, list[str]] = {}
    for n in names:
        if n not in pos:
            rows.setdefault(_spot(n), []).append(n)
    for spot, members in sorted(rows.items()):
        level = spot // 2 + 1
        y = level if spot % 2 == 0 else -level
        members.sort(key=lambda n: int(n[1:].split("@")[0]) if n[1:].split("@")[0].isdigit() else 0)
        k = len(members)
        for i, n in enumerate(members):
            x = 0.5 if k == 1 else 0.1 + 0.8 * i / (k - 1)
            pos[n] = np.array([x, float(y)])
    return pos


def _passes_over(a: np.ndarray, b: np.ndarray, pts: list[np.ndarray], r: float) -> bool:
    d = b - a
    L2 = float(d @ d)
    for p in pts:
        t = float(np.clip((p - a) @ d / max(L2, 1e-12), 0.0, 1.0))
        if 0.02 < t < 0.98 and np.linalg.norm(a + t * d - p) < r:
            return True
    return False


def plot_regrasp_graph(
    graph: RegraspGraph, path: GraphPath | None, out: str | os.PathLike, title: str = ""
) -> Path:
    """Draw the first layer and the path's part of the second layer (see the module
    docstring) into the PNG ``out`` (parent folders are created).

    Args:
        graph: a :class:`~midlevel.regrasp_graph.RegraspGraph`.
        path: its :class:`~midlevel.regrasp_graph.GraphPath` or ``None`` (no path found).
        out: PNG file to write.
        title: figure title.
    """
    matplotlib.use("Agg")

    pos = first_layer_layout(graph, path)
    ys = [p[1] for p in pos.values()]
    n_rows = int(max(ys) - min(ys)) + 1
    fig = plt.figure(figsize=(11, 2.2 + 1.3 * n_rows + 2.6))
    top = fig.add_axes((0.02, 2.6 / (2.2 + 1.3 * n_rows + 2.6), 0.96, 0.72 - 0.1))
    bottom = fig.add_axes((0.02, 0.02, 0.96, 2.3 / (2.2 + 1.3 * n_rows + 2.6)))
    path_pairs = set()
    if path is not None:
        path_pairs = {frozenset(e) for e in zip(path.nodes[:-1], path.nodes[1:], strict=True)}

    # ---- first layer -----------------------------------------------------------------------
    on_path = set(path.nodes) if path is not None else set()
    _draw_first_edges(top, graph, pos, path_pairs, on_path)
    _draw_first_nodes(top, graph, pos, on_path)
    _label_first_layer(top, pos, ys)

    # ---- second layer: the path's grasps -------------------------------------------------
    _draw_second_layer(bottom, graph, path)
    if title:
        fig.suptitle(title, fontsize=12, y=0.995)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _draw_first_edges(top, graph, pos: dict, path_pairs: set, on_path: set) -> None:
    """The first layer's edges on the axes ``top`` (the path's bold) and, near the path, the
    number of grasps each pair shares."""
    for u, v, data in graph.first.edges(data=True):
        hot = frozenset((u, v)) in path_pairs
        a, b = pos[u], pos[v]
        others = [pos[n] for n in pos if n not in (u, v)]
        rad = 0.0 if hot or not _passes_over(a, b, others, 0.08) else 0.3
        near = u in on_path or v in on_path
        top.add_patch(
            FancyArrowPatch(
                tuple(a),
                tuple(b),
                connectionstyle=f"arc3,rad={rad}",
                arrowstyle="-",
                color=COLORS["path"] if hot else _EDGE,
                lw=3.5 if hot else (0.9 if near else 0.6),
                alpha=1.0 if hot or near else 0.45,
                zorder=3 if hot else 1,
                shrinkA=14,
                shrinkB=14,
            )
        )
        if not (hot or near):
            continue  # counts of pairs off the path would only clutter the picture
        # the label: mid-edge on the path, else two thirds of the way from the path's node
        if hot or not near:
            t = 0.5
        else:
            t = 0.68 if u in on_path else 0.32
        bend = rad * np.array([(b - a)[1], -(b - a)[0]]) * 2 * t * (1 - t)
        mid = a + t * (b - a) + bend
        top.text(
            *mid,
            str(data["shared"]),
            fontsize=9 if hot else 6.5,
            fontweight="bold" if hot else "normal",
            color=COLORS["path"] if hot else "#555555",
            ha="center",
            va="center",
            zorder=4,
            bbox={"boxstyle": "round,pad=0.12", "fc": "white", "ec": "none", "alpha": 0.9},
        )


def _draw_first_nodes(top, graph, pos: dict, on_path: set) -> None:
    """The first layer's nodes on the axes ``top``: a box per object pose with its name and
    number of feasible grasps (framed when on the path)."""
    for n, data in graph.first.nodes(data=True):
        role = data["role"]
        face = COLORS[role]
        edge = COLORS["path"] if n in on_path else "black"
        top.scatter(
            *pos[n],
            s=900,
            marker="s",
            color=face,
            edgecolor=edge,
            linewidths=3 if n in on_path else 1,
            zorder=5,
        )
        top.annotate(
            f"{n}\n{data['grasps']}",
            pos[n],
            ha="center",
            va="center",
            fontsize=7,
            zorder=6,
            color="white" if role in ("start", "goal") else "black",
        )


def _label_first_layer(top, pos: dict, ys: list[float]) -> None:
    """The first layer's row labels (spots, path), limits, title and legend on ``top``."""
    for spot in sorted({_spot(n) for n in pos if "@s" in n}):
        level = spot // 2 + 1
        y = level if spot % 2 == 0 else -level
        if any(abs(p[1] - y) < 1e-9 for p in pos.values()):
            top.text(-0.07, y, f"spot {spot}", ha="right", va="center", fontsize=8, color="#444")
    top.text(-0.07, 0, "path", ha="right", va="center", fontsize=8, color=COLORS["path"])
    top.set_xlim(-0.16, 1.06)
    top.set_ylim(min(ys) - 0.5, max(ys) + 0.5)
    top.axis("off")
    top.set_title(
        "first layer: object poses (box: name, feasible grasps); an edge joins two poses that "
        "share grasps (count shown where a pose is on the path)",
        fontsize=10,
        pad=24,
    )
    top.legend(
        handles=[
            Patch(fc=COLORS["start"], ec="k", label="start pose"),
            Patch(fc=COLORS["goal"], ec="k", label="goal pose"),
            Patch(fc=COLORS["regrasp"], ec="k", label="placement p<i> on spot s<j>"),
            Line2D([], [], color=COLORS["path"], lw=3.5, label="chosen path"),
            Line2D([], [], color=_EDGE, lw=0.8, label="other pairs sharing grasps"),
        ],
        loc="lower center",
        bbox_to_anchor=(0.5, 1.0),
        ncol=5,
        fontsize=8,
        frameon=False,
    )


def _draw_second_layer(bottom, graph, path) -> None:
    """The second layer on the axes ``bottom``: the path's poses and the grasp of each
    transfer between them (or that there is no path)."""
    bottom.axis("off")
    if path is None:
        bottom.text(
            0.5, 0.5, "no path: the start and the goal share no chain of grasps", ha="center"
        )
    else:
        nodes = list(path.nodes)
        k = len(nodes)
        xs = np.linspace(0.0, 1.0, k)
        for i, n in enumerate(nodes):
            node = graph.nodes[n]
            role = node.role
            bottom.add_patch(
                plt.Rectangle(
                    (xs[i] - 0.06, -0.9), 0.12, 1.8, fc=COLORS[role], ec="k", alpha=0.25, zorder=1
                )
            )
            bottom.text(
                xs[i],
                1.05,
                f"{n}\n{len(node.grasp_ids)} grasps",
                ha="center",
                va="bottom",
                fontsize=8,
            )
        for i, g in enumerate(path.grasp_ids):
            u, v = nodes[i], nodes[i + 1]
            shared = graph.first.edges[u, v]["shared"] if graph.first.has_edge(u, v) else 0
            y = 0.35 if i % 2 == 0 else -0.35
            bottom.plot([xs[i], xs[i + 1]], [y, y], color=COLORS["path"], lw=3, zorder=3)
            bottom.scatter([xs[i], xs[i + 1]], [y, y], s=40, color=COLORS["path"], ec="k", zorder=4)
            bottom.text(
                (xs[i] + xs[i + 1]) / 2,
                y + 0.12,
                f"transfer {i + 1}: grasp {g}\n(one of {shared} shared)",
                ha="center",
                va="bottom",
                fontsize=8,
            )
        for i in range(1, k - 1):
            a, b = path.grasp_ids[i - 1], path.grasp_ids[i]
            bottom.plot(
                [xs[i], xs[i]], [0.35, -0.35] if i % 2 else [-0.35, 0.35], "k--", lw=1, zorder=2
            )
            bottom.text(
                xs[i] + 0.065,
                0.0,
                f"regrasp\n{a} -> {b}" if a != b else "place and\nregrasp",
                fontsize=7,
                va="center",
            )
        bottom.set_xlim(-0.1, 1.1)
        bottom.set_ylim(-1.0, 1.6)
    bottom.set_title(
        "second layer, the chosen path only: the grasp of each transfer (of the grasps the "
        "two poses share)",
        fontsize=10,
        y=0.93,
    )
