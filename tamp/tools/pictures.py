"""Key-pose strips of a solved task (the style of the paper's Figs. 9, 11, 13 and 14), headless.

:func:`action_strip` draws one panel per key pose of an action, zoomed on the hand and the
object so that the object can be recognised: the robot from its collision geometry at the key
pose's configuration and jaw width (the whole robot in a small inset), the moved object where
it is at that key pose, the other objects where they are during the action (those placed
earlier at their goals, the others at their starts), the obstacles and the table. Each panel
says what happens (:func:`tamp.tools.captions.keypose_caption`, e.g. "grasp item_2 at grasp 417
(jaw 40 mm)"), carries a scale bar, and an arrow shows the motion that follows (the approach
after a pregrasp, the jaw closing at a grasp and opening at a release, up after a lift, down
to a place), so that neighbouring key poses that look alike differ. A legend names the
colours.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import trimesh
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from lowlevel.robot import Robot
from midlevel.gripper import JAW_AXIS
from tamp.tools.captions import keypose_caption
from tamp.tools.view.geometry import box_mesh

if TYPE_CHECKING:
    from midlevel.objects import ObjectModel
    from tamp.core.world import World

__all__ = ["STRIP_COLORS", "action_strip", "robot_meshes"]

_ROBOT = (0.62, 0.64, 0.70)
_HAND = (0.30, 0.32, 0.38)
_MOVED = (0.93, 0.55, 0.13)
_OTHER = (0.35, 0.60, 0.85)
_OBSTACLE = (0.62, 0.46, 0.34)
_TABLE = (0.85, 0.85, 0.80)
_ARROW = (0.80, 0.10, 0.45)
_PANELS_PER_ROW = 5
#: The colours of the strips (r, g, b in 0..1), as the legend names them.
STRIP_COLORS = {
    "moved object": _MOVED,
    "other objects": _OTHER,
    "obstacles": _OBSTACLE,
    "robot": _ROBOT,
    "hand": _HAND,
    "table": _TABLE,
    "next motion": _ARROW,
}


def _primitive(kind: str, params: tuple) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and faces of a box / sphere / cylinder / capsule collision primitive."""
    if kind == "box":
        return box_mesh(params[:3])

    if kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=1, radius=float(params[0]))
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=float(params[0]), height=2 * float(params[1]))
    elif kind == "capsule":
        m = trimesh.creation.capsule(height=2 * float(params[1]), radius=float(params[0]))
    else:
        return None
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def robot_meshes(
    robot: Robot, q: np.ndarray, width: float
) -> list[tuple[np.ndarray, np.ndarray, bool]]:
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
    coll = Poly3DCollection(
        V[F], facecolor=color, edgecolor=(0.1, 0.1, 0.1, edge), linewidths=0.3 if edge else 0.0
    )
    coll.set_alpha(alpha)
    ax.add_collection3d(coll)


def _scene_bounds(points: np.ndarray, pad: float = 0.05) -> tuple[np.ndarray, float]:
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    lo[2] = min(lo[2], 0.0)
    return (lo + hi) / 2.0, float(np.max(hi - lo)) / 2.0


def _touches(V: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    return bool(np.all(V.max(axis=0) >= lo) and np.all(V.min(axis=0) <= hi))


def _nice_length(span: float) -> float:
    """A round scale bar length (m), at most a third of ``span`` (m)."""
    best = 0.01
    for L in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0):
        if L <= span / 3.0:
            best = L
    return best


def _arrow(ax, start: np.ndarray, vec: np.ndarray | Sequence[float]) -> None:
    ax.quiver(*start, *vec, color=_ARROW, linewidth=2.2, arrow_length_ratio=0.35, normalize=False)


def _motion_arrows(ax, kind: str, T_tcp: np.ndarray, width: float, r: float) -> None:
    """The motion that follows a key pose: approach (pregrasp), jaw closing (grasp), up (lift),
    down (lower), jaw opening (release)."""
    p = T_tcp[:3, 3]
    z = T_tcp[:3, 2]
    jaw = T_tcp[:3, :3] @ JAW_AXIS
    L = 0.35 * r
    if kind == "pregrasp":
        _arrow(ax, p - 1.6 * L * z, L * z)
    elif kind == "grasp":
        for s in (1.0, -1.0):
            _arrow(ax, p + s * (width / 2 + 0.6 * L) * jaw, -s * 0.5 * L * jaw)
    elif kind == "release":
        for s in (1.0, -1.0):
            _arrow(ax, p + s * (width / 2 + 0.1 * L) * jaw, s * 0.5 * L * jaw)
    elif kind == "lift":
        _arrow(ax, p + [0.0, 0.0, 0.3 * L], [0.0, 0.0, L])
    elif kind == "lower":
        _arrow(ax, p + [0.0, 0.0, 1.3 * L], [0.0, 0.0, -L])


