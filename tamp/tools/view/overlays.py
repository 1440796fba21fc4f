"""The viewer's grasp and placement layers, from the mid-level planners (through the result
cache): the grasps accessible in each placement an action visits, drawn as gripper glyphs,
and every stable placement of the object at the regrasp spots the plan uses.

A grasp glyph is a fork in the TCP frame: two finger lines at ``±width / 2`` along the jaw
axis (``y``), spanning the pads (``z`` in ``[-L/2, L/2]``, ``L`` the finger length), the palm
bar behind them and a stem along ``-z`` (the approach comes from ``-z``).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lowlevel.errors import ReorientError
from midlevel.cache import cached_plan_grasps, cached_plan_placements
from midlevel.grasps import GraspParams, GraspSet
from midlevel.gripper import get_gripper
from midlevel.objects import load_object
from midlevel.placements import Placement, PlacementParams
from tamp.formats import PlanFile, is_mesh_file, resolve_reference
from tamp.tools.captions import parse_node
from tamp.tools.view.model import ViewerKeyPose, ViewerLabel, ViewerLines, point3

__all__ = [
    "MAX_GLYPHS",
    "Ghost",
    "glyph_segments",
    "GraspCatalogue",
    "load_catalogue",
    "plan_overlays",
]

#: At most this many grasp glyphs per placement (evenly chosen over the catalogue order).
MAX_GLYPHS = 80
_GRASP = (0.20, 0.45, 0.85)
_CHOSEN = (0.05, 0.65, 0.20)

#: A placement ghost: ``(object, T_world_object, window, chosen, tag)``: the object's name, its
#: ``(4, 4)`` pose, the ``(first, last)`` samples it is shown in, whether it is the planned
#: placement, and its tag (``p3``: placement 3).
Ghost = tuple[str, np.ndarray, tuple[int, int], bool, str]


def glyph_segments(T_world_tcp: np.ndarray, widths: np.ndarray, finger_length: float) -> np.ndarray:
    """Line segments ``(n * 5, 2, 3)`` (m, world) of ``n`` grasp glyphs at the TCP poses
    ``T_world_tcp`` ``(n, 4, 4)`` with jaw ``widths`` ``(n,)`` (m)."""
    T = np.asarray(T_world_tcp, dtype=np.float64).reshape(-1, 4, 4)
    w = np.asarray(widths, dtype=np.float64).reshape(-1)
    h = finger_length / 2.0
    back = -h - 0.012
    stem = back - 0.03
    out = []
    for Ti, wi in zip(T, w, strict=True):
        y = wi / 2.0
        local = np.array(
            [
                [[0, y, h], [0, y, back]],
                [[0, -y, h], [0, -y, back]],
                [[0, y, back], [0, -y, back]],
                [[0, 0, back], [0, 0, stem]],
                [[0, y, 0], [0, -y, 0]],
            ],
            dtype=np.float64,
        )
        out.append(local @ Ti[:3, :3].T + Ti[:3, 3])
    return np.concatenate(out) if out else np.zeros((0, 2, 3))


@dataclass(frozen=True, eq=False)
class GraspCatalogue:
    """An object's grasps and stable placements as the mid-level planner makes them."""

    grasps: GraspSet
    placements: tuple[Placement, ...]
    finger_length: float


