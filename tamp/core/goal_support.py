"""The support of an object at its goal pose: its contacts with the table, the obstacles and
the other objects at their goal poses, the support polygon, the margin of the centre of mass
inside it and the tipping angle.

The contacts are the object's vertices (and points every 0.5 mm along the edges of its
downward faces) within :data:`GOAL_CONTACT_TOL` of the table or of an upward-facing face
(normal within 45 degrees of ``+z``) of a supporting body, and the supporting body's vertices
within that distance under a downward face of the object; the support polygon is their convex
hull projected on the horizontal plane. :mod:`tamp.core.task_checks` checks goals with it, and
:meth:`tamp.core.world.World.release_margin` states the margin of a released goal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from midlevel.polygons import convex_polygon_2d, polygon_margin
from midlevel.stability import tip_angle

if TYPE_CHECKING:
    from tamp.core.scene import Scene
    from tamp.core.world import World

__all__ = ["GOAL_CONTACT_TOL", "GoalSupport", "goal_support"]

#: A vertex of an object at its goal this close (metres) to the table or to an upward face of
#: another body is a contact with it.
GOAL_CONTACT_TOL = 1e-3
#: Spacing (metres) of the points tested along the edges of an object's downward faces.
_EDGE_STEP = 5e-4
#: A supporting face's normal must be within this angle (cos) of +z.
_UPWARD_COS = np.cos(np.radians(45.0))


@dataclass(frozen=True)
class GoalSupport:
    """How an object rests at its goal pose.

    Attributes:
        name: the object.
        margin: metres from the centre of mass's vertical projection to the boundary of the
            support polygon, positive inside (``-inf`` when the contacts span no area).
        n_contacts: distinct contact points.
        supports: names of the bodies touched (``"table"``, obstacles, other objects).
        height: metres from the table to the object's lowest point at the goal.
        com_height: metres from the highest contact point to the centre of mass (the height
            the tipping angle is measured with; ``nan`` without contacts).
    """

    name: str
    margin: float
    n_contacts: int
    supports: tuple[str, ...]
    height: float
    com_height: float = float("nan")

    @property
    def tip_angle(self) -> float:
        """Radians the object must turn about the nearest support edge to tip
        (:func:`midlevel.stability.tip_angle`); ``-inf`` without a support polygon."""
        if not np.isfinite(self.margin) or not np.isfinite(self.com_height):
            return -np.inf
        return float(tip_angle(self.margin, self.com_height))


def goal_support(
    name: str, scene: Scene, world: World, contact_tol: float = GOAL_CONTACT_TOL
) -> GoalSupport:
    """The support of object ``name`` at its goal pose: contacts with the table (``z = 0``),
    the obstacles and the other objects at their goal poses (objects without a goal at their
    start poses), see the module docstring.

    Raises:
        InputError: the object is unknown or has no goal pose.
    """
    specs = scene.objects
    if name not in specs:
        raise InputError(f"no object {name!r} in the scene")
    T = specs[name].T_world_goal
    if T is None:
        raise InputError(f"object {name}: no goal pose")
    T = np.asarray(T, dtype=np.float64)
    obj = world.objects[name]
    V = np.asarray(obj.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    com = T[:3, :3] @ np.asarray(obj.center_of_mass, dtype=np.float64) + T[:3, 3]
    touching = np.zeros(len(V), dtype=bool)
    supports: list[str] = []
    on_table = np.abs(V[:, 2]) <= contact_tol
    if on_table.any():
        touching |= on_table
        supports.append("table")
    bodies: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
    for o in scene.obstacles:
        m = world.obstacle_models[o.name]
        bodies.append((o.name, m.vertices, m.faces, np.asarray(o.T_world_obstacle)))
    for other, spec in specs.items():
        if other == name:
            continue
        T_o = spec.T_world_goal if spec.T_world_goal is not None else spec.T_world_start
        m = world.objects[other]
        bodies.append((other, m.vertices, m.faces, np.asarray(T_o, dtype=np.float64)))
    lo, hi = V.min(axis=0) - contact_tol, V.max(axis=0) + contact_tol
    obj_faces = np.asarray(obj.faces, dtype=np.int64)
    extra: list[np.ndarray] = []
    # the points tested against the supporters' upward faces: the vertices, and points every
    # _EDGE_STEP along the edges of the object's downward faces (where a face's edge crosses a
    # supporter's edge, the corner of the contact patch lies on it)
    P = np.vstack([V, _edge_points(V, obj_faces, _EDGE_STEP)])
    touching = np.concatenate([touching, np.abs(P[len(V) :, 2]) <= contact_tol])
    for body, verts, faces, T_b in bodies:
        Vb = np.asarray(verts, dtype=np.float64) @ T_b[:3, :3].T + T_b[:3, 3]
        if np.any(Vb.max(axis=0) < lo) or np.any(Vb.min(axis=0) > hi):
            continue
        hit = _resting_on(P, Vb, np.asarray(faces, dtype=np.int64), contact_tol, +1)
        # and the supporter's vertices under the object's downward faces (a small face
        # overhanging a supporter's edge rests on that edge's corners)
        under = _resting_on(Vb, V, obj_faces, contact_tol, -1)
        if hit.any() or under.any():
            touching |= hit
            extra.append(Vb[under])
            supports.append(body)
    points = np.vstack([P[touching], *extra])
    contacts = points[:, :2]
    n_contacts = len(np.unique(np.round(contacts, 9), axis=0)) if len(contacts) else 0
    polygon = convex_polygon_2d(contacts) if len(contacts) >= 3 else np.zeros((0, 2))
    margin = -np.inf if len(polygon) < 3 else float(polygon_margin(polygon, com[:2]))
    com_height = float(com[2] - points[:, 2].max()) if len(points) else float("nan")
    return GoalSupport(name, margin, n_contacts, tuple(supports), float(V[:, 2].min()), com_height)


def _edge_points(V: np.ndarray, faces: np.ndarray, step: float) -> np.ndarray:
    """``(k, 3)`` points every ``step`` metres (ends excluded) along the edges of the faces of
    the mesh ``V`` / ``faces`` that face downwards (within 45 degrees of ``-z``)."""
    A, B, C = V[faces[:, 0]], V[faces[:, 1]], V[faces[:, 2]]
    n = np.cross(B - A, C - A)
    norm = np.linalg.norm(n, axis=1)
    down = (norm > 1e-12) & (n[:, 2] <= -_UPWARD_COS * np.maximum(norm, 1e-12))
    faces = faces[down]
    if not len(faces):
        return np.zeros((0, 3))
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    a, b = V[edges[:, 0]], V[edges[:, 1]]
    parts = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step)).astype(np.int64)
    seg = np.repeat(np.arange(len(edges)), parts - 1)
    j = np.arange(len(seg)) - np.repeat(np.cumsum(parts - 1) - (parts - 1), parts - 1) + 1
    t = (j / parts[seg])[:, None]
    return a[seg] + t * (b[seg] - a[seg])


def _resting_on(
    points: np.ndarray, verts: np.ndarray, faces: np.ndarray, tol: float, facing: int
) -> np.ndarray:
    """``(n,)`` bool: which ``points`` ``(n, 3)`` (world, m) touch a triangle of the mesh
    ``verts`` ``(v, 3)`` / ``faces`` ``(f, 3)`` facing up (``facing=+1``: the points rest on it)
    or down (``-1``: it rests on the points) within 45 degrees: the point's vertical projection
    lies in the triangle (within ``tol``) and the point is within ``tol`` of its plane."""
    A, B, C = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    normal = np.cross(B - A, C - A)
    norm = np.linalg.norm(normal, axis=1)
    keep = norm > 1e-12
    normal = normal[keep] / norm[keep, None]
    up = facing * normal[:, 2] >= _UPWARD_COS
    A, B, C, normal = A[keep][up], B[keep][up], C[keep][up], normal[up]
    if not len(A):
        return np.zeros(len(points), dtype=bool)
    P = points[:, None, :]  # (n, 1, 3)
    # height of the plane under each point: n . (x - A) = 0 solved for z
    z_plane = (
        A[None, :, 2]
        - (
            normal[None, :, 0] * (P[..., 0] - A[None, :, 0])
            + normal[None, :, 1] * (P[..., 1] - A[None, :, 1])
        )
        / normal[None, :, 2]
    )
    close = np.abs(P[..., 2] - z_plane) <= tol
    # 2-D barycentric coordinates of the projection, edges pushed out by tol
    e0, e1 = (B - A)[:, :2], (C - A)[:, :2]
    d = P[..., :2] - A[None, :, :2]
    den = e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0]
    u = (d[..., 0] * e1[None, :, 1] - d[..., 1] * e1[None, :, 0]) / den
    v = (e0[None, :, 0] * d[..., 1] - e0[None, :, 1] * d[..., 0]) / den
    eps = 1e-9  # on the triangle's edges counts as inside; beyond them does not
    inside = (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps)
    return np.any(close & inside, axis=1)
