"""Goals given by a stable placement instead of a pose.

A scene may write an object's goal as ``goal = { placement = K, xy = [x, y], yaw = θ }``:
placement ``K`` of the object (:func:`midlevel.placements.stable_placements`, the list
``tamp placements OBJECT`` prints, in its order), turned by ``yaw`` (radians) about the
vertical through the centre of mass, with the centre of mass above ``xy`` (metres), resting on
the table. With ``on = "NAME"`` the object is lowered from above onto the obstacle ``NAME``
instead, until it touches it: onto the floor of a box, the top of a block. The pose follows
from the placement; no pose arithmetic is left to the user.

Lowering is exact for polyhedra: the drop distance is the least vertical gap between the
object's underside and the obstacle's top, measured from the object's vertices (and points
every 0.5 mm along the edges of its downward faces) down to the obstacle's upward faces, and
from the obstacle's vertices up to the object's downward faces.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from midlevel.placements import PlacementParams, stable_placements
from midlevel.resting_poses import placement_at

if TYPE_CHECKING:
    from midlevel.objects import ObjectModel

__all__ = ["placement_goal_pose", "surface_heights"]

#: Spacing (metres) of the points along the edges of the object's downward faces.
_EDGE_STEP = 5e-4
#: Point x triangle pairs per batch of :func:`surface_heights`.
_CHUNK = 1_000_000


def surface_heights(points: np.ndarray, triangles: np.ndarray, facing: int) -> np.ndarray:
    """``(n,)`` float: for each point of ``points`` ``(n, 3)``, the height (z, metres) of the
    nearest triangle of ``triangles`` ``(m, 3, 3)`` straight below it among those facing up
    (``facing=+1``), or straight above it among those facing down (``facing=-1``); ``-inf``
    (below) or ``+inf`` (above) where no such triangle lies on the point's vertical line."""
    P = np.asarray(points, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.float64)
    empty = -np.inf if facing > 0 else np.inf
    out = np.full(len(P), empty)
    if not len(P) or not len(tri):
        return out
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    normal = np.cross(e1, e2)
    keep = facing * normal[:, 2] > 1e-12 * np.linalg.norm(normal, axis=1)
    a, e1, e2, normal = a[keep], e1[keep], e2[keep], normal[keep]
    if not len(a):
        return out
    den = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    step = max(1, _CHUNK // len(a))
    for s in range(0, len(P), step):
        p = P[s : s + step]
        dx = p[:, None, 0] - a[None, :, 0]
        dy = p[:, None, 1] - a[None, :, 1]
        u = (dx * e2[None, :, 1] - dy * e2[None, :, 0]) / den
        v = (dy * e1[None, :, 0] - dx * e1[None, :, 1]) / den
        inside = (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1.0 + 1e-9)
        z = a[None, :, 2] + u * e1[None, :, 2] + v * e2[None, :, 2]
        if facing > 0:
            z = np.where(inside & (z <= p[:, None, 2] + 1e-9), z, -np.inf)
            out[s : s + step] = z.max(axis=1)
        else:
            z = np.where(inside & (z >= p[:, None, 2] - 1e-9), z, np.inf)
            out[s : s + step] = z.min(axis=1)
    return out


def _edge_points(V: np.ndarray, faces: np.ndarray, step: float) -> np.ndarray:
    """``(k, 3)`` points every ``step`` metres along the edges of the faces of ``V`` /
    ``faces`` whose normals point down."""
    tri = V[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    faces = faces[n[:, 2] < 0]
    if not len(faces):
        return np.zeros((0, 3))
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    a, b = V[edges[:, 0]], V[edges[:, 1]]
    parts = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step)).astype(np.int64)
    seg = np.repeat(np.arange(len(edges)), parts)
    first = np.repeat(np.cumsum(parts) - parts, parts)
    t = ((np.arange(len(seg)) - first) / parts[seg])[:, None]
    return a[seg] + t * (b[seg] - a[seg])


def _drop_distance(
    V_obj: np.ndarray, F_obj: np.ndarray, V_sup: np.ndarray, F_sup: np.ndarray
) -> float:
    """How far (metres) the object ``V_obj`` / ``F_obj`` (world points) falls straight down
    before it touches the support ``V_sup`` / ``F_sup``; ``inf`` when it misses it."""
    P = np.vstack([V_obj, _edge_points(V_obj, F_obj, _EDGE_STEP)])
    below = surface_heights(P, V_sup[F_sup], +1)
    above = surface_heights(V_sup, V_obj[F_obj], -1)
    gaps = np.concatenate([P[:, 2] - below, above - V_sup[:, 2]])
    return float(gaps.min()) if len(gaps) else np.inf


def placement_goal_pose(
    obj: ObjectModel,
    index: int,
    xy: Sequence[float],
    yaw: float = 0.0,
    params: PlacementParams | None = None,
    support: tuple[str, ObjectModel, np.ndarray] | None = None,
) -> np.ndarray:
    """``T_world_object`` ``(4, 4)`` float of the goal "placement ``index`` of ``obj`` at
    ``xy`` (2,) metres, turned by ``yaw`` radians", on the table (``support=None``) or lowered
    onto ``support`` = ``(name, model, T_world_support (4, 4))`` from above.

    Raises:
        InputError: ``index`` is not a placement of ``obj`` (the message gives the count), or
            the object placed there is not above the support.
    """
    placements = stable_placements(obj, params)
    if not 0 <= int(index) < len(placements):
        raise InputError(
            f"placement {index}: {obj.name} has {len(placements)} stable placements "
            f"(0 to {len(placements) - 1}, as `tamp placements {obj.name}` lists them)"
        )
    T = placement_at(placements[int(index)], xy, yaw, obj.center_of_mass)
    if support is None:
        return T
    name, model, T_sup = support
    T_sup = np.asarray(T_sup, dtype=np.float64)
    V_sup = np.asarray(model.vertices, dtype=np.float64) @ T_sup[:3, :3].T + T_sup[:3, 3]
    F_sup = np.asarray(model.faces, dtype=np.int64)
    T = T.copy()
    T[2, 3] += float(V_sup[:, 2].max()) + 1e-3  # above everything of the support
    V_obj = np.asarray(obj.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    drop = _drop_distance(V_obj, np.asarray(obj.faces, dtype=np.int64), V_sup, F_sup)
    if not np.isfinite(drop):
        raise InputError(
            f"placement {index} of {obj.name} at xy = [{xy[0]:g}, {xy[1]:g}] is not above "
            f"{name}: lowered from above it would not touch it"
        )
    T[2, 3] -= drop
    return T
