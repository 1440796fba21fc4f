"""Pictures of grasps and placements (the paper's Fig. 4 and Fig. 5), as PNG files.

Every picture has a colour legend, a scale bar instead of overlapping tick labels, and a
caption that says what each number is: a grasp's quality (force-closure margin in ``[0, 1]``,
:attr:`~midlevel.grasps.GraspSet.quality`), a placement's drop probability (how likely the
object, dropped in a random orientation, comes to rest that way), its stability margin (mm
from the centre of mass's projection to the nearest edge of the support polygon) and its
accessible grasp count.

The pictures are drawn with matplotlib's headless Agg backend (selected as each picture is
drawn), so they need no display.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from lowlevel.collision import geometry_local_aabb, halfspace_parameters
from lowlevel.transform import transform_points

if TYPE_CHECKING:
    import trimesh

    from lowlevel.collision import CollisionScene
    from midlevel.grasps import GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel
    from midlevel.placements import Placement

__all__ = ["QUALITY_COLORS", "OBJECT_COLOR", "plot_grasps", "plot_placements"]

#: Grasp segments by quality: (lowest quality, label, colour).
QUALITY_COLORS = (
    (0.0, "quality < 0.33", (0.85, 0.25, 0.20)),
    (0.33, "quality 0.33-0.66", (0.95, 0.60, 0.05)),
    (0.66, "quality >= 0.66", (0.10, 0.60, 0.25)),
)
#: The object's colour.
OBJECT_COLOR = (0.55, 0.70, 0.90)
_TABLE = (0.85, 0.80, 0.70)
_OBSTACLE = (0.50, 0.50, 0.50)


def _pick(n: int, max_items: int | None) -> np.ndarray:
    """Evenly spread indices (deterministic) when there are more than ``max_items``."""
    if max_items is None or n <= max_items:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_items).round().astype(np.int64))


def _draw_mesh(ax, vertices: np.ndarray, faces: np.ndarray, color, alpha: float) -> None:
    coll = Poly3DCollection(
        vertices[faces], facecolor=color, edgecolor=(0.2, 0.2, 0.2, 0.15), linewidths=0.2
    )
    coll.set_alpha(alpha)
    ax.add_collection3d(coll)


def _quality_colors(quality: np.ndarray) -> list:
    out = []
    for q in np.asarray(quality, dtype=float):
        color = QUALITY_COLORS[0][2]
        for lo, _, c in QUALITY_COLORS:
            if q >= lo:
                color = c
        out.append(color)
    return out


def _draw_grasps(
    ax, contacts: np.ndarray, T_tcp: np.ndarray | None, axis_len: float, quality=None
) -> None:
    """Segments ``(n, 2, 3)`` between the contacts (coloured by ``quality`` ``(n,)``), and xyz
    axes at the TCPs ``(n, 4, 4)``."""
    if len(contacts) == 0:
        return
    colors = "tab:orange" if quality is None else _quality_colors(quality)
    ax.add_collection3d(Line3DCollection(contacts, colors=colors, linewidths=0.9))
    if T_tcp is None:
        return
    origin = T_tcp[:, :3, 3]
    for k, color in enumerate(("red", "green", "blue")):
        tips = origin + axis_len * T_tcp[:, :3, k]
        ax.add_collection3d(
            Line3DCollection(np.stack([origin, tips], axis=1), colors=color, linewidths=0.6)
        )


def _nice_length(span: float) -> float:
    """A round length (m) of at most a third of ``span``."""
    best = 0.001
    for L in (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0):
        if L <= span / 3.0:
            best = L
    return best


def _equal_axes(ax, points: np.ndarray) -> None:
    """Equal scales on x, y and z around ``points`` ``(n, 3)``; no ticks (they overlap in
    small panels) but a scale bar along x at the bottom front."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, r = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0, 1e-3)
    ax.set_xlim(center[0] - r, center[0] + r)
    ax.set_ylim(center[1] - r, center[1] + r)
    ax.set_zlim(center[2] - r, center[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    L = _nice_length(2 * r)
    x0, y0, z0 = center[0] - 0.9 * r, center[1] - 0.9 * r, center[2] - r
    ax.plot([x0, x0 + L], [y0, y0], [z0, z0], color="k", lw=2.5)
    label = f"{1000 * L:g} mm" if L < 0.01 else f"{100 * L:g} cm"
    ax.text(x0 + L / 2, y0, z0 - 0.08 * r, label, fontsize=7, ha="center", va="top")


def _save(fig, path: str | os.PathLike) -> Path:
    out = Path(path).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, format="png")
    return out


_BOX_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ]
)  # fmt: skip