def action_strip(
    world: World,
    actions: Sequence,
    index: int,
    out: str | os.PathLike,
    title: str = "",
    elev: float = 28.0,
    azim: float = -150.0,
) -> Path:
    """Draw the key poses of ``actions[index]`` as panels into ``out`` (PNG), zoomed on the
    hand and the object, with the whole robot as an inset, captions, scale bars, motion arrows
    and a colour legend (see the module docstring).

    Args:
        world: the task's :class:`~tamp.core.world.World`.
        actions: the solved task's :class:`~tamp.core.solve.SolvedAction` sequence (in plan order; the
            actions before ``index`` have put their objects at their goals).
        index: which action to draw.
        out: PNG file to write (parent folders are created).
        title: figure title.
        elev, azim: the camera of every panel, degrees.

    Returns:
        the written path.
    """
    matplotlib.use("Agg", force=True)

    action = actions[index]
    name = action.object_name
    keys = list(action.plan.keyposes)
    ctx = _strip_context(world, actions, index)
    n = len(keys)
    cols = min(n, _PANELS_PER_ROW)
    rows = -(-n // cols)
    pw, ph = 3.1, 3.35
    fig = plt.figure(figsize=(pw * cols, ph * rows + 0.9))
    fh = ph * rows + 0.9
    for i, k in enumerate(keys):
        row, col = divmod(i, cols)
        left = col * pw / (pw * cols)
        bottom = 1.0 - (0.55 + (row + 1) * ph) / fh
        height = (ph - 0.75) / fh
        rect = (left, bottom, pw / (pw * cols), height)
        _key_panel(fig, ctx, i, k, name, rect, cols, fh, elev, azim)
    _legend_and_title(fig, fh, title, name, n)
    path = Path(out).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)
    return path


@dataclass(frozen=True, eq=False)
class _StripContext:
    """What every panel of an action's strip draws besides its key pose: the robot, the moved
    object (and its radius about its centroid, m), the other objects where they are during the
    action and the obstacles (world vertices and faces each), and the inset's view (centre and
    radius, m)."""

    robot: Robot
    moved: ObjectModel
    obj_radius: float
    others: dict[str, tuple[np.ndarray, np.ndarray]]
    obstacles: list[tuple[np.ndarray, np.ndarray]]
    full_center: np.ndarray
    full_r: float


def _strip_context(world: World, actions: Sequence, index: int) -> _StripContext:
    """The :class:`_StripContext` of ``actions[index]``: the objects of the actions before it
    at their goals, the others at their starts."""
    robot = world.robot
    assert isinstance(robot, Robot), "a world's robot is a lowlevel.robot.Robot"
    action = actions[index]
    name = action.object_name
    keys = list(action.plan.keyposes)
    placed = {a.object_name for a in actions[:index]}
    others: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for n, spec in world.scene.objects.items():
        if n == name:
            continue
        T = spec.T_world_goal if n in placed else spec.T_world_start
        assert T is not None, f"{n}, placed by an earlier action, has a goal"
        obj = world.objects[n]
        others[n] = (obj.vertices @ T[:3, :3].T + T[:3, 3], np.asarray(obj.faces))
    obstacles = []
    for o in world.scene.obstacles:
        model = world.obstacle_models[o.name]
        T = np.asarray(o.T_world_obstacle, dtype=float)
        obstacles.append((model.vertices @ T[:3, :3].T + T[:3, 3], np.asarray(model.faces)))
    moved = world.objects[name]
    obj_radius = float(np.max(np.linalg.norm(moved.vertices - moved.vertices.mean(axis=0), axis=1)))

    # the inset's view: the objects, obstacles, the robot base and the hand at every key pose
    base = np.asarray(robot.T_world_base, dtype=float)[None, :3, 3]
    pts = [base] + [V for V, _ in others.values()] + [V for V, _ in obstacles]
    for k in keys:
        T = np.asarray(k.T_world_object)
        pts.append(moved.vertices @ T[:3, :3].T + T[:3, 3])
        pts.append(np.asarray(k.T_world_tcp)[None, :3, 3])
    all_pts = np.concatenate(pts)
    full_center, full_r = _scene_bounds(np.concatenate([all_pts, base + [0, 0, 0.9]]))
    return _StripContext(robot, moved, obj_radius, others, obstacles, full_center, full_r)


def _key_panel(
    fig, ctx: _StripContext, i: int, k, name: str, rect, cols: int, fh: float, elev, azim
) -> None:
    """Panel ``i`` of key pose ``k`` in ``rect`` ``(left, bottom, width, height)`` (figure
    fractions, ``cols`` panels a row; the figure ``fh`` inches high): the zoomed view, its
    caption and the inset."""
    left, bottom, _, height = rect
    kind = str(getattr(k.kind, "value", k.kind))
    T_obj = np.asarray(k.T_world_object, dtype=float)
    V_obj = ctx.moved.vertices @ T_obj[:3, :3].T + T_obj[:3, 3]
    _zoomed_view(fig, ctx, k, kind, V_obj, rect, elev, azim)
    caption = keypose_caption(kind, name, k.node, int(k.grasp_id), float(k.gripper_width))
    fig.text(
        left + 0.5 / cols,
        bottom + height + 0.02 / fh,
        f"({i + 1}) {kind}\n" + "\n".join(textwrap.wrap(caption, 36)),
        ha="center",
        va="bottom",
        fontsize=8,
    )
    _inset_view(fig, ctx, k, V_obj, rect, cols, elev, azim)


