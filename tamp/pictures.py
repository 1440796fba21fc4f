"""Key-pose strips of a solved task (the style of the paper's Fig. 11, 13 and 14), headless.

:func:`action_strip` draws one small 3-D panel per key pose of an action: the robot from its
collision geometry at the key pose's configuration and jaw width, the moved object where it is
at that key pose, the other objects where they are during the action (those placed earlier at
their goals, the others at their starts), the obstacles and a patch of the table.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["action_strip", "robot_meshes"]

_BOX_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ],
    dtype=np.int64,
)  # fmt: skip
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)

_ROBOT = (0.62, 0.64, 0.70)
_HAND = (0.30, 0.32, 0.38)
_MOVED = (0.93, 0.55, 0.13)
_OTHER = (0.35, 0.60, 0.85)
_OBSTACLE = (0.62, 0.46, 0.34)
_TABLE = (0.85, 0.85, 0.80)
_PANELS_PER_ROW = 7


def _primitive(kind: str, params: tuple) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and faces of a box / sphere / cylinder / capsule collision primitive."""
    if kind == "box":
        return _CORNERS * np.asarray(params[:3], dtype=float), _BOX_FACES
    import trimesh

    if kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=1, radius=float(params[0]))
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=float(params[0]), height=2 * float(params[1]))
    elif kind == "capsule":
        m = trimesh.creation.capsule(height=2 * float(params[1]), radius=float(params[0]))
    else:
        return None
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def robot_meshes(robot, q: np.ndarray, width: float) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """The robot's collision geometry at ``q`` ``(n_arm,)`` and jaw ``width`` (m), in the world.

    Returns:
        ``(vertices (k, 3), faces (m, 3), is_hand)`` per geometry; ``is_hand`` marks the links
        moved by the jaw and the hand link.
    """
    poses = robot.geom_poses(np.asarray(q, dtype=float)[None], float(width))[0]
    hand_links = {"panda_hand", *getattr(robot, "jaw_link_names", ())}
    out = []
    for g, T in zip(robot.collision_geoms, poses, strict=True):
        if g.kind == "mesh" and g.vertices is not None and g.faces is not None:
            V, F = np.asarray(g.vertices, dtype=float), np.asarray(g.faces, dtype=np.int64)
        else:
            prim = _primitive(g.kind, tuple(g.params))
            if prim is None:
                continue
            V, F = prim
        W = V @ T[:3, :3].T + T[:3, 3]
        is_hand = g.link in hand_links or "finger" in g.link or g.link.endswith("hand")
        out.append((W, F, is_hand))
    return out


def _mesh(ax, V: np.ndarray, F: np.ndarray, color, alpha: float, edge: float = 0.0) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    coll = Poly3DCollection(
        V[F], facecolor=color, edgecolor=(0.1, 0.1, 0.1, edge), linewidths=0.1 if edge else 0.0
    )
    coll.set_alpha(alpha)
    ax.add_collection3d(coll)


def _scene_bounds(points: np.ndarray, pad: float = 0.05) -> tuple[np.ndarray, float]:
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    lo[2] = min(lo[2], 0.0)
    return (lo + hi) / 2.0, float(np.max(hi - lo)) / 2.0


def action_strip(
    world,
    actions: Sequence,
    index: int,
    out: str | os.PathLike,
    title: str = "",
    elev: float = 28.0,
    azim: float = -150.0,
) -> Path:
    """Draw the key poses of ``actions[index]`` as a strip of small 3-D panels into ``out`` (PNG).

    Args:
        world: the task's :class:`~tamp.world.World`.
        actions: the solved task's :class:`~tamp.solve.ActionResult` sequence (in plan order; the
            actions before ``index`` have put their objects at their goals).
        index: which action to draw.
        out: PNG file to write (parent folders are created).
        title: figure title.
        elev, azim: the camera of every panel, degrees.

    Returns:
        the written path.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    action = actions[index]
    name = action.object_name
    keys = list(action.plan.keyposes)
    placed = {a.object_name for a in actions[:index]}
    others = {}
    for n, spec in world.scene.objects.items():
        if n == name:
            continue
        T = spec.T_world_goal if n in placed else spec.T_world_start
        obj = world.objects[n]
        others[n] = (obj.vertices @ T[:3, :3].T + T[:3, 3], np.asarray(obj.faces))
    obstacles = []
    for o in world.scene.obstacles:
        model = world.obstacle_models[o.name]
        T = np.asarray(o.T_world_obstacle, dtype=float)
        obstacles.append((model.vertices @ T[:3, :3].T + T[:3, 3], np.asarray(model.faces)))
    moved = world.objects[name]

    # one view for every panel: the objects, obstacles and the hand at every key pose
    base = np.asarray(world.robot.T_world_base, dtype=float)[None, :3, 3]
    pts = [base] + [V for V, _ in others.values()] + [V for V, _ in obstacles]
    for k in keys:
        T = np.asarray(k.T_world_object)
        pts.append(moved.vertices @ T[:3, :3].T + T[:3, 3])
        pts.append(np.asarray(k.T_world_tcp)[None, :3, 3])
    center, r = _scene_bounds(np.concatenate(pts))
    r = max(r, 0.15)

    n = len(keys)
    cols = min(n, _PANELS_PER_ROW)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(2.3 * cols, 2.5 * rows + 0.4))
    for i, k in enumerate(keys):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        x0, x1 = center[0] - r, center[0] + r
        y0, y1 = center[1] - r, center[1] + r
        table = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        _mesh(ax, table, np.array([[0, 1, 2], [0, 2, 3]]), _TABLE, 0.5)
        for V, F in obstacles:
            _mesh(ax, V, F, _OBSTACLE, 0.45)
        for V, F in others.values():
            _mesh(ax, V, F, _OTHER, 0.8)
        T = np.asarray(k.T_world_object)
        _mesh(ax, moved.vertices @ T[:3, :3].T + T[:3, 3], np.asarray(moved.faces), _MOVED, 0.95)
        for V, F, is_hand in robot_meshes(world.robot, k.q, k.gripper_width):
            _mesh(ax, V, F, _HAND if is_hand else _ROBOT, 0.55 if is_hand else 0.25)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_zlim(max(center[2] - r, -0.02), max(center[2] - r, -0.02) + 2 * r)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
        ax.set_title(f"({i + 1}) {k.kind}\n{k.node}", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(out).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
    return path