def load_catalogue(
    mesh: str,
    scale: float,
    gripper: str,
    mu: float,
    min_margin: float | None,
    base_dir: str | os.PathLike | None = None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> GraspCatalogue:
    """The grasps and placements of an object of a plan (catalogue name or mesh file
    relative to ``base_dir``), planned or read from the result cache."""
    ref = str(resolve_reference(mesh, base_dir)) if is_mesh_file(mesh) else mesh
    obj = load_object(ref, scale=scale)
    g = get_gripper(gripper)
    grasps, _ = cached_plan_grasps(obj, g, GraspParams(mu=mu), cache_dir, use_cache)
    placements, _ = cached_plan_placements(
        obj, grasps, g, None, PlacementParams(min_margin=min_margin), cache_dir, use_cache
    )
    return GraspCatalogue(grasps, tuple(placements), float(g.finger_length))


def _spaced(ids: np.ndarray, n: int) -> np.ndarray:
    if len(ids) <= n:
        return ids
    return ids[np.linspace(0, len(ids) - 1, n).round().astype(np.int64)]


def _yaw_only(T: np.ndarray, tol: float = 1e-4) -> bool:
    return abs(T[2, 3]) < tol and abs(T[2, 2] - 1.0) < tol


def plan_overlays(
    plan: PlanFile,
    obj_tracks: dict[str, np.ndarray],
    keyposes: Sequence[ViewerKeyPose],
    actions: Sequence[tuple[str, int, int]],
    base_dir: str | os.PathLike | None,
    cache_dir: str | os.PathLike | None,
    use_cache: bool,
) -> tuple[list[ViewerLines], list[Ghost], list[ViewerLabel]]:
    """Grasp lines, placement ghosts and their labels of every action of ``plan``.

    Args:
        plan: the parsed plan.
        obj_tracks: object name -> ``(s, 4, 4)`` world poses.
        keyposes: the scene's :class:`~tamp.tools.view.model.ViewerKeyPose` list.
        actions: ``(name, first sample, last sample)`` per action.

    Returns:
        ``(lines, ghosts, labels)``: :class:`~tamp.tools.view.model.ViewerLines`, ghost body
        descriptions (:data:`Ghost`) and :class:`~tamp.tools.view.model.ViewerLabel`.
    """
    lines: list[ViewerLines] = []
    ghosts: list[Ghost] = []
    labels: list[ViewerLabel] = []
    catalogues: dict[str, GraspCatalogue | None] = {}
    for ai, a in enumerate(plan.actions):
        if a.object not in catalogues:
            catalogues[a.object] = _plan_catalogue(plan, a.object, base_dir, cache_dir, use_cache)
        cat = catalogues[a.object]
        if cat is None:
            continue
        mine = [k for k in keyposes if k.action == ai]
        for node in _visited_nodes(mine):
            ks = [k for k in mine if k.node == node]
            s0, s1 = ks[0].sample, ks[-1].sample
            if node == "start":
                s0 = actions[ai][1]
            if node == "goal":
                s1 = actions[ai][2]
            rest = next((k for k in ks if k.kind in ("place", "grasp", "pregrasp")), ks[0])
            T_obj = obj_tracks[a.object][rest.sample]
            parsed = parse_node(node)
            more_lines, label = _node_grasps(
                a.object, node, cat, T_obj, parsed, ks, (int(s0), int(s1)), plan.world.table_z
            )
            lines += more_lines
            labels.append(label)
            # every stable placement at this regrasp spot, side by side
            if parsed is None or parsed[0] >= len(cat.placements):
                continue
            more_ghosts, more_labels = _spot_placements(
                plan, a.object, cat, T_obj, parsed[0], (actions[ai][1], actions[ai][2])
            )
            ghosts += more_ghosts
            labels += more_labels
    return lines, ghosts, labels


def _plan_catalogue(plan, name: str, base_dir, cache_dir, use_cache) -> GraspCatalogue | None:
    """The grasps and placements of the plan's object ``name`` (:func:`load_catalogue`), or
    None with a warning when they cannot be made."""
    o = plan.objects[name]
    try:
        return load_catalogue(
            o.mesh,
            o.scale,
            plan.robot.gripper.name,
            plan.world.friction,
            o.stability_margin,
            base_dir,
            cache_dir,
            use_cache,
        )
    except ReorientError as exc:
        warnings.warn(f"no grasp or placement layer for {name}: {exc}", stacklevel=3)
        return None


def _visited_nodes(keyposes) -> list[str]:
    """The regrasp graph nodes the key poses of one action visit, in order, without home."""
    nodes: list[str] = []
    for k in keyposes:
        if k.node not in ("home", "") and k.node not in nodes:
            nodes.append(k.node)
    return nodes


def _grasps_here(cat: GraspCatalogue, T_obj: np.ndarray, parsed, table_z) -> np.ndarray:
    """The grasp ids accessible with the object at ``T_obj``: those of the placement of a
    regrasp node, else (start or goal) the grasps whose glyph stays above the table."""
    G = cat.grasps
    if parsed is not None and parsed[0] < len(cat.placements):
        return np.array(cat.placements[parsed[0]].grasp_ids, dtype=np.int64)
    ids = np.arange(len(G), dtype=np.int64)
    if table_z is not None and len(ids):
        seg = glyph_segments(T_obj @ G.T_object_tcp[ids], G.widths[ids], cat.finger_length).reshape(
            len(ids), 5, 2, 3
        )
        ids = ids[seg[..., 2].min(axis=(1, 2)) > table_z + 1e-3]
    return ids


def _node_grasps(
    obj: str, node: str, cat: GraspCatalogue, T_obj: np.ndarray, parsed, ks, window, table_z
) -> tuple[list[ViewerLines], ViewerLabel]:
    """The glyphs of the grasps accessible at one node of an action (the planned ones, of key
    poses ``ks``, in their own colour) shown in the sample ``window``, and their label."""
    G = cat.grasps
    ids = _grasps_here(cat, T_obj, parsed, table_z)
    chosen = sorted({k.grasp for k in ks if 0 <= k.grasp < len(G)})
    shown = _spaced(np.setdiff1d(ids, chosen), MAX_GLYPHS)
    lines = []
    if len(shown):
        lines.append(
            ViewerLines(
                f"grasps {obj} {node}",
                "grasps",
                glyph_segments(T_obj @ G.T_object_tcp[shown], G.widths[shown], cat.finger_length),
                _GRASP,
                window,
            )
        )
    if chosen:
        lines.append(
            ViewerLines(
                f"chosen grasps {obj} {node}",
                "grasps",
                glyph_segments(T_obj @ G.T_object_tcp[chosen], G.widths[chosen], cat.finger_length),
                _CHOSEN,
                window,
            )
        )
    label = ViewerLabel(
        f"{len(ids)} grasps here ({len(shown) + len(chosen)} drawn; planned: "
        f"{', '.join(str(c) for c in chosen) or '-'})",
        point3(T_obj[:3, 3] + [0.0, 0.0, 0.16]),
        "grasps",
        window,
    )
    return lines, label


def _spot_placements(
    plan, obj: str, cat: GraspCatalogue, T_obj: np.ndarray, placement: int, window
) -> tuple[list[Ghost], list[ViewerLabel]]:
    """Ghosts and labels of every stable placement of ``obj`` at the regrasp spot where it
    rests at ``T_obj`` in ``placement``: the planned one there, the others side by side
    beyond it (away from the robot's base); none unless the spot is a turn about the vertical."""
    ghosts: list[Ghost] = []
    labels: list[ViewerLabel] = []
    T_spot = T_obj @ np.linalg.inv(cat.placements[placement].T_world_object)
    if not _yaw_only(T_spot):
        return ghosts, labels
    V = np.array(plan.objects[obj].geometry.vertices, dtype=np.float64)
    step = 1.4 * float(np.max(np.ptp(V, axis=0)))
    base = np.array(plan.robot.base_pose, dtype=np.float64)[:2, 3]
    out = T_spot[:2, 3] - base
    out = out / max(float(np.linalg.norm(out)), 1e-9)
    side = np.array([-out[1], out[0]])
    others = [i for i in range(len(cat.placements)) if i != placement]
    for j, i in enumerate([placement, *others]):
        T = T_spot @ cat.placements[i].T_world_object
        T = np.array(T)
        if j:
            row, col = divmod(j - 1, 4)
            T[:2, 3] += out * step * (1 + row) + side * step * (col - 1.5)
        p = cat.placements[i]
        ghosts.append((obj, T, window, j == 0, f"p{i}"))
        labels.append(
            ViewerLabel(
                f"p{i}{' (planned)' if j == 0 else ''} {1000 * p.margin:.0f} mm",
                point3(T[:3, 3] + [0.0, 0.0, 0.05]),
                "placements",
                window,
            )
        )
    return ghosts, labels