def _zoomed_view(fig, ctx: _StripContext, k, kind: str, V_obj, rect, elev, azim) -> None:
    """The panel's main axes: the object and the hand at key pose ``k`` (the moved object at
    ``V_obj``), what is near them, the motion arrow and a scale bar."""
    left, bottom, width, height = rect
    T_tcp = np.asarray(k.T_world_tcp, dtype=float)
    # zoom: the object and the hand
    c_obj = V_obj.mean(axis=0)
    gap = float(np.linalg.norm(T_tcp[:3, 3] - c_obj))
    r = max(0.07, 2.2 * ctx.obj_radius, 0.6 * gap + 1.3 * ctx.obj_radius)
    center = (c_obj + T_tcp[:3, 3]) / 2.0 if gap < 0.3 else c_obj
    lo, hi = center - r, center + r
    zlo = max(lo[2], -0.02)
    ax = fig.add_axes([left, bottom, width, height], projection="3d", computed_zorder=False)
    tz = 0.0
    table = np.array(
        [[lo[0], lo[1], tz], [hi[0], lo[1], tz], [hi[0], hi[1], tz], [lo[0], hi[1], tz]]
    )
    _mesh(ax, table, np.array([[0, 1, 2], [0, 2, 3]]), _TABLE, 0.6)
    for V, F in ctx.obstacles:
        if _touches(V, lo, hi):
            _mesh(ax, V, F, _OBSTACLE, 0.45)
    for V, F in ctx.others.values():
        if _touches(V, lo, hi):
            _mesh(ax, V, F, _OTHER, 0.85, edge=0.5)
    for V, F, is_hand in robot_meshes(ctx.robot, k.q, k.gripper_width):
        if _touches(V, lo, hi):
            _mesh(ax, V, F, _HAND if is_hand else _ROBOT, 0.35 if is_hand else 0.15)
    # drawn last: the object stays recognisable through the translucent hand
    _mesh(ax, V_obj, np.asarray(ctx.moved.faces), _MOVED, 0.95, edge=0.8)
    _motion_arrows(ax, kind, T_tcp, float(k.gripper_width), r)
    # scale bar along x on the table, at the panel's near corner
    L = _nice_length(2 * r)
    p0 = np.array([lo[0] + 0.1 * r, lo[1] + 0.1 * r, tz + 0.001])
    ax.plot([p0[0], p0[0]], [p0[1], p0[1] + L], [p0[2], p0[2]], color="k", lw=2.5)
    ax.text(p0[0] - 0.12 * r, p0[1] + L / 2, p0[2], f"{100 * L:g} cm", fontsize=7, ha="center")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(zlo, zlo + 2 * r)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def _inset_view(fig, ctx: _StripContext, k, V_obj, rect, cols: int, elev, azim) -> None:
    """The whole robot at key pose ``k``, small, in the panel's corner."""
    left, bottom, _, height = rect
    inset = fig.add_axes(
        [left, bottom + 0.7 * height, 0.3 / cols, 0.3 * height],
        projection="3d",
    )
    inset.set_facecolor((1.0, 1.0, 1.0, 0.0))
    for V, F, is_hand in robot_meshes(ctx.robot, k.q, k.gripper_width):
        _mesh(inset, V, F, _HAND if is_hand else _ROBOT, 0.6)
    _mesh(inset, V_obj, np.asarray(ctx.moved.faces), _MOVED, 1.0)
    c, r = ctx.full_center, ctx.full_r
    inset.set_xlim(c[0] - r, c[0] + r)
    inset.set_ylim(c[1] - r, c[1] + r)
    inset.set_zlim(0.0, 2 * r)
    inset.set_box_aspect((1, 1, 1))
    inset.view_init(elev=elev, azim=azim)
    inset.set_axis_off()


def _legend_and_title(fig, fh: float, title: str, name: str, n: int) -> None:
    """The colour legend and the figure title (the figure ``fh`` inches high)."""
    handles = [
        Patch(fc=c, ec="k", label=label)
        for label, c in STRIP_COLORS.items()
        if label != "next motion"
    ] + [Line2D([], [], color=_ARROW, lw=2.2, marker=">", label="the motion that follows")]
    fig.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, 1.0 - 0.32 / fh), ncol=7,
        fontsize=8, frameon=False,
    )  # fmt: skip
    fig.text(
        0.5,
        1.0 - 0.04 / fh,
        (title + ": " if title else "")
        + f"{name}, {n} key poses (panels zoomed on the hand and the object; inset: the whole "
        "robot)",
        ha="center",
        va="top",
        fontsize=10,
    )