def _box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def _obstacle_meshes(obstacles) -> list[tuple[np.ndarray, np.ndarray]]:
    """World-frame ``(vertices, faces)`` pairs to draw for the ``obstacles`` argument."""
    if obstacles is None:
        return []
    if hasattr(obstacles, "names") and hasattr(obstacles, "body"):  # a CollisionScene
        out = []
        for name in obstacles.names:
            body = obstacles.body(name)
            if halfspace_parameters(body.geometry) is not None:
                continue
            lo, hi = geometry_local_aabb(body.geometry)
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                continue
            verts = transform_points(np.asarray(body.T_world_body), _box_vertices(lo, hi))
            out.append((verts, _BOX_FACES))
        return out
    out = []
    for item in obstacles:
        if isinstance(item, tuple | list):
            out.append((np.asarray(item[0], float), np.asarray(item[1], np.int64)))
        else:
            out.append((np.asarray(item.vertices, float), np.asarray(item.faces, np.int64)))
    return out


def _legend(fig, items, y: float) -> None:
    handles = [
        Line2D([], [], color=c, lw=2, label=label)
        if kind == "line"
        else Patch(fc=c, ec="k", label=label)
        for label, c, kind in items
    ]
    fig.legend(
        handles=handles,
        loc="center",
        bbox_to_anchor=(0.5, y),
        ncol=min(len(handles), 4),
        fontsize=8,
        frameon=False,
    )


def plot_grasps(
    obj: ObjectModel,
    grasps: GraspSet,
    gripper: Gripper | None,
    path: str | os.PathLike,
    max_grasps: int = 200,
) -> Path:
    """Draw ``obj`` with its grasps (paper Fig. 4): each grasp is the segment between its two
    contacts plus a small xyz frame (red, green, blue) at the TCP.

    Args:
        obj: an :class:`~midlevel.objects.ObjectModel`.
        grasps: its :class:`~midlevel.grasps.GraspSet` (object frame).
        gripper: the gripper (only used to scale the TCP frames to its finger length), or
            ``None``.
        path: PNG file to write; parent directories are created.
        max_grasps: at most this many grasps are drawn, spread evenly over the set.

    Returns:
        The path written.
    """
    matplotlib.use("Agg", force=True)
    V = np.asarray(obj.mesh.vertices, dtype=np.float64)
    F = np.asarray(obj.mesh.faces, dtype=np.int64)
    size = float(np.max(np.ptp(V, axis=0)))
    axis_len = 0.1 * size if gripper is None else max(0.5 * gripper.finger_length, 0.05 * size)
    idx = _pick(len(grasps), max_grasps)
    fig = plt.figure(figsize=(6, 6.4))
    try:
        ax = fig.add_axes((0.0, 0.16, 1.0, 0.76), projection="3d")
        _draw_mesh(ax, V, F, OBJECT_COLOR, 0.35)
        _draw_grasps(
            ax, grasps.contacts[idx], grasps.T_object_tcp[idx], axis_len, grasps.quality[idx]
        )
        _equal_axes(ax, V)
        name = getattr(obj, "name", "object")
        fig.suptitle(
            f"{name}: {len(grasps)} force-closure grasps ({len(idx)} drawn), "
            f"{getattr(gripper, 'name', 'gripper')}, mu {grasps.mu:g}",
            fontsize=10,
        )
        _legend(fig, [(label, c, "line") for _, label, c in QUALITY_COLORS] + [
            ("TCP x", "red", "line"), ("TCP y: jaw closing", "green", "line"),
            ("TCP z: approach", "blue", "line"), ("object", OBJECT_COLOR, "patch"),
        ], 0.10)  # fmt: skip
        fig.text(
            0.5,
            0.015,
            "each grasp: a segment between its two contacts, coloured by its quality (the "
            "force-closure margin, 0..1),\nand the TCP frame of the hand at the grasp",
            ha="center",
            fontsize=8,
        )
        return _save(fig, path)
    finally:
        plt.close(fig)


def plot_placements(
    obj: ObjectModel,
    placements: Sequence[Placement],
    grasps: GraspSet,
    path: str | os.PathLike,
    obstacles: CollisionScene
    | Sequence[tuple[np.ndarray, np.ndarray] | trimesh.Trimesh]
    | None = None,
    max_grasps: int = 150,
) -> Path:
    """Draw the placements side by side (paper Fig. 5), each with its accessible grasps as
    contact segments, the table as a light square and obstacles in grey.

    Args:
        obj: the object.
        placements: :class:`~midlevel.placements.Placement` list (world frame).
        grasps: the :class:`~midlevel.grasps.GraspSet` the ``grasp_ids`` index.
        path: PNG file to write; parent directories are created.
        obstacles: world-frame obstacles: a :class:`~lowlevel.collision.CollisionScene` (boxes
            are drawn as boxes, meshes as their bounding boxes since fcl keeps no triangles,
            half-spaces are skipped), or a sequence of ``(vertices (n, 3), faces (m, 3))``
            pairs or of objects with ``vertices``/``faces`` (trimesh meshes).
        max_grasps: at most this many grasps per placement are drawn.

    Returns:
        The path written.
    """
    matplotlib.use("Agg", force=True)
    V = np.asarray(obj.mesh.vertices, dtype=np.float64)
    F = np.asarray(obj.mesh.faces, dtype=np.int64)
    meshes = _obstacle_meshes(obstacles)
    n = max(len(placements), 1)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    pw, ph, head, foot = 3.6, 3.7, 0.6, 1.0
    fh = ph * rows + head + foot
    fig = plt.figure(figsize=(pw * cols, fh))
    try:
        for i, placement in enumerate(placements):
            r, c = divmod(i, cols)
            ax = fig.add_axes(
                (c / cols, (foot + (rows - 1 - r) * ph) / fh, 1.0 / cols, (ph - 0.55) / fh),
                projection="3d",
            )
            _draw_placement(ax, placement, V, F, meshes, grasps, max_grasps)
            fig.text(
                (c + 0.5) / cols,
                (foot + (rows - r) * ph - 0.5) / fh,
                f"placement #{i}: drop probability {placement.drop_probability:.2f}\n"
                f"margin {1000 * placement.margin:.1f} mm, {len(placement.grasp_ids)} "
                "accessible grasps",
                ha="center",
                va="bottom",
                fontsize=8,
            )
        fig.suptitle(
            f"{getattr(obj, 'name', 'object')}: {len(placements)} stable placements on the table",
            fontsize=10,
        )
        items = [(label, col, "line") for _, label, col in QUALITY_COLORS]
        items += [("object", OBJECT_COLOR, "patch"), ("table", _TABLE, "patch")]
        if meshes:
            items.append(("obstacles", _OBSTACLE, "patch"))
        _legend(fig, items, (foot - 0.3) / fh)
        fig.text(
            0.5,
            0.08 / fh,
            "drop probability: how likely the object, dropped in a random orientation, comes to "
            "rest this way; margin: from the centre of mass's\nprojection to the nearest edge "
            "of the support polygon; accessible grasps: the grasps whose hand clears the table "
            "and obstacles here (segments: their contacts)",
            ha="center",
            va="bottom",
            fontsize=7.5,
        )
        return _save(fig, path)
    finally:
        plt.close(fig)


def _draw_placement(ax, placement, V: np.ndarray, F: np.ndarray, meshes, grasps,
                    max_grasps: int) -> None:  # fmt: skip
    """One panel of :func:`plot_placements` on the 3-D axes ``ax``: the object ``(V, F)``
    (object frame) in ``placement``, the obstacle ``meshes``, the table under them and up to
    ``max_grasps`` of the placement's accessible grasps as contact segments."""
    T = np.asarray(placement.T_world_object, dtype=np.float64)
    Vw = transform_points(T, V)
    pts = [Vw]
    for mv, mf in meshes:
        _draw_mesh(ax, mv, mf, _OBSTACLE, 0.6)
        pts.append(mv)
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.2 * float(np.max(hi - lo))
    table = np.array(
        [
            [lo[0] - pad, lo[1] - pad, 0.0],
            [hi[0] + pad, lo[1] - pad, 0.0],
            [hi[0] + pad, hi[1] + pad, 0.0],
            [lo[0] - pad, hi[1] + pad, 0.0],
        ]
    )
    _draw_mesh(ax, table, np.array([[0, 1, 2], [0, 2, 3]]), _TABLE, 0.3)
    _draw_mesh(ax, Vw, F, OBJECT_COLOR, 0.45)
    ids = np.asarray(placement.grasp_ids, dtype=np.int64)
    ids = ids[_pick(len(ids), max_grasps)]
    if len(ids):
        cts = grasps.contacts[ids].reshape(-1, 3)
        _draw_grasps(ax, transform_points(T, cts).reshape(-1, 2, 3), None, 0.0, grasps.quality[ids])
    _equal_axes(ax, np.vstack([allp, table]))
